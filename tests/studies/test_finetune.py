"""The LSTM fine-tuned on closed-loop tracking error through a population (``jaxsoft adapt``'s fine-tune and
the interchange study's fine-tuned shared controller)."""

import jax
import numpy as np
import pytest

import jaxsoft
from jaxsoft.controllers._lstm import LSTMConfig, LSTMController, init_lstm_params
from jaxsoft.studies.adapt._finetune import finetune_through_population


@pytest.mark.slow
def test_finetuning_lowers_the_closed_loop_error_and_keeps_the_normalisation():
    plant = jaxsoft.FourChamberRobot(model="quasi_static")
    cfg = LSTMConfig.from_label("1-3-8-0.0")
    params = init_lstm_params(cfg, jax.random.PRNGKey(0))
    robots = jaxsoft.sample_variants(jax.random.PRNGKey(1), 3)
    seen = []

    def sample(k):  # the same three robots every step; the paths are drawn fresh from k's sibling
        seen.append(1)
        return robots

    entry = jaxsoft.plant_entry("four_chamber_quasi_static")
    tuned, losses = finetune_through_population(plant, LSTMController(cfg), params, sample, entry.workspace,
                                                entry.act_dim, steps=25, ticks=12, lr=3e-2,
                                                key=jax.random.PRNGKey(2))
    assert len(losses) == 25 and all(np.isfinite(losses)) and len(seen) == 1  # traced once, inside the jit
    assert np.mean(losses[-5:]) < 0.8 * np.mean(losses[:5]), losses
    for a, b in zip(jax.tree_util.tree_leaves(tuned.norm), jax.tree_util.tree_leaves(params.norm)):
        np.testing.assert_array_equal(a, b)
    same, none = finetune_through_population(plant, LSTMController(cfg), params, sample, entry.workspace,
                                             entry.act_dim, steps=0, ticks=12, lr=3e-2, key=jax.random.PRNGKey(2))
    assert none == [] and same is not None
    for a, b in zip(jax.tree_util.tree_leaves(same), jax.tree_util.tree_leaves(params)):
        np.testing.assert_array_equal(a, b)

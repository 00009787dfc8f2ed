"""The run engine: the one plant-noise key rule, and a grid of runs of different lengths."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from jaxsoft.controllers._registry import BuildSpec, build_controller
from jaxsoft.loop import closed_loop_batch, run_grid, run_key, run_keys
from jaxsoft.loop._engine import pad_targets
from jaxsoft.plants import WORKSPACE_HALF_SIDE_MM, FourChamberRobot, named_robots, trajectory


def test_run_key_is_the_fold_in_chain():
    base = jax.random.PRNGKey(3)
    expect = jax.random.fold_in(jax.random.fold_in(jax.random.fold_in(base, 1004), 2), 1400)
    np.testing.assert_array_equal(run_key(base, 1004, 2, 1400), expect)


def test_run_keys_match_one_by_one_and_differ():
    base = jax.random.PRNGKey(0)
    ids, trials, streams = [0, 0, 1, 1, 5], [0, 1, 0, 1, 2], [7, 7, 7, 8, 9]
    keys = run_keys(base, ids, trials, streams)
    assert keys.shape == (5, 2)
    for i in range(5):
        np.testing.assert_array_equal(keys[i], run_key(base, ids[i], trials[i], streams[i]))
    assert len({tuple(k) for k in keys.tolist()}) == 5
    # traceable: the same rule inside jit gives the same keys
    jitted = jax.jit(lambda r, t, s: run_key(base, r, t, s))(jnp.uint32(5), jnp.uint32(2), jnp.uint32(9))
    np.testing.assert_array_equal(jitted, keys[4])
    assert run_keys(base, [], [], []).shape == (0, 2)
    with pytest.raises(ValueError, match="one length"):
        run_keys(base, [0, 1], [0], [0, 1])


def test_pad_targets_pads_with_the_last_target():
    out, n = pad_targets([np.ones((2, 2)), 2 * np.ones((4, 2))])
    assert out.shape == (2, 4, 2) and n.tolist() == [2, 4]
    np.testing.assert_array_equal(out[0, 2:], np.ones((2, 2)))
    with pytest.raises(ValueError, match="no runs"):
        pad_targets([])


@pytest.mark.slow
def test_grid_of_runs_of_different_lengths_equals_each_run_alone():
    plant = FourChamberRobot(period_s=0.3, model="quasi_static")
    ctrl, params = build_controller("kinematics", BuildSpec(pos_scale=WORKSPACE_HALF_SIDE_MM))
    robots = named_robots(["alpha0", "beta1"])
    targets = [trajectory("A", 12), trajectory("B", 20)]
    keys = run_keys(jax.random.PRNGKey(0), [0, 1], [0, 0], [0, 1])
    res = run_grid(plant, ctrl, robots, params, targets, keys, ctrl_axes=None)
    assert res.positions.shape == (2, 20, 2) and res.n_targets.tolist() == [12, 20]
    alone = closed_loop_batch(plant, ctrl, named_robots(["alpha0"]), params, np.asarray(targets[0])[None],
                              keys[:1], ctrl_axes=None)
    # the loop is causal: the padded ticks after the short run's last target change nothing before them
    np.testing.assert_allclose(res.positions[0, :12], alone.positions[0], rtol=0, atol=1e-5)
    e = res.step_errors(0)
    assert e.shape == (12,) and np.all(np.isfinite(e)) and e.mean() > 0
    assert res.errors([0, 1]).shape == (32,)

"""Many networks trained at once, each on its own data (jaxsoft.learn._train_population) and their stacked
checkpoint."""

import json

import jax
import numpy as np
import pytest

from jaxsoft._errors import CheckpointError, ConfigError, DatasetError
from jaxsoft.controllers._lstm import LSTMConfig
from jaxsoft.learn._checkpoint import (load_checkpoint, load_population_checkpoint, save_checkpoint,
                                       save_population_checkpoint)
from jaxsoft.learn._train import TrainConfig, train_lstm
from jaxsoft.learn._train_population import population_member, stack_segments, train_population

from _synthetic import synthetic_run

TINY = LSTMConfig(layers=1, window=3, hidden=16, dropout=0.1)
TC = TrainConfig(max_epochs=5, patience=2, batch_size=32, lr=3e-3, seed=0)


def _runs(n_models, T=600):
    runs = [synthetic_run(T, seed=s) for s in range(n_models)]
    actions = np.stack([a for a, _ in runs])
    positions = np.stack([p for _, p in runs])
    return actions, positions


@pytest.fixture(scope="module")
def three():
    actions, positions = _runs(3)
    # the third model's data: the first's run through a plant of another gain and offset, so that its
    # normalisation must differ by exactly that map
    actions[2], positions[2] = actions[0], 1.7 * positions[0] + 3.0
    return actions, positions, train_population(TINY, stack_segments(positions, actions), TC, seeds=[3, 4, 5],
                                                progress=False)


def test_one_model_alone_matches_train_lstm_bit_for_bit():
    actions, positions = _runs(1)
    alone = train_lstm(TINY, positions[0], actions[0], TrainConfig(**{**TC.__dict__, "seed": 7}), progress=False)
    pop = train_population(TINY, stack_segments(positions, actions), TC, seeds=[7], progress=False)
    assert pop.best_epoch[0] == alone.best_epoch and pop.epochs_run[0] == alone.epochs_run
    assert pop.test_error_pct[0] == pytest.approx(alone.test_error_pct, rel=1e-6)
    for a, b in zip(jax.tree_util.tree_leaves(population_member(pop.params, 0)),
                    jax.tree_util.tree_leaves(alone.params)):
        np.testing.assert_array_equal(np.asarray(a), np.asarray(b))


def test_each_vmapped_model_is_its_own_training(three):
    actions, positions, pop = three
    assert len(pop) == 3 and pop.params.norm.pos_mean.shape == (3, 2)
    # normalisation from each model's own training split
    np.testing.assert_allclose(np.asarray(pop.params.norm.pos_mean[2]),
                               1.7 * np.asarray(pop.params.norm.pos_mean[0]) + 3.0, rtol=1e-5, atol=1e-5)
    np.testing.assert_allclose(np.asarray(pop.params.norm.pos_std[2]), 1.7 * np.asarray(pop.params.norm.pos_std[0]),
                               rtol=1e-5)
    for i, seed in enumerate([3, 4, 5]):
        alone = train_lstm(TINY, positions[i], actions[i], TrainConfig(**{**TC.__dict__, "seed": seed}),
                           progress=False)
        assert pop.best_epoch[i] == alone.best_epoch
        # the vmapped products round differently from the unbatched ones: equal to float tolerance
        assert pop.test_error_pct[i] == pytest.approx(alone.test_error_pct, rel=2e-3, abs=1e-3)
    assert pop.split_sizes == (418, 60, 119) and pop.windows_cut.tolist() == [0, 0, 0]
    s = pop.summary()
    assert s["models"] == 3 and len(s["test_error_pct"]) == 3 and json.dumps(s)


def test_pooled_segments_never_window_across_robots_and_are_cut_to_one_shape():
    actions, positions = _runs(4, T=300)
    pooled = [[(positions[0], actions[0])], [(positions[i], actions[i]) for i in (1, 2, 3)]]
    lines = []
    res = train_population(TINY, pooled, TC, progress=False, desc="pool", log=lines.append, log_every=2)
    # progress for a log file: every second epoch and the last one, naming the models still training
    assert lines and all(line.startswith("pool: epoch ") for line in lines)
    last = int(max(res.epochs_run))
    active = int(np.sum(~res.stopped_early)) if last == 5 else 0  # the models the cap stopped are still training
    assert f"epoch {last}/5, {active} of 2 models still training" in lines[-1]
    assert len(lines) == last // 2 + (last % 2 == 1)
    # one run: 297 windows (208 / 30 / 59); three runs of 297 each: 624 / 90 / 177, cut to the single run's sizes
    assert res.split_sizes == (208, 30, 59)
    assert res.windows_cut.tolist() == [0, 3 * 297 - 297]


def test_bad_input_is_named():
    actions, positions = _runs(2, T=200)
    with pytest.raises(DatasetError, match="model 1, segment 0"):
        train_population(TINY, [[(positions[0], actions[0])], [(positions[1][:-1], actions[1])]], TC, progress=False)
    bad = positions.copy()
    bad[1, 10, 0] = np.nan
    with pytest.raises(DatasetError, match="model 1, segment 0: non-finite"):
        train_population(TINY, stack_segments(bad, actions), TC, progress=False)
    with pytest.raises(DatasetError, match="too few"):
        train_population(TINY, [[(positions[0][:8], actions[0][:7])]], TC, progress=False)
    with pytest.raises(ConfigError, match="seeds"):
        train_population(TINY, stack_segments(positions, actions), TC, seeds=[1], progress=False)
    with pytest.raises(ConfigError, match="streaming"):
        train_population(LSTMConfig(layers=1, window=3, hidden=8, streaming=True), stack_segments(positions, actions),
                         TC, progress=False)


def test_population_checkpoint_round_trip_and_errors(three, tmp_path):
    _, _, pop = three
    index = [{"robot": f"variant{i}", "test_error_pct": float(e)} for i, e in enumerate(pop.test_error_pct)]
    path = save_population_checkpoint(tmp_path / "own.msgpack", TINY, pop.params, index, extra={"k": 1})
    cfg, params, idx, extra = load_population_checkpoint(path)
    assert cfg == TINY and idx == index and extra == {"k": 1}
    for a, b in zip(jax.tree_util.tree_leaves(params), jax.tree_util.tree_leaves(pop.params)):
        np.testing.assert_array_equal(np.asarray(a), np.asarray(b))
    with pytest.raises(ConfigError, match="one index entry per model"):
        save_population_checkpoint(tmp_path / "bad.msgpack", TINY, pop.params, index[:2])
    single = save_checkpoint(tmp_path / "one.msgpack", TINY, population_member(pop.params, 0))
    with pytest.raises(CheckpointError, match="single network's checkpoint"):
        load_population_checkpoint(single)
    with pytest.raises(CheckpointError, match="not a jaxsoft LSTM checkpoint"):
        load_checkpoint(path)
    (tmp_path / "junk.msgpack").write_bytes(b"\x00\x01junk")
    with pytest.raises(CheckpointError, match="junk.msgpack"):
        load_population_checkpoint(tmp_path / "junk.msgpack")
    with pytest.raises(CheckpointError, match="weights do not match 3 models of config"):
        save_population_checkpoint(tmp_path / "mismatch.msgpack", LSTMConfig(layers=1, window=3, hidden=8),
                                   pop.params, index)
        load_population_checkpoint(tmp_path / "mismatch.msgpack")

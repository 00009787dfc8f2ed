import dataclasses

import jax
import numpy as np
import pytest

from jaxsoft.learn._checkpoint import load_checkpoint, save_checkpoint
from jaxsoft._errors import CheckpointError, ConfigError, DatasetError
from jaxsoft.controllers._lstm import LSTMConfig
from jaxsoft.learn._train import TrainConfig, evaluate, split_bounds, train_lstm, train_lstm_group

from _synthetic import synthetic_run

TINY = LSTMConfig(layers=1, window=3, hidden=16, dropout=0.1)
TC = TrainConfig(max_epochs=6, patience=2, batch_size=32, lr=3e-3, seed=0)


@pytest.fixture(scope="module")
def run():
    return synthetic_run(900, seed=0)


@pytest.fixture(scope="module")
def trained(run):
    actions, positions = run
    return train_lstm(TINY, positions, actions, TC, progress=False)


@pytest.mark.slow
def test_training_lowers_the_loss_and_beats_a_mean_predictor(trained, run):
    actions, positions = run
    vals = [h["val_loss"] for h in trained.history]
    assert vals[trained.best_epoch - 1] == min(vals) and min(vals) < 0.5 * vals[0]
    n = len(actions) - TINY.window
    _, i_test = split_bounds(n, TC.split)
    test_labels = actions[TINY.window + i_test:]
    mean_pred_err = 100 * np.mean(np.abs(test_labels - actions[: TINY.window + 630].mean(0))) / 2
    assert trained.test_error_pct < 0.5 * mean_pred_err
    assert trained.split_sizes == (628, 90, 179)  # 897 windows, 70 / 10 / 20


def test_early_stopping_rule_holds(trained):
    h = trained.history
    if trained.stopped_early:
        assert len(h) == trained.best_epoch + TC.patience
    else:
        assert len(h) == TC.max_epochs
    assert trained.epochs_run == len(h)


def test_same_seed_same_weights_and_no_recompile(trained, run):
    actions, positions = run
    again = train_lstm(TINY, positions, actions, TC, progress=False)
    for a, b in zip(jax.tree_util.tree_leaves(trained.params), jax.tree_util.tree_leaves(again.params)):
        np.testing.assert_array_equal(a, b)
    assert again.compile_time_s < max(1.0, 0.5 * trained.compile_time_s)


@pytest.mark.slow
def test_vmapped_group_matches_separate_training(trained, run):
    actions, positions = run
    other = dataclasses.replace(TINY, dropout=0.3)
    group = train_lstm_group([TINY, other], positions, actions, TC, progress=False)
    assert [r.config for r in group] == [TINY, other]
    assert group[0].best_epoch == trained.best_epoch
    np.testing.assert_allclose(group[0].test_error_pct, trained.test_error_pct, rtol=2e-2)
    with pytest.raises(ConfigError, match="differ only in dropout"):
        train_lstm_group([TINY, dataclasses.replace(TINY, hidden=8)], positions, actions, TC, progress=False)


@pytest.mark.slow
def test_budget_prefix_equals_a_shorter_training(run):
    """``prefixes[b]`` of a long training is, bit for bit, the training with ``max_epochs=b``: at a budget
    before early stopping (b = 2) and at one after every model stopped (b = max_epochs)."""
    actions, positions = run
    long_tc = dataclasses.replace(TC, max_epochs=8, patience=1)
    full = train_lstm(TINY, positions, actions, long_tc, progress=False, budgets=(2, 8))
    assert full.prefixes[2].epochs_run == 2 and full.prefixes[2].train_config.max_epochs == 2
    for b in (2, 8):
        short = train_lstm(TINY, positions, actions, dataclasses.replace(long_tc, max_epochs=b), progress=False)
        pre = full.prefixes[b]
        for a, c in zip(jax.tree_util.tree_leaves(short.params), jax.tree_util.tree_leaves(pre.params)):
            np.testing.assert_array_equal(a, c)
        assert (pre.best_epoch, pre.epochs_run, pre.stopped_early) == (short.best_epoch, short.epochs_run,
                                                                       short.stopped_early)
        assert pre.test_error_pct == short.test_error_pct and pre.val_error_pct == short.val_error_pct
        assert [h["val_loss"] for h in pre.history] == [h["val_loss"] for h in short.history]
        assert pre.summary()["train_config"] == short.summary()["train_config"]
    assert "prefixes" not in full.summary()
    with pytest.raises(ConfigError, match="budgets must lie in 1 .. max_epochs"):
        train_lstm(TINY, positions, actions, long_tc, progress=False, budgets=(9,))


def test_evaluate_reports_the_same_error_definition(trained, run):
    actions, positions = run
    n = len(actions) - TINY.window
    _, i_test = split_bounds(n, TC.split)
    start = i_test  # windows t >= W: the test split starts at sample i_test, i.e. time W + i_test
    ev = evaluate(TINY, trained.params, positions[start:], actions[start:])
    np.testing.assert_allclose(ev["error_pct"], trained.test_error_pct, rtol=1e-4)


def test_too_small_dataset_is_a_dataset_error():
    actions, positions = synthetic_run(40)
    with pytest.raises(DatasetError, match="split sizes"):
        train_lstm(TINY, positions, actions, TC, progress=False)


def test_checkpoint_round_trip_is_bit_exact(trained, tmp_path):
    path = save_checkpoint(tmp_path / "ck" / "lstm.msgpack", TINY, trained.params, extra={"note": "x"})
    config, params, extra = load_checkpoint(path, expected_config=TINY)
    assert config == TINY and extra == {"note": "x"}
    for a, b in zip(jax.tree_util.tree_leaves(trained.params), jax.tree_util.tree_leaves(params)):
        assert np.asarray(a).dtype == np.asarray(b).dtype
        np.testing.assert_array_equal(a, b)
    assert jax.tree_util.tree_structure(params) == jax.tree_util.tree_structure(trained.params)


def test_checkpoint_errors(trained, tmp_path):
    path = save_checkpoint(tmp_path / "lstm.msgpack", TINY, trained.params)
    with pytest.raises(CheckpointError, match=r"hidden: checkpoint 16 vs expected 32"):
        load_checkpoint(path, expected_config=dataclasses.replace(TINY, hidden=32))
    raw = path.read_bytes()
    (tmp_path / "cut.msgpack").write_bytes(raw[: len(raw) // 2])
    with pytest.raises(CheckpointError, match="corrupt"):
        load_checkpoint(tmp_path / "cut.msgpack")
    (tmp_path / "junk.msgpack").write_bytes(b"\x00\x01garbage")
    with pytest.raises(CheckpointError):
        load_checkpoint(tmp_path / "junk.msgpack")
    with pytest.raises(CheckpointError, match="cannot read"):
        load_checkpoint(tmp_path / "missing.msgpack")
    # Weights saved under a wrong config claim: shapes do not match what the config implies.
    save_checkpoint(tmp_path / "lie.msgpack", dataclasses.replace(TINY, hidden=8), trained.params)
    with pytest.raises(CheckpointError, match="weights do not match config"):
        load_checkpoint(tmp_path / "lie.msgpack")


def test_table1_runner_and_markdown(trained, run):
    from jaxsoft.studies._table1 import PAPER_TABLE1_PCT, TABLE1_CONFIGS, format_table1, run_table1

    assert [c.label for c in TABLE1_CONFIGS] == list(PAPER_TABLE1_PCT)
    actions, positions = run
    results, timing = run_table1(positions, actions, TC, configs=[TINY], vmap=False, progress=False)
    assert results[0].test_error_pct == trained.test_error_pct  # same seed, same compiled epoch
    assert timing["vmap"] is False and len(timing["groups"]) == 1
    text = format_table1([trained, dataclasses.replace(trained, config=TABLE1_CONFIGS[0], test_error_pct=99.0)],
                         {"robot": "alpha0", "n_samples": 900}, timing)
    rows = [line for line in text.splitlines() if line.startswith("| 1-3-16-0.1") or line.startswith("| 4-10-128")]
    assert rows[0].split("|")[2].strip() == f"**{trained.test_error_pct:.2f}**"  # the best is bold
    assert rows[0].split("|")[4].strip() == "-" and rows[1].split("|")[4].strip() == "1.84"
    assert "divided by the actuation range 2" in text and "robot alpha0" in text

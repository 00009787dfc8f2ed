"""``jaxsoft reproduce`` with a side process (``--jobs 2``) and Table 1's rows from the main training: the
split is a fixed function of the configuration, the figures equal a one-process run's to float rounding,
a failed side task is redone by the main process, and a row saved for another configuration is ignored."""

import dataclasses
import json

import numpy as np
import pytest

from jaxsoft.studies.reproduce import PAPER_STAGES, ReproduceConfig, reproduce
from jaxsoft.studies.reproduce._lanes import LANE_STAGES, SideLane, _lane_main, plan_lanes, table1_groups

#: A quick configuration whose main LSTM is also a Table 1 row (so the train stage provides that row) and
#: whose Table 1 has a second shape (so there are two groups to share).
SHARED = ReproduceConfig.quick_config(
    lstm="1-10-16-0.1", max_epochs=3,
    table1_configs=("1-10-16-0.1", "1-10-16-0.3", "1-6-16-0.1"), table1_max_epochs=2)


def _flat(d, prefix=""):
    out = {}
    for k, v in d.items():
        if isinstance(v, dict):
            out.update(_flat(v, f"{prefix}{k}/"))
        elif isinstance(v, float):
            out[f"{prefix}{k}"] = v
    return out


def test_the_full_runs_split_is_fixed_and_covers_table1_once():
    c = ReproduceConfig.full()
    plan = plan_lanes(c, PAPER_STAGES)
    assert plan == plan_lanes(c, PAPER_STAGES)  # a function of the configuration only
    assert plan.side[: len(LANE_STAGES)] == LANE_STAGES
    groups = table1_groups(c)
    # the main LSTM's row comes from the train stage; the other four rows train once, in one lane or the other
    assert sorted(label for g in groups for label in g) == sorted(set(c.table1_configs) - {c.lstm})
    side_rows = [t for t in plan.side if t.startswith("table1:")]
    assert 0 < len(side_rows) < len(groups)
    # without the side stages requested, the side lane takes Table 1 groups only
    assert all(t.startswith("table1:") for t in plan_lanes(c, ("collect", "train", "table1")).side)
    assert plan_lanes(c, ("table2",)).side == ()


@pytest.fixture(scope="module")
def one_and_two(tmp_path_factory):
    stages = ("collect", "train", "fig5b", "table1")
    runs = {}
    for jobs in (1, 2):
        out = tmp_path_factory.mktemp(f"jobs{jobs}")
        runs[jobs] = (out, reproduce(out, SHARED, stages=stages, jobs=jobs, log=lambda m: None))
    return runs


@pytest.mark.slow
def test_two_processes_give_the_one_process_figures(one_and_two):
    (_, r1), (out2, r2) = one_and_two[1], one_and_two[2]
    assert r2["stage_times_s"]["fig5b"]["process"] == "side" and r1["stage_times_s"]["fig5b"]["process"] == "main"
    f1, f2 = _flat({k: r1[k] for k in ("table1", "fig5b")}), _flat({k: r2[k] for k in ("table1", "fig5b")})
    assert f1.keys() == f2.keys() and len(f1) >= 8
    for k in f1:
        assert f2[k] == pytest.approx(f1[k], rel=1e-4, abs=1e-6), k
    t1 = json.loads((out2 / "stages" / "table1.json").read_text())["result"]
    assert t1["timing"]["reused"]["config"] == "1-10-16-0.1"
    assert {g["lane"] for g in t1["timing"]["groups"]} <= {"main", "side"}


@pytest.mark.slow
def test_table1_row_of_the_main_lstm_is_its_training_at_the_budget(one_and_two):
    out, r = one_and_two[1]
    train = json.loads((out / "stages" / "train.json").read_text())["result"]
    row = json.loads((out / "stages" / "table1.json").read_text())["result"]["details"]["1-10-16-0.1"]
    assert row["train_config"]["max_epochs"] == 2 and train["train_config"]["max_epochs"] == 3
    assert row["epochs_run"] <= 2 and row["best_epoch"] <= 2
    # the row is what training that configuration alone with a budget of 2 epochs gives, bit for bit
    from jaxsoft.learn._dataset import load_dataset
    from jaxsoft.learn._train import TrainConfig, train_lstm
    from jaxsoft.controllers._lstm import LSTMConfig

    ds = load_dataset(out / "cache" / "alpha0_dataset.npz")
    alone = train_lstm(LSTMConfig.from_label("1-10-16-0.1"), ds.positions, ds.actions,
                       TrainConfig(max_epochs=2, patience=SHARED.patience, seed=SHARED.seed), progress=False)
    assert (alone.test_error_pct, alone.val_error_pct, alone.best_epoch) == (
        row["test_error_pct"], row["val_error_pct"], row["best_epoch"])


def test_a_failed_side_task_is_reported_and_left_to_the_main_process(tmp_path):
    """The side process writes a task's failure; the main process's wait returns False (it then redoes the
    task), and an unknown task does not stop the side lane's later tasks."""
    lane = object.__new__(SideLane)
    lane.status_dir = tmp_path / "status"
    lane.status_dir.mkdir()
    lane.log = lambda m: None

    class Done:
        exitcode = 0

        def is_alive(self):
            return False

    lane.process = Done()
    out = tmp_path / "out"
    cfg = dataclasses.replace(SHARED)
    _lane_main(str(out), cfg, ("no_such_stage", "table4_missing"), str(lane.status_dir), None, False, pin=False)
    st = json.loads((lane.status_dir / "no_such_stage.json").read_text())
    assert st["ok"] is False and "no_such_stage" in st["error"]
    assert (lane.status_dir / "table4_missing.json").is_file()  # the second task still ran (and failed)
    assert lane.wait("no_such_stage") is False
    assert lane.wait("never_started") is False  # the process is gone without it


def test_a_row_saved_for_another_configuration_is_ignored(tmp_path):
    from jaxsoft.studies.reproduce._run import _Run
    from jaxsoft.studies.reproduce._stages import _saved_table1_rows, _table1_row_path
    from jaxsoft.learn._checkpoint import save_checkpoint
    from jaxsoft.controllers._lstm import LSTMConfig, init_lstm_params
    import jax

    run = _Run(tmp_path, SHARED, lambda m: None)
    cfg = LSTMConfig.from_label("1-6-16-0.1")
    params = init_lstm_params(cfg, jax.random.PRNGKey(0))
    summary = {"train_config": {"lr": 1e-3, "batch_size": 64, "max_epochs": 2, "patience": 5,
                                "split": [0.7, 0.1, 0.2], "seed": 0},
               "best_epoch": 1, "epochs_run": 2, "stopped_early": False, "val_error_pct": 1.0,
               "test_error_pct": 1.0, "train_time_s": 0.1, "compile_time_s": 0.0, "n_samples": 10,
               "split_sizes": [7, 1, 2], "history": []}
    save_checkpoint(_table1_row_path(run, cfg.label), cfg, params, extra={"config_hash": "other", "summary": summary})
    assert _saved_table1_rows(run, [cfg]) == {}
    save_checkpoint(_table1_row_path(run, cfg.label), cfg, params,
                    extra={"config_hash": SHARED.hash(), "summary": summary})
    row = _saved_table1_rows(run, [cfg])[cfg.label]
    assert row.train_config.split == (0.7, 0.1, 0.2) and row.epochs_run == 2
    np.testing.assert_array_equal(jax.tree_util.tree_leaves(row.params)[0], jax.tree_util.tree_leaves(params)[0])


def test_the_main_lane_takes_one_core_and_gives_it_back(monkeypatch):
    import os

    from jaxsoft.studies.reproduce._lanes import main_lane

    before = os.sched_getaffinity(0)
    monkeypatch.delenv("XLA_FLAGS", raising=False)
    with main_lane():
        inside = os.sched_getaffinity(0)
        # this test process's backend is already up, so the flag would be read too late: none set
        assert "XLA_FLAGS" not in os.environ
    assert os.sched_getaffinity(0) == before
    if len(before) >= 2:
        assert inside == {min(before)}

"""The interchange study: the ratio's definition and distribution, the report's computed sentences, data
that do not depend on the chunking, and a tiny end-to-end run that resumes and refuses another
configuration."""

import json
import os

import jax
import numpy as np
import pytest

from jaxsoft._errors import ConfigError
from jaxsoft.cli import main
from jaxsoft.studies.interchange import (InterchangeConfig, interchange_markdown, parameter_distance, rows_csv,
                                         run_interchange, summarise)
from jaxsoft.studies.interchange._study import collect_robots


def _raw(errors: dict, trajs=("A", "B")):
    """A raw result with given per-robot errors ``{name: (N, NT)}`` (one trial)."""
    shared = [n for n in errors if not n.startswith("own")]
    specific = [n for n in errors if n.startswith("own")]
    N = len(next(iter(errors.values())))
    robots = [{"id": i, "robot": f"variant{i}", "distance": float(i),
               "errors": {n: {t: [float(e[i][j])] for j, t in enumerate(trajs)} for n, e in errors.items()}}
              for i in range(N)]
    return {"config": {"trajectories": list(trajs), "samples": 100, "lstm": "1-3-8-0.1", "trials": 1,
                       "n_targets": 10},
            "shared": shared, "specific": specific, "robots": robots, "source": "alpha0",
            "plant_description": "test plant"}


def test_ratio_is_error_over_own_controller_and_over_the_best_own():
    errors = {
        "hybrid w=0.1 (source LSTM)": np.array([[2.0, 4.0], [3.0, 3.0], [10.0, 10.0]]),
        "K alone": np.array([[1.0, 1.0], [1.0, 1.0], [1.0, 1.0]]),
        "own LSTM": np.array([[2.0, 2.0], [2.0, 2.0], [2.0, 2.0]]),
        "own hybrid w=0.1": np.array([[1.0, 2.0], [2.0, 2.0], [4.0, 4.0]]),
    }
    s = summarise(_raw(errors))
    p = s["per_controller"]["hybrid w=0.1 (source LSTM)"]
    assert p["counterpart"] == "own hybrid w=0.1"
    # per robot over A: 2/1, 3/2, 10/4 -> median 2.0; at or below 1.5: the second robot
    assert p["ratio_family"]["A"]["median"] == pytest.approx(2.0)
    assert p["ratio_family"]["A"]["share_le_1.5"] == pytest.approx(1 / 3)
    # A+B: mean errors (3, 3, 10) over own hybrid's (1.5, 2, 4) -> 2, 1.5, 2.5
    assert p["ratio_family"]["A+B"]["median"] == pytest.approx(2.0)
    assert p["ratio_family"]["A+B"]["share_le_1.5"] == pytest.approx(1 / 3)
    assert p["ratio_family"]["A+B"]["p95"] == pytest.approx(np.percentile([2.0, 1.5, 2.5], 95))
    # best own of any family on A: min(2, 1) = 1, min(2, 2) = 2, min(2, 4) = 2
    assert p["ratio_best"]["A"]["median"] == pytest.approx(np.median([2.0, 1.5, 5.0]))
    k = s["per_controller"]["K alone"]
    assert k["counterpart"] is None and k["ratio_family"] is None
    assert s["best_shared"]["name"] == "K alone"
    assert s["specific"]["own LSTM"]["error_pct"]["A+B"] == pytest.approx(2.0)
    csv = rows_csv(_raw(errors)).splitlines()
    assert len(csv) == 1 + 3 * 2 * 4 and "variant2,2,2.0,A,hybrid w=0.1 (source LSTM),1,10.0000,2.5000,5.0000" in csv


def test_the_reports_sentences_follow_the_figures():
    base = {"own LSTM": np.full((4, 2), 2.0), "own hybrid w=0.1": np.full((4, 2), 2.0)}
    good = summarise(_raw({"hybrid w=0.1 (source LSTM)": np.full((4, 2), 2.2), **base}))
    bad = summarise(_raw({"hybrid w=0.1 (source LSTM)": np.full((4, 2), 4.0), **base}))
    text_good = interchange_markdown(_raw({"hybrid w=0.1 (source LSTM)": np.full((4, 2), 2.2), **base}), good)
    text_bad = interchange_markdown(_raw({"hybrid w=0.1 (source LSTM)": np.full((4, 2), 4.0), **base}), bad)
    assert "0.40 below 1.5" in text_good and "within 1.5 on 95 % of the robots" in text_good
    assert "0.50 above 1.5" in text_bad and "beyond 1.5 on 95 % of the robots" in text_bad


def test_parameter_distance_is_zero_at_the_source_and_grows_with_the_deviation():
    src = {"a": np.array(1.0), "b": np.array([2.0, 5.0])}
    robots = {"a": np.array([1.0, 1.1, 1.2, 0.9]), "b": np.array([[2.0, 5.0], [2.2, 5.0], [2.4, 5.0], [1.8, 5.0]])}
    d = parameter_distance(robots, src)
    assert d[0] == 0.0 and d[2] == pytest.approx(2 * d[1]) and d[3] == pytest.approx(d[1])


def test_a_robots_data_do_not_depend_on_its_chunk():
    import jaxsoft

    plant = jaxsoft.FourChamberRobot(period_s=0.3)
    robots = jax.tree_util.tree_map(np.asarray, jaxsoft.sample_variants(jax.random.PRNGKey(0), 3))
    a3, p3 = collect_robots(plant, robots, [1, 2, 3], 0, 1, 20, 0.1)
    one = jax.tree_util.tree_map(lambda x: x[2:], robots)
    a1, p1 = collect_robots(plant, one, [3], 0, 1, 20, 0.1)
    np.testing.assert_array_equal(a3[2], a1[0])
    np.testing.assert_allclose(p3[2], p1[0], rtol=1e-6, atol=1e-6)
    assert not np.allclose(a3[0], a3[1])


def test_config_errors_are_specific(tmp_path, capsys):
    with pytest.raises(ConfigError, match="'variants' must be an integer >= 1"):
        InterchangeConfig(variants=0)
    with pytest.raises(ConfigError, match="too few for windows"):
        InterchangeConfig(samples=200, pooled=(1, 64))
    with pytest.raises(ConfigError, match="window LSTM"):
        InterchangeConfig(lstm="gru-1-3-8-0.1")
    assert main(["interchange", "--plant-model", "elastic", "--out", str(tmp_path / "x")]) == 2
    assert "--plant-model must be one of" in capsys.readouterr().err
    assert main(["interchange", "--robot", str(tmp_path / "missing.json"), "--out", str(tmp_path / "x")]) == 2
    assert "no such file" in capsys.readouterr().err
    assert main(["interchange", "--pooled", "1,x", "--out", str(tmp_path / "x")]) == 2
    assert not (tmp_path / "x" / "chunks").exists()


TINY = dict(variants=3, samples=400, lstm="1-3-8-0.1", max_epochs=2, pooled=(1, 2), trials=1, n_targets=12,
            robot_chunk=2, run_chunk=16, finetune_steps=3, finetune_batch=2, finetune_ticks=8)


@pytest.mark.slow
def test_tiny_run_end_to_end_resumes_and_refuses_another_config(tmp_path):
    out = str(tmp_path / "ic")
    config = InterchangeConfig(**TINY)
    raw = run_interchange(config, out, log=lambda m: None)
    assert [r["id"] for r in raw["robots"]] == [0, 1, 2]
    assert sorted(os.listdir(os.path.join(out, "chunks"))) == ["chunk0000.json", "chunk0001.json"]
    names = set(raw["shared"]) | set(raw["specific"])
    assert names == set(raw["robots"][0]["errors"])
    assert {"hybrid w=0.1 (source LSTM)", "LSTM pooled M=2", "GRU + K w=0.1 (source GRU)", "own GRU + K w=0.1",
            "ARX alone", "LSTM fine-tuned (source)", "adaptive hybrid (fine-tuned LSTM)", "own ARX"} <= names
    # each robot's own ARX: the least squares of its own data, kept per chunk with an index
    arx = json.loads(open(os.path.join(out, "networks", "own_arx_chunk0001.json")).read())
    assert [e["robot"] for e in arx["index"]] == ["variant2"] and np.asarray(arx["theta"]).shape == (1, 5, 2)
    assert summarise(raw)["per_controller"]["ARX alone"]["counterpart"] == "own ARX"
    for r in raw["robots"]:
        for name, by_traj in r["errors"].items():
            assert all(np.isfinite(v) and v > 0 for t in ("A", "B") for v in by_traj[t]), (name, by_traj)
    # the own networks' index: each robot's test error, as the rows carry it
    from jaxsoft.learn._checkpoint import load_population_checkpoint

    # the fine-tuned network: the source's, its weights moved by the fine-tune and its normalisation kept
    _, shared, sindex, _ = load_population_checkpoint(os.path.join(out, "networks", "shared_lstm.msgpack"))
    names_idx = [e["name"] for e in sindex]
    assert names_idx[0] == "source" and names_idx[-1] == "fine-tuned" and len(names_idx) == 4
    ft = sindex[-1]
    assert ft["finetune_steps"] == 3 and ft["pool"] == 2 and np.isfinite(ft["loss_last"])
    np.testing.assert_array_equal(shared.norm.pos_mean[0], shared.norm.pos_mean[-1])
    w_src, w_ft = (jax.tree_util.tree_leaves(jax.tree_util.tree_map(lambda x, i=i: x[i], shared.variables))
                   for i in (0, -1))
    assert any(not np.array_equal(a, b) for a, b in zip(w_src, w_ft))
    assert summarise(raw)["per_controller"]["LSTM fine-tuned (source)"]["counterpart"] == "own LSTM"
    _, params, index, _ = load_population_checkpoint(os.path.join(out, "networks", "own_lstm_chunk0001.msgpack"))
    assert [e["robot"] for e in index] == ["variant2"] and params.norm.pos_mean.shape == (1, 2)
    assert index[0]["test_error_pct"] == pytest.approx(raw["robots"][2]["own_lstm_test_error_pct"], abs=1e-4)
    s = summarise(raw)
    assert s["robots"] == 3 and 0 < s["per_controller"]["K alone"]["error_pct"]["A+B"] < 100
    # resumed: nothing is recomputed, the same numbers come back
    stamp = os.path.getmtime(os.path.join(out, "chunks", "chunk0001.json"))
    msgs = []
    again = run_interchange(config, out, log=msgs.append)
    assert again["robots"] == raw["robots"] and any("resumed" in m for m in msgs)
    assert os.path.getmtime(os.path.join(out, "chunks", "chunk0001.json")) == stamp
    with pytest.raises(ConfigError, match="samples: 400 there, 500 now"):
        run_interchange(InterchangeConfig(**{**TINY, "samples": 500}), out)
    json.dumps(s)


def test_a_robot_file_is_the_source_of_its_own_population(tmp_path):
    """``--robot twin.json``: the file's robot is the source, the population is drawn around it, in its own
    plant (three actions here) and working space; the networks and the online models take its sizes."""
    import jaxsoft
    from jaxsoft.studies.interchange._study import setup

    robot = tmp_path / "arm3.json"
    jaxsoft.save_robot(robot, jaxsoft.nominal_robot(3), name="arm3", layout=jaxsoft.ChamberLayout.evenly(3),
                       workspace={"side": 40.0, "centre": [1.0, -2.0]})
    s = setup(InterchangeConfig(plant=str(robot), variants=4, samples=400, lstm="1-3-8-0.1", pooled=(1, 2),
                                n_targets=10))
    assert s.source_name == "arm3" and s.names == tuple(f"variant{i}" for i in range(4))
    assert np.shape(s.robots.chamber_gain) == (4, 3) and np.shape(s.pool.chamber_gain) == (2, 3)
    assert s.lstm_cfg.act_dim == 3 and s.gru_cfg.cell == "gru" and s.entry.workspace == 40.0
    assert s.targets.shape == (2, 10, 2) and np.all(s.distance > 0)
    # the pooled data's robots are drawn apart from the evaluated ones
    assert not np.allclose(np.asarray(s.pool.chamber_gain[0]), np.asarray(s.robots.chamber_gain[0]))

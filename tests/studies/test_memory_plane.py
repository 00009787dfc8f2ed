"""The memory plane (``jaxsoft memory-plane``): the two physics knobs, the configuration, the report's figures
and sentences from made-up errors, and the whole protocol at smoke size (fingerprints, LSTMs, w grid,
adaptive hybrid, resume)."""

import json

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import jaxsoft
from jaxsoft import ConfigError, ParameterError
from jaxsoft.cli import main
from jaxsoft.studies.memory_plane import MemoryPlaneConfig, REAL_ROBOTS, plane_markdown, run_memory_plane, summarise


# --- the physics knobs ---------------------------------------------------------------------------------


def test_scale_line_scales_the_lines_time_constants_and_nothing_else():
    robot = jaxsoft.named_robot("alpha0")
    slow = jaxsoft.scale_line(robot, 2.5)
    assert float(slow.line_tau_s) == pytest.approx(2.5 * float(robot.line_tau_s))
    np.testing.assert_allclose(slow.chamber_tau_s, 2.5 * np.asarray(robot.chamber_tau_s), rtol=1e-6)
    for name in robot._fields:
        if name not in ("line_tau_s", "chamber_tau_s"):
            np.testing.assert_array_equal(getattr(slow, name), getattr(robot, name), err_msg=name)
    # a population, one scale per robot, under vmap-friendly broadcasting and under jit
    pop = jaxsoft.sample_variants(jax.random.PRNGKey(0), 3)
    s = jnp.asarray([0.5, 1.0, 4.0])
    out = jax.jit(jaxsoft.scale_line)(pop, s)
    np.testing.assert_allclose(out.line_tau_s, s * pop.line_tau_s, rtol=1e-6)
    np.testing.assert_allclose(out.chamber_tau_s, s[:, None] * pop.chamber_tau_s, rtol=1e-6)
    for bad in (0.0, -1.0, float("nan")):
        with pytest.raises(ParameterError, match="line time scale"):
            jaxsoft.scale_line(robot, bad)


def test_scale_relaxation_scales_the_relaxing_stiffness_and_keeps_the_friction():
    robot = jaxsoft.named_robot("alpha0")
    share = float(jaxsoft.relaxation_share(robot))
    assert 0.2 < share < 0.6
    elastic = jaxsoft.scale_relaxation(robot, 0.0)
    assert float(elastic.relaxed_ratio) == 1.0 and float(elastic.prony3_ratio) == 0.0
    assert float(jaxsoft.relaxation_share(elastic)) == 0.0
    assert float(elastic.friction_moment) == float(robot.friction_moment)  # friction is not relaxation
    np.testing.assert_array_equal(elastic.prony_tau_s, robot.prony_tau_s)
    same = jaxsoft.scale_relaxation(robot, 1.0)
    assert float(same.relaxed_ratio) == pytest.approx(float(robot.relaxed_ratio), rel=1e-6)
    shares = [float(jaxsoft.relaxation_share(jaxsoft.scale_relaxation(robot, r))) for r in (0.5, 1.0, 2.0, 4.0)]
    assert shares == sorted(shares) and shares[1] == pytest.approx(share, rel=1e-5)
    # r scales the relaxing stiffness (in units of the relaxed one): 1/share - 1 = 1 / (r * relaxing)
    relaxing = 1 / float(robot.relaxed_ratio) - 1 + float(robot.prony3_ratio)
    assert shares[2] == pytest.approx(2 * relaxing / (1 + 2 * relaxing), rel=1e-5)
    with pytest.raises(ParameterError, match="relaxation scale"):
        jaxsoft.scale_relaxation(robot, -0.5)


# --- the configuration ---------------------------------------------------------------------------------


def test_config_defaults_are_the_issues_plane_and_bad_fields_are_named():
    c = MemoryPlaneConfig()
    assert len(c.line_scales) >= 5 and len(c.relaxation_scales) >= 5 and c.variants == 64
    assert c.weights == tuple(np.round(np.linspace(0, 1, 11), 6)) and c.trajectories == ("A", "B")
    assert len(c.cells) == 25 and c.cells[0] == (c.line_scales[0], c.relaxation_scales[0])
    assert 1.0 in c.line_scales and 1.0 in c.relaxation_scales  # the default robot itself is a cell
    for bad, field in ((dict(weights=(0.1, 0.5)), "weights"), (dict(weights=(0.0, 0.5)), "weights"),
                       (dict(line_scales=(0.0, 1.0)), "line_scales"), (dict(relaxation_scales=(1.0, 1.0)),
                                                                       "relaxation_scales"),
                       (dict(variants=0), "variants"), (dict(lstm="gru-4-10-128-0.1"), "lstm"),
                       (dict(samples=20), "samples"), (dict(trajectories=()), "trajectories")):
        with pytest.raises(ConfigError, match=field):
            MemoryPlaneConfig(**bad)


def test_the_plane_needs_the_line_model(tmp_path):
    with pytest.raises(ConfigError, match="line model"):
        run_memory_plane(MemoryPlaneConfig(plant="four_chamber_memory", quick=True), str(tmp_path / "m"))


@pytest.mark.parametrize("argv, message", [
    (["--line-scales", "0,1"], "--line-scales"),
    (["--relaxation-scales=-1,1"], "--relaxation-scales"),
    (["--w", "0.1,0.5"], "weights"),
    (["--robot", "no_such_twin.json"], "no such file"),
])
def test_cli_refuses_bad_flags_before_any_work(tmp_path, capsys, argv, message):
    out = tmp_path / "plane"
    assert main(["memory-plane", "--quick", "--out", str(out), *argv]) != 0
    assert message in capsys.readouterr().err
    assert not (out / "cells.json").exists()


# --- the report from made-up errors ----------------------------------------------------------------------


def _raw(errors_w, errors_ad, prints, weights=(0.0, 0.1, 0.5, 1.0)):
    cells = []
    for i, ((s, r), ew, ea, fp) in enumerate(zip(((0.5, 0.0), (0.5, 1.0), (2.0, 0.0), (2.0, 1.0)), errors_w,
                                                 errors_ad, prints)):
        cells.append({"cell": i, "label": f"s={s:g} r={r:g}", "line_scale": s, "relaxation_scale": r,
                      "line_tau_s": 0.8 * s, "relaxation_share": 0.3 * r, "lstm_test_error_pct": 1.0,
                      "fingerprint": dict(zip(("share_lag0", "share_lags_0_3", "share_beyond"), fp),
                                          cubic_residual_pct=8.0, half_lag_s=0.3, arx_free_run_pct=9.0),
                      "errors_w": ew, "errors_adaptive": ea, "time_s": 1.0, "checkpoint": "x"})
    return {"config": {"weights": list(weights), "trajectories": ["A", "B"], "line_scales": [0.5, 2.0],
                       "relaxation_scales": [0.0, 1.0]},
            "cells": cells, "source": "alpha0", "plant": "four_chamber"}


def _flat(v_by_w, n=2):
    """``n`` variants with the same errors, both trajectories equal: (n, NW, 2)."""
    return [[[v, v] for v in v_by_w] for _ in range(n)]


def test_summary_figures_sentences_and_real_robot_places_follow_the_numbers():
    # cell 0: K alone best (best w = 1); cell 1: the LSTM alone beats K; cells 2, 3: a blend is best
    ew = [_flat([5.0, 4.0, 3.0, 2.0]), _flat([1.0, 1.5, 1.8, 2.0]), _flat([4.0, 2.0, 1.0, 2.0]),
          _flat([4.0, 3.0, 0.5, 2.0])]
    ea = [[[2.1, 2.1]] * 2, [[1.2, 1.2]] * 2, [[1.5, 1.5]] * 2, [[2.5, 2.5]] * 2]
    sorolex = [np.mean(REAL_ROBOTS["SoRoLEX arm"][k]) for k in ("share_lag0", "share_lags_0_3", "share_beyond")]
    prints = [(0.8, 0.9, 0.05), tuple(sorolex), (0.1, 0.5, 0.2), (0.07, 0.48, 0.24)]
    sm = summarise(_raw(ew, ea, prints))
    c = {x["label"]: x for x in sm["cells"]}
    assert c["s=0.5 r=0"]["best_w"] == 1.0 and c["s=0.5 r=0"]["error_pct"]["K alone"] == 2.0
    assert c["s=0.5 r=1"]["error_pct"]["LSTM alone"] == 1.0 and c["s=0.5 r=1"]["best_w"] == 0.0
    assert c["s=2 r=1"]["best_w"] == 0.5 and c["s=2 r=1"]["k_over_best"] == pytest.approx(4.0)
    assert c["s=2 r=0"]["error_pct"]["paper's w=0.1"] == 2.0 and c["s=2 r=0"]["error_pct"]["adaptive hybrid"] == 1.5
    a = sm["answers"]
    assert a["lstm_alone_beats_k"] == ["s=0.5 r=1"]
    assert a["best_w_below_1"] == ["s=0.5 r=1", "s=2 r=0", "s=2 r=1"]
    assert a["adaptive_beats_k"] == ["s=0.5 r=1", "s=2 r=0"]
    assert a["adaptive_beats_best_fixed"] == []  # 2.1 > 2.0, 1.2 > 1.0, 1.5 > 1.0, 2.5 > 0.5
    assert a["largest_gain_of_the_blend"]["label"] == "s=2 r=1"
    places = sm["real_robots"]
    assert places["SoRoLEX arm"]["nearest_cell"] == 1 and places["SoRoLEX arm"]["inside_ranges"]
    assert places["paper group's four-chamber robot"]["nearest_cell"] == 3
    text = plane_markdown(sm)
    assert "The LSTM alone beats K alone in 1 of 4 cells (s=0.5 r=1)." in text
    assert "The adaptive hybrid beats K alone in 2 of 4 cells." in text
    assert "The adaptive hybrid beats the best fixed w in 0 of 4 cells." in text
    assert "the LSTM alone's error is 0.50 to 2.50 times K alone's." in text
    # the opposite numbers give the opposite sentence
    ew2 = [_flat([5.0, 4.0, 3.0, 2.0])] * 4
    text2 = plane_markdown(summarise(_raw(ew2, [[[3.0, 3.0]] * 2] * 4, prints)))
    assert "The LSTM alone beats K alone in 0 of 4 cells." in text2
    assert "beats K alone in 0 of 4 cells; K alone is the best fixed controller everywhere else." in text2
    assert "The adaptive hybrid beats the best fixed w in 0 of 4 cells." in text2
    text3 = plane_markdown(summarise(_raw(ew2, [[[1.0, 1.0]] * 2] * 4, prints)))
    assert "The adaptive hybrid beats the best fixed w in 4 of 4 cells." in text3


def test_diverged_variants_are_counted_and_left_out_of_the_means():
    ew = [_flat([5.0, 4.0, 3.0, 2.0]) for _ in range(4)]
    ew[0][1][2][0] = float("nan")  # cell 0, variant 1, w = 0.5, trajectory A
    ea = [[[2.0, 2.0], [float("inf"), 2.0]]] + [[[2.0, 2.0]] * 2] * 3
    sm = summarise(_raw(ew, ea, [(0.1, 0.5, 0.2)] * 4))
    c0 = sm["cells"][0]
    assert c0["variants_finite"] == 1 and c0["variants_nonfinite_somewhere"] == 1
    assert c0["error_pct"]["K alone"] == 2.0 and np.isfinite(c0["error_pct"]["adaptive hybrid"])
    ew_all = [[[[float("nan")] * 2] * 4] * 2] + ew[1:]
    sm2 = summarise(_raw(ew_all, [[[2.0, 2.0]] * 2] * 4, [(0.1, 0.5, 0.2)] * 4))
    assert sm2["cells"][0]["error_pct"]["K alone"] is None and sm2["answers"]["cells_with_finite_runs"] == 3
    assert "| - |" in plane_markdown(sm2)


# --- the protocol end to end -----------------------------------------------------------------------------


@pytest.mark.slow
def test_smoke_plane_end_to_end_resumes_and_refuses_another_configuration(tmp_path):
    c = MemoryPlaneConfig(quick=True, line_scales=(0.25, 2.0), relaxation_scales=(0.0, 2.0), variants=2,
                          samples=600, lstm="1-4-16-0.1", max_epochs=3, weights=(0.0, 0.5, 1.0), n_targets=40,
                          trajectories=("A",), fingerprint_samples=800)
    out = tmp_path / "plane"
    raw = run_memory_plane(c, str(out), log=lambda m: None)
    cells = {(x["line_scale"], x["relaxation_scale"]): x for x in raw["cells"]}
    assert len(cells) == 4
    for x in raw["cells"]:
        assert np.asarray(x["errors_w"]).shape == (2, 3, 1) and np.asarray(x["errors_adaptive"]).shape == (2, 1)
        assert np.all(np.isfinite(x["errors_w"])) and np.all(np.asarray(x["errors_w"]) > 0)
        assert np.isfinite(x["lstm_test_error_pct"]) and (out / x["checkpoint"]).is_file()
    # the physics shows in the fingerprints: a slower line answers less within the period an action is applied,
    # and an elastic body leaves less of the response beyond ten periods than a strongly relaxing one
    for r in (0.0, 2.0):
        assert cells[(0.25, r)]["fingerprint"]["share_lag0"] > cells[(2.0, r)]["fingerprint"]["share_lag0"] + 0.05
    for s in (0.25, 2.0):
        assert cells[(s, 2.0)]["fingerprint"]["share_beyond"] > cells[(s, 0.0)]["fingerprint"]["share_beyond"]
    assert cells[(2.0, 0.0)]["line_tau_s"] == pytest.approx(8 * cells[(0.25, 0.0)]["line_tau_s"], rel=1e-5)
    # a cell's checkpoint is an ordinary one
    cfg, _, extra = jaxsoft.load_checkpoint(out / raw["cells"][3]["checkpoint"])
    assert cfg.label == "1-4-16-0.1" and extra["line_scale"] == 2.0 and extra["relaxation_scale"] == 2.0
    # resume: nothing is recomputed, the same numbers come back
    logs = []
    again = run_memory_plane(c, str(out), log=logs.append)
    assert any("resumed" in m for m in logs) and not any("cell " in m for m in logs)
    assert [x["errors_w"] for x in again["cells"]] == [x["errors_w"] for x in raw["cells"]]
    with pytest.raises(ConfigError, match="variants: 2 there, 3 now"):
        run_memory_plane(MemoryPlaneConfig(**{**c.to_dict(), "variants": 3}), str(out))
    # more variants and another w grid over the same networks: nothing is trained, the networks are the first run's
    bigger = MemoryPlaneConfig(**{**c.to_dict(), "variants": 3, "weights": (0.0, 1.0)})
    logs = []
    more = run_memory_plane(bigger, str(tmp_path / "bigger"), networks_from=str(out), log=logs.append)
    assert any("taken from" in m for m in logs) and not any("trained" in m for m in logs)
    assert [x["lstm_test_error_pct"] for x in more["cells"]] == [x["lstm_test_error_pct"] for x in raw["cells"]]
    assert all(np.asarray(x["errors_w"]).shape == (3, 2, 1) for x in more["cells"])
    taken = jaxsoft.load_checkpoint(tmp_path / "bigger" / more["cells"][3]["checkpoint"])[1]
    first = jaxsoft.load_checkpoint(out / raw["cells"][3]["checkpoint"])[1]
    for a, b in zip(jax.tree_util.tree_leaves(taken), jax.tree_util.tree_leaves(first)):
        np.testing.assert_array_equal(np.asarray(a), np.asarray(b))
    with pytest.raises(ConfigError, match="samples: 600 there, 700 now"):
        run_memory_plane(MemoryPlaneConfig(**{**bigger.to_dict(), "samples": 700}), str(tmp_path / "other"),
                         networks_from=str(out))
    with pytest.raises(ConfigError, match="no memory-plane run there"):
        run_memory_plane(bigger, str(tmp_path / "other2"), networks_from=str(tmp_path / "nothing"))
    from jaxsoft.studies.memory_plane import write_outputs

    res = write_outputs(again, str(out))
    doc = json.loads((out / "memory_plane.json").read_text())
    assert doc["summary"]["answers"]["cells"] == 4 and (out / "memory_plane.png").stat().st_size > 10000
    k = doc["summary"]["cells"][0]["error_pct"]["K alone"]
    assert k == pytest.approx(float(np.mean(np.asarray(raw["cells"][0]["errors_w"])[:, 2])))
    assert res["files"]["markdown"].endswith("memory_plane.md")

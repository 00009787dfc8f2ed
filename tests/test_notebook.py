import json
from pathlib import Path

import nbformat
import numpy as np
import pytest
from nbclient import NotebookClient
from _sweep_helpers import tiny_sweep_dir

NOTEBOOK = Path(__file__).resolve().parent.parent / "notebooks" / "analysis.ipynb"


def _execute(results: Path, figures: Path, monkeypatch, n_images: int = 3) -> dict:
    figures.mkdir(parents=True, exist_ok=True)
    monkeypatch.setenv("JAXSOFT_RESULTS", str(results))
    monkeypatch.setenv("JAXSOFT_FIGURES", str(figures))
    nb = nbformat.read(NOTEBOOK, as_version=4)
    NotebookClient(nb, timeout=300, kernel_name="python3", resources={"metadata": {"path": str(figures)}}).execute()
    errors = [o for c in nb.cells if c.cell_type == "code" for o in c.outputs if o.output_type == "error"]
    assert not errors
    images = [o for c in nb.cells if c.cell_type == "code" for o in c.outputs if "image/png" in o.get("data", {})]
    assert len(images) == n_images  # the figures are shown inline (the rod study's only where there is one)
    for name in ("error_vs_w.png", "error_material_plane.png", "best_w_distribution.png"):
        assert (figures / name).stat().st_size > 5000, name
    return json.loads((figures / "analysis_summary.json").read_text())


@pytest.mark.slow
def test_notebook_on_a_sweep_output_agrees_with_the_sweep_summary(tmp_path_factory, tmp_path, monkeypatch):
    sweep = tiny_sweep_dir(tmp_path_factory)
    got = _execute(sweep, tmp_path, monkeypatch)
    ref = json.loads((sweep / "summary.json").read_text())
    assert got["kind"] == "sweep" and got["variants"] == ref["n_variants"] and got["weights"] == ref["weights"]
    assert got["elastica_study"] is None and got["streaming"] is None  # neither study in a sweep folder
    assert got["identify"] is None and got["memory_fingerprints"] is None and got["interchange"] is None
    assert got["memory_plane"] is None and got["plant_models"] is None
    for g, s in ref["populations"].items():
        assert got["best_w_of_population"][g] == s["best_w_of_population"]
        assert {f"{float(k):g}": v for k, v in got["best_w_counts"][g].items()} == s["best_w_per_variant_counts"]
        np.testing.assert_allclose(list(got["error_vs_w"][g].values()), s["error_mean_pct_by_w"], atol=2e-3)


def _fake_reproduce(out: Path) -> None:
    """The stage files of ``jaxsoft reproduce`` that the notebook reads (their layout as written by
    jaxsoft.studies.reproduce): Table 2 per robot and the simulation study per arm."""
    (out / "stages").mkdir(parents=True)
    st = lambda m: {"mean": m, "std": m / 2, "n_steps": 400}
    per_robot = {"alpha0-LSTM": {"A": st(3.0), "B": st(3.2)},
                 "alpha1-LSTM": {"A": st(4.0), "B": st(4.4)}, "alpha1-Hybrid w=0.1": {"A": st(3.5), "B": st(3.3)},
                 "beta3-LSTM": {"A": st(11.0), "B": st(10.0)}, "beta3-Hybrid w=0.1": {"A": st(8.0), "B": st(7.0)},
                 "beta3-Hybrid w=0.5": {"A": st(5.0), "B": st(6.0)}}
    (out / "stages" / "table2.json").write_text(json.dumps({"stage": "table2", "result": {"per_robot": per_robot}}))
    arms = [{"E_pa": e, "nu": nu, "Hybrid": st(2.0 + e / 1e4), "CC": st(3.0), "LSTM": st(4.0 + nu)}
            for e in (5e3, 15e3) for nu in (0.25, 0.75)]
    (out / "stages" / "sim_study.json").write_text(json.dumps({"stage": "sim_study", "result": {"per_arm": arms}}))
    t2 = lambda a, b: {"alpha0-LSTM": {"A": st(a), "B": st(a + 0.5)}, "beta*-Hybrid": {"A": st(b), "B": st(b + 0.5)}}  # noqa: E731
    (out / "results.json").write_text(json.dumps({
        "plants": {"line": {"table2": t2(1.5, 2.0)}, "quasi_static": {"table2": t2(1.0, 6.0)}},
        "side_by_side": {"sentences": {"table2": {"line": "the hybrid lowers it", "quasi_static": "it does too"}}}}))
    rods = [{"E_pa": e, "nu": nu, "Hybrid": st(2.0), "CC": st(3.0 + nu), "Adaptive": st(1.5)}
            for e in (5e3, 15e3) for nu in (0.25, 0.75)]
    fid = [{"analytic_base": 5.0, "analytic_midpoint": 3.0, "fitted": 1.0 + i} for i in range(4)]
    rod_study = {"study": {"Hybrid": st(2.0), "CC": st(3.5), "Adaptive": st(1.5), "per_arm": rods},
                 "fidelity": {"per_arm": fid, "summary": {"analytic_base": {"mean": 5.0}, "analytic_midpoint": {"mean": 3.0},
                                                           "fitted": {"mean": 2.5}}}}
    (out / "stages" / "elastica_study.json").write_text(json.dumps({"stage": "elastica_study", "result": rod_study}))
    cl = lambda base: {k: st(base + i) for i, k in enumerate(  # noqa: E731
        ("named/lstm", "named/hybrid_w0.1", "variants/lstm", "variants/hybrid_w0.1"))}
    models = {"window": {"label": "4-10-128-0.1", "test_error_pct": 0.74, "closed_loop_error_pct": cl(1.0),
                         "hybrid_robot_steps_per_s": 9000.0, "throughput_batch": 256},
              "streaming": {"label": "stream-4-10-128-0.1", "test_error_pct": 1.13, "closed_loop_error_pct": cl(3.0),
                            "hybrid_robot_steps_per_s": 18000.0, "throughput_batch": 256}}
    (out / "streaming.json").write_text(json.dumps({"benchmark": "window_vs_streaming_lstm", "models": models}))
    (out / "identify").mkdir()
    pe = lambda f, k: {"free_run_pct": f, "k_step_pct": k}  # noqa: E731
    fir = lambda s: {"fir": {"shares": s}}  # noqa: E731
    (out / "identify" / "identify.json").write_text(json.dumps({  # the keys jaxsoft identify writes
        "prediction": {"twin": pe(1.5, 1.0), "lstm": pe(2.0, 1.2), "arx": pe(4.0, 2.0), "cubic": pe(3.5, 3.5)},
        "fit": {"config": {"k_step": 5}}, "non_identifiable": ["valve_conductance"],
        "fingerprints": {"data": fir([0.7, 0.1, 0.2]), "twin": fir([0.72, 0.1, 0.18])}}))
    banded = lambda lag0, beyond: {"share_lag0": lag0, "share_lags_0_3": 0.5, "share_beyond": beyond,  # noqa: E731
                                   "cubic_residual_pct": 9.0, "shares": [lag0, 0.2, 0.3 - beyond, beyond]}
    cal = lambda model, lag0, beyond: {"model": model, "fingerprint": {"alpha0_banded": banded(lag0, beyond)}}  # noqa: E731
    (out / "stages" / "calibration.json").write_text(json.dumps({"stage": "calibration",
                                                                 "result": cal("line", 0.13, 0.25)}))
    (out / "quasi_static" / "stages").mkdir(parents=True)
    (out / "quasi_static" / "stages" / "calibration.json").write_text(
        json.dumps({"stage": "calibration", "result": cal("quasi_static", 0.9, 0.01)}))
    (out / "calibration_memory.json").write_text(json.dumps(cal("memory", 0.8, 0.1)))  # jaxsoft calibrate --json
    _fake_interchange(out / "interchange")
    _fake_memory_plane(out / "memory_plane")


def _fake_memory_plane(folder: Path) -> dict:
    """A memory-plane study's products (written by the study's own writer) from made-up errors of a 2 x 2
    plane of 3 variants, one of them diverged in one cell."""
    from jaxsoft.studies.memory_plane import write_outputs

    rng = np.random.default_rng(1)
    weights = [0.0, 0.5, 1.0]
    cells = []
    for i, (s, r) in enumerate(((0.5, 0.0), (0.5, 1.0), (2.0, 0.0), (2.0, 1.0))):
        ew = rng.uniform(1, 5, size=(3, 3, 2))
        if i == 2:
            ew[1, 0, 0] = np.nan
        cells.append({"cell": i, "label": f"s={s:g} r={r:g}", "line_scale": s, "relaxation_scale": r,
                      "line_tau_s": 0.8 * s, "relaxation_share": 0.37 * r, "lstm_test_error_pct": 1.5,
                      "fingerprint": {"share_lag0": 0.5 / (1 + 4 * s), "share_lags_0_3": 0.5, "share_beyond": 0.1 + 0.1 * r,
                                      "cubic_residual_pct": 8.0, "half_lag_s": 0.6, "arx_free_run_pct": 3.0},
                      "errors_w": ew.tolist(), "errors_adaptive": rng.uniform(1, 5, size=(3, 2)).tolist(),
                      "time_s": 1.0, "checkpoint": f"networks/cell{i:04d}.msgpack"})
    raw = {"config": {"weights": weights, "trajectories": ["A", "B"], "line_scales": [0.5, 2.0],
                      "relaxation_scales": [0.0, 1.0]},
           "cells": cells, "source": "alpha0", "plant": "four_chamber", "time": {}}
    folder.mkdir(parents=True)
    return write_outputs(raw, str(folder), plot=False)


def _fake_interchange(folder: Path) -> dict:
    """An interchange study's products (written by the study's own writer) from made-up errors of 5 robots."""
    from jaxsoft.studies.interchange import write_outputs

    rng = np.random.default_rng(0)
    names = ["hybrid w=0.1 (source LSTM)", "K alone", "own LSTM", "own hybrid w=0.1"]
    robots = [{"id": i, "robot": f"variant{i}", "distance": float(i) / 2,
               "errors": {n: {t: [float(rng.uniform(1, 4))] for t in ("A", "B")} for n in names}} for i in range(5)]
    raw = {"config": {"trajectories": ["A", "B"], "samples": 100, "lstm": "1-3-8-0.1", "trials": 1, "n_targets": 10},
           "shared": names[:2], "specific": names[2:], "robots": robots, "source": "alpha0", "plant": "four_chamber",
           "plant_description": "test plant", "time": {}, "shared_networks": {}}
    folder.mkdir(parents=True)
    return write_outputs(raw, str(folder), plot=False)


@pytest.mark.slow
def test_notebook_on_a_reproduce_output(tmp_path, monkeypatch):
    _fake_reproduce(tmp_path / "repro")
    got = _execute(tmp_path / "repro", tmp_path / "fig", monkeypatch, n_images=10)
    assert got["plant_models"] == {"line": {"A": {"alpha0-LSTM": 1.5, "beta*-Hybrid": 2.0},
                                            "B": {"alpha0-LSTM": 2.0, "beta*-Hybrid": 2.5}},
                                   "quasi_static": {"A": {"alpha0-LSTM": 1.0, "beta*-Hybrid": 6.0},
                                                    "B": {"alpha0-LSTM": 1.5, "beta*-Hybrid": 6.5}}}
    assert (tmp_path / "fig" / "plant_models_table2.png").stat().st_size > 5000
    plane = json.loads((tmp_path / "repro" / "memory_plane" / "memory_plane.json").read_text())["summary"]
    want = {x["label"]: {"k_over_best": pytest.approx(x["k_over_best"]), "best_w": x["best_w"]} for x in plane["cells"]}
    assert got["memory_plane"] == want and len(want) == 4
    assert plane["cells"][2]["variants_finite"] == 2  # the diverged variant is left out in both
    assert (tmp_path / "fig" / "memory_plane.png").stat().st_size > 5000
    ref = json.loads((tmp_path / "repro" / "interchange" / "interchange.json").read_text())["summary"]
    for name, stats in got["interchange"].items():
        want = ref["per_controller"][name]["ratio_best"]["A+B"]
        # robots.csv carries the errors to 4 decimals
        assert stats == {k: pytest.approx(want[k], rel=1e-4) for k in ("median", "p95", "share_le_1.5")}, name
    assert set(got["interchange"]) == {"hybrid w=0.1 (source LSTM)", "K alone"}
    assert (tmp_path / "fig" / "interchange.png").stat().st_size > 5000
    assert got["memory_fingerprints"] == {
        "line": {"share_lag0": 0.13, "share_lags_0_3": 0.5, "share_beyond": 0.25, "cubic_residual_pct": 9.0},
        "quasi_static": {"share_lag0": 0.9, "share_lags_0_3": 0.5, "share_beyond": 0.01, "cubic_residual_pct": 9.0},
        "memory": {"share_lag0": 0.8, "share_lags_0_3": 0.5, "share_beyond": 0.1, "cubic_residual_pct": 9.0}}
    assert (tmp_path / "fig" / "memory_fingerprints.png").stat().st_size > 5000
    assert got["identify"]["prediction"]["twin"] == {"free_run_pct": 1.5, "k_step_pct": 1.0}
    assert got["identify"]["non_identifiable"] == ["valve_conductance"]
    assert (tmp_path / "fig" / "identify.png").stat().st_size > 5000
    assert got["streaming"]["window"] == {"test_error_pct": 0.74, "hybrid_robot_steps_per_s": 9000.0,
                                          "named/lstm": 1.0, "named/hybrid_w0.1": 2.0, "variants/lstm": 3.0,
                                          "variants/hybrid_w0.1": 4.0}
    assert got["streaming"]["streaming"]["named/lstm"] == 3.0
    assert (tmp_path / "fig" / "streaming.png").stat().st_size > 5000
    assert got["kind"] == "reproduce" and got["weights"] == [0.0, 0.1, 0.5]
    assert got["elastica_study"] == {"Hybrid": 2.0, "CC": 3.5, "Adaptive": 1.5,
                                     "fidelity_mean": {"analytic_base": 5.0, "analytic_midpoint": 3.0, "fitted": 2.5}}
    assert (tmp_path / "fig" / "elastica_study.png").stat().st_size > 5000
    assert got["best_w_of_population"] == {"alpha": 0.1, "beta": 0.5, "arm": 0.1}
    assert got["best_w_counts"]["arm"] == {"0.0": 0, "0.1": 4, "0.5": 0}
    # alpha0 ran only the LSTM, alpha1 both: alpha1's mean error at w = 0.1 is (3.5 + 3.3) / 2
    assert got["error_vs_w"]["alpha"] == {"0.0": pytest.approx((3.1 + 4.2) / 2), "0.1": pytest.approx(3.4)}

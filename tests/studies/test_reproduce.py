"""``jaxsoft reproduce --quick`` end to end: results.json layout with finite values, report, figures,
the stage cache, and user errors."""

import json
import math
import time

import numpy as np
import pytest

import jaxsoft
from jaxsoft.cli import main

TABLE2_ROWS = ("alpha0-LSTM", "alpha*-LSTM", "alpha*-Hybrid", "beta*-LSTM", "beta*-Hybrid")
#: The paper's stages and those beyond it, on both plant models (the default is the paper's on one model).
QUICK_ARGS = ("--quick", "--beyond", "--plant-models", "memory,quasi_static")
TABLE3_ROWS = tuple(f"{g}-{s}" for g in ("alpha*", "beta*") for s in ("4Hz", "2.5Hz", "300 steps", "500 steps"))


def _finite_ms(d):
    return set(d) >= {"mean", "std"} and math.isfinite(d["mean"]) and math.isfinite(d["std"]) and d["std"] >= 0


@pytest.fixture(scope="module")
def quick_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("reproduce")
    t0 = time.perf_counter()
    rc = main(["reproduce", *QUICK_ARGS, "--out", str(out)])
    return out, rc, time.perf_counter() - t0


@pytest.mark.slow
def test_quick_results_json_layout(quick_run):
    out, rc, _ = quick_run
    assert rc == 0
    r = json.loads((out / "results.json").read_text())
    for row in TABLE2_ROWS:
        for traj in ("A", "B"):
            assert _finite_ms(r["table2"][row][traj]), (row, traj)
    for row in TABLE3_ROWS:
        for traj in ("A", "B"):
            assert _finite_ms(r["table3"][row][traj]), (row, traj)
    assert set(r["table4"]) == {"100", "200", "300", "350"}
    assert all(_finite_ms(v) for v in r["table4"].values())
    assert set(r["table1"]) == set(r["config"]["table1_configs"]) and len(r["table1"]) == 5
    assert all(_finite_ms(v) for v in r["table1"].values())
    for k in ("alpha_vs_alpha0_mm", "beta_vs_alpha0_mm"):
        assert math.isfinite(r["fig5b"][k]) and r["fig5b"][k] > 0
    assert _finite_ms(r["sim_study"]["Hybrid"]) and _finite_ms(r["sim_study"]["CC"])  # the study always runs
    for stage in ("collect", "train", "fig5b", "table1", "table2", "table3", "table4", "sim_study", "total"):
        assert math.isfinite(r["timing_s"][stage]) and r["timing_s"][stage] >= 0
    # both plant models, each with every table; the main one's figures are the top-level ones
    assert r["plant_models"] == ["memory", "quasi_static"]
    # the studies beyond the paper say why they did not run in --quick, and which command runs them
    assert r["beyond"]["controllers"] == {"available": False, "reason": "not run in --quick (minutes of work): run "
                                                                        "`jaxsoft controllers --quick`"}
    assert r["beyond"]["adaptive"]["available"] is False and "jaxsoft adapt --quick" in r["beyond"]["adaptive"]["reason"]
    assert r["beyond"]["interchange"] == {"available": False, "reason": "not run in --quick (minutes of work): run "
                                                                        "`jaxsoft interchange --quick`"}
    assert r["elastica_study"] == {"available": False, "reason": "not run in --quick (minutes of work): run "
                                                                 "`jaxsoft elastica-study --quick`"}
    for model in r["plant_models"]:
        for row in TABLE2_ROWS:
            assert all(_finite_ms(r["plants"][model]["table2"][row][t]) for t in "AB"), (model, row)
        assert set(r["plants"][model]["table4"]) == {"100", "200", "300", "350"}
    assert r["plants"]["memory"]["table2"] == r["table2"]
    assert r["plants"]["memory"]["table2"] != r["plants"]["quasi_static"]["table2"]
    # errors are percentages of the working space: bounded, and w = 0.5 changes beta3's result
    assert 0 < r["table2"]["beta*-Hybrid"]["A"]["mean"] < 100
    assert r["table2"]["beta*-Hybrid"]["A"] != r["table2"]["beta*-Hybrid (w=0.1)"]["A"]


@pytest.mark.slow
def test_quick_report_and_figures(quick_run):
    out, rc, _ = quick_run
    assert rc == 0
    report = (out / "report.md").read_text()
    assert "QUICK RUN" in report
    for needle in ("Table 2", "Table 3", "Table 4", "Table 1", "Fig. 5B", "Wall time per stage", "3.4 +- 2.7",
                   "8.7 +- 7.5", "Definitions", "Configuration", "Simulation study: hybrid vs CC",
                   "**Comparison with the paper.** Ours: the hybrid", "## Both plant models side by side",
                   "Plant model of the detailed sections below: **memory**",
                   "## Simulation study on PyElastica rods (the paper's plant)"):
        assert needle in report, needle
    for png in ("trajectories.png", "table2_lstm.png", "table2_hybrid.png", "table3.png", "table4.png"):
        assert (out / png).stat().st_size > 10_000, png
        assert (out / "quasi_static" / png).stat().st_size > 10_000, png
    assert "Plant model of the detailed sections below: **quasi_static**" in (out / "quasi_static" / "report.md").read_text()


@pytest.mark.slow
def test_quick_sim_study_returns_finite_figures(quick_run):
    """The quick simulation study (``run_sim_study(quick=True, seed=0)``, the stage's call), end to end:
    finite figures, five arms, the CC identified and tuned on its grid, the figure written."""
    out, rc, _ = quick_run
    assert rc == 0
    res = json.loads((out / "stages" / "sim_study.json").read_text())["result"]
    assert res["available"] is True and res["config"]["quick"] is True
    for name in ("Hybrid", "CC", "LSTM"):
        assert set(res[name]) == {"mean", "std"}
        assert math.isfinite(res[name]["mean"]) and math.isfinite(res[name]["std"])
        assert 0.0 < res[name]["mean"] < 100.0 and res[name]["std"] > 0.0
    assert len(res["per_arm"]) == 5
    for row in res["per_arm"]:
        assert {"E_pa", "nu", "Hybrid", "CC", "LSTM"} <= set(row)
    cc = res["config"]["cc"]
    # On the 4-link arm the fitted stiffness is the arm's static stiffness (the chain's uniform bend has
    # the whole-body stiffness k), whatever the fitted inertia: within 2 %.
    k_nominal = float(jaxsoft.arm_params(10e3, 0.5).bend_stiffness)
    assert abs(cc["identified"]["K"] / k_nominal - 1.0) < 0.02
    assert cc["identify_rmse_rad"] < cc["identify_initial_rmse_rad"]
    assert cc["integral_gain_per_max_torque"] in cc["tuning_grid_per_max_torque"]
    best = int(np.argmin(cc["tuning_error_pct"]))
    assert cc["tuning_grid_per_max_torque"][best] == cc["integral_gain_per_max_torque"]
    # the nominal arm (row 2 of the quick arms) is tracked by the CC about as well as its noise allows
    nominal = next(r for r in res["per_arm"] if r["E_pa"] == 10e3 and r["nu"] == 0.5)
    assert nominal["CC"]["mean"] < 5.0
    assert (out / "sim_study.png").stat().st_size > 10_000
    assert res["figure"] == str(out / "sim_study.png")


@pytest.mark.slow
def test_second_run_uses_the_cache(quick_run, capsys):
    out, rc, _ = quick_run
    assert rc == 0
    before = {p.name: p.stat().st_mtime_ns for p in (out / "stages").glob("*.json")}
    capsys.readouterr()
    assert main(["reproduce", *QUICK_ARGS, "--out", str(out)]) == 0
    err = capsys.readouterr().err
    # 12 stages of the memory plant, 8 of the other (all but sim_study, elastica_study, adapt and
    # interchange); no stage recomputed (no timing: a noisy machine)
    assert err.count("cached") == 20 and "running" not in err
    assert {p.name: p.stat().st_mtime_ns for p in (out / "stages").glob("*.json")} == before


def test_default_is_the_paper_on_the_default_plant():
    from jaxsoft.cli.reproduce import parse_plant_models, select_stages
    from jaxsoft.studies.reproduce import PAPER_STAGES, STAGES, ReproduceConfig

    assert ReproduceConfig().plant_models == ("line",) == ReproduceConfig.quick_config().plant_models
    assert select_stages(None, False) == PAPER_STAGES
    assert set(STAGES) - set(PAPER_STAGES) == {"controllers", "adapt", "elastica_study", "interchange"}
    assert select_stages(None, True) == STAGES and select_stages("table2, table4", False) == ("table2", "table4")
    assert parse_plant_models("memory,quasi_static") == ("memory", "quasi_static")
    for bad in ("memory,memory", "elastic", ""):
        with pytest.raises(jaxsoft.CLIError, match="--plant-models"):
            parse_plant_models(bad)


@pytest.mark.slow
def test_quick_default_names_what_it_did_not_run(quick_run, tmp_path):
    """The default run's results.json: per-stage wall and CPU times, and the command of each study it did not
    run (only the fastest stage, the data collection, computed here)."""
    out, rc, _ = quick_run
    assert rc == 0
    assert main(["reproduce", "--quick", "--out", str(tmp_path), "--stages", "collect"]) == 0
    r = json.loads((tmp_path / "results.json").read_text())
    assert r["plant_models"] == ["line"]
    st = r["stage_times_s"]["collect"]
    assert st["wall_s"] > 0 and st["cpu_s"] > 0 and st["cached"] is False
    assert set(r["not_run"]) == {"controllers", "adapt", "elastica_study", "interchange", "plant_models"}
    assert "--beyond" in r["not_run"]["controllers"] and "quasi_static" in r["not_run"]["plant_models"]
    assert "## Not run in this invocation" in (tmp_path / "report.md").read_text()


def test_user_errors(tmp_path, capsys):
    assert main(["reproduce", "--quick", "--out", str(tmp_path), "--stages", "table9"]) == 2
    assert "table9" in capsys.readouterr().err
    assert main(["reproduce", "--out", str(tmp_path), "--max-epochs", "0"]) == 2
    capsys.readouterr()
    assert main(["reproduce", "--quick", "--out", str(tmp_path), "--jobs", "3"]) == 2
    assert "--jobs must be 1 or 2" in capsys.readouterr().err


@pytest.mark.slow
def test_interrupted_run_recomputes_only_missing_stages(quick_run, capsys):
    out, rc, _ = quick_run
    assert rc == 0
    old = json.loads((out / "stages" / "table4.json").read_text())["result"]["table"]
    (out / "stages" / "table4.json").unlink()  # as if the run had stopped before table4 finished
    capsys.readouterr()
    assert main(["reproduce", *QUICK_ARGS, "--out", str(out)]) == 0
    err = capsys.readouterr().err
    assert err.count("cached") == 19 and "table4: running" in err  # 20 stages (12 + 8), table4 recomputed
    new = json.loads((out / "stages" / "table4.json").read_text())["result"]["table"]
    assert new == old  # same seeds, same numbers


def test_the_cli_keeps_a_cache_the_caller_configured(tmp_path, monkeypatch):
    """A compilation cache set before the CLI runs (this test run's, a cluster's) stays in use; the CLI's
    own folder is only the default, ``$JAXSOFT_XLA_CACHE`` overrides both, ``--no-xla-cache`` turns it off."""
    import jax

    from jaxsoft.cli.reproduce import _use_xla_cache

    before = jax.config.jax_compilation_cache_dir
    assert before  # tests/conftest.py configures one for the run
    monkeypatch.delenv("JAXSOFT_XLA_CACHE", raising=False)
    try:
        _use_xla_cache(False)
        assert jax.config.jax_compilation_cache_dir == before
        monkeypatch.setenv("JAXSOFT_XLA_CACHE", str(tmp_path / "xla"))
        _use_xla_cache(False)
        assert jax.config.jax_compilation_cache_dir == str(tmp_path / "xla") and (tmp_path / "xla").is_dir()
        _use_xla_cache(True)
        assert jax.config.jax_enable_compilation_cache is False
    finally:
        jax.config.update("jax_compilation_cache_dir", before)
        jax.config.update("jax_enable_compilation_cache", True)

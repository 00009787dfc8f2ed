"""The simulation study on PyElastica rods (``jaxsoft elastica-study``) and the PRB fidelity to the rod.

Runs only where PyElastica is installed (``pip install ".[elastica]"``); sizes are tiny (8-10 element rods,
a few periods), so the figures are not the study's, only its plumbing and the quantities known exactly.
"""

import json
import math

import numpy as np
import pytest

pytest.importorskip("elastica")

import jaxsoft
from jaxsoft.cli import main
from jaxsoft.studies._elastica_study import ElasticaStudyConfig, run_elastica_study
from jaxsoft.studies._prb_fidelity import FidelityConfig, prb_fidelity


def _tiny(**kw):
    base = dict(n_data=150, n_steps=8, arms=(12,), max_epochs=3, integral_gains=(0.0, 0.2), workers=1,
                controllers=("Hybrid", "CC", "Adaptive"))
    base.update(kw)
    return ElasticaStudyConfig.quick(**base)


@pytest.mark.slow
def test_study_runs_resumes_and_refuses_other_settings(tmp_path):
    res = run_elastica_study(config=_tiny(), out_dir=tmp_path)
    for c in ("Hybrid", "CC", "Adaptive"):
        assert np.isfinite(res[c]["mean"]) and res[c]["std"] >= 0 and res[c]["diverged_runs"] == 0
    assert [row["E_pa"] for row in res["per_arm"]] == [10e3]
    assert res["paper"]["Hybrid"] == {"mean": 2.8, "std": 3.4}
    runs = sorted(p.name for p in (tmp_path / "elastica_study" / "runs").iterdir())
    assert runs == ["test_a12_t0.json", "tune_g0_t0.json", "tune_g1_t0.json"]
    assert (tmp_path / "elastica_study" / "data.npz").exists()
    assert res["config"]["cc"]["integral_gain_per_max_torque"] in (0.0, 0.2)
    # a rerun loads every run from disk: the same figures, and no run file is rewritten
    mtimes = {p.name: p.stat().st_mtime_ns for p in (tmp_path / "elastica_study" / "runs").iterdir()}
    again = run_elastica_study(config=_tiny(), out_dir=tmp_path)
    assert again["Hybrid"] == res["Hybrid"] and again["CC"] == res["CC"]
    assert mtimes == {p.name: p.stat().st_mtime_ns for p in (tmp_path / "elastica_study" / "runs").iterdir()}
    with pytest.raises(jaxsoft.ConfigError, match="other settings"):
        run_elastica_study(config=_tiny(n_steps=9), out_dir=tmp_path)


@pytest.mark.slow
def test_fidelity_fit_recovers_the_rods_known_static_stiffness():
    """The rod of n elements bends ``tau (L - L / n) / (E I)`` (its clamped element is rigid), the PRB arm
    ``tau / k`` with ``k = E I / L / (1 + phi)``; the fitted stiffness scale must be their ratio."""
    n = 10
    res = prb_fidelity(FidelityConfig.quick(e_pa=(10e3,), n_periods=10, n_elements=n, fit_steps=4, workers=1))
    row = res["per_arm"][0]
    p = jaxsoft.arm_params(10e3, 0.5)
    phi = 10e3 * math.pi * 0.01**4 / 4 / 0.2 / float(p.bend_stiffness) - 1.0
    expected = (1.0 + phi) / (1.0 - 1.0 / n)  # k_rod / k_prb
    assert abs(row["fit_scales"]["bend_stiffness"] / expected - 1.0) < 0.05, row
    assert row["fitted_on_fit_sequence"] < row["analytic_midpoint"]
    assert row["fitted"] < row["analytic_midpoint"]  # the fit carries over to the held-out sequence


@pytest.mark.slow
def test_cli_writes_json_and_report(tmp_path, capsys, monkeypatch):
    from jaxsoft.studies import _elastica_study

    tiny = _tiny(workers=None)
    monkeypatch.setattr(_elastica_study.ElasticaStudyConfig, "quick",
                        classmethod(lambda cls, **kw: _elastica_study.dataclasses.replace(tiny, **kw)))
    assert main(["elastica-study", "--quick", "--parts", "study", "--out", str(tmp_path), "--json", "--workers", "1"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert set(out) == {"study"} and out["study"]["config"]["quick"] is True
    saved = json.loads((tmp_path / "elastica_study.json").read_text())
    assert saved["study"]["Hybrid"] == out["study"]["Hybrid"]
    report = (tmp_path / "elastica_study.md").read_text()
    assert "| Hybrid |" in report and "paper" in report

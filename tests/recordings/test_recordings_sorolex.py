"""``jaxsoft import`` and the fingerprint on the ten real SoRoLEX sessions (``../shared/data/sorolex`` beside
the repository; U. Berdica et al., RoboSoft 2024, Apache License 2.0, see the README there). Skipped where
the folder is absent."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from jaxsoft.cli import main
from jaxsoft.learn._dataset import load_dataset
from jaxsoft.recordings import (
    ImportSpec,
    fingerprint,
    fir_shares,
    fit_plane,
    import_recording,
    read_recording,
)

SOROLEX = Path(__file__).resolve().parents[2] / ".." / "shared" / "data" / "sorolex"
SESSIONS = sorted(SOROLEX.glob("Step_control_*.csv"))
pytestmark = pytest.mark.skipif(len(SESSIONS) != 10, reason=f"the SoRoLEX sessions are not at {SOROLEX}")

COLUMNS = {"positions": ("1_x", "1_y", "1_z"), "actions": tuple(f"control_pressure_{i}" for i in range(3))}


def _spec(**kw):
    return ImportSpec(**COLUMNS, alignment="after", position_unit="m", period_s=0.3, **kw)


@pytest.fixture(scope="module")
def imported():
    return {p.stem: import_recording(p, _spec()) for p in SESSIONS}


@pytest.fixture(scope="module")
def fingerprints(imported):
    return {k: fingerprint([(s.actions, s.positions) for s in r.segments], period_s=0.3) for k, r in imported.items()}


def test_every_session_imports_and_only_one_tracker_dropout_is_cut(imported):
    counts = {k: len(r.segments) for k, r in imported.items()}
    assert counts == {k: 2 if k == "Step_control_17_10_12_11" else 1 for k in counts}
    dropouts = {k: r.report["dropouts"] for k, r in imported.items() if r.report["dropouts"]}
    assert list(dropouts) == ["Step_control_17_10_12_11"]
    (ev,) = dropouts["Step_control_17_10_12_11"]
    # the marker held one value for 0.43 s, then jumped 2 mm: rows 15276-15318 of the file
    assert ev["kind"] == "frozen" and ev["rows"] == [15275, 15317] and 2.0 < ev["jump_mm"] < 2.1
    (cut,) = imported["Step_control_17_10_12_11"].report["cuts"]
    assert cut["n_periods"] == 2 and 152 < cut["t_s"][0] < 153.5
    total = sum(r.n_samples for r in imported.values())
    assert 10_500 < total < 10_700  # about 53 minutes at 0.3 s
    for r in imported.values():
        assert r.report["plane"]["out_of_plane_rms_mm"] < 1.5
        assert r.report["alignment"]["agrees"]


def test_the_fingerprint_of_a_real_robot_is_slow(fingerprints):
    lag0 = np.array([f["fir"]["share_lag0"] for f in fingerprints.values()])
    early = np.array([f["fir"]["share_lags_0_3"] for f in fingerprints.values()])
    beyond = np.array([f["fir"]["share_beyond"] for f in fingerprints.values()])
    cubic = np.array([f["cubic"]["residual_pct"] for f in fingerprints.values()])
    assert np.all((lag0 > 0.01) & (lag0 < 0.3)) and np.median(lag0) < 0.15
    assert np.all((early > 0.2) & (early < 0.8))
    assert np.all((beyond > 0.03) & (beyond < 0.45))
    assert np.all(cubic > 8.0)  # a memory-free map misses a tenth of the working space or more
    for f in fingerprints.values():
        assert f["arx"]["free_run_pct"] < f["cubic"]["residual_pct"] and f["arx"]["stable"]


@pytest.mark.slow
def test_the_readme_figures_come_from_the_start_of_period_command_and_eleven_single_lags():
    """The data's README: 13-30 % (median 18 %) at lag 0, 36-73 % (55 %) within lags 0-3, 5-31 % (11 %)
    beyond 10. They come, to the digit, from a grid starting at each session's first row, the command in
    force at each period's start, the projected positions and lags 0..10 alone (``tail="none"``): this
    definition, rebuilt here from the recording's rows."""
    shares = []
    for p in SESSIONS:
        rec = read_recording(p, _spec())
        t = rec.time - rec.time[0]
        tip = fit_plane(rec.positions * 1000).project(rec.positions * 1000)
        u = rec.actions
        scaled = 2 * (u - u.min(axis=0)) / (u.max(axis=0) - u.min(axis=0)) - 1
        j = np.searchsorted(t, 0.3 * np.arange(int(t[-1] / 0.3) + 1) + 1e-9, side="right") - 1
        fir = fir_shares([(scaled[j[:-1]], tip[j])], tail="none")
        shares.append((fir["share_lag0"], fir["share_lags_0_3"], fir["share_beyond"]))
    shares = np.array(shares)
    assert np.round(np.median(shares, axis=0), 2).tolist() == [0.18, 0.55, 0.11]
    assert np.round(shares.min(axis=0), 2).tolist() == [0.13, 0.36, 0.05]
    assert np.round(shares.max(axis=0), 2).tolist() == [0.30, 0.73, 0.31]


def test_the_command_line_on_one_session(tmp_path, capsys):
    session = SOROLEX / "Step_control_17_10_12_11.csv"
    assert main(["import", str(session), "--out", str(tmp_path / "s.npz"), "--positions", "1_x,1_y,1_z",
                 "--actions", "control_pressure_0,control_pressure_1,control_pressure_2", "--position-unit", "m",
                 "--positions-after-actions", "--period", "0.3"]) == 0
    out = capsys.readouterr().out
    assert "rows 15276-15318 (lines 15277-15319)" in out and "2 segment(s)" in out
    segs = sorted(tmp_path.glob("s.seg*.npz"))
    assert [load_dataset(p).n_samples for p in segs] == [508, 266]

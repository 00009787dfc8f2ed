"""The alignment checks pick the alignment a synthetic recording was logged with, shifted either way."""

from __future__ import annotations

import numpy as np
import pytest
from _rec_helpers import B2, embed, first_order_rows, high_rate, rotation, smooth_actions, write_csv

from jaxsoft.recordings import ImportSpec, alignment_check, import_recording, response_onset


def _logged(kind: str, seed: int = 0, T: int = 3000):
    rng = np.random.default_rng(seed)
    a = smooth_actions(rng, T + 1, 2)
    y = first_order_rows(a, 0.6, B2, noise=0.002, rng=rng)  # y_t answers a_t
    if kind == "after":  # row i: (y_i, a_i), the position already answers its row's action
        return y, a
    return y[:-1], a[1:]  # row i: (y_i, a_{i+1}), the action is applied after the position is measured


@pytest.mark.parametrize("kind", ["after", "before"])
def test_the_rows_check_picks_the_logged_alignment(kind):
    p, a = _logged(kind)
    check = alignment_check([(p, a)])
    assert check["verdict"] == kind, check
    if kind == "after":
        assert check["drss_lag0"] > 10 * check["floor"]
    else:
        assert check["drss_lag1"] > 10 * check["floor"] and check["drss_lag0"] < 3 * check["floor"]


def test_the_rows_check_on_noise_is_inconclusive():
    rng = np.random.default_rng(1)
    a = smooth_actions(rng, 3000, 2)
    p = rng.normal(size=(3000, 2))
    assert alignment_check([(p, a)])["verdict"] == "inconclusive"


@pytest.mark.parametrize("after", [True, False])
def test_the_onset_check_on_a_high_rate_log(after):
    rng = np.random.default_rng(2)
    t, tip, cmd, _ = high_rate(rng, n_commands=150, after=after)
    check = response_onset(t, tip, cmd, np.zeros(t.size, bool))
    assert check["verdict"] == ("after" if after else "before")
    assert check["onset_rows"] == (0 if after else 1) and check["n_changes"] > 100


@pytest.mark.parametrize("declared", ["after", "before"])
def test_the_import_reports_a_declaration_the_rows_contradict(tmp_path, declared):
    p, a = _logged("after", T=1500)
    cols = {"px": p[:, 0] * 30, "py": p[:, 1] * 30, "a0": a[:, 0], "a1": a[:, 1]}
    path = write_csv(tmp_path / "rows.csv", cols)
    spec = ImportSpec(positions=("px", "py"), actions=("a0", "a1"), alignment=declared, position_unit="mm",
                      period_s=0.3, time=None, action_range=((-1.0, 1.0),))
    check = import_recording(path, spec).report["alignment"]
    assert check["verdict"] == "after" and check["declared"] == declared
    assert check["agrees"] == (declared == "after")


def test_the_import_runs_the_onset_check_on_a_high_rate_log(tmp_path):
    rng = np.random.default_rng(3)
    t, tip, cmd, _ = high_rate(rng, n_commands=120, after=False)
    p = embed(tip, rotation()) / 1000
    path = write_csv(tmp_path / "hr.csv", {"time": t, "x": p[:, 0], "y": p[:, 1], "z": p[:, 2],
                                           "u0": cmd[:, 0], "u1": cmd[:, 1]})
    spec = {"positions": ("x", "y", "z"), "actions": ("u0", "u1"), "position_unit": "m", "period_s": 0.5}
    said_after = import_recording(path, ImportSpec(alignment="after", **spec)).report["alignment"]
    assert said_after["verdict"] == "before" and said_after["onset_rows"] == 1
    assert said_after["agrees"]  # 'after' with a one-row dead time fits too

"""The adaptive-hybrid study's population summary: a robot that diverges under some controller is counted and
left out of every mean (a robot file's population may hold such robots: the SoRoLEX twin's does)."""

import types

import numpy as np
import pytest

from jaxsoft.studies.adapt._evaluate import _summary, finite_robots


def _ev(rng, nan_robot=None):
    grid = np.stack([rng.uniform(1, 5, (3, 2, 1)) for _ in range(3)])  # (NW, R, NT, NR)
    ad = rng.uniform(1, 5, (3, 2, 1))
    if nan_robot is not None:
        ad[nan_robot, 1, 0] = np.nan
    pack = lambda m: np.stack([m, m**2], axis=-1)  # noqa: E731  [mean, mean of squares]
    return {"grid": pack(grid), "adaptive": pack(ad), "lstm": None, "keys": None}


def test_diverged_robots_are_counted_and_left_out_of_the_means():
    config = types.SimpleNamespace(weights=(0.0, 0.5, 1.0))
    ev = _ev(np.random.default_rng(0), nan_robot=2)
    assert finite_robots(ev).tolist() == [True, True, False]
    got = _summary(None, config, ev, np.ones(3, bool))
    assert got["robots"] == 2 and got["robots_nonfinite"] == 1
    ref = _summary(None, config, {k: (v[:2] if k == "adaptive" else v[:, :2] if k == "grid" else v)
                                  for k, v in ev.items()}, np.ones(2, bool))
    for k in ("adaptive", "lstm", "best_fixed", "w0.1"):
        assert got[k]["mean"] == pytest.approx(ref[k]["mean"]) and np.isfinite(got[k]["mean"])
    assert got["oracle"]["mean"] == pytest.approx(ref["oracle"]["mean"])
    # every robot finite: nothing is left out
    clean = _summary(None, config, _ev(np.random.default_rng(0)), np.ones(3, bool))
    assert clean["robots"] == 3 and clean["robots_nonfinite"] == 0
    # a mask of named robots only counts its own
    one = np.array([False, False, True])
    got1 = _summary(None, config, ev, one)
    assert got1["robots_nonfinite"] == 1 and not np.isfinite(got1["adaptive"]["mean"])  # nothing finite to average

"""Trajectories A and B (geometry, resampling) and the tracking-error metric."""

import numpy as np
import pytest

from jaxsoft import ConfigError
from jaxsoft.loop._metrics import step_errors_pct, summarise
from jaxsoft.plants._trajectories import resample_path, trajectory, trajectory_path


@pytest.mark.parametrize("name", ["A", "B"])
@pytest.mark.parametrize("n", [300, 400, 500])
def test_targets_shape_spacing_and_reach(name, n):
    tg = trajectory(name, n)
    assert tg.shape == (n, 2) and tg.dtype == np.float32
    steps = np.linalg.norm(np.diff(tg, axis=0), axis=1)
    # equally spaced in arc length along the path; a chord across a corner is shorter, at worst half the
    # step at the triangle's 60-degree corners
    assert steps.max() < 1.001 * np.median(steps) and steps.min() > 0.45 * np.median(steps)
    assert np.sum(steps < 0.99 * np.median(steps)) <= 6  # only at the corners
    # inside the simulated robots' reachable working space (about -30..+32 mm per axis)
    assert np.abs(tg).max() <= 20.0
    np.testing.assert_allclose(tg[0], trajectory_path(name)[0], atol=1e-5)
    np.testing.assert_allclose(tg[-1], trajectory_path(name)[-1], atol=1e-5)


@pytest.mark.parametrize("name", ["A", "B"])
def test_resampled_targets_lie_on_the_same_path(name):
    dense = trajectory_path(name)
    for n in (300, 500):
        tg = trajectory(name, n)
        a, b = dense[:-1], dense[1:]
        ab = b - a
        u = np.clip(np.einsum("tsd,sd->ts", tg[:, None, :] - a[None], ab) / np.maximum((ab**2).sum(-1), 1e-12),
                    0.0, 1.0)
        d = np.linalg.norm(tg[:, None, :] - (a[None] + u[..., None] * ab[None]), axis=-1).min(axis=1)
        assert d.max() < 1e-3  # mm: on the polyline


def test_trajectory_geometry():
    a = trajectory("A", 400)
    r = np.linalg.norm(a, axis=1)
    # first part a circle of radius 15 mm, then a square whose corners lie at 14 sqrt2 mm
    assert np.allclose(r[:150], 15.0, atol=0.05)
    assert abs(r[200:].max() - 14 * np.sqrt(2)) < 0.3
    b = trajectory("B", 400)
    np.testing.assert_allclose(b[0], [-18.0, 0.0], atol=1e-5)
    np.testing.assert_allclose(b[-1], [18.0, 0.0], atol=1e-5)


def test_bad_requests_raise():
    with pytest.raises(ConfigError, match="unknown trajectory"):
        trajectory("C")
    with pytest.raises(ConfigError, match="n_targets"):
        trajectory("A", 1)
    with pytest.raises(ConfigError, match="zero length"):
        resample_path(np.zeros((3, 2)), 10)


def test_error_metric_units():
    pos = np.array([[6.094, 0.0], [0.0, 0.0]])
    np.testing.assert_allclose(step_errors_pct(pos, np.zeros((2, 2))), [10.0, 0.0])
    np.testing.assert_allclose(step_errors_pct(np.array([[0.24]]), np.zeros((1, 1))), [10.0])  # arm, 2.4 rad
    s = summarise(np.array([[1.0, 3.0], [1.0, 3.0]]))
    assert s == {"mean": 2.0, "std": 1.0, "n_steps": 4}

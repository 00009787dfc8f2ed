"""Desired trajectories of the paper's tracking experiments (section V-B): A and B, 400 targets each.

* **A** = one circle and one square, both centred on the rest position (0, 0): the circle (radius
  ``CIRCLE_RADIUS_MM``) starts at ``(r, 0)`` and runs counter-clockwise once round; the square (half-side
  ``SQUARE_HALF_SIDE_MM``) then starts at the middle of its right side, ``(h, 0)``, and runs
  counter-clockwise once round; a 1 mm radial segment joins the circle's end to the square's start.
* **B** = one triangle and one curve: an equilateral triangle of circumradius ``TRIANGLE_RADIUS_MM``
  centred on (0, 0) with a vertex at ``(-R, 0)`` (start), run through ``(R/2, -R sqrt3/2)`` and
  ``(R/2, R sqrt3/2)`` back to the start; then the curve ``x = -R cos(pi s)``, ``y = CURVE_AMPLITUDE_MM
  sin(2 pi s)``, ``s`` in ``[0, 1]``, a wave from ``(-R, 0)`` to ``(R, 0)``.

Targets are equally spaced in arc length along the whole path (so a corner is reached at the same speed as
a straight side) and the last target is the end of the path. ``n_targets`` of 300 or 500 discretises the
*same* path more coarsely or finely (the paper's Table 3 "300 / 500 steps": the desired speed changes).
All sizes keep the path inside the simulated alpha0's reachable working space (about -30..+32 mm per axis
around the rest position; the left and top are the harder sides, the corners of the square lie at
``h sqrt2`` from the centre).
"""

from __future__ import annotations

import numpy as np

from .._errors import ConfigError

__all__ = [
    "CIRCLE_RADIUS_MM",
    "CURVE_AMPLITUDE_MM",
    "DEFAULT_TARGETS",
    "SQUARE_HALF_SIDE_MM",
    "TRAJECTORY_NAMES",
    "TRIANGLE_RADIUS_MM",
    "resample_path",
    "scaled_trajectory",
    "trajectory",
    "trajectory_path",
    "trajectory_from_csv",
]

TRAJECTORY_NAMES = ("A", "B")
"""The paper's tracking trajectories (:func:`trajectory`): ``"A"`` (a circle, then a square) and ``"B"`` (a
triangle, then a wave), both in mm around the rest position of the paper's robots."""
DEFAULT_TARGETS = 400
CIRCLE_RADIUS_MM = 15.0
SQUARE_HALF_SIDE_MM = 14.0
TRIANGLE_RADIUS_MM = 18.0
CURVE_AMPLITUDE_MM = 10.0
_DENSE = 4000  # vertices of the dense polyline each path is resampled from


def _circle(r: float, n: int) -> np.ndarray:
    th = np.linspace(0.0, 2 * np.pi, n)
    return np.stack([r * np.cos(th), r * np.sin(th)], axis=1)


def _polygon(vertices: np.ndarray, n: int) -> np.ndarray:
    closed = np.concatenate([vertices, vertices[:1]], axis=0)
    return resample_path(closed, n)


def trajectory_path(name: str) -> np.ndarray:
    """The dense geometric path of trajectory ``name`` ("A" or "B"), shape ``(m, 2)`` in mm."""
    if name == "A":
        h = SQUARE_HALF_SIDE_MM
        square = np.array([[h, 0.0], [h, h], [-h, h], [-h, -h], [h, -h], [h, 0.0]])
        return np.concatenate([_circle(CIRCLE_RADIUS_MM, _DENSE), resample_path(square, _DENSE)], axis=0)
    if name == "B":
        R = TRIANGLE_RADIUS_MM
        tri = np.array([[-R, 0.0], [R / 2, -R * np.sqrt(3) / 2], [R / 2, R * np.sqrt(3) / 2]])
        s = np.linspace(0.0, 1.0, _DENSE)
        curve = np.stack([-R * np.cos(np.pi * s), CURVE_AMPLITUDE_MM * np.sin(2 * np.pi * s)], axis=1)
        return np.concatenate([_polygon(tri, _DENSE), curve], axis=0)
    raise ConfigError(f"unknown trajectory {name!r}; known trajectories: {', '.join(TRAJECTORY_NAMES)}")


def resample_path(path: np.ndarray, n: int) -> np.ndarray:
    """``n`` points equally spaced in arc length along the polyline ``path`` ``(m, 2)``, first and last
    points included. Repeated vertices (zero-length segments) are allowed."""
    path = np.asarray(path, float)
    if not isinstance(n, (int, np.integer)) or isinstance(n, bool) or n < 2:
        raise ConfigError(f"n_targets must be an integer >= 2, got {n!r}")
    seg = np.linalg.norm(np.diff(path, axis=0), axis=1)
    s = np.concatenate([[0.0], np.cumsum(seg)])
    if s[-1] <= 0:
        raise ConfigError("path has zero length")
    u = np.linspace(0.0, s[-1], int(n))
    return np.stack([np.interp(u, s, path[:, d]) for d in range(path.shape[1])], axis=1)


def trajectory(name: str, n_targets: int = DEFAULT_TARGETS) -> np.ndarray:
    """Targets of trajectory ``name`` ("A" or "B"): the tracking targets of the paper's experiments.

    Args:
        name: one of ``TRAJECTORY_NAMES`` (``"A"`` or ``"B"``).
        n_targets: number of targets (an int >= 2), equally spaced in arc length along the whole path;
            300 or 500 discretise the same path more coarsely or finely.

    Returns:
        ``(n_targets, 2)`` float32 targets (mm, sensing plane), the first and last the path's ends.

    Raises:
        ConfigError: unknown name or ``n_targets < 2``.

    Examples:
        >>> import jaxsoft
        >>> targets = jaxsoft.trajectory("A", 400)
        >>> targets.shape, targets.dtype
        ((400, 2), dtype('float32'))
        >>> targets[0].tolist()                          # the circle starts at (r, 0), r = 15 mm
        [15.0, 0.0]
    """
    return resample_path(trajectory_path(name), n_targets).astype(np.float32)


#: The working-space side (mm) A and B are sized for: the paper's robots.
PAPER_SIDE_MM = 60.94


def scaled_trajectory(name: str, n_targets: int, side: float, centre) -> np.ndarray:
    """Trajectory ``name`` resized from the paper's 60.94 mm working space to one of side ``side`` and
    moved to ``centre`` (both in the plant's units): the same shapes inside any plant's working space.

    Returns ``(n_targets, 2)`` float32.
    """
    centre = np.asarray(centre, np.float64).reshape(-1)
    if not (np.isfinite(side) and side > 0) or centre.shape != (2,) or not np.all(np.isfinite(centre)):
        raise ConfigError(f"a working space needs a positive side and a 2D centre, got side {side!r}, "
                          f"centre {centre.tolist()}")
    path = trajectory(name, n_targets).astype(np.float64)
    return (centre + path * (float(side) / PAPER_SIDE_MM)).astype(np.float32)


def trajectory_from_csv(path, obs_dim: int | None = None) -> np.ndarray:
    """Targets from a CSV file: one row per target, one column per coordinate (a header row of names is
    skipped). Returns ``(n, obs)`` float32.

    Raises:
        ConfigError: unreadable file, fewer than 2 rows, ragged or non-numeric rows, non-finite values or
            a column count other than ``obs_dim``; the message names the file and row.
    """
    import csv

    rows = []
    try:
        with open(path, newline="") as f:
            for i, row in enumerate(csv.reader(f), 1):
                if not row or all(not c.strip() for c in row):
                    continue
                try:
                    rows.append([float(c) for c in row])
                except ValueError:
                    if i == 1 and not rows:
                        continue  # a header
                    raise ConfigError(f"trajectory file {path}: row {i} is not numeric: {row}") from None
    except OSError as exc:
        raise ConfigError(f"trajectory file {path}: cannot read ({exc.strerror or exc})") from None
    if len(rows) < 2:
        raise ConfigError(f"trajectory file {path}: needs at least 2 target rows, got {len(rows)}")
    widths = {len(r) for r in rows}
    if len(widths) != 1:
        raise ConfigError(f"trajectory file {path}: rows have different numbers of columns {sorted(widths)}")
    arr = np.asarray(rows, np.float64)
    if obs_dim is not None and arr.shape[1] != obs_dim:
        raise ConfigError(f"trajectory file {path}: {arr.shape[1]} columns, the plant has {obs_dim} coordinates")
    if not np.all(np.isfinite(arr)):
        raise ConfigError(f"trajectory file {path}: non-finite values")
    return arr.astype(np.float32)

"""Helpers (no tests): synthetic recordings with known answers, as a rig would log them.

* :func:`first_order_rows`: a linear system with a first-order lag, one row per control period,
  ``y_t = r y_{t-1} + (1 - r) B a_t`` (the response to ``a_t`` shows already at ``y_t``: its share at lag
  ``k`` is ``(1 - r) r^k``, beyond ``K`` it is ``r^K``).
* :func:`high_rate`: a robot logged every ``dt`` s with commands held ``hold_s`` each, its in-plane tip
  (mm) embedded in a rotated, offset plane of the tracker (m).
"""

from __future__ import annotations

import csv
from pathlib import Path

import numpy as np

B2 = np.array([[1.0, 0.3], [-0.2, 0.8]])  # gain of a two-actuator system (output per unit action)


def smooth_actions(rng, T: int, m: int, max_delta: float = 0.1) -> np.ndarray:
    """A bounded random walk in ``[-1, 1]`` (the protocol of ``jaxsoft collect``)."""
    steps = rng.uniform(-max_delta, max_delta, (T, m))
    a = np.empty((T, m))
    x = rng.uniform(-1, 1, m)
    for t in range(T):
        x = np.clip(x + steps[t], -1.0, 1.0)
        a[t] = x
    return a


def first_order_rows(actions: np.ndarray, r: float, B: np.ndarray, noise: float = 0.0, rng=None) -> np.ndarray:
    """``y (T, d)`` with ``y_t = r y_{t-1} + (1 - r) B a_t`` (+ white noise), from ``y_{-1} = 0``."""
    y = np.zeros((actions.shape[0], B.shape[0]))
    s = np.zeros(B.shape[0])
    for t, a in enumerate(actions):
        s = r * s + (1 - r) * (B @ a)
        y[t] = s
    if noise:
        y = y + rng.normal(0.0, noise, y.shape)
    return y


def analytic_shares(r: float, K: int = 10) -> np.ndarray:
    """The FIR shares of :func:`first_order_rows` at lags ``0 .. K - 1`` and beyond."""
    return np.array([(1 - r) * r ** k for k in range(K)] + [r ** K])


def rotation(seed: int = 3) -> np.ndarray:
    """A fixed, far-from-axis-aligned rotation of the tracker frame."""
    rng = np.random.default_rng(seed)
    q, _ = np.linalg.qr(rng.normal(size=(3, 3)))
    return q * np.sign(np.linalg.det(q))


def embed(xy_mm: np.ndarray, R: np.ndarray, offset_mm=(412.0, -236.0, 871.0)) -> np.ndarray:
    """In-plane positions ``(n, 2)`` mm -> tracker positions ``(n, 3)`` mm on a rotated, offset plane."""
    p = np.concatenate([xy_mm, np.zeros((xy_mm.shape[0], 1))], axis=1)
    return p @ R.T + np.asarray(offset_mm)


def high_rate(rng, *, n_commands: int = 200, hold_s: float = 0.5, dt: float = 0.01, tau_s: float = 0.2,
              m: int = 2, gain_mm: float = 20.0, after: bool = True, jitter_s: float = 0.0):
    """A high-rate log of a first-order robot under held random commands.

    Returns ``(time_s (n,), tip_mm (n, 2), commands (n, m) in [0, 6] "bar", B (2, m))``. With ``after``, a
    row's position is measured after its command was applied (the command of a row acts from the row
    before); otherwise before (it acts from its own row on).
    """
    n = round(n_commands * hold_s / dt)
    t = np.arange(n) * dt + (rng.uniform(-jitter_s, jitter_s, n) if jitter_s else 0.0)
    t = np.maximum.accumulate(t)
    levels = rng.uniform(0.0, 6.0, (n_commands, m))
    cmd = levels[np.minimum((np.arange(n) * dt / hold_s).astype(int), n_commands - 1)]
    B = gain_mm * np.linspace(-1, 1, 2 * m).reshape(2, m) + gain_mm * np.eye(2, m)
    a = cmd / 3.0 - 1.0  # [-1, 1]
    x = np.zeros(2)
    tip = np.zeros((n, 2))
    alpha = 1.0 - np.exp(-dt / tau_s)
    for i in range(n):
        u = a[i] if after else a[i - 1] if i else a[0]
        x = x + alpha * (B @ u - x)
        tip[i] = x
    return t, tip, cmd, B


def write_csv(path: Path, columns: dict[str, np.ndarray], fmt: str = "{:.15g}",
              overrides: dict[tuple[int, str], str] | None = None) -> Path:
    """Write ``columns`` (name -> (n,) values) as a CSV with a header; ``overrides`` sets the text of single
    cells ``(data row 0-based, column) -> text``."""
    names = list(columns)
    n = len(next(iter(columns.values())))
    overrides = overrides or {}
    with open(path, "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(names)
        for i in range(n):
            w.writerow([overrides.get((i, c), fmt.format(columns[c][i])) for c in names])
    return path

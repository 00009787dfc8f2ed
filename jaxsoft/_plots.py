"""Figures in the paper's style: working space as light green dots, the desired path red, the real path
blue, the error band over trials light blue. Matplotlib with the non-interactive Agg backend; every
function writes a PNG and returns its path."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import numpy as np

__all__ = ["plot_switch", "plot_tracking_grid", "plot_trajectories"]

WORKSPACE_COLOR = "#b8e6b0"
DESIRED_COLOR = "red"
REAL_COLOR = "blue"
BAND_COLOR = "#9ecae1"


def _plt():
    import matplotlib

    matplotlib.use("Agg", force=False)
    import matplotlib.pyplot as plt

    return plt


def save_figure(fig, path: str | Path, dpi: int = 110) -> Path:
    """Lay out ``fig``, write it to ``path`` (PNG, atomically) and close it; returns the path."""
    from ._io import atomic_write

    fig.tight_layout()
    path = atomic_write(path, lambda f: fig.savefig(f, dpi=dpi, format="png"))
    _plt().close(fig)
    return path


def _workspace(ax, workspace_points):
    if workspace_points is not None and len(workspace_points):
        pts = np.asarray(workspace_points)
        step = max(1, len(pts) // 4000)
        ax.scatter(pts[::step, 0], pts[::step, 1], s=2, c=WORKSPACE_COLOR, linewidths=0, zorder=0)


def _band_polygon(mean: np.ndarray, radius: np.ndarray) -> np.ndarray:
    """A closed polygon around the 2D path ``mean`` ``(T, 2)`` with half-width ``radius`` ``(T,)``."""
    d = np.gradient(mean, axis=0)
    n = np.stack([-d[:, 1], d[:, 0]], axis=1)
    n /= np.maximum(np.linalg.norm(n, axis=1, keepdims=True), 1e-9)
    left = mean + radius[:, None] * n
    right = mean - radius[:, None] * n
    return np.concatenate([left, right[::-1]], axis=0)


def _tracking(ax, targets, trials, workspace_points, title):
    trials = np.asarray(trials)  # (n_trials, T, 2)
    mean = trials.mean(axis=0)
    _workspace(ax, workspace_points)
    # Error band: per step, the largest distance of a trial from the trials' mean (at least the line width).
    radius = np.maximum(np.linalg.norm(trials - mean, axis=-1).max(axis=0), 0.3)
    ax.fill(*_band_polygon(mean, radius).T, color=BAND_COLOR, alpha=0.6, linewidth=0, zorder=1)
    ax.plot(targets[:, 0], targets[:, 1], color=DESIRED_COLOR, linewidth=1.0, zorder=2)
    ax.plot(mean[:, 0], mean[:, 1], color=REAL_COLOR, linewidth=0.8, zorder=3)
    ax.set_aspect("equal")
    ax.set_title(title, fontsize=8)
    ax.tick_params(labelsize=6)


def plot_tracking_grid(
    path: str | Path,
    panels: Sequence[dict],
    workspace_points=None,
    ncols: int = 4,
    suptitle: str | None = None,
) -> Path:
    """A grid of 2D tracking panels.

    Args:
        path: the PNG to write.
        panels: each ``{"title": str, "targets": (T, 2), "trials": (n_trials, T, 2)}`` in mm.
        workspace_points: ``(m, 2)`` mm, drawn as light green dots (e.g. the alpha0 dataset).
    """
    plt = _plt()
    n = len(panels)
    ncols = max(1, min(ncols, n))
    nrows = int(np.ceil(n / ncols))
    fig, axes = plt.subplots(nrows, ncols, figsize=(2.6 * ncols, 2.6 * nrows), squeeze=False)
    for ax, panel in zip(axes.ravel(), panels):
        _tracking(ax, np.asarray(panel["targets"]), panel["trials"], workspace_points, panel["title"])
    for ax in axes.ravel()[n:]:
        ax.axis("off")
    if suptitle:
        fig.suptitle(suptitle, fontsize=9)
    return save_figure(fig, path, dpi=110)


def plot_trajectories(path: str | Path, trajectories: dict, workspace_points=None) -> Path:
    """The desired trajectories (``{name: (T, 2)}``) over the working space, start marked."""
    plt = _plt()
    fig, axes = plt.subplots(1, len(trajectories), figsize=(3.2 * len(trajectories), 3.2), squeeze=False)
    for ax, (name, tg) in zip(axes.ravel(), trajectories.items()):
        tg = np.asarray(tg)
        _workspace(ax, workspace_points)
        ax.plot(tg[:, 0], tg[:, 1], ".-", color=DESIRED_COLOR, markersize=1.5, linewidth=0.6)
        ax.plot(*tg[0], "k^", markersize=5)
        ax.set_aspect("equal")
        ax.set_title(f"trajectory {name} ({len(tg)} targets; start ^)", fontsize=8)
        ax.set_xlabel("x (mm)", fontsize=7)
        ax.set_ylabel("y (mm)", fontsize=7)
        ax.tick_params(labelsize=6)
    return save_figure(fig, path, dpi=110)


def plot_switch(path: str | Path, targets, runs: dict, workspace_points=None) -> Path:
    """Table 4's figure: per switch step a 2D panel and x / y against step, the switch step in yellow.

    Args:
        targets: ``(T, 2)`` mm.
        runs: ``{switch_step: (n_trials, T, 2)}``.
    """
    plt = _plt()
    targets = np.asarray(targets)
    n = len(runs)
    fig, axes = plt.subplots(3, n, figsize=(2.8 * n, 7.0), squeeze=False)
    steps = np.arange(1, len(targets) + 1)
    for j, (switch, trials) in enumerate(runs.items()):
        trials = np.asarray(trials)
        _tracking(axes[0, j], targets, trials, workspace_points, f"kinematics only from step {switch}")
        for row, d in ((1, 0), (2, 1)):
            ax = axes[row, j]
            ax.fill_between(steps, trials[..., d].min(0), trials[..., d].max(0), color=BAND_COLOR, alpha=0.8)
            ax.plot(steps, targets[:, d], color=DESIRED_COLOR, linewidth=0.8)
            ax.plot(steps, trials[..., d].mean(0), color=REAL_COLOR, linewidth=0.6)
            ax.axvline(int(switch), color="gold", linewidth=1.2)
            ax.set_ylabel(f"{'xy'[d]} (mm)", fontsize=7)
            ax.set_xlabel("step", fontsize=7)
            ax.tick_params(labelsize=6)
    return save_figure(fig, path, dpi=110)

"""Tracking error as the paper reports it: per-step error divided by the working space, in percent.

* Four-chamber robot: the Euclidean distance (mm) between the measured tip position ``p_{t+1}`` and the
  target ``p_target_{t+1}`` the controller was given at tick ``t``, divided by the working-space side
  60.94 mm (``jaxsoft.WORKSPACE_MM``).
* 1-DOF arm: the absolute angle error (rad) divided by the working space 2.4 rad.

A table entry is the mean and the standard deviation over *all* steps of all trials (and robots) of a
group, in percent (``summarise``).
"""

from __future__ import annotations

import jax.numpy as jnp
import numpy as np

from ..plants._arm import ARM_WORKSPACE_RAD
from ..plants._robots import WORKSPACE_MM

__all__ = ["ARM_ERROR_DEFINITION", "ERROR_DEFINITION", "step_errors_pct", "summarise", "tracking_errors_pct"]

ERROR_DEFINITION = (
    f"per control step, the distance between the measured tip position and the target of that step, "
    f"divided by the working-space side {WORKSPACE_MM} mm; mean +- std over all steps of all trials and "
    f"robots of a group, in %"
)
ARM_ERROR_DEFINITION = (
    f"per control step, |tip angle - target angle| divided by the working space {ARM_WORKSPACE_RAD} rad; "
    f"mean +- std over all steps of all trials and arms, in %"
)


def tracking_errors_pct(positions, targets, workspace, xp=jnp):
    """The one definition of the tracking error: ``100 |p - target| / workspace`` per step (%).

    Args:
        positions: ``(..., T, obs)`` measured positions in the plant's units (mm, rad).
        targets: ``(..., T, obs)`` targets, same units; broadcastable against ``positions``.
        workspace: the working-space size in the same units.
        xp: the array module, ``jax.numpy`` (default; usable inside ``jit``) or ``numpy``.

    Returns:
        ``(..., T)`` errors in % of the working space.
    """
    return 100.0 * xp.linalg.norm(positions - targets, axis=-1) / workspace


def step_errors_pct(positions, targets, workspace: float | None = None) -> np.ndarray:
    """Per-step errors in percent of the working space.

    Args:
        positions: ``(..., T, obs)`` measured positions (mm or rad).
        targets: ``(..., T, obs)`` targets, same units (broadcastable).
        workspace: the working-space size; default 60.94 mm when ``obs == 2``, 2.4 rad when ``obs == 1``.

    Returns:
        ``(..., T)`` float64 numpy errors, ``100 |p - target| / workspace`` (% of the working space).
    """
    positions = np.asarray(positions, np.float64)
    targets = np.asarray(targets, np.float64)
    if workspace is None:
        workspace = WORKSPACE_MM if positions.shape[-1] == 2 else ARM_WORKSPACE_RAD
    return tracking_errors_pct(positions, targets, float(workspace), xp=np)


def summarise(errors_pct) -> dict:
    """The table entry of a group: mean and standard deviation over every step of every run.

    Args:
        errors_pct: per-step errors (%) of any shape, e.g. ``(runs, T)`` from :func:`step_errors_pct`.

    Returns:
        ``{"mean": float, "std": float, "n_steps": int}`` over every element of ``errors_pct`` (mean and
        std in %; the std is the population std, ``ddof = 0``).
    """
    e = np.asarray(errors_pct, np.float64).ravel()
    return {"mean": float(e.mean()), "std": float(e.std()), "n_steps": int(e.size)}

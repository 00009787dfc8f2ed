"""The constant-curvature (CC) baseline on the four-chamber robot, as the studies build it: alpha0's
random-actuation run, the CC model identified on it, and the integral gain chosen on alpha0 by closed loops
along a tuning circle. The controller itself (its law and identification) is
:mod:`jaxsoft.controllers._cc_pneumatic`; choosing a gain by running closed loops is a study's work, so it
lives here. ``jaxsoft controllers`` and ``jaxsoft sweep --controller cc`` obtain the CC by this one path."""

from __future__ import annotations

from collections.abc import Callable

import jax
import jax.numpy as jnp
import numpy as np

from .._errors import ConfigError

__all__ = ["alpha0_dataset", "build_pneumatic_cc", "identify_cc", "tuning_targets"]


def tuning_targets(n: int = 200, radius_mm: float = 12.0) -> np.ndarray:
    """The integral gain's tuning path: a circle about the origin (neither trajectory A nor B)."""
    s = np.linspace(0.0, 2 * np.pi, n)
    return np.stack([radius_mm * np.cos(s), radius_mm * np.sin(s)], axis=1).astype(np.float32)


def build_pneumatic_cc(positions, actions, *, period_s: float, steps: int = 1500, seed: int = 0,
                       grid=(0.0, 0.1, 0.3, 1.0, 2.0, 4.0), plant=None, log: Callable[[str], None] | None = None):
    """Identify the model on alpha0's run and choose ``I`` on alpha0 (tuning circle, grid ``I = g * mean(k)``
    per second) in ``plant`` (default ``FourChamberRobot(period_s=period_s)``, the memory model); returns
    ``((controller, params), info)`` with the identification and the grid's errors."""
    from ..controllers._cc_pneumatic import (
        PneumaticCCController,
        PneumaticCCParams,
        identify_pneumatic_cc,
        pneumatic_cc_params,
    )
    from ..loop._closed_loop import closed_loop_batch
    from ..loop._metrics import step_errors_pct
    from ..plants._pneumatic import FourChamberRobot
    from ..plants._robots import named_robots

    ident = identify_pneumatic_cc(positions, actions, period_s=period_s, steps=steps)
    if log:
        log(f"CC identified on alpha0: rmse {ident.rmse_mm:.2f} mm (initial guess {ident.initial_rmse_mm:.2f} mm)")
    ctrl = PneumaticCCController()
    k_mean = float(np.mean(ident.model.stiffness))
    gains = [g * k_mean for g in grid]
    base = pneumatic_cc_params(ident.model, 0.0, period_s)
    batched = base._replace(integral_gain=jnp.asarray(gains, jnp.float32))
    axes = PneumaticCCParams(None, 0, None)
    tg = np.broadcast_to(tuning_targets(), (len(gains), 200, 2))
    keys = jax.random.split(jax.random.PRNGKey(seed + 31), len(gains))
    plant = FourChamberRobot(period_s=period_s) if plant is None else plant
    if abs(float(plant.period_s) - float(period_s)) > 1e-12:
        raise ConfigError(f"build_pneumatic_cc: plant period {plant.period_s} s differs from period_s {period_s} s")
    res = closed_loop_batch(plant, ctrl, named_robots(["alpha0"] * len(gains)), batched,
                            tg, keys, ctrl_axes=axes)
    errors = step_errors_pct(res.positions, tg).mean(axis=1)
    best = int(np.argmin(errors))
    if log:
        log(f"CC integral gain: {gains[best]:.3g} 1/s^3 (tuning errors {np.round(errors, 2).tolist()} %)")
    info = {"model": {k: np.round(np.asarray(v), 4).tolist() for k, v in ident.model._asdict().items()},
            "rmse_mm": round(ident.rmse_mm, 3), "initial_rmse_mm": round(ident.initial_rmse_mm, 3),
            "integral_gain_grid": [round(g, 4) for g in gains], "tuning_error_pct": np.round(errors, 3).tolist(),
            "integral_gain": round(gains[best], 4),
            "summary": f"rmse {ident.rmse_mm:.2f} mm over 10-period windows; I = {gains[best]:.3g} 1/s^3 "
                       f"(chosen on alpha0, tuning circle)"}
    return (ctrl, pneumatic_cc_params(ident.model, gains[best], period_s)), info


def alpha0_dataset(plant, seed: int, n_samples: int) -> tuple[np.ndarray, np.ndarray]:
    """``(positions (T + 1, 2) mm, actions (T, 2))``: alpha0's random-actuation run on ``plant`` (a
    ``FourChamberRobot``) with ``PRNGKey(seed)``, the data the study trains its networks and identifies
    the CC on."""
    from ..learn._collect import collect
    from ..plants._robots import named_robot

    actions, positions = collect(plant, named_robot("alpha0"), jax.random.PRNGKey(seed), n_samples)
    return np.asarray(positions), np.asarray(actions)


def identify_cc(plant, positions, actions, *, steps: int, seed: int, log: Callable[[str], None] | None = None):
    """The CC baseline identified on alpha0's run ``(positions, actions)`` and its integral gain chosen on
    alpha0 in ``plant`` (``build_pneumatic_cc``): ``((controller, params), info)``. The one path by which
    the study and ``jaxsoft sweep --controller cc`` obtain the CC."""
    return build_pneumatic_cc(positions, actions, period_s=float(plant.period_s), steps=int(steps), seed=int(seed),
                              plant=plant, log=log)

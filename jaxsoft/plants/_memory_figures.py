"""Calibration figures of the plant's memory: hysteresis under a slow triangle, creep and rise time of a
held step (``jaxsoft calibrate``), and the memory-strength hook of a parameter pytree.

No measurement of the paper's robots' hysteresis, creep or step response is published. Each band below
is the range the figure takes over the stated ranges of the model's assumed parameters (one at a time,
``docs/concepts/model.md``, "Calibration"): it checks that a robot sits inside its own physical
assumptions, not that it matches a measurement.

* ``hysteresis_pct``: one chamber pair driven ``a[0]: 0 -> 1 -> 0`` as a triangle over 60 s (one action
  per control period), noise-free; the largest gap between the loading and the unloading branch of the
  tip's x position at the same actuation, in % of the excursion. Under 60 s the Maxwell branches still
  add some lag; ``hysteresis_slow_pct`` (the same triangle 10x slower) is the rate-independent part.
* ``creep_pct``: a held step ``a = (1, 0)`` from rest; the extra tip travel between 0.3 s and 10 s, in %
  of the travel at 0.3 s.
* ``rise_time_s``: the same step; 10 % to 90 % of the travel reached at 1 s (after the pneumatic and
  mechanical transients, before most of the creep), sampled every 50 ms and interpolated.
"""

from __future__ import annotations

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np

from .._errors import ParameterError
from ._rollout import rollout

HYSTERESIS_BAND_PCT = (5.0, 25.0)  # 6.3-20.7 % over friction, relaxation, slip-angle, pneumatics ranges
CREEP_BAND_PCT = (4.0, 30.0)  # 5.4-27 % over the relaxed-ratio, friction, slip-angle, relaxation-time ranges
RISE_TIME_BAND_S = (0.08, 0.6)  # 0.10-0.47 s over the chamber-volume and valve-conductance ranges
TRIANGLE_S = 60.0
STEP_HOLD_S = 10.0
STEP_SAMPLE_S = 0.05
RISE_REFERENCE_S = 1.0
CREEP_FROM_S = 0.3

# one compiled rollout per (plant, shapes): repeated figures of other robots reuse it
_rollout = jax.jit(rollout, static_argnums=(0,))


def scale_memory(params, m):
    """The same robot with its creep and hysteresis scaled by the memory strength ``m`` (>= 0): the
    relaxing stiffness ``1 / relaxed_ratio - 1``, the friction moment and the line model's third branch
    (``prony3_ratio``) are multiplied by ``m``; ``m = 0`` removes them (the body is then elastic with the relaxed
    stiffness), ``m = 1`` is the robot itself, ``m = 2`` twice its memory. The relaxation times, slip angle and
    the pneumatics (the line's lag included) are unchanged. Pure and
    traceable (vmap over ``m`` for a sweep); works on a single robot or a population.

    Args:
        params: ``FourChamberParams`` of one robot or of a population (leading axis).
        m: memory strength (dimensionless, >= 0): a scalar, or an array that broadcasts against the
            population's leading axis.

    Returns:
        ``FourChamberParams`` of the same shape with ``relaxed_ratio``, ``friction_moment`` and ``prony3_ratio``
        scaled.

    Raises:
        ParameterError: a concrete ``m`` is negative or non-finite.

    Examples:
        >>> import jaxsoft
        >>> robot = jaxsoft.named_robot("alpha0")
        >>> elastic = jaxsoft.scale_memory(robot, 0.0)                  # no creep, no hysteresis
        >>> float(elastic.relaxed_ratio), float(elastic.friction_moment)
        (1.0, 0.0)
        >>> doubled = jaxsoft.scale_memory(robot, 2.0)                  # twice the robot's memory
    """
    if not isinstance(m, jax.core.Tracer):
        arr = np.asarray(m, dtype=float)
        if not np.all(np.isfinite(arr)) or np.any(arr < 0):
            raise ParameterError(f"memory strength m must be finite and >= 0, got {m!r}")
    m = jnp.asarray(m, jnp.asarray(params.relaxed_ratio).dtype)
    relaxing = 1.0 / params.relaxed_ratio - 1.0
    return params._replace(relaxed_ratio=1.0 / (1.0 + m * relaxing), friction_moment=m * params.friction_moment,
                           prony3_ratio=m * params.prony3_ratio)


def _check_scale(value, name: str) -> None:
    if not isinstance(value, jax.core.Tracer):
        arr = np.asarray(value, dtype=float)
        if not np.all(np.isfinite(arr)) or np.any(arr < 0):
            raise ParameterError(f"{name} must be finite and >= 0, got {value!r}")


def scale_relaxation(params, r):
    """The same robot with its relaxation scaled by ``r`` (>= 0), its friction left as it is: the relaxing
    stiffness ``1 / relaxed_ratio - 1`` of the silicone's two Maxwell branches and the line model's third branch
    (``prony3_ratio``) are multiplied by ``r``; the relaxed (long-term) stiffness, the relaxation times and
    everything else stay. ``r = 0`` is an elastic body with the relaxed stiffness, ``r = 1`` the robot itself.
    Pure and traceable; works on a single robot or a population (``r`` broadcasts against its leading axis).

    Raises:
        ParameterError: a concrete ``r`` is negative or non-finite.

    Examples:
        >>> import jaxsoft
        >>> robot = jaxsoft.named_robot("alpha0")
        >>> float(jaxsoft.relaxation_share(jaxsoft.scale_relaxation(robot, 0.0)))
        0.0
    """
    _check_scale(r, "relaxation scale r")
    r = jnp.asarray(r, jnp.asarray(params.relaxed_ratio).dtype)
    relaxing = 1.0 / params.relaxed_ratio - 1.0
    return params._replace(relaxed_ratio=1.0 / (1.0 + r * relaxing), prony3_ratio=r * params.prony3_ratio)


def relaxation_share(params):
    """The share of the instantaneous bending stiffness that relaxes away under a held bend: the Maxwell
    branches' stiffness over the instantaneous stiffness, ``(1/relaxed_ratio - 1 + prony3_ratio) /
    (1/relaxed_ratio + prony3_ratio)`` (0: elastic; the line model's alpha0: 0.37)."""
    relaxing = 1.0 / params.relaxed_ratio - 1.0 + params.prony3_ratio
    return relaxing / (1.0 + relaxing)


def scale_line(params, s):
    """The same robot with the pneumatic line's time constant ``line_tau_s`` (and the quasi-static model's
    chamber time constants ``chamber_tau_s``) multiplied by ``s`` (> 0): the response-time scale of the supply
    chain ahead of the valves' orifices. The orifice stage (valve conductance, chamber volume), the transport
    delay and the body are unchanged. Pure and traceable; works on one robot or a population.

    Raises:
        ParameterError: a concrete ``s`` is not finite and > 0.
    """
    _check_scale(s, "line time scale s")
    if not isinstance(s, jax.core.Tracer) and np.any(np.asarray(s, float) <= 0):
        raise ParameterError(f"line time scale s must be > 0, got {s!r}")
    s = jnp.asarray(s, jnp.asarray(params.line_tau_s).dtype)
    tau = params.chamber_tau_s
    s_ch = s[..., None] if jnp.ndim(s) and jnp.ndim(tau) > jnp.ndim(s) else s
    return params._replace(line_tau_s=s * params.line_tau_s, chamber_tau_s=s_ch * tau)


def quiet(params):
    """The same robot without actuation or tracker noise."""
    return params._replace(actuation_noise_bar=jnp.zeros_like(params.actuation_noise_bar),
                           sensor_noise_mm=jnp.zeros_like(params.sensor_noise_mm))


def triangle_actions(n_steps: int) -> jnp.ndarray:
    """``(n_steps, 2)`` actions: ``a[0]`` rises linearly from ``1 / half`` to 1 over the first half of the
    steps and falls back to 0, ``a[1] = 0``. ``n_steps`` must be even."""
    half = n_steps // 2
    up = jnp.arange(1, half + 1) / half
    a0 = jnp.concatenate([up, up[::-1] - 1.0 / half])
    return jnp.stack([a0, jnp.zeros_like(a0)], axis=-1)


def loop_gap_pct(actuation: np.ndarray, x: np.ndarray) -> float:
    """Largest gap between the loading (first half) and the unloading (second half) branch of ``x``
    against ``actuation``, in % of the excursion ``max(x) - x_rest`` (``x_rest = 0``)."""
    half = len(actuation) // 2
    a_up, x_up = actuation[:half], x[:half]
    a_dn, x_dn = actuation[half:][::-1], x[half:][::-1]
    grid = np.linspace(max(a_up[0], a_dn[0]), min(a_up[-1], a_dn[-1]), 201)
    gap = np.abs(np.interp(grid, a_dn, x_dn) - np.interp(grid, a_up, x_up))
    return float(100.0 * gap.max() / np.max(np.abs(x)))


def triangle_loop(plant, params, duration_s: float = TRIANGLE_S):
    """Actuation ``a[0]`` and tip x (mm) of a noise-free robot under the triangle of ``duration_s``."""
    n = 2 * round(duration_s / plant.period_s / 2)
    actions = triangle_actions(n)
    obs = _rollout(plant, quiet(params), actions, jax.random.PRNGKey(0))
    return np.asarray(actions[:, 0]), np.asarray(obs[:, 0])


def step_response(plant, params, hold_s: float = STEP_HOLD_S, sample_s: float = STEP_SAMPLE_S):
    """Times (s, from the step) and tip x (mm) of a noise-free robot after a held step ``a = (1, 0)``
    from rest, sampled every ``sample_s`` (the plant re-run at that period)."""
    delay = np.asarray(params.delay_s)
    if np.any(delay > sample_s):
        raise ParameterError(f"delay_s {float(np.max(delay))} exceeds the step-response sample period {sample_s} s")
    fine = dataclasses.replace(plant, period_s=sample_s, n_substeps=max(2, round(plant.n_substeps * sample_s / plant.period_s)))
    n = round(hold_s / sample_s)
    actions = jnp.tile(jnp.array([1.0, 0.0]), (n, 1))
    obs = _rollout(fine, quiet(params), actions, jax.random.PRNGKey(0))
    t = sample_s * np.arange(0, n + 1)
    x = np.concatenate([[0.0], np.asarray(obs[:, 0])])
    return t, x


def _crossing(t: np.ndarray, x: np.ndarray, level: float) -> float:
    """First time ``x`` reaches ``level`` (linear interpolation between samples)."""
    i = int(np.argmax(x >= level))
    if x[i] < level:
        return float("nan")
    if i == 0:
        return float(t[0])
    return float(t[i - 1] + (level - x[i - 1]) / (x[i] - x[i - 1]) * (t[i] - t[i - 1]))


def step_figures(t: np.ndarray, x: np.ndarray) -> dict:
    """``creep_pct`` and ``rise_time_s`` (see the module docstring) of a step response."""
    at = lambda time: float(np.interp(time, t, x))
    ref = at(RISE_REFERENCE_S)
    rise = _crossing(t, x, 0.9 * ref) - _crossing(t, x, 0.1 * ref)
    creep = 100.0 * (at(STEP_HOLD_S) - at(CREEP_FROM_S)) / at(CREEP_FROM_S)
    return {"creep_pct": creep, "rise_time_s": rise}


def memory_figures(plant, params) -> dict:
    """The memory figures of one robot (JSON-ready): hysteresis, creep and rise time (see the module
    docstring), as ``jaxsoft calibrate`` checks them. Runs three noise-free rollouts (a 60 s and a 600 s
    triangle, a 10 s step), so it takes seconds.

    Args:
        plant: a ``FourChamberRobot`` (its period and sub-steps are used; the step response re-runs it
            at a 50 ms period).
        params: one robot's ``FourChamberParams`` (no leading axis); its ``delay_s`` must not exceed 50 ms.

    Returns:
        A dict: ``hysteresis_pct`` and ``hysteresis_slow_pct`` (% of the excursion), ``creep_pct`` (% of
        the 0.3 s travel), ``rise_time_s`` (s), and ``bands``: for ``hysteresis_pct``, ``creep_pct`` and
        ``rise_time_s`` a dict ``{"value", "low", "high", "ok"}``.

    Raises:
        ParameterError: the robot's transport delay exceeds the 50 ms sample period of the step response.
    """
    a, x = triangle_loop(plant, params, TRIANGLE_S)
    a_slow, x_slow = triangle_loop(plant, params, 10 * TRIANGLE_S)
    t, xs = step_response(plant, params)
    figures = {"hysteresis_pct": loop_gap_pct(a, x), "hysteresis_slow_pct": loop_gap_pct(a_slow, x_slow),
               **step_figures(t, xs)}

    def band(value, limits):
        low, high = limits
        return {"value": value, "low": low, "high": high, "ok": bool(low <= value <= high)}

    figures["bands"] = {
        "hysteresis_pct": band(figures["hysteresis_pct"], HYSTERESIS_BAND_PCT),
        "creep_pct": band(figures["creep_pct"], CREEP_BAND_PCT),
        "rise_time_s": band(figures["rise_time_s"], RISE_TIME_BAND_S),
    }
    return figures

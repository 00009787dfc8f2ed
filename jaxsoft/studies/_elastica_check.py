"""A check of ``SoftArm`` (the PRB chain) against the PyElastica rod :class:`jaxsoft.ElasticaArm`: static bend,
step response, first modes and one closed loop (``experiments/elastica_check.py``,
``docs/measurements/rods.md``).
"""

from __future__ import annotations

import functools
import math
import time
from collections.abc import Sequence
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np

from ..plants._arm import ARM_WORKSPACE_RAD, ArmParams, SoftArm, arm_params
from ..plants._elastica import ElasticaArm, import_elastica

__all__ = [
    "ElasticaArm",
    "cantilever_first_mode",
    "closed_loop_targets",
    "compare_with_prb",
    "elastica_first_mode",
    "import_elastica",
    "prb_first_mode",
    "prb_response",
    "prb_substeps",
]


def prb_substeps(n_links: int, period_s: float, joints: str = "midpoint") -> int:
    """Tsit5 steps per ``period_s`` that resolve an ``n_links`` PRB arm. Joints at the segments' bases: a step
    of at most 0.05 s up to 4 links (20 per second), ``0.05 (4 / n)^2`` s beyond (the relative-joint modes
    stiffen about as ``n^2``; 80 per second for 8 links, as ``tests/plants/test_plants.py``). Joints at the
    midpoints: the short tip link raises the fastest mode about 1.45x (49 against 34 rad/s at 4 links), and
    a full-range swing of the softest arm needs 60 steps per second: ``(1 / 60) (4 / n)^2`` s."""
    h0 = 0.05 if joints == "base" else 1.0 / 60.0
    h = h0 if n_links <= 4 else h0 * (4.0 / n_links) ** 2
    return max(1, math.ceil(period_s / h - 1e-9))


@functools.cache
def _prb_rollout(n_links: int, period_s: float, joints: str = "midpoint"):
    """A compiled noise-free open-loop rollout of the PRB arm (one compilation per chain, period and layout)."""
    from ..plants._rollout import rollout

    arm = SoftArm(period_s=period_s, n_links=n_links, n_substeps=prb_substeps(n_links, period_s, joints), joints=joints)
    return jax.jit(lambda p, a: rollout(arm, p, a, jax.random.PRNGKey(0)))


def _quiet(params: ArmParams) -> ArmParams:
    return params._replace(actuation_noise=jnp.zeros_like(params.actuation_noise),
                           sensor_noise_rad=jnp.zeros_like(params.sensor_noise_rad))


def prb_response(params: ArmParams, action: float, duration_s: float, sample_s: float, n_links: int,
                 joints: str = "midpoint") -> np.ndarray:
    """Noise-free PRB tip angles (rad) every ``sample_s`` under a held ``action``, shape ``(n_samples,)``."""
    n = max(1, round(duration_s / sample_s))
    actions = jnp.full((n, 1), action, jnp.asarray(params.bend_stiffness).dtype)
    return np.asarray(_prb_rollout(n_links, float(sample_s), joints)(_quiet(params), actions))[:, 0].astype(np.float64)


def prb_first_mode(params: ArmParams, n_links: int, joints: str = "midpoint") -> float:
    """Undamped first natural frequency (rad/s) of the ``n_links`` PRB arm (``joints`` layout), linearised
    about rest."""
    arm = SoftArm(n_links=n_links, joints=joints)
    p = params._replace(damping_rate=jnp.zeros_like(params.damping_rate))
    zeros = jnp.zeros(n_links, jnp.asarray(p.bend_stiffness).dtype)
    accel = jax.jit(jax.jacfwd(lambda q: arm._vector_field(0.0, (q, zeros), (p, 0.0))[1]))(zeros)
    return float(np.sqrt(np.min(np.abs(np.linalg.eigvals(np.asarray(accel, np.float64))))))


def cantilever_first_mode(params: ArmParams) -> float:
    """First bending frequency (rad/s) of the Euler-Bernoulli cantilever: ``1.8751^2 sqrt(E I / (rho A L^4))``."""
    e, r, length = (float(params.youngs_modulus_pa), float(params.radius_m), float(params.length_m))
    inertia = math.pi * r**4 / 4.0
    return 1.8751**2 * math.sqrt(e * inertia / (float(params.mass_kg) / length * length**4))


def elastica_first_mode(params: ArmParams, n_elements: int = 30, duration_s: float = 20.0,
                        safety: float = 0.25) -> float:
    """First bending frequency (rad/s) of the undamped rod: the peak of the (Hann-windowed, zero-padded)
    spectrum of the tip angle's free vibration after a small moment step (2 % of ``max_torque``), sampled
    every 0.01 s for ``duration_s``."""
    rod = ElasticaArm(params._replace(damping_rate=jnp.zeros_like(params.damping_rate)), n_elements=n_elements,
                      safety=safety)
    sample = 0.01
    y = rod.advance(0.02 * rod.max_torque, duration_s, sample)
    y = (y - y.mean()) * np.hanning(y.size)
    n_fft = 1 << 16
    spectrum = np.abs(np.fft.rfft(y, n_fft))
    omega = 2.0 * np.pi * np.fft.rfftfreq(n_fft, sample)
    return float(omega[1 + np.argmax(spectrum[1:])])


def _diff_stats(a: np.ndarray, b: np.ndarray) -> dict:
    d = np.asarray(a, np.float64) - np.asarray(b, np.float64)
    max_rad, rms_rad = float(np.max(np.abs(d))), float(np.sqrt(np.mean(d**2)))
    return {
        "max_rad": max_rad,
        "rms_rad": rms_rad,
        "max_pct_workspace": 100.0 * max_rad / ARM_WORKSPACE_RAD,
        "rms_pct_workspace": 100.0 * rms_rad / ARM_WORKSPACE_RAD,
    }


def _rise_time(times: np.ndarray, tips: np.ndarray, final: float, fraction: float = 0.9) -> float:
    """First sample time at which the response reaches ``fraction`` of ``final`` (s; nan if never)."""
    hit = np.nonzero(tips >= fraction * final)[0]
    return float(times[hit[0]]) if hit.size else float("nan")


def closed_loop_targets(n_steps: int = 20) -> np.ndarray:
    """Desired tip angles ``(n_steps, 1)`` (rad) of the closed-loop check: up from rest to 2.0 rad and back,
    ``qbar(s) = 1.0 (1 - cos 2 pi s)``, ``s = (t + 1) / n_steps`` (row ``t`` is the target of tick ``t``)."""
    s = np.arange(1, n_steps + 1) / n_steps
    return (1.0 * (1.0 - np.cos(2.0 * np.pi * s)))[:, None]


def run_rod_closed_loop(host, plant_reset, plant_step, targets: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Drive a plant through a :class:`HostController`; returns the tip angles after each tick and the actions."""
    host.reset()
    obs = np.asarray(plant_reset(), np.float64)
    tips, actions = [], []
    for target in targets:
        action = host(obs, target)
        obs = np.asarray(plant_step(action), np.float64)
        tips.append(obs.copy())
        actions.append(np.asarray(action, np.float64))
    return np.stack(tips), np.stack(actions)


def compare_with_prb(
    *,
    youngs_moduli: Sequence[float] = (5e3, 10e3, 15e3),
    poisson_ratio: float = 0.5,
    n_elements: int = 30,
    safety: float = 0.25,
    static_action: float = 0.4,
    static_settle_s: float = 12.0,
    step_youngs_moduli: Sequence[float] = (10e3,),
    step_action: float = 0.4,
    step_duration_s: float = 5.0,
    sample_s: float = 0.1,
    prb_links: Sequence[int] = (1, 4, 8),
    closed_loop_steps: int = 20,
    closed_loop_links: int = 4,
    closed_loop_solver: str = "iterative",
    first_mode_s: float = 20.0,
) -> dict[str, Any]:
    """Check ``SoftArm`` (the PRB chain) against a PyElastica Cosserat rod of the same arm. Noise-free.

    Long on purpose: a script-like sequence of four independent checks (a)-(d) over one set of rods, each
    a few lines of setup around a library call; it is the body of ``experiments/elastica_check.py``.

    (a) ``static``: for each ``E`` in ``youngs_moduli`` the rod's tip angle after ``static_settle_s`` under
        ``tau = static_action * max_torque``, against ``tau / k``, the PRB arm (4 links, same settle time)
        and the rod's own discrete prediction ``tau (L - L/n) / (E I)``; relative differences.
    (b) ``step``: for each ``E`` in ``step_youngs_moduli`` the tip angle every ``sample_s`` over
        ``step_duration_s`` from rest under a step ``step_action``; the rod against the PRB arm with each of
        ``prb_links`` links: max and RMS differences (rad and % of the 2.4 rad working space), final
        values, 90 % rise times, and the first natural frequencies (undamped): the rod's (from a
        ``first_mode_s`` free vibration; 0 skips it), each PRB chain's, and the Euler-Bernoulli cantilever's.
    (c) ``closed_loop``: ``closed_loop_steps`` ticks (one control period of 1 s each) of the 1x1 kinematics
        controller (positions normalised by 2.4 rad) through one :class:`HostController` on the rod, then
        on the PRB arm (``closed_loop_links`` links), tracking ``closed_loop_targets``: the tracking error
        (% of 2.4 rad, mean +- std, as ``jaxsoft.loop._metrics``) on each, the difference between the two
        trajectories, and how often the controller step was traced (1: the same compiled step drove both).
        Skipped when ``closed_loop_steps == 0``.

    Returns:
        a JSON-serialisable dict with the settings, the three sections and wall times (s).
    """
    from ..controllers._interface import HostController
    from ..controllers._kinematics import KinematicsController
    from ..loop._metrics import step_errors_pct, summarise

    out: dict[str, Any] = {
        "settings": {
            "n_elements": n_elements, "safety": safety, "poisson_ratio": poisson_ratio, "noise": "none",
            "static_action": static_action, "static_settle_s": static_settle_s, "step_action": step_action,
            "step_duration_s": step_duration_s, "sample_s": sample_s, "prb_links": list(prb_links),
            "prb_substeps_per_s": {str(n): prb_substeps(n, 1.0, "midpoint") for n in prb_links},
            "prb_joints": "midpoint",
            "workspace_rad": ARM_WORKSPACE_RAD,
        },
        "wall_s": {},
    }

    t0 = time.perf_counter()
    static = []
    for e in youngs_moduli:
        p = arm_params(e, poisson_ratio)
        rod = ElasticaArm(p, n_elements=n_elements, safety=safety)
        tau = static_action * rod.max_torque
        before = rod.advance(tau, static_settle_s - 1.0)[-1]
        tip = float(rod.advance(tau, 1.0)[-1])
        tau_over_k = float(tau / p.bend_stiffness)
        prb = float(prb_response(p, static_action, static_settle_s, 1.0, 4)[-1])
        inertia = math.pi * rod.radius_m**4 / 4.0
        phi = float(e * inertia / p.length_m / p.bend_stiffness - 1.0)
        discrete = rod.discrete_static_bend(tau)
        static.append({
            "youngs_modulus_pa": e,
            "dt_s": rod.dt,
            "stability_limit_s": rod.stability_limit_s,
            "elastica_rad": tip,
            "elastica_drift_last_s_rad": abs(tip - float(before)),
            "tau_over_k_rad": tau_over_k,
            "prb4_rad": prb,
            "discrete_rod_rad": discrete,
            "rel_elastica_vs_tau_over_k": tip / tau_over_k - 1.0,
            "rel_elastica_vs_prb4": tip / prb - 1.0,
            "rel_elastica_vs_discrete_rod": tip / discrete - 1.0,
            "shear_factor_phi": phi,
            "expected_rel_vs_tau_over_k": (1.0 - 1.0 / n_elements) / (1.0 + phi) - 1.0,
        })
    out["static"] = static
    out["wall_s"]["static"] = round(time.perf_counter() - t0, 2)

    t0 = time.perf_counter()
    steps = []
    for e in step_youngs_moduli:
        p = arm_params(e, poisson_ratio)
        rod = ElasticaArm(p, n_elements=n_elements, safety=safety)
        tips = rod.advance(step_action * rod.max_torque, step_duration_s, sample_s)
        times = sample_s * np.arange(1, tips.size + 1)
        entry: dict[str, Any] = {
            "youngs_modulus_pa": e,
            "elastica_final_rad": float(tips[-1]),
            "elastica_rise90_s": _rise_time(times, tips, float(tips[-1])),
            "cantilever_first_mode_rad_s": cantilever_first_mode(p),
            "elastica_first_mode_rad_s": (elastica_first_mode(p, n_elements, first_mode_s, safety)
                                          if first_mode_s > 0 else None),
            "damping_rate_per_s": float(p.damping_rate),
            "prb": {},
        }
        for n in prb_links:
            q = prb_response(p, step_action, step_duration_s, sample_s, n)
            m = min(q.size, tips.size)
            entry["prb"][str(n)] = {
                **_diff_stats(q[:m], tips[:m]),
                "final_rad": float(q[m - 1]),
                "rise90_s": _rise_time(times[:m], q[:m], float(q[m - 1])),
                "first_mode_rad_s": prb_first_mode(p, n),
            }
        steps.append(entry)
    out["step"] = steps
    out["wall_s"]["step"] = round(time.perf_counter() - t0, 2)

    if closed_loop_steps > 0:
        t0 = time.perf_counter()
        kin = KinematicsController(obs_dim=1, act_dim=1, solver=closed_loop_solver)
        host = HostController(kin, kin.default_params(pos_scale=ARM_WORKSPACE_RAD, pos_offset=[0.0]))
        targets = closed_loop_targets(closed_loop_steps)
        p = _quiet(arm_params(10e3, poisson_ratio))
        rod = ElasticaArm(p, n_elements=n_elements, safety=safety)
        rod_tips, rod_actions = run_rod_closed_loop(host, rod.reset, rod.step, targets)

        arm = SoftArm(n_links=closed_loop_links, n_substeps=prb_substeps(closed_loop_links, 1.0, "midpoint"))
        arm_step = jax.jit(arm.step)
        holder = {}

        def prb_reset():
            holder["state"] = arm.init(p)
            return np.asarray(arm.position(p, holder["state"]))

        def prb_step(action):
            holder["state"], obs = arm_step(p, holder["state"], jnp.asarray(action), jax.random.PRNGKey(0))
            return np.asarray(obs)

        prb_tips, prb_actions = run_rod_closed_loop(host, prb_reset, prb_step, targets)
        out["closed_loop"] = {
            "controller": f"KinematicsController(obs_dim=1, act_dim=1, solver={closed_loop_solver!r}), "
                          f"pos_scale {ARM_WORKSPACE_RAD} rad",
            "n_steps": closed_loop_steps,
            "prb_links": closed_loop_links,
            "targets_rad": targets[:, 0].round(4).tolist(),
            "elastica_tips_rad": rod_tips[:, 0].round(4).tolist(),
            "prb_tips_rad": prb_tips[:, 0].round(4).tolist(),
            "elastica_error_pct": summarise(step_errors_pct(rod_tips, targets)),
            "prb_error_pct": summarise(step_errors_pct(prb_tips, targets)),
            "tips_difference": _diff_stats(rod_tips, prb_tips),
            "max_action_difference": float(np.max(np.abs(rod_actions - prb_actions))),
            "controller_traces": host.trace_count,
        }
        out["wall_s"]["closed_loop"] = round(time.perf_counter() - t0, 2)
    return out

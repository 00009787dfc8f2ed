"""The constant-curvature (CC) model-based baseline on the four-chamber robot (the arm's Eq. 6-7 in 2-D).

**Model.** The robot is lumped into its tip position ``p`` (mm, two bending directions) with a linear
second-order model per tick, the action held over the period::

    p'' + C p' + K (p - p_rest) = G a

``K = diag(k)`` (1/s^2) and ``C = diag(c)`` (1/s) are the stiffness and damping per unit inertia of the
arm's Eq. 6 (the inertia ``B`` is not identifiable apart from the input gain and is 1), ``G`` (2x2,
mm/s^2 per unit actuation) maps the two actuation values to the bending moment, ``p_rest`` (mm) is the
unactuated tip position. One period is the exact zero-order-hold map of the linear ODE
(``jax.scipy.linalg.expm`` of the augmented system), differentiable in the parameters.

**Identification** (:func:`identify_pneumatic_cc`): as the arm's (:func:`jaxsoft.identify_cc`), by
gradients on a run of alpha0 (``positions (T + 1, 2)`` mm, ``actions (T, 2)``): multiple shooting over
windows of ``window`` periods, each starting from the measured position and its own free initial rate,
optax Adam on the mean squared position error; ``k`` and ``c`` as logarithms (positive by construction),
``G`` relative to its initial guess, ``p_rest`` in mm.

**Controller (the arm's Eq. 7)** (:class:`PneumaticCCController`)::

    u_t = pbar'' + C pbar' + K (pbar - p_rest) + I * integral(pbar - p)     (mm/s^2)
    a_t = clip(argmin ||G a - u_t||, -1, 1)

with ``pbar = pbar_{t+1}`` the target, backward differences of the targets over the period for
``pbar'`` and ``pbar''`` and the rectangle rule for the integral, exactly as the arm's controller. The
integral is clamped per axis so that ``|I * integral|`` never exceeds what full actuation can give
(``sum_j |G_ij|``; anti-windup). The integral gain is chosen on alpha0 only, on a tuning circle that is
neither trajectory A nor B (by the studies: ``jaxsoft.studies._cc_baseline.build_pneumatic_cc``).
"""

from __future__ import annotations

import dataclasses
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
import optax

from .._errors import ConfigError, DatasetError, ParameterError
from .._types import Action, Array, Float, Observation, Scalar

__all__ = [
    "PneumaticCCModel",
    "PneumaticCCParams",
    "PneumaticCCState",
    "PneumaticCCController",
    "identify_pneumatic_cc",
    "pneumatic_period_map",
]


class PneumaticCCModel(NamedTuple):
    """``p'' + C p' + K (p - p_rest) = G a``: ``stiffness`` (2,) 1/s^2, ``damping`` (2,) 1/s, ``gain`` (2, 2)
    mm/s^2, ``rest`` (2,) mm."""

    stiffness: Float[Array, "2"]
    damping: Float[Array, "2"]
    gain: Float[Array, "2 2"]
    rest: Float[Array, "2"]


def pneumatic_period_map(model: PneumaticCCModel, period_s):
    """``(Phi (4, 4), Gamma (4, 2))`` of one period with the action held: ``x+ = Phi x + Gamma a``,
    ``x = (p - p_rest, p')``; the exact zero-order hold by the matrix exponential of the augmented system."""
    dtype = jnp.result_type(model.gain, float)
    z2, i2 = jnp.zeros((2, 2), dtype), jnp.eye(2, dtype=dtype)
    a = jnp.block([[z2, i2], [-jnp.diag(model.stiffness), -jnp.diag(model.damping)]])
    b = jnp.concatenate([z2, model.gain], axis=0)
    aug = jnp.block([[a, b], [jnp.zeros((2, 6), dtype)]]) * period_s
    e = jax.scipy.linalg.expm(aug)
    return e[:4, :4], e[:4, 4:]


def _propagate(phi, gamma, rest, p0, v0, actions):
    def body(x, a):
        x = phi @ x + gamma @ a
        return x, x[:2] + rest

    _, ps = jax.lax.scan(body, jnp.concatenate([p0 - rest, v0]), actions)
    return ps


class IdentifyResult(NamedTuple):
    """``model``, ``rmse_mm`` of the windowed fit at the last step, ``initial_rmse_mm``, ``loss_history`` (mm^2)."""

    model: PneumaticCCModel
    rmse_mm: float
    initial_rmse_mm: float
    loss_history: np.ndarray


def _initial_model(positions, period_s) -> PneumaticCCModel:
    """First-principles guess: a mode of about half a cycle per period (``omega = pi / T``), damping
    ratio 0.7, and a static gain of a working-space half-side (30 mm) per unit actuation."""
    omega = np.pi / period_s
    k = omega**2
    return PneumaticCCModel(stiffness=np.full(2, k), damping=np.full(2, 1.4 * omega), gain=30.0 * k * np.eye(2),
                            rest=np.asarray(positions[0], float))


def _fit(init, p0, v0, acts, obs, period_s, steps, lr):
    def model_of(theta):
        log_k, log_c, g_rel, rest = theta
        return PneumaticCCModel(init.stiffness * jnp.exp(log_k), init.damping * jnp.exp(log_c),
                                g_rel * (30.0 * init.stiffness[0]), rest)

    def loss_fn(theta, rates):
        model = model_of(theta)
        phi, gamma = pneumatic_period_map(model, period_s)
        pred = jax.vmap(lambda a, b, u: _propagate(phi, gamma, model.rest, a, b, u))(p0, rates, acts)
        return jnp.mean((pred - obs) ** 2)

    theta0 = ((jnp.zeros(2), jnp.zeros(2), init.gain / (init.stiffness[0] * 30.0), init.rest), v0)
    tx = optax.adam(lr)
    grad_fn = jax.value_and_grad(lambda th: loss_fn(*th))

    def body(carry, _):
        th, opt_state = carry
        loss, g = grad_fn(th)
        updates, opt_state = tx.update(g, opt_state, th)
        return (optax.apply_updates(th, updates), opt_state), loss

    (theta, _), losses = jax.lax.scan(body, (theta0, tx.init(theta0)), None, length=steps)
    return model_of(theta[0]), losses


_fit_jit = jax.jit(_fit, static_argnames=("steps",))


def identify_pneumatic_cc(positions, actions, *, period_s: float, window: int = 10, steps: int = 1500,
                          lr: float = 0.02) -> IdentifyResult:
    """Fit the model to a run (see the module docstring).

    Args:
        positions: ``(T + 1, 2)`` mm, ``positions[0]`` before the first action; actions: ``(T, 2)``.
        period_s: control period of the run (s). window: periods per shooting window. steps, lr: Adam.
    Raises:
        DatasetError: wrong shapes, non-finite values, too few samples for one window.
        ParameterError: a fit that diverged.
    """
    positions = np.asarray(positions, np.float64)
    actions = np.asarray(actions, np.float64)
    if positions.ndim != 2 or positions.shape[1] != 2 or actions.shape != (positions.shape[0] - 1, 2):
        raise DatasetError(f"identification needs positions (T + 1, 2) and actions (T, 2), got {positions.shape} "
                           f"and {actions.shape}")
    if not (np.all(np.isfinite(positions)) and np.all(np.isfinite(actions))):
        raise DatasetError("identification data contain non-finite values")
    n_win = actions.shape[0] // window
    if n_win < 1:
        raise DatasetError(f"{actions.shape[0]} samples are too few for one window of {window}")
    starts = np.arange(n_win) * window
    p0 = positions[starts]
    v0 = (positions[starts + 1] - positions[starts]) / period_s
    acts = np.stack([actions[s : s + window] for s in starts])
    obs = np.stack([positions[s + 1 : s + window + 1] for s in starts])
    f32 = lambda x: jnp.asarray(x, jnp.float32)  # noqa: E731
    init = PneumaticCCModel(*(f32(v) for v in _initial_model(positions, period_s)))
    model, losses = _fit_jit(init, f32(p0), f32(v0), f32(acts), f32(obs), f32(period_s), steps=int(steps), lr=f32(lr))
    losses = np.asarray(losses)
    if not (all(np.all(np.isfinite(np.asarray(v))) for v in model) and np.isfinite(losses[-1])):
        raise ParameterError("the CC identification diverged (non-finite loss); lower lr")
    return IdentifyResult(PneumaticCCModel(*(np.asarray(v) for v in model)), float(np.sqrt(losses[-1])),
                          float(np.sqrt(losses[0])), losses)


class PneumaticCCParams(NamedTuple):
    """The model, the integral gain ``I`` (1/s^3) and the control period (s); traced, vmappable."""

    model: PneumaticCCModel
    integral_gain: Scalar
    period_s: Scalar


class PneumaticCCState(NamedTuple):
    """``targets (2, 2)``: ``[pbar_{t-1}, pbar_t]`` (mm); ``integral (2,)`` (mm s); ``t`` ticks taken."""

    targets: Float[Array, "2 2"]
    integral: Float[Array, "2"]
    t: Array


def pneumatic_cc_params(model: PneumaticCCModel, integral_gain: float, period_s: float, dtype=jnp.float32):
    """Validated :class:`PneumaticCCParams`.

    Raises:
        ParameterError: non-positive stiffness, negative damping or gain, non-finite values.
    """
    checks = {"stiffness": (model.stiffness, "> 0"), "damping": (model.damping, ">= 0"),
              "integral_gain": (integral_gain, ">= 0"), "period_s": (period_s, "> 0")}
    for name, (v, rule) in checks.items():
        arr = np.asarray(v, float)
        ok = np.all(np.isfinite(arr)) and (np.all(arr > 0) if rule == "> 0" else np.all(arr >= 0))
        if not ok:
            raise ParameterError(f"CC controller parameter {name} must be finite and {rule}, got {v!r}")
    if not (np.all(np.isfinite(np.asarray(model.gain))) and np.all(np.isfinite(np.asarray(model.rest)))):
        raise ParameterError("CC controller parameters gain and rest must be finite")
    model = PneumaticCCModel(*(jnp.asarray(v, dtype) for v in model))
    return PneumaticCCParams(model, jnp.asarray(integral_gain, dtype), jnp.asarray(period_s, dtype))


@dataclasses.dataclass(frozen=True)
class PneumaticCCController:
    """The arm's Eq. 7 on the four-chamber robot (obs and action ``(2,)``); see the module docstring."""

    obs_dim: int = 2
    act_dim: int = 2

    def __post_init__(self):
        if (self.obs_dim, self.act_dim) != (2, 2):
            raise ConfigError(f"the pneumatic CC controller is for the four-chamber robot (2, 2), got "
                              f"{(self.obs_dim, self.act_dim)}")

    def init(self, params: PneumaticCCParams, first_observation: Observation) -> PneumaticCCState:
        obs = jnp.asarray(first_observation)
        dtype = obs.dtype if jnp.issubdtype(obs.dtype, jnp.floating) else jnp.float32
        return PneumaticCCState(jnp.broadcast_to(obs.astype(dtype), (2, 2)), jnp.zeros((2,), dtype),
                                jnp.zeros((), jnp.int32))

    def step(self, params: PneumaticCCParams, state: PneumaticCCState, observation: Observation,
             target: Observation) -> tuple[PneumaticCCState, Action]:
        dtype = state.integral.dtype
        m = params.model
        q = jnp.asarray(observation, dtype)
        pbar_next = jnp.asarray(target, dtype)
        pbar_next = jnp.where(jnp.isfinite(pbar_next), pbar_next, state.targets[1])
        pbar_prev, pbar_now = state.targets[0], state.targets[1]
        T = params.period_s
        reach = jnp.sum(jnp.abs(m.gain), axis=1)  # mm/s^2 at full actuation, per axis
        limit = reach / jnp.maximum(params.integral_gain, 1e-30)
        integral = jnp.clip(state.integral + T * jnp.where(jnp.isfinite(q), pbar_now - q, 0.0), -limit, limit)
        qd = (pbar_next - pbar_now) / T
        qdd = (pbar_next - 2.0 * pbar_now + pbar_prev) / T**2
        u = qdd + m.damping * qd + m.stiffness * (pbar_next - m.rest) + params.integral_gain * integral
        gram = m.gain.T @ m.gain
        reg = 1e-9 * jnp.trace(gram) * jnp.eye(2, dtype=dtype)
        a = jnp.linalg.solve(gram + reg, m.gain.T @ u)
        a = jnp.where(jnp.all(jnp.isfinite(a)), jnp.clip(a, -1.0, 1.0), 0.0)
        return PneumaticCCState(jnp.stack([pbar_now, pbar_next]), integral, state.t + 1), a

    def observe_action(self, state: PneumaticCCState, applied_action: Action) -> PneumaticCCState:
        """The CC law does not use past actions: the state is returned unchanged."""
        return state

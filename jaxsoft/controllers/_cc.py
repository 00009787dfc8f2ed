"""The constant-curvature (CC) model-based baseline of the simulation study (section V-D, Eq. 6-7).

**Model (Eq. 6).** The arm is lumped into one bending angle ``q`` (rad) with

    B q'' + C q' + K q = tau,

``B`` inertia (N m s^2 / rad), ``C`` damping (N m s / rad), ``K`` stiffness (N m / rad), ``tau`` the
bending moment (N m). With the torque held over each control period the model is linear, so one period is
the exact map ``x_{t+1} = Phi x_t + Gamma tau_t`` (``x = (q, q')``); :func:`period_map` computes ``Phi``
and ``Gamma`` by integrating the model's variational equations over one period with diffrax (fixed-step
Tsit5, as the plants), and :func:`simulate_cc` iterates the map. Gradients with respect to ``B, C, K``
therefore flow through one diffrax solve per loss evaluation rather than one per window and period.

**Identification** (:func:`identify_cc`). ``B, C, K`` are fitted to a run of the real arm (``positions``
``(T + 1, 1)`` rad, ``actions`` ``(T, 1)``, the dataset convention; ``tau = max_torque * a``, the
actuation noise unknown to the fit) by gradient descent through :func:`simulate_cc` (optax Adam on the
mean squared angle error). To keep the problem well posed the run is cut into windows of ``window``
periods (multiple shooting without continuity constraints): each window starts from the measured angle
and its own free initial rate ``q'(0)``, so a model error cannot accumulate over the whole run and the
loss is a smooth function of few parameters. ``B, C, K`` are optimised as logarithms of their ratio to
the initial guess (positive by construction, all three moved on one relative scale).

**Controller (Eq. 7)** (:class:`CCController`)::

    tau_t = B qbar'' + C qbar' + K qbar + I * integral(qbar - q)
    a_t   = clip(tau_t / max_torque, -1, 1)

At tick ``t`` the controller receives the measured angle ``q_t`` and the target ``qbar_{t+1}`` (the
desired angle at the end of the period over which ``a_t`` is held). It uses

* ``qbar = qbar_{t+1}``,
* ``qbar' = (qbar_{t+1} - qbar_t) / T`` and ``qbar'' = (qbar_{t+1} - 2 qbar_t + qbar_{t-1}) / T^2``,
  backward finite differences of the targets over the control period ``T`` (the controller never sees
  the future beyond ``qbar_{t+1}``),
* the integral by the rectangle rule, ``integral += T (qbar_t - q_t)``: the error between the target
  of the previous tick and the angle measured at its end (0 at the first tick).

At ``init`` the target history is filled with the first measured angle (an arm at rest where it is, as
the LSTM's history is). The integral is clamped so that ``|I * integral| <= max_torque`` (anti-windup: the
integral term alone can never ask for more than full actuation); this changes nothing while the action
is not saturated.

**Integral gain** (:func:`tune_integral_gain`): chosen on the nominal arm only, as the minimiser of the
mean tracking error over a grid of gains on a tuning trajectory (see ``docs/concepts/sim-study.md``).
"""

from __future__ import annotations

import dataclasses
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
import optax

from .._errors import ConfigError, DatasetError, ParameterError
from ..plants._integrate import hold_solve
from .._types import Action, Array, Float, Observation, Scalar

__all__ = [
    "CCModel",
    "CCParams",
    "CCState",
    "CCController",
    "IdentifyConfig",
    "IdentifyResult",
    "cc_model_from_arm",
    "period_map",
    "simulate_cc",
    "identify_cc",
    "cc_params",
]


class CCModel(NamedTuple):
    """The lumped CC model ``B q'' + C q' + K q = tau`` (SI units; scalars, or a leading axis)."""

    inertia: Scalar  # B, N m s^2 / rad
    damping: Scalar  # C, N m s / rad
    stiffness: Scalar  # K, N m / rad

    def as_dict(self) -> dict:
        return {"B": float(self.inertia), "C": float(self.damping), "K": float(self.stiffness)}


def cc_model_from_arm(params) -> CCModel:
    """The exact ``B, C, K`` of a one-link arm (``SoftArm(n_links=1, joints="base")``) with ``params``: a rigid rod
    pivoting at its base, ``B = m (L^2 / 3 + r^2 / 4)``, ``C = damping_rate * B``, ``K = k``.

    For the multi-link arm this is only the first-principles guess that starts the identification.
    """
    m, L, r = params.mass_kg, params.length_m, params.radius_m
    b = m * (L**2 / 3.0 + r**2 / 4.0)
    return CCModel(inertia=b, damping=params.damping_rate * b, stiffness=params.bend_stiffness)


def _variational_field(t, y, args):
    """The linear model's state matrix acting on ``[Phi | Gamma]``: ``d/dt Phi = A Phi``, ``d/dt Gamma =
    A Gamma + b`` with ``A = [[0, 1], [-K/B, -C/B]]``, ``b = [0, 1/B]`` (unit torque held)."""
    model = args
    phi, gamma = y
    a = jnp.array([[0.0, 1.0], [-model.stiffness / model.inertia, -model.damping / model.inertia]], phi.dtype)
    b = jnp.array([0.0, 1.0], phi.dtype) / model.inertia
    return a @ phi, a @ gamma + b


def period_map(model: CCModel, period_s, n_substeps: int = 50):
    """The exact one-period map of Eq. 6 with the torque held (zero-order hold), by diffrax.

    ``(q, q')_{t+1} = Phi (q, q')_t + Gamma tau_t``. ``Phi`` (2, 2) and ``Gamma`` (2,) are the solutions of
    the model's variational equations over one period (``hold_solve``: ``n_substeps`` fixed Tsit5 steps), so
    gradients with respect to ``B, C, K`` flow through the diffrax solve. Stable for ``C / B <
    3.5 n_substeps / period_s`` (Tsit5's stability limit), which the fits here stay well inside.
    """
    dtype = jnp.result_type(model.inertia, float)
    y0 = (jnp.eye(2, dtype=dtype), jnp.zeros(2, dtype))
    return hold_solve(_variational_field, y0, model, period_s, n_steps=n_substeps)


def simulate_cc(
    model: CCModel,
    q0: Scalar,
    qd0: Scalar,
    torques: Float[Array, " T"],
    period_s: float,
    n_substeps: int = 50,
) -> Float[Array, " T"]:
    """The model's angle at the end of each period, the torque ``torques[t]`` (N m) held over period ``t``.

    Args:
        model: ``B, C, K``.
        q0, qd0: initial angle (rad) and rate (rad/s).
        torques: ``(T,)`` N m.
        period_s: control period (s).
        n_substeps: Tsit5 steps of :func:`period_map`.
    Returns:
        ``(T,)`` angles (rad).
    """
    phi, gamma = period_map(model, period_s, n_substeps)
    return _propagate(phi, gamma, q0, qd0, torques)


def _propagate(phi, gamma, q0, qd0, torques):
    def body(x, tau):
        x = phi @ x + gamma * tau
        return x, x[0]

    x0 = jnp.stack([jnp.asarray(q0, phi.dtype), jnp.asarray(qd0, phi.dtype)])
    _, qs = jax.lax.scan(body, x0, jnp.asarray(torques, phi.dtype))
    return qs


@dataclasses.dataclass(frozen=True)
class IdentifyConfig:
    """Settings of :func:`identify_cc`.

    Attributes:
        window: periods per shooting window.
        steps: Adam steps.
        lr: Adam learning rate (on the log-ratios of ``B, C, K`` and on the windows' initial rates).
        n_substeps: Tsit5 steps of the one-period map (:func:`period_map`).
    """

    window: int = 10
    steps: int = 2000
    lr: float = 0.05
    n_substeps: int = 50

    def __post_init__(self):
        for name in ("window", "steps", "n_substeps"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, (int, np.integer)) or v < 1:
                raise ConfigError(f"IdentifyConfig.{name} must be an integer >= 1, got {v!r}")
        if not (np.isfinite(self.lr) and self.lr > 0):
            raise ConfigError(f"IdentifyConfig.lr must be finite and > 0, got {self.lr!r}")


class IdentifyResult(NamedTuple):
    """Outcome of :func:`identify_cc`.

    Attributes:
        model: the identified ``B, C, K``.
        rmse_rad: root mean squared angle error of the windowed fit at the last Adam step (rad).
        initial_rmse_rad: the same for the initial guess (with the fitted initial rates' start values).
        loss_history: ``(steps,)`` mean squared angle error (rad^2) before each Adam step.
    """

    model: CCModel
    rmse_rad: float
    initial_rmse_rad: float
    loss_history: np.ndarray


def _windows(positions, actions, window: int):
    positions = np.asarray(positions, np.float64)
    actions = np.asarray(actions, np.float64)
    if positions.ndim != 2 or actions.ndim != 2 or positions.shape[1] != 1 or actions.shape[1] != 1:
        raise DatasetError(
            f"identification needs positions (T + 1, 1) and actions (T, 1), got {positions.shape} and {actions.shape}"
        )
    if positions.shape[0] != actions.shape[0] + 1:
        raise DatasetError(f"positions must have one row more than actions, got {positions.shape} and {actions.shape}")
    if not (np.all(np.isfinite(positions)) and np.all(np.isfinite(actions))):
        raise DatasetError("identification data contain non-finite values")
    T = actions.shape[0]
    n_win = T // window
    if n_win < 1:
        raise DatasetError(f"{T} samples are too few for one window of {window}")
    starts = np.arange(n_win) * window
    q0 = positions[starts, 0]
    acts = np.stack([actions[s : s + window, 0] for s in starts])
    obs = np.stack([positions[s + 1 : s + window + 1, 0] for s in starts])
    # Start values of the free initial rates: a one-sided difference over the first period.
    qd0 = (positions[starts + 1, 0] - positions[starts, 0])
    return q0, qd0, acts, obs


def _fit(init: CCModel, q0, qd0, acts, obs, max_torque, period_s, steps, lr, n_substeps):
    init = CCModel(*(jnp.asarray(v, q0.dtype) for v in init))
    tx = optax.adam(lr)

    def model_of(log_ratio):
        return CCModel(*(v * jnp.exp(r) for v, r in zip(init, log_ratio)))

    def loss_fn(theta):
        log_ratio, rates = theta
        phi, gamma = period_map(model_of(log_ratio), period_s, n_substeps)
        pred = jax.vmap(lambda a, b, u: _propagate(phi, gamma, a, b, max_torque * u))(q0, rates, acts)
        return jnp.mean((pred - obs) ** 2)

    theta0 = (jnp.zeros(3, q0.dtype), qd0 / period_s)
    grad_fn = jax.value_and_grad(loss_fn)

    def body(carry, _):
        theta, opt_state = carry
        loss, g = grad_fn(theta)
        updates, opt_state = tx.update(g, opt_state, theta)
        return (optax.apply_updates(theta, updates), opt_state), loss

    (theta, _), losses = jax.lax.scan(body, (theta0, tx.init(theta0)), None, length=steps)
    return model_of(theta[0]), losses


_fit_jit = jax.jit(_fit, static_argnames=("steps", "n_substeps"))


def identify_cc(
    positions: Float[Array, "T1 1"],
    actions: Float[Array, "T 1"],
    *,
    max_torque: float,
    period_s: float,
    init: CCModel,
    config: IdentifyConfig = IdentifyConfig(),
) -> IdentifyResult:
    """Fit ``B, C, K`` of Eq. 6 to a run of the arm (see the module docstring).

    Args:
        positions: ``(T + 1, 1)`` measured angles (rad); ``positions[0]`` before the first action.
        actions: ``(T, 1)`` actions held over each period; ``tau = max_torque * a``.
        max_torque: N m at ``|a| = 1`` (the actuator's specification).
        period_s: control period of the run (s).
        init: the starting guess (e.g. :func:`cc_model_from_arm` of the nominal arm's data sheet).
        config: :class:`IdentifyConfig` (window length, Adam steps and learning rate, sub-steps).

    Returns:
        :class:`IdentifyResult`: the identified ``B, C, K``, the fit's final and initial RMSE (rad) and
        its loss history ``(steps,)`` (rad^2).

    Raises:
        DatasetError: wrong shapes, non-finite values, fewer samples than one window.
        ParameterError: non-positive ``max_torque``, ``period_s`` or initial guess; a fit that diverged.
    """
    for name, v in (("max_torque", max_torque), ("period_s", period_s)):
        if not (np.isfinite(v) and v > 0):
            raise ParameterError(f"{name} must be finite and > 0, got {v!r}")
    init_np = np.asarray([float(v) for v in init])
    if not (np.all(np.isfinite(init_np)) and np.all(init_np > 0)):
        raise ParameterError(f"the initial guess B, C, K must be finite and > 0, got {init_np}")
    q0, qd0, acts, obs = _windows(positions, actions, config.window)
    f32 = lambda x: jnp.asarray(x, jnp.float32)  # noqa: E731
    model, losses = _fit_jit(
        CCModel(*(f32(v) for v in init_np)),
        f32(q0),
        f32(qd0),
        f32(acts),
        f32(obs),
        f32(max_torque),
        f32(period_s),
        steps=config.steps,
        lr=f32(config.lr),
        n_substeps=config.n_substeps,
    )
    losses = np.asarray(losses)
    if not (np.all(np.isfinite(np.asarray(model))) and np.isfinite(losses[-1])):
        raise ParameterError(
            "the CC identification diverged (non-finite loss: the fitted C / B left the integrator's stable "
            "range); lower IdentifyConfig.lr or raise IdentifyConfig.n_substeps"
        )
    return IdentifyResult(
        model=CCModel(*(float(v) for v in model)),
        rmse_rad=float(np.sqrt(losses[-1])),
        initial_rmse_rad=float(np.sqrt(losses[0])),
        loss_history=losses,
    )


class CCParams(NamedTuple):
    """Parameters of the CC controller (traced; vmappable).

    Attributes:
        inertia, damping, stiffness: ``B, C, K`` of the model (SI units).
        integral_gain: ``I`` (N m / (rad s)).
        max_torque: N m at ``|a| = 1``.
        period_s: control period (s), for the finite differences and the integral.
    """

    inertia: Scalar
    damping: Scalar
    stiffness: Scalar
    integral_gain: Scalar
    max_torque: Scalar
    period_s: Scalar


def cc_params(model: CCModel, integral_gain: float, max_torque: float, period_s: float, dtype=jnp.float32) -> CCParams:
    """Validated :class:`CCParams` from a model and the gains.

    Raises:
        ParameterError: ``B, C, K``, ``max_torque`` or ``period_s`` not finite and > 0 (``C >= 0``), or
            ``integral_gain`` negative or not finite.
    """
    vals = {
        "inertia": model.inertia, "damping": model.damping, "stiffness": model.stiffness,
        "integral_gain": integral_gain, "max_torque": max_torque, "period_s": period_s,
    }
    for name, v in vals.items():
        arr = np.asarray(v, float)
        ok = np.all(np.isfinite(arr)) and (np.all(arr >= 0) if name in ("damping", "integral_gain") else np.all(arr > 0))
        if not ok:
            rule = ">= 0" if name in ("damping", "integral_gain") else "> 0"
            raise ParameterError(f"CC controller parameter {name} must be finite and {rule}, got {v!r}")
    return CCParams(**{k: jnp.asarray(v, dtype) for k, v in vals.items()})


class CCState(NamedTuple):
    """What changes every tick.

    Attributes:
        targets: ``(2, 1)``, ``[qbar_{t-1}, qbar_t]`` (rad), the last two targets received.
        integral: ``(1,)``, the integral of ``qbar - q`` (rad s).
        t: int scalar, ticks taken.
    """

    targets: Float[Array, "2 1"]
    integral: Float[Array, "1"]
    t: Array


@dataclasses.dataclass(frozen=True)
class CCController:
    """Eq. 7 as a controller of the :mod:`jaxsoft.controllers._interface` interface (1-DOF: obs and
    action ``(1,)``).

    Attributes:
        obs_dim: observed coordinates; must be 1 (the arm's tip angle, rad).
        act_dim: actuators; must be 1 (the arm's bending moment, in [-1, 1] of its maximum).
    """

    obs_dim: int = 1
    act_dim: int = 1

    def __post_init__(self):
        if (self.obs_dim, self.act_dim) != (1, 1):
            raise ConfigError(f"the CC controller is for the 1-DOF arm (obs_dim = act_dim = 1), got {(self.obs_dim, self.act_dim)}")

    def init(self, params: CCParams, first_observation: Observation) -> CCState:
        """Target history filled with the first measured angle, zero integral."""
        obs = jnp.asarray(first_observation)
        dtype = obs.dtype if jnp.issubdtype(obs.dtype, jnp.floating) else jnp.float32
        return CCState(
            targets=jnp.broadcast_to(obs.astype(dtype), (2, 1)),
            integral=jnp.zeros((1,), dtype),
            t=jnp.zeros((), jnp.int32),
        )

    def torque(self, params: CCParams, state: CCState, observation: Observation, target: Observation):
        """``(tau (1,) N m, new integral (1,))`` of Eq. 7 for this tick (before clipping)."""
        dtype = state.integral.dtype
        q = jnp.asarray(observation, dtype)
        qbar_next = jnp.asarray(target, dtype)
        qbar_prev, qbar_now = state.targets[0], state.targets[1]
        T = jnp.asarray(params.period_s, dtype)
        e = jnp.where(jnp.isfinite(q), qbar_now - q, 0.0)
        integral = state.integral + T * e
        i_gain = jnp.asarray(params.integral_gain, dtype)
        limit = params.max_torque / jnp.maximum(i_gain, 1e-30)
        integral = jnp.clip(integral, -limit, limit)
        qd = (qbar_next - qbar_now) / T
        qdd = (qbar_next - 2.0 * qbar_now + qbar_prev) / T**2
        tau = params.inertia * qdd + params.damping * qd + params.stiffness * qbar_next + i_gain * integral
        return tau, integral

    def step(
        self, params: CCParams, state: CCState, observation: Observation, target: Observation
    ) -> tuple[CCState, Action]:
        """One tick of Eq. 7 (see the module docstring); the action is ``tau / max_torque`` clipped."""
        tau, integral = self.torque(params, state, observation, target)
        a = jnp.clip(tau / params.max_torque, -1.0, 1.0)
        a = jnp.where(jnp.isfinite(a), a, 0.0)
        targets = jnp.stack([state.targets[1], jnp.asarray(target, state.targets.dtype)])
        return CCState(targets=targets, integral=integral, t=state.t + 1), a

    def observe_action(self, state: CCState, applied_action: Action) -> CCState:
        """The CC law does not use past actions: the state is returned unchanged."""
        return state

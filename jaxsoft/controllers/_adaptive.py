"""The adaptive hybrid: Eq. 5 with a weight ``w_t`` that follows the running evidence of its two controllers.

The paper fixes ``w = 0.1`` and names "an online weight-adjusting strategy inspired by the Kalman gain" as
future work. This controller is one such strategy.

**Derivation.** Treat the two candidate actions of tick ``t`` as two noisy estimates of the action ``a*``
that would have reached the target: ``a_L = a* + e_L`` (the LSTM, the prior) and ``a_K = a* + e_K`` (the
kinematics controller, the measurement), independent errors of variances ``s_L`` and ``s_K``. The
minimum-variance combination is ``a = a_L + g (a_K - a_L)`` with the Kalman gain ``g = s_L / (s_L + s_K)``,
which is Eq. 5 with ``w = g``. The variances are unknown and change within a run, so they are estimated
online from innovations measured in position space, where the robot's error is:

1. At tick ``t`` both controllers propose ``a_K``, ``a_L``; the blend ``a = w_t a_K + (1 - w_t) a_L`` is
   applied, and the target ``p*_{t+1}`` is stored with the three actions.
2. At tick ``t + 1`` the measured ``p_{t+1}`` arrives. The local kinematics model ``K`` (Eq. 3, the one the
   online controller fitted, in its normalised units) says what each candidate would have given instead:
   ``p_i = p_{t+1} + K (a_i - a)`` (the *counterfactual* position; for the applied action it is the
   measurement itself). The innovation of controller ``i`` is its counterfactual miss,
   ``nu_i = p*_{t+1} - p_i``.
3. Each controller's innovation variance is tracked by exponential forgetting,
   ``V_i <- lam V_i + (1 - lam) |nu_i|^2`` (``lam`` the forgetting factor, the memory about
   ``1 / (1 - lam)`` ticks), both starting from 0.
4. The weight is the gain with a prior: in odds, ``w / (1 - w) = w0 / (1 - w0) * ((V_L + eps) /
   (V_K + eps))^gamma``. With ``gamma = 1`` this is the Kalman gain above with the prior odds ``w0 / (1 - w0)``
   (``w0`` the weight before any evidence, 0.1 as the paper); ``gamma > 1`` sharpens the choice (a tempered
   likelihood ratio); ``eps`` (normalised units squared) is the variance below which a difference is noise.
   Before the first innovation (``V_K = V_L = 0``) ``w = w0``.

The weight used at tick ``t`` depends on innovations up to tick ``t`` only (causal). Everything is smooth in
the hyper-parameters and the weight lies in ``[0, 1]`` by construction; it is clipped there and replaced by
``w0`` where not finite, so degenerate histories (no data, zero or infinite variances, a singular ``K``)
give a finite weight. ``adapt = False`` switches the adaptation off: the weight is ``w0`` at every tick and
the controller's actions equal :class:`HybridController`'s with ``w = w0`` exactly.

The online controller must expose its fitted matrix and normalisation as the kinematics controller does
(``state.K``, ``normalise(params, p)``); the offline one may be any controller.
"""

from __future__ import annotations

import dataclasses
from typing import Any, NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from .._errors import ParameterError
from .._types import Action, Array, Float, Observation, Scalar
from ._hybrid import HybridController

__all__ = [
    "DEFAULT_ADAPTIVE",
    "AdaptiveHybridController",
    "AdaptiveParams",
    "AdaptiveState",
    "adaptive_params",
    "adaptive_weight",
]

#: The frozen hyper-parameters (chosen on alpha0 and the quasi-static plant, see docs/concepts/adaptive.md).
DEFAULT_ADAPTIVE = {"w0": 0.5, "forgetting": 0.5, "gamma": 1.0, "eps": 1e-4}


class AdaptiveParams(NamedTuple):
    """Parameters of :class:`AdaptiveHybridController` (a pytree; build with :func:`adaptive_params`).

    Attributes:
        offline: the offline controller's parameters (e.g. ``LSTMParams``).
        online: the online controller's parameters (e.g. ``KinematicsParams``).
        w0: prior weight of the kinematics action in ``[0, 1]`` (the weight before any evidence).
        forgetting: ``lam`` in ``[0, 1]``, the exponential forgetting of the innovation variances
            (1: no new evidence is ever taken in).
        gamma: exponent ``>= 0`` of the variance ratio (1: the Kalman gain).
        eps: variance floor ``> 0`` (normalised position units squared).
        adapt: bool; ``False`` holds ``w = w0`` (the fixed hybrid).

    Every field but the two sub-controllers' is a scalar that may carry a leading axis for ``jax.vmap``.
    """

    offline: Any
    online: Any
    w0: Scalar
    forgetting: Scalar
    gamma: Scalar
    eps: Scalar
    adapt: Array


def _concrete(x) -> bool:
    return not isinstance(x, jax.core.Tracer)


def _check(name: str, value, low: float, high: float, strict_low: bool = False) -> None:
    if not _concrete(value):
        return
    v = np.asarray(value, dtype=float)
    ok = np.all(np.isfinite(v)) and np.all(v > low if strict_low else v >= low) and np.all(v <= high)
    if not ok:
        lo = "(" if strict_low else "["
        raise ParameterError(f"adaptive hybrid field '{name}' must be in {lo}{low}, {high}], got {value!r}")


def adaptive_params(
    offline: Any,
    online: Any,
    *,
    w0: Any = DEFAULT_ADAPTIVE["w0"],
    forgetting: Any = DEFAULT_ADAPTIVE["forgetting"],
    gamma: Any = DEFAULT_ADAPTIVE["gamma"],
    eps: Any = DEFAULT_ADAPTIVE["eps"],
    adapt: Any = True,
) -> AdaptiveParams:
    """Validated :class:`AdaptiveParams` (float32 scalars, ``adapt`` bool); traced values pass unchecked.

    Args:
        offline: the offline controller's parameters (e.g. ``LSTMParams``).
        online: the online controller's parameters (e.g. ``KinematicsParams`` of the kinematics
            controller whose fitted ``K`` gives the counterfactual positions).
        w0: prior weight of the kinematics action, in ``[0, 1]``.
        forgetting: forgetting factor ``lam`` of the innovation variances, in ``[0, 1]``.
        gamma: exponent of the variance ratio, in ``[0, 16]`` (1: the Kalman gain).
        eps: variance floor (normalised position units squared), in ``(0, 1e3]``.
        adapt: ``False`` holds ``w = w0`` at every tick (the fixed hybrid).

    Returns:
        ``AdaptiveParams`` with the hyper-parameters as float32 (``adapt`` as bool); any of them may carry
        a leading axis (one value per run).

    Raises:
        ParameterError: ``w0`` or ``forgetting`` outside ``[0, 1]``, ``gamma`` negative or above 16,
            ``eps`` not in ``(0, 1e3]``, or a non-finite value, naming the field.
    """
    _check("w0", w0, 0.0, 1.0)
    _check("forgetting", forgetting, 0.0, 1.0)
    _check("gamma", gamma, 0.0, 16.0)
    _check("eps", eps, 0.0, 1e3, strict_low=True)
    as32 = lambda x: jnp.asarray(x, jnp.float32) if _concrete(x) else x
    adapt = jnp.asarray(adapt, bool) if _concrete(adapt) else adapt
    return AdaptiveParams(offline, online, as32(w0), as32(forgetting), as32(gamma), as32(eps), adapt)


class AdaptiveState(NamedTuple):
    """What changes every tick.

    Attributes:
        hybrid: the :class:`~jaxsoft.controllers.HybridState` (both sub-controllers and the tick count).
        var_k, var_l: scalar innovation variances of the kinematics and LSTM candidates (normalised units^2).
        w: scalar, the weight applied at the last tick (``w0`` before the first).
        last_target: ``(obs,)`` the target of the last tick (mm).
        last_a_k, last_a_l, last_a: ``(act,)`` the last tick's two candidates and the applied action.
    """

    hybrid: Any
    var_k: Scalar
    var_l: Scalar
    w: Scalar
    last_target: Float[Array, " obs"]
    last_a_k: Action
    last_a_l: Action
    last_a: Action


def adaptive_weight(var_k, var_l, w0, gamma, eps):
    """``w`` from the innovation variances: odds ``w0/(1-w0) * ((var_l + eps)/(var_k + eps))^gamma``.

    Computed as ``w0 / (w0 + (1 - w0) r)`` with ``r = exp(gamma (log(var_k + eps) - log(var_l + eps)))``;
    in ``[0, 1]``, ``w0`` where not finite. Scalars (or broadcastable arrays).
    """
    var_k = jnp.maximum(var_k, 0.0)
    var_l = jnp.maximum(var_l, 0.0)
    log_r = gamma * (jnp.log(var_k + eps) - jnp.log(var_l + eps))
    r = jnp.exp(jnp.clip(log_r, -80.0, 80.0))
    denom = w0 + (1.0 - w0) * r
    safe = denom > 0
    w = jnp.where(safe, w0 / jnp.where(safe, denom, 1.0), w0)
    w = jnp.where(jnp.isfinite(w), w, w0)
    return jnp.clip(w, 0.0, 1.0)


@dataclasses.dataclass(frozen=True)
class AdaptiveHybridController:
    """Eq. 5 with the online weight of the module docstring; same ``init``/``step`` interface as the hybrid.

    Attributes:
        offline: e.g. ``LSTMController(config)``.
        online: a ``KinematicsController`` (its ``state.K`` and ``normalise`` give the counterfactuals).
    """

    offline: Any
    online: Any

    def __post_init__(self):
        HybridController(self.offline, self.online)  # same dimension check

    @property
    def hybrid(self) -> HybridController:
        return HybridController(self.offline, self.online)

    obs_dim = HybridController.obs_dim
    act_dim = HybridController.act_dim

    def init(self, params: AdaptiveParams, first_observation: Observation) -> AdaptiveState:
        obs = jnp.asarray(first_observation)
        dtype = obs.dtype if jnp.issubdtype(obs.dtype, jnp.floating) else jnp.float32
        hs = self.hybrid.init(self._hybrid_params(params, params.w0), first_observation)
        zero_a = jnp.zeros((self.act_dim,), dtype)
        zero = jnp.zeros((), dtype)
        return AdaptiveState(hs, zero, zero, jnp.asarray(params.w0, dtype), obs.astype(dtype), zero_a, zero_a, zero_a)

    @staticmethod
    def _hybrid_params(params: AdaptiveParams, w):
        from ._hybrid import NEVER, HybridParams

        return HybridParams(params.offline, params.online, w, jnp.asarray(NEVER, jnp.int32))

    def innovations(self, params: AdaptiveParams, state: AdaptiveState, observation: Observation):
        """``(|nu_K|^2, |nu_L|^2)`` of the last tick's candidates given the new measurement (normalised units)."""
        dtype = state.var_k.dtype
        K = state.hybrid.online.K.astype(dtype)
        p = self.online.normalise(params.online, jnp.asarray(observation, dtype))
        tgt = self.online.normalise(params.online, state.last_target)
        miss = tgt - p
        nu_k = miss - K @ (state.last_a_k - state.last_a)
        nu_l = miss - K @ (state.last_a_l - state.last_a)
        return jnp.sum(nu_k**2), jnp.sum(nu_l**2)

    def step(
        self, params: AdaptiveParams, state: AdaptiveState, observation: Observation, target: Observation
    ) -> tuple[AdaptiveState, Action]:
        dtype = state.var_k.dtype
        hs = state.hybrid
        # 1. evidence from the last tick (none before the first action)
        e_k, e_l = self.innovations(params, state, observation)
        ok = (hs.t > 0) & jnp.isfinite(e_k) & jnp.isfinite(e_l)
        lam = jnp.asarray(params.forgetting, dtype)
        var_k = jnp.where(ok, lam * state.var_k + (1 - lam) * e_k, state.var_k)
        var_l = jnp.where(ok, lam * state.var_l + (1 - lam) * e_l, state.var_l)
        w0 = jnp.asarray(params.w0, dtype)
        w_adapt = adaptive_weight(var_k, var_l, w0, jnp.asarray(params.gamma, dtype), jnp.asarray(params.eps, dtype))
        w = jnp.where(params.adapt, w_adapt, w0)
        # 2. the blend, exactly as the fixed hybrid (both sub-controllers record the applied action)
        s_off, a_off = self.offline.step(params.offline, hs.offline, observation, target)
        s_on, a_on = self.online.step(params.online, hs.online, observation, target)
        a = jnp.clip(w * a_on + (1 - w) * a_off, -1.0, 1.0)
        s_off = self.offline.observe_action(s_off, a)
        s_on = self.online.observe_action(s_on, a)
        new_hs = hs._replace(offline=s_off, online=s_on, t=hs.t + 1)
        new_state = AdaptiveState(
            new_hs, var_k, var_l, w, jnp.asarray(target, dtype), a_on.astype(dtype), a_off.astype(dtype), a
        )
        return new_state, a

    def observe_action(self, state: AdaptiveState, applied_action: Action) -> AdaptiveState:
        """Record the action really applied (sub-controllers' histories and the counterfactual reference)."""
        a = jnp.asarray(applied_action, state.last_a.dtype)
        a = jnp.where(jnp.all(jnp.isfinite(a)), jnp.clip(a, -1.0, 1.0), state.last_a)
        return state._replace(hybrid=self.hybrid.observe_action(state.hybrid, a), last_a=a)

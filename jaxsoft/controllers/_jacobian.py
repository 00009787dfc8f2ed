"""The online Jacobian controller: an incremental model ``dp = J da`` with a Broyden rank-one update of ``J``
every tick and damped least-squares actions (the paper's future work; its remark that such a controller
"requires a high control frequency" is measured by ``jaxsoft controllers``, see
``docs/concepts/controllers.md``).

Every control tick ``t`` the controller

1. pairs the measured displacement ``dp = p_t - p_{t-1}`` with the action increment that produced it,
   ``da = a_{t-1} - a_{t-2}`` (``a_{-1} = a_{-2} = 0``: a rested robot), and updates ``J`` (shape
   ``(obs_dim, act_dim)``) by Broyden's ("good") rank-one formula::

       J <- J + rate (dp - J da) da^T / (da^T da)

   which makes ``J da = dp`` exactly for ``rate = 1`` and leaves ``J`` unchanged on directions orthogonal
   to ``da``; on a constant linear map ``p = M a`` two orthogonal increments recover ``M`` exactly;
2. asks for the increment that moves the tip to the target, damped (Levenberg-Marquardt)::

       da_t = argmin ||(p_target - p_t) - J da||^2 + damping ||da||^2
            = solve(J^T J + damping I, J^T (p_target - p_t))

   limited to ``|da_t| <= max_step`` per channel, and returns ``a_t = clip(a_{t-1} + da_t, -1, 1)``.

Positions enter in normalised units ``p / pos_scale`` (increments need no offset), so ``J`` starts at the
identity, the same prior as the kinematics controller's ``K``.

**Degenerate histories.** An increment with ``|da| < min_step`` (a constant or zero action, the first
tick) carries no information about ``J`` and leaves it unchanged; a non-finite ``dp`` (a lost marker)
does too. The damped solve is regular for any ``J`` (``J = 0`` gives ``da = 0``: hold the last action),
and a non-finite increment falls back to holding the last action, so the controller never returns NaN for
finite targets.
"""

from __future__ import annotations

import dataclasses
from typing import NamedTuple

import jax.numpy as jnp
import numpy as np

from .._errors import ConfigError, ParameterError
from .._types import Action, Array, Float, Observation, Scalar

__all__ = ["JacobianController", "JacobianParams", "JacobianState", "broyden_update", "damped_increment"]


class JacobianParams(NamedTuple):
    """Fixed (traced, vmappable) parameters of the Jacobian controller.

    Attributes:
        pos_scale: scalar, position units per normalised unit (mm for the four-chamber robot).
        damping: scalar > 0, Levenberg-Marquardt damping of the increment solve (normalised units).
        rate: scalar in ``(0, 1]``, the Broyden step (1: the classical update).
        min_step: scalar > 0, the smallest ``|da|`` (actuation units) that updates ``J``.
        max_step: scalar > 0, the largest action increment per channel and tick (actuation units).
    """

    pos_scale: Scalar
    damping: Scalar
    rate: Scalar
    min_step: Scalar
    max_step: Scalar


class JacobianState(NamedTuple):
    """What changes every tick.

    Attributes:
        J: ``(obs_dim, act_dim)``, the current Jacobian in normalised units.
        prev_obs: ``(obs_dim,)``, the last measured position, normalised (``p_{t-1}`` at tick ``t``).
        last_action: ``(act_dim,)``, ``a_{t-1}``, the action applied at the last tick.
        before_last_action: ``(act_dim,)``, ``a_{t-2}``.
        t: int scalar, ticks taken.
    """

    J: Float[Array, "obs act"]
    prev_obs: Float[Array, "obs"]
    last_action: Action
    before_last_action: Action
    t: Array


def broyden_update(J, dp, da, rate, min_step):
    """Broyden's rank-one update ``J + rate (dp - J da) da^T / |da|^2``; ``J`` itself where ``|da| <
    min_step`` or anything is not finite.

    Args:
        J: ``(obs, act)``. dp: ``(obs,)`` displacement. da: ``(act,)`` increment. rate, min_step: scalars.
    Returns:
        ``(obs, act)``.
    """
    norm2 = jnp.sum(da**2)
    ok = (norm2 >= min_step**2) & jnp.all(jnp.isfinite(dp)) & jnp.all(jnp.isfinite(da))
    safe = jnp.where(ok, norm2, 1.0)
    dp = jnp.where(ok, dp, 0.0)
    J_new = J + rate * jnp.outer(dp - J @ da, da) / safe
    return jnp.where(ok & jnp.all(jnp.isfinite(J_new)), J_new, J)


def damped_increment(J, error, damping):
    """``argmin ||error - J da||^2 + damping ||da||^2 = solve(J^T J + damping I, J^T error)``, unclipped."""
    act_dim = J.shape[1]
    lhs = J.T @ J + damping * jnp.eye(act_dim, dtype=J.dtype)
    return jnp.linalg.solve(lhs, J.T @ error)


@dataclasses.dataclass(frozen=True)
class JacobianController:
    """The Broyden Jacobian controller; see the module docstring.

    The attributes are static configuration.

    Attributes:
        obs_dim: position dimension (2 for the four-chamber robot, 1 for the arm).
        act_dim: action dimension (actions in [-1, 1]).
    """

    obs_dim: int = 2
    act_dim: int = 2

    def __post_init__(self):
        for name in ("obs_dim", "act_dim"):
            if int(getattr(self, name)) < 1:
                raise ConfigError(f"{name} must be >= 1, got {getattr(self, name)}")

    def default_params(
        self,
        pos_scale: float | None = None,
        damping: float = 1e-2,
        rate: float = 1.0,
        min_step: float = 0.03,
        max_step: float = 0.25,
        dtype=jnp.float32,
    ) -> JacobianParams:
        """Validated parameters.

        ``pos_scale`` (required): the working space's half-side in the plant's units; damping
        ``1e-2`` (a step of size 1 costs as much as a tracking error of 0.1 half-sides); the classical
        Broyden step; ``max_step = 0.25`` per tick, a little above the dataset's bound on the change
        between adjacent actions (0.1) so the controller can follow a trajectory but not jump.

        ``min_step = 0.03`` is the sensor-noise floor of the secant: the update divides ``dp`` by ``|da|``,
        so an increment whose displacement ``|J da|`` (about ``0.8 |da|`` half-sides) is not well above
        the tracker's noise (0.25 mm RMS per axis, 0.008 half-sides; 0.012 on a difference of two
        measurements) writes noise into ``J``. ``0.03`` asks for about twice that noise in displacement.
        With ``min_step = 1e-3`` the controller diverges on some runs (errors of up to 90 % of the working
        space; ``docs/concepts/controllers.md``, Jacobian).

        Raises:
            ParameterError: a value not finite, not positive, or ``rate`` outside ``(0, 1]``.
        """
        if pos_scale is None:
            raise ParameterError(
                "pos_scale is required: the position units per normalised unit of *your* plant (e.g. jaxsoft.plant_entry(name).position_scale, or half the working-space side measured from your data); "
                "no robot's value is assumed")
        values = dict(pos_scale=pos_scale, damping=damping, rate=rate, min_step=min_step, max_step=max_step)
        for name, value in values.items():
            if not (np.isfinite(value) and value > 0):
                raise ParameterError(f"{name} must be finite and > 0, got {value}")
        if rate > 1:
            raise ParameterError(f"rate (the Broyden step) must be in (0, 1], got {rate}")
        return JacobianParams(**{k: jnp.asarray(v, dtype) for k, v in values.items()})

    def init(self, params: JacobianParams, first_observation: Observation) -> JacobianState:
        """``J`` the identity (padded with zeros when ``obs_dim != act_dim``), actions zero (a rested robot)."""
        obs = jnp.asarray(first_observation)
        dtype = obs.dtype if jnp.issubdtype(obs.dtype, jnp.floating) else jnp.float32
        zeros = jnp.zeros((self.act_dim,), dtype)
        return JacobianState(
            J=jnp.eye(self.obs_dim, self.act_dim, dtype=dtype),
            prev_obs=(obs / params.pos_scale).astype(dtype),
            last_action=zeros,
            before_last_action=zeros,
            t=jnp.zeros((), jnp.int32),
        )

    def step(
        self, params: JacobianParams, state: JacobianState, observation: Observation, target: Observation
    ) -> tuple[JacobianState, Action]:
        """One tick: Broyden update from ``(p_t - p_{t-1}, a_{t-1} - a_{t-2})``, damped increment, clip."""
        dtype = state.J.dtype
        p = jnp.asarray(observation, dtype) / params.pos_scale
        p_tar = jnp.asarray(target, dtype) / params.pos_scale
        J = broyden_update(state.J, p - state.prev_obs, state.last_action - state.before_last_action,
                           params.rate, params.min_step)
        J = jnp.where(state.t > 0, J, state.J)
        error = jnp.where(jnp.isfinite(p_tar - p), p_tar - p, 0.0)
        da = damped_increment(J, error, params.damping)
        da = jnp.where(jnp.all(jnp.isfinite(da)), da, 0.0)
        da = jnp.clip(da, -params.max_step, params.max_step)
        a = jnp.clip(state.last_action + da, -1.0, 1.0)
        prev_obs = jnp.where(jnp.isfinite(p), p, state.prev_obs)
        new_state = JacobianState(J=J, prev_obs=prev_obs, last_action=a, before_last_action=state.last_action,
                                  t=state.t + 1)
        return new_state, a

    def observe_action(self, state: JacobianState, applied_action: Action) -> JacobianState:
        """Record the action really applied at the last tick (its increment enters the next update)."""
        a = jnp.asarray(applied_action, state.last_action.dtype)
        a = jnp.where(jnp.all(jnp.isfinite(a)), jnp.clip(a, -1.0, 1.0), state.last_action)
        return state._replace(last_action=a)

"""The online ARX controller: a discrete transfer-function (ARX) model fitted by recursive least squares.

One of the online models the paper cites as future work ("transfer function"). The model, per tick::

    p_{t+1} = sum_{i<na} A_i p_{t-i} + sum_{j<nb} B_j a_{t-j} + c
            = Theta^T phi_t,   phi_t = [p_t, ..., p_{t-na+1}, a_t, ..., a_{t-nb+1}, 1]

(``Theta`` of shape ``(na obs + nb act + 1, obs)``) with positions normalised as the kinematics
controller's, ``(p - pos_offset) / pos_scale``. Every control tick ``t`` the controller

1. updates ``Theta`` and its covariance ``P`` by recursive least squares with forgetting factor
   ``forgetting`` (``lam``) on the pair ``(phi_{t-1}, p_t)``::

       k = P phi / (lam + phi^T P phi);  Theta <- Theta + k (p_t - Theta^T phi)^T;  P <- (P - k phi^T P) / lam

   (``lam = 1``: ordinary least squares over the whole run; ``lam < 1``: a sliding window of about
   ``1 / (1 - lam)`` ticks);
2. returns the action that makes the predicted ``p_{t+1}`` the target, damped toward the last action::

       a_t = argmin ||p_target - Theta^T phi_t(a)||^2 + damping ||a - a_{t-1}||^2,

   a linear least-squares problem in ``a`` (only ``B_0`` multiplies it), clipped to ``[-1, 1]``.

The model starts as the kinematics controller's prior: ``B_0`` the identity, every other block zero, so
before any data it acts as ``K = I``. On a plant that *is* ARX(na, nb) (the test suite's linear-lag
plant is ARX(1, 1)) and with enough excitation the estimate converges to the true ``Theta``.

**Degenerate histories.** Without excitation (constant actions) and with ``lam < 1`` the covariance
grows as ``lam^-t`` (RLS windup); its trace is capped at ``max_cov_trace`` by rescaling. A non-finite
observation skips the update; a non-finite ``Theta`` or ``P`` after an update is replaced by the previous
one; the damped action solve is regular for any ``B_0`` and a non-finite action falls back to the last
action. The controller never returns NaN for finite targets.
"""

from __future__ import annotations

import dataclasses
from typing import NamedTuple

import jax.numpy as jnp
import numpy as np

from ._interface import push
from .._errors import ConfigError, ParameterError
from .._types import Action, Array, Float, Observation, Scalar

__all__ = ["ARXController", "ARXParams", "ARXState", "rls_update"]


class ARXParams(NamedTuple):
    """Fixed (traced, vmappable) parameters of the ARX controller.

    Attributes:
        pos_scale: scalar, position units per normalised unit (mm for the four-chamber robot).
        pos_offset: ``(obs_dim,)``, subtracted before scaling (same units).
        forgetting: scalar in ``(0, 1]``, the RLS forgetting factor.
        prior_cov: scalar > 0, the initial covariance ``P_0 = prior_cov I`` (large: a weak prior).
        max_cov_trace: scalar > 0, the cap on ``trace(P)`` (anti-windup).
        damping: scalar > 0, pull of the action toward the last action.
        theta0: ``(n, obs)`` the starting coefficients (normalised units), e.g. :meth:`ARXController.fit` on the
            robot's own data; ``None`` (default): the kinematics prior, ``B_0`` the identity and the rest zero.
    """

    pos_scale: Scalar
    pos_offset: Float[Array, "obs"]
    forgetting: Scalar
    prior_cov: Scalar
    max_cov_trace: Scalar
    damping: Scalar
    theta0: Float[Array, "n obs"] | None = None


class ARXState(NamedTuple):
    """What changes every tick.

    Attributes:
        theta: ``(n, obs)``, the ARX coefficients (``n = na obs + nb act + 1``), normalised units.
        cov: ``(n, n)``, the RLS covariance.
        pos_hist: ``(na, obs)``, normalised positions ``p_{t-na+1} .. p_t`` (newest last; at ``init`` all
            the first observation).
        act_hist: ``(nb, act)``, actions ``a_{t-nb} .. a_{t-1}`` (newest last; zeros at ``init``).
        phi: ``(n,)``, the regressor of the last tick (with the action really applied).
        t: int scalar, ticks taken.
    """

    theta: Float[Array, "n obs"]
    cov: Float[Array, "n n"]
    pos_hist: Float[Array, "na obs"]
    act_hist: Float[Array, "nb act"]
    phi: Float[Array, "n"]
    t: Array


def rls_update(theta, cov, phi, y, forgetting, max_cov_trace):
    """One recursive-least-squares step with forgetting on the pair ``(phi, y)``.

    Args:
        theta: ``(n, obs)``. cov: ``(n, n)`` symmetric positive definite. phi: ``(n,)``. y: ``(obs,)``.
        forgetting: ``lam`` in ``(0, 1]``. max_cov_trace: cap on ``trace(cov)``.
    Returns:
        ``(theta, cov)`` updated; the inputs unchanged where ``y`` or the result is not finite.
    """
    p_phi = cov @ phi
    gain = p_phi / (forgetting + phi @ p_phi)
    err = y - theta.T @ phi
    theta_new = theta + jnp.outer(gain, err)
    cov_new = (cov - jnp.outer(gain, p_phi)) / forgetting
    cov_new = 0.5 * (cov_new + cov_new.T)
    trace = jnp.trace(cov_new)
    cov_new = cov_new * jnp.minimum(1.0, max_cov_trace / jnp.maximum(trace, 1e-30))
    ok = jnp.all(jnp.isfinite(y)) & jnp.all(jnp.isfinite(theta_new)) & jnp.all(jnp.isfinite(cov_new))
    return jnp.where(ok, theta_new, theta), jnp.where(ok, cov_new, cov)


@dataclasses.dataclass(frozen=True)
class ARXController:
    """ARX(na, nb) model by RLS, inverted for the action; see the module docstring.

    The attributes are static configuration.

    Attributes:
        obs_dim: observed coordinates (``(obs_dim,)`` positions, >= 1).
        act_dim: actuators (``(act_dim,)`` actions in [-1, 1], >= 1).
        na: past positions in the model (>= 1).
        nb: actions in the model, ``a_t`` included (>= 1).
    """

    obs_dim: int = 2
    act_dim: int = 2
    na: int = 1
    nb: int = 1

    def __post_init__(self):
        for name in ("obs_dim", "act_dim", "na", "nb"):
            if int(getattr(self, name)) < 1:
                raise ConfigError(f"{name} must be >= 1, got {getattr(self, name)}")

    @property
    def n_regressors(self) -> int:
        return self.na * self.obs_dim + self.nb * self.act_dim + 1

    def default_params(
        self,
        pos_scale: float | None = None,
        pos_offset=None,
        forgetting: float = 0.95,
        prior_cov: float = 10.0,
        max_cov_trace: float = 1e4,
        damping: float = 1e-3,
        dtype=jnp.float32,
    ) -> ARXParams:
        """Validated parameters. ``forgetting = 0.95``: a window of about 20 ticks (6 s at 3.3 Hz), four
        times the kinematics controller's 5 pairs, enough for the ``n_regressors`` (5) unknowns per axis.

        Raises:
            ParameterError: a value not finite or not positive, ``forgetting`` above 1, or ``pos_offset``
                of the wrong shape.
        """
        if pos_scale is None:
            raise ParameterError(
                "pos_scale is required: the position units per normalised unit of *your* plant (e.g. jaxsoft.plant_entry(name).position_scale, or half the working-space side measured from your data); "
                "no robot's value is assumed")
        values = dict(pos_scale=pos_scale, forgetting=forgetting, prior_cov=prior_cov, max_cov_trace=max_cov_trace,
                      damping=damping)
        for name, value in values.items():
            if not (np.isfinite(value) and value > 0):
                raise ParameterError(f"{name} must be finite and > 0, got {value}")
        if forgetting > 1:
            raise ParameterError(f"forgetting must be in (0, 1], got {forgetting}")
        offset = np.zeros(self.obs_dim) if pos_offset is None else np.asarray(pos_offset, dtype=float)
        if offset.shape != (self.obs_dim,):
            raise ParameterError(f"pos_offset must have shape ({self.obs_dim},), got {offset.shape}")
        return ARXParams(pos_offset=jnp.asarray(offset, dtype), **{k: jnp.asarray(v, dtype) for k, v in values.items()})

    def _b0_rows(self) -> slice:
        start = self.na * self.obs_dim
        return slice(start, start + self.act_dim)

    def fit(self, params: ARXParams, positions, actions, ridge: float = 1e-6):
        """Least-squares coefficients ``Theta`` ``(n, obs)`` of this ARX model on a dataset (the dataset
        convention: ``positions (T + 1, obs)``, ``positions[t + 1]`` after ``actions[t]``, ``actions (T, act)``),
        in the controller's normalised units (``params.pos_offset``, ``params.pos_scale``), with a ``ridge``
        term on the normal equations. Pure and traceable: ``jax.vmap`` it over a population's datasets. Give the
        result as ``params._replace(theta0=theta)`` to start the online fit from it.

        Raises:
            ConfigError: arrays of the wrong shapes, or fewer samples than twice the regressors.
        """
        pos, act = jnp.asarray(positions), jnp.asarray(actions)
        if pos.ndim != 2 or act.ndim != 2 or pos.shape[0] != act.shape[0] + 1 or pos.shape[1] != self.obs_dim \
                or act.shape[1] != self.act_dim:
            raise ConfigError(f"ARX fit: positions {pos.shape} and actions {act.shape} must be (T + 1, "
                              f"{self.obs_dim}) and (T, {self.act_dim})")
        p = (pos - params.pos_offset) / params.pos_scale
        lag = max(self.na, self.nb) - 1
        T = act.shape[0]
        if T - lag < 2 * self.n_regressors:
            raise ConfigError(f"ARX fit: {T} samples are too few for {self.n_regressors} regressors")
        ts = jnp.arange(lag, T)
        cols = [p[ts - i] for i in range(self.na)] + [act[ts - j] for j in range(self.nb)]
        X = jnp.concatenate(cols + [jnp.ones((ts.shape[0], 1), p.dtype)], axis=1)
        Y = p[ts + 1]
        A = X.T @ X + ridge * ts.shape[0] * jnp.eye(X.shape[1], dtype=X.dtype)
        return jnp.linalg.solve(A, X.T @ Y)

    def init(self, params: ARXParams, first_observation: Observation) -> ARXState:
        """``Theta`` from ``params.theta0`` (or ``B_0`` the identity, other coefficients zero), ``P = prior_cov
        I``; a rested robot's history."""
        obs = jnp.asarray(first_observation)
        dtype = obs.dtype if jnp.issubdtype(obs.dtype, jnp.floating) else jnp.float32
        n = self.n_regressors
        if params.theta0 is not None:
            theta = jnp.asarray(params.theta0, dtype).reshape(n, self.obs_dim)
        else:
            theta = jnp.zeros((n, self.obs_dim), dtype).at[self._b0_rows()].set(jnp.eye(self.act_dim, self.obs_dim,
                                                                                          dtype=dtype))
        p0 = ((obs - params.pos_offset) / params.pos_scale).astype(dtype)
        return ARXState(
            theta=theta,
            cov=params.prior_cov.astype(dtype) * jnp.eye(n, dtype=dtype),
            pos_hist=jnp.broadcast_to(p0, (self.na, self.obs_dim)),
            act_hist=jnp.zeros((self.nb, self.act_dim), dtype),
            phi=jnp.zeros((n,), dtype),
            t=jnp.zeros((), jnp.int32),
        )

    def _regressor(self, pos_hist, act_hist, action):
        """``[p_t .. p_{t-na+1}, a_t, a_{t-1} .. a_{t-nb+1}, 1]`` from the histories (newest last)."""
        past = act_hist[::-1][: self.nb - 1].reshape(-1)
        one = jnp.ones((1,), pos_hist.dtype)
        return jnp.concatenate([pos_hist[::-1].reshape(-1), action, past, one])

    def step(
        self, params: ARXParams, state: ARXState, observation: Observation, target: Observation
    ) -> tuple[ARXState, Action]:
        """One tick: RLS update on ``(phi_{t-1}, p_t)``, then the damped model-inverting action, clipped."""
        dtype = state.theta.dtype
        p = (jnp.asarray(observation, dtype) - params.pos_offset) / params.pos_scale
        p_tar = (jnp.asarray(target, dtype) - params.pos_offset) / params.pos_scale
        theta, cov = rls_update(state.theta, state.cov, state.phi, p, params.forgetting, params.max_cov_trace)
        first = state.t == 0
        theta = jnp.where(first, state.theta, theta)
        cov = jnp.where(first, state.cov, cov)
        p_ok = jnp.where(jnp.isfinite(p), p, state.pos_hist[-1])
        pos_hist = push(state.pos_hist, p_ok)
        a_prev = state.act_hist[-1]
        phi0 = self._regressor(pos_hist, state.act_hist, jnp.zeros((self.act_dim,), dtype))
        G = theta[self._b0_rows()].T  # (obs, act): d p_{t+1} / d a_t
        resid = jnp.where(jnp.isfinite(p_tar), p_tar, p_ok) - theta.T @ phi0
        lhs = G.T @ G + params.damping * jnp.eye(self.act_dim, dtype=dtype)
        a = jnp.linalg.solve(lhs, G.T @ resid + params.damping * a_prev)
        a = jnp.where(jnp.all(jnp.isfinite(a)), a, a_prev)
        a = jnp.clip(a, -1.0, 1.0)
        new_state = ARXState(theta=theta, cov=cov, pos_hist=pos_hist, act_hist=push(state.act_hist, a),
                             phi=self._regressor(pos_hist, state.act_hist, a), t=state.t + 1)
        return new_state, a

    def observe_action(self, state: ARXState, applied_action: Action) -> ARXState:
        """Record the action really applied at the last tick (in the history and the stored regressor)."""
        a_prev = state.act_hist[-1]
        a = jnp.asarray(applied_action, a_prev.dtype)
        a = jnp.where(jnp.all(jnp.isfinite(a)), jnp.clip(a, -1.0, 1.0), a_prev)
        return state._replace(act_hist=state.act_hist.at[-1].set(a), phi=state.phi.at[self._b0_rows()].set(a))

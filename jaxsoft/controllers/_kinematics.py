"""The online kinematics controller (Eq. 3-4 of the paper).

Every control tick the controller

1. appends the pair ``(p_t, a_{t-1})`` to a history of the last ``history`` (default 5) pairs,
2. fits a linear map ``K`` (shape ``(obs_dim, act_dim)``, 2x2 for the four-chamber robot, 1x1 for the
   arm) to ``P ~ K A`` with ``P = [p_t ... p_{t-4}]``, ``A = [a_{t-1} ... a_{t-5}]`` (Eq. 3), starting
   from the previous tick's ``K`` (identity at the start), and
3. returns the action ``a_K`` that best maps to the target, ``argmin_a ||p_target - K a||`` (Eq. 4),
   clipped to ``[-1, 1]``.

Two solvers (``KinematicsController(solver=...)``):

* ``"iterative"`` (paper-faithful; the authors optimised both problems "with PyTorch" and their sister
  code does 5 Adam steps at learning rate 0.02 for ``K``, warm-started from the previous ``K``, and 5
  more for the action): ``fit_steps`` Adam steps on the mean squared residual of Eq. 3 from the previous
  ``K``, then ``action_steps`` Adam steps on Eq. 4 from the previous applied action. The Adam moments
  are fresh every tick, as in the sister code, so each entry of ``K`` moves by at most about ``lr`` per
  Adam step.
* ``"ridge"``: the exact minimiser of ``||P - K A||_F^2 + ridge ||K - K_prev||_F^2`` (a 2x2 solve), then
  the exact damped least-squares action ``argmin ||p_target - K a||^2 + damping ||a - a_prev||^2``.

**Units.** The fit is done in normalised units: positions are mapped to
``(p - pos_offset) / pos_scale`` before entering ``P`` or the target, actions are already in ``[-1, 1]``.
With ``pos_scale`` the working space's half-side (required: 30.47 mm for the paper's robot) a full
actuation moves the tip by order one, so the identity start is a sensible prior and a handful of Adam
steps of size 0.02 can
reach the true map. In raw millimetres (``pos_scale = 1``) the true ``K`` has entries of order 30 and the
iterative solver, which moves each entry by about 0.02 per step, is still near the identity after many
ticks (``tests/controllers/test_kinematics.py::test_normalised_units_fit_faster_than_mm`` measures this).
``default_params(units="mm")`` gives this paper-faithful fit (positions in millimetres, identity start).

**Degenerate histories.** Before any pair is stored, or when ``A`` has rank below ``act_dim`` (constant or
zero actions), the data do not determine ``K``: the ridge term keeps the unobserved directions at
``K_prev``; the iterative solver has a zero gradient when no pair is stored and otherwise moves each entry
by at most about ``lr`` per Adam step (Adam's per-entry normalisation can spill a rank-one gradient into
other entries, but never by more than that), so ``K`` stays finite. The action
solve is damped toward the previous action (``damping > 0``), so a singular ``K`` (``K = 0`` included)
gives the previous action rather than a division by zero. As a last guard, a non-finite ``K`` is replaced
by the previous ``K`` and a non-finite action by the previous action (finite and in ``[-1, 1]`` by
construction), so the controller never returns NaN for finite inputs.
"""

from __future__ import annotations

import dataclasses
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from ._interface import push
from .._errors import ConfigError, ParameterError
from .._types import Action, Array, Float, Observation, Scalar

__all__ = [
    "KinematicsController",
    "KinematicsParams",
    "KinematicsState",
    "fit_k_iterative",
    "fit_k_ridge",
    "action_iterative",
    "action_damped",
]


_SOLVERS = ("iterative", "ridge")
#: Position units of the fit (``default_params(units=...)``).
UNITS = ("normalised", "mm")


class KinematicsParams(NamedTuple):
    """Fixed (traced, vmappable) parameters of the kinematics controller.

    Attributes:
        pos_scale: scalar, position units per normalised unit (mm for the four-chamber robot).
        pos_offset: ``(obs_dim,)``, the position subtracted before scaling (same units).
        lr: scalar, Adam learning rate of the iterative solver (both the fit and the action).
        ridge: scalar >= 0, pull of the ridge fit toward the previous ``K``.
        damping: scalar > 0, pull of the action toward the previous action (ridge action solve; also
            the singular-``K`` fallback).
    """

    pos_scale: Scalar
    pos_offset: Float[Array, "obs"]
    lr: Scalar
    ridge: Scalar
    damping: Scalar


class KinematicsState(NamedTuple):
    """What changes every tick.

    Attributes:
        K: ``(obs_dim, act_dim)``, the current kinematics matrix in normalised units.
        pos_hist: ``(history, obs_dim)``, normalised positions ``p_{t-4} ... p_t`` (newest last).
        act_hist: ``(history, act_dim)``, the matching actions ``a_{t-5} ... a_{t-1}``.
        n_valid: int scalar, how many rows of the histories hold data (newest rows first to fill).
        prev_action: ``(act_dim,)``, the action applied at the last tick (zero before the first).
        t: int scalar, ticks taken.
    """

    K: Float[Array, "obs act"]
    pos_hist: Float[Array, "history obs"]
    act_hist: Float[Array, "history act"]
    n_valid: Array
    prev_action: Action
    t: Array


def _valid_mask(n_valid: Array, history: int, dtype) -> Float[Array, "history"]:
    return (jnp.arange(history) >= history - n_valid).astype(dtype)


def _fit_loss(K, P, A, mask):
    resid = P - A @ K.T  # (history, obs)
    return jnp.sum(mask[:, None] * resid**2) / jnp.maximum(jnp.sum(mask), 1.0)


def _adam(loss_fn, x0, lr, n_steps: int, b1=0.9, b2=0.999, eps=1e-8):
    """``n_steps`` Adam steps on ``loss_fn`` from ``x0`` with fresh moments (a ``lax.scan``)."""
    grad_fn = jax.grad(loss_fn)

    def body(carry, i):
        x, m, v = carry
        g = grad_fn(x)
        m = b1 * m + (1 - b1) * g
        v = b2 * v + (1 - b2) * g**2
        k = (i + 1).astype(x.dtype)
        mhat = m / (1 - b1**k)
        vhat = v / (1 - b2**k)
        x = x - lr * mhat / (jnp.sqrt(vhat) + eps)
        return (x, m, v), None

    zeros = jnp.zeros_like(x0)
    (x, _, _), _ = jax.lax.scan(body, (x0, zeros, zeros), jnp.arange(n_steps))
    return x


def fit_k_iterative(K_prev, P, A, mask, lr, n_steps: int):
    """Eq. 3 by ``n_steps`` Adam steps from ``K_prev`` on the masked mean squared residual.

    Args:
        K_prev: ``(obs, act)``. P: ``(n, obs)`` positions. A: ``(n, act)`` actions. mask: ``(n,)`` 1 for
        rows holding data. lr: Adam learning rate. n_steps: static number of steps.
    Returns:
        ``(obs, act)``, the new ``K``.
    """
    return _adam(lambda K: _fit_loss(K, P, A, mask), K_prev, lr, n_steps)


def fit_k_ridge(K_prev, P, A, mask, ridge):
    """Eq. 3 exactly, regularised toward ``K_prev``: ``argmin ||P - K A||^2 + ridge ||K - K_prev||^2``.

    Solves ``(A^T M A + ridge I) K^T = A^T M P + ridge K_prev^T`` (``M`` the mask); with ``ridge > 0``
    the matrix is positive definite. Returns ``K_prev`` where the solve is not finite.
    """
    act_dim = A.shape[1]
    Am = A * mask[:, None]
    gram = Am.T @ A + ridge * jnp.eye(act_dim, dtype=A.dtype)  # (act, act)
    rhs = Am.T @ P + ridge * K_prev.T  # (act, obs)
    Kt = jnp.linalg.solve(gram, rhs)
    K = Kt.T
    return jnp.where(jnp.all(jnp.isfinite(K)), K, K_prev)


#: Floor of the residual scale of the outlier gate (normalised units: 1 % of the half side).
_GATE_FLOOR = 0.01


def outlier_weights(K_prev, P, A, mask, gate: float):
    """Rows of the fit that a single glitched sample must not enter: 0 for a row whose residual under the
    previous ``K``, ``||p_i - K_prev a_i||``, exceeds ``gate`` times the median residual of the valid rows
    (floored at ``_GATE_FLOOR``), else the row's ``mask``. The median of the window is unmoved by one
    outlier, so a sample of 1e5 mm (or 1e20) is left out while every ordinary row stays in; non-finite
    residuals are left out too.
    """
    resid = jnp.linalg.norm(P - A @ K_prev.T, axis=1)
    valid = mask > 0
    resid_valid = jnp.where(valid & jnp.isfinite(resid), resid, jnp.nan)
    scale = jnp.maximum(jnp.nanmedian(resid_valid), _GATE_FLOOR)
    scale = jnp.where(jnp.isfinite(scale), scale, _GATE_FLOOR)
    keep = valid & jnp.isfinite(resid) & (resid <= gate * scale)
    return jnp.where(keep, mask, 0.0)


def action_iterative(K, target, a_prev, lr, n_steps: int):
    """Eq. 4 by ``n_steps`` Adam steps from ``a_prev`` on ``||target - K a||^2``; unclipped."""
    return _adam(lambda a: jnp.sum((target - K @ a) ** 2), a_prev, lr, n_steps)


def action_damped(K, target, a_prev, damping):
    """Eq. 4 exactly, damped: ``argmin ||target - K a||^2 + damping ||a - a_prev||^2``; unclipped.

    Solves ``(K^T K + damping I) a = K^T target + damping a_prev``; for ``K = 0`` this is ``a_prev``.
    """
    act_dim = K.shape[1]
    lhs = K.T @ K + damping * jnp.eye(act_dim, dtype=K.dtype)
    rhs = K.T @ target + damping * a_prev
    return jnp.linalg.solve(lhs, rhs)


@dataclasses.dataclass(frozen=True)
class KinematicsController:
    """The online kinematics controller (Eq. 3-4); see the module docstring.

    The attributes are static configuration; the position scale (required) and the gains are
    :class:`KinematicsParams`, from :meth:`default_params`.

    Attributes:
        obs_dim: position dimension (2 for the four-chamber robot, 1 for the arm).
        act_dim: action dimension (2 or 1; actions in [-1, 1]).
        history: number of ``(p, a)`` pairs ``K`` is fitted to (5 in the paper).
        solver: ``"iterative"`` (paper-faithful Adam steps) or ``"ridge"`` (exact regularised solve).
        fit_steps: Adam steps for ``K`` per tick (iterative solver).
        action_steps: Adam steps for the action per tick (iterative solver).
        outlier_gate: ridge solver only: a row whose residual under the previous ``K`` exceeds this many
            times the window's median residual is left out of the fit (:func:`outlier_weights`), so one
            glitched tracker sample cannot inflate ``K``; ``0`` turns the gate off.

    Examples:
        >>> import jax.numpy as jnp, jaxsoft
        >>> kin = jaxsoft.KinematicsController()                     # 2x2, the paper's iterative fit
        >>> params = kin.default_params(30.47)                        # pos_scale: mm per normalised unit
        >>> state = kin.init(params, jnp.zeros(2))                    # first measured position (mm)
        >>> state, action = kin.step(params, state, jnp.zeros(2), jnp.array([5.0, 0.0]))
        >>> action.shape, state.K.shape                               # action in [-1, 1]
        ((2,), (2, 2))
    """

    obs_dim: int = 2
    act_dim: int = 2
    history: int = 5
    solver: str = "iterative"
    fit_steps: int = 5
    action_steps: int = 5
    outlier_gate: float = 5.0

    def __post_init__(self):
        if self.solver not in _SOLVERS:
            raise ConfigError(f"solver must be one of {_SOLVERS}, got {self.solver!r}")
        for name in ("obs_dim", "act_dim", "history"):
            if int(getattr(self, name)) < 1:
                raise ConfigError(f"{name} must be >= 1, got {getattr(self, name)}")
        for name in ("fit_steps", "action_steps"):
            if int(getattr(self, name)) < 0:
                raise ConfigError(f"{name} must be >= 0, got {getattr(self, name)}")
        gate = self.outlier_gate
        if not (isinstance(gate, (int, float)) and np.isfinite(gate) and (gate == 0 or gate >= 1)):
            raise ConfigError(f"outlier_gate must be 0 (off) or a finite number >= 1, got {gate!r}")

    def default_params(
        self,
        pos_scale: float | None = None,
        pos_offset=None,
        lr: float = 0.02,
        ridge: float = 1e-2,
        damping: float = 1e-3,
        dtype=jnp.float32,
        *,
        units: str = "normalised",
    ) -> KinematicsParams:
        """Parameters with the defaults described in the module docstring, validated.

        Args:
            pos_scale: the plant's position units per normalised unit (its working space's half-side:
                30.47 mm for the paper's robots, ``jaxsoft.plant_entry(name).position_scale`` for a
                registered plant). Required unless ``units="mm"``.
            pos_offset: ``(obs_dim,)`` centre of the working space (same units); ``None`` is the origin.
            lr: Adam learning rate of the iterative solver (both the fit and the action), > 0.
            ridge: pull of the ridge fit toward the previous ``K`` (>= 0; > 0 for ``solver="ridge"``).
            damping: pull of the action toward the previous action (> 0).
            dtype: dtype of the parameter leaves.
            units: ``"normalised"`` (default): fit in ``(p - pos_offset) / pos_scale``. ``"mm"``: the fit as
                the paper describes it, on the positions as measured (millimetres for the four-chamber
                robot): ``pos_scale = 1`` and ``pos_offset = 0`` whatever was passed, so ``K`` is in mm per
                unit actuation and starts at the identity, 1 mm per unit (the true map is about 30 mm per
                unit; with the iterative solver at lr 0.02 ``K`` moves by about 0.1 per tick).

        Returns:
            ``KinematicsParams`` with scalar leaves (``pos_offset`` of shape ``(obs_dim,)``).

        Raises:
            ParameterError: ``pos_scale`` missing (with ``units="normalised"``), ``pos_scale`` or ``lr``
                not positive and finite, ``ridge`` negative (or zero for ``solver="ridge"``), ``damping``
                not positive, ``pos_offset`` of the wrong shape, or unknown ``units``.
        """
        if units not in UNITS:
            raise ParameterError(f"units must be one of {UNITS}, got {units!r}")
        if units == "mm":
            pos_scale, pos_offset = 1.0, None
        if pos_scale is None:
            raise ParameterError(
                "pos_scale is required: the position units per normalised unit of *your* plant (e.g. jaxsoft.plant_entry(name).position_scale, or half the working-space side measured from your data); "
                "no robot's value is assumed")
        checks = {"pos_scale": (pos_scale, "> 0"), "lr": (lr, "> 0"), "damping": (damping, "> 0")}
        for name, (value, rule) in checks.items():
            if not (np.isfinite(value) and value > 0):
                raise ParameterError(f"{name} must be finite and {rule}, got {value}")
        if not (np.isfinite(ridge) and ridge >= 0):
            raise ParameterError(f"ridge must be finite and >= 0, got {ridge}")
        if self.solver == "ridge" and ridge == 0:
            raise ParameterError("ridge must be > 0 for solver='ridge' (it keeps the 2x2 solve regular)")
        offset = np.zeros(self.obs_dim) if pos_offset is None else np.asarray(pos_offset, dtype=float)
        if offset.shape != (self.obs_dim,):
            raise ParameterError(f"pos_offset must have shape ({self.obs_dim},), got {offset.shape}")
        return KinematicsParams(
            pos_scale=jnp.asarray(pos_scale, dtype),
            pos_offset=jnp.asarray(offset, dtype),
            lr=jnp.asarray(lr, dtype),
            ridge=jnp.asarray(ridge, dtype),
            damping=jnp.asarray(damping, dtype),
        )

    def init(self, params: KinematicsParams, first_observation: Observation) -> KinematicsState:
        """Empty history, ``K`` the identity (padded with zeros when ``obs_dim != act_dim``)."""
        obs = jnp.asarray(first_observation)
        dtype = obs.dtype if jnp.issubdtype(obs.dtype, jnp.floating) else jnp.float32
        return KinematicsState(
            K=jnp.eye(self.obs_dim, self.act_dim, dtype=dtype),
            pos_hist=jnp.zeros((self.history, self.obs_dim), dtype),
            act_hist=jnp.zeros((self.history, self.act_dim), dtype),
            n_valid=jnp.zeros((), jnp.int32),
            prev_action=jnp.zeros((self.act_dim,), dtype),
            t=jnp.zeros((), jnp.int32),
        )

    def normalise(self, params: KinematicsParams, position: Array) -> Array:
        """Position (mm) -> normalised units ``(p - pos_offset) / pos_scale``."""
        return (position - params.pos_offset) / params.pos_scale

    def step(
        self, params: KinematicsParams, state: KinematicsState, observation: Observation, target: Observation
    ) -> tuple[KinematicsState, Action]:
        """One tick: store ``(p_t, a_{t-1})``, refit ``K`` from the previous ``K``, solve Eq. 4, clip."""
        dtype = state.K.dtype
        p = self.normalise(params, jnp.asarray(observation, dtype))
        p_tar = self.normalise(params, jnp.asarray(target, dtype))
        has_prev = state.t > 0
        pos_hist = jnp.where(has_prev, push(state.pos_hist, p), state.pos_hist)
        act_hist = jnp.where(has_prev, push(state.act_hist, state.prev_action), state.act_hist)
        n_valid = jnp.where(has_prev, jnp.minimum(state.n_valid + 1, self.history), state.n_valid)
        # Rows of a non-finite observation are masked out of the fit.
        mask = _valid_mask(n_valid, self.history, dtype)
        row_ok = jnp.all(jnp.isfinite(pos_hist), axis=1) & jnp.all(jnp.isfinite(act_hist), axis=1)
        mask = jnp.where(row_ok, mask, 0.0)
        P = jnp.where(row_ok[:, None], pos_hist, 0.0)
        A = jnp.where(row_ok[:, None], act_hist, 0.0)
        p_tar = jnp.where(jnp.isfinite(p_tar), p_tar, 0.0)

        if self.solver == "iterative":
            K = fit_k_iterative(state.K, P, A, mask, params.lr, self.fit_steps)
            K = jnp.where(jnp.all(jnp.isfinite(K)), K, state.K)
            a = action_iterative(K, p_tar, state.prev_action, params.lr, self.action_steps)
        else:
            if self.outlier_gate > 0:
                mask = outlier_weights(state.K, P, A, mask, self.outlier_gate)
                P = jnp.where(mask[:, None] > 0, P, 0.0)
            K = fit_k_ridge(state.K, P, A, mask, params.ridge)
            a = action_damped(K, p_tar, state.prev_action, params.damping)
        a = jnp.where(jnp.all(jnp.isfinite(a)), a, state.prev_action)
        a = jnp.clip(a, -1.0, 1.0)
        new_state = KinematicsState(
            K=K, pos_hist=pos_hist, act_hist=act_hist, n_valid=n_valid, prev_action=a, t=state.t + 1
        )
        return new_state, a

    def observe_action(self, state: KinematicsState, applied_action: Action) -> KinematicsState:
        """Record the action really applied at the last tick (it enters ``A`` at the next tick)."""
        a = jnp.asarray(applied_action, state.prev_action.dtype)
        a = jnp.where(jnp.all(jnp.isfinite(a)), jnp.clip(a, -1.0, 1.0), state.prev_action)
        return state._replace(prev_action=a)

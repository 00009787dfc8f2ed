"""The controller interface and a host-side wrapper that drives any plant outside JAX.

A controller is a pair of pure functions, as an optax transformation is::

    state = controller.init(params, first_observation)
    state, action = controller.step(params, state, observation, target)

* ``params`` is a pytree of fixed values (network weights, ``w``, gains). It may carry a leading
  axis and be swept with ``jax.vmap``; nothing in it changes during a run.
* ``state`` is a pytree of everything that changes every control tick (history buffers, ``K``, the
  step counter). "The only way to change behaviour is to change the values in the state."
* ``observation`` is the latest measured position ``p_t``, shape ``(obs_dim,)``; ``target`` the
  desired next position ``p_{t+1}``, same shape and units; ``action`` is ``a_t``, shape
  ``(act_dim,)``, in ``[-1, 1]``, to be held for the next control period.
* ``observe_action(state, applied_action) -> state`` replaces the action the controller recorded as
  applied in its own history by the one that really was applied (after blending in the hybrid, or
  after a clamp in the rig). ``step`` records its own output, so calling it is only needed when the
  applied action differs.

The controller object itself is a frozen dataclass of static configuration (shapes, window lengths,
the solver choice), hashable so it can be closed over by ``jax.jit``.

:class:`HostController` is the imperative shell: numpy in, numpy out, one call per control tick, one
compilation for the whole run.
"""

from __future__ import annotations

from typing import Any, Protocol, runtime_checkable

import jax
import jax.numpy as jnp
import numpy as np

from .._types import Action, Array, Observation

__all__ = ["Controller", "HostController", "push"]


@runtime_checkable
class Controller(Protocol):
    """What every jaxsoft controller provides (structural; no inheritance needed)."""

    obs_dim: int
    act_dim: int

    def init(self, params: Any, first_observation: Observation) -> Any:
        """Initial state from the position measured before the first action."""
        ...

    def step(self, params: Any, state: Any, observation: Observation, target: Observation) -> tuple[Any, Action]:
        """One control tick: ``(state, p_t, p_target_{t+1}) -> (state, a_t)``."""
        ...

    def observe_action(self, state: Any, applied_action: Action) -> Any:
        """Record ``applied_action`` as the action applied at the last tick."""
        ...


def push(buffer: Array, value: Array) -> Array:
    """Append ``value`` at the end of a fixed-length history ``buffer`` (oldest first), dropping the oldest.

    Args:
        buffer: shape ``(n, d)``, row ``-1`` the newest entry.
        value: shape ``(d,)``.

    Returns:
        shape ``(n, d)``: ``buffer[1:]`` followed by ``value``.
    """
    return jnp.concatenate([buffer[1:], value[None, :].astype(buffer.dtype)], axis=0)


class HostController:
    """Drive a controller from plain Python: numpy in, numpy out, one call per control tick.

    The controller's ``init`` and ``step`` are compiled once (on the first tick) for the given
    parameter shapes; later ticks with new observation or target values reuse the compiled code.
    ``trace_count`` counts how often ``step`` was traced, so a test can check that nothing recompiles.

    With any plant (the rig, a PyElastica rod, a user's simulator)::

        host = HostController(controller, params)
        obs = plant_measure()                    # numpy (obs_dim,)
        for target in targets:                   # numpy (obs_dim,) each
            action = host(obs, target)           # numpy (act_dim,), in [-1, 1]
            obs = plant_apply(action)
        host.reset()                             # start a new run (state rebuilt on the next call)

    Args:
        controller: any object with ``init``/``step`` as in :class:`Controller`.
        params: the controller's parameter pytree (no leading batch axis).
        dtype: dtype of the observations and targets fed to the compiled step (float32 default, so
            that Python floats and float64 numpy arrays do not change the compiled signature).

    Examples:
        >>> import numpy as np, jaxsoft
        >>> controller, params = jaxsoft.build_controller("kinematics", jaxsoft.BuildSpec(pos_scale=30.47))
        >>> host = jaxsoft.HostController(controller, params)
        >>> action = host(np.zeros(2), np.array([1.0, 0.0]))     # observation, target (mm)
        >>> action.shape                                          # in [-1, 1]
        (2,)
        >>> host.trace_count                                      # compiled once
        1
        >>> host.reset()                                          # a new run starts at the next call
    """

    def __init__(self, controller: Any, params: Any, *, dtype: Any = np.float32):
        self.controller = controller
        self.params = params
        self.dtype = np.dtype(dtype)
        self.trace_count = 0
        self._state: Any = None

        def _step(params, state, observation, target):
            self.trace_count += 1  # runs at trace time only
            return controller.step(params, state, observation, target)

        self._init = jax.jit(controller.init)
        self._step = jax.jit(_step)
        self._observe_action = jax.jit(controller.observe_action)
        obs_dim = getattr(controller, "obs_dim", None)
        self._obs_dim = None if obs_dim is None else int(obs_dim)

    @property
    def state(self) -> Any:
        """The current controller state (``None`` before the first tick or after :meth:`reset`)."""
        return self._state

    def _as_input(self, value: Any, name: str) -> np.ndarray:
        arr = np.asarray(value, dtype=self.dtype).reshape(-1)
        if self._obs_dim is not None and arr.shape != (self._obs_dim,):
            raise ValueError(f"{name} must have shape ({self._obs_dim},), got {np.shape(value)}")
        return arr

    def warmup(self, observation: Any = None, target: Any = None) -> float:
        """Compile every step this wrapper calls (``init``, ``step``, ``observe_action``) now, before the
        first control tick, so no tick pays a compilation. Nothing of the warm-up run is kept: the state
        is reset. Returns the seconds it took.

        Args:
            observation: an example observation (default zeros of ``controller.obs_dim``); its values do
                not matter, only shape and dtype.
            target: an example target (default: ``observation``).

        Returns:
            The seconds the compilation (and one warm-up tick) took.

        Raises:
            ValueError: no ``observation`` is given and the controller has no ``obs_dim``.
        """
        import time

        t0 = time.perf_counter()
        if observation is None:
            if self._obs_dim is None:
                raise ValueError("warmup() needs an example observation: the controller has no obs_dim")
            observation = np.zeros(self._obs_dim, self.dtype)
        obs = self._as_input(observation, "observation")
        tgt = obs if target is None else self._as_input(target, "target")
        state = self._init(self.params, obs)
        state, action = self._step(self.params, state, obs, tgt)
        state = self._observe_action(state, np.asarray(action, self.dtype))
        jax.block_until_ready(state)
        self._state = None
        return time.perf_counter() - t0

    def reset(self, first_observation: Any = None) -> None:
        """Forget the run: the next call starts from ``controller.init``.

        Args:
            first_observation: if given, initialise now from this position; otherwise the
                observation passed to the next call is used.
        """
        self._state = None
        if first_observation is not None:
            self._state = self._init(self.params, self._as_input(first_observation, "first_observation"))

    def __call__(self, observation: Any, target: Any) -> np.ndarray:
        """One control tick.

        Args:
            observation: latest measured position ``p_t``, shape ``(obs_dim,)``.
            target: desired next position ``p_{t+1}``, shape ``(obs_dim,)``, same units.

        Returns:
            the action ``a_t`` as a float numpy array of shape ``(act_dim,)``.
        """
        obs = self._as_input(observation, "observation")
        tgt = self._as_input(target, "target")
        if self._state is None:
            self._state = self._init(self.params, obs)
        self._state, action = self._step(self.params, self._state, obs, tgt)
        return np.asarray(action)

    step = __call__

    def observe_action(self, applied_action: Any) -> None:
        """Tell the controller which action was really applied at the last tick (e.g. after a clamp)."""
        if self._state is None:
            raise RuntimeError("observe_action called before the first tick")
        action = np.asarray(applied_action, dtype=self.dtype).reshape(-1)
        self._state = self._observe_action(self._state, action)

"""Open-loop rollouts and random smooth actuation sequences."""

from __future__ import annotations

import jax
import jax.numpy as jnp

from .._errors import ParameterError
from .._types import Array, Float, PRNGKeyArray

DEFAULT_MAX_DELTA = 0.1  # largest change of an actuation value between adjacent steps


def random_smooth_actions(
    key: PRNGKeyArray,
    n_steps: int,
    act_dim: int = 2,
    max_delta: float = DEFAULT_MAX_DELTA,
    low: float = -1.0,
    high: float = 1.0,
    start: Float[Array, " act"] | None = None,
) -> Float[Array, "steps act"]:
    """Random actuation with a bound on the change between adjacent steps (the paper's data protocol).

    A random walk ``a_{t+1} = reflect(a_t + u_t)``, ``u_t ~ U(-max_delta, max_delta)`` per value, reflected
    into ``[low, high]``; it starts at ``start`` (default: the middle of the range).

    Args:
        key: PRNG key; the same key gives the same sequence.
        n_steps: number of actions (control periods), a positive int.
        act_dim: values per action (2 for the four-chamber robot, 1 for the arm).
        max_delta: largest change of a value between adjacent steps, in ``(0, high - low]``.
        low: lower bound of every value (dimensionless actuation).
        high: upper bound of every value.
        start: ``(act_dim,)`` value before the first step; ``None`` is the middle of the range.

    Returns:
        ``(n_steps, act_dim)`` actions in ``[low, high]``; row 0 is already one step away from ``start``.

    Raises:
        ParameterError: ``n_steps`` is not a positive int or ``max_delta`` is outside ``(0, high - low]``.
    """
    if not isinstance(n_steps, int) or n_steps < 1:
        raise ParameterError(f"n_steps must be a positive integer, got {n_steps!r}")
    if not (0.0 < max_delta <= high - low):
        raise ParameterError(f"max_delta must lie in (0, {high - low}], got {max_delta!r}")
    if start is None:
        start = jnp.full((act_dim,), 0.5 * (low + high))
    steps = jax.random.uniform(key, (n_steps, act_dim), minval=-max_delta, maxval=max_delta)
    span = high - low

    def body(a, du):
        x = a + du - low
        # reflect into [0, span]
        x = jnp.abs(x)
        x = span - jnp.abs(span - x)
        a = x + low
        return a, a

    _, actions = jax.lax.scan(body, jnp.asarray(start, steps.dtype), steps)
    return actions


def rollout(plant, params, actions: Float[Array, "steps act"], key: PRNGKeyArray, state=None):
    """Drive ``plant`` open loop with ``actions`` (one per control period).

    Per robot and unbatched; ``jax.vmap`` it over params (and keys) for a population.

    Args:
        plant: a static plant (``FourChamberRobot``, ``SoftArm``, ...).
        params: one robot's parameter pytree (no leading axis).
        actions: ``(steps, act)`` actions in [-1, 1], one per control period.
        key: PRNG key of the actuation and sensor noise (split once per step).
        state: the plant state to start from; ``None`` is ``plant.init(params)`` (at rest).

    Returns:
        The measured observations ``(steps, obs)`` (mm for the four-chamber robot, rad for the arm): row
        ``t`` is measured at the end of the period in which ``actions[t]`` was held.

    Examples:
        >>> import jax, jaxsoft
        >>> plant = jaxsoft.FourChamberRobot(period_s=0.3)
        >>> population = jaxsoft.sample_variants(jax.random.PRNGKey(1), 8)
        >>> actions = jaxsoft.random_smooth_actions(jax.random.PRNGKey(2), 20)
        >>> keys = jax.random.split(jax.random.PRNGKey(3), 8)
        >>> run = jax.jit(jax.vmap(lambda p, k: jaxsoft.rollout(plant, p, actions, k)))
        >>> run(population, keys).shape                                   # (robots, steps, obs), mm
        (8, 20, 2)
    """
    state = plant.init(params) if state is None else state
    keys = jax.random.split(key, actions.shape[0])

    def body(s, xs):
        a, k = xs
        s, obs = plant.step(params, s, a, k)
        return s, obs

    _, observations = jax.lax.scan(body, state, (actions, keys))
    return observations

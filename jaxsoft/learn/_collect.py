"""Random-actuation data collection from simulated robots (section V-A), vmapped over robots.

The robot starts at rest (``plant.init``); ``positions[0]`` is its noise-free tip position, then each
action of a random smooth sequence (``jaxsoft.random_smooth_actions``: values in ``[-1, 1]``, change
between adjacent steps bounded by ``max_delta`` per channel) is held for one control period and the
measured (noisy) tip position at its end is recorded. The arrays follow the dataset convention of
``docs/concepts/architecture.md``: ``actions (T, act)``, ``positions (T + 1, obs)``.

The paper's dataset: 20000 samples from alpha0 at about 3.3 Hz (period 0.3 s).
"""

from __future__ import annotations

import os
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np

from ..plants._rollout import random_smooth_actions, rollout
from ._dataset import save_dataset

__all__ = ["collect", "collect_batch", "collect_to_file", "DEFAULT_SAMPLES", "DEFAULT_MAX_DELTA"]

DEFAULT_SAMPLES = 20000
#: Default bound on the change of each actuation value between adjacent steps (the paper bounds it
#: without giving the figure; 0.1 lets a random walk cross the actuation range in about 20 steps).
DEFAULT_MAX_DELTA = 0.1


def _run(plant: Any, params: Any, actions, key):
    """Positions ``(T + 1, obs)``: the noise-free rest position, then the open-loop observations."""
    state = plant.init(params)
    p0 = plant.position(params, state)
    obs = rollout(plant, params, actions, key, state)
    return jnp.concatenate([p0[None].astype(obs.dtype), obs], axis=0)


def collect(plant: Any, params: Any, key, n_samples: int = DEFAULT_SAMPLES, max_delta: float = DEFAULT_MAX_DELTA):
    """One robot's random-actuation dataset.

    Args:
        plant: static plant (e.g. ``FourChamberRobot(period_s=0.3)``).
        params: that robot's parameter pytree (no leading axis).
        key: PRNG key; split into the actuation key and the plant-noise key.
        n_samples: number of actions ``T``.
        max_delta: bound on ``|a_t - a_{t-1}|`` per channel.

    Returns:
        ``(actions (T, act), positions (T + 1, obs))`` as jax arrays: ``positions[0]`` is the noise-free
        rest position, ``positions[t + 1]`` the measured position (mm for the four-chamber robot) at the
        end of the period in which ``actions[t]`` was held.

    Examples:
        >>> import jax, jaxsoft
        >>> plant = jaxsoft.FourChamberRobot(period_s=0.3)
        >>> actions, positions = jaxsoft.collect(plant, jaxsoft.named_robot("alpha0"), jax.random.PRNGKey(0),
        ...                                      n_samples=100)
        >>> actions.shape, positions.shape
        ((100, 2), (101, 2))
        >>> meta = jaxsoft.save_dataset("data/alpha0.npz", actions, positions, robot="alpha0", period_s=0.3)
    """
    return _collect_one(plant, params, key, int(n_samples), float(max_delta))


def _collect_one(plant, params, key, n_samples, max_delta):
    k_act, k_plant = jax.random.split(key)
    actions = random_smooth_actions(k_act, n_samples, plant.act_dim, max_delta)
    positions = jax.jit(_run, static_argnums=0)(plant, params, actions, k_plant)
    return actions, positions


def collect_batch(
    plant: Any,
    params: Any,
    key,
    n_samples: int = DEFAULT_SAMPLES,
    max_delta: float = DEFAULT_MAX_DELTA,
    *,
    shared_actions: bool = False,
):
    """Datasets from a population of robots at once (``jax.vmap`` over the parameter pytree's leading axis).

    Args:
        plant: static plant (e.g. ``FourChamberRobot(period_s=0.3)``).
        params: robot parameters with a leading axis of size ``R`` (e.g. ``jaxsoft.stack_params``).
        key: PRNG key; split into the actuation keys and one plant-noise key per robot.
        n_samples: number of actions ``T`` per robot.
        max_delta: bound on ``|a_t - a_{t-1}|`` per channel.
        shared_actions: drive every robot with the same actuation sequence (as in the paper's Fig. 5-B,
            which compares robots under one sequence); otherwise each robot gets its own.

    Returns:
        ``(actions (R, T, act), positions (R, T + 1, obs))`` as jax arrays, per robot as :func:`collect`.
    """
    n_robots = jax.tree_util.tree_leaves(params)[0].shape[0]
    k_act, k_plant = jax.random.split(key)
    if shared_actions:
        one = random_smooth_actions(k_act, int(n_samples), plant.act_dim, float(max_delta))
        actions = jnp.broadcast_to(one, (n_robots,) + one.shape)
    else:
        actions = jnp.stack(
            [random_smooth_actions(k, int(n_samples), plant.act_dim, float(max_delta))
             for k in jax.random.split(k_act, n_robots)]
        )
    plant_keys = jax.random.split(k_plant, n_robots)
    run = jax.jit(jax.vmap(_run, in_axes=(None, 0, 0, 0)), static_argnums=0)
    return actions, run(plant, params, actions, plant_keys)


def collect_to_file(
    path: str | os.PathLike,
    plant: Any,
    params: Any,
    *,
    robot: str,
    seed: int,
    n_samples: int = DEFAULT_SAMPLES,
    max_delta: float = DEFAULT_MAX_DELTA,
) -> dict:
    """Collect one robot's dataset from ``jax.random.PRNGKey(seed)`` and write it (see ``jaxsoft.learn._dataset``).

    Returns the metadata written.
    """
    actions, positions = collect(plant, params, jax.random.PRNGKey(seed), n_samples, max_delta)
    return save_dataset(
        path,
        np.asarray(actions),
        np.asarray(positions),
        robot=robot,
        period_s=float(plant.period_s),
        seed=seed,
        source="simulation",
        extra={"max_delta": float(max_delta)},
    )

"""The closed loop: a controller tracking a sequence of targets on a plant, as one ``lax.scan``.

Per robot and unbatched (:func:`closed_loop`): the plant starts at rest, its noise-free tip position
``p_0`` is taken as the first measurement (as in data collection, ``jaxsoft.learn._collect``) and initialises
the controller; then every control tick ``t = 0 .. T-1``

1. the controller maps ``(p_t, target_t)`` to ``a_t`` (``target_t`` is the desired ``p_{t+1}``),
2. the plant holds ``a_t`` for one control period and returns the measured ``p_{t+1}``.

The control period is the plant's (``FourChamberRobot(period_s=...)``); the controller does not know it,
so an LSTM trained at 0.3 s runs unchanged at 0.25 s or 0.4 s.

Batches (:func:`closed_loop_batch`) are ``jax.vmap`` over runs, each run a robot, a controller parameter
set, a target sequence and a PRNG key; leaves shared by every run (network weights) are given an axis of
``None`` (a brax-style ``in_axes`` pytree) so they are not copied per run and the network's matrix products
stay batched. Runs are processed in chunks of a fixed size (the last one padded), so memory is bounded and
every chunk of every table reuses one compiled function per (plant, controller, number of ticks).
"""

from __future__ import annotations

import functools
from collections.abc import Callable
from typing import Any, NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from .._types import Array, Float, PRNGKeyArray

__all__ = ["ClosedLoopResult", "closed_loop", "closed_loop_batch", "closed_loop_body", "n_runs"]


class ClosedLoopResult(NamedTuple):
    """What one closed-loop run produced (a batch adds a leading axis to every field).

    Attributes:
        p0: ``(obs,)`` position before the first action (noise-free).
        positions: ``(T, obs)`` measured positions ``p_1 .. p_T`` (row ``t`` at the end of tick ``t``).
        true_positions: ``(T, obs)`` the same without sensor noise.
        actions: ``(T, act)`` the actions applied.
    """

    p0: Float[Array, " obs"]
    positions: Float[Array, "T obs"]
    true_positions: Float[Array, "T obs"]
    actions: Float[Array, "T act"]


def closed_loop_body(plant: Any, controller: Any, robot_params: Any, ctrl_params: Any) -> Callable:
    """The scan body of one tick, ``((plant_state, ctrl_state, p_t), (target_t, key_t)) ->
    (carry, (p_{t+1} measured, p_{t+1} true, a_t))``; exposed so a test can step it from Python."""

    def body(carry, xs):
        plant_state, ctrl_state, obs = carry
        target, key = xs
        ctrl_state, action = controller.step(ctrl_params, ctrl_state, obs, target)
        plant_state, obs = plant.step(robot_params, plant_state, action, key)
        true = plant.position(robot_params, plant_state)
        return (plant_state, ctrl_state, obs.astype(true.dtype)), (obs, true, action)

    return body


def closed_loop(
    plant: Any,
    controller: Any,
    robot_params: Any,
    ctrl_params: Any,
    targets: Float[Array, "T obs"],
    key: PRNGKeyArray,
) -> ClosedLoopResult:
    """Track ``targets`` with ``controller`` on one robot.

    Args:
        plant: static plant (``FourChamberRobot(period_s=...)``, ``SoftArm(...)``, or any object with
            ``init(params)``, ``step(params, state, action, key) -> (state, obs)``, ``position(params, state)``).
        controller: static controller (``init`` / ``step`` as in :mod:`jaxsoft.controllers._interface`).
        robot_params: that robot's parameter pytree (no leading axis).
        ctrl_params: the controller's parameter pytree (no leading axis).
        targets: ``(T, obs)`` desired positions; ``targets[t]`` is the target of tick ``t`` (``p_{t+1}``).
        key: PRNG key of the plant noise; split into one key per tick.

    Returns:
        :class:`ClosedLoopResult`: ``p0 (obs,)``, the measured and the noise-free ``positions (T, obs)``
        (row ``t`` at the end of tick ``t``, to compare with ``targets[t]``) and the ``actions (T, act)``.

    Examples:
        >>> import jax, jaxsoft
        >>> plant = jaxsoft.FourChamberRobot(period_s=0.3)
        >>> controller, params = jaxsoft.build_controller("kinematics", jaxsoft.BuildSpec(pos_scale=30.47))
        >>> targets = jaxsoft.trajectory("A", 400)                               # (400, 2) mm
        >>> run = jax.jit(jaxsoft.closed_loop, static_argnums=(0, 1))
        >>> robot = jaxsoft.named_robot("alpha0")
        >>> result = run(plant, controller, robot, params, targets, jax.random.PRNGKey(0))
        >>> result.positions.shape, result.actions.shape
        ((400, 2), (400, 2))
        >>> error = jaxsoft.summarise(jaxsoft.step_errors_pct(result.positions, targets))  # % of 60.94 mm
    """
    plant_state = plant.init(robot_params)
    p0 = plant.position(robot_params, plant_state)
    ctrl_state = controller.init(ctrl_params, p0)
    keys = jax.random.split(key, targets.shape[0])
    body = closed_loop_body(plant, controller, robot_params, ctrl_params)
    _, (obs, true, actions) = jax.lax.scan(body, (plant_state, ctrl_state, p0), (jnp.asarray(targets, p0.dtype), keys))
    return ClosedLoopResult(p0=p0, positions=obs, true_positions=true, actions=actions)


def _is_none(x) -> bool:
    return x is None


def _map_axes(fn, axes, tree):
    """Apply ``fn`` to every leaf of ``tree`` under an axis of 0 in the prefix pytree ``axes``."""
    if axes is None:
        return tree
    if isinstance(axes, int):
        return jax.tree_util.tree_map(fn, tree)
    return jax.tree_util.tree_map(
        lambda ax, sub: sub if ax is None else jax.tree_util.tree_map(fn, sub), axes, tree, is_leaf=_is_none
    )


def n_runs(tree, axes=0) -> int | None:
    """Number of runs in a batched pytree (leading length of the leaves under an axis of 0); ``None``
    when no leaf is batched."""
    sizes = set()
    _map_axes(lambda leaf: sizes.add(int(np.shape(leaf)[0])), axes, tree)
    if not sizes:
        return None
    if len(sizes) != 1:
        raise ValueError(f"batched leaves must share one leading length, got {sorted(sizes)}")
    return sizes.pop()


def _check_axes(axes) -> None:
    leaves = jax.tree_util.tree_leaves(axes, is_leaf=_is_none)
    bad = [a for a in leaves if a not in (0, None)]
    if bad:
        raise ValueError(f"only axes 0 and None are supported, got {bad}")


@functools.lru_cache(maxsize=32)
def _batched_fn(plant, controller, robot_axes_def, ctrl_axes_def):
    robot_axes = robot_axes_def[1].unflatten(robot_axes_def[0])
    ctrl_axes = ctrl_axes_def[1].unflatten(ctrl_axes_def[0])
    fn = jax.vmap(
        functools.partial(closed_loop, plant, controller), in_axes=(robot_axes, ctrl_axes, 0, 0)
    )
    return jax.jit(fn)


def _axes_key(axes):
    leaves, treedef = jax.tree_util.tree_flatten(axes, is_leaf=_is_none)
    return (tuple(leaves), treedef)


def closed_loop_batch(
    plant: Any,
    controller: Any,
    robot_params: Any,
    ctrl_params: Any,
    targets,
    keys,
    *,
    robot_axes: Any = 0,
    ctrl_axes: Any = 0,
    chunk: int = 64,
    pad: bool = False,
    progress: Callable[[int, int], None] | None = None,
) -> ClosedLoopResult:
    """Many closed-loop runs, vmapped in chunks of ``chunk`` runs (host loop over chunks).

    Args:
        plant: static plant, as :func:`closed_loop`.
        controller: static controller, as :func:`closed_loop`.
        robot_params: robot parameters, leading axis ``N`` on leaves whose ``robot_axes`` entry is 0.
        ctrl_params: controller parameters, leading axis ``N`` where ``ctrl_axes`` is 0, shared where it
            is ``None`` (e.g. ``HybridParams(offline=None, online=None, w=0, switch_step=None)``: one
            ``w`` per run, the weights shared).
        targets: ``(N, T, obs)`` targets (the plant's units, mm or rad).
        keys: ``(N, 2)`` PRNG keys, one per run (never reuse one across runs you want independent).
        robot_axes: ``in_axes`` prefix pytree of ``robot_params`` (entries 0 or ``None``).
        ctrl_axes: ``in_axes`` prefix pytree of ``ctrl_params`` (entries 0 or ``None``).
        chunk: runs per compiled call; the last chunk is padded by repeating its last run.
        pad: keep ``chunk`` runs per call even when fewer than ``chunk`` runs are given (padded the same
            way), so calls of different sizes share one compiled function; by default a call of ``N <
            chunk`` runs compiles for ``N``.
        progress: called as ``progress(done, total)`` after every chunk.

    Returns:
        :class:`ClosedLoopResult` of numpy arrays with a leading axis ``N`` (``positions (N, T, obs)``,
        ``actions (N, T, act)``, ...).

    Raises:
        ValueError: an axis other than 0 or ``None``, or a number of keys or of batched parameter rows
            that differs from the number of target sequences.

    Examples:
        >>> import jax, numpy as np, jaxsoft
        >>> plant = jaxsoft.FourChamberRobot(period_s=0.3)
        >>> controller, params = jaxsoft.build_controller("kinematics", jaxsoft.BuildSpec(pos_scale=30.47))
        >>> robots = jaxsoft.sample_variants(jax.random.PRNGKey(1), 8)           # 8 robots of the mold
        >>> targets = np.broadcast_to(jaxsoft.trajectory("A", 400), (8, 400, 2))
        >>> keys = jax.random.split(jax.random.PRNGKey(0), 8)
        >>> res = jaxsoft.closed_loop_batch(plant, controller, robots, params, targets, keys,
        ...                                 ctrl_axes=None, chunk=8)          # params shared by every run
        >>> res.positions.shape
        (8, 400, 2)
    """
    _check_axes(robot_axes)
    _check_axes(ctrl_axes)
    targets = np.asarray(targets)
    keys = np.asarray(keys)
    n = targets.shape[0]
    if keys.shape[0] != n:
        raise ValueError(f"{keys.shape[0]} keys for {n} target sequences")
    for tree, axes, name in ((robot_params, robot_axes, "robot_params"), (ctrl_params, ctrl_axes, "ctrl_params")):
        m = n_runs(tree, axes)
        if m is not None and m != n:
            raise ValueError(f"{name} has {m} runs, targets {n}")
    fn = _batched_fn(plant, controller, _axes_key(robot_axes), _axes_key(ctrl_axes))
    chunk = max(1, int(chunk) if pad else min(int(chunk), n))
    outs = []
    for start in range(0, n, chunk):
        idx = np.minimum(np.arange(start, start + chunk), n - 1)
        take = lambda leaf: jnp.asarray(np.asarray(leaf)[idx])
        res = fn(
            _map_axes(take, robot_axes, robot_params),
            _map_axes(take, ctrl_axes, ctrl_params),
            jnp.asarray(targets[idx]),
            jnp.asarray(keys[idx]),
        )
        m = min(chunk, n - start)
        outs.append(jax.tree_util.tree_map(lambda x, m=m: np.asarray(x)[:m], res))
        if progress is not None:
            progress(start + m, n)
    return jax.tree_util.tree_map(lambda *xs: np.concatenate(xs, axis=0), *outs)

"""The run engine: a grid of closed-loop runs -> plant-noise keys derived by one rule -> the batched,
chunked closed loop -> per-step errors and traces.

Every study (reproduce's tables, the controllers study, sweeps, the adaptive study, the interchange study)
describes its runs as a list of robots, target sequences and controller parameters and hands them here; it
keeps only its protocol (which runs) and its report (what the numbers mean).

Randomness. The plant noise of a run is the one thing that differs between trials; it comes from
:func:`run_key`, the only place the rule is written::

    key = fold_in(fold_in(fold_in(base_key, robot_id), trial), stream)

``robot_id`` names the robot (its index in a population, or an offset index for a named robot), ``trial``
the repeat and ``stream`` what else tells runs apart (the trajectory, its length). The same robot, trial and
stream get the same key under every controller (common random numbers), so two controllers' errors differ
by the controllers alone.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import Any, NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from ._closed_loop import closed_loop_batch
from ._metrics import step_errors_pct

__all__ = ["GridResult", "run_grid", "run_key", "run_keys"]


def run_key(base_key, robot_id, trial, stream):
    """The plant-noise key of one run (traceable: any argument may be a traced integer).

    Args:
        base_key: the study's base PRNG key (from its seed).
        robot_id: the robot's integer id (population index, or a named robot's offset index).
        trial: the trial's index.
        stream: what else tells runs of the same robot and trial apart (e.g. the trajectory's index).

    Returns:
        A PRNG key ``(2,)``: ``fold_in(fold_in(fold_in(base_key, robot_id), trial), stream)``.

    Examples:
        >>> import jax, jaxsoft
        >>> base = jax.random.PRNGKey(0)                                        # the study's seed
        >>> key = jaxsoft.run_key(base, robot_id=3, trial=1, stream=0)          # robot 3, trial 1, traj. A
        >>> key.shape
        (2,)
    """
    return jax.random.fold_in(jax.random.fold_in(jax.random.fold_in(base_key, robot_id), trial), stream)


def run_keys(base_key, robot_ids, trials, streams) -> np.ndarray:
    """:func:`run_key` of many runs at once.

    Args:
        base_key: the study's base PRNG key (from its seed).
        robot_ids: ``(N,)`` integer robot ids (any sequence or array of ints >= 0).
        trials: ``(N,)`` trial indices.
        streams: ``(N,)`` stream indices (e.g. the trajectory's index).

    Returns:
        ``(N, 2)`` uint32 numpy keys, row ``i`` equal to ``run_key(base_key, robot_ids[i], trials[i],
        streams[i])``; ``(0, 2)`` for ``N = 0``.

    Raises:
        ValueError: the three sequences differ in length.

    Examples:
        >>> import jax, jaxsoft
        >>> keys = jaxsoft.run_keys(jax.random.PRNGKey(0), robot_ids=[0, 0, 1, 1], trials=[0, 1, 0, 1],
        ...                         streams=[0, 0, 0, 0])                      # 2 robots x 2 trials
        >>> keys.shape
        (4, 2)
    """
    ids = [np.asarray(x, np.int64).ravel() for x in (robot_ids, trials, streams)]
    n = {len(x) for x in ids}
    if len(n) != 1:
        raise ValueError(f"robot_ids, trials and streams must have one length, got {[len(x) for x in ids]}")
    if not n.pop():
        return np.zeros((0, 2), np.uint32)
    r, t, s = (jnp.asarray(x, jnp.uint32) for x in ids)
    return np.asarray(jax.vmap(lambda a, b, c: run_key(base_key, a, b, c))(r, t, s))


class GridResult(NamedTuple):
    """What :func:`run_grid` produced for ``N`` runs padded to ``T`` ticks.

    Attributes:
        positions: ``(N, T, obs)`` measured positions (rows past a run's own length: padding).
        true_positions: ``(N, T, obs)`` the same without sensor noise.
        actions: ``(N, T, act)`` actions applied.
        targets: ``(N, T, obs)`` the targets (padded with each run's last target).
        n_targets: ``(N,)`` each run's own number of targets.
    """

    positions: np.ndarray
    true_positions: np.ndarray
    actions: np.ndarray
    targets: np.ndarray
    n_targets: np.ndarray

    def step_errors(self, i: int, workspace: float | None = None) -> np.ndarray:
        """Per-step errors of run ``i`` over its own targets, in percent of ``workspace``."""
        n = int(self.n_targets[i])
        return step_errors_pct(self.positions[i, :n], self.targets[i, :n], workspace)

    def errors(self, idx, workspace: float | None = None) -> np.ndarray:
        """The per-step errors of the runs ``idx``, concatenated (percent of ``workspace``)."""
        parts = [self.step_errors(int(i), workspace) for i in np.asarray(idx, int).ravel()]
        return np.concatenate(parts) if parts else np.zeros(0)


def pad_targets(targets: Sequence[np.ndarray]) -> tuple[np.ndarray, np.ndarray]:
    """Stack target sequences of different lengths into ``(N, T_max, obs)`` float32, padding each with
    its last target (the closed loop is causal: ticks after a run's last target do not change its error).
    Returns ``(targets, n_targets)``."""
    seqs = [np.asarray(t, np.float32) for t in targets]
    if not seqs:
        raise ValueError("no runs: give at least one target sequence")
    n = np.asarray([len(t) for t in seqs])
    if n.min() < 1:
        raise ValueError("every run needs at least one target")
    out = np.empty((len(seqs), int(n.max()), seqs[0].shape[-1]), np.float32)
    for i, t in enumerate(seqs):
        out[i, : len(t)] = t
        out[i, len(t):] = t[-1]
    return out, n


def run_grid(
    plant: Any,
    controller: Any,
    robots: Any,
    ctrl_params: Any,
    targets: Sequence[np.ndarray] | np.ndarray,
    keys,
    *,
    robot_axes: Any = 0,
    ctrl_axes: Any = 0,
    chunk: int = 64,
    pad: bool = False,
    progress: Callable[[int, int], None] | None = None,
) -> GridResult:
    """Run ``N`` closed loops (one per row of ``keys``) in compiled, vmapped chunks.

    Args:
        plant: static plant (as :func:`jaxsoft.closed_loop`).
        controller: static controller (as :func:`jaxsoft.closed_loop`).
        robots: robot parameters with a leading axis ``N`` where ``robot_axes`` is 0.
        ctrl_params: controller parameters with a leading axis ``N`` where ``ctrl_axes`` is 0 (shared leaves
            such as network weights under ``None``).
        targets: ``N`` target sequences ``(T_i, obs)``, of any lengths (padded to the longest), or an array
            ``(N, T, obs)``.
        keys: ``(N, 2)`` plant-noise keys, e.g. from :func:`run_keys`.
        robot_axes: ``in_axes`` prefix pytree of ``robots`` (entries 0 or ``None``).
        ctrl_axes: ``in_axes`` prefix pytree of ``ctrl_params`` (entries 0 or ``None``).
        chunk: runs per compiled call (as :func:`jaxsoft.closed_loop_batch`).
        pad: keep ``chunk`` runs per call even for fewer runs (as :func:`jaxsoft.closed_loop_batch`).
        progress: called as ``progress(done, total)`` after every chunk.

    Returns:
        :class:`GridResult` (numpy arrays): ``positions``, ``true_positions``, ``actions`` and ``targets``
        ``(N, T_max, ...)`` and each run's ``n_targets (N,)``; ``step_errors(i)`` and ``errors(idx)``
        give the per-step errors (%) over each run's own targets.

    Raises:
        ValueError: no runs, an empty target sequence, or sizes that do not agree (as
            :func:`jaxsoft.closed_loop_batch`).

    Examples:
        >>> import jax, numpy as np, jaxsoft
        >>> plant = jaxsoft.FourChamberRobot(period_s=0.3)
        >>> config, lstm_params, _ = jaxsoft.load_checkpoint("runs/lstm/lstm.msgpack")
        >>> w = np.array([0.0, 0.1, 0.5, 1.0])                                 # one w per run
        >>> controller, params = jaxsoft.make_hybrid(config, lstm_params, w=w, pos_scale=30.47)
        >>> axes = jaxsoft.HybridParams(offline=None, online=None, w=0, switch_step=None)
        >>> robots = jaxsoft.named_robots(["alpha0"] * 4)
        >>> keys = jaxsoft.run_keys(jax.random.PRNGKey(0), [0] * 4, [0] * 4, [0] * 4)  # the same noise
        >>> targets = [jaxsoft.trajectory("A", 400)] * 4
        >>> grid = jaxsoft.run_grid(plant, controller, robots, params, targets, keys, ctrl_axes=axes)
        >>> grid.positions.shape, grid.step_errors(0).shape                   # errors in % of 60.94 mm
        ((4, 400, 2), (400,))
    """
    padded, n_targets = pad_targets(list(targets))
    res = closed_loop_batch(plant, controller, robots, ctrl_params, padded, keys, robot_axes=robot_axes,
                            ctrl_axes=ctrl_axes, chunk=chunk, pad=pad, progress=progress)
    return GridResult(np.asarray(res.positions), np.asarray(res.true_positions), np.asarray(res.actions),
                      padded, n_targets)

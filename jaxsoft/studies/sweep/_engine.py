"""The compiled sweep: population, controller and targets of a configuration, and the sharded, vmapped
batch function over variant x w x trajectory x trial."""

from __future__ import annotations

import dataclasses
import functools
from collections.abc import Callable
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np

from ..._errors import ConfigError
from ...plants._registry import Population, PopulationSpec, plant_entry
from ._config import DEFAULT_RUNS_PER_CALL, SweepConfig


# --- populations, controllers, targets ---------------------------------------------------------------


def build_population(config: SweepConfig) -> Population:
    """The robots of ``config``, as its plant's registry entry draws them."""
    return plant_entry(config.plant).population(PopulationSpec.of(config))


def _plant(config: SweepConfig):
    return plant_entry(config.plant).make(float(config.period_s))


def sweep_targets(config: SweepConfig) -> np.ndarray:
    """``(trajectories, n_targets, obs)`` targets of ``config``."""
    return plant_entry(config.plant).target_array(config.trajectories, config.n_targets)


def build_controller(config: SweepConfig):
    """``(controller, shared parameters, make_params)`` of the registry's ``config.controller``:
    ``make_params(shared, w)`` builds the per-run controller parameters from the shared ones and a (traced)
    ``w`` (the hybrids vmap ``w``; every other controller shares one parameter set)."""
    from ...controllers._lstm import LSTMConfig, init_lstm_params
    from ...controllers._registry import BuildSpec, build_controller as build, controller_entry

    entry = plant_entry(config.plant)
    obs = entry.obs_dim
    ctrl_entry = controller_entry(config.controller)
    make = _hybrid_params if "w" in ctrl_entry.vmapped else _shared_params
    spec = BuildSpec(pos_scale=entry.position_scale, obs_dim=obs, act_dim=entry.act_dim, solver=config.solver)
    if ctrl_entry.needs_identification:  # the CC baseline, identified in the sweep's plant
        return (*build(config.controller, dataclasses.replace(spec, identified=alpha0_cc(config))), make)
    if ctrl_entry.needs_network:
        if "checkpoint" in config.lstm:
            from ...learn._checkpoint import load_checkpoint

            lstm_cfg, lstm_params, _ = load_checkpoint(config.lstm["checkpoint"])
            if (lstm_cfg.obs_dim, lstm_cfg.act_dim) != (obs, entry.act_dim):
                raise ConfigError(f"checkpoint {config.lstm['checkpoint']} is for obs/act dims "
                                  f"{lstm_cfg.obs_dim}/{lstm_cfg.act_dim}, the {config.plant} plant needs "
                                  f"{obs}/{entry.act_dim}")
        else:
            lstm_cfg = LSTMConfig.from_label(config.lstm["random_init"], obs_dim=obs, act_dim=entry.act_dim)
            lstm_params = init_lstm_params(lstm_cfg, jax.random.PRNGKey(int(config.lstm["seed"])))
        spec = dataclasses.replace(spec, network=(lstm_cfg, lstm_params))
    ctrl, params = build(config.controller, spec)
    if "w" in ctrl_entry.vmapped:
        return ctrl, (params.offline, params.online), make
    return ctrl, params, make


def alpha0_cc(config: SweepConfig):
    """``(controller, params)`` of the CC baseline for ``config`` (``controller="cc"``): identified on alpha0's
    random-actuation run of ``config.cc_samples`` samples, collected in the sweep's plant at its period with
    ``PRNGKey(config.seed)``, with ``config.cc_steps`` Adam steps, its integral gain chosen on alpha0 in the
    same plant; the controllers study's own path (``alpha0_dataset`` + ``identify_cc``)."""
    from .._cc_baseline import alpha0_dataset, identify_cc

    plant = _plant(config)
    positions, actions = alpha0_dataset(plant, config.seed, config.cc_samples)
    (ctrl, params), _ = identify_cc(plant, positions, actions, steps=config.cc_steps, seed=config.seed, log=None)
    return ctrl, params


def _shared_params(shared, w):
    return shared


def _hybrid_params(shared, w):
    from ...controllers._hybrid import hybrid_params

    return hybrid_params(shared[0], shared[1], w)  # w is traced here: SweepConfig validated the values


# --- the compiled batch ------------------------------------------------------------------------------


def run_keys(base_key, variant_index, n_traj: int, n_trials: int):
    """Plant-noise keys ``(n_traj, n_trials, 2)`` of one variant (global index ``variant_index``)."""
    from ...loop._engine import run_key

    return jax.vmap(lambda j: jax.vmap(lambda r: run_key(base_key, variant_index, r, j))(
        jnp.arange(n_trials)))(jnp.arange(n_traj))


def make_batch_fn(plant, controller, make_params, workspace: float, n_traj: int, n_trials: int) -> Callable:
    """The per-device function: ``(robots (B,...), variant_index (B,), shared, weights (NW,),
    targets (NT, T, obs), base_key) -> errors (B, NW, NT, NR, 3)`` ([mean, std, max] in %)."""
    from ...loop._closed_loop import closed_loop
    from ...loop._metrics import tracking_errors_pct

    def per_run(robot, shared, w, targets, key):
        result = closed_loop(plant, controller, robot, make_params(shared, w), targets, key)
        err = tracking_errors_pct(result.positions, targets, workspace)
        return jnp.stack([jnp.mean(err), jnp.std(err), jnp.max(err)])

    over_trials = jax.vmap(per_run, in_axes=(None, None, None, None, 0))
    over_traj = jax.vmap(over_trials, in_axes=(None, None, None, 0, 0))
    over_w = jax.vmap(over_traj, in_axes=(None, None, 0, None, None))

    def per_variant(robot, vidx, shared, weights, targets, base_key):
        keys = run_keys(base_key, vidx, n_traj, n_trials)
        return over_w(robot, shared, weights, targets, keys)

    return jax.vmap(per_variant, in_axes=(0, 0, None, None, None, None))


@functools.lru_cache(maxsize=16)
def _compiled_batch_fn(plant, controller, kind: str, workspace: float, n_traj: int, n_trials: int, devices: tuple):
    """One jitted, sharded batch function per static configuration, so that sweeps of the same shapes in
    one process (a resumed sweep, a test suite) compile once."""
    from ...loop._sharding import shard_variants, variant_mesh

    from ...controllers._registry import controller_entry

    make_params = _hybrid_params if "w" in controller_entry(kind).vmapped else _shared_params
    fn = make_batch_fn(plant, controller, make_params, workspace, n_traj, n_trials)
    return shard_variants(fn, variant_mesh(devices), n_sharded=2, n_replicated=4)


@dataclasses.dataclass
class _Engine:
    """Compiled state of one sweep: the sharded batch function and its fixed inputs."""

    config: SweepConfig
    batch_variants: int
    mesh: Any
    fn: Callable
    shared: Any
    weights: np.ndarray
    targets: np.ndarray
    base_key: np.ndarray
    compiles: int = 0

    def __post_init__(self):
        from jax.sharding import PartitionSpec

        from ...loop._sharding import to_global

        rep = PartitionSpec()
        self._replicated = tuple(
            to_global(x, self.mesh, rep) for x in (self.shared, self.weights, self.targets, self.base_key)
        )

    def __call__(self, robots, vidx) -> np.ndarray:
        """Errors ``(len(vidx), NW, NT, NR, 3)`` of the robots ``robots`` (global indices ``vidx``)."""
        from jax.sharding import PartitionSpec

        from ...loop._sharding import VARIANT_AXIS, pad_leading, to_global, to_host

        m = len(vidx)
        robots = pad_leading(robots, self.batch_variants)
        vidx = pad_leading(np.asarray(vidx, np.int32), self.batch_variants)
        spec = PartitionSpec(VARIANT_AXIS)
        out = self.fn(to_global(robots, self.mesh, spec), to_global(vidx, self.mesh, spec), *self._replicated)
        return to_host(out)[:m]


def make_engine(config: SweepConfig, *, batch_variants: int | None = None, devices=None,
                runs_per_call: int = DEFAULT_RUNS_PER_CALL) -> _Engine:
    """Build the controller, targets and the sharded compiled batch function for ``config``.

    ``batch_variants`` (variants per compiled call; default ``runs_per_call`` runs' worth, at least one
    variant per device) is rounded up to a multiple of the device count. It bounds memory and does not
    change the results.
    """
    from ...loop._sharding import padded_size, variant_mesh

    mesh = variant_mesh(devices)
    n_dev = mesh.devices.size
    plant = _plant(config)
    controller, shared, _ = build_controller(config)
    targets = sweep_targets(config)
    runs_per_variant = len(config.weights) * len(config.trajectories) * config.trials
    if batch_variants is None:
        batch_variants = max(1, runs_per_call // runs_per_variant)
    batch_variants = min(int(batch_variants), config.chunk_variants)
    batch_variants = padded_size(max(1, batch_variants), n_dev)
    workspace = plant_entry(config.plant).workspace
    sharded = _compiled_batch_fn(plant, controller, config.controller, float(workspace), len(config.trajectories),
                                 config.trials, tuple(mesh.devices.flat))
    return _Engine(
        config=config,
        batch_variants=batch_variants,
        mesh=mesh,
        fn=sharded,
        shared=jax.tree_util.tree_map(np.asarray, shared),
        weights=np.asarray(config.weights, np.float32),
        targets=np.asarray(targets, np.float32),
        base_key=np.asarray(jax.random.PRNGKey(config.seed)),
    )


def sweep_errors(engine: _Engine, population: Population, start: int, stop: int) -> np.ndarray:
    """Errors ``(stop - start, NW, NT, NR, 3)`` of variants ``start .. stop - 1``, in batches."""
    outs = []
    for b0 in range(start, stop, engine.batch_variants):
        b1 = min(b0 + engine.batch_variants, stop)
        robots = jax.tree_util.tree_map(lambda x, b0=b0, b1=b1: np.asarray(x)[b0:b1], population.params)
        outs.append(engine(robots, np.arange(b0, b1)))
    return np.concatenate(outs, axis=0)

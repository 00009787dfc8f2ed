"""The study's configuration and the shared machinery: setup, noise keys, batched runs, statistics."""

from __future__ import annotations

import dataclasses
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np

from ..._errors import ConfigError
from ...controllers._adaptive import (
    DEFAULT_ADAPTIVE,
    AdaptiveHybridController,
    AdaptiveParams,
    adaptive_params,
)
from ...controllers._factory import make_hybrid
from ...controllers._hybrid import NEVER, HybridController, HybridParams
from ...loop._engine import run_grid
from ...loop._metrics import tracking_errors_pct
from ...plants._registry import PopulationSpec, plant_entry
from ...plants._robots import ROBOT_NAMES


@dataclasses.dataclass(frozen=True)
class AdaptConfig:
    """Sizes of the study. ``robots``, ``variants``, ``variant_seed``, ``spread`` are read by the plant's
    population (the registry's duck-typed configuration)."""

    plant: str = "four_chamber"
    period_s: float | None = None
    robots: tuple[str, ...] = ROBOT_NAMES
    variants: int = 256
    variant_seed: int = 0
    spread: float | None = None
    trajectories: tuple[str, ...] = ("A", "B")
    n_targets: int = 400
    trials: int = 3
    weights: tuple[float, ...] = tuple(np.round(np.linspace(0.0, 1.0, 21), 4))
    seed: int = 0
    solver: str = "iterative"
    hyper: tuple = tuple(DEFAULT_ADAPTIVE.items())
    grad_steps: int = 6
    grad_lr: float = 0.3
    grad_variants: int = 16
    grad_fd_h: float = 1e-2
    finetune_steps: int = 30
    finetune_batch: int = 8
    finetune_ticks: int = 30
    finetune_lr: float = 1e-4
    finetune_eval_variants: int = 32
    chunk: int = 64
    # duck-typed fields other plants' populations read
    arm_e_pa: tuple = ()
    arm_nu: tuple = ()

    def __post_init__(self):
        for name in ("variants", "trials", "n_targets", "grad_variants", "finetune_batch", "finetune_ticks"):
            v = getattr(self, name)
            if not isinstance(v, (int, np.integer)) or v < (0 if name in ("variants", "grad_variants") else 1):
                raise ConfigError(f"adapt config field '{name}' must be a positive integer, got {v!r}")
        from ...controllers._registry import valid_w

        if not valid_w(self.weights):
            raise ConfigError(f"adapt config field 'weights' must be distinct values in [0, 1], got {self.weights!r}")
        for r in self.robots:
            if r not in ROBOT_NAMES:
                raise ConfigError(f"adapt config: unknown robot {r!r}; known robots: {', '.join(ROBOT_NAMES)}")


# --- setup -------------------------------------------------------------------------------------------


@dataclasses.dataclass
class _Setup:
    entry: Any
    plant: Any
    lstm_cfg: Any
    lstm_params: Any
    hybrid: HybridController
    kin_params: Any
    adaptive: AdaptiveHybridController
    robots: Any  # population params (named first, then variants)
    names: tuple
    groups: tuple
    targets: np.ndarray  # (NT, T, obs)
    chunk: int  # runs per compiled call of every forward batch of the study (one compiled shape)

    def hybrid_params(self, w, lstm_params=None):
        lp = self.lstm_params if lstm_params is None else lstm_params
        return HybridParams(lp, self.kin_params, w, jnp.asarray(NEVER, jnp.int32))

    def adaptive_params(self, hyper: dict, lstm_params=None, **over):
        lp = self.lstm_params if lstm_params is None else lstm_params
        return adaptive_params(lp, self.kin_params, **{**hyper, **over})


def _setup(config: AdaptConfig, lstm_cfg, lstm_params) -> _Setup:
    from ...controllers._kinematics import KinematicsController

    entry = plant_entry(config.plant)
    if (lstm_cfg.obs_dim, lstm_cfg.act_dim) != (entry.obs_dim, entry.act_dim):
        raise ConfigError(f"the LSTM is for obs/act dims {lstm_cfg.obs_dim}/{lstm_cfg.act_dim}; plant "
                          f"'{config.plant}' needs {entry.obs_dim}/{entry.act_dim}")
    plant = entry.make(float(config.period_s or entry.default_period_s))
    kin = KinematicsController(obs_dim=entry.obs_dim, act_dim=entry.act_dim, solver=config.solver)
    kp = kin.default_params(pos_scale=entry.position_scale)
    hybrid, _ = make_hybrid(lstm_cfg, lstm_params, kinematics=kin, kinematics_params=kp)
    pop = entry.population(PopulationSpec.of(config))
    # the evaluation's batch (the fixed grid, the adaptive hybrid, the LSTM alone unless w = 0 is on the grid)
    n_eval = (len(config.weights) + 1 + (0.0 not in config.weights)) * len(pop.names) \
        * len(config.trajectories) * config.trials
    return _Setup(entry, plant, lstm_cfg, lstm_params, hybrid, kp, AdaptiveHybridController(hybrid.offline, kin),
                  jax.tree_util.tree_map(np.asarray, pop.params), pop.names, pop.groups,
                  entry.target_array(config.trajectories, config.n_targets), max(1, min(config.chunk, n_eval)))


def _keys(seed: int, n_robots: int, n_traj: int, n_trials: int) -> np.ndarray:
    """``(R, NT, NR, 2)`` plant-noise keys: one per robot x trajectory x trial, shared by every controller."""
    from ...loop._engine import run_keys

    r, j, k = np.meshgrid(np.arange(n_robots), np.arange(n_traj), np.arange(n_trials), indexing="ij")
    return run_keys(jax.random.PRNGKey(seed), r.ravel(), k.ravel(), j.ravel()).reshape(n_robots, n_traj, n_trials, 2)


def _run_grid(s: _Setup, controller, ctrl_params, ctrl_axes, robot_idx, n_ctrl: int, keys, chunk, progress,
              pad: bool = False):
    """Per-run ``[mean, mean of squares]`` of the step errors, shape ``(n_ctrl, R, NT, NR, 2)``.

    ``ctrl_params`` carries a leading axis ``n_ctrl`` on the leaves where ``ctrl_axes`` is 0; ``pad`` as
    :func:`~jaxsoft.loop.closed_loop_batch`."""
    R, NT, NR = len(robot_idx), s.targets.shape[0], keys.shape[2]
    c, r, j, k = np.meshgrid(np.arange(n_ctrl), np.arange(R), np.arange(NT), np.arange(NR), indexing="ij")
    c, r, j, k = c.ravel(), r.ravel(), j.ravel(), k.ravel()
    ridx = np.asarray(robot_idx)[r]
    robots = jax.tree_util.tree_map(lambda x: x[ridx], s.robots)
    take = lambda x: np.asarray(x)[c]
    from ...loop._closed_loop import _map_axes

    params = _map_axes(take, ctrl_axes, ctrl_params)
    res = run_grid(s.plant, controller, robots, params, s.targets[j], keys[r, j, k],
                   robot_axes=0, ctrl_axes=ctrl_axes, chunk=chunk, pad=pad, progress=progress)
    err = tracking_errors_pct(res.positions, s.targets[j], s.entry.workspace, xp=np).astype(np.float64)
    out = np.stack([err.mean(-1), (err**2).mean(-1)], -1)
    return out.reshape(n_ctrl, R, NT, NR, 2)


#: ``in_axes`` of the blends of :func:`_run_blend`: ``w0`` and ``adapt`` per run, the rest shared.
_BLEND_AXES = AdaptiveParams(None, None, 0, None, None, None, 0)


def _run_blend(s: _Setup, w0, adapt, hyper: dict, lstm_params, robot_idx, keys, progress):
    """:func:`_run_grid` of ``len(w0)`` blends in one batch of the adaptive controller: entry ``i`` is the
    adaptive hybrid with prior ``w0[i]`` if ``adapt[i]``, else the fixed hybrid with ``w = w0[i]`` (the
    adaptation switched off: the same actions as :class:`HybridController`'s, bit for bit; ``w = 0`` is the
    LSTM alone, whose actions are already in ``[-1, 1]``). The other hyper-parameters from ``hyper``.

    Every call uses ``s.chunk`` runs per compiled call, so all the study's forward batches (fixed ``w``,
    adaptive, LSTM alone, before or after fine-tuning) share one compiled closed loop."""
    w0 = np.asarray(w0, np.float32)
    ap = s.adaptive_params({k: v for k, v in hyper.items() if k != "w0"}, lstm_params, w0=w0,
                           adapt=np.asarray(adapt, bool))
    return _run_grid(s, s.adaptive, ap, _BLEND_AXES, robot_idx, len(w0), keys, s.chunk, progress, pad=True)


def _stats(stats: np.ndarray) -> dict:
    """``{mean, std}`` over all steps of all runs from per-run ``[mean, mean of squares]`` (equal lengths)."""
    m = float(stats[..., 0].mean())
    return {"mean": m, "std": float(np.sqrt(max(stats[..., 1].mean() - m * m, 0.0)))}



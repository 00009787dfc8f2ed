"""Collect, control and evaluate on a plant outside JAX (a user's simulator, a PyElastica rod, the rig),
through the host-plant seam (:mod:`jaxsoft.plants._host`) and :class:`jaxsoft.HostController`.

* :func:`collect_host_plant`: the paper's data protocol (random smooth actuation, bounded change per step)
  on the plant, written as it goes by :class:`jaxsoft.DatasetWriter` (an interrupted run leaves a valid,
  ``complete: false`` file).
* :func:`evaluate_host_plant`: one closed-loop run of the LSTM, the kinematics controller or the hybrid
  along a trajectory, the error in percent of *the plant's* working space (from its data, never the paper's
  60.94 mm unless the plant is the paper's robot).
"""

from __future__ import annotations

import time
from typing import Any

import jax
import numpy as np

from .._errors import ConfigError

__all__ = ["CONTROLLER_KINDS", "collect_host_plant", "evaluate_host_plant", "resolve_workspace"]

CONTROLLER_KINDS = ("lstm", "kinematics", "hybrid", "adaptive")


def _bar(total: int, desc: str, enabled: bool):
    if not enabled:
        return None
    from tqdm.auto import tqdm

    return tqdm(total=total, desc=desc, unit="tick", dynamic_ncols=True)


def collect_host_plant(plant, path, *, n_samples: int, seed: int = 0, max_delta: float = 0.1,
                       robot: str | None = None, period_s: float | None = None, progress: bool = True) -> dict:
    """Drive ``plant`` (a :class:`~jaxsoft.plants._host.CheckedPlant`) with ``n_samples`` random smooth
    actions from ``PRNGKey(seed)`` and write the dataset to ``path``. Returns its metadata."""
    from ..learn._dataset import DatasetWriter, load_dataset
    from ..plants._rollout import random_smooth_actions

    period_s = period_s if period_s is not None else plant.period_s
    if period_s is None or not (np.isfinite(period_s) and period_s > 0):
        raise ConfigError(f"plant {plant.name!r} has no period_s attribute: give --period (s)")
    p0 = plant.reset()
    act_dim = plant.act_dim if plant.act_dim is not None else p0.shape[0]
    actions = np.asarray(random_smooth_actions(jax.random.PRNGKey(seed), int(n_samples), int(act_dim), max_delta))
    bar = _bar(len(actions), "collect", progress)
    with DatasetWriter(path, robot=robot or plant.name, period_s=float(period_s), first_position=p0, seed=seed,
                       source=f"plant:{plant.name}", extra={"max_delta": float(max_delta)}) as writer:
        for a in actions:
            writer.append(a, plant.step(a))
            if bar is not None:
                bar.update(1)
    if bar is not None:
        bar.close()
    return load_dataset(path).metadata


def resolve_workspace(*, side: float | None = None, centre=None, checkpoint_extra: dict | None = None,
                      dataset=None) -> dict:
    """The working space to measure errors in and normalise the kinematics controller by: given values
    first, then the checkpoint's (its training data's), then a dataset's. Returns ``{"side", "centre",
    "points", "source"}``; raises ``ConfigError`` when none is known."""
    recorded = None
    if checkpoint_extra and isinstance(checkpoint_extra.get("workspace"), dict):
        recorded, source = checkpoint_extra["workspace"], "checkpoint"
    elif dataset is not None:
        recorded, source = dataset.workspace_record(), "dataset"
    if side is None and recorded is None:
        raise ConfigError("the plant's working space is unknown: give --checkpoint (trained on its data), "
                          "--data (a dataset of it) or --workspace-side and --workspace-centre")
    out = {"side": float(side if side is not None else recorded["side"]),
           "centre": [float(c) for c in (centre if centre is not None else recorded["centre"])],
           "points": None if recorded is None else recorded.get("points"),
           "source": "given" if side is not None else source}
    if not (np.isfinite(out["side"]) and out["side"] > 0):
        raise ConfigError(f"the working-space side must be positive, got {out['side']}")
    return out


def _controller(kind: str, lstm, workspace: dict, obs_dim: int, w: float):
    """``(controller, params)`` for ``kind`` (a registry name of ``CONTROLLER_KINDS``) from the controller
    registry; ``lstm`` is ``(config, params)`` or ``None``; the kinematics fit is normalised by the plant's
    own working space."""
    from ..controllers._registry import BuildSpec, build_controller

    if kind not in CONTROLLER_KINDS:
        raise ConfigError(f"controller must be one of {', '.join(CONTROLLER_KINDS)}, got {kind!r}")
    if kind != "kinematics" and lstm is None:
        raise ConfigError(f"controller {kind!r} needs --checkpoint (an LSTM trained on the plant's data)")
    if lstm is not None and lstm[0].obs_dim != obs_dim:
        raise ConfigError(f"the checkpoint's LSTM is for {lstm[0].obs_dim}-D positions, the plant has {obs_dim}")
    spec = BuildSpec(pos_scale=workspace["side"] / 2.0, obs_dim=obs_dim, pos_offset=workspace["centre"],
                     network=lstm if kind != "kinematics" else None, w=w)
    return build_controller(kind, spec)


def evaluate_host_plant(plant, targets: np.ndarray, *, kind: str, workspace: dict, lstm=None, w: float = 0.1,
                        progress: bool = True) -> dict:
    """One closed-loop run on ``plant`` along ``targets`` ``(T, obs)``: per tick the controller maps the
    measured position and the next target to an action, the plant holds it for one period.

    Returns ``{"positions", "targets", "actions" (arrays), "errors_pct" (T,), "error_pct" {"mean", "std"},
    "warmup_s", "step_ms" {"p50", "p99", "max"}}``; errors in % of ``workspace["side"]``."""
    from ..controllers._interface import HostController
    from ..loop._metrics import step_errors_pct, summarise

    targets = np.asarray(targets, np.float32)
    p0 = plant.reset()
    if targets.ndim != 2 or targets.shape[1] != p0.shape[0]:
        raise ConfigError(f"targets must have shape (T, {p0.shape[0]}), got {targets.shape}")
    controller, params = _controller(kind, lstm, workspace, p0.shape[0], w)
    host = HostController(controller, params)
    warmup_s = host.warmup(p0, targets[0])
    obs, positions, actions, step_s = p0, [], [], []
    bar = _bar(len(targets), f"evaluate {kind}", progress)
    for target in targets:
        t0 = time.perf_counter()
        action = host(obs, target)
        step_s.append(time.perf_counter() - t0)
        obs = plant.step(action)
        positions.append(obs)
        actions.append(action)
        if bar is not None:
            bar.update(1)
    if bar is not None:
        bar.close()
    positions = np.asarray(positions)
    errors = step_errors_pct(positions, targets, workspace["side"])
    ms = 1e3 * np.asarray(step_s)
    return {"positions": positions, "targets": targets, "actions": np.asarray(actions), "errors_pct": errors,
            "error_pct": {k: v for k, v in summarise(errors).items() if k in ("mean", "std")},
            "warmup_s": warmup_s, "trace_count": host.trace_count,
            "step_ms": {"p50": float(np.percentile(ms, 50)), "p99": float(np.percentile(ms, 99)),
                        "max": float(ms.max())}}


def plot_evaluation(path, result: dict, workspace: dict, title: str) -> Any:
    """The paper-style trace: desired (red) against real (blue), the working space as light green dots."""
    from .._plots import plot_tracking_grid

    pts = workspace.get("points")
    return plot_tracking_grid(path, [{"title": title, "targets": result["targets"], "trials": result["positions"][None]}],
                              None if pts is None else np.asarray(pts), ncols=1)

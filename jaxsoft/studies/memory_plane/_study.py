"""The memory-plane study's protocol: per cell of the (line time scale, relaxation scale) plane, the source
robot's fingerprint and LSTM, then the hybrid's w grid and the adaptive hybrid on the cell's variants, written
cell by cell so that a run resumes where it stopped (see :mod:`jaxsoft.studies.memory_plane`)."""

from __future__ import annotations

import dataclasses
import json
import os
import sys
import time
from typing import Any

import jax
import numpy as np

from ..._errors import ConfigError
from ..._io import atomic_write_text
from .._folder import check_folder_config, differences, write_folder_config
from ._config import MemoryPlaneConfig

__all__ = ["run_memory_plane", "cell_robots", "setup"]

#: Streams of the study's random draws (folded into the seed): training walk, fingerprint walk.
_DATA, _FINGERPRINT = 1, 4

#: The configuration fields the cells' fingerprints and LSTMs depend on; a run whose fields agree with these
#: can take its networks from another run (``networks_from``) whatever its variants, w grid or trials.
NETWORK_FIELDS = ("plant", "line_scales", "relaxation_scales", "samples", "lstm", "max_epochs", "patience",
                  "fingerprint_samples", "fingerprint_max_delta", "max_delta", "seed")


@dataclasses.dataclass
class Setup:
    """What every stage of a run shares."""

    config: MemoryPlaneConfig
    entry: Any
    plant: Any
    source_name: str
    source: Any  # robot params, no leading axis
    variants: Any  # (N, ...) the mold's variants, unscaled
    names: tuple
    lstm_cfg: Any


def setup(config: MemoryPlaneConfig) -> Setup:
    """The plant (it must be the line model: the plane scales its line and its relaxation), the source robot
    and the variants of its mold."""
    from ...controllers._lstm import LSTMConfig
    from ...plants._registry import PopulationSpec, plant_entry

    c = config
    entry = plant_entry(c.plant)
    plant = entry.make(entry.default_period_s)
    if getattr(plant, "model", None) != "line":
        raise ConfigError(f"the memory plane scales the line model's pneumatic line and relaxation; plant {c.plant!r} "
                          f"is {getattr(plant, 'model', type(plant).__name__)!r}: use four_chamber (the default) or a "
                          "robot file of the line model")
    is_file = c.plant.lower().endswith(".json")
    spec = PopulationSpec(robots=() if is_file else ("alpha0",), variants=c.variants, variant_seed=c.variant_seed,
                          spread=c.spread)
    entry.check_config(spec)
    pop = entry.population(spec)
    params = jax.tree_util.tree_map(np.asarray, pop.params)
    return Setup(config=c, entry=entry, plant=plant, source_name=pop.names[0],
                 source=jax.tree_util.tree_map(lambda x: x[0], params),
                 variants=jax.tree_util.tree_map(lambda x: x[1:], params), names=tuple(pop.names[1:]),
                 lstm_cfg=LSTMConfig.from_label(c.lstm, obs_dim=entry.obs_dim, act_dim=entry.act_dim))


def cell_robots(params, s: float, r: float):
    """``params`` (one robot or a population) in cell ``(s, r)``: the line's time constant times ``s``, the
    relaxing stiffness times ``r``."""
    from ...plants._memory_figures import scale_line, scale_relaxation

    return jax.tree_util.tree_map(np.asarray, scale_relaxation(scale_line(params, s), r))


def _cell_label(s: float, r: float) -> str:
    return f"s={s:g} r={r:g}"


def _take_networks(config: MemoryPlaneConfig, out: str, source: str, log) -> None:
    """Copy the cells' fingerprints and LSTMs (``cells.json``, ``networks/``) of the run in ``source`` into
    ``out``, after checking that ``source`` holds a complete set made under this configuration's
    :data:`NETWORK_FIELDS`."""
    import shutil

    theirs_path = os.path.join(source, "config.json")
    cells_path = os.path.join(source, "cells.json")
    if not os.path.isfile(theirs_path) or not os.path.isfile(cells_path):
        raise ConfigError(f"networks_from {source}: no memory-plane run there (config.json and cells.json "
                          "are needed; its networks are written before any cell)")
    with open(theirs_path) as fh:
        theirs = json.load(fh)
    diff = differences(theirs, config.to_dict(), NETWORK_FIELDS)
    if diff:
        raise ConfigError(f"networks_from {source}: its networks were made under another configuration ({diff})")
    with open(cells_path) as fh:
        doc = json.load(fh)
    missing = [e["checkpoint"] for e in doc["cells"] if not os.path.isfile(os.path.join(source, e["checkpoint"]))]
    if missing:
        raise ConfigError(f"networks_from {source}: {len(missing)} checkpoint(s) missing, first {missing[0]}")
    for e in doc["cells"]:
        dst = os.path.join(out, e["checkpoint"])
        os.makedirs(os.path.dirname(dst), exist_ok=True)
        shutil.copyfile(os.path.join(source, e["checkpoint"]), dst)
    doc["networks_from"] = os.path.basename(os.path.normpath(source))
    atomic_write_text(os.path.join(out, "cells.json"), json.dumps(doc, indent=1))
    log(f"memory plane: {len(doc['cells'])} cells' fingerprints and LSTMs taken from {source}")


def _networks(st: Setup, out: str, log) -> dict:
    """Every cell's source robot: its fingerprint (the calibration protocol's walk) and its LSTM (trained on a
    ``samples``-long walk, all cells in one vmapped training); resumed from ``cells.json`` and
    ``networks/cellNNNN.msgpack`` when present."""
    from ...learn._checkpoint import save_checkpoint
    from ...learn._split import TrainConfig
    from ...learn._train_population import population_member, stack_segments, train_population
    from ...plants._memory_figures import relaxation_share
    from ...recordings._fingerprint import fingerprint
    from ..interchange._study import collect_robots

    c = st.config
    path = os.path.join(out, "cells.json")
    if os.path.exists(path):
        with open(path) as fh:
            doc = json.load(fh)
        if all(os.path.exists(os.path.join(out, e["checkpoint"])) for e in doc["cells"]):
            log(f"memory plane: cells' fingerprints and LSTMs resumed from {path}")
            return doc
    t0 = time.perf_counter()
    cells = c.cells
    sources = [cell_robots(st.source, s, r) for s, r in cells]
    stacked = jax.tree_util.tree_map(lambda *xs: np.stack(xs), *sources)
    # one walk for every cell (the same ids): the cells' data differ by their physics alone
    ids = [0] * len(cells)
    fa, fp = collect_robots(st.plant, stacked, ids, c.seed, _FINGERPRINT, c.fingerprint_samples,
                            c.fingerprint_max_delta)
    prints = [fingerprint([(fa[i], fp[i])], period_s=st.plant.period_s) for i in range(len(cells))]
    log(f"memory plane: {len(cells)} cells' fingerprints in {time.perf_counter() - t0:.0f} s; training their LSTMs")
    actions, positions = collect_robots(st.plant, stacked, ids, c.seed, _DATA, c.samples, c.max_delta)
    seeds = [c.seed * 100003 + 31 * i for i in range(len(cells))]
    tc = TrainConfig(max_epochs=c.max_epochs, patience=c.patience, seed=seeds[0])
    tty = sys.stderr.isatty()
    res = train_population(st.lstm_cfg, stack_segments(positions, actions), tc, seeds=seeds, progress=tty,
                           desc=f"{len(cells)} cells' {st.lstm_cfg.label}", log=None if tty else log)
    entries = []
    for i, ((s, r), fpr) in enumerate(zip(cells, prints)):
        rel = os.path.join("networks", f"cell{i:04d}.msgpack")
        save_checkpoint(os.path.join(out, rel), st.lstm_cfg, population_member(res.params, i),
                        extra={"cell": _cell_label(s, r), "line_scale": s, "relaxation_scale": r,
                               "robot": st.source_name, "samples": c.samples})
        src = sources[i]
        entries.append({
            "cell": i, "label": _cell_label(s, r), "line_scale": s, "relaxation_scale": r,
            "line_tau_s": float(np.asarray(src.line_tau_s)),
            "relaxation_share": float(np.asarray(relaxation_share(src))),
            "fingerprint": {"share_lag0": fpr["fir"]["share_lag0"], "share_lags_0_3": fpr["fir"]["share_lags_0_3"],
                            "share_beyond": fpr["fir"]["share_beyond"], "half_lag_s": fpr["fir"].get("half_lag_s"),
                            "cubic_residual_pct": fpr["cubic"]["residual_pct"],
                            "arx_free_run_pct": fpr["arx"]["free_run_pct"]},
            "lstm_test_error_pct": float(res.test_error_pct[i]), "lstm_best_epoch": int(res.best_epoch[i]),
            "lstm_epochs_run": int(res.epochs_run[i]), "checkpoint": rel,
        })
    doc = {"source": st.source_name, "cells": entries, "train": res.summary(),
           "time_s": round(time.perf_counter() - t0, 1)}
    atomic_write_text(path, json.dumps(doc, indent=1))
    log(f"memory plane: {len(cells)} LSTMs trained in {res.train_time_s:.0f} s (test errors "
        + ", ".join(f"{e['lstm_test_error_pct']:.2f}" for e in entries) + " %)")
    return doc


def _engines(st: Setup, ckpt: str):
    """The compiled hybrid (over the w grid) and adaptive-hybrid batch functions with the cell's LSTM."""
    from ...controllers._adaptive import DEFAULT_ADAPTIVE
    from ...controllers._registry import BuildSpec, build_controller
    from ...learn._checkpoint import load_checkpoint
    from ...loop._sharding import padded_size
    from ..sweep._config import DEFAULT_RUNS_PER_CALL, SweepConfig, file_sha256
    from ..sweep._engine import _compiled_batch_fn, _Engine, make_engine

    c = st.config
    n_traj = len(c.trajectories)
    sweep = SweepConfig(plant=c.plant, controller="hybrid", weights=c.weights, variants=c.variants,
                        variant_seed=c.variant_seed, spread=c.spread, trajectories=c.trajectories,
                        n_targets=c.n_targets, trials=c.trials, seed=c.seed,
                        lstm={"checkpoint": ckpt, "sha256": file_sha256(ckpt)})
    hybrid = make_engine(sweep)
    cfg, params, _ = load_checkpoint(ckpt)  # the adaptive hybrid's network (the engine keeps its own copy)
    spec = BuildSpec(pos_scale=st.entry.position_scale, obs_dim=st.entry.obs_dim, act_dim=st.entry.act_dim,
                     network=(cfg, params))
    ctrl, ctrl_params = build_controller("adaptive", spec)
    mesh = hybrid.mesh
    fn = _compiled_batch_fn(st.plant, ctrl, "adaptive", float(st.entry.workspace), n_traj, c.trials,
                            tuple(mesh.devices.flat))
    batch = padded_size(max(1, min(c.variants, DEFAULT_RUNS_PER_CALL // (n_traj * c.trials))), mesh.devices.size)
    adaptive = _Engine(config=sweep, batch_variants=batch, mesh=mesh, fn=fn,
                       shared=jax.tree_util.tree_map(np.asarray, ctrl_params),
                       weights=np.asarray([DEFAULT_ADAPTIVE["w0"]], np.float32), targets=hybrid.targets,
                       base_key=hybrid.base_key)
    return hybrid, adaptive


def _cell(st: Setup, out: str, entry: dict) -> dict:
    """One cell: the hybrid at every w and the adaptive hybrid on the cell's variants (their plant-noise keys
    shared across controllers: the same variant index and trial)."""
    from ...plants._registry import Population
    from ..sweep._engine import sweep_errors

    t0 = time.perf_counter()
    robots = cell_robots(st.variants, entry["line_scale"], entry["relaxation_scale"])
    pop = Population(robots, st.names, ("variant",) * len(st.names))
    hybrid, adaptive = _engines(st, os.path.join(out, entry["checkpoint"]))
    e_w = sweep_errors(hybrid, pop, 0, len(pop))[..., 0].mean(axis=-1)  # (N, NW, NT): mean over trials
    e_ad = sweep_errors(adaptive, pop, 0, len(pop))[:, 0, :, :, 0].mean(axis=-1)  # (N, NT)
    r6 = lambda a: np.round(np.asarray(a, float), 5).tolist()  # noqa: E731  (NaN stays NaN in JSON)
    return {"cell": entry["cell"], "label": entry["label"], "errors_w": r6(e_w), "errors_adaptive": r6(e_ad),
            "time_s": round(time.perf_counter() - t0, 2)}


def run_memory_plane(config: MemoryPlaneConfig, out: str, *, networks_from: str | None = None, log=None) -> dict:
    """Run (or resume) the study into ``out``; returns the combined raw results (see
    :func:`~jaxsoft.studies.memory_plane.summarise`).

    Writes ``out/config.json``, ``out/cells.json`` (every cell's source robot: its physics, fingerprint and
    LSTM), ``out/networks/cellNNNN.msgpack`` (each cell's LSTM; ``jaxsoft sweep --checkpoint`` takes one) and
    ``out/cells/cellNNNN.json`` (the cell's variants' errors at every w and under the adaptive hybrid) as each
    is done; a second call with the same configuration skips what is there.

    ``networks_from``: the folder of another run whose cells' fingerprints and LSTMs to copy instead of
    training them (a run of more variants, another w grid or more trials over the same networks); its
    :data:`NETWORK_FIELDS` must equal this configuration's. Ignored when ``out`` holds its own already.

    Raises:
        ConfigError: ``out`` holds a run of another configuration (the fields that differ are named), the
            plant is not the line model, or ``networks_from`` holds no complete set of this configuration's
            networks (the fields that differ are named).
    """
    log = log or (lambda msg: print(msg, file=sys.stderr, flush=True))
    c = config
    os.makedirs(os.path.join(out, "cells"), exist_ok=True)
    resumed = check_folder_config(out, c.to_dict(), "a memory-plane")
    t_start = time.perf_counter()
    st = setup(c)  # a plant the plane cannot scale is refused before the folder is claimed
    if networks_from is not None and not os.path.isfile(os.path.join(out, "cells.json")):
        _take_networks(c, out, networks_from, log)
    if not resumed:
        write_folder_config(out, c.to_dict())
    nets = _networks(st, out, log)
    results = []
    n = len(nets["cells"])
    for entry in nets["cells"]:
        path = os.path.join(out, "cells", f"cell{entry['cell']:04d}.json")
        if os.path.exists(path):
            with open(path) as fh:
                results.append(json.load(fh))
            continue
        res = _cell(st, out, entry)
        atomic_write_text(path, json.dumps(res))
        results.append(res)
        log(f"memory plane: cell {entry['cell'] + 1}/{n} ({entry['label']}) in {res['time_s']:.0f} s")
    return {
        "config": c.to_dict(),
        "plant": st.entry.name,
        "plant_description": st.entry.description,
        "workspace": float(st.entry.workspace),
        "source": st.source_name,
        "variant_names": list(st.names),
        "cells": [dict(e, **{k: r[k] for k in ("errors_w", "errors_adaptive", "time_s")})
                  for e, r in zip(nets["cells"], results)],
        "train": nets["train"],
        "time": {"networks_s": nets["time_s"], "cells_s": round(sum(r["time_s"] for r in results), 1),
                 "wall_s_this_call": round(time.perf_counter() - t_start, 1)},
    }

"""``jaxsoft reproduce``: the paper's experiments on the simulated robots, stage by stage, cached.

Stages (each writes ``OUT/stages/<name>.json``; a stage whose cache exists for the same configuration is
loaded instead of recomputed, so a second or an interrupted run picks up where it stopped):

1. ``collect``   20000 random-actuation samples from alpha0 at 0.3 s (section V-A).
2. ``train``     the LSTM (default 4-10-128-0.1) on them; checkpoint in ``OUT/cache/lstm.msgpack``.
3. ``fig5b``     one actuation sequence on alpha0, alpha*, beta*: mean tip distances (Fig. 5B).
4. ``table1``    the five Table 1 LSTM configurations.
5. ``table2``    alpha0-LSTM, alpha*-LSTM, alpha*-Hybrid, beta*-LSTM, beta*-Hybrid on A and B (beta3 also
                 at w = 0.5). This stage runs *every* closed loop at 0.3 s in one vmapped batch: the Table 2
                 runs, Table 3's 300 / 500 target runs and Table 4's switch runs (target sequences are
                 padded to the longest one, so one compiled function serves them all; the closed loop is
                 causal, so ticks after a run's last target do not change its error).
6. ``table3``    alpha* / beta* hybrid at 0.25 s (4 Hz) and 0.4 s (2.5 Hz) with 400 targets (one batch per
                 period), and with 300 / 500 targets at 0.3 s (from stage 5).
7. ``table4``    alpha1, trajectory B, hybrid then w = 1 from step 100 / 200 / 300 / 350 (from stage 5).
8. ``sim_study`` hybrid vs CC on the 25 (E, nu) arms (``jaxsoft.studies._sim_study.run_sim_study``, if installed).
9. ``controllers`` every controller on every robot (``jaxsoft controllers``: the table and the K-fit / window
                 study) on each plant model, with that model's dataset and LSTM (full run only).
10. ``adapt``    the adaptive hybrid on beta-like variants, main plant model (full run only).

Every stage but ``sim_study`` and ``adapt`` runs once per plant model (``ReproduceConfig.plant_models``):
the main one in ``OUT/``, each other one in ``OUT/<model>/``.

The LSTM rows of Table 2 are the hybrid with ``w = 0`` (its action then equals the LSTM's exactly), so one
compiled closed loop serves both controllers. The hybrid uses ``w = 0.1`` on every robot but beta3, where
the paper raised it to 0.5; ``beta*-Hybrid`` follows the paper (beta3 at 0.5) and
``beta*-Hybrid (w=0.1)`` keeps 0.1 on beta3 as well. Trials differ in the plant's noise keys; the same
robot and trial get the same key under every controller (common random numbers).

Modules: ``_config`` (stages, robots, the paper's figures, :class:`ReproduceConfig`), ``_run`` (the stage
cache), ``_stages`` (collect, train, Fig. 5B, Table 1, simulation study), ``_closed_loops`` (Tables 2-4),
``_report`` (``results.json``, ``report.md`` and its data-driven discussion).
"""

from __future__ import annotations

import json
import os
import sys
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

from ..._errors import ConfigError
from ..._io import atomic_write_text
from ._config import ALPHAS as ALPHAS
from ._config import BETA3_W as BETA3_W
from ._config import BETAS as BETAS
from ._config import PAPER as PAPER
from ._config import STAGES as STAGES
from ._config import SWITCH_STEPS as SWITCH_STEPS
from ._config import ReproduceConfig as ReproduceConfig
from ._closed_loops import _stage_table2, _stage_table3, _stage_table4
from ._report import _report, _results_json, side_by_side
from ._run import _json_default, _Run
from ._config import ARM_STAGES as ARM_STAGES
from ._config import BEYOND_COMMANDS as BEYOND_COMMANDS
from ._config import BEYOND_STAGES as BEYOND_STAGES
from ._config import PAPER_STAGES as PAPER_STAGES
from ._config import MAIN_MODEL_ONLY_STAGES as MAIN_MODEL_ONLY_STAGES
from ._stages import (
    _stage_adapt,
    _stage_collect,
    _stage_controllers,
    _stage_fig5b,
    _stage_elastica_study,
    _stage_interchange,
    _stage_sim_study,
    _stage_table1,
    _stage_train,
)

__all__ = ["PAPER", "PAPER_STAGES", "STAGES", "STUDY_STAGES", "ReproduceConfig", "reproduce"]

STUDY_STAGES = {
    "fig5b": ("fig5b",),
    "table1": ("collect", "table1"),
    "table2": ("collect", "train", "table2"),
    "table3": ("collect", "train", "table2", "table3"),
    "table4": ("collect", "train", "table2", "table4"),
    "sim_study": ("sim_study",),
    "elastica_study": ("elastica_study",),
    "controllers": ("collect", "train", "controllers"),
    "adapt": ("collect", "train", "adapt"),
    "interchange": ("interchange",),
}

_STAGE_FNS = {
    "collect": _stage_collect,
    "train": _stage_train,
    "fig5b": _stage_fig5b,
    "table1": _stage_table1,
    "table2": _stage_table2,
    "table3": _stage_table3,
    "table4": _stage_table4,
    "sim_study": _stage_sim_study,
    "elastica_study": _stage_elastica_study,
    "controllers": _stage_controllers,
    "adapt": _stage_adapt,
    "interchange": _stage_interchange,
}




def reproduce(
    out: str | os.PathLike = "results",
    config: ReproduceConfig | None = None,
    *,
    stages: tuple = PAPER_STAGES,
    force: bool = False,
    log: Callable[[str], None] | None = None,
    jobs: int = 1,
) -> dict:
    """Run (or load from cache) every stage and write ``OUT/report.md`` and ``OUT/results.json``.

    Args:
        out: output folder.
        config: :class:`ReproduceConfig` (default: the full run).
        stages: which stages to run (dependencies must be cached or included); default the paper's
            experiments (``PAPER_STAGES``), ``STAGES`` for every stage beyond them as well.
        force: recompute stages even when cached.
        log: progress sink (default: print to stderr).
        jobs: processes; with 2 a side process (``_lanes``) takes the simulation study, Fig. 5B and a share
            of Table 1 beside the main one (the command line's default on a machine with two cores or more).

    Returns:
        the ``results.json`` dict (every stage's figures beside the paper's, timings, ``plant_models``);
        ``OUT/report.md``, ``OUT/results.json`` and the figures are written as well.

    Raises:
        ConfigError: an unknown stage name.

    Examples:
        >>> import jaxsoft
        >>> quick = jaxsoft.ReproduceConfig.quick_config()                    # the few-minute smoke run
        >>> results = jaxsoft.reproduce("results/quick", quick, stages=("collect", "train", "fig5b"))
        >>> results["plant_models"]
        ['memory']
    """
    config = ReproduceConfig.full() if config is None else config
    log = log or (lambda msg: print(msg, file=sys.stderr, flush=True))
    unknown = [s for s in stages if s not in STAGES]
    if unknown:
        raise ConfigError(f"unknown stages {unknown}; stages: {', '.join(STAGES)}")
    out = Path(out)
    t_start = time.perf_counter()
    by_model: dict[str, dict] = {}
    timing: dict[str, Any] = {"stages": {}}
    if jobs < 1:
        raise ConfigError(f"jobs must be >= 1, got {jobs}")
    for k, model in enumerate(config.plant_models):
        main_model = k == 0
        run = _Run(out if main_model else out / model, config, log, model)
        # the simulation study's arm (and the rod study's) has no plant model and the adaptive study runs on
        # the main model: they run once, with the main model's stages
        names = [n for n in STAGES if main_model or n not in MAIN_MODEL_ONLY_STAGES]
        lane = _start_lane(run, stages, force, log) if main_model and jobs >= 2 else None
        try:
            with _main_lane(lane is not None):
                by_model[model] = _run_stages(run, names, stages, force, log, timing,
                                              "" if main_model else f"{model}/")
        finally:
            if lane is not None:
                lane.close()
                run.objects.pop("lane", None)
    timing["stages"] = {k: timing["stages"][k] for k in sorted(timing["stages"], key=_stage_order)}
    timing["total_s"] = time.perf_counter() - t_start
    flat_timing = {k: v["wall_s"] for k, v in timing["stages"].items()}
    flat_timing["total"] = float(sum(v["wall_s"] for v in timing["stages"].values()))
    flat_timing["this_invocation"] = timing["total_s"]
    try:
        load = os.getloadavg()[0]
    except OSError:
        load = None
    timing["load_average_1min_at_end"] = None if load is None else round(load, 1)
    main = config.plant_models[0]
    res_json = _results_json(by_model[main], flat_timing, config, by_model=by_model)
    res_json["plant_models"] = list(config.plant_models)
    res_json["stage_times_s"] = {k: {"wall_s": round(v["wall_s"], 2),
                                     "cpu_s": None if v.get("cpu_s") is None else round(v["cpu_s"], 2),
                                     "cached": v["cached"], "process": v.get("lane", "main")}
                                 for k, v in timing["stages"].items()}
    ran = {name.rpartition("/")[2] for name in timing["stages"]}
    res_json["not_run"] = {s: BEYOND_COMMANDS[s] for s in BEYOND_COMMANDS if s not in ran}
    others = [m for m in ("line", "quasi_static") if m not in config.plant_models]
    if others:
        res_json["not_run"]["plant_models"] = ("jaxsoft reproduce --plant-models "
                                               + ",".join(list(config.plant_models) + others))
    timing["not_run"] = res_json["not_run"]
    res_json["plants"] = {m: {k: v for k, v in _results_json(r, {}, config).items()
                              if k in ("table1", "table2", "table3", "table4", "fig5b")}
                          for m, r in by_model.items()}
    if len(by_model) > 1:
        res_json["side_by_side"] = side_by_side(by_model, list(config.plant_models))
    atomic_write_text(out / "results.json", json.dumps(res_json, indent=1, default=_json_default))
    atomic_write_text(out / "report.md", _report(by_model[main], timing, config, out, by_model=by_model))
    for model in config.plant_models[1:]:
        model_stages = dict(by_model[model], **{n: by_model[main].get(n, {}) for n in ARM_STAGES})
        atomic_write_text(out / model / "report.md", _report(model_stages, timing, config, out / model,
                                                             model=model))
    log(f"wrote {out / 'report.md'} and {out / 'results.json'} ({timing['total_s']:.1f} s)")
    return res_json


def _stage_order(label: str) -> tuple:
    model, _, name = label.rpartition("/")
    return (model != "", model, STAGES.index(name) if name in STAGES else len(STAGES))


def _start_lane(run: _Run, requested, force: bool, log):
    """The side lane for the requested stages that are not cached, or ``None`` when it has nothing to do."""
    from ._lanes import SideLane, plan_lanes

    todo = [s for s in requested if force or run.load_stage(s) is None]
    plan = plan_lanes(run.config, todo)
    if not plan.side:
        return None
    lane = SideLane(run.out, run.config, plan, log, force)
    run.objects["lane"] = lane
    return lane


def _main_lane(on: bool):
    import contextlib

    from ._lanes import main_lane

    return main_lane() if on else contextlib.nullcontext()


def _lane_order(names, lane) -> list:
    """With a side lane the main process does its own stages first and Table 1 (whose rows the side lane
    shares) after Tables 2-4, then collects the side lane's stages."""
    if lane is None:
        return list(names)
    own = [n for n in names if not lane.plan.owns(n) and n != "table1"]
    return own + [n for n in names if n == "table1"] + [n for n in names if lane.plan.owns(n)]


def _run_stages(run: _Run, names, requested, force: bool, log, timing: dict, prefix: str) -> dict:
    """Run (or load) the stages ``names`` of one plant model; timings under ``prefix + name``."""
    results: dict[str, dict] = {}
    lane = run.objects.get("lane")
    names = _lane_order(names, lane)
    n = len(names)
    for i, name in enumerate(names, 1):
        label = f"{prefix}{name}"
        if lane is not None and lane.plan.owns(name) and name in requested and lane.wait(name):
            done = run.load_stage(name)
            if done is not None:
                log(f"[{i}/{n}] {label}: done by the side lane in {done['wall_s']:.1f} s")
                results[name] = done["result"]
                timing["stages"][label] = {"wall_s": done["wall_s"], "cpu_s": done.get("cpu_s"), "cached": False,
                                           "lane": "side"}
                continue
        cached = None if force else run.load_stage(name)
        if name not in requested and cached is None:
            continue
        if cached is not None:
            log(f"[{i}/{n}] {label}: cached ({cached['wall_s']:.1f} s when computed)")
            results[name] = cached["result"]
            timing["stages"][label] = {"wall_s": cached["wall_s"], "cpu_s": cached.get("cpu_s"), "cached": True}
            continue
        log(f"[{i}/{n}] {label}: running (plant model {run.model})")
        t0, c0 = time.perf_counter(), time.process_time()
        res = _STAGE_FNS[name](run)
        wall = time.perf_counter() - t0
        cpu = time.process_time() - c0
        res = json.loads(json.dumps(res, default=_json_default))
        if not res.pop("_nocache", False):  # a stage that could not run is retried next time
            run.save_stage(name, res, wall, cpu)
        results[name] = res
        timing["stages"][label] = {"wall_s": wall, "cpu_s": cpu, "cached": False}
        log(f"[{i}/{n}] {label}: done in {wall:.1f} s (CPU time of this process {cpu:.1f} s)")
    return results

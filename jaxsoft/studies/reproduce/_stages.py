"""The stages of ``jaxsoft reproduce`` that train or calibrate: data collection, LSTM training, Fig. 5B,
Table 1 and the simulation study."""

from __future__ import annotations

import dataclasses
import functools
import json

import numpy as np

from ._config import _lstm_config
from ._run import _json_default, _Run


def _stage_collect(run: _Run) -> dict:
    from ...learn._collect import collect_to_file
    from ...plants._robots import named_robot

    c = run.config
    path = run.cache_dir / "alpha0_dataset.npz"
    meta = collect_to_file(path, run.plant(c.period_s), named_robot("alpha0"), robot="alpha0",
                           seed=c.seed, n_samples=c.n_samples)
    return {"path": str(path.relative_to(run.out)), "metadata": meta}


def _dataset(run: _Run):
    if "dataset" not in run.objects:
        from ...learn._dataset import load_dataset

        run.objects["dataset"] = load_dataset(run.cache_dir / "alpha0_dataset.npz", expected_dims=(2, 2))
    return run.objects["dataset"]


def _stage_train(run: _Run) -> dict:
    from ...learn._checkpoint import save_checkpoint
    from ...learn._train import TrainConfig, train_lstm

    c = run.config
    ds = _dataset(run)
    cfg = _lstm_config(c.lstm)
    tc = TrainConfig(max_epochs=c.max_epochs, patience=c.patience, seed=c.seed)
    reuse = _table1_reuses_main(c, ds.n_samples)
    res = train_lstm(cfg, ds.positions, ds.actions, tc, progress=True,
                     budgets=(c.table1_max_epochs,) if reuse else ())
    save_checkpoint(run.cache_dir / "lstm.msgpack", cfg, res.params, extra=res.summary())
    if reuse:
        pre = res.prefixes[c.table1_max_epochs]
        save_checkpoint(run.cache_dir / _TABLE1_MAIN_ROW, cfg, pre.params, extra=pre.summary())
    s = res.summary()
    s.pop("history", None)
    return s


#: The main LSTM's first ``table1_max_epochs`` epochs, saved by the train stage as Table 1's row of that label.
_TABLE1_MAIN_ROW = "lstm_table1_budget.msgpack"


def _table1_reuses_main(c, n_samples: int) -> bool:
    """Whether Table 1's row ``c.lstm`` is the main training's first ``table1_max_epochs`` epochs: the same
    configuration, data (Table 1 on every sample), seed and settings, and a budget within the main one.
    Early stopping only looks back, so that prefix is what training the row on its own gives."""
    return (c.lstm in c.table1_configs and c.table1_samples >= n_samples
            and c.table1_max_epochs <= c.max_epochs)


def _lstm(run: _Run):
    if "lstm" not in run.objects:
        from ...learn._checkpoint import load_checkpoint

        cfg, params, _ = load_checkpoint(run.cache_dir / "lstm.msgpack", _lstm_config(run.config.lstm))
        run.objects["lstm"] = (cfg, params)
    return run.objects["lstm"]


def _stage_fig5b(run: _Run) -> dict:
    from .._calibrate import CalibrationSpec, calibration_figures

    c = run.config
    spec = CalibrationSpec(workspace_samples=c.calib_workspace_samples, compare_steps=c.calib_compare_steps,
                           period_s=c.period_s, seed=c.seed)
    return calibration_figures(spec, plant=run.plant(c.period_s))


def _stage_table1(run: _Run) -> dict:
    """Table 1: every configuration's row, from (in this order) the train stage's budget prefix, a row
    saved by an interrupted run or by the side lane (``_lanes``), or trained here (equal shapes together)."""
    from .._table1 import _groups
    from ...learn._train import TEST_ERROR_DEFINITION

    c = run.config
    positions, actions, n = _table1_data(run)
    configs = [_lstm_config(label) for label in c.table1_configs]
    rows: dict[str, object] = {}
    groups: list[dict] = []
    main_row = _table1_main_row(run, configs)
    if main_row is not None:
        rows[main_row.config.label] = main_row
    rows.update(_saved_table1_rows(run, [cfg for cfg in configs if cfg.label not in rows]))
    lane = run.objects.get("lane")
    lane_tasks = [t for t in (lane.plan.side if lane is not None else ()) if t.startswith("table1:")]
    lane_labels = {label for t in lane_tasks for label in t.removeprefix("table1:").split("+")}

    def train_here(todo):
        for idx in _groups(todo, True):
            groups.append(train_table1_group(run, tuple(todo[i].label for i in idx), progress=True))
        rows.update(_saved_table1_rows(run, todo))

    train_here([cfg for cfg in configs if cfg.label not in rows and cfg.label not in lane_labels])
    for task in lane_tasks:
        labels = task.removeprefix("table1:").split("+")
        if all(label in rows for label in labels):  # saved before this stage began
            if lane.task_wall_s(task):
                groups.append({"configs": labels, "wall_s": lane.task_wall_s(task), "lane": "side"})
            continue
        ok = lane.wait(task)
        todo = [cfg for cfg in configs if cfg.label in labels]
        got = _saved_table1_rows(run, todo) if ok else {}
        rows.update(got)
        if got:
            groups.append({"configs": labels, "wall_s": lane.task_wall_s(task), "lane": "side"})
        train_here([cfg for cfg in todo if cfg.label not in rows])
    train_here([cfg for cfg in configs if cfg.label not in rows])  # a row the lane reported but did not save
    results = [rows[cfg.label] for cfg in configs]
    timing = {"total_wall_s": float(sum(g["wall_s"] for g in groups)), "groups": groups, "vmap": True}
    if main_row is not None:
        timing["reused"] = {"config": main_row.config.label,
                            "from": f"the train stage's first {c.table1_max_epochs} epochs (same data, seed, settings)"}
    table = {}
    for r in results:
        e = _test_window_errors(r, positions, actions)
        table[r.config.label] = {"mean": float(e.mean()), "std": float(e.std())}
    details = {r.config.label: {k: v for k, v in r.summary().items() if k != "history"} for r in results}
    return {"table": table, "details": details, "timing": timing, "n_samples": n,
            "definition": TEST_ERROR_DEFINITION}


def _table1_data(run: _Run):
    c = run.config
    ds = _dataset(run)
    n = min(c.table1_samples, ds.n_samples)
    return ds.positions[: n + 1], ds.actions[:n], n


def _table1_row_path(run: _Run, label: str):
    return run.cache_dir / "table1_rows" / f"{label}.msgpack"


def train_table1_group(run: _Run, labels: tuple, *, progress: bool) -> dict:
    """Train one group of Table 1 configurations (equal shapes, vmapped) and save each row's checkpoint
    (weights and training summary, keyed by the configuration's hash) to ``OUT/cache/table1_rows/``;
    returns the group's timing entry."""
    from .._table1 import run_table1
    from ...learn._checkpoint import save_checkpoint
    from ...learn._train import TrainConfig

    c = run.config
    positions, actions, _ = _table1_data(run)
    configs = [_lstm_config(label) for label in labels]
    tc = TrainConfig(max_epochs=c.table1_max_epochs, patience=c.patience, seed=c.seed)
    results, timing = run_table1(positions, actions, tc, configs=configs, vmap=True, progress=progress)
    for r in results:
        save_checkpoint(_table1_row_path(run, r.config.label), r.config, r.params,
                        extra={"config_hash": c.hash(), "summary": r.summary()})
    return {"configs": list(labels), "wall_s": timing["total_wall_s"], "lane": "main" if progress else "side"}


def _saved_table1_rows(run: _Run, configs) -> dict:
    """The rows of ``configs`` saved for this configuration (by an earlier, interrupted run or the side
    lane), as ``TrainResult``; a missing, unreadable or other-configuration file is left out."""
    from ..._errors import CheckpointError
    from ...learn._checkpoint import load_checkpoint
    from ...learn._train import TrainResult

    rows = {}
    for cfg in configs:
        path = _table1_row_path(run, cfg.label)
        if not path.is_file():
            continue
        try:
            cfg_, params, extra = load_checkpoint(path, cfg)
        except CheckpointError:
            continue
        if extra.get("config_hash") == run.config.hash():
            rows[cfg.label] = TrainResult.from_summary(cfg_, params, extra["summary"])
    return rows


def _table1_main_row(run: _Run, configs):
    """Table 1's row of the main LSTM from the train stage's budget prefix, or ``None`` (no reuse, or a
    cached train stage from before the prefix was saved: then Table 1 trains that row itself)."""
    from ...learn._checkpoint import load_checkpoint
    from ...learn._train import TrainResult

    c = run.config
    path = run.cache_dir / _TABLE1_MAIN_ROW
    if not _table1_reuses_main(c, _dataset(run).n_samples) or not path.exists():
        return None
    cfg = next(cfg for cfg in configs if cfg.label == c.lstm)
    cfg, params, extra = load_checkpoint(path, cfg)
    return TrainResult.from_summary(cfg, params, extra)


@functools.lru_cache(maxsize=8)
def _batched_lstm_action(cfg):
    import jax

    from ...controllers._lstm import lstm_action

    return jax.jit(jax.vmap(lambda params, p, a: lstm_action(cfg, params, p, a), in_axes=(None, 0, 0)))


def _test_window_errors(result, positions, actions) -> np.ndarray:
    """Per test window, the Table 1 error (mean over the action's channels of |a_hat - a| / 2, %), so that
    Table 1 gets a spread as well as the mean (the mean equals ``result.test_error_pct``)."""
    import jax.numpy as jnp

    from ...learn._train import make_windows, split_bounds

    cfg = result.config
    norm = result.params.norm
    win = make_windows(cfg, positions, actions, norm)
    _, i_test = split_bounds(len(win.y), result.train_config.split)
    W = cfg.window
    t = np.arange(W, actions.shape[0])[i_test:]
    pos_idx = t[:, None] - W + 1 + np.arange(W + 1)[None, :]  # p_{t-W+1} .. p_{t+1}
    act_idx = t[:, None] - W + np.arange(W)[None, :]  # a_{t-W} .. a_{t-1}
    fn = _batched_lstm_action(dataclasses.replace(cfg, dropout=0.0))
    a_hat = np.clip(np.asarray(fn(result.params, jnp.asarray(positions[pos_idx], jnp.float32), jnp.asarray(actions[act_idx], jnp.float32))), -1, 1)
    return 100.0 * np.abs(a_hat - np.asarray(actions)[t]).mean(axis=1) / 2.0


# --- closed-loop batches -----------------------------------------------------------------------------



def _stage_sim_study(run: _Run) -> dict:
    """Hybrid vs CC on the 25 arms; a failure of the study fails the stage (and the run), loudly."""
    from .._sim_study import run_sim_study

    from .._sim_study import SimStudyConfig

    c = run.config
    cfg = SimStudyConfig.quick() if c.quick else SimStudyConfig(diagnostics=c.sim_diagnostics)
    res = run_sim_study(seed=c.seed, out_dir=run.fig_dir, progress=True, config=cfg)
    res["config"]["quick"] = bool(c.quick)
    res = json.loads(json.dumps(res, default=_json_default))
    return {"available": True, **res}


def _stage_elastica_study(run: _Run) -> dict:
    """The simulation study on PyElastica rods and the PRB fidelity (``jaxsoft elastica-study``), when the
    ``elastica`` extra is installed; resumable under ``OUT/elastica_study/``."""
    from .._elastica_study import elastica_available, run_elastica_study
    from .._prb_fidelity import prb_fidelity

    if run.config.quick:
        return _not_in_quick("jaxsoft elastica-study --quick")
    if not elastica_available():
        return {"available": False, "_nocache": True,
                "reason": 'PyElastica is not installed: pip install "jaxsoft[elastica]"'}
    study = run_elastica_study(seed=run.config.seed, out_dir=run.out, progress=True)
    fidelity = prb_fidelity(progress=True, cache_dir=run.out / "elastica_study")
    return {"available": True, "study": study, "fidelity": fidelity}


def _not_in_quick(command: str) -> dict:
    return {"available": False, "reason": f"not run in --quick (minutes of work): run `{command}`"}


def _stage_controllers(run: _Run) -> dict:
    """Every controller on every robot (``jaxsoft controllers``) on this run's plant model, with its data
    and LSTM (the GRU and the CC are trained / identified here on the same data): the table, the K-fit
    window / units study with Table 4 side by side. The report and ``results.json`` join the models'
    stages (``combine_controllers_results``)."""
    if run.config.quick:
        return _not_in_quick("jaxsoft controllers --quick")
    from .._controllers_study import ControllersStudyConfig, run_controllers_study

    c = run.config
    ds = _dataset(run)
    study = ControllersStudyConfig(seed=c.seed, n_samples=c.n_samples, period_s=c.period_s, lstm=c.lstm,
                                   gru=f"gru-{c.lstm}", max_epochs=c.max_epochs, patience=c.patience, trials=1,
                                   n_targets=c.n_targets, sections=("table", "window"), plant_models=(run.model,))
    return {"available": True, **run_controllers_study(study, datasets={run.model: (ds.positions, ds.actions)},
                                                       lstms={run.model: _lstm(run)})}


def _stage_adapt(run: _Run) -> dict:
    """The adaptive hybrid against fixed w, the best fixed w and the hindsight oracle (``jaxsoft adapt``,
    its evaluation part) on beta-like variants, with the reproduce LSTM."""
    if run.config.quick:
        return _not_in_quick("jaxsoft adapt --quick")
    from ..adapt import AdaptConfig, plot_w_trace, run_adapt_study

    c = run.config
    cfg, params = _lstm(run)
    study = AdaptConfig(variants=64, trials=1, seed=c.seed, n_targets=c.n_targets,
                        weights=tuple(np.round(np.linspace(0.0, 1.0, 11), 4)))
    res = run_adapt_study(study, cfg, params, parts=("eval",))
    res["figure"] = str(plot_w_trace(res, run.fig_dir / "adapt_w.png"))
    return {"available": True, **res}


#: The interchange study's size inside ``jaxsoft reproduce --beyond`` (``jaxsoft interchange`` runs 256 robots).
INTERCHANGE_IN_REPRODUCE = dict(variants=8, trials=1, robot_chunk=8)


def _stage_interchange(run: _Run) -> dict:
    """Interchangeability over a population (``jaxsoft interchange``) on this run's plant model, at
    :data:`INTERCHANGE_IN_REPRODUCE`'s size: every robot with its own data and networks, written (and
    resumed) under ``OUT/interchange``."""
    if run.config.quick:
        return _not_in_quick("jaxsoft interchange --quick")
    from ..interchange import PLANT_OF_MODEL, InterchangeConfig, plot_distance, plot_ratios, run_interchange, write_outputs

    c = run.config
    study = InterchangeConfig(plant=PLANT_OF_MODEL[run.model], seed=c.seed, n_targets=c.n_targets,
                              **INTERCHANGE_IN_REPRODUCE)
    folder = str(run.out / "interchange")
    raw = run_interchange(study, folder, log=run.log)
    written = write_outputs(raw, folder, plot=False)
    return {"available": True, "raw": raw, "summary": written["summary"],
            "figures": [str(plot_ratios(raw, run.fig_dir / "interchange_ratios.png")),
                        str(plot_distance(raw, run.fig_dir / "interchange_distance.png"))]}


#: The stages the side lane may run (``_lanes.LANE_STAGES``).
_STAGE_FNS_LANE = {"sim_study": _stage_sim_study, "fig5b": _stage_fig5b}

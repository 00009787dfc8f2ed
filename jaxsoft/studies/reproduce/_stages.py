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
    res = train_lstm(cfg, ds.positions, ds.actions, tc, progress=True)
    save_checkpoint(run.cache_dir / "lstm.msgpack", cfg, res.params, extra=res.summary())
    s = res.summary()
    s.pop("history", None)
    return s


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
    from .._table1 import run_table1
    from ...learn._train import TEST_ERROR_DEFINITION, TrainConfig

    c = run.config
    ds = _dataset(run)
    n = min(c.table1_samples, ds.n_samples)
    configs = [_lstm_config(label) for label in c.table1_configs]
    tc = TrainConfig(max_epochs=c.table1_max_epochs, patience=c.patience, seed=c.seed)
    positions, actions = ds.positions[: n + 1], ds.actions[:n]
    results, timing = run_table1(positions, actions, tc, configs=configs, vmap=True, progress=True)
    table = {}
    for r in results:
        e = _test_window_errors(r, positions, actions)
        table[r.config.label] = {"mean": float(e.mean()), "std": float(e.std())}
    details = {r.config.label: {k: v for k, v in r.summary().items() if k != "history"} for r in results}
    return {"table": table, "details": details, "timing": timing, "n_samples": n,
            "definition": TEST_ERROR_DEFINITION}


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

    res = run_sim_study(quick=run.config.quick, seed=run.config.seed, out_dir=run.fig_dir, progress=True)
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

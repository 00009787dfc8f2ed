"""The closed-loop stages of ``jaxsoft reproduce``: Tables 2, 3 and 4, run as vmapped batches."""

from __future__ import annotations

import json
import math
import time

import numpy as np

from ..._io import atomic_write_text
from .._paper import paper_w
from ._config import ALPHAS, BETAS, SWITCH_STEPS, ReproduceConfig
from ._run import _ms, _Run
from ._stages import _dataset, _lstm


def _controller(run: _Run):
    from ...controllers._factory import make_hybrid
    from ...plants._robots import WORKSPACE_HALF_SIDE_MM

    cfg, params = _lstm(run)
    ctrl, hp = make_hybrid(cfg, params, pos_scale=WORKSPACE_HALF_SIDE_MM)
    return ctrl, hp.offline, hp.online


def _run_batch(run: _Run, specs: list[dict], period_s: float, label: str) -> dict:
    """Run the closed loops described by ``specs`` (dicts: robot, w, switch, traj, n_targets, trial) at one
    control period, in one vmapped batch; returns arrays ``positions (N, T_max, 2)`` etc."""
    import jax
    import jax.numpy as jnp

    from ...controllers._hybrid import NEVER, HybridParams, hybrid_params
    from ...loop._engine import run_grid, run_keys
    from ...plants._robots import ROBOT_NAMES, named_robots
    from ...plants._trajectories import trajectory

    ctrl, lstm_params, kin_params = _controller(run)
    n = len(specs)
    targets = [trajectory(s["traj"], s["n_targets"]) for s in specs]
    robots = named_robots([s["robot"] for s in specs])
    w = jnp.asarray([s["w"] for s in specs], jnp.float32)
    switch = jnp.asarray([NEVER if s["switch"] is None else s["switch"] for s in specs], jnp.int32)
    params = hybrid_params(lstm_params, kin_params, w, switch)
    axes = HybridParams(None, None, 0, 0)
    keys = run_keys(jax.random.PRNGKey(run.config.seed),
                    [1000 + ROBOT_NAMES.index(s["robot"]) for s in specs], [s["trial"] for s in specs],
                    [{"A": 0, "B": 1}[s["traj"]] * 1000 + s["n_targets"] for s in specs])
    n_chunks = max(1, math.ceil(n / run.config.chunk))
    chunk = math.ceil(n / n_chunks)
    t_max = max(s["n_targets"] for s in specs)
    t0 = time.perf_counter()

    def progress(done, total):
        run.log(f"    {label}: {done}/{total} runs ({t_max} ticks at {period_s:g} s) {time.perf_counter() - t0:.0f} s")

    res = run_grid(run.plant(period_s), ctrl, robots, params, targets, keys, ctrl_axes=axes, chunk=chunk,
                   progress=progress)
    return {"positions": res.positions, "true_positions": res.true_positions, "actions": res.actions,
            "targets": res.targets, "n_targets": res.n_targets}


def _specs_table2(c: ReproduceConfig) -> list[dict]:
    specs = []
    for traj in ("A", "B"):
        for trial in range(c.trials):
            add = lambda robot, w, group, switch=None: specs.append(
                dict(robot=robot, w=w, switch=switch, traj=traj, n_targets=c.n_targets, trial=trial, group=group))
            add("alpha0", 0.0, "table2")
            for r in ALPHAS + BETAS:
                add(r, 0.0, "table2")
                add(r, 0.1, "table2")
            add("beta3", paper_w("beta3"), "table2")
            if traj == "B":
                for sw in SWITCH_STEPS:
                    add("alpha1", 0.1, "table4", sw)
            for n_t in c.table3_targets:
                for r in ALPHAS + BETAS:
                    specs.append(dict(robot=r, w=paper_w(r), switch=None, traj=traj,
                                      n_targets=n_t, trial=trial, group="table3"))
    return specs


def _select(specs, **match) -> np.ndarray:
    return np.asarray([i for i, s in enumerate(specs) if all(
        (s[k] in v) if isinstance(v, (tuple, list, set)) else s[k] == v for k, v in match.items())], int)


def _errors(arrays: dict, idx: np.ndarray) -> np.ndarray:
    from ...loop._metrics import step_errors_pct

    out = []
    for i in idx:
        n_t = int(arrays["n_targets"][i])
        out.append(step_errors_pct(arrays["positions"][i, :n_t], arrays["targets"][i, :n_t]))
    return np.concatenate(out) if out else np.zeros(0)


def _group_stats(arrays, specs, **match) -> dict:
    from ...loop._metrics import summarise

    idx = _select(specs, **match)
    if idx.size == 0:
        raise RuntimeError(f"no runs match {match}")
    return summarise(_errors(arrays, idx))


def _stage_table2(run: _Run) -> dict:
    c = run.config
    specs = _specs_table2(c)
    arrays = _run_batch(run, specs, c.period_s, "closed loops at the training period")
    run.save_arrays("runs_period", **arrays)
    atomic_write_text(run.cache_dir / "runs_period_specs.json", json.dumps(specs))
    t2 = {}
    per_robot = {}
    for traj in ("A", "B"):
        sel = dict(traj=traj, group="table2", switch=None)
        rows = {
            "alpha0-LSTM": _group_stats(arrays, specs, robot="alpha0", w=0.0, **sel),
            "alpha*-LSTM": _group_stats(arrays, specs, robot=ALPHAS, w=0.0, **sel),
            "alpha*-Hybrid": _group_stats(arrays, specs, robot=ALPHAS, w=0.1, **sel),
            "beta*-LSTM": _group_stats(arrays, specs, robot=BETAS, w=0.0, **sel),
        }
        from ...loop._metrics import summarise

        hyb_idx = np.concatenate([_select(specs, robot=r, w=paper_w(r), **sel) for r in BETAS])
        rows["beta*-Hybrid"] = summarise(_errors(arrays, hyb_idx))
        rows["beta*-Hybrid (w=0.1)"] = _group_stats(arrays, specs, robot=BETAS, w=0.1, **sel)
        for name, st in rows.items():
            t2.setdefault(name, {})[traj] = st
        for r in ("alpha0",) + ALPHAS + BETAS:
            ws = [0.0] if r == "alpha0" else [0.0, 0.1] + ([paper_w(r)] if paper_w(r) != 0.1 else [])
            for w in ws:
                key = f"{r}-{'LSTM' if w == 0 else f'Hybrid w={w:g}'}"
                per_robot.setdefault(key, {})[traj] = _group_stats(arrays, specs, robot=r, w=w, **sel)
    _plot_table2(run, specs, arrays)
    diag = _kinematics_diagnostics(run, specs, arrays)
    return {"table": {k: {t: _ms(v) for t, v in d.items()} for k, d in t2.items()}, "details": t2,
            "per_robot": per_robot, "n_runs_in_batch": len(specs), "diagnostics": diag}


def _kinematics_diagnostics(run, specs, arrays) -> dict:
    """Measurements that explain the hybrid's effect: per robot, the LSTM's mean signed error (bias) and
    how much the kinematics controller's blended action changes the LSTM's (mean |a_hybrid - a_LSTM|)."""
    out = {}
    for r in ALPHAS + BETAS:
        for traj in ("A", "B"):
            i_l = _select(specs, robot=r, w=0.0, traj=traj, group="table2")
            i_h = _select(specs, robot=r, w=paper_w(r), traj=traj, group="table2")
            n_t = int(arrays["n_targets"][i_l[0]])
            d_l = arrays["positions"][i_l, :n_t] - arrays["targets"][i_l, :n_t]
            d_h = arrays["positions"][i_h, :n_t] - arrays["targets"][i_h, :n_t]
            out[f"{r}-{traj}"] = {
                "lstm_bias_mm": [round(float(x), 2) for x in d_l.reshape(-1, 2).mean(0)],
                "hybrid_bias_mm": [round(float(x), 2) for x in d_h.reshape(-1, 2).mean(0)],
                "mean_abs_action_change": float(np.abs(arrays["actions"][i_h, :n_t] - arrays["actions"][i_l, :n_t]).mean()),
            }
    return out


def _workspace_points(run: _Run):
    try:
        return _dataset(run).positions
    except Exception:  # noqa: BLE001 - a missing dataset only removes the background dots
        return None


def _trials(arrays, specs, **match):
    idx = _select(specs, **match)
    n_t = int(arrays["n_targets"][idx[0]])
    return arrays["targets"][idx[0], :n_t], arrays["positions"][idx, :n_t]


def _plot_table2(run: _Run, specs, arrays) -> None:
    from ..._plots import plot_tracking_grid, plot_trajectories
    from ...plants._trajectories import trajectory

    ws = _workspace_points(run)
    plot_trajectories(run.fig_dir / "trajectories.png", {n: trajectory(n, run.config.n_targets) for n in "AB"}, ws)
    for ctrl_name, w_of in (("lstm", lambda r: 0.0), ("hybrid", paper_w)):
        panels = []
        for traj in ("A", "B"):
            for r in ("alpha0",) + ALPHAS + BETAS:
                if r == "alpha0" and ctrl_name == "hybrid":
                    continue
                tg, tr = _trials(arrays, specs, robot=r, w=w_of(r), traj=traj, group="table2")
                panels.append({"title": f"{r}, {ctrl_name}{'' if w_of(r) in (0.0, 0.1) else f' w={w_of(r):g}'}, {traj}",
                               "targets": tg, "trials": tr})
        plot_tracking_grid(run.fig_dir / f"table2_{ctrl_name}.png", panels, ws, ncols=7 if ctrl_name == "lstm" else 6,
                           suptitle=f"Table 2, {ctrl_name} controller (red desired, blue real, band: trials)")


def _period_arrays(run: _Run):
    if "runs_period" not in run.objects:
        specs = json.loads((run.cache_dir / "runs_period_specs.json").read_text())
        run.objects["runs_period"] = (specs, run.load_arrays("runs_period"))
    return run.objects["runs_period"]


def _stage_table3(run: _Run) -> dict:
    from ...loop._metrics import summarise
    from ..._plots import plot_tracking_grid

    c = run.config
    rows: dict[str, dict] = {}
    panels = []
    ws = _workspace_points(run)
    for label, period in c.table3_periods_s:
        specs = [dict(robot=r, w=paper_w(r), switch=None, traj=traj, n_targets=c.n_targets, trial=trial)
                 for traj in ("A", "B") for trial in range(c.trials) for r in ALPHAS + BETAS]
        arrays = _run_batch(run, specs, period, f"Table 3 at {period:g} s")
        run.save_arrays(f"runs_{label}", **arrays)
        for group, robots in (("alpha*", ALPHAS), ("beta*", BETAS)):
            for traj in ("A", "B"):
                idx = _select(specs, robot=robots, traj=traj)
                rows.setdefault(f"{group}-{label}", {})[traj] = summarise(_errors(arrays, idx))
        tg, tr = _trials(arrays, specs, robot="alpha1", traj="A")
        panels.append({"title": f"alpha1, hybrid, A, {label} ({period:g} s)", "targets": tg, "trials": tr})
    specs, arrays = _period_arrays(run)
    for n_t in c.table3_targets:
        for group, robots in (("alpha*", ALPHAS), ("beta*", BETAS)):
            for traj in ("A", "B"):
                idx = _select(specs, robot=robots, traj=traj, n_targets=n_t, group="table3")
                rows.setdefault(f"{group}-{n_t} steps", {})[traj] = summarise(_errors(arrays, idx))
        tg, tr = _trials(arrays, specs, robot="alpha1", traj="A", n_targets=n_t, group="table3")
        panels.append({"title": f"alpha1, hybrid, A, {n_t} targets", "targets": tg, "trials": tr})
    plot_tracking_grid(run.fig_dir / "table3.png", panels, ws, ncols=4,
                       suptitle="Table 3: hybrid on alpha1, trajectory A (Fig. 9 style)")
    return {"table": {k: {t: _ms(v) for t, v in d.items()} for k, d in rows.items()}, "details": rows}


def _stage_table4(run: _Run) -> dict:
    from ..._plots import plot_switch

    specs, arrays = _period_arrays(run)
    rows = {}
    runs = {}
    for sw in SWITCH_STEPS:
        rows[str(sw)] = _group_stats(arrays, specs, robot="alpha1", traj="B", group="table4", switch=sw)
        tg, runs[sw] = _trials(arrays, specs, robot="alpha1", traj="B", group="table4", switch=sw)
    hybrid = _group_stats(arrays, specs, robot="alpha1", traj="B", group="table2", w=0.1)
    # Error before / after the switch, to show what the kinematics controller alone does.
    from ...loop._metrics import summarise

    split = {}
    for sw in SWITCH_STEPS:
        idx = _select(specs, robot="alpha1", traj="B", group="table4", switch=sw)
        n_t = int(arrays["n_targets"][idx[0]])
        e = np.stack([_errors(arrays, np.asarray([i])) for i in idx])
        split[str(sw)] = {"before": summarise(e[:, :sw])["mean"], "after": summarise(e[:, sw:n_t])["mean"]}
    plot_switch(run.fig_dir / "table4.png", tg, runs, _workspace_points(run))
    return {"table": {k: _ms(v) for k, v in rows.items()}, "details": rows, "hybrid_alpha1_B": hybrid,
            "before_after_switch_mean_pct": split, "action_jitter": _action_jitter(arrays, specs)}


def _action_jitter(arrays: dict, specs: list[dict]) -> dict:
    """Per switch step, the mean |a_t - a_(t-1)| after the switch of the kinematics-only runs and of the
    hybrid on the same ticks (alpha1, B): a controller that oscillates changes its action much more."""
    i_h = _select(specs, robot="alpha1", traj="B", group="table2", w=0.1)
    out = {}
    for sw in SWITCH_STEPS:
        i_k = _select(specs, robot="alpha1", traj="B", group="table4", switch=sw)
        n_t = int(arrays["n_targets"][i_k[0]])
        jitter = lambda idx: float(np.abs(np.diff(arrays["actions"][idx, sw:n_t], axis=1)).mean())  # noqa: E731
        out[str(sw)] = {"kinematics": jitter(i_k), "hybrid": jitter(i_h)}
    return out

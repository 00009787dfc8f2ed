"""Part 1: the fixed-w grid, the hindsight oracle and the adaptive hybrid on the population; w_t traces;
the alpha0-only choice of the hyper-parameters."""

from __future__ import annotations

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np

from ...controllers._hybrid import HybridParams
from ...loop._metrics import tracking_errors_pct
from ._config import AdaptConfig, _keys, _run_blend, _run_grid, _Setup, _setup, _stats


def _evaluate(s: _Setup, config: AdaptConfig, lstm_params, hyper: dict, progress) -> dict:
    """Fixed grid, adaptive (and the LSTM alone when ``w = 0`` is not on the grid) on every robot of the
    population, one batch of one compiled closed loop. Returns raw arrays."""
    R = len(s.names)
    keys = _keys(config.seed, R, len(config.trajectories), config.trials)
    ws = [float(w) for w in config.weights]
    extra = [] if 0.0 in ws else [0.0]
    w0 = ws + [float(hyper["w0"])] + extra
    adapt = [False] * len(ws) + [True] + [False] * len(extra)
    res = _run_blend(s, w0, adapt, hyper, lstm_params, np.arange(R), keys, progress("closed loops"))
    nw = len(ws)
    return {"grid": res[:nw], "adaptive": res[nw], "lstm": res[nw + 1] if extra else None, "keys": keys}


def finite_robots(ev: dict) -> np.ndarray:
    """``(R,)`` True where every run of the robot (each fixed w, the adaptive hybrid, the LSTM alone) stayed
    finite; a robot that diverges under any controller is counted, not averaged (its mean would be NaN)."""
    ok = np.all(np.isfinite(ev["grid"]), axis=(0, 2, 3, 4)) & np.all(np.isfinite(ev["adaptive"]), axis=(1, 2, 3))
    if ev["lstm"] is not None:
        ok &= np.all(np.isfinite(ev["lstm"]), axis=(1, 2, 3))
    return ok


def _summary(s: _Setup, config: AdaptConfig, ev: dict, robot_mask: np.ndarray) -> dict:
    ws = list(config.weights)
    finite = finite_robots(ev)
    n_bad = int(np.sum(robot_mask & ~finite))
    if np.any(robot_mask & finite):  # the means over the robots that ran finite under every controller
        robot_mask = robot_mask & finite
    grid, ad = ev["grid"][:, robot_mask], ev["adaptive"][robot_mask]
    lstm = grid[ws.index(0.0)] if ev["lstm"] is None else ev["lstm"][robot_mask]
    pop_means = grid[..., 0].mean(axis=(1, 2, 3))
    best = int(np.argmin(pop_means))
    per_rt = grid[..., 0].mean(axis=3)  # (NW, R, NT): mean over trials
    oracle_idx = np.argmin(per_rt, axis=0)  # (R, NT)
    oracle = np.take_along_axis(per_rt, oracle_idx[None], 0)[0]
    counts = np.bincount(oracle_idx.ravel(), minlength=len(ws))
    ad_rt = ad[..., 0].mean(axis=2)  # (R, NT)
    i01 = int(np.argmin(np.abs(np.asarray(ws) - 0.1)))
    return {
        "adaptive": _stats(ad),
        "lstm": _stats(lstm),
        "w0.1": {"w": ws[i01], **_stats(grid[i01])},
        "best_fixed": {"w": ws[best], **_stats(grid[best])},
        "oracle": {"mean": float(oracle.mean()),
                   "best_w_counts": {f"{ws[i]:g}": int(counts[i]) for i in np.nonzero(counts)[0]},
                   "runs": int(oracle_idx.size),
                   "adaptive_beats_oracle_runs": int(np.sum(ad_rt < oracle)),
                   "adaptive_beats_w1_runs": int(np.sum(ad_rt < per_rt[int(np.argmax(ws))])) if 1.0 in ws else None},
        "grid_means": {f"{w:g}": float(m) for w, m in zip(ws, pop_means)},
        "robots": int(np.sum(robot_mask)),
        "robots_nonfinite": n_bad,
    }


def _per_robot(s: _Setup, config: AdaptConfig, ev: dict) -> dict:
    out = {}
    for i, name in enumerate(s.names):
        if s.groups[i] == "variant":
            continue
        mask = np.zeros(len(s.names), bool)
        mask[i] = True
        summ = _summary(s, config, ev, mask)
        out[name] = {"lstm": summ["lstm"], "w0.1": summ["w0.1"], "adaptive": summ["adaptive"],
                     "best_fixed": summ["best_fixed"]}
    return out


def _goals(pop: dict, per_robot: dict) -> dict:
    g = {"adaptive_le_oracle": pop["adaptive"]["mean"] <= pop["oracle"]["mean"],
         "adaptive_lt_w0.1_every_named": all(r["adaptive"]["mean"] < r["w0.1"]["mean"] for r in per_robot.values())}
    if "alpha0" in per_robot:
        a = per_robot["alpha0"]
        g["alpha0_within_5pct_of_best_fixed"] = a["adaptive"]["mean"] <= 1.05 * a["best_fixed"]["mean"]
        g["alpha0_ratio_to_best_fixed"] = a["adaptive"]["mean"] / a["best_fixed"]["mean"]
    g["adaptive_over_oracle"] = pop["adaptive"]["mean"] / pop["oracle"]["mean"]
    return g


def w_trace(s: _Setup, hyper: dict, robot, targets, key) -> dict:
    """``w_t`` and the step error (%) of one adaptive run (lists of length T)."""
    ctrl, params = s.adaptive, s.adaptive_params(hyper)

    @jax.jit
    def run(robot, targets, key):
        ps = s.plant.init(robot)
        p0 = s.plant.position(robot, ps)
        cs = ctrl.init(params, p0)

        def body(carry, xs):
            ps, cs, obs = carry
            tgt, k = xs
            cs, a = ctrl.step(params, cs, obs, tgt)
            ps, obs = s.plant.step(robot, ps, a, k)
            return (ps, cs, obs.astype(p0.dtype)), (obs, cs.w)

        _, (obs, w) = jax.lax.scan(body, (ps, cs, p0), (targets, jax.random.split(key, targets.shape[0])))
        return tracking_errors_pct(obs, targets, s.entry.workspace), w

    err, w = run(robot, jnp.asarray(targets), key)
    return {"w": np.asarray(w).round(4).tolist(), "error_pct": np.asarray(err).round(3).tolist()}


#: The grid the frozen hyper-parameters (``DEFAULT_ADAPTIVE``) were chosen from, on alpha0 only.
TUNE_FORGETTING = (0.5, 0.7, 0.8, 0.9, 0.95)
TUNE_GAMMA = (1.0, 2.0, 4.0, 8.0)
TUNE_W0 = (0.1, 0.3, 0.5)
TUNE_SEED = 123  # plant noise apart from the evaluation's (seed 0)


def tune_hyper(config: AdaptConfig, lstm_cfg, lstm_params, *, forgetting=TUNE_FORGETTING, gamma=TUNE_GAMMA,
               w0=TUNE_W0, seed: int = TUNE_SEED) -> dict:
    """Mean error (%) of the adaptive hybrid on alpha0 only (``config.plant``, its trajectories, one trial)
    for every (w0, forgetting, gamma) of the grid (one vmapped batch over the hyper-parameters), beside the
    fixed ``w`` grid on the same runs; ``eps`` as ``config.hyper``. The choice is the grid minimum."""
    from ...controllers._adaptive import AdaptiveParams

    c = dataclasses.replace(config, robots=("alpha0",), variants=0, trials=1)
    s = _setup(c, lstm_cfg, lstm_params)
    keys = _keys(seed, 1, len(c.trajectories), 1)
    W, L, G = (x.ravel().astype(np.float32) for x in np.meshgrid(w0, forgetting, gamma, indexing="ij"))
    hyper = {k: v for k, v in dict(config.hyper).items() if k not in ("w0", "forgetting", "gamma")}
    ap = s.adaptive_params(hyper, w0=W, forgetting=L, gamma=G)
    res = _run_grid(s, s.adaptive, ap, AdaptiveParams(None, None, 0, 0, 0, None, None), [0], len(L), keys,
                    config.chunk, None)
    ws = np.asarray(config.weights, np.float32)
    fx = _run_grid(s, s.hybrid, s.hybrid_params(ws), HybridParams(None, None, 0, None), [0], len(ws), keys,
                   config.chunk, None)
    table = [{"w0": float(w), "forgetting": float(l), "gamma": float(g), "mean": _stats(res[i])["mean"]}
             for i, (w, l, g) in enumerate(zip(W, L, G))]
    best = min(table, key=lambda r: r["mean"])
    return {"robot": "alpha0", "seed": seed, "adaptive": table, "choice": best,
            "fixed": {f"{w:g}": _stats(fx[i])["mean"] for i, w in enumerate(ws)}}



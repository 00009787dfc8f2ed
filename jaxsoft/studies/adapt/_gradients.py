"""Part 2: jax.grad of the tracking error w.r.t. w (scalar and per-tick schedule), its finite-difference
check, and projected gradient descent on w."""

from __future__ import annotations

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np

from ...controllers._hybrid import HybridController, HybridParams
from ...loop._closed_loop import closed_loop
from ...loop._metrics import tracking_errors_pct
from ._config import AdaptConfig, _Setup


@dataclasses.dataclass(frozen=True)
class ScheduledHybridController(HybridController):
    """The hybrid with a per-tick weight: ``params.w`` has shape ``(T,)``, tick ``t`` uses ``w[min(t, T-1)]``."""

    def weight(self, params: HybridParams, t):
        w = jnp.asarray(params.w)
        return w[jnp.minimum(t, w.shape[0] - 1)]



def _robot_loss_fn(s: _Setup, controller, make_params):
    """``loss(theta, robot, targets (NT,T,obs), keys (NT,NR,2))``: mean step error (%) over the runs."""

    def one(theta, robot, targets, key):
        r = closed_loop(s.plant, controller, robot, make_params(theta), targets, key)
        return jnp.mean(tracking_errors_pct(r.positions, targets, s.entry.workspace))

    over_trials = jax.vmap(one, in_axes=(None, None, None, 0))
    over_traj = jax.vmap(over_trials, in_axes=(None, None, 0, 0))
    return lambda theta, robot, targets, keys: jnp.mean(over_traj(theta, robot, targets, keys))


#: Robots (each with its own ``w`` schedule) per compiled call of the gradient part; every call is padded to
#: this many, so the check and every descent step share one compiled reverse-mode closed loop.
GRAD_CHUNK = 4


def _pairs_fn(s: _Setup, chunk: int):
    """``evaluate(W (N, T), robot_idx (N,), keys (N, NT, NR, 2)) -> (values (N,), grads (N, T))``: the mean
    step error (%) of robot ``robot_idx[n]`` on every trajectory and trial under the per-tick schedule
    ``W[n]``, and its gradient w.r.t. the schedule; ``chunk`` pairs per call of one compiled function (the
    last call padded). A scalar ``w`` is the constant schedule; its derivative is the sum of the schedule's."""
    sched = ScheduledHybridController(s.hybrid.offline, s.hybrid.online)
    loss = _robot_loss_fn(s, sched, lambda w: s.hybrid_params(w))
    targets = jnp.asarray(s.targets)
    vg = jax.jit(jax.vmap(jax.value_and_grad(loss), in_axes=(0, 0, None, 0)))

    def evaluate(W, robot_idx, keys):
        W, robot_idx, keys = np.asarray(W, np.float32), np.asarray(robot_idx), np.asarray(keys)
        n = len(robot_idx)
        vals, grads = [], []
        for start in range(0, n, chunk):
            sl = np.minimum(np.arange(start, start + chunk), n - 1)
            ridx = robot_idx[sl]
            robots = jax.tree_util.tree_map(lambda x, ridx=ridx: jnp.asarray(x[ridx]), s.robots)
            v, g = vg(jnp.asarray(W[sl]), robots, targets, jnp.asarray(keys[sl]))
            m = min(chunk, n - start)
            vals.append(np.asarray(v, np.float64)[:m])
            grads.append(np.asarray(g, np.float64)[:m])
        return np.concatenate(vals), np.concatenate(grads)

    return evaluate


def _gradients(s: _Setup, config: AdaptConfig, ev: dict, progress) -> dict:
    import optax

    ws = np.asarray(config.weights)
    keys = ev["keys"]
    T = s.targets.shape[1]
    named = [i for i, g in enumerate(s.groups) if g != "variant"]
    variants = [i for i, g in enumerate(s.groups) if g == "variant"][: config.grad_variants]
    evaluate = _pairs_fn(s, max(1, min(GRAD_CHUNK, len(named) + len(variants))))
    bar = progress("gradients")
    const = lambda w: np.full((T,), w, np.float32)

    # (a) finite-difference checks on the first named robot (or variant): scalar w (the constant schedule)
    # and a random direction of the per-tick schedule
    i0 = (named or variants)[0]
    w_chk, h = 0.5, config.grad_fd_h
    direction = np.asarray(jax.random.normal(jax.random.PRNGKey(config.seed + 1), (T,)), np.float32)
    direction = direction / np.linalg.norm(direction)
    W = np.stack([const(w_chk), const(w_chk + h), const(w_chk - h),
                  const(w_chk) + h * direction, const(w_chk) - h * direction])
    vals, grads = evaluate(W, [i0] * 5, keys[[i0] * 5])
    g, gs = float(grads[0].sum()), grads[0]
    bar(1)
    check = {
        "robot": s.names[i0], "w": w_chk, "h": h,
        "scalar": {"grad": g, "fd": float((vals[1] - vals[2]) / (2 * h)), "finite": bool(np.isfinite(g))},
        "schedule": {"directional_grad": float(gs @ direction), "fd": float((vals[3] - vals[4]) / (2 * h)),
                     "finite": bool(np.all(np.isfinite(gs))), "grad_sum": g},
    }

    # (b) projected Adam on a scalar w from the paper's 0.1: one descent per named robot and one for the
    # population (the mean over its variants), all steps of all descents in lockstep, one batch per step
    groups = [[i] for i in named] + ([variants] if variants else [])
    pair_group = np.concatenate([[k] * len(grp) for k, grp in enumerate(groups)]).astype(int)
    pair_robot = np.concatenate(groups).astype(int)
    opt = optax.adam(config.grad_lr)
    w = [jnp.float32(0.1) for _ in groups]
    states = [opt.init(x) for x in w]
    hist = [[] for _ in groups]
    for step in range(config.grad_steps + 1):
        W = np.stack([const(float(w[k])) for k in pair_group])
        vals, grads = evaluate(W, pair_robot, keys[pair_robot])
        for k in range(len(groups)):
            sel = pair_group == k
            val, gr = float(vals[sel].mean()), float(grads[sel].sum(axis=1).mean())
            hist[k].append((float(w[k]), val))
            if step < config.grad_steps:
                upd, states[k] = opt.update(jnp.float32(np.nan_to_num(gr)), states[k])
                w[k] = jnp.clip(w[k] + upd, 0.0, 1.0)
        bar(1)

    def summary(k):
        bw, bv = min(hist[k], key=lambda x: x[1])
        grid = ev["grid"][..., 0][:, np.asarray(groups[k])].mean(axis=(1, 2, 3))
        gi = int(np.argmin(grid))
        return {"gd": {"w": bw, "mean": bv, "final_w": hist[k][-1][0], "steps": config.grad_steps},
                "grid": {"w": float(ws[gi]), "mean": float(grid[gi])}}

    per_robot = {s.names[i]: summary(k) for k, i in enumerate(named)}
    population = summary(len(named)) if variants else None
    return {"check": check, "per_robot": per_robot,
            "population": population and {**population, "variants": len(variants)}}

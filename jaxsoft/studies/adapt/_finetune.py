"""Part 3: the LSTM fine-tuned on closed-loop tracking error through short rollouts of the population."""

from __future__ import annotations

import time

import jax
import jax.numpy as jnp
import numpy as np

from ...loop._closed_loop import closed_loop
from ...loop._metrics import tracking_errors_pct
from ._config import AdaptConfig, _run_blend, _Setup, _stats


def finetune_lstm(s: _Setup, config: AdaptConfig, key, progress=None):
    """Adam on the LSTM weights (the normalisation fixed) against the closed-loop tracking error of the LSTM
    alone, through ``finetune_ticks``-tick rollouts from rest of ``finetune_batch`` fresh variants along
    random reachable paths (the plant driven open loop by random smooth actions), one draw per step.

    Returns ``(params, losses)``."""
    import optax

    from ...plants._robots import sample_variants
    from ...plants._rollout import random_smooth_actions, rollout

    lstm = s.hybrid.offline
    T, B = config.finetune_ticks, config.finetune_batch

    def loss_one(variables, robot, k):
        k_act, k_path, k_run = jax.random.split(k, 3)
        acts = random_smooth_actions(k_act, T, s.entry.act_dim)
        path = jax.lax.stop_gradient(rollout(s.plant, robot, acts, k_path))
        params = s.lstm_params._replace(variables=variables)
        r = closed_loop(s.plant, lstm, robot, params, path, k_run)
        return jnp.mean(tracking_errors_pct(r.positions, path, s.entry.workspace))

    opt = optax.chain(optax.clip_by_global_norm(1.0), optax.adam(config.finetune_lr))

    @jax.jit
    def step(variables, opt_state, k):
        k_rob, k_runs = jax.random.split(k)
        robots = sample_variants(k_rob, B, spread=config.spread)
        f = lambda v: jnp.mean(jax.vmap(loss_one, in_axes=(None, 0, 0))(v, robots, jax.random.split(k_runs, B)))
        val, g = jax.value_and_grad(f)(variables)
        upd, opt_state = opt.update(g, opt_state, variables)
        return optax.apply_updates(variables, upd), opt_state, val

    variables = s.lstm_params.variables
    opt_state = opt.init(variables)
    losses = []
    for i in range(config.finetune_steps):
        variables, opt_state, val = step(variables, opt_state, jax.random.fold_in(key, i))
        losses.append(float(val))
        if progress is not None:
            progress(1)
    return s.lstm_params._replace(variables=variables), losses


def _finetune(s: _Setup, config: AdaptConfig, ev: dict, hyper: dict, progress) -> dict:
    key = jax.random.fold_in(jax.random.PRNGKey(config.seed), 0x7A1)  # a stream apart from the evaluation
    t0 = time.time()
    params, losses = finetune_lstm(s, config, key, progress("fine-tune"))
    wall = time.time() - t0
    named = [i for i, g in enumerate(s.groups) if g != "variant"]
    held = [i for i, g in enumerate(s.groups) if g == "variant"][: config.finetune_eval_variants]
    idx = np.asarray(named + held)
    keys = ev["keys"][idx]
    lstm_after, ad_after = _run_blend(s, [0.0, float(hyper["w0"])], [False, True], hyper, params, idx, keys,
                                      progress("after fine-tuning"))
    ws = list(config.weights)
    lstm_before = ev["grid"][ws.index(0.0)] if ev["lstm"] is None else ev["lstm"]
    groups = np.asarray(s.groups)[idx]
    out = {"steps": config.finetune_steps, "batch": config.finetune_batch, "ticks": config.finetune_ticks,
           "lr": config.finetune_lr, "loss_first": losses[0], "loss_last": losses[-1],
           "loss_first5_mean": float(np.mean(losses[:5])), "loss_last5_mean": float(np.mean(losses[-5:])),
           "wall_s": round(wall, 1)}
    for label, gname in (("held_out_variants", "variant"), ("alpha*", "alpha"), ("beta*", "beta")):
        m = groups == gname
        if not m.any():
            continue
        out[label] = {
            "n_robots": int(m.sum()),
            "lstm": {"before": _stats(lstm_before[idx][m]), "after": _stats(lstm_after[m])},
            "adaptive": {"before": _stats(ev["adaptive"][idx][m]), "after": _stats(ad_after[m])},
        }
    return out



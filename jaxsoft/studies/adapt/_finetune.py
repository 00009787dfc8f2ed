"""Part 3: the LSTM fine-tuned on closed-loop tracking error through short rollouts of the population."""

from __future__ import annotations

import time

import jax
import jax.numpy as jnp
import numpy as np

from ...loop._closed_loop import closed_loop
from ...loop._metrics import tracking_errors_pct
from ._config import AdaptConfig, _run_blend, _Setup, _stats


def finetune_through_population(plant, lstm, lstm_params, sample_robots, workspace: float, act_dim: int, *,
                                steps: int, ticks: int, lr: float, key, progress=None):
    """Adam on an LSTM's weights (its normalisation fixed) against the closed-loop tracking error of the LSTM
    alone, through ``ticks``-tick rollouts from rest of the robots ``sample_robots(key)`` draws (a population
    pytree with a leading axis, fresh every step), each along a random reachable path (the plant driven open
    loop by random smooth actions). Gradients are clipped to a global norm of 1.

    Args:
        plant: the static plant.
        lstm: the static LSTM controller (``LSTMController``).
        lstm_params: its ``LSTMParams`` (the starting weights).
        sample_robots: ``key -> robots (B, ...)``, traceable (it runs inside the compiled step).
        workspace: the plant's working-space size (the error's unit).
        act_dim: actions per step.
        steps: Adam steps. ticks: rollout length. lr: Adam's learning rate.
        key: PRNG key of the draws (step ``i`` uses ``fold_in(key, i)``).
        progress: called as ``progress(1)`` after every step.

    Returns:
        ``(params, losses)``: the fine-tuned ``LSTMParams`` and the loss of every step.
    """
    import optax

    from ...plants._rollout import random_smooth_actions, rollout

    def loss_one(variables, robot, k):
        k_act, k_path, k_run = jax.random.split(k, 3)
        acts = random_smooth_actions(k_act, ticks, act_dim)
        path = jax.lax.stop_gradient(rollout(plant, robot, acts, k_path))
        params = lstm_params._replace(variables=variables)
        r = closed_loop(plant, lstm, robot, params, path, k_run)
        return jnp.mean(tracking_errors_pct(r.positions, path, workspace))

    opt = optax.chain(optax.clip_by_global_norm(1.0), optax.adam(lr))

    @jax.jit
    def step(variables, opt_state, k):
        k_rob, k_runs = jax.random.split(k)
        robots = sample_robots(k_rob)
        B = jax.tree_util.tree_leaves(robots)[0].shape[0]
        f = lambda v: jnp.mean(jax.vmap(loss_one, in_axes=(None, 0, 0))(v, robots, jax.random.split(k_runs, B)))
        val, g = jax.value_and_grad(f)(variables)
        upd, opt_state = opt.update(g, opt_state, variables)
        return optax.apply_updates(variables, upd), opt_state, val

    variables = lstm_params.variables
    opt_state = opt.init(variables)
    losses = []
    for i in range(steps):
        variables, opt_state, val = step(variables, opt_state, jax.random.fold_in(key, i))
        losses.append(float(val))
        if progress is not None:
            progress(1)
    return lstm_params._replace(variables=variables), losses


def finetune_lstm(s: _Setup, config: AdaptConfig, key, progress=None):
    """:func:`finetune_through_population` with ``adapt``'s settings: ``finetune_batch`` fresh variants of the
    mold (``sample_variants``, ``config.spread``) per step, ``finetune_ticks``-tick rollouts, ``finetune_steps``
    Adam steps at ``finetune_lr``.

    Returns ``(params, losses)``."""
    from ...plants._robots import sample_variants

    B = config.finetune_batch
    return finetune_through_population(
        s.plant, s.hybrid.offline, s.lstm_params, lambda k: sample_variants(k, B, spread=config.spread),
        s.entry.workspace, s.entry.act_dim, steps=config.finetune_steps, ticks=config.finetune_ticks,
        lr=config.finetune_lr, key=key, progress=progress)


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



"""The interchange study's protocol: data, networks and closed loops for every robot of a population,
written chunk by chunk so that a run resumes where it stopped (see :mod:`jaxsoft.studies.interchange`)."""

from __future__ import annotations

import dataclasses
import json
import os
import sys
import time
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np

from ..._io import atomic_write_text
from .._folder import check_folder_config, write_folder_config
from ._config import FINETUNED, InterchangeConfig, pooled_names, shared_names, specific_names

__all__ = ["run_interchange", "setup", "collect_robots", "parameter_distance"]

#: Streams of the study's random draws (folded into the seed): data, pooled data, plant noise, fine-tuning.
_DATA, _POOL_DATA, _NOISE, _FINETUNE = 1, 2, 3, 5


@dataclasses.dataclass
class Setup:
    """What every stage of a run shares."""

    config: InterchangeConfig
    entry: Any
    plant: Any
    source_name: str
    source: Any  # robot params, no leading axis
    robots: Any  # (N, ...) the evaluated population
    names: tuple
    pool: Any  # (max M, ...) the pooled data's robots
    distance: np.ndarray  # (N,)
    targets: np.ndarray  # (NT, T, obs)
    lstm_cfg: Any
    gru_cfg: Any
    kin: tuple  # (controller, params)
    arx: tuple  # (controller, params)


def parameter_distance(robots, source) -> np.ndarray:
    """Each robot's distance from ``source``: the root mean square, over every parameter coordinate that
    varies in the population, of the deviation from the source in units of that coordinate's standard
    deviation over the population (0 for the source itself)."""
    dev = []
    for r, s in zip(jax.tree_util.tree_leaves(robots), jax.tree_util.tree_leaves(source)):
        r = np.asarray(r, np.float64).reshape(np.shape(r)[0], -1)
        s = np.asarray(s, np.float64).reshape(1, -1)
        sd = r.std(axis=0)
        keep = sd > 1e-12 * np.maximum(1.0, np.abs(s[0]))
        if keep.any():
            dev.append((r[:, keep] - s[:, keep]) / sd[keep])
    if not dev:
        return np.zeros(jax.tree_util.tree_leaves(robots)[0].shape[0])
    d = np.concatenate(dev, axis=1)
    return np.sqrt(np.mean(d**2, axis=1))


def setup(config: InterchangeConfig) -> Setup:
    """The plant, the population (the source robot first, then ``variants`` robots of its mold), the
    pooled data's robots, the targets and the networks' configurations."""
    from ...controllers._lstm import LSTMConfig
    from ...controllers._registry import BuildSpec, build_controller
    from ...plants._registry import PopulationSpec, plant_entry

    c = config
    entry = plant_entry(c.plant)
    is_file = c.plant.lower().endswith(".json")
    spec = PopulationSpec(robots=() if is_file else ("alpha0",), variants=c.variants, variant_seed=c.variant_seed,
                          spread=c.spread)
    entry.check_config(spec)
    pop = entry.population(spec)
    pool = entry.population(dataclasses.replace(spec, variants=max(c.pooled), variant_seed=c.variant_seed + 1))
    params = jax.tree_util.tree_map(np.asarray, pop.params)
    source = jax.tree_util.tree_map(lambda x: x[0], params)
    robots = jax.tree_util.tree_map(lambda x: x[1:], params)
    lstm_cfg = LSTMConfig.from_label(c.lstm, obs_dim=entry.obs_dim, act_dim=entry.act_dim)
    gru_cfg = dataclasses.replace(lstm_cfg, cell="gru")
    bspec = BuildSpec(pos_scale=entry.position_scale, obs_dim=entry.obs_dim, act_dim=entry.act_dim)
    return Setup(
        config=c, entry=entry, plant=entry.make(entry.default_period_s), source_name=pop.names[0], source=source,
        robots=robots, names=tuple(pop.names[1:]),
        pool=jax.tree_util.tree_map(lambda x: np.asarray(x)[1:], pool.params),
        distance=parameter_distance(robots, source),
        targets=entry.target_array(c.trajectories, c.n_targets),
        lstm_cfg=lstm_cfg, gru_cfg=gru_cfg,
        kin=build_controller("kinematics", bspec), arx=build_controller("arx", bspec),
    )


def collect_robots(plant, robots, ids, seed: int, stream: int, n_samples: int, max_delta: float):
    """Random-actuation datasets of ``robots`` (leading axis), one compiled vmapped rollout; robot ``ids[i]``'s
    data depend on the seed, the stream and that id alone (not on which chunk it is collected in).

    Returns:
        ``(actions (R, T, act), positions (R, T + 1, obs))`` numpy arrays (the dataset convention).
    """
    from ...learn._collect import _run
    from ...plants._rollout import random_smooth_actions

    base = jax.random.fold_in(jax.random.PRNGKey(seed), stream)
    keys = [jax.random.split(jax.random.fold_in(base, int(i))) for i in ids]
    actions = jnp.stack([random_smooth_actions(k[0], int(n_samples), plant.act_dim, float(max_delta)) for k in keys])
    run = jax.jit(jax.vmap(_run, in_axes=(None, 0, 0, 0)), static_argnums=0)
    positions = run(plant, robots, actions, jnp.stack([k[1] for k in keys]))
    return np.asarray(actions), np.asarray(positions)


def _train(cfg, segments, config: InterchangeConfig, seeds, desc, log=None):
    from ...learn._split import TrainConfig
    from ...learn._train_population import train_population

    tc = TrainConfig(max_epochs=config.max_epochs, patience=config.patience, seed=int(seeds[0]))
    tty = sys.stderr.isatty()
    return train_population(cfg, segments, tc, seeds=seeds, progress=tty, desc=desc, log=None if tty else log)


def _shared_networks(s: Setup, out: str, log) -> dict:
    """The source robot's LSTM (and GRU) and the pooled LSTMs, trained together; resumed from
    ``networks/shared_*.msgpack`` when present."""
    from ...learn._checkpoint import load_population_checkpoint, save_population_checkpoint

    c = s.config
    files = {"lstm": os.path.join(out, "networks", "shared_lstm.msgpack"),
             "gru": os.path.join(out, "networks", "shared_gru.msgpack")}
    got = {}
    for kind, path in files.items():
        if kind == "gru" and not c.gru:
            continue
        if os.path.exists(path):
            _, params, index, extra = load_population_checkpoint(path)
            got[kind] = {"params": params, "index": index, "summary": extra.get("summary", {})}
            log(f"interchange: {kind} shared networks resumed from {path}")
            continue
        t0 = time.perf_counter()
        a_src, p_src = collect_robots(s.plant, jax.tree_util.tree_map(lambda x: x[None], s.source), [0], c.seed,
                                      _DATA, c.samples, c.max_delta)
        segments = [[(p_src[0], a_src[0])]]
        index = [{"name": "source", "robot": s.source_name, "M": 1}]
        if kind == "lstm":
            for m in c.pooled:
                pool_m = jax.tree_util.tree_map(lambda x: x[:m], s.pool)
                a, p = collect_robots(s.plant, pool_m, range(m), c.seed, _POOL_DATA, c.samples // m, c.max_delta)
                segments.append([(p[i], a[i]) for i in range(m)])
                index.append({"name": pooled_names(m)[0], "M": m, "samples_per_robot": c.samples // m})
        cfg = s.lstm_cfg if kind == "lstm" else s.gru_cfg
        # one training per network: a group is cut to its smallest model's windows, and the source's network
        # must see exactly the data a robot's own network sees (the pooled ones differ in their window count)
        results = []
        for i, segs in enumerate(segments):
            seed = c.seed * 100003 + 17 * i + (0 if kind == "lstm" else 7)
            results.append(_train(cfg, [segs], c, [seed], f"shared {cfg.label}: {index[i]['name']}", log))
        summary = [r.summary() for r in results]
        for e, r in zip(index, results):
            e.update(test_error_pct=float(r.test_error_pct[0]), best_epoch=int(r.best_epoch[0]),
                     epochs_run=int(r.epochs_run[0]), train_windows=int(r.split_sizes[0]))
        params = _stack(*[r.params for r in results])
        if kind == "lstm" and c.finetune_steps:
            tuned, entry = _finetuned(s, jax.tree_util.tree_map(lambda x: x[:1], results[0].params))
            params = _stack(params, tuned)
            index.append(entry)
        save_population_checkpoint(path, cfg, params, index, extra={"summary": summary})
        log(f"interchange: {kind} shared networks ({len(index)}) trained in {time.perf_counter() - t0:.0f} s; "
            + ", ".join(f"{e['name']} {e['test_error_pct']:.2f} %" for e in index if "test_error_pct" in e))
        got[kind] = {"params": params, "index": index, "summary": summary}
    return got


def _finetuned(s: Setup, source_params) -> tuple[Any, dict]:
    """The source's LSTM (``source_params``: a model axis of 1) fine-tuned on closed-loop tracking error
    through the pooled robots (``finetune_batch`` of them drawn per step; never an evaluated robot), with
    ``jaxsoft adapt``'s fine-tune; returns the weights (model axis of 1) and the index entry."""
    from ...controllers._lstm import LSTMController
    from ...learn._train_population import population_member
    from ..adapt._finetune import finetune_through_population

    c = s.config
    pool = jax.tree_util.tree_map(jnp.asarray, s.pool)
    n_pool = jax.tree_util.tree_leaves(pool)[0].shape[0]
    B = c.finetune_batch

    def sample(k):
        idx = jax.random.randint(k, (B,), 0, n_pool)
        return jax.tree_util.tree_map(lambda x: x[idx], pool)

    t0 = time.perf_counter()
    key = jax.random.fold_in(jax.random.PRNGKey(c.seed), _FINETUNE)
    tuned, losses = finetune_through_population(
        s.plant, LSTMController(s.lstm_cfg), population_member(source_params, 0), sample, s.entry.workspace,
        s.entry.act_dim, steps=c.finetune_steps, ticks=c.finetune_ticks, lr=c.finetune_lr, key=key)
    entry = {"name": "fine-tuned", "robot": s.source_name, "M": None, "finetune_steps": c.finetune_steps,
             "pool": int(n_pool), "loss_first": float(losses[0]), "loss_last": float(losses[-1]),
             "loss_first5_mean": float(np.mean(losses[:5])), "loss_last5_mean": float(np.mean(losses[-5:])),
             "wall_s": round(time.perf_counter() - t0, 1)}
    return jax.tree_util.tree_map(lambda x: np.asarray(x)[None], tuned), entry


def _stack(*trees):
    return jax.tree_util.tree_map(lambda *xs: np.concatenate([np.asarray(x) for x in xs]), *trees)


def _runs(s: Setup, plant_ids: np.ndarray, n_local: int, specs: list[tuple]) -> dict:
    """The closed-loop runs of a chunk: every (local robot, controller spec, trajectory, trial)."""
    c = s.config
    NT, NR = s.targets.shape[0], c.trials
    rows = [(r, k, j, t) for r in range(n_local) for k in range(len(specs)) for j in range(NT) for t in range(NR)]
    r, k, j, t = (np.asarray(x) for x in zip(*rows))
    return {"robot": r, "spec": k, "traj": j, "trial": t, "plant_id": plant_ids[r]}


def _closed_loops(s: Setup, controller, robots_local, bank, specs: list[tuple], plant_ids, kind: str,
                  theta0=None) -> np.ndarray:
    """Mean step error (%) of every run, shape ``(R_local, len(specs), NT, trials)``.

    ``specs[k] = (bank_index_or_None_for_own, w0, adapt)``: ``None`` takes robot ``r``'s own network,
    ``bank[n_shared + r]``. ``kind`` ``"blend"``: the adaptive controller over the bank; ``"plain"``: a
    controller with shared parameters (``bank``), one spec; ``"arx_own"``: the ARX controller with shared
    parameters ``bank`` and robot ``r``'s own starting coefficients ``theta0[r]``, one spec."""
    from ...controllers._adaptive import DEFAULT_ADAPTIVE, AdaptiveParams
    from ...loop._engine import run_grid, run_keys
    from ...loop._metrics import tracking_errors_pct

    c = s.config
    R = len(plant_ids)
    runs = _runs(s, np.asarray(plant_ids), R, specs)
    n = len(runs["robot"])
    keys = run_keys(jax.random.fold_in(jax.random.PRNGKey(c.seed), _NOISE), runs["plant_id"], runs["trial"],
                    runs["traj"])
    errs = np.zeros(n)
    if kind == "blend":
        # the bank goes to the device once; each block of runs takes its networks from it there, instead of a
        # host-side copy per run sent with every block
        bank = jax.tree_util.tree_map(jnp.asarray, bank)
    for lo in range(0, n, c.run_chunk):
        sl = slice(lo, min(n, lo + c.run_chunk))
        robots = jax.tree_util.tree_map(lambda x: np.asarray(x)[runs["robot"][sl]], robots_local)
        targets = s.targets[runs["traj"][sl]]
        if kind == "plain":
            params, axes = bank, None
        elif kind == "arx_own":
            params = bank._replace(theta0=np.asarray(theta0)[runs["robot"][sl]])
            axes = type(bank)(*([None] * (len(bank) - 1)), 0)
        else:
            n_shared = jax.tree_util.tree_leaves(bank)[0].shape[0] - R
            spec = [specs[k] for k in runs["spec"][sl]]
            idx = np.asarray([n_shared + r if b is None else b for (b, _, _), r in zip(spec, runs["robot"][sl])])
            offline = jax.tree_util.tree_map(lambda x: jnp.take(x, jnp.asarray(idx), axis=0), bank)
            h = DEFAULT_ADAPTIVE
            params = AdaptiveParams(offline, s.kin[1], np.asarray([w for _, w, _ in spec], np.float32),
                                    np.float32(h["forgetting"]), np.float32(h["gamma"]), np.float32(h["eps"]),
                                    np.asarray([a for _, _, a in spec], bool))
            axes = AdaptiveParams(0, None, 0, None, None, None, 0)
        res = run_grid(s.plant, controller, robots, params, targets, keys[sl], ctrl_axes=axes, chunk=c.run_chunk,
                       pad=True)
        errs[sl] = tracking_errors_pct(res.positions, targets, s.entry.workspace, xp=np).mean(-1)
    return errs.reshape(R, len(specs), s.targets.shape[0], c.trials)


def _specs(s: Setup, shared: dict) -> tuple[list, list, list, list]:
    """``(names, specs)`` of the LSTM-bank blends and of the GRU-bank blends."""
    from ...controllers._adaptive import DEFAULT_ADAPTIVE

    w_ad = float(DEFAULT_ADAPTIVE["w0"])
    names = ["hybrid w=0.1 (source LSTM)", "adaptive hybrid (source LSTM)", "LSTM (source)", "K alone"]
    specs = [(0, 0.1, False), (0, w_ad, True), (0, 0.0, False), (0, 1.0, False)]
    for i, e in enumerate(shared["lstm"]["index"]):
        if e["name"] == "fine-tuned":
            names += list(FINETUNED)
            specs += [(i, 0.0, False), (i, w_ad, True)]
        elif e["name"] != "source":
            lstm, adaptive = pooled_names(int(e["M"]))
            names += [lstm, adaptive]
            specs += [(i, 0.0, False), (i, w_ad, True)]
    names += ["own LSTM", "own hybrid w=0.1", "own adaptive hybrid"]
    specs += [(None, 0.0, False), (None, 0.1, False), (None, w_ad, True)]
    gnames, gspecs = [], []
    if "gru" in shared:
        gnames, gspecs = ["GRU + K w=0.1 (source GRU)", "own GRU + K w=0.1"], [(0, 0.1, False), (None, 0.1, False)]
    return names, specs, gnames, gspecs


def _chunk(s: Setup, out: str, k: int, shared: dict, log) -> dict:
    """Robots ``k * robot_chunk ...`` of the population: their data, own networks and every closed loop."""
    from ...controllers._adaptive import AdaptiveHybridController
    from ...controllers._lstm import LSTMController
    from ...learn._checkpoint import save_population_checkpoint
    from ...learn._train_population import stack_segments

    c = s.config
    lo, hi = k * c.robot_chunk, min(c.variants, (k + 1) * c.robot_chunk)
    ids = np.arange(lo, hi)
    pad = np.concatenate([ids, np.full(c.robot_chunk - len(ids), ids[-1])])  # one compiled training shape
    local = jax.tree_util.tree_map(lambda x: np.asarray(x)[pad], s.robots)
    plant_ids = ids + 1  # 0 is the source robot
    t0 = time.perf_counter()
    actions, positions = collect_robots(s.plant, local, pad + 1, c.seed, _DATA, c.samples, c.max_delta)
    own = {}
    for kind, cfg in (("lstm", s.lstm_cfg), ("gru", s.gru_cfg)):
        if kind not in shared:
            continue
        seeds = [c.seed * 100003 + 1000 + 17 * int(i) + (0 if kind == "lstm" else 7) for i in pad]
        res = _train(cfg, stack_segments(positions, actions), c, seeds, f"{len(ids)} robots' {cfg.label}", log)
        take = lambda x: np.asarray(x)[: len(ids)]  # noqa: E731
        params = jax.tree_util.tree_map(take, res.params)
        index = [{"robot": s.names[i], "id": int(i), "test_error_pct": float(res.test_error_pct[j]),
                  "best_epoch": int(res.best_epoch[j])} for j, i in enumerate(ids)]
        save_population_checkpoint(os.path.join(out, "networks", f"own_{kind}_chunk{k:04d}.msgpack"), cfg, params,
                                   index, extra={"summary": res.summary()})
        own[kind] = (params, res.test_error_pct[: len(ids)])
    # each robot's own ARX: the least squares of its own data, the starting model of its online fit
    arx_ctrl, arx_params = s.arx
    own_arx = np.asarray(jax.jit(jax.vmap(lambda p, a: arx_ctrl.fit(arx_params, p, a)))(positions, actions))
    own_arx = own_arx[: len(ids)]
    atomic_write_text(os.path.join(out, "networks", f"own_arx_chunk{k:04d}.json"), json.dumps({
        "controller": f"ARX({arx_ctrl.na}, {arx_ctrl.nb})", "layout": "theta (n_regressors, obs) per robot, "
        "normalised positions (p - pos_offset) / pos_scale; rows p_t .. p_t-na+1, a_t .. a_t-nb+1, 1",
        "pos_scale": float(arx_params.pos_scale), "index": [{"robot": s.names[i], "id": int(i)} for i in ids],
        "theta": own_arx.tolist()}))
    t_train = time.perf_counter() - t0
    robots_local = jax.tree_util.tree_map(lambda x: np.asarray(x)[: len(ids)], local)
    names, specs, gnames, gspecs = _specs(s, shared)
    t0 = time.perf_counter()
    lstm_ctrl = AdaptiveHybridController(LSTMController(s.lstm_cfg), s.kin[0])
    errs = _closed_loops(s, lstm_ctrl, robots_local, _stack(shared["lstm"]["params"], own["lstm"][0]), specs,
                         plant_ids, "blend")
    blocks = [(names, errs)]
    if gnames:
        gru_ctrl = AdaptiveHybridController(LSTMController(s.gru_cfg), s.kin[0])
        blocks.append((gnames, _closed_loops(s, gru_ctrl, robots_local, _stack(shared["gru"]["params"], own["gru"][0]),
                                             gspecs, plant_ids, "blend")))
    blocks.append((["ARX alone"], _closed_loops(s, s.arx[0], robots_local, s.arx[1], [(0, 0, 0)], plant_ids, "plain")))
    blocks.append((["own ARX"], _closed_loops(s, s.arx[0], robots_local, s.arx[1], [(0, 0, 0)], plant_ids, "arx_own",
                                              theta0=own_arx)))
    t_loops = time.perf_counter() - t0
    rows = []
    for j, i in enumerate(ids):
        errors = {}
        for bnames, e in blocks:
            for b, name in enumerate(bnames):
                errors[name] = {traj: [round(float(v), 5) for v in e[j, b, t]] for t, traj in enumerate(c.trajectories)}
        rows.append({"id": int(i), "robot": s.names[i], "distance": round(float(s.distance[i]), 5),
                     "own_lstm_test_error_pct": round(float(own["lstm"][1][j]), 4),
                     "own_gru_test_error_pct": round(float(own["gru"][1][j]), 4) if "gru" in own else None,
                     "errors": errors})
    return {"chunk": k, "robots": rows, "train_s": round(t_train, 2), "closed_loops_s": round(t_loops, 2)}


def run_interchange(config: InterchangeConfig, out: str, *, log=None) -> dict:
    """Run (or resume) the study into ``out``; returns the combined raw results (see
    :func:`~jaxsoft.studies.interchange.summarise` for the ratios).

    Writes ``out/config.json``, ``out/networks/*.msgpack`` (population checkpoints: the shared networks,
    then every chunk's own networks, each with its index) and ``out/chunks/chunkNNNN.json`` (every robot's
    errors under every controller) as each is done; a second call with the same configuration skips what is
    there.

    Raises:
        ConfigError: ``out`` holds a run of another configuration (the fields that differ are named).
    """
    log = log or (lambda msg: print(msg, file=sys.stderr, flush=True))
    c = config
    os.makedirs(os.path.join(out, "chunks"), exist_ok=True)
    if not check_folder_config(out, c.to_dict(), "an interchange"):
        write_folder_config(out, c.to_dict())
    t_start = time.perf_counter()
    s = setup(c)
    shared = _shared_networks(s, out, log)
    n_chunks = -(-c.variants // c.robot_chunk)
    chunks = []
    for k in range(n_chunks):
        path = os.path.join(out, "chunks", f"chunk{k:04d}.json")
        if os.path.exists(path):
            with open(path) as fh:
                chunks.append(json.load(fh))
            continue
        res = _chunk(s, out, k, shared, log)
        atomic_write_text(path, json.dumps(res))
        chunks.append(res)
        done = min(c.variants, (k + 1) * c.robot_chunk)
        log(f"interchange: robots {done}/{c.variants} (chunk {k + 1}/{n_chunks}: training {res['train_s']:.0f} s, "
            f"closed loops {res['closed_loops_s']:.0f} s)")
    return {
        "config": c.to_dict(),
        "plant": s.entry.name,
        "plant_description": s.entry.description,
        "workspace": float(s.entry.workspace),
        "source": s.source_name,
        "shared_networks": {k: v["index"] for k, v in shared.items()},
        "shared": list(shared_names(c)),
        "specific": list(specific_names(c)),
        "robots": [r for ch in chunks for r in ch["robots"]],
        "time": {"train_s": round(sum(ch["train_s"] for ch in chunks), 1),
                 "closed_loops_s": round(sum(ch["closed_loops_s"] for ch in chunks), 1),
                 "wall_s_this_call": round(time.perf_counter() - t_start, 1)},
    }

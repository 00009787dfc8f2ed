"""The window LSTM against the streaming LSTM: offline test error, closed-loop error and throughput (JSON).

Both models (4-10-128-0.1 and stream-4-10-128-0.1 by default) are trained on the same alpha0 run (collected
before the clock starts, or ``--data``) with the same optimiser settings and early stopping
(``jaxsoft.learn._train`` / ``_train_stream``). Then, for each model:

* ``test_error_pct``: the shared test-error definition on the same test split;
* closed-loop tracking error (% of the working space; trajectories A and B; one trial; the same plant-noise
  keys for every controller) of the LSTM alone and of the paper's hybrid (w = 0.1), on the seven named robots
  and on ``--variants`` beta-like variants (seed 0);
* throughput: the closed-loop hybrid's robot-steps/s at ``--batch`` robots (median of repeats, compilation
  apart), and the ratio of the two, measured in the same run.

    PYTHONPATH=. .venv/bin/python benchmarks/bench_streaming.py [--data FILE] [--variants 32] [--out FILE]
"""

from __future__ import annotations

import argparse
import dataclasses
import os
import time

import jax
import numpy as np

from jaxsoft.bench._throughput import emit_json, environment


def _closed_loop_errors(config, params, variants: int, targets_n: int) -> dict:
    from jaxsoft.controllers._factory import make_hybrid
    from jaxsoft.controllers._lstm import LSTMController
    from jaxsoft.loop._closed_loop import closed_loop_batch
    from jaxsoft.loop._metrics import step_errors_pct, summarise
    from jaxsoft.plants._pneumatic import FourChamberRobot
    from jaxsoft.plants._robots import ROBOT_NAMES, WORKSPACE_MM, named_robots, sample_variants
    from jaxsoft.plants._trajectories import trajectory

    plant = FourChamberRobot(period_s=0.3)
    groups = {"named": named_robots(ROBOT_NAMES), "variants": sample_variants(jax.random.PRNGKey(0), variants)}
    paths = np.stack([trajectory(name, targets_n) for name in ("A", "B")])
    hybrid, hybrid_params = make_hybrid(config, params, w=0.1, pos_scale=WORKSPACE_MM / 2)
    controllers = {"lstm": (LSTMController(config), params), "hybrid_w0.1": (hybrid, hybrid_params)}
    out = {}
    for group, robots in groups.items():
        n = jax.tree_util.tree_leaves(robots)[0].shape[0]
        runs = jax.tree_util.tree_map(lambda x: np.repeat(np.asarray(x), 2, axis=0), robots)  # A and B per robot
        targets = np.tile(paths, (n, 1, 1))
        keys = np.asarray(jax.random.split(jax.random.PRNGKey(1), 2 * n))
        for name, (ctrl, cparams) in controllers.items():
            res = closed_loop_batch(plant, ctrl, runs, cparams, targets, keys, ctrl_axes=None)
            errors = step_errors_pct(res.positions, targets, WORKSPACE_MM)
            summary = summarise(errors)
            if group == "named":
                per = errors.reshape(n, -1).mean(axis=1)
                summary["per_robot"] = {r: round(float(e), 3) for r, e in zip(ROBOT_NAMES, per)}
            out[f"{group}/{name}"] = {k: (round(v, 3) if isinstance(v, float) else v) for k, v in summary.items()}
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--data", default=None, help="dataset .npz (default: collect alpha0, 20000 samples)")
    parser.add_argument("--lstm", default="4-10-128-0.1", help="the window model's label")
    parser.add_argument("--variants", type=int, default=32)
    parser.add_argument("--targets", type=int, default=400)
    parser.add_argument("--batch", type=int, default=256, help="robots of the throughput measurement")
    parser.add_argument("--max-epochs", type=int, default=100)
    parser.add_argument("--out", default=None)
    args = parser.parse_args()

    from jaxsoft.controllers._lstm import LSTMConfig
    from jaxsoft.learn._train import TrainConfig, train_lstm
    from jaxsoft.bench._throughput import closed_loop_setup, closed_loop_throughput

    if args.data is None:
        from jaxsoft.learn._collect import collect
        from jaxsoft.plants._pneumatic import FourChamberRobot
        from jaxsoft.plants._robots import named_robot

        actions, positions = collect(FourChamberRobot(period_s=0.3), named_robot("alpha0"), jax.random.PRNGKey(0),
                                     20000)
        data_desc = "collected: alpha0, 20000 samples, seed 0, period 0.3 s"
    else:
        from jaxsoft.learn._dataset import load_dataset

        ds = load_dataset(args.data)
        actions, positions = ds.actions, ds.positions
        data_desc = f"{args.data}: {ds.robot}, {ds.n_samples} samples"
    actions, positions = np.asarray(actions), np.asarray(positions)
    window = LSTMConfig.from_label(args.lstm)
    models = {"window": window, "streaming": dataclasses.replace(window, streaming=True)}
    load_before = os.getloadavg()
    out = {"benchmark": "window_vs_streaming_lstm", "data": data_desc, "models": {}}
    for name, config in models.items():
        t0 = time.perf_counter()
        result = train_lstm(config, positions, actions, TrainConfig(max_epochs=args.max_epochs), progress=False)
        wall = time.perf_counter() - t0
        setup = closed_loop_setup(config.label.rsplit("-", 1)[0])
        thr = closed_loop_throughput(setup, args.batch, 50, repeats=5)
        out["models"][name] = {
            "label": config.label,
            "test_error_pct": round(result.test_error_pct, 3),
            "val_error_pct": round(result.val_error_pct, 3),
            "train_wall_s": round(wall, 1),
            "epochs_run": result.epochs_run,
            "best_epoch": result.best_epoch,
            "closed_loop_error_pct": _closed_loop_errors(config, result.params, args.variants, args.targets),
            "hybrid_robot_steps_per_s": round(thr["robot_steps_per_s"], 1),
            "throughput_batch": args.batch,
        }
    w, s = out["models"]["window"], out["models"]["streaming"]
    out["streaming_throughput_ratio"] = round(s["hybrid_robot_steps_per_s"] / w["hybrid_robot_steps_per_s"], 2)
    out["load_average_before"] = [round(x, 2) for x in load_before]
    out["load_average_after"] = [round(x, 2) for x in os.getloadavg()]
    out.update(environment())
    emit_json(out, args.out)


if __name__ == "__main__":
    main()

"""Wall time to early stopping of the default LSTM configuration (4-10-128-0.1) on this machine.

Data collection is excluded (the dataset is loaded, or collected before the clock starts). Prints JSON:
the training loop's wall time (compilation included, and an estimate of it apart), epochs, the median
epoch time, the test error, and a baseline measured in the same run: the machine's dense float32
matmul throughput at the LSTM's recurrent shapes, so that the achieved training FLOP rate is a ratio.

    PYTHONPATH=. .venv/bin/python benchmarks/bench_train.py [--data FILE] [--max-epochs 100]
"""

from __future__ import annotations

import argparse
import os
import platform
import time

import jax
import jax.numpy as jnp
import numpy as np

from jaxsoft.bench._throughput import emit_json


def _matmul_gflops(repeats: int = 5) -> float:
    """Median GFLOP/s of (640 x 256) @ (256 x 512) float32 (the LSTM's fused input+recurrent shape)."""
    a = jax.random.normal(jax.random.PRNGKey(0), (640, 256))
    b = jax.random.normal(jax.random.PRNGKey(1), (256, 512))
    f = jax.jit(lambda a, b: jax.lax.fori_loop(0, 50, lambda i, acc: acc + (a + acc[:, :256] * 1e-9) @ b,
                                               jnp.zeros((640, 512))))
    jax.block_until_ready(f(a, b))
    ts = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        jax.block_until_ready(f(a, b))
        ts.append(time.perf_counter() - t0)
    return 50 * 2 * 640 * 256 * 512 / float(np.median(ts)) / 1e9


def _train_flops_per_sample(layers: int, window: int, hidden: int, features: int) -> float:
    """Forward MACs x 2 (FLOPs) x 3 (forward + backward) per sample."""
    macs = window * (features * 4 * hidden + hidden * 4 * hidden)
    macs += (layers - 1) * window * (2 * hidden * 4 * hidden)
    return 3 * 2 * macs


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--data", default=None, help="dataset .npz (default: collect 20000 samples from alpha0)")
    parser.add_argument("--max-epochs", type=int, default=100)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--out", default=None, help="also write the JSON here")
    args = parser.parse_args()

    from jaxsoft.learn._dataset import load_dataset
    from jaxsoft.controllers._lstm import LSTMConfig
    from jaxsoft.learn._train import TEST_ERROR_DEFINITION, TrainConfig, train_lstm

    if args.data is None:
        from jaxsoft.learn._collect import collect
        from jaxsoft.plants._pneumatic import FourChamberRobot
        from jaxsoft.plants._robots import named_robot

        actions, positions = collect(FourChamberRobot(period_s=0.3), named_robot("alpha0"), jax.random.PRNGKey(0), 20000)
        actions, positions = np.asarray(actions), np.asarray(positions)
        data_desc = "collected: alpha0, 20000 samples, seed 0, period 0.3 s"
    else:
        ds = load_dataset(args.data)
        actions, positions = ds.actions, ds.positions
        data_desc = f"{args.data}: {ds.robot}, {ds.n_samples} samples, seed {ds.metadata.get('seed')}"

    baseline_before = _matmul_gflops()
    load_before = os.getloadavg()
    config = LSTMConfig()
    t0 = time.perf_counter()
    result = train_lstm(config, positions, actions, TrainConfig(max_epochs=args.max_epochs, seed=args.seed))
    wall = time.perf_counter() - t0
    baseline_after = _matmul_gflops()
    n_train = result.split_sizes[0]
    flops_epoch = (n_train // 64) * 64 * _train_flops_per_sample(config.layers, config.window, config.hidden,
                                                                 config.features)
    epoch_times = [h["time_s"] for h in result.history if "time_s" in h]
    # Median epoch time (the first epoch, which compiles, is an outlier the median ignores).
    per_epoch = float(np.median(epoch_times)) if epoch_times else result.train_time_s / max(result.epochs_run, 1)
    baseline = float(np.median([baseline_before, baseline_after]))
    out = {
        "benchmark": "train_to_early_stopping",
        "config": config.label,
        "data": data_desc,
        "wall_s": round(wall, 2),
        "train_loop_s": round(result.train_time_s, 2),
        "compile_s_estimate": round(result.compile_time_s, 2),
        "epochs_run": result.epochs_run,
        "best_epoch": result.best_epoch,
        "stopped_early": result.stopped_early,
        "median_s_per_epoch": round(per_epoch, 3),
        "first_epoch_s": round(epoch_times[0], 2) if epoch_times else None,
        "test_error_pct": round(result.test_error_pct, 3),
        "test_error_definition": TEST_ERROR_DEFINITION,
        "goal_s": 90,
        "meets_goal": wall <= 90,
        "baseline_matmul_gflops": round(baseline, 2),
        "achieved_train_gflops": round(flops_epoch / per_epoch / 1e9, 2),
        "fraction_of_matmul_rate": round(flops_epoch / per_epoch / 1e9 / baseline, 3),
        "device": jax.devices()[0].device_kind,
        "cpu_count": os.cpu_count(),
        "load_average_before": [round(x, 2) for x in load_before],
        "load_average_after": [round(x, 2) for x in os.getloadavg()],
        "machine": platform.processor() or platform.machine(),
        "jax": jax.__version__,
    }
    return emit_json(out, args.out)


if __name__ == "__main__":
    main()

"""Benchmark: ``jaxsoft identify`` on a simulated robot's 5000-sample dataset in full mode (the goal: within 10
minutes on the project's 2-core CPU). One run (a repeat would cost as much again): compile and solve are
timed together as the user meets them, per stage as ``identify`` reports them.

    python benchmarks/bench_identify.py [--samples 5000] [--robot beta1] [--quick] [--out FILE]

Prints one JSON object (command, commit, machine, load average before and after, the stages' wall times, the
held-out errors) and writes it to ``benchmarks/results/identify/identify_<samples>.json`` unless ``--out``.
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def _commit() -> str | None:
    try:
        return subprocess.run(["git", "rev-parse", "HEAD"], cwd=ROOT, capture_output=True, text=True,
                              check=True).stdout.strip()
    except (OSError, subprocess.CalledProcessError):
        return None


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--samples", type=int, default=5000)
    parser.add_argument("--robot", default="beta1")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--quick", action="store_true")
    parser.add_argument("--out", default=None)
    args = parser.parse_args(argv)

    import jax
    import numpy as np

    import jaxsoft
    from jaxsoft.bench._throughput import environment
    from jaxsoft.identify import identify

    env_before = environment()
    plant = jaxsoft.FourChamberRobot(period_s=0.3)
    t0 = time.perf_counter()
    a, p = jaxsoft.collect(plant, jaxsoft.named_robot(args.robot), jax.random.PRNGKey(args.seed), n_samples=args.samples)
    a, p = np.asarray(a), np.asarray(p)
    collect_s = time.perf_counter() - t0
    t1 = time.perf_counter()
    result = identify(p, a, period_s=0.3, quick=args.quick,
                      log=lambda s: print(f"[{time.perf_counter() - t1:7.1f} s] {s}", file=sys.stderr, flush=True))
    identify_s = time.perf_counter() - t1
    out = {
        "benchmark": "identify",
        "command": " ".join(["python", "benchmarks/bench_identify.py", *(argv if argv is not None else sys.argv[1:])]),
        "commit": _commit(),
        "mode": "quick" if args.quick else "full",
        "robot": args.robot, "n_samples": args.samples,
        "collect_s": round(collect_s, 2),
        "identify_s": round(identify_s, 2),
        "goal_s": 600.0,
        "within_goal": bool(identify_s <= 600.0),
        "stages_s": result.wall_s,
        "solver_steps": result.fit["steps"], "converged": result.fit["converged"],
        "prediction_pct": {k: {m: v[m] for m in ("free_run_pct", "k_step_pct")} for k, v in result.prediction.items()},
        "non_identifiable": result.non_identifiable,
        "machine_before": env_before,
        "load_average_after": environment()["load_average"],
        "note": "one run; compilation included in the stages (the solve compiles once per call)",
    }
    text = json.dumps(out, indent=2)
    print(text)
    path = Path(args.out) if args.out else ROOT / "benchmarks" / "results" / "identify" / f"identify_{args.samples}.json"
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(text + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

"""SoftArm (PRB chain) against a PyElastica Cosserat rod: static bend, step response, short closed loop.

Thin entry point over `jaxsoft.studies._elastica_check.compare_with_prb`; prints one JSON object. Needs PyElastica
(`pip install "jaxsoft[elastica]"`).

    python experiments/elastica_check.py [--elements 30 100] [--closed-loop-steps 20]
"""

import argparse
import json
import time

import jax

from jaxsoft.studies._elastica_check import compare_with_prb

if __name__ == "__main__":
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--elements", type=int, nargs="+", default=[30], help="rod elements, one run each (30)")
    parser.add_argument("--youngs-moduli", type=float, nargs="+", default=[5e3, 10e3, 15e3], help="static check E (Pa)")
    parser.add_argument("--settle", type=float, default=40.0, help="static settle time (s)")
    parser.add_argument("--step-duration", type=float, default=5.0, help="step response length (s)")
    parser.add_argument("--links", type=int, nargs="+", default=[1, 4, 8], help="PRB links to compare")
    parser.add_argument("--closed-loop-steps", type=int, default=20, help="closed-loop ticks at 1 Hz (0: skip)")
    args = parser.parse_args()
    t0 = time.perf_counter()
    runs = {}
    for i, n in enumerate(args.elements):
        runs[str(n)] = compare_with_prb(
            youngs_moduli=args.youngs_moduli,
            n_elements=n,
            static_settle_s=args.settle,
            step_duration_s=args.step_duration,
            prb_links=args.links,
            closed_loop_steps=args.closed_loop_steps if i == 0 else 0,
        )
    report = {"by_elements": runs, "jax_device": jax.devices()[0].device_kind, "wall_s": round(time.perf_counter() - t0, 1)}
    print(json.dumps(report, indent=1))

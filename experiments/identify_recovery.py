"""Does ``jaxsoft identify`` recover a robot's hidden parameters from its own 5000-sample dataset, in full mode?

Four hidden robots, each drawn from the mold (``sample_variants(PRNGKey(seed), 1, spread=0.25)``, its unfitted
parameters set to the nominal robot's) and then given fast or slow pneumatics (the valves' sonic conductance
times 2 or times 0.5: the orifice stage fills the chambers twice as fast or half as fast) and weak or strong
creep (``jaxsoft.scale_relaxation`` by 0.5 or 2). Each robot's 5000-sample random-actuation dataset is fitted
with the memory model (identify's default, the model the robots are simulated in), full mode. A parameter
counts as recovered when its fitted coordinate lies within 4 of the fit's own standard deviations of the truth,
or within the stated tolerance (0.3 on a log- or logit-coordinate, 0.05 on a tanh or raw one, 1 mm on the
offset), the criterion of ``tests/identify/test_identify_fit.py``; the parameters the fit flags as not
identifiable are listed apart, not judged.

    python experiments/identify_recovery.py [--samples 5000] [--quick] [--only fast-weak,...] [--starts 1,0.5,2]
        [--out FILE]

``--starts``: the fit's starting points as factors on the valve conductance (``FitConfig.start_valve_scales``;
default the fit's own).

Writes one JSON record (per robot: each identifiable parameter's truth, fit and sd, the misses, the flagged
ones, the held-out errors, the wall time) as each robot finishes; a second call skips the robots already in it.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
KINDS = {"fast-weak": (2.0, 0.5, 21), "fast-strong": (2.0, 2.0, 22), "slow-weak": (0.5, 0.5, 23),
         "slow-strong": (0.5, 2.0, 24)}
LOG_TOL, RAW_TOL, OFFSET_TOL_MM = 0.3, 0.05, 1.0
UNFITTED = ("length_m", "radius_m", "mass_kg", "slip_angle_rad", "supply_pressure_bar", "critical_ratio",
            "regulator_band_bar", "volume_compliance", "actuation_noise_bar", "sensor_noise_mm", "chamber_tau_s")


def _commit() -> str | None:
    try:
        return subprocess.run(["git", "rev-parse", "--short", "HEAD"], cwd=ROOT, capture_output=True, text=True,
                              check=True).stdout.strip()
    except (OSError, subprocess.CalledProcessError):
        return None


def hidden_robot(kind: str):
    import jax

    import jaxsoft
    from jaxsoft.plants._robots import _params, index_params

    pneumatic, creep, seed = KINDS[kind]
    base = _params()
    drawn = index_params(jaxsoft.sample_variants(jax.random.PRNGKey(seed), 1, spread=0.25), 0)
    drawn = drawn._replace(**{k: getattr(base, k) for k in UNFITTED})
    drawn = drawn._replace(valve_conductance=drawn.valve_conductance * pneumatic)
    return jaxsoft.scale_relaxation(drawn, creep)


def judge(doc_parameters: dict, z_true: dict) -> dict:
    rows, misses = {}, []
    for label, c in doc_parameters.items():
        if not c["identifiable"] or label not in z_true:
            continue
        tol = RAW_TOL if c["coordinate"] in ("raw", "tanh") else LOG_TOL
        tol = OFFSET_TOL_MM if label.startswith("offset_mm") else tol
        dz = abs(c["z"] - z_true[label])
        ok = dz <= max(4 * c["sd_z"], tol)
        rows[label] = {"z_fit": c["z"], "z_true": z_true[label], "sd_z": c["sd_z"], "abs_error_z": dz,
                       "recovered": bool(ok)}
        if not ok:
            misses.append(label)
    return {"parameters": rows, "misses": misses, "recovered": len(rows) - len(misses), "judged": len(rows)}


def run_one(kind: str, samples: int, quick: bool, starts: tuple | None = None) -> dict:
    import dataclasses

    import jax
    import numpy as np

    import jaxsoft
    from jaxsoft.identify import FULL, QUICK, identify
    from jaxsoft.identify._coords import ObservationMap, flat_names, to_fit

    robot = hidden_robot(kind)
    plant = jaxsoft.FourChamberRobot(period_s=0.3, model="memory")
    a, p = jaxsoft.collect(plant, robot, jax.random.PRNGKey(5), n_samples=samples)
    t0 = time.perf_counter()
    config = QUICK if quick else FULL
    if starts is not None:
        config = dataclasses.replace(config, start_valve_scales=tuple(starts))
    res = identify(np.asarray(p), np.asarray(a), period_s=0.3, model="memory", quick=quick, config=config,
                   log=lambda s: print(f"[{kind} {time.perf_counter() - t0:7.1f} s] {s}", file=sys.stderr, flush=True))
    wall = time.perf_counter() - t0
    doc = res.to_json()
    truth = to_fit(robot, ObservationMap(np.zeros(2), np.zeros(()), np.ones(())))
    truth = {k: v for k, v in truth.items() if k not in ("chamber_tau_s", "scale")}
    z_true = dict(zip(flat_names(truth), np.concatenate([np.ravel(truth[k]) for k in sorted(truth)]).tolist()))
    return {"kind": kind, "valve_conductance_scale": KINDS[kind][0], "relaxation_scale": KINDS[kind][1],
            "seed": KINDS[kind][2], **judge(doc["parameters"], z_true),
            "non_identifiable": doc["non_identifiable"], "solver_steps": doc["fit"]["steps"],
            "converged": doc["fit"]["converged"], "starts": doc["fit"].get("starts", []),
            "prediction_pct": {k: {m: v[m] for m in ("free_run_pct", "k_step_pct")} for k, v in doc["prediction"].items()},
            "wall_s": round(wall, 1), "load_average_after": list(os.getloadavg())}


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--samples", type=int, default=5000)
    parser.add_argument("--quick", action="store_true")
    parser.add_argument("--only", default=",".join(KINDS))
    parser.add_argument("--starts", default=None, help="valve-conductance factors of the fit's starting points")
    parser.add_argument("--out", default=str(ROOT / "benchmarks" / "results" / "identify" / "recovery_5000.json"))
    args = parser.parse_args(argv)
    kinds = [k.strip() for k in args.only.split(",") if k.strip()]
    bad = [k for k in kinds if k not in KINDS]
    if bad:
        parser.error(f"--only: unknown kinds {bad}; choose from {', '.join(KINDS)}")
    out = Path(args.out)
    record = json.loads(out.read_text()) if out.exists() else {
        "provenance": {"command": " ".join(["python", "experiments/identify_recovery.py", *(argv or sys.argv[1:])]),
                       "commit": _commit(), "machine": None, "notes": __doc__.split("\n\n")[1].replace("\n", " ")},
        "samples": args.samples, "mode": "quick" if args.quick else "full", "robots": {}}
    for kind in kinds:
        if kind in record["robots"]:
            continue
        load0 = list(os.getloadavg())
        starts = None if args.starts is None else tuple(float(x) for x in args.starts.split(","))
        r = run_one(kind, args.samples, args.quick, starts)
        r["load_average_before"] = load0
        record["robots"][kind] = r
        out.parent.mkdir(parents=True, exist_ok=True)
        out.write_text(json.dumps(record, indent=1) + "\n")
        print(f"{kind}: {r['recovered']}/{r['judged']} recovered; misses {r['misses']}; flagged "
              f"{r['non_identifiable']}; {r['wall_s']:.0f} s", flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

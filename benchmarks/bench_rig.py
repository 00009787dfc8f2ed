"""Rig loop benchmark on the virtual rig, in real time: controller step latency inside the tick loop
(p50, p99) and tick jitter at 3.3 Hz and at 50 Hz. Prints one JSON object.

Baselines measured in the same run:
* the same compiled controller step called back to back outside the loop (pure compute latency);
* a bare fixed-rate loop (sleep until the next tick, nothing else) for the jitter.

The virtual devices run in the same process and thread as the loop: their simulated byte times
(TX reply ~7 ms at 115200 baud, valve ACK ~2.5 ms) and the plant step are part of each tick, as the
real devices' reply times are. Run:  python benchmarks/bench_rig.py [--controller hybrid] [--plant core]
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import sys
import tempfile
import time

import numpy as np

sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))


def _pct(values_s, qs=(50, 99)) -> dict:
    arr = np.asarray(values_s, float) * 1e3
    out = {f"p{q}_ms": float(np.percentile(arr, q)) for q in qs}
    out["max_ms"] = float(arr.max())
    out["n"] = int(arr.size)
    return out


def _host(kind: str, seed: int):
    import jax

    from jaxsoft import WORKSPACE_MM, HostController, KinematicsController

    kin = KinematicsController()
    if kind == "kinematics":
        return HostController(kin, kin.default_params(WORKSPACE_MM / 2))
    from jaxsoft import LSTMConfig, LSTMController, init_lstm_params, make_hybrid

    config = LSTMConfig()  # 4 layers, window 10, hidden 128: the paper's best (untrained weights: latency only)
    lstm = LSTMController(config)
    lstm_params = init_lstm_params(config, jax.random.PRNGKey(seed))
    if kind == "lstm":
        return HostController(lstm, lstm_params)
    return HostController(*make_hybrid(config, lstm_params, kinematics=kin, w=0.1, pos_scale=WORKSPACE_MM / 2))


def _baseline_latency(host, n: int = 200) -> dict:
    rng = np.random.default_rng(0)
    obs = rng.normal(0, 10, (n, 2)).astype(np.float32)
    host.reset(first_observation=obs[0])
    host(obs[0], obs[0])
    times = []
    for i in range(n):
        t = time.perf_counter()
        np.asarray(host(obs[i], obs[(i + 1) % n]))  # numpy out: blocks until the result is ready
        times.append(time.perf_counter() - t)
    host.reset()
    return _pct(times)


def _environment() -> dict:
    """The host the figures were measured on (device kind, CPUs, load average, versions)."""
    import jax

    try:
        load = [round(x, 2) for x in os.getloadavg()]
    except OSError:
        load = None
    return {"device_kind": jax.devices()[0].device_kind, "cpu_count": os.cpu_count(), "load_average": load,
            "jax": jax.__version__, "python": platform.python_version(), "machine": platform.machine()}


def _bare_loop_jitter(rate_hz: float, ticks: int) -> dict:
    from hw_bridge import RealClock

    clock = RealClock()
    period = 1.0 / rate_hz
    t0 = clock.now()
    late = []
    for k in range(ticks):
        clock.sleep_until(t0 + k * period)
        late.append(clock.now() - (t0 + k * period))
    return _pct(late)


def _plant(kind: str, robot: str, period_s: float):
    if kind == "linear":
        import jax.numpy as jnp

        from hw_bridge.virtual import LinearTestPlant

        return LinearTestPlant(period_s=period_s), (jnp.array([30.0, 25.0]), jnp.zeros(2))
    from jaxsoft import FourChamberRobot, named_robot

    return FourChamberRobot(period_s=period_s), named_robot(robot)


def run_rate(rate_hz: float, ticks: int, host, plant_kind: str, tracker_mode: str, log_root: str) -> dict:
    from hw_bridge.session import SessionConfig, run_session
    from hw_bridge.virtual import jitted_step

    plant, params = _plant(plant_kind, "alpha0", 1.0 / rate_hz)
    import jax
    import jax.numpy as jnp

    step = jitted_step(plant)
    t = time.perf_counter()
    state = plant.init(params)
    _, obs = step(params, state, jnp.zeros(2, jnp.float32), jax.random.PRNGKey(0))
    jax.block_until_ready(obs)
    plant_compile_s = time.perf_counter() - t
    t = time.perf_counter()
    for i in range(20):
        _, obs = step(params, state, jnp.zeros(2, jnp.float32), jax.random.PRNGKey(i))
    jax.block_until_ready(obs)
    plant_step_ms = (time.perf_counter() - t) / 20 * 1e3

    records = []
    cfg = SessionConfig(virtual=True, realtime=True, ticks=ticks, rate_hz=rate_hz, controller="kinematics",
                        tracker_mode=tracker_mode, log_dir=os.path.join(log_root, f"rate_{rate_hz:g}"),
                        max_delta=2.0, fsync="async")
    summary = run_session(cfg, plant=plant, params=params, host=host, on_tick=records.append)
    lat = [r["controller_latency_s"] for r in records if "controller_latency_s" in r]
    obs_lat = [r["observe_latency_s"] for r in records if "observe_latency_s" in r]
    late = [r["lateness_s"] for r in records]
    dur = [r["tick_duration_s"] for r in records if "tick_duration_s" in r]
    return {
        "rate_hz": rate_hz,
        "ticks": summary["ticks"],
        "status": summary["status"],
        "tracker_mode": tracker_mode,
        "controller_latency_in_loop": _pct(lat),
        "observe_action_latency_in_loop": _pct(obs_lat) if obs_lat else None,
        "tick_lateness_jitter": _pct(late),
        "tick_busy_time": _pct(dur),
        "deadline_misses": summary["deadline_misses"],
        "schedule_reanchors": summary["schedule_reanchors"],
        "controller_traces": summary.get("controller_traces"),
        "bare_loop_jitter_baseline": _bare_loop_jitter(rate_hz, min(ticks, 100)),
        "plant_compile_s": plant_compile_s,
        "plant_step_ms": plant_step_ms,
    }


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--controller", choices=("kinematics", "lstm", "hybrid"), default="hybrid")
    parser.add_argument("--plant", choices=("core", "linear"), default="core",
                        help="core: the four-chamber PRB robot; linear: a stand-in without ODE solve")
    parser.add_argument("--ticks-slow", type=int, default=30, help="ticks at 3.3 Hz")
    parser.add_argument("--ticks-fast", type=int, default=250, help="ticks at 50 Hz")
    args = parser.parse_args(argv)

    import jax

    host = _host(args.controller, 0)
    t = time.perf_counter()
    host.reset(first_observation=np.zeros(2, np.float32))
    np.asarray(host(np.zeros(2), np.zeros(2)))
    compile_s = time.perf_counter() - t
    host.reset()
    baseline = _baseline_latency(host)
    with tempfile.TemporaryDirectory() as log_root:
        slow = run_rate(3.3, args.ticks_slow, host, args.plant, "TX", log_root)
        fast = run_rate(50.0, args.ticks_fast, host, args.plant, "BX", log_root)
    result = {
        "benchmark": "bench_rig",
        "environment": _environment(),
        "device_kind": jax.devices()[0].device_kind,
        "platform": platform.platform(),
        "controller": args.controller,
        "plant": args.plant,
        "controller_compile_s": compile_s,
        "controller_latency_baseline_outside_loop": baseline,
        "controller_steps_per_s_baseline": 1e3 / baseline["p50_ms"],
        "rates": [slow, fast],
        "latency_ratio_in_loop_vs_baseline_p50": {
            f"{r['rate_hz']:g}Hz": r["controller_latency_in_loop"]["p50_ms"] / baseline["p50_ms"] for r in (slow, fast)
        },
        "jitter_ratio_vs_bare_loop_p99": {
            f"{r['rate_hz']:g}Hz": r["tick_lateness_jitter"]["p99_ms"] / max(r["bare_loop_jitter_baseline"]["p99_ms"], 1e-6)
            for r in (slow, fast)
        },
        "recompiled_in_loop": host.trace_count != 1,
    }
    print(json.dumps(result, indent=2))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

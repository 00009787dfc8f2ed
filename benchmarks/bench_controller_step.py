"""Controller step latency for one robot through HostController, and batched throughput (JSON).

Latency: ``HostController`` ticks (numpy in, numpy out, the compiled step) for the kinematics, LSTM
(default 4-10-128) and hybrid controllers; p50 / p99 over ``--ticks`` ticks after warm-up, compile time
apart. Baseline in the same run: the same host path around a trivial compiled function (the dispatch
floor). Throughput: the hybrid step vmapped over N robots inside one ``lax.scan`` over ticks, median
of repeats with ``block_until_ready``; the baseline is N = 1.

    PYTHONPATH=. .venv/bin/python benchmarks/bench_controller_step.py [--ticks 2000] [--sizes 1 16 64]
"""

from __future__ import annotations

import argparse
import os
import time

import jax
import jax.numpy as jnp
import numpy as np

from jaxsoft.bench._throughput import emit_json


def _latency(host, ticks: int, rng) -> dict:
    obs = rng.normal(0, 10, (ticks + 1, 2)).astype(np.float32)
    tgt = rng.normal(0, 10, (ticks + 1, 2)).astype(np.float32)
    t0 = time.perf_counter()
    host(obs[0], tgt[0])  # compile + first tick
    first = time.perf_counter() - t0
    for i in range(50):  # warm-up
        host(obs[i], tgt[i])
    ts = np.empty(ticks)
    for i in range(ticks):
        t0 = time.perf_counter()
        host(obs[i + 1], tgt[i + 1])
        ts[i] = time.perf_counter() - t0
    return {
        "first_call_s": round(first, 3),
        "p50_ms": round(float(np.percentile(ts, 50)) * 1e3, 4),
        "p99_ms": round(float(np.percentile(ts, 99)) * 1e3, 4),
        "max_ms": round(float(ts.max()) * 1e3, 4),
        "traces": getattr(host, "trace_count", None),
    }


class _Floor:
    """The host path (numpy -> compiled call -> numpy) around a trivial function."""

    def __init__(self):
        self._f = jax.jit(lambda s, o, t: (s + 1, jnp.clip(o - t, -1, 1)))
        self._s = jnp.zeros((), jnp.int32)

    def __call__(self, o, t):
        self._s, a = self._f(self._s, np.asarray(o, np.float32), np.asarray(t, np.float32))
        return np.asarray(a)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--ticks", type=int, default=2000)
    parser.add_argument("--sizes", type=int, nargs="+", default=[1, 16, 64])
    parser.add_argument("--scan-ticks", type=int, default=50)
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--out", default=None)
    args = parser.parse_args()

    from jaxsoft import WORKSPACE_MM, HostController, KinematicsController, LSTMConfig, LSTMController, init_lstm_params, make_hybrid

    rng = np.random.default_rng(0)
    lstm = LSTMController(LSTMConfig())
    lstm_params = init_lstm_params(lstm.config, jax.random.PRNGKey(0))
    kin = KinematicsController()
    kin_params = kin.default_params(WORKSPACE_MM / 2)
    hybrid, hybrid_params = make_hybrid(lstm.config, lstm_params, kinematics=kin, kinematics_params=kin_params, w=0.1)

    latency = {"floor_trivial_jit": _latency(_Floor(), args.ticks, rng)}
    latency["kinematics_iterative"] = _latency(HostController(kin, kin_params), args.ticks, rng)
    kin_r = KinematicsController(solver="ridge")
    latency["kinematics_ridge"] = _latency(HostController(kin_r, kin_r.default_params(WORKSPACE_MM / 2)), args.ticks, rng)
    latency["lstm_4-10-128"] = _latency(HostController(lstm, lstm_params), args.ticks, rng)
    latency["hybrid_w0.1"] = _latency(HostController(hybrid, hybrid_params), args.ticks, rng)
    floor = latency["floor_trivial_jit"]["p50_ms"]
    for k, v in latency.items():
        v["p50_over_floor"] = round(v["p50_ms"] / floor, 2)

    def run_batch(params, obs0, targets):
        states = jax.vmap(hybrid.init, in_axes=(None, 0))(params, obs0)

        def body(states, tgt):
            states, a = jax.vmap(hybrid.step, in_axes=(None, 0, 0, 0))(params, states, tgt * 0.9, tgt)
            return states, a

        _, actions = jax.lax.scan(body, states, targets)
        return actions

    run_batch = jax.jit(run_batch)
    throughput = {}
    for n in args.sizes:
        obs0 = jnp.zeros((n, 2))
        targets = jnp.asarray(rng.normal(0, 10, (args.scan_ticks, n, 2)), jnp.float32)
        t0 = time.perf_counter()
        jax.block_until_ready(run_batch(hybrid_params, obs0, targets))
        compile_s = time.perf_counter() - t0
        ts = []
        for _ in range(args.repeats):
            t0 = time.perf_counter()
            jax.block_until_ready(run_batch(hybrid_params, obs0, targets))
            ts.append(time.perf_counter() - t0)
        med = float(np.median(ts))
        throughput[str(n)] = {"compile_s": round(compile_s, 2), "median_s": round(med, 4),
                              "robot_steps_per_s": round(n * args.scan_ticks / med, 1)}
    base = throughput[str(args.sizes[0])]["robot_steps_per_s"]
    for v in throughput.values():
        v["speedup_over_n%d" % args.sizes[0]] = round(v["robot_steps_per_s"] / base, 2)

    out = {
        "benchmark": "controller_step",
        "host_latency": latency,
        "goal_p99_ms": 2.0,
        "hybrid_meets_goal": latency["hybrid_w0.1"]["p99_ms"] <= 2.0,
        "batched_hybrid_throughput": throughput,
        "scan_ticks": args.scan_ticks,
        "device": jax.devices()[0].device_kind,
        "cpu_count": os.cpu_count(),
        "load_average": [round(x, 2) for x in os.getloadavg()],
        "jax": jax.__version__,
    }
    return emit_json(out, args.out)


if __name__ == "__main__":
    main()

"""Stress: interrupt ``jaxsoft rig --virtual`` early (while jaxsoft imports, or during start-up: the plant's
XLA compile, the controller's warm-up) and count how each run ended. Prints one JSON object.

Issue 11 item 3: an early Ctrl-C segfaulted in some runs (rc -11 after "interrupted"). The cause found:
the KeyboardInterrupt was raised inside JAX's compile path (``jax._src.compiler.backend_compile_and_load``,
right after XLA's C++ compile returned, while the virtual rig's plant step was being compiled); unwinding
out of it and exiting the interpreter then crashed during finalisation, after faulthandler was already
off (hence no stack). The fix: during a session, SIGINT / SIGTERM / SIGHUP only set a stop flag
(``hw_bridge._signals.StopSignals``) that is checked between start-up steps and at every tick, so no
exception is ever raised inside a compile.

Before the session starts, the command imports jaxsoft, JAX and the subcommand (2-6 s and more on a loaded
2-core machine). A Ctrl-C in that window used to be lost (a KeyboardInterrupt swallowed in a gc callback of
JAX's: the run went on) or to end in a traceback. Now the command records stop signals from the top of its
import on (``jaxsoft._early_signals``) and ends once the imports are done, before any port is opened: one
line, exit 128 + the signal. Each run here reports where the signal landed, whether it was lost, a
traceback, and whether a port was opened after the signal (``benchmarks/soak_rig.py``'s ``early_run``; the
soak's part 3 runs the full 40 SIGINT + 10 SIGTERM check).

Run:  python benchmarks/stress_early_interrupt.py [--runs 16] [--first 2.5] [--last 6.0] [--signal SIGINT]
                                                  [--from-log]
Each run sends one signal at a time spread evenly between --first and --last seconds after start, or
with --from-log after the run's metadata.json appears (the session has started: the stop-signal guard is
on and the plant's compile is next), so that every signal lands in the start-up compile / warm-up.
"""

from __future__ import annotations

import argparse
import collections
import json
import os
import signal
import subprocess
import sys
import tempfile
import time

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def _wait_for(path: str, proc: subprocess.Popen, timeout_s: float = 120.0) -> None:
    deadline = time.monotonic() + timeout_s
    while not os.path.exists(path) and proc.poll() is None and time.monotonic() < deadline:
        time.sleep(0.01)


def one_run(delay_s: float, ticks: int, from_log: bool, sig: str = "SIGINT") -> dict:
    """One run; without ``from_log`` the soak's early run (delay from the process's start)."""
    if not from_log:
        sys.path.insert(0, os.path.join(ROOT, "benchmarks"))
        from soak_rig import early_run

        with tempfile.TemporaryDirectory() as tmp:
            return early_run(sig, delay_s, [sys.executable, "-m", "jaxsoft"], ticks, 0, tmp)
    return _from_log_run(delay_s, ticks, sig)


def _from_log_run(delay_s: float, ticks: int, sig: str) -> dict:
    env = dict(os.environ, PYTHONPATH=ROOT + os.pathsep + os.environ.get("PYTHONPATH", ""), PYTHONFAULTHANDLER="1")
    with tempfile.TemporaryDirectory() as tmp:
        log = os.path.join(tmp, "log")
        proc = subprocess.Popen([sys.executable, "-m", "jaxsoft", "rig", "--virtual", "--ticks", str(ticks),
                                 "--log", log, "--no-fsync"], env=env, cwd=tmp,
                                stdout=subprocess.PIPE, stderr=subprocess.PIPE)
        _wait_for(os.path.join(log, "metadata.json"), proc)
        time.sleep(delay_s)
        t_sent = time.time()
        proc.send_signal(signal.Signals[sig])
        try:
            _, err = proc.communicate(timeout=120)
        except subprocess.TimeoutExpired:
            proc.kill()
            _, err = proc.communicate()
        meta = None
        if os.path.exists(os.path.join(log, "metadata.json")):
            with open(os.path.join(log, "metadata.json"), encoding="utf-8") as fh:
                meta = json.load(fh)
        opened = meta and meta.get("devices_opened_unix_s")
        return {"delay_s": round(delay_s, 2), "rc": proc.returncode,
                "expected_rc": 128 + signal.Signals[sig].value,
                "status": meta and meta.get("status"), "vented": meta and meta.get("vented"),
                "devices_opened": bool(opened), "port_opened_after_signal": bool(opened and opened > t_sent),
                "lost": proc.returncode == 0 or (meta or {}).get("status") == "completed",
                "traceback": "Traceback" in err.decode(errors="replace")}


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--runs", type=int, default=16)
    parser.add_argument("--first", type=float, default=2.5, help="earliest signal, s after start")
    parser.add_argument("--last", type=float, default=6.0, help="latest signal, s after start")
    parser.add_argument("--ticks", type=int, default=300)
    parser.add_argument("--from-log", action="store_true", help="delays count from the log's creation")
    parser.add_argument("--signal", choices=("SIGINT", "SIGTERM", "SIGHUP"), default="SIGINT")
    args = parser.parse_args(argv)
    step = (args.last - args.first) / max(args.runs - 1, 1)
    runs = [one_run(args.first + i * step, args.ticks, args.from_log, args.signal) for i in range(args.runs)]
    try:
        load = [round(x, 2) for x in os.getloadavg()]
    except OSError:
        load = None
    print(json.dumps({
        "benchmark": "stress_early_interrupt",
        "runs": len(runs),
        "delays_from": "log created" if args.from_log else "process start",
        "return_codes": dict(collections.Counter(str(r["rc"]) for r in runs)),
        "signal": args.signal,
        "runs_with_expected_exit_code": sum(r["rc"] == r["expected_rc"] for r in runs),
        "segfaults": sum(r["rc"] == -11 for r in runs),
        "lost": sum(bool(r["lost"]) for r in runs),
        "with_traceback": sum(r["traceback"] for r in runs),
        "port_opened_after_signal": sum(bool(r.get("port_opened_after_signal")) for r in runs),
        "log_status": dict(collections.Counter(str(r["status"]) for r in runs)),
        "load_average": load,
        "cpu_count": os.cpu_count(),
        "detail": runs,
    }, indent=2))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

"""Signals sent to a subprocess running the virtual rig (a fast stand-in plant): SIGINT, SIGTERM, SIGHUP
and repeated signals stop the run cleanly — valves vented, every tick logged, the last record carrying the
stop reason, metadata complete — and a signal during start-up (inside the plant's compile) is clean too.

Each child is bounded (``communicate(timeout=...)``) and logs into the test's temporary folder.
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from hw_bridge.rig import read_log

ROOT = Path(__file__).resolve().parents[2]

# The child: ``jaxsoft rig`` through the dispatcher, on the quasi-static stand-in plant (compiles in well
# under a second). With SIGNAL_IN_TRACE set, the plant step sends SIGINT to its own process while JAX
# traces it, i.e. in the middle of the virtual rig's start-up compile.
CHILD = """
import os, signal, sys
import jax.numpy as jnp
from hw_bridge import session
from hw_bridge.virtual import LinearTestPlant

class Plant(LinearTestPlant):
    def step(self, params, state, action, key):
        if os.environ.get("SIGNAL_IN_TRACE"):
            os.kill(os.getpid(), signal.SIGINT)
        return super().step(params, state, action, key)

session._virtual_plant = lambda robot, period: (Plant(period_s=period), (jnp.array([30.0, 25.0]), jnp.zeros(2)))
from jaxsoft.cli import main
raise SystemExit(main(sys.argv[1:]))
"""

TICKS = 200_000  # far more than a test lets it run: every run here ends by a signal


def _start(tmp_path: Path, *extra: str, env_extra: dict | None = None) -> tuple[subprocess.Popen, Path]:
    log = tmp_path / "log"
    env = dict(os.environ, PYTHONPATH=str(ROOT), **(env_extra or {}))
    env.pop("PYTHONFAULTHANDLER", None)
    proc = subprocess.Popen([sys.executable, "-c", CHILD, "rig", "--virtual", "--ticks", str(TICKS),
                             "--log", str(log), "--no-fsync", *extra], cwd=tmp_path, env=env,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    return proc, log


def _wait_for_ticks(proc: subprocess.Popen, log: Path, n: int, timeout_s: float = 90.0) -> None:
    deadline = time.monotonic() + timeout_s
    ticks = log / "ticks.jsonl"
    while time.monotonic() < deadline:
        if proc.poll() is not None:
            pytest.fail(f"child ended early (rc {proc.returncode}): {proc.communicate()[1][-2000:]}")
        if ticks.exists() and ticks.read_text().count("\n") >= n:
            return
        time.sleep(0.05)
    proc.kill()
    pytest.fail("the child logged no ticks in time")


def _finish(proc: subprocess.Popen) -> tuple[int, dict, str]:
    try:
        out, err = proc.communicate(timeout=60)
    except subprocess.TimeoutExpired:
        proc.kill()
        out, err = proc.communicate()
        pytest.fail(f"the child did not stop within 60 s after the signal: {err[-2000:]}")
    return proc.returncode, json.loads(out), err


def _assert_clean_stop(log: Path, summary: dict, err: str, first: signal.Signals) -> dict:
    meta, records = read_log(log)
    assert meta["status"] == summary["status"] == "interrupted"
    assert meta["vented"] is True and meta["final_valve_mbar"] == [0, 0, 0, 0]
    assert summary["final_valve_state"]["vented"] and summary["host_vent_acknowledged"]
    assert f"interrupted by {first.name}" in meta["reason"] and meta["reason"].endswith("vented")
    assert 0 < meta["ticks"] < TICKS and meta["ticks"] == meta["records"] == len(records) == summary["ticks"]
    assert [r["tick"] for r in records] == list(range(meta["ticks"]))
    assert records[-1]["stop"] == meta["reason"] and all("stop" not in r for r in records[:-1])
    assert "finished_unix_s" in meta and meta["signal"] == summary["signal"] == first.name
    lines = err.strip().splitlines()  # the reason, after one "still venting" note per repeated signal
    assert "Traceback" not in err and lines[-1] == f"jaxsoft rig: {meta['reason']}"
    assert all("again: still venting and closing the log" in line for line in lines[:-1])
    return meta


@pytest.mark.parametrize("signals", [
    ("SIGINT",),
    ("SIGTERM",),  # a supervisor's stop (systemd, a job scheduler, kill)
    ("SIGHUP",),  # the terminal went away
    ("SIGINT", "SIGINT"),  # Ctrl-C twice, a few ms apart
    ("SIGINT", "SIGTERM", "SIGINT", "SIGHUP", "SIGINT"),  # a burst while the shutdown path runs
])
@pytest.mark.slow
def test_signals_vent_log_every_tick_and_complete_the_metadata(tmp_path, signals):
    proc, log = _start(tmp_path, "--fault-rate", "0.05")
    _wait_for_ticks(proc, log, 30)
    for i, name in enumerate(signals):
        if i:
            time.sleep(0.004)
        proc.send_signal(signal.Signals[name])
    rc, summary, err = _finish(proc)
    first = signal.Signals[signals[0]]
    assert rc == 128 + first.value
    _assert_clean_stop(log, summary, err, first)


@pytest.mark.slow
def test_signal_during_the_start_up_compile_is_clean(tmp_path):
    """The signal lands while JAX traces and compiles the virtual rig's plant step: the compile finishes,
    the run stops before its first tick with a complete log (no exception inside the compile), and the
    devices' ports are never opened (nothing to vent: the board was never driven)."""
    proc, log = _start(tmp_path, env_extra={"SIGNAL_IN_TRACE": "1"})
    rc, summary, err = _finish(proc)
    assert rc == 130 and "Traceback" not in err
    meta, records = read_log(log)
    assert meta["status"] == summary["status"] == "interrupted" and meta["signal"] == "SIGINT"
    assert meta["reason"] == "interrupted by SIGINT during start-up, before the first tick; no device was opened"
    assert meta["devices_opened"] is False and meta["devices_opened_unix_s"] is None and meta["vented"] is False
    assert meta["signal_unix_s"] >= meta["started_unix_s"]
    assert meta["ticks"] == meta["records"] == len(records) == 0
    assert summary["final_valve_state"]["vented"] and summary["final_valve_state"]["applied_mbar"] == [0] * 4
    assert err.strip().splitlines() == [f"jaxsoft rig: {meta['reason']}"]


# ---- in process: the same guarantees at the library level -----------------------------------------


def test_stop_signals_set_a_flag_and_restore_the_handlers():
    from hw_bridge._signals import RunInterrupted, StopSignals

    before = {s: signal.getsignal(s) for s in (signal.SIGINT, signal.SIGTERM, signal.SIGHUP)}
    with StopSignals() as stop:
        assert not stop.requested
        os.kill(os.getpid(), signal.SIGTERM)
        os.kill(os.getpid(), signal.SIGINT)  # no KeyboardInterrupt: only recorded
        assert stop.requested and stop.signal_name == "SIGTERM"
        assert stop.received == [signal.SIGTERM, signal.SIGINT]
        with pytest.raises(RunInterrupted, match="interrupted by SIGTERM during the test"):
            stop.check("during the test")
    assert {s: signal.getsignal(s) for s in before} == before


def test_ignore_after_stop_only_once_a_stop_signal_came():
    from hw_bridge._signals import StopSignals

    before = {s: signal.getsignal(s) for s in (signal.SIGINT, signal.SIGTERM, signal.SIGHUP)}
    try:
        with StopSignals(ignore_after_stop=True):
            pass
        assert {s: signal.getsignal(s) for s in before} == before  # no stop: handlers back
        with StopSignals(ignore_after_stop=True):
            os.kill(os.getpid(), signal.SIGHUP)
        assert all(signal.getsignal(s) is signal.SIG_IGN for s in before)
    finally:
        for s, handler in before.items():
            signal.signal(s, handler)


def test_run_rig_stops_on_a_signal_and_a_second_one_cannot_cut_the_shutdown(tmp_path):
    import jax.numpy as jnp
    import numpy as np

    from hw_bridge import RigConfig, RunLog, TrackingPolicy, run_rig
    from hw_bridge.virtual import LinearTestPlant, VirtualRig

    rig = VirtualRig(LinearTestPlant(), (jnp.array([30.0, 25.0]), jnp.zeros(2)), seed=1)
    tracker, valves = rig.connect()

    def controller(obs, target):
        controller.calls += 1
        if controller.calls == 6:
            os.kill(os.getpid(), signal.SIGTERM)  # arrives during tick 5
        return np.array([0.3, -0.2])

    def on_tick(record):
        if "stop" in record:  # inside the shutdown path: the vent is done, the log not yet closed
            os.kill(os.getpid(), signal.SIGINT)

    controller.calls = 0
    result = run_rig(tracker, valves, TrackingPolicy(controller, np.zeros((50, 2))), ticks=50,
                     calibration=rig.true_calibration, config=RigConfig(max_delta=2.0), clock=rig.clock,
                     log=RunLog(tmp_path / "log", {}, fsync="async"), on_tick=on_tick)
    assert result.status == "interrupted" and result.signal == "SIGTERM" and result.vented
    assert result.ticks == result.records == 7  # tick 5 completes; tick 6 carries the stop
    meta, records = read_log(tmp_path / "log")
    assert meta["status"] == "interrupted" and meta["vented"] is True and meta["records"] == 7
    assert records[-1]["stop"] == "interrupted by SIGTERM at tick 6; vented" == meta["reason"]
    assert "action" in records[5] and "action" not in records[6] and rig.board.vented

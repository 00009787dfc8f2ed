"""Soak run of the virtual rig: faults of every kind, stop signals at random moments, stop signals while the
command is still loading, and a count of injected tracker corruptions against detected ones. Prints one JSON
object.

Part 1, faults: virtual-rig sessions back to back (the library's ``run_session``, the kinematics controller
compiled once) with every fault kind, ``reset`` included, at ``--fault-rate`` (5 %) until ``--ticks``
(10,000) ticks have run. A tracker reset ends a session (vent, stop, "restart the run"), so the next session
starts on a fresh virtual rig with the next seed. Per session: faults injected / detected / handled, records
logged vs ticks run, vented, a complete metadata file.

Part 2, signals: ``--signal-runs`` (20) subprocesses of ``jaxsoft rig --virtual`` (every fault kind but
``reset`` at the same rate, so that the signal is what ends the run), each sent SIGINT, SIGTERM or a double
SIGINT (5 ms apart), in turn, at a random moment: in every other run during start-up (uniform in
[0, ``--start-up-window``] s after the run's log appears: devices, plant compile, controller warm-up still
ahead), in the others while ticking (uniform in [0, ``--tick-window``] s after the first tick is logged).
Per run: exit code, vented, complete metadata, records vs ticks, faults.

Part 3, early signals: ``--early-sigint`` SIGINTs and ``--early-sigterm`` SIGTERMs (8 and 2; the full check is
40 and 10), each to its own ``jaxsoft rig --virtual --ticks 20000 --log DIR`` (as an operator types it;
``python -m jaxsoft`` and the console script in turn), sent at a moment counted from the process's start,
stratified over ``--early-window`` (0.1-6 s) in random order: mostly while jaxsoft is still importing (2-6 s
and more on a loaded machine), else during start-up or the first ticks. Per run: where the signal landed
("loading": no log folder; "start-up": a log without ticks; "ticking"), the exit code against
128 + the signal, "lost" (the run went on: more than 2 ticks logged after the signal, or it completed),
a traceback (or an "Exception ignored" note) on stderr, a port opened after the signal (the log's
``devices_opened_unix_s`` later than the moment the signal was sent), and for a run that left a log, a
complete log and vented (or nothing opened).

Part 4, corruptions: ``--corruptions`` (0: off) tracker replies of every kind the simulated Polaris sends
(OKAY, RESET, ERRORxx, handles, PHSR, VER, TX and BX frames with valid, missing and out-of-volume tools),
each given a ``corrupt_crc`` fault by the fault injector (``draw`` + ``apply``) and then read as the host
client reads it (up to the CR, then the CRC check and the TX parser; BX: header, length, body CRC).
Injected vs detected, by reply; also how many would have passed the former case-insensitive CRC check.

"Complete metadata": metadata.json has a final status (not "running"), reason, ticks, records, vented and
finished_unix_s; records == ticks == the records in ticks.jsonl; a run that did not complete carries the stop
reason on its last record.

Run:  python benchmarks/soak_rig.py [--ticks 10000] [--signal-runs 20] [--plant core|linear] [--seed 0]
      (about 6 min on 2 shared cores at load average 10: the fault soak takes under a minute, each
      signalled run 10-20 s, mostly the subprocess's imports and the plant's compile)
The early-interrupt check alone:  python benchmarks/soak_rig.py --parts early --early-sigint 40 --early-sigterm 10
A million corruptions alone:      python benchmarks/soak_rig.py --parts corruptions --corruptions 1000000
"""

from __future__ import annotations

import argparse
import collections
import json
import os
import random
import signal
import subprocess
import sys
import tempfile
import time

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
sys.path.insert(0, ROOT)

FINAL_STATUSES = ("completed", "safety_stop", "interrupted", "error")


def check_log(log_dir: str) -> dict:
    """What a run left in its log folder: the metadata's status, vented, and whether it is complete."""
    from hw_bridge.rig import read_log

    try:
        meta, records = read_log(log_dir)
    except (OSError, ValueError) as exc:
        return {"complete": False, "why": f"unreadable: {exc}", "status": None, "vented": None, "records": 0}
    problems = []
    if meta.get("status") not in FINAL_STATUSES:
        problems.append(f"status {meta.get('status')!r}")
    for key in ("reason", "ticks", "records", "vented", "finished_unix_s"):
        if key not in meta or meta[key] is None:
            problems.append(f"no {key}")
    if not meta.get("ticks") == meta.get("records") == len(records):
        problems.append(f"ticks {meta.get('ticks')} / records {meta.get('records')} / lines {len(records)}")
    if [r.get("tick") for r in records] != list(range(len(records))):
        problems.append("tick numbers not 0..n-1")
    if meta.get("status") != "completed" and records and "stop" not in records[-1]:
        problems.append("last record has no stop")
    return {"complete": not problems, "why": "; ".join(problems), "status": meta.get("status"),
            "vented": meta.get("vented"), "records": len(records), "ticks": meta.get("ticks"),
            "devices_opened": meta.get("devices_opened", meta.get("devices_opened_unix_s") is not None)}


def _plant(kind: str, period_s: float):
    if kind == "linear":
        import jax.numpy as jnp

        from hw_bridge.virtual import LinearTestPlant

        return LinearTestPlant(period_s=period_s), (jnp.array([30.0, 25.0]), jnp.array([0.5, -0.5]))
    from jaxsoft import FourChamberRobot, named_robot

    return FourChamberRobot(period_s=period_s), named_robot("alpha0")


def fault_soak(total_ticks: int, rate: float, plant_kind: str, seed: int, root: str) -> dict:
    """Part 1: sessions back to back until ``total_ticks`` ticks have run."""
    from hw_bridge.session import DEFAULT_FAULT_KINDS, SessionConfig, build_controller, run_session

    kinds = tuple(sorted(set(DEFAULT_FAULT_KINDS) | {"reset"}))
    rate_hz = 3.3
    plant, params = _plant(plant_kind, 1.0 / rate_hz)
    host, _, _ = build_controller("kinematics")
    totals = collections.Counter()
    injected = collections.Counter()
    stops = collections.Counter()
    runs = []
    t0 = time.perf_counter()
    while totals["ticks"] < total_ticks:
        i = len(runs)
        log_dir = os.path.join(root, f"fault_run_{i:03d}")
        cfg = SessionConfig(virtual=True, ticks=total_ticks - totals["ticks"], rate_hz=rate_hz, fault_rate=rate,
                            fault_kinds=kinds, seed=seed + i, log_dir=log_dir, fsync="async")
        summary = run_session(cfg, plant=plant, params=params, host=host)
        log = check_log(log_dir)
        totals["ticks"] += summary["ticks"]
        totals["records"] += summary["records_logged"]
        totals["detected"] += summary["faults_detected_total"]
        totals["handled"] += summary["faults_handled"]
        totals["injected"] += summary["faults_injected_total"]
        injected.update(summary["faults_injected"])
        reason = summary["reason"]
        stops[summary["status"] + (": tracker reset" if "tracker reset" in reason else
                                   ": no usable position" if "no usable marker" in reason else
                                   ": no valve ACK" if "valve ACK" in reason else "")] += 1
        vented = bool(summary["host_vent_acknowledged"] and summary["final_valve_state"]["vented"])
        runs.append({"ticks": summary["ticks"], "records": summary["records_logged"], "vented": vented,
                     "complete_metadata": log["complete"], "why": log["why"],
                     "injected": summary["faults_injected_total"], "detected": summary["faults_detected_total"],
                     "handled": summary["faults_handled"]})
    wall = time.perf_counter() - t0
    return {
        "sessions": len(runs),
        "fault_kinds": list(kinds),
        "fault_rate": rate,
        "plant": plant_kind,
        "ticks": totals["ticks"],
        "records_logged": totals["records"],
        "faults_injected": dict(sorted(injected.items())),
        "faults_injected_total": totals["injected"],
        "faults_detected_total": totals["detected"],
        "faults_handled": totals["handled"],
        "sessions_with_injected_ne_detected": sum(r["injected"] != r["detected"] for r in runs),
        "sessions_vented": sum(r["vented"] for r in runs),
        "sessions_with_complete_metadata": sum(r["complete_metadata"] for r in runs),
        "incomplete": [r for r in runs if not r["complete_metadata"]],
        "ends": dict(stops),
        "wall_s": round(wall, 1),
        "ticks_per_s": round(totals["ticks"] / wall, 1),
    }


def _wait_for(proc: subprocess.Popen, ready, timeout_s: float = 180.0) -> None:
    deadline = time.monotonic() + timeout_s
    while not ready() and proc.poll() is None and time.monotonic() < deadline:
        time.sleep(0.01)


def signal_run(kind: str, phase: str, delay_s: float, rate: float, plant_kind: str, seed: int, root: str) -> dict:
    """Part 2: one ``jaxsoft rig --virtual`` subprocess, stopped by ``kind`` ``delay_s`` after its log appears
    (``phase`` "start-up") or after its first tick is logged ("ticking")."""
    log_dir = os.path.join(root, f"signal_run_{seed:03d}")
    env = dict(os.environ, PYTHONPATH=ROOT + os.pathsep + os.environ.get("PYTHONPATH", ""))
    if plant_kind == "linear":  # the stand-in plant, swapped in before the dispatcher runs
        code = ("import sys, jax.numpy as jnp\nfrom hw_bridge import session\nfrom hw_bridge.virtual import "
                "LinearTestPlant\nsession._virtual_plant = lambda robot, period: (LinearTestPlant(period_s=period),"
                " (jnp.array([30.0, 25.0]), jnp.array([0.5, -0.5])))\nfrom jaxsoft.cli import main\n"
                "raise SystemExit(main(sys.argv[1:]))\n")
        cmd = [sys.executable, "-c", code]
    else:
        cmd = [sys.executable, "-m", "jaxsoft"]
    cmd += ["rig", "--virtual", "--ticks", "1000000", "--fault-rate", str(rate), "--seed", str(seed),
            "--log", log_dir]
    proc = subprocess.Popen(cmd, cwd=root, env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    ticks_file = os.path.join(log_dir, "ticks.jsonl")
    if phase == "start-up":
        _wait_for(proc, lambda: os.path.exists(os.path.join(log_dir, "metadata.json")))
    else:
        _wait_for(proc, lambda: os.path.exists(ticks_file) and os.path.getsize(ticks_file) > 0)
    time.sleep(delay_s)
    sent = [signal.SIGINT, signal.SIGINT] if kind == "double SIGINT" else [signal.Signals[kind]]
    for i, sig in enumerate(sent):
        if i:
            time.sleep(0.005)
        if proc.poll() is None:
            proc.send_signal(sig)
    try:
        out, err = proc.communicate(timeout=120)
    except subprocess.TimeoutExpired:
        proc.kill()
        out, err = proc.communicate()
    try:
        summary = json.loads(out)
    except json.JSONDecodeError:
        summary = {}
    log = check_log(log_dir)
    # vented: the host's vent acknowledged, or (a stop before the first port) no device was ever opened;
    # either way the board itself must be vented
    nothing_opened = log.get("devices_opened") is False
    vented = bool((log["vented"] or nothing_opened) and summary.get("final_valve_state", {}).get("vented"))
    return {"signal": kind, "phase": phase, "delay_s": round(delay_s, 2), "reason": summary.get("reason"), "rc": proc.returncode, "expected_rc": 128 + sent[0].value,
            "status": log["status"], "ticks": log.get("ticks") or 0, "records": log["records"], "vented": vented,
            "complete_metadata": log["complete"], "why": log["why"],
            "in_start_up": (log.get("ticks") or 0) == 0,
            "injected": summary.get("faults_injected_total", 0), "detected": summary.get("faults_detected_total", 0),
            "handled": summary.get("faults_handled", 0), "traceback": "Traceback" in err}


def _load() -> dict:
    """The load averages and ``uptime``'s own line (where there is one)."""
    out: dict = {}
    try:
        out["load_average"] = [round(x, 2) for x in os.getloadavg()]
    except OSError:
        out["load_average"] = None
    try:
        out["uptime"] = subprocess.run(["uptime"], capture_output=True, text=True, timeout=10,
                                       check=False).stdout.strip()
    except (OSError, subprocess.SubprocessError):
        out["uptime"] = None
    return out


def _entry_points() -> list[list[str]]:
    """The command as an operator starts it: ``python -m jaxsoft`` and, where installed, the console script."""
    script = os.path.join(os.path.dirname(sys.executable), "jaxsoft")
    return [[sys.executable, "-m", "jaxsoft"]] + ([[script]] if os.path.isfile(script) else [])


def _ticks_logged(path: str) -> int:
    try:
        with open(path, "rb") as fh:
            return fh.read().count(b"\n")
    except OSError:
        return 0


def early_run(kind: str, delay_s: float, entry: list[str], ticks: int, seed: int, root: str) -> dict:
    """Part 3: one ``jaxsoft rig --virtual`` process, sent ``kind`` ``delay_s`` after it was started."""
    log_dir = os.path.join(root, f"early_run_{seed:03d}")
    env = dict(os.environ, PYTHONPATH=ROOT + os.pathsep + os.environ.get("PYTHONPATH", ""))
    env.pop("PYTHONFAULTHANDLER", None)
    sig = signal.Signals[kind]
    t_start = time.time()
    proc = subprocess.Popen([*entry, "rig", "--virtual", "--ticks", str(ticks), "--log", log_dir], cwd=root,
                            env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    time.sleep(max(0.0, t_start + delay_s - time.time()))
    ticks_file = os.path.join(log_dir, "ticks.jsonl")
    log_at_signal = os.path.exists(os.path.join(log_dir, "metadata.json"))
    ticks_at_signal = _ticks_logged(ticks_file)
    t_sent = time.time()
    ended_before = proc.poll() is not None
    if not ended_before:
        proc.send_signal(sig)
    # wait for the end; a run that logs more than 2 ticks after the signal ignored it: stop it there
    lost_seen = False
    deadline = time.monotonic() + 240.0
    while proc.poll() is None and time.monotonic() < deadline:
        if _ticks_logged(ticks_file) > ticks_at_signal + 2:
            lost_seen = True
            break
        time.sleep(0.05)
    if proc.poll() is None:
        proc.kill()
    _, err = proc.communicate()
    log_exists = os.path.exists(os.path.join(log_dir, "metadata.json"))
    log = check_log(log_dir) if log_exists else None
    meta = {}
    if log_exists:
        try:
            with open(os.path.join(log_dir, "metadata.json"), encoding="utf-8") as fh:
                meta = json.load(fh)
        except (OSError, ValueError):
            meta = {}
    opened = meta.get("devices_opened_unix_s")
    ticks_run = (log or {}).get("ticks") or 0
    status = (log or {}).get("status")
    lost = bool(lost_seen or proc.returncode == 0 or status == "completed")
    landed = "loading" if not log_at_signal else ("start-up" if ticks_at_signal == 0 else "ticking")
    err_lines = err.strip().splitlines()
    return {
        "signal": kind, "delay_s": round(delay_s, 3), "entry": "python -m jaxsoft" if entry[0] == sys.executable
        else "jaxsoft", "rc": proc.returncode, "expected_rc": 128 + sig.value, "landed": landed,
        "log_at_signal": log_at_signal, "log_after": log_exists, "ended_before_signal": ended_before, "lost": lost,
        "traceback": "Traceback" in err or "Exception ignored" in err,
        "port_opened_after_signal": opened is not None and opened > t_sent,
        "devices_opened": opened is not None, "status": status, "ticks": ticks_run,
        "complete_log": None if log is None else log["complete"], "why": None if log is None else log["why"],
        "vented_or_nothing_opened": None if log is None else bool(log["vented"] or opened is None),
        "stderr_lines": len(err_lines), "stderr_last": err_lines[-1][:200] if err_lines else "",
        "exit_after_signal_s": round(time.time() - t_sent, 2), "process_s": round(time.time() - t_start, 2),
    }


def early_signals(n_sigint: int, n_sigterm: int, window: tuple[float, float], ticks: int, seed: int,
                  root: str) -> dict:
    """Part 3: ``n_sigint`` + ``n_sigterm`` early-signalled runs; the counts and each run."""
    rng = random.Random(seed + 3)
    kinds = ["SIGINT"] * n_sigint + ["SIGTERM"] * n_sigterm
    n = len(kinds)
    lo, hi = window
    delays = [lo + (i + rng.random()) / max(n, 1) * (hi - lo) for i in range(n)]  # stratified over the window
    rng.shuffle(kinds)
    rng.shuffle(delays)
    entries = _entry_points()
    before = _load()
    t0 = time.perf_counter()
    runs = [early_run(kind, delay, entries[i % len(entries)], ticks, seed + 2000 + i, root)
            for i, (kind, delay) in enumerate(zip(kinds, delays, strict=True))]
    with_log = [r for r in runs if r["complete_log"] is not None]
    return {
        "runs": n,
        "signals": dict(collections.Counter(r["signal"] for r in runs)),
        "window_s": [lo, hi],
        "delay_s_min_max": [min((r["delay_s"] for r in runs), default=None),
                            max((r["delay_s"] for r in runs), default=None)],
        "entries": dict(collections.Counter(r["entry"] for r in runs)),
        "landed": dict(collections.Counter(r["landed"] for r in runs)),
        "exit_codes": dict(collections.Counter(str(r["rc"]) for r in runs)),
        "runs_with_expected_exit_code": sum(r["rc"] == r["expected_rc"] for r in runs),
        "lost": sum(r["lost"] for r in runs),
        "with_traceback": sum(r["traceback"] for r in runs),
        "port_opened_after_signal": sum(r["port_opened_after_signal"] for r in runs),
        "ended_before_the_signal": sum(r["ended_before_signal"] for r in runs),
        "loading_runs_with_one_line": sum(r["landed"] == "loading" and r["stderr_lines"] == 1 for r in runs),
        "runs_with_log": len(with_log),
        "runs_with_log_complete": sum(bool(r["complete_log"]) for r in with_log),
        "runs_with_log_vented_or_nothing_opened": sum(bool(r["vented_or_nothing_opened"]) for r in with_log),
        "exit_after_signal_s_max": max((r["exit_after_signal_s"] for r in runs), default=None),
        "load_before": before,
        "load_after": _load(),
        "wall_s": round(time.perf_counter() - t0, 1),
        "detail": runs,
    }


def _tracker_replies() -> dict[str, bytes]:
    """One of each reply the simulated Polaris sends, framed as on the wire."""
    from hw_bridge.ndi import (
        PORT_ENABLED,
        PORT_IN_PORT,
        PORT_INITIALISED,
        PORT_OUT_OF_VOLUME,
        ToolReport,
        TrackingFrame,
        format_bx,
        format_tx,
    )
    from hw_bridge.virtual import SimulatedPolaris
    from hw_bridge.virtual._polaris import default_tracker_transform

    text = SimulatedPolaris._text
    port = PORT_IN_PORT | PORT_INITIALISED | PORT_ENABLED
    quat = (0.9564, 0.1013, 0.0272, 0.2723)
    pos = tuple(default_tracker_transform()[1].tolist())
    valid = TrackingFrame((ToolReport(1, "VALID", quat, pos, 0.15, port, 123456),), 0)
    missing = TrackingFrame((ToolReport(1, "MISSING", port_status=port, frame_number=123457),), 0)
    outside = TrackingFrame((ToolReport(1, "VALID", quat, pos, 0.15, port | PORT_OUT_OF_VOLUME, 123458),), 0)
    return {
        "OKAY": text("OKAY"), "RESET": text("RESET"), "ERROR0C": text("ERROR0C"), "PHRQ handle": text("01"),
        "PHSR": text("010A031"), "VER": text("Simulated Polaris Spectra (jaxsoft hw_bridge) 007"),
        "TX valid": text(format_tx(valid)), "TX missing": text(format_tx(missing)),
        "TX out of volume": text(format_tx(outside)), "BX valid": format_bx(valid),
        "BX missing": format_bx(missing),
    }


def _client_reads(raw: bytes, original: bytes) -> bool:
    """True when the NDI client would take ``raw`` for a good reply (the way it reads ``original``'s kind)."""
    from hw_bridge import NDIProtocolError, NDIReplyError
    from hw_bridge.ndi import bx_reply_length, parse_bx, parse_reply, parse_tx

    try:
        if original.startswith(b"\xc4\xa5"):  # BX: 6-byte header, then the length it gives
            total = bx_reply_length(raw[:6])
            if len(raw) < total:
                return False  # the rest never comes: a time-out
            parse_bx(raw[:total])
            return True
        if b"\r" not in raw:
            return False  # no terminator: a time-out
        reply = raw[:raw.index(b"\r") + 1]  # read_until(CR)
        text = parse_reply(reply)
        if original.startswith(b"01") and len(original) > 40:  # a TX frame: the tracking parser too
            parse_tx(text)
        return True
    except NDIReplyError:
        return True  # a valid ERRORxx: the damage went unseen
    except NDIProtocolError:
        return False


def _lenient_crc_accepts(raw: bytes) -> bool:
    """Whether the former parser (hex digits of either case in the CRC) took ``raw`` for a good text reply."""
    from hw_bridge._crc import crc16_hex

    if not raw.endswith(b"\r") or b"\r" in raw[:-1]:
        return False
    try:
        text = raw[:-1].decode("ascii")
    except UnicodeDecodeError:
        return False
    return len(text) >= 5 and text[-4:].upper() == crc16_hex(text[:-4]) and text[-4:] != text[-4:].upper()


def corruption_check(n: int, seed: int) -> dict:
    """Part 4: ``n`` corrupt_crc faults on tracker replies, injected through the fault injector; detected
    when the host client would refuse the damaged reply."""
    from hw_bridge.virtual import FaultInjector

    replies = _tracker_replies()
    names = list(replies)
    injector = FaultInjector(1.0, ("corrupt_crc",), seed=seed)
    per_reply = {name: collections.Counter() for name in names}
    t0 = time.perf_counter()
    for i in range(n):
        name = names[i % len(names)]
        original = replies[name]
        fault = injector.draw("tracker", ("corrupt_crc",), float(i))
        damaged, _ = injector.apply(fault, original, 0.0, 0.0)
        counts = per_reply[name]
        counts["injected"] += 1
        if not _client_reads(damaged, original):
            counts["detected"] += 1
        if _lenient_crc_accepts(damaged):
            counts["former_parser_accepted"] += 1
    injected = int(injector.counts["tracker.corrupt_crc"])
    detected = sum(c["detected"] for c in per_reply.values())
    return {
        "corruptions_injected": injected,
        "corruptions_detected": detected,
        "undetected": injected - detected,
        "injected_equals_detected": injected == detected,
        "former_case_insensitive_crc_check_would_have_accepted": sum(c["former_parser_accepted"]
                                                                    for c in per_reply.values()),
        "per_reply": {name: dict(c) for name, c in per_reply.items()},
        "seed": seed,
        "wall_s": round(time.perf_counter() - t0, 1),
    }


PARTS = ("faults", "signals", "early", "corruptions")


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--ticks", type=int, default=10_000, help="ticks of the fault soak (part 1)")
    parser.add_argument("--fault-rate", type=float, default=0.05)
    parser.add_argument("--signal-runs", type=int, default=20, help="signalled subprocess runs (part 2)")
    parser.add_argument("--start-up-window", type=float, default=6.0,
                        help="start-up runs: the signal lands uniformly in [0, this] s after the log appears")
    parser.add_argument("--tick-window", type=float, default=5.0,
                        help="ticking runs: the signal lands uniformly in [0, this] s after the first tick")
    parser.add_argument("--plant", choices=("core", "linear"), default="core",
                        help="core: the four-chamber PRB robot; linear: a stand-in without ODE solve")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--parts", default=",".join(PARTS),
                        help=f"comma-separated subset of {','.join(PARTS)} (default: all)")
    parser.add_argument("--early-sigint", type=int, default=8, help="part 3: early SIGINT runs (default 8)")
    parser.add_argument("--early-sigterm", type=int, default=2, help="part 3: early SIGTERM runs (default 2)")
    parser.add_argument("--early-window", default="0.1,6.0", metavar="FIRST,LAST",
                        help="part 3: the signals are spread over [FIRST, LAST] s after the process starts")
    parser.add_argument("--early-ticks", type=int, default=20_000, help="part 3: --ticks of each run")
    parser.add_argument("--corruptions", type=int, default=100_000,
                        help="part 4: corrupted tracker replies (default 100,000; the full check 1,000,000)")
    args = parser.parse_args(argv)
    parts = [p.strip() for p in args.parts.split(",") if p.strip()]
    if not parts or set(parts) - set(PARTS):
        parser.error(f"--parts must list some of {', '.join(PARTS)}, got {args.parts!r}")
    try:
        window = tuple(float(v) for v in args.early_window.split(","))
    except ValueError:
        window = ()
    if len(window) != 2 or not 0 <= window[0] <= window[1]:
        parser.error(f"--early-window must be FIRST,LAST with 0 <= FIRST <= LAST, got {args.early_window!r}")
    rng = random.Random(args.seed)
    t0 = time.perf_counter()
    report: dict = {"benchmark": "soak_rig", "parts": parts, "command": [os.path.basename(sys.executable),
                                                                        *sys.argv]}
    with tempfile.TemporaryDirectory() as root:
        if "faults" in parts:
            report["fault_soak"] = fault_soak(args.ticks, args.fault_rate, args.plant, args.seed, root)
        runs = []
        if "signals" in parts:
            kinds = ("SIGINT", "SIGTERM", "double SIGINT")
            for i in range(args.signal_runs):  # kinds cycle by 3, phases by 2: every pair is covered
                phase = ("start-up", "ticking")[i % 2]
                window_s = args.start_up_window if phase == "start-up" else args.tick_window
                runs.append(signal_run(kinds[i % 3], phase, rng.uniform(0.0, window_s), args.fault_rate,
                                       args.plant, args.seed + 1000 + i, root))
        if "early" in parts:
            report["early_signals"] = early_signals(args.early_sigint, args.early_sigterm, window,
                                                    args.early_ticks, args.seed, root)
    if "corruptions" in parts:
        report["corruptions"] = corruption_check(args.corruptions, args.seed)
    try:
        load = [round(x, 2) for x in os.getloadavg()]
    except OSError:
        load = None
    if "signals" in parts:
        report["signal_runs"] = _signal_summary(runs)
    report.update(wall_s=round(time.perf_counter() - t0, 1), load_average_end=load, cpu_count=os.cpu_count(),
                  uptime_end=_load()["uptime"])
    print(json.dumps(report, indent=2))
    return 0


def _signal_summary(runs: list[dict]) -> dict:
    """Part 2's counts."""
    return {
        "runs": len(runs),
        "signals": dict(collections.Counter(r["signal"] for r in runs)),
        "exit_codes": dict(collections.Counter(str(r["rc"]) for r in runs)),
        "runs_with_expected_exit_code": sum(r["rc"] == r["expected_rc"] for r in runs),
        "signalled_in_phase": dict(collections.Counter(r["phase"] for r in runs)),
        "stopped_before_the_first_tick": sum(r["in_start_up"] for r in runs),
        "ticks": sum(r["ticks"] for r in runs),
        "records_logged": sum(r["records"] for r in runs),
        "faults_injected_total": sum(r["injected"] for r in runs),
        "faults_detected_total": sum(r["detected"] for r in runs),
        "faults_handled": sum(r["handled"] for r in runs),
        "runs_vented": sum(r["vented"] for r in runs),
        "runs_with_complete_metadata": sum(r["complete_metadata"] for r in runs),
        "runs_with_traceback": sum(r["traceback"] for r in runs),
        "detail": runs,
    }


if __name__ == "__main__":
    raise SystemExit(main())

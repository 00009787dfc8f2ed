"""``jaxsoft rig``: run a controller (or collect data) on the real rig or on the virtual rig.

A ``jaxsoft`` subcommand module: ``HELP`` (one line), ``add_arguments(parser)`` and ``run(args) -> int``.
Register it in the ``jaxsoft.subcommands`` entry-point group as ``rig = "hw_bridge.cli"``.

Examples::

    jaxsoft rig --virtual --ticks 100                        # kinematics controller, circle, alpha0
    jaxsoft rig --virtual --robot beta3 --fault-rate 0.1 --log results/rig/faults
    jaxsoft rig --virtual --mode collect --ticks 2000 --log results/rig/data
    jaxsoft rig --tracker-port /dev/ttyUSB0 --valve-port /dev/ttyACM0 --rom marker.rom \\
        --calibration cal.json --controller hybrid --checkpoint ckpt --w 0.1
"""

from __future__ import annotations

import argparse
import json
import math
import os
import signal
import sys

from jaxsoft import CLIError, JaxsoftError

from ._errors import LogDirectoryError
from ._runlog import check_log_writable
from ._signals import StopSignals
from .session import CONTROLLERS, DEFAULT_FAULT_KINDS, SessionConfig, run_session

__all__ = ["HELP", "OWNS_STOP_SIGNALS", "add_arguments", "run"]

HELP = "run the controller on the real rig or the virtual rig"

#: ``run`` installs its own stop-signal handlers (:class:`StopSignals`), which take over a Ctrl-C / SIGTERM /
#: SIGHUP recorded while the command was loading: the dispatcher leaves the recording in place until then.
OWNS_STOP_SIGNALS = True

_ALL_KINDS = tuple(sorted(set(DEFAULT_FAULT_KINDS) | {"reset"}))


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Add the ``rig`` flags to ``parser``."""
    g = parser.add_argument_group("devices")
    g.add_argument("--virtual", action="store_true",
                   help="simulated Polaris + valve board backed by a simulated robot (accelerated clock)")
    g.add_argument("--robot", default="alpha0", help="robot name: the virtual rig's robot, and dataset metadata")
    g.add_argument("--tracker-port", help="serial port of the NDI Polaris (real rig)")
    g.add_argument("--valve-port", help="serial port of the valve board (real rig)")
    g.add_argument("--rom", action="append", default=[], help="tool definition .rom file (repeatable)")
    g.add_argument("--tracker-mode", choices=("TX", "BX"), default="TX", help="tracking reply format")
    g.add_argument("--no-tracker-reset", action="store_true",
                   help="skip the serial break before INIT (for a pty, or a tracker known to be at 9600 baud)")
    g.add_argument("--realtime", action="store_true", help="virtual rig in real time instead of accelerated")
    g = parser.add_argument_group("run")
    g.add_argument("--mode", choices=("track", "collect"), default="track",
                   help="track a trajectory, or collect a random-actuation dataset")
    g.add_argument("--ticks", type=int, default=400, help="control ticks (default 400)")
    g.add_argument("--rate", type=float, default=3.3, help="control rate in Hz (default 3.3)")
    g.add_argument("--controller", choices=CONTROLLERS, default="kinematics",
                   help="controller (lstm and hybrid need --checkpoint)")
    g.add_argument("--checkpoint", help="trained LSTM checkpoint")
    g.add_argument("--w", type=float, default=0.1, help="hybrid weight of the kinematics action (Eq. 5)")
    g.add_argument("--trajectory", default="circle",
                   help="targets: circle (default), or the paper's A / B (jaxsoft.trajectory), --ticks targets")
    g.add_argument("--seed", type=int, default=0, help="seed (random actuation, virtual rig noise and faults)")
    g.add_argument("--log", dest="log_dir", help="log directory (default results/rig/<UTC time>)")
    g.add_argument("--collect-max-delta", type=float, default=0.1,
                   help="bound on the change of each action between ticks when collecting")
    g = parser.add_argument_group("safety and calibration")
    g.add_argument("--hold-ticks", type=int, default=3,
                   help="K: ticks to hold the last action without a usable position before venting")
    g.add_argument("--max-missed-acks", type=int, default=2, help="ticks without a valve ACK before venting")
    g.add_argument("--max-delta", type=float, default=0.5, help="largest action change per tick (rate limit)")
    g.add_argument("--envelope", default="-60,60,-60,60", metavar="XMIN,XMAX,YMIN,YMAX",
                   help="working envelope in the robot plane, mm: a position outside it is a held tick "
                        "(default -60,60,-60,60)")
    g.add_argument("--envelope-off-plane", type=float, default=50.0, metavar="MM",
                   help="largest distance from the robot plane inside the envelope, mm (default 50)")
    g.add_argument("--calibration", dest="calibration_file", help="tracker-to-robot calibration JSON file")
    g.add_argument("--calibrate", action="store_true",
                   help="run the calibration routine first (saved as calibration.json in the log directory)")
    g = parser.add_argument_group("fault injection (virtual rig)")
    g.add_argument("--fault-rate", type=float, default=0.0, help="probability of a fault per reply, in [0, 1]")
    g.add_argument("--fault-kinds", default=",".join(DEFAULT_FAULT_KINDS),
                   help=f"comma-separated subset of {','.join(_ALL_KINDS)}")
    g.add_argument("--unplug", choices=("tracker", "valve"), help="make a device disappear ...")
    g.add_argument("--unplug-at", type=int, default=10, help="... after this many requests (default 10)")
    g.add_argument("--fsync", choices=("async", "sync", "none"), default="async",
                   help="log durability: fsync in a background thread after each tick (async, default), "
                        "inside the tick (sync), or flush only (none)")
    g.add_argument("--no-fsync", action="store_true", help="same as --fsync none")


def _config(args: argparse.Namespace) -> SessionConfig:
    if args.ticks < 1:
        raise CLIError(f"--ticks must be >= 1, got {args.ticks}")
    if not 0.1 <= args.rate <= 200:
        raise CLIError(f"--rate must be in [0.1, 200] Hz, got {args.rate}")
    if not 0.0 <= args.fault_rate <= 1.0:
        raise CLIError(f"--fault-rate must be in [0, 1], got {args.fault_rate}")
    if not 0.0 <= args.w <= 1.0:
        raise CLIError(f"--w must be in [0, 1], got {args.w}")
    kinds = tuple(k for k in args.fault_kinds.split(",") if k)
    unknown = sorted(set(kinds) - set(_ALL_KINDS))
    if unknown:
        raise CLIError(f"--fault-kinds: unknown {unknown}; allowed: {', '.join(_ALL_KINDS)}")
    try:
        envelope = tuple(float(v) for v in args.envelope.split(","))
    except ValueError:
        envelope = ()
    if len(envelope) != 4 or not all(map(math.isfinite, envelope)) \
            or not (envelope[0] < envelope[1] and envelope[2] < envelope[3]):
        raise CLIError(f"--envelope must be four finite numbers XMIN,XMAX,YMIN,YMAX (mm) with min < max, "
                       f"got {args.envelope!r}")
    if not (math.isfinite(args.envelope_off_plane) and args.envelope_off_plane > 0):
        raise CLIError(f"--envelope-off-plane must be > 0 mm, got {args.envelope_off_plane}")
    if args.unplug_at < 0:
        raise CLIError(f"--unplug-at must be >= 0 (requests before the device vanishes), got {args.unplug_at}")
    if not args.virtual and (args.fault_rate or args.unplug):
        raise CLIError("--fault-rate and --unplug need --virtual")
    if not args.virtual and not (args.tracker_port and args.valve_port and args.rom):
        raise CLIError("give --virtual, or --tracker-port, --valve-port and --rom for the real rig")
    if args.mode == "track" and args.controller != "kinematics" and not args.checkpoint:
        raise CLIError(f"--controller {args.controller} needs --checkpoint")
    return SessionConfig(
        virtual=args.virtual, robot=args.robot, ticks=args.ticks, rate_hz=args.rate, mode=args.mode,
        controller=args.controller, checkpoint=args.checkpoint, w=args.w, trajectory=args.trajectory,
        fault_rate=args.fault_rate, fault_kinds=kinds, unplug=(args.unplug, args.unplug_at) if args.unplug else None,
        log_dir=args.log_dir, seed=args.seed, realtime=args.realtime, calibrate=args.calibrate,
        calibration_file=args.calibration_file, hold_ticks=args.hold_ticks, max_missed_acks=args.max_missed_acks,
        max_delta=args.max_delta, collect_max_delta=args.collect_max_delta, tracker_mode=args.tracker_mode,
        tracker_port=args.tracker_port, valve_port=args.valve_port, roms=tuple(args.rom), tracker_reset=not args.no_tracker_reset,
        fsync="none" if args.no_fsync else args.fsync, envelope_mm=envelope,
        envelope_off_plane_mm=args.envelope_off_plane,
    )


def _check_log_location(log_dir: str | None) -> None:
    """Refuse, before any work, a log folder that cannot be created or written (one line, exit 2); the
    default one (``results/rig/<UTC time>``) is checked under the current folder."""
    try:
        check_log_writable(os.path.join("results", "rig") if log_dir is None else log_dir, "--log")
    except LogDirectoryError as exc:
        raise CLIError(str(exc)) from None


def run(args: argparse.Namespace) -> int:
    """Run the session; print its JSON summary. Exit 0 completed, 3 safety stop, 2 user error, and
    128 + the signal number after a stop signal (130 SIGINT, 143 SIGTERM, 129 SIGHUP), always vented and
    logged first."""
    # Installed first, before any flag is checked or any port touched; held until the summary is printed.
    # After a stop signal, repeated ones are ignored while the process exits: they can neither cut the
    # output short nor turn a vented, logged stop into a kill.
    with StopSignals(ignore_after_stop=True) as stop:
        if stop.requested:  # a Ctrl-C / SIGTERM while jaxsoft was loading: no run at all
            print(f"jaxsoft rig: interrupted by {stop.signal_name} before the run started; no device was "
                  f"opened and nothing was logged", file=sys.stderr, flush=True)
            return 128 + stop.received[0]
        cfg = _config(args)
        _check_log_location(args.log_dir)
        try:
            summary = run_session(cfg, stop=stop)
        except (ValueError, JaxsoftError, OSError) as exc:  # JaxsoftError covers HardwareError too
            raise CLIError(str(exc)) from None
        stop.announce_repeats = False  # the shutdown is over: the reason below is the last line
        print(json.dumps(summary, indent=2), flush=True)
        if summary["status"] == "interrupted":
            print(f"jaxsoft rig: {summary['reason']}", file=sys.stderr, flush=True)
            return 128 + signal.Signals[summary["signal"]].value
        if summary["status"] != "completed":
            print(f"jaxsoft rig: stopped: {summary['reason']}", file=sys.stderr, flush=True)
            return 3
        return 0

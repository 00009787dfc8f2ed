"""The rig loop: a fixed-rate tick that reads the tracker, calls the controller, and drives the valves.

Each tick (period ``1 / rate_hz`` s, scheduled at ``t0 + k * period``):

1. read one tracking frame (TX or BX) and map the marker into the robot plane (mm);
2. if the frame is good, call the policy (the compiled controller step through
   :class:`jaxsoft.HostController`, or the next random action when collecting data);
   if not (missing marker, out of volume, bad CRC, time-out, stale frame number), hold the last
   safe action; after more than ``hold_ticks`` such ticks in a row, vent and stop;
3. sanitise: a non-finite action is replaced by the last safe one, then clip to [-1, 1] and
   limit the change per tick to ``max_delta``;
4. send the chamber set-points and check the ACK (the applied pressures); ``max_missed_acks``
   ticks in a row without a valid ACK -> vent and stop (the firmware watchdog is the backstop);
5. append one JSON record to ``ticks.jsonl``, flushed before the next tick (fsync'ed by a
   background thread; see :class:`RunLog`).

Any serial error, unplugged device, stop signal or exception vents every chamber before the loop returns
or re-raises. A stop signal (SIGINT / Ctrl-C, SIGTERM, SIGHUP; see :mod:`hw_bridge._signals`) is checked
at the start of every tick: the tick in flight is logged with the stop reason, and repeated signals cannot
cut the shutdown (vent, log) short. ``metadata.json`` beside the log holds the configuration, versions
and a summary.
"""

from __future__ import annotations

import dataclasses
import time
from collections.abc import Callable
from typing import Any

import numpy as np
import serial

from ._calibration import PlaneCalibration
from ._clock import RealClock
from ._errors import NDIProtocolError, NDIReplyError, NDIResetError, RigSafetyStop, ValveProtocolError
from ._policies import CollectPolicy, TrackingPolicy, sanitize_action
from ._records import DatasetRecorder, dataset_from_log, tracking_error
from ._rig_config import RigConfig, RigResult
from ._runlog import RunLog, read_log
from ._signals import StopSignals
from .ndi import NDIClient
from .valve import FLAG_WATCHDOG, ValveBoardClient, action_to_pressures, pressures_to_action

# The policies, the log and the record helpers live in their own modules; they are re-exported here,
# where the loop that uses them lives, so ``from hw_bridge.rig import RunLog`` keeps working.
__all__ = [
    "CollectPolicy",
    "DatasetRecorder",
    "RigConfig",
    "RigResult",
    "RunLog",
    "TrackingPolicy",
    "dataset_from_log",
    "read_log",
    "require_completed",
    "run_rig",
    "sanitize_action",
    "tracking_error",
]


class _Stop(Exception):
    """Ends the loop from inside a tick: ``status`` ("safety_stop") and ``reason`` go into the result."""

    def __init__(self, status: str, reason: str):
        super().__init__(reason)
        self.status, self.reason = status, reason


@dataclasses.dataclass
class _Loop:
    """What the loop carries from tick to tick and what the result reports (host side, plain Python)."""

    period_s: float
    last_safe: np.ndarray
    handle: int | None
    t0: float = 0.0
    ticks_run: int = 0
    bad_ticks: int = 0  # consecutive ticks without a usable position
    lost_replies: int = 0  # consecutive ticks whose tracker reply was missing or unreadable
    missed_acks: int = 0  # consecutive ticks without a valid valve ACK
    last_frame: int | None = None
    faults: dict[str, int] = dataclasses.field(default_factory=dict)
    handled: int = 0
    latencies: list[float] = dataclasses.field(default_factory=list)
    lateness: list[float] = dataclasses.field(default_factory=list)
    misses: int = 0  # ticks that ended after their deadline (scheduled start + one period)
    reanchors: int = 0  # ticks that started more than a period late (the schedule was shifted)
    record: dict[str, Any] | None = None  # the tick in flight, until it is logged
    status: str = "completed"
    reason: str = ""
    signal: str | None = None
    signal_unix_s: float | None = None  # when the stop signal arrived (time.time())

    def finish_record(self, log: RunLog | None, on_tick: Callable[[dict], None] | None) -> None:
        """Count the tick's faults, log it and pass it to ``on_tick``; no-op when no tick is in flight."""
        record, self.record = self.record, None
        if record is None:
            return
        for kind in record["faults"]:
            self.faults[kind] = self.faults.get(kind, 0) + 1
        if log is not None:
            log.append(record)
        if on_tick is not None:
            on_tick(record)


def _wait_until(clock, t_s: float, stop: StopSignals) -> None:
    """Sleep until ``t_s``, waking at least every 50 ms on a real clock to see a stop request."""
    if getattr(clock, "virtual", False):
        clock.sleep_until(t_s)
        return
    while not stop.requested and clock.now() < t_s:
        clock.sleep_until(min(t_s, clock.now() + 0.05))


def _start_tick(clock, loop: _Loop, tick: int, stop: StopSignals) -> float:
    """Wait for the tick's slot (``t0 + tick * period``; re-anchor the schedule after a lost period) and
    start its record (``loop.record``); return the scheduled start time, s.

    Raises:
        _Stop: a stop signal has arrived; this tick's record carries the stop reason.
    """
    t_sched = loop.t0 + tick * loop.period_s
    _wait_until(clock, t_sched, stop)
    t_start = clock.now()
    late = max(t_start - t_sched, 0.0) if stop.requested else t_start - t_sched  # a stop may end the wait early
    if late > loop.period_s and not stop.requested:  # a lost period: re-anchor, do not burst to catch up
        loop.reanchors += 1
        loop.t0 += late
        t_sched = t_start
    loop.lateness.append(late)
    loop.ticks_run = tick + 1
    loop.record = {"tick": tick, "t_s": t_start, "lateness_s": late, "faults": []}
    if stop.requested:
        loop.signal = stop.signal_name
        loop.signal_unix_s = stop.received_unix_s[0] if getattr(stop, "received_unix_s", None) else None
        raise _Stop("interrupted", f"interrupted by {stop.signal_name} at tick {tick}; vented")
    return t_sched


def _read_position(tracker: NDIClient, calibration: PlaneCalibration, config: RigConfig, loop: _Loop,
                   record: dict) -> np.ndarray | None:
    """Read one frame; return the robot-plane position (2,) mm, or None (the fault is in the record).

    A tracker RESET is recognised when the RESET reply is read, or when a garbled reply or a run of lost
    replies makes the host ask at 9600 baud (:meth:`NDIClient.probe_reset`) and the tracker answers there.

    Raises:
        _Stop: the tracker was reset.
    """
    position = raw = None
    try:
        frame = tracker.read_frame(config.tracker_mode)
        if loop.handle is None and frame.tools:
            loop.handle = frame.tools[0].handle
        tool = frame.tool(-1 if loop.handle is None else loop.handle)
        record["frame_number"] = tool.frame_number
        if tool.frame_number is not None:
            record["frame_time_s"] = tool.frame_number / 60.0  # the tracker's own 60 Hz clock
        record["tool_status"] = tool.status
        if tool.partially_out_of_volume:
            record["partially_out_of_volume"] = True  # still used: the position is valid
        if tool.status != "VALID":
            record["faults"].append("marker_missing")
        elif tool.out_of_volume:
            record["faults"].append("out_of_volume")
        elif loop.last_frame is not None and tool.frame_number is not None and tool.frame_number <= loop.last_frame:
            record["faults"].append("stale_frame")
        else:
            loop.last_frame = tool.frame_number
            raw = np.asarray(tool.position_mm, float)
            position = calibration.to_robot(raw)
            outside = _outside(raw, position, calibration, config)
            if outside is not None:
                record["faults"].append(outside)
                record["rejected_mm"], record["rejected_position_mm"] = raw, position
                raw = position = None
        loop.lost_replies = 0
    except NDIResetError as exc:
        _stop_on_reset(loop, record, str(exc))
    except NDIProtocolError as exc:
        record["tracker_error"] = str(exc)
        lost = not isinstance(exc, NDIReplyError)  # no valid reply at all (an ERRORxx is one)
        loop.lost_replies = loop.lost_replies + 1 if lost else 0
        if lost and (tracker.reply_garbled or loop.lost_replies >= config.reset_probe_after) \
                and tracker.probe_reset():
            _stop_on_reset(loop, record, f"seen at 9600 baud after: {exc}")
        record["faults"].append("tracker_" + type(exc).__name__)
    record["raw_mm"] = raw
    record["position_mm"] = position
    return position


def _outside(raw_mm: np.ndarray, position_mm: np.ndarray, calibration: PlaneCalibration,
             config: RigConfig) -> str | None:
    """Why a valid, finite tracker position cannot be the robot's tip, or None: "outside_tracker_volume"
    (not inside the tracker's measurement volume) or "outside_envelope" (the rig's working envelope)."""
    if any(not lo <= v <= hi for v, (lo, hi) in zip(raw_mm, config.tracker_volume_mm, strict=True)):
        return "outside_tracker_volume"
    x0, x1, y0, y1 = config.envelope_mm
    if not (x0 <= position_mm[0] <= x1 and y0 <= position_mm[1] <= y1) \
            or abs(calibration.off_plane_mm(raw_mm)) > config.envelope_off_plane_mm:
        return "outside_envelope"
    return None


def _stop_on_reset(loop: _Loop, record: dict, detail: str):
    """The tracker was reset (a break or a power blip): it is back at 9600 baud, untracked. Vent and stop.

    Raises:
        _Stop: always.
    """
    record["faults"].append("tracker_reset")
    loop.handled += 1
    raise _Stop("safety_stop", f"tracker reset at tick {record['tick']} ({detail}); vented; restart the run")


def _propose(policy, position: np.ndarray | None, config: RigConfig, loop: _Loop, record: dict) -> Any:
    """The policy's action for a usable position; otherwise hold the last safe action.

    Raises:
        _Stop: more than ``hold_ticks`` ticks in a row without a usable position.
    """
    if position is not None:
        loop.bad_ticks = 0
        t_c = time.perf_counter()
        proposed, extras = policy.act(record["tick"], position)
        measured = getattr(policy, "last_latency_s", None)
        loop.latencies.append(time.perf_counter() - t_c if measured is None else measured)
        record["controller_latency_s"] = loop.latencies[-1]
        record["proposed_action"] = proposed
        if extras:
            record["controllers"] = extras
        return proposed
    _count_bad_tick(config, loop, record)
    return loop.last_safe


def _count_bad_tick(config: RigConfig, loop: _Loop, record: dict) -> None:
    """A tick without a usable position (its faults are in the record): count it as held.

    Raises:
        _Stop: more than ``hold_ticks`` such ticks in a row.
    """
    loop.bad_ticks += 1
    loop.handled += len(record["faults"])
    if loop.bad_ticks > config.hold_ticks:
        raise _Stop("safety_stop", f"no usable marker position for {loop.bad_ticks} ticks in a row (limit "
                                   f"{config.hold_ticks}) at tick {record['tick']}, last fault "
                                   f"{record['faults'][-1]}; vented")
    record["held"] = True


def _sanitise(proposed: Any, config: RigConfig, loop: _Loop, record: dict) -> np.ndarray:
    """Finite, in [-1, 1], rate-limited; return the chamber set-points (4,) bar."""
    action, notes = sanitize_action(proposed, loop.last_safe, config.max_delta)
    if "nonfinite" in notes:
        record["faults"].append("controller_nonfinite")
        loop.handled += 1
    record["sanitize"] = notes
    record["action"] = action
    pressures = action_to_pressures(action)
    record["setpoints_mbar"] = [int(v) for v in np.rint(pressures * 1000)]
    return pressures


def _drive_valves(valves: ValveBoardClient, policy, pressures: np.ndarray, config: RigConfig, loop: _Loop,
                  record: dict) -> None:
    """Send the set-points and check the ACK (the client retries once within the tick); tell the policy
    (if any: None when the caller of a host plant is the policy) the action really applied.

    Raises:
        _Stop: ``max_missed_acks`` ticks in a row without a valid ACK.
    """
    try:
        ack = valves.set_pressures(pressures)
    except ValveProtocolError as exc:
        loop.missed_acks += 1
        record["faults"] += ["valve_bad_ack"] * len(valves.last_errors)
        record["valve_errors"] = valves.last_errors
        record["ack_ok"] = False
        loop.handled += len(valves.last_errors)
        if loop.missed_acks >= config.max_missed_acks:
            raise _Stop("safety_stop", f"no valid valve ACK for {loop.missed_acks} ticks in a row at tick "
                                       f"{record['tick']} ({exc}); vented") from None
        return
    loop.missed_acks = 0
    if valves.last_errors:  # recovered by a retry
        record["faults"] += ["valve_bad_ack"] * len(valves.last_errors)
        record["valve_errors"] = valves.last_errors
        loop.handled += len(valves.last_errors)
    record["ack_ok"] = True
    record["applied_mbar"] = list(ack.applied_mbar)
    record["ack_flags"] = ack.flags
    applied = pressures_to_action(ack.applied_bar)
    record["applied_action"] = applied
    loop.last_safe = applied
    if policy is not None:
        policy.applied(applied)
        if getattr(policy, "last_observe_s", None) is not None:
            record["observe_latency_s"] = policy.last_observe_s
    if ack.flags & FLAG_WATCHDOG:
        record["faults"].append("valve_watchdog_vented")


def _run_ticks(tracker: NDIClient, valves: ValveBoardClient, policy, ticks: int, calibration: PlaneCalibration,
               config: RigConfig, clock, loop: _Loop, log: RunLog | None, on_tick, stop: StopSignals) -> None:
    """Configure and vent the valve board, then run the ticks; raises :class:`_Stop` to end early."""
    valves.configure(loop.period_s)
    loop.last_safe = pressures_to_action(valves.vent().applied_bar)
    loop.t0 = clock.now()
    for tick in range(ticks):
        t_sched = _start_tick(clock, loop, tick, stop)
        record = loop.record
        position = _read_position(tracker, calibration, config, loop, record)
        record["target_mm"] = policy.target(tick)
        proposed = _propose(policy, position, config, loop, record)
        pressures = _sanitise(proposed, config, loop, record)
        _drive_valves(valves, policy, pressures, config, loop, record)
        _end_tick(clock, loop, t_sched)
        loop.finish_record(log, on_tick)


def _end_tick(clock, loop: _Loop, t_sched: float) -> None:
    """Record the tick's duration and whether it ended after its deadline (scheduled start + one period)."""
    t_end = clock.now()
    loop.record["tick_duration_s"] = t_end - loop.record["t_s"]
    if t_end > t_sched + loop.period_s:
        loop.misses += 1
        loop.record["deadline_missed"] = True


def _vent_for_stop(valves: ValveBoardClient, reason: str) -> tuple[str, bool, list[int] | None]:
    """Vent (retrying, never raising) at the end of a run; return (the reason, amended when the vent was
    not acknowledged, whether it was, the applied mbar the board reported)."""
    vented, final_mbar, vent_error = valves.try_vent()
    if not vented:
        reason = reason.replace("; vented", "") + (
            f"; VENT NOT ACKNOWLEDGED ({vent_error}): the firmware watchdog vents within 3 periods")
    return reason, vented, final_mbar


def _shut_down(tracker: NDIClient, valves: ValveBoardClient, loop: _Loop, log: RunLog | None,
               on_tick) -> RigResult:
    """Vent, log the tick in flight with the stop reason, stop the tracker, close the log; return the result."""
    loop.reason, vented, final_mbar = _vent_for_stop(valves, loop.reason)
    if loop.record is not None:
        loop.record["stop"] = loop.reason
        loop.finish_record(log, on_tick)
    tracker.close()
    result = RigResult(loop.status, loop.reason, loop.ticks_run, log.records if log else 0, loop.faults,
                       loop.handled, final_mbar, vented, log.directory if log else None, loop.latencies,
                       loop.lateness, loop.misses, loop.reanchors, loop.signal)
    if log is not None:
        log.close({"status": loop.status, "reason": loop.reason, "ticks": loop.ticks_run, "records": log.records,
                   "faults": loop.faults, "faults_handled": loop.handled, "final_valve_mbar": final_mbar,
                   "vented": vented, "deadline_misses": loop.misses, "schedule_reanchors": loop.reanchors,
                   "signal": loop.signal, "signal_unix_s": loop.signal_unix_s})
        result.records = log.records
    return result


def run_rig(tracker: NDIClient, valves: ValveBoardClient, policy, *, ticks: int,
            calibration: PlaneCalibration, config: RigConfig | None = None, clock=None,
            log: RunLog | None = None, on_tick: Callable[[dict], None] | None = None,
            stop: StopSignals | None = None) -> RigResult:
    """Run the tick loop for ``ticks`` ticks; the tracker must already be tracking.

    Args:
        tracker: a started :class:`NDIClient`.
        valves: a :class:`ValveBoardClient` (configured here with the control period).
        policy: a :class:`TrackingPolicy` or :class:`CollectPolicy`.
        ticks: number of control ticks.
        calibration: tracker -> robot-plane map.
        config: loop configuration (default: ``RigConfig()``).
        clock: ``now()`` / ``sleep_until(t)`` (default: real time).
        log: where records go (None: not logged, e.g. in a benchmark).
        on_tick: called with each record after it is logged (tests, progress displays).
        stop: an active :class:`StopSignals` (the session's); None: the loop installs its own for the run.

    Returns:
        A :class:`RigResult`. Safety stops and stop signals are returned (status "safety_stop" or
        "interrupted", after venting); a KeyboardInterrupt or another exception raised by the policy or a
        callback is re-raised after venting and logging.
    """
    if stop is None:
        with StopSignals() as own:
            return run_rig(tracker, valves, policy, ticks=ticks, calibration=calibration, config=config,
                           clock=clock, log=log, on_tick=on_tick, stop=own)
    clock = RealClock() if clock is None else clock
    config = RigConfig() if config is None else config
    loop = _Loop(period_s=config.period_s, last_safe=np.zeros(2), handle=config.handle, reason=f"ran {ticks} ticks")
    pending_exc: BaseException | None = None
    try:
        _run_ticks(tracker, valves, policy, ticks, calibration, config, clock, loop, log, on_tick, stop)
    except _Stop as halt:
        loop.status, loop.reason = halt.status, halt.reason
    except (serial.SerialException, OSError) as exc:
        if loop.record is not None:
            loop.record["faults"].append("serial_error")
            loop.record["serial_error"] = str(exc)
        loop.handled += 1
        loop.status, loop.reason = "safety_stop", f"serial error at tick {loop.ticks_run - 1}: {exc}; vented"
    except KeyboardInterrupt as exc:  # raised by code (a policy, a callback), not by a signal
        loop.status, loop.reason = "interrupted", f"interrupted (KeyboardInterrupt) at tick {loop.ticks_run - 1}; vented"
        pending_exc = exc
    except Exception as exc:  # noqa: BLE001 - vent on anything, then re-raise
        loop.status, loop.reason = "error", f"{type(exc).__name__} at tick {loop.ticks_run - 1}: {exc}; vented"
        pending_exc = exc
    finally:
        result = _shut_down(tracker, valves, loop, log, on_tick)
    if pending_exc is not None:
        raise pending_exc
    return result


def require_completed(result: RigResult) -> RigResult:
    """Raise :class:`RigSafetyStop` unless ``result.status == "completed"``."""
    if result.status != "completed":
        raise RigSafetyStop(result.reason)
    return result

"""Library side of ``jaxsoft rig``: build the controller, the targets and the devices, run, summarise.

The CLI (:mod:`hw_bridge.cli`) only parses flags and calls :func:`run_session`; tests and the
benchmark call the same functions.
"""

from __future__ import annotations

import dataclasses
import datetime
import os
from collections.abc import Callable
from typing import Any

import numpy as np

from ._calibration import PlaneCalibration
from ._devices import _Devices, _read_roms, open_and_calibrate
from ._runlog import check_log_dir, new_log_dir
from ._signals import RunInterrupted, StopSignals
from .rig import CollectPolicy, DatasetRecorder, RigConfig, RigResult, RunLog, TrackingPolicy, run_rig
from .virtual import TRACKER_FAULTS, VALVE_FAULTS

__all__ = [
    "SessionConfig",
    "build_controller",
    "circle_trajectory",
    "make_targets",
    "percentiles_ms",
    "run_session",
    "timeouts_for",
]

#: The controllers the rig runs (names of jaxsoft's controller registry).
CONTROLLERS = ("kinematics", "lstm", "hybrid")
DEFAULT_FAULT_KINDS = tuple(sorted(set(TRACKER_FAULTS) | set(VALVE_FAULTS)))


@dataclasses.dataclass
class SessionConfig:
    """Everything one ``jaxsoft rig`` run needs (see ``jaxsoft rig --help`` for each field)."""

    virtual: bool = True
    robot: str = "alpha0"
    ticks: int = 400
    rate_hz: float = 3.3
    mode: str = "track"  # or "collect"
    controller: str = "kinematics"
    checkpoint: str | None = None
    w: float = 0.1
    trajectory: str = "circle"
    fault_rate: float = 0.0
    fault_kinds: tuple[str, ...] = DEFAULT_FAULT_KINDS
    unplug: tuple[str, int] | None = None
    log_dir: str | None = None
    seed: int = 0
    realtime: bool = False
    calibrate: bool = False
    calibration_file: str | None = None
    hold_ticks: int = 3
    max_missed_acks: int = 2
    max_delta: float = 0.5
    collect_max_delta: float = 0.1
    tracker_mode: str = "TX"
    tracker_port: str | None = None
    valve_port: str | None = None
    roms: tuple[str, ...] = ()
    tracker_reset: bool = True  # serial break before INIT (False: a pty or a tracker already at 9600)
    fsync: bool | str = "async"  # "async", "sync" or "none" (True = "sync", False = "none")
    envelope_mm: tuple[float, float, float, float] = (-60.0, 60.0, -60.0, 60.0)  # robot plane, mm
    envelope_off_plane_mm: float = 50.0


def circle_trajectory(n_targets: int, radius_mm: float = 15.0, center_mm=(0.0, 0.0)) -> np.ndarray:
    """One circle of ``n_targets`` targets (mm), starting at angle 0, counter-clockwise."""
    t = np.linspace(0.0, 2.0 * np.pi, n_targets, endpoint=False)
    return np.stack([center_mm[0] + radius_mm * np.cos(t), center_mm[1] + radius_mm * np.sin(t)], axis=1)


def make_targets(name: str, n_targets: int) -> np.ndarray:
    """Targets (n_targets, 2) mm: "circle", or the paper's trajectories "A" / "B" from the core library.

    Raises:
        ValueError: an unknown trajectory name (the message lists the available ones).
    """
    if name == "circle":
        return circle_trajectory(n_targets)
    import jaxsoft

    names = ("circle",) + tuple(jaxsoft.TRAJECTORY_NAMES)
    if name not in names:
        raise ValueError(f"unknown trajectory {name!r}; available: {', '.join(names)}")
    return np.asarray(jaxsoft.trajectory(name, n_targets), float)


def _load_checkpoint(path: str):
    """Return (LSTMConfig, LSTMParams, extra dict) from a checkpoint written by the trainer.

    Raises:
        CheckpointError: a missing or corrupt file (from :func:`jaxsoft.load_checkpoint`).
    """
    from jaxsoft import load_checkpoint

    return load_checkpoint(path)


def build_controller(kind: str, *, checkpoint: str | None = None, w: float = 0.1):
    """Build the host controller the simulator also runs.

    Returns:
        (host, description, probe): ``host`` a :class:`jaxsoft.HostController`;
        ``description`` a dict for the run metadata; ``probe`` None or a
        :func:`hybrid_probe` giving each sub-controller's action (for the log).

    Raises:
        ValueError: unknown kind, or a checkpoint missing for "lstm" / "hybrid".
    """
    from jaxsoft import WORKSPACE_MM, BuildSpec, HostController
    from jaxsoft import build_controller as build

    if kind not in CONTROLLERS:
        raise ValueError(f"controller must be one of {CONTROLLERS}, got {kind!r}")
    spec = BuildSpec(pos_scale=WORKSPACE_MM / 2, w=w)  # the rig's robot is the paper's (60.94 mm square)
    if kind == "kinematics":
        return HostController(*build(kind, spec)), {"controller": "kinematics"}, None
    if checkpoint is None:
        raise ValueError(f"controller {kind!r} needs --checkpoint (a trained LSTM)")
    config, lstm_params, extra = _load_checkpoint(checkpoint)
    desc = {"controller": kind, "checkpoint": os.fspath(checkpoint), "lstm_config": dataclasses.asdict(config),
            "checkpoint_extra": extra}
    ctrl, params = build(kind, dataclasses.replace(spec, network=(config, lstm_params)))
    if kind == "lstm":
        return HostController(ctrl, params), desc, None
    desc["w"] = w
    return HostController(ctrl, params), desc, hybrid_probe(ctrl, params)


def hybrid_probe(hybrid, params):
    """A ``(state_before, obs, target) -> dict`` giving the LSTM's and the kinematics controller's own
    actions at a tick (Eq. 5's ``a_LSTM`` and ``a_K``), for the log. It evaluates the same pure
    sub-controller steps on the state from before the tick; the rig's state is not touched."""
    import jax

    @jax.jit
    def parts(state, obs, target):
        _, a_off = hybrid.offline.step(params.offline, state.offline, obs, target)
        _, a_on = hybrid.online.step(params.online, state.online, obs, target)
        return a_off, a_on

    def probe(state, obs, target) -> dict:
        a_off, a_on = parts(state, np.asarray(obs, np.float32), np.asarray(target, np.float32))
        return {"lstm": np.asarray(a_off, float), "kinematics": np.asarray(a_on, float)}

    return probe


def timeouts_for(period_s: float) -> tuple[float, float]:
    """(tracker, valve) reply time-outs in s for a control period: short enough that a time-out plus
    one valve retry fits in the period."""
    return min(0.1, 0.45 * period_s), min(0.05, 0.2 * period_s)


def percentiles_ms(values, qs=(50, 99)) -> dict[str, float | None]:
    """{"p50": ..., "p99": ...} of ``values`` (s) in ms; None when empty."""
    arr = np.asarray(values, float) * 1e3
    return {f"p{q}": (float(np.percentile(arr, q)) if arr.size else None) for q in qs}


def _virtual_plant(robot: str, period_s: float):
    from jaxsoft import FourChamberRobot, named_robot

    return FourChamberRobot(period_s=period_s), named_robot(robot)


def run_session(cfg: SessionConfig, *, plant=None, params=None, host=None,
                on_tick: Callable[[dict], None] | None = None, stop: StopSignals | None = None) -> dict:
    """Run one rig session (virtual or real) and return its summary (JSON-ready dict).

    For the whole session, SIGINT (Ctrl-C), SIGTERM and SIGHUP only request a stop (``stop``, or the
    session's own :class:`StopSignals`): start-up checks it between its steps (never inside a compile),
    the loop at every tick. Either way the valves are vented, the log is closed and the summary says
    ``status: "interrupted"`` with the signal's name; further signals cannot cut that short.

    Args:
        cfg: the session configuration.
        plant, params: override the virtual rig's plant (default: the core four-chamber robot
            ``cfg.robot`` at the control period).
        host: a ready :class:`jaxsoft.HostController` to use instead of building ``cfg.controller``
            (e.g. the benchmark's untrained LSTM).
        on_tick: extra per-tick callback.
        stop: an active :class:`StopSignals` (e.g. the CLI's, held until the summary is printed).

    Raises:
        ValueError / HardwareError: bad configuration (e.g. a log folder that is not empty) or a device
            that cannot be started (after the log is closed with status "error").
    """
    if stop is None:
        with StopSignals() as own:
            return run_session(cfg, plant=plant, params=params, host=host, on_tick=on_tick, stop=own)
    if stop.requested:  # e.g. a Ctrl-C while the command was loading: no run at all
        return _not_started(stop, "before the run started")
    rig_config = _check_config(cfg, plant)
    if cfg.log_dir:
        check_log_dir(cfg.log_dir)  # before anything is built: one folder, one run
    # the policy first: a bad checkpoint or trajectory fails before any device is touched
    policy, host, desc = _build_policy(cfg, host)
    if stop.requested:
        return _not_started(stop, "while the controller was built, before any device was opened")
    timeouts = timeouts_for(rig_config.period_s)
    log_dir = cfg.log_dir or new_log_dir(os.path.join("results", "rig"),
                                         datetime.datetime.now(datetime.UTC).strftime("%Y%m%dT%H%M%SZ"))
    log = RunLog(log_dir, {  # before the devices: every run that touches them leaves a complete log
        "command": "jaxsoft rig",
        "config": dataclasses.asdict(cfg),
        "rig_config": dataclasses.asdict(rig_config),
        "policy": desc,
        "tracker_timeout_s": timeouts[0],
        "valve_timeout_s": timeouts[1],
    }, fsync=cfg.fsync)
    devices = _Devices()
    try:
        try:
            calibration = _start_up(cfg, plant, params, host, desc, rig_config, timeouts, log, devices, stop)
        except RunInterrupted as exc:
            result = _end_before_first_tick(devices, log, "interrupted", f"{exc}, before the first tick; vented",
                                            exc.signal_name, stop)
            return summarise(result, rig=devices.rig, host=host, period_s=rig_config.period_s)
        except BaseException as exc:
            _end_before_first_tick(devices, log, "error", f"{type(exc).__name__} during start-up: {exc}; vented")
            raise
        return _run_loop(cfg, policy, host, rig_config, calibration, log, devices, on_tick, stop)
    finally:
        devices.close_ports()


def _not_started(stop: StopSignals, when: str) -> dict:
    """The summary of a run that a stop signal ended before it opened its log or any device: nothing to
    vent, nothing logged."""
    reason = f"interrupted by {stop.signal_name} {when}; no device was opened and nothing was logged"
    result = RigResult("interrupted", reason, 0, 0, {}, 0, None, False, None, signal=stop.signal_name)
    summary = summarise(result)
    summary["devices_opened"] = False
    return summary


def _check_config(cfg: SessionConfig, plant) -> RigConfig:
    """Check what the loop's own configuration does not, before any device or log folder is touched;
    return the loop configuration."""
    rig_config = RigConfig(rate_hz=cfg.rate_hz, hold_ticks=cfg.hold_ticks, max_missed_acks=cfg.max_missed_acks,
                           max_delta=cfg.max_delta, tracker_mode=cfg.tracker_mode, envelope_mm=cfg.envelope_mm,
                           envelope_off_plane_mm=cfg.envelope_off_plane_mm)
    if cfg.mode not in ("track", "collect"):
        raise ValueError(f"mode must be 'track' or 'collect', got {cfg.mode!r}")
    if cfg.ticks < 1:
        raise ValueError(f"ticks must be >= 1, got {cfg.ticks}")
    if not cfg.virtual:
        if not (cfg.tracker_port and cfg.valve_port and cfg.roms):
            raise ValueError("the real rig needs --tracker-port, --valve-port and at least one --rom")
        if not (cfg.calibration_file or cfg.calibrate):
            raise ValueError("the real rig needs --calibration FILE or --calibrate")
        _read_roms(cfg)
    if cfg.calibration_file:
        PlaneCalibration.load(cfg.calibration_file)  # a missing or corrupt file fails here, not after start-up
    if cfg.virtual and plant is None:
        from jaxsoft import ROBOT_NAMES, UnknownRobotError

        if cfg.robot not in ROBOT_NAMES:
            raise UnknownRobotError(f"unknown robot {cfg.robot!r}; known robots: {', '.join(ROBOT_NAMES)}")
    return rig_config


def _build_policy(cfg: SessionConfig, host):
    """Return (policy, host or None, description for the metadata)."""
    desc: dict[str, Any] = {"mode": cfg.mode}
    if cfg.mode == "track":
        parts = None
        if host is None:
            host, cdesc, parts = build_controller(cfg.controller, checkpoint=cfg.checkpoint, w=cfg.w)
        else:
            cdesc = {"controller": type(host.controller).__name__, "given": True}
        desc.update(cdesc)
        targets = make_targets(cfg.trajectory, cfg.ticks)
        desc["trajectory"] = cfg.trajectory
        return TrackingPolicy(host, targets, probe=parts), host, desc
    import jax

    from jaxsoft import random_smooth_actions

    actions = np.asarray(random_smooth_actions(jax.random.PRNGKey(cfg.seed), cfg.ticks, 2,
                                               max_delta=cfg.collect_max_delta), float)
    desc["collect_max_delta"] = cfg.collect_max_delta
    return CollectPolicy(actions), host, desc


def _open_and_calibrate(cfg: SessionConfig, plant, params, period_s: float, timeouts, devices: _Devices,
                        stop: StopSignals, calibration_path: str | None):
    """:func:`hw_bridge._devices.open_and_calibrate`, the virtual rig's plant defaulting to the core robot
    ``cfg.robot`` at ``period_s`` (:func:`_virtual_plant`)."""
    if cfg.virtual and plant is None:
        plant, params = _virtual_plant(cfg.robot, period_s)
    return open_and_calibrate(cfg, plant, params, period_s, timeouts, devices, stop, calibration_path)


def _warm_up(host) -> float:
    """Compile the controller before the first tick (never inside the loop); return the seconds it took."""
    return host.warmup(np.zeros(2))  # compilation depends on shapes and dtypes only


def _start_up(cfg: SessionConfig, plant, params, host, desc: dict, rig_config: RigConfig, timeouts, log: RunLog,
              devices: _Devices, stop: StopSignals) -> PlaneCalibration:
    """Open the devices, calibrate, compile the controller; record all of it in the log's metadata.

    Raises:
        RunInterrupted: a stop signal arrived (checked after each step).
    """
    # the routine's calibration goes to this run's own (new) log folder
    calibration, cal_source = _open_and_calibrate(cfg, plant, params, rig_config.period_s, timeouts, devices,
                                                  stop, os.path.join(log.directory, "calibration.json"))
    if host is not None:
        desc["compile_s"] = _warm_up(host)
    stop.check("during start-up (controller compiled)")
    log.metadata.update(policy=desc, calibration=calibration.to_dict(), calibration_source=cal_source,
                        devices_opened_unix_s=devices.opened_unix_s)
    log.write_metadata()
    return calibration


def _end_before_first_tick(devices: _Devices, log: RunLog, status: str, reason: str,
                           signal_name: str | None = None, stop: StopSignals | None = None) -> RigResult:
    """Vent what start-up opened, stop the tracker and close the log: a run that ends before its first tick.
    When no device was opened yet (a stop before the first port), there is nothing to vent: the reason says
    so and ``vented`` is False."""
    if devices.opened_unix_s is None and devices.valves is None:
        vented, final_mbar = False, None
        reason = reason.replace("; vented", "") + "; no device was opened"
    else:
        vented, final_mbar, vent_error = devices.vent_and_stop_tracking()
        if not vented:
            reason = reason.replace("; vented", "") + f"; not vented ({vent_error})"
    log.close({"status": status, "reason": reason, "ticks": 0, "records": 0, "faults": {}, "faults_handled": 0,
               "final_valve_mbar": final_mbar, "vented": vented, "deadline_misses": 0, "schedule_reanchors": 0,
               "signal": signal_name, "devices_opened": devices.opened_unix_s is not None,
               "devices_opened_unix_s": devices.opened_unix_s,
               "signal_unix_s": stop.received_unix_s[0] if stop is not None and stop.received_unix_s else None})
    return RigResult(status, reason, 0, 0, {}, 0, final_mbar, vented, log.directory, signal=signal_name)


def _run_loop(cfg: SessionConfig, policy, host, rig_config: RigConfig, calibration: PlaneCalibration,
              log: RunLog, devices: _Devices, on_tick, stop: StopSignals) -> dict:
    """Run the tick loop (recording datasets in collect mode) and summarise."""
    recorder = None
    callbacks = [cb for cb in (on_tick,) if cb is not None]
    if cfg.mode == "collect":
        recorder = DatasetRecorder(log.directory, robot=cfg.robot, period_s=rig_config.period_s, seed=cfg.seed,
                                   extra={"max_delta": cfg.collect_max_delta, "virtual_rig": cfg.virtual})
        callbacks.insert(0, recorder)

    def tick_callback(record: dict) -> None:
        for cb in callbacks:
            cb(record)

    datasets: list[str] = []
    try:
        result = run_rig(devices.tracker, devices.valves, policy, ticks=cfg.ticks, calibration=calibration,
                         config=rig_config, clock=devices.clock, log=log, on_tick=tick_callback, stop=stop)
    finally:
        if recorder is not None:
            datasets = recorder.close()
    return summarise(result, rig=devices.rig, host=host, datasets=datasets, period_s=rig_config.period_s)


def summarise(result: RigResult, *, rig=None, host=None, datasets=(), period_s: float = 0.3) -> dict:
    """The JSON summary of a run: counts, faults, final valve state, latency and jitter figures."""
    summary: dict[str, Any] = {
        "status": result.status,
        "reason": result.reason,
        "ticks": result.ticks,
        "records_logged": result.records,
        "faults_detected": dict(sorted(result.faults.items())),
        "faults_detected_total": int(sum(result.faults.values())),
        "faults_handled": result.faults_handled,
        "signal": result.signal,
        "host_vent_acknowledged": result.vented,
        "final_valve_mbar_acknowledged": result.final_valve_mbar,
        "controller_latency_ms": percentiles_ms(result.controller_latency_s),
        "tick_lateness_ms": percentiles_ms(result.lateness_s),
        "deadline_misses": result.deadline_misses,
        "schedule_reanchors": result.schedule_reanchors,
        "log_dir": result.log_dir,
    }
    if host is not None:
        summary["controller_traces"] = host.trace_count
    if datasets:
        summary["datasets"] = list(datasets)
    if rig is not None:
        summary["faults_injected"] = dict(sorted(rig.faults.counts.items()))
        summary["faults_injected_total"] = int(sum(rig.faults.counts.values()))
        # if the host could not vent, let the firmware watchdog's 3 periods pass before looking
        settle = 0.0 if result.vented else 3.5 * max(period_s, 0.3)
        summary["final_valve_state"] = rig.final_valve_state(settle_s=settle)
        if getattr(rig.clock, "virtual", False):
            summary["virtual_clock_s"] = rig.clock.now()  # simulated time the run took
    return summary


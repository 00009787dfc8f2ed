"""Start-up's devices: what is open so far (:class:`_Devices`), opening the virtual rig or the serial ports
(a stop signal is checked right before each port is opened, so none is opened after one), and the
calibration. Used by :mod:`hw_bridge.session` and :mod:`hw_bridge.plant`; ``cfg`` is a
:class:`~hw_bridge.session.SessionConfig`."""

from __future__ import annotations

import dataclasses
import os
import time
from typing import Any

import numpy as np

from ._calibration import PlaneCalibration, run_calibration
from ._clock import RealClock, VirtualClock
from ._signals import StopSignals
from .valve import action_to_pressures

__all__ = ["open_and_calibrate"]


def _read_roms(cfg) -> list[bytes]:
    """The tool definition files' contents (an unreadable file is an OSError naming it)."""
    roms = []
    for path in cfg.roms:
        with open(path, "rb") as fh:
            roms.append(fh.read())
    return roms


@dataclasses.dataclass
class _Devices:
    """What start-up has opened so far, so that a failed or interrupted start-up can vent and close it."""

    rig: Any = None  # the VirtualRig, on the virtual rig
    tracker: Any = None
    valves: Any = None
    clock: Any = None
    ports: list = dataclasses.field(default_factory=list)  # real serial ports, closed at the end
    opened_unix_s: float | None = None  # when the first port was opened (virtual rig: first byte sent)

    def check_before_opening(self, stop: StopSignals, where: str) -> None:
        """Check for a stop request right before a port is opened, and note when the first one is.

        Raises:
            RunInterrupted: a stop signal has arrived; the port stays closed.
        """
        stop.check(where)
        if self.opened_unix_s is None:
            self.opened_unix_s = time.time()

    def close_ports(self) -> None:
        for port in self.ports:
            port.close()

    def vent_and_stop_tracking(self) -> tuple[bool, list[int] | None, str]:
        """Vent (retrying; never raises) and stop the tracker, whichever of them is open; return
        (vent acknowledged, the applied mbar the board reported or None, the last error text or "")."""
        if self.valves is not None:
            result = self.valves.try_vent()
        else:
            result = (False, None, "the valve board was not opened yet")
        if self.tracker is not None:
            self.tracker.close()
        return result


def _open_virtual(cfg, plant, params, period_s: float, tracker_timeout: float,
                  valve_timeout: float, devices: _Devices, stop: StopSignals) -> None:
    """Build the virtual rig (its plant step compiles here) and, unless a stop signal came meanwhile,
    connect its clients."""
    from .virtual import VirtualRig

    devices.clock = RealClock() if cfg.realtime else VirtualClock()
    devices.rig = VirtualRig(plant, params, seed=cfg.seed, clock=devices.clock, fault_rate=cfg.fault_rate,
                             fault_kinds=cfg.fault_kinds, late_s=max(0.5, 3 * tracker_timeout), unplug=cfg.unplug)
    devices.check_before_opening(stop, "during start-up")
    devices.tracker, devices.valves = devices.rig.connect(tracker_timeout_s=tracker_timeout,
                                                          valve_timeout_s=valve_timeout)


def _open_serial(cfg, tracker_timeout: float, valve_timeout: float, devices: _Devices,
                 stop: StopSignals) -> None:
    """Open the real devices and start tracking; a stop signal is checked before each port is opened."""
    import serial

    from .ndi import NDIClient
    from .valve import ValveBoardClient

    roms = _read_roms(cfg)
    # The valve board first: opening its port resets the Arduino, which vents at boot.
    devices.clock = RealClock()
    devices.check_before_opening(stop, "during start-up")
    valve_serial = serial.Serial(cfg.valve_port, 115200, timeout=valve_timeout)
    devices.ports.append(valve_serial)
    devices.valves = ValveBoardClient(valve_serial, timeout_s=valve_timeout)
    devices.check_before_opening(stop, "during start-up (valve board open)")
    tracker_serial = serial.Serial(cfg.tracker_port, 9600, timeout=tracker_timeout)
    devices.ports.append(tracker_serial)
    tracker = NDIClient(tracker_serial, timeout_s=tracker_timeout)
    tracker.start(roms, reset=cfg.tracker_reset)
    devices.tracker = tracker


def _calibrate(cfg, devices: _Devices, save_path: str | None, period_s: float, stop: StopSignals):
    """The calibration: a file, the routine (saved to ``save_path`` unless None; a stop signal ends it,
    vented), or (virtual rig only) the exact simulated transform. Return (calibration, a description of its
    source)."""
    tracker, valves, clock = devices.tracker, devices.valves, devices.clock
    if cfg.calibration_file:
        return PlaneCalibration.load(cfg.calibration_file), os.fspath(cfg.calibration_file)
    if cfg.calibrate:
        valves.configure(period_s)

        def read():
            tool = tracker.read_frame(cfg.tracker_mode).tools[0]
            return np.asarray(tool.position_mm) if tool.usable else None

        def apply(action):
            stop.check("during calibration")
            valves.set_pressures(action_to_pressures(action))
            clock.sleep(period_s)

        try:
            calibration = run_calibration(read, apply)
        finally:
            valves.vent()
        if save_path is not None:
            calibration.save(save_path)
        return calibration, "routine"
    # only the virtual rig gets here (_check_config asks the real rig for a file or the routine)
    return devices.rig.true_calibration, "virtual rig (exact transform)"


def open_and_calibrate(cfg, plant, params, period_s: float, timeouts, devices: _Devices, stop: StopSignals,
                       calibration_path: str | None):
    """Open the devices (the virtual rig on ``plant`` and ``params``, or the serial ports, into ``devices``)
    and calibrate (the routine's result saved to
    ``calibration_path`` unless None); return (calibration, a description of its source).

    Raises:
        RunInterrupted: a stop signal arrived (checked after each step).
    """
    tracker_timeout, valve_timeout = timeouts
    if cfg.virtual:
        _open_virtual(cfg, plant, params, period_s, tracker_timeout, valve_timeout, devices, stop)
    else:
        _open_serial(cfg, tracker_timeout, valve_timeout, devices, stop)
    stop.check("during start-up (devices open)")
    calibration = _calibrate(cfg, devices, calibration_path, period_s, stop)
    stop.check("during start-up (calibrated)")
    return calibration

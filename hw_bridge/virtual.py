"""The virtual rig: a simulated NDI Polaris and a simulated valve board, speaking the real bytes.

The host-side clients (:class:`~hw_bridge.ndi.NDIClient`, :class:`~hw_bridge.valve.ValveBoardClient`)
talk to them through :class:`VirtualPort`, a pyserial-like port (``write``, ``read``,
``read_until``, ``reset_input_buffer``, ``send_break``, ``baudrate``, ``timeout``) with byte
transmission times, device latencies and time-outs on a shared clock. With a
:class:`~hw_bridge._clock.VirtualClock` a run takes only compute time; with a
:class:`~hw_bridge._clock.RealClock` it runs in real time (for the jitter benchmark).
:func:`serve_pty` puts a simulated device behind a pseudo-terminal instead, so that an ordinary
``serial.Serial`` on the slave path can talk to it.

Behind both devices is :class:`VirtualRobot`, a jaxsoft plant (``plant.step(params, state,
action, key) -> (state, obs mm)``): every SET frame with a new sequence number that the valve
board applies is one plant step with the action decoded from the chamber pressures; every vent is
a step at zero action. The tracker reports the latest observation, visible ``settle_s`` after
the step, mapped into the tracker frame by a fixed rigid transform (so the calibration routine
has work to do).

Fault injection (:class:`FaultInjector`): per tracking reply or valve ACK, with probability
``rate``, one of ``corrupt_crc`` (one character or byte changed), ``drop_bytes`` (bytes removed),
``late`` (reply delayed by ``late_s``), and for the tracker ``missing_marker`` (the tool reported
MISSING) and ``out_of_volume`` (port status bit 0x40), and ``reset`` (the tracker answers RESET
and drops to 9600 baud; only if listed). ``unplug`` makes a device disappear at a given request.
"""

from __future__ import annotations

import collections
import dataclasses
import math
import os
import threading
from collections.abc import Callable, Sequence

import numpy as np
import serial

from ._calibration import PlaneCalibration
from ._clock import RealClock, VirtualClock
from ._crc import crc16_arc, crc16_hex
from .ndi import (
    COMM_BAUD_CODES,
    PORT_ENABLED,
    PORT_IN_PORT,
    PORT_INITIALISED,
    PORT_OUT_OF_VOLUME,
    ToolReport,
    TrackingFrame,
    format_bx,
    format_tx,
)
from .valve import (
    ACK,
    CMD_CONFIG,
    CMD_LEN,
    CMD_SET,
    CMD_SYNC,
    CMD_VENT,
    FLAG_BOOT,
    FLAG_CLAMPED,
    FLAG_VENTED,
    FLAG_WATCHDOG,
    MAX_MBAR,
    NAK,
    NAK_BAD_CRC,
    NAK_BAD_TYPE,
    encode_ack,
    pressures_to_action,
)

__all__ = [
    "TRACKER_FAULTS",
    "VALVE_FAULTS",
    "FaultInjector",
    "VirtualPort",
    "VirtualRobot",
    "SimulatedPolaris",
    "SimulatedValveBoard",
    "VirtualRig",
    "serve_pty",
    "default_tracker_transform",
    "make_rom",
    "LinearTestPlant",
    "jitted_step",
]

TRACKER_FAULTS = ("corrupt_crc", "drop_bytes", "late", "missing_marker", "out_of_volume")
VALVE_FAULTS = ("corrupt_crc", "drop_bytes", "late")
_ALL_FAULTS = frozenset(TRACKER_FAULTS) | {"reset"}


class DeviceUnplugged(Exception):
    """Raised inside a device model to make its port disappear (the port turns it into SerialException)."""


# ---------------------------------------------------------------------------------------------
# Fault injection


class FaultInjector:
    """Draws faults for device replies.

    Args:
        rate: probability in [0, 1] that a given reply carries a fault.
        kinds: the fault kinds to draw from (each channel uses the ones it supports).
        seed: seed of the injector's own random generator (numpy), so runs are repeatable.
    """

    def __init__(self, rate: float = 0.0, kinds: Sequence[str] = TRACKER_FAULTS, seed: int = 0):
        if not 0.0 <= rate <= 1.0 or not math.isfinite(rate):
            raise ValueError(f"fault rate must be in [0, 1], got {rate}")
        unknown = set(kinds) - _ALL_FAULTS
        if unknown:
            raise ValueError(f"unknown fault kinds {sorted(unknown)}; allowed: {sorted(_ALL_FAULTS)}")
        self.rate = rate
        self.kinds = tuple(kinds)
        self.rng = np.random.default_rng(seed)
        self.counts: collections.Counter[str] = collections.Counter()
        self.events: list[tuple[float, str, str]] = []

    def draw(self, channel: str, allowed: Sequence[str], now: float) -> str | None:
        """Return a fault kind for one reply on ``channel`` ("tracker" or "valve"), or None."""
        kinds = [k for k in self.kinds if k in allowed]
        if not kinds or self.rng.random() >= self.rate:
            return None
        kind = kinds[int(self.rng.integers(len(kinds)))]
        self.counts[f"{channel}.{kind}"] += 1
        self.events.append((now, channel, kind))
        return kind

    def corrupt(self, payload: bytes) -> bytes:
        """Change one byte (never to the same value); the frame's CRC no longer matches."""
        data = bytearray(payload)
        stop = len(data) - 1 if data.endswith(b"\r") else len(data)  # keep the terminator
        i = int(self.rng.integers(max(stop, 1)))
        data[i] = (data[i] + 1 + int(self.rng.integers(254))) % 256
        if data[i] == 0x0D and stop != len(data):
            data[i] = 0x30
        return bytes(data)

    def drop(self, payload: bytes) -> bytes:
        """Remove 1 to 3 bytes at random positions."""
        data = bytearray(payload)
        for _ in range(min(int(self.rng.integers(1, 4)), len(data))):
            del data[int(self.rng.integers(len(data)))]
        return bytes(data)


# ---------------------------------------------------------------------------------------------
# Port


class VirtualPort:
    """A pyserial-like port joined to a device model, on a shared clock.

    Reply bytes arrive one by one, 10 bits / baud apart, starting ``latency`` after the command;
    each ``read``/``read_until`` call honours ``timeout`` (s) on the clock, as pyserial does; ``reset_input_buffer`` drops only bytes already arrived
    (a late reply still in flight arrives later, as on a real line). A host/device baud mismatch
    garbles every byte. After :meth:`unplug` every call raises ``serial.SerialException``.
    """

    def __init__(self, device, clock, *, baudrate: int = 9600, seed: int = 0, name: str = "virtual"):
        self.device = device
        self.clock = clock
        self.name = name
        self.baudrate = baudrate
        self.timeout: float | None = 1.0
        self.is_open = True
        self.unplugged = False
        self._incoming: list[list] = []  # [ready_time_s, bytes], in arrival order
        self._rng = np.random.default_rng(seed)
        self.bytes_written = 0

    def _check(self) -> None:
        if self.unplugged:
            raise serial.SerialException(f"{self.name}: device disconnected")
        if not self.is_open:
            raise serial.PortNotOpenError()

    def unplug(self) -> None:
        """Make the device vanish: every later call raises ``serial.SerialException``."""
        self.unplugged = True

    def _schedule(self, replies, start: float) -> None:
        for delay, payload, device_baud in replies:
            if not payload:
                continue
            if device_baud != self.baudrate:
                payload = bytes(self._rng.integers(0, 256, len(payload), dtype=np.uint8))
            byte_s = 10.0 / device_baud
            # [time the first byte is complete, time per byte, bytes]: bytes arrive one by one
            self._incoming.append([start + delay + byte_s, byte_s, bytes(payload)])
        self._incoming.sort(key=lambda item: item[0])

    def write(self, data: bytes) -> int:
        self._check()
        data = bytes(data)
        self.bytes_written += len(data)
        arrival = self.clock.now() + 10.0 * len(data) / self.baudrate
        try:
            replies = self.device.receive(data, arrival, self.baudrate)
        except DeviceUnplugged:
            self.unplug()
            raise serial.SerialException(f"{self.name}: device disconnected during write") from None
        self._schedule(replies, arrival)
        return len(data)

    def send_break(self, duration: float = 0.25) -> None:
        self._check()
        self.clock.sleep(duration)
        self._schedule(self.device.on_break(self.clock.now()), self.clock.now())

    def _consume(self, n: int) -> bytes:
        out = bytearray()
        while n > 0 and self._incoming:
            first, byte_s, data = self._incoming[0]
            take = data[:n]
            out += take
            n -= len(take)
            if len(take) == len(data):
                self._incoming.pop(0)
            else:
                self._incoming[0] = [first + len(take) * byte_s, byte_s, data[len(take):]]
        return bytes(out)

    def _arrived(self, now: float) -> int:
        count = 0
        for first, byte_s, data in self._incoming:
            if first > now:
                break
            count += min(len(data), int((now - first) / byte_s + 1e-9) + 1)
            if count and first + (len(data) - 1) * byte_s > now:
                break  # bytes of later chunks cannot have overtaken this one
        return count

    def _read(self, satisfied: Callable[[bytes], int | None]) -> bytes:
        self._check()
        now = self.clock.now()
        deadline = math.inf if self.timeout is None else now + self.timeout
        acc = bytearray()
        for first, byte_s, data in self._incoming:
            for i, byte in enumerate(data):
                t = first + i * byte_s
                if t > deadline:
                    break
                acc.append(byte)
                n = satisfied(bytes(acc))
                if n is not None:
                    self.clock.sleep_until(t)
                    return self._consume(n)
            else:
                continue
            break
        if math.isinf(deadline):
            return self._consume(len(acc))  # nothing more will come: return what there is
        self.clock.sleep_until(deadline)
        self._check()
        return self._consume(len(acc))

    def read(self, size: int = 1) -> bytes:
        return self._read(lambda acc: size if len(acc) >= size else None)

    def read_until(self, expected: bytes = b"\n", size: int | None = None) -> bytes:
        def satisfied(acc: bytes) -> int | None:
            if acc.endswith(expected) and (size is None or len(acc) <= size):
                return len(acc)
            if size is not None and len(acc) >= size:
                return size
            return None

        return self._read(satisfied)

    @property
    def in_waiting(self) -> int:
        return self._arrived(self.clock.now())

    def reset_input_buffer(self) -> None:
        """Drop the bytes that have arrived; bytes still on the line arrive later."""
        self._check()
        self._consume(self._arrived(self.clock.now()))

    def reset_output_buffer(self) -> None:
        self._check()

    def flush(self) -> None:
        self._check()

    def close(self) -> None:
        self.is_open = False


# ---------------------------------------------------------------------------------------------
# Robot


_STEP_CACHE: dict = {}


def jitted_step(plant):
    """``jax.jit(plant.step)``, compiled once per (hashable) plant configuration and reused."""
    import jax

    try:
        step = _STEP_CACHE.get(plant)
    except TypeError:  # an unhashable plant: no caching
        return jax.jit(plant.step)
    if step is None:
        step = _STEP_CACHE[plant] = jax.jit(plant.step)
    return step


class VirtualRobot:
    """The physical robot behind the virtual devices: a jaxsoft plant stepped once per applied SET.

    Args:
        plant: a plant with ``init(params)`` and ``step(params, state, action (2,), key)``.
        params: the robot's parameter pytree.
        key: a JAX PRNG key (split for every step, never reused).
        settle_s: time after a step before the tracker sees the new position, s.
        now_s: the clock time at power-on; the robot starts vented, one step at zero action.
    """

    def __init__(self, plant, params, key, *, settle_s: float = 0.1, now_s: float = 0.0):
        import jax

        self._jax = jax
        self.plant = plant
        self.params = params
        self._step = jitted_step(plant)
        self.settle_s = settle_s
        self.state = plant.init(params)
        self._key = key
        self.steps = 0
        self.applied_actions: list[np.ndarray] = []
        self._last_seq: int | None = None
        self._visible = self._new = self._advance(np.zeros(2))
        self._visible_at = now_s

    def _advance(self, action: np.ndarray) -> np.ndarray:
        self._key, sub = self._jax.random.split(self._key)
        self.state, obs = self._step(self.params, self.state, self._jax.numpy.asarray(action, "float32"), sub)
        self.steps += 1
        return np.asarray(obs, dtype=float)

    def position(self, now_s: float) -> np.ndarray:
        """The tip position (2,) mm that the tracker sees at ``now_s``."""
        if now_s >= self._visible_at:
            self._visible = self._new
        return self._visible

    def apply(self, pressures_bar: Sequence[float], now_s: float, seq: int | None) -> None:
        """Step the plant with the action these chamber pressures (4,) bar encode.

        A repeated sequence number (a host retry of the same frame) does not step it again.
        """
        if seq is not None and seq == self._last_seq:
            return
        self._last_seq = seq
        self._visible = self.position(now_s)
        action = pressures_to_action(pressures_bar)
        self._new = self._advance(action)
        self._visible_at = now_s + self.settle_s
        self.applied_actions.append(action)


@dataclasses.dataclass(frozen=True)
class LinearTestPlant:
    """A quasi-static stand-in plant for protocol tests and benchmarks (no ODE solve, compiles fast).

    The tip settles within the period at ``gain_mm * action + offset_mm`` (params = (gain (2,),
    offset (2,)) in mm), measured with Gaussian noise of ``noise_mm`` per axis. Not a robot model.
    """

    period_s: float = 0.3
    noise_mm: float = 0.25
    obs_dim = 2
    act_dim = 2

    def init(self, params):
        import jax.numpy as jnp

        return jnp.zeros(2)

    def step(self, params, state, action, key):
        import jax

        gain, offset = params
        tip = gain * action + offset
        return tip, tip + self.noise_mm * jax.random.normal(key, (2,))

    def position(self, params, state):
        return state


# ---------------------------------------------------------------------------------------------
# Simulated NDI Polaris


def default_tracker_transform() -> tuple[np.ndarray, np.ndarray]:
    """The fixed robot-plane -> tracker transform of the virtual rig: rotation (3, 3), offset (3,) mm.

    The robot stands about 1.4 m in front of the tracker (Polaris volumes span roughly -950 to
    -2400 mm in z), its plane tilted by 12 degrees and turned by 30 degrees.
    """
    a, b = math.radians(30.0), math.radians(12.0)
    rz = np.array([[math.cos(a), -math.sin(a), 0], [math.sin(a), math.cos(a), 0], [0, 0, 1]])
    rx = np.array([[1, 0, 0], [0, math.cos(b), -math.sin(b)], [0, math.sin(b), math.cos(b)]])
    return rx @ rz, np.array([-42.0, 17.5, -1400.0])


def _quaternion(r: np.ndarray) -> tuple[float, float, float, float]:
    """(q0, qx, qy, qz) of a rotation matrix with a positive trace."""
    q0 = 0.5 * math.sqrt(max(1.0 + r[0, 0] + r[1, 1] + r[2, 2], 0.0))
    return (q0, (r[2, 1] - r[1, 2]) / (4 * q0), (r[0, 2] - r[2, 0]) / (4 * q0), (r[1, 0] - r[0, 1]) / (4 * q0))


def make_rom(seed: int = 0, size: int = 752) -> bytes:
    """Bytes standing in for a passive tool's .rom file (the simulated tracker checks length only)."""
    return b"NDI\x00" + bytes(np.random.default_rng(seed).integers(0, 256, size - 4, dtype=np.uint8))


class SimulatedPolaris:
    """A simulated NDI Polaris Spectra: the start-up state machine, TX/BX frames and faults.

    Args:
        position_mm: callable ``now_s -> (2,) robot-plane mm`` (the robot's tip).
        clock: the shared clock (for 60 Hz frame numbers).
        faults: the fault injector (may be None).
        rotation, offset_mm: robot-plane -> tracker transform (see :func:`default_tracker_transform`).
        latency_s: processing time before a reply starts, s.
        late_s: extra delay of a ``late`` fault, s.
        unplug_after: number of tracking requests after which the device disappears (None: never).
    """

    ERR_INVALID, ERR_CRC, ERR_NOT_TRACKING, ERR_NO_TOOL, ERR_PINIT = 0x01, 0x04, 0x0C, 0x0D, 0x13

    def __init__(self, position_mm: Callable[[float], np.ndarray], clock, *, faults: FaultInjector | None = None,
                 rotation: np.ndarray | None = None, offset_mm: np.ndarray | None = None,
                 latency_s: float = 0.002, late_s: float = 0.5, unplug_after: int | None = None,
                 stale_handles: Sequence[int] = (0x0A,)):
        self.position_mm = position_mm
        self.clock = clock
        self.faults = faults
        r, t = default_tracker_transform()
        self.rotation = r if rotation is None else np.asarray(rotation, float)
        self.offset_mm = t if offset_mm is None else np.asarray(offset_mm, float)
        self.quaternion = _quaternion(self.rotation)
        self.latency_s = latency_s
        self.late_s = late_s
        self.unplug_after = unplug_after
        self.baud = 9600
        self._buffer = b""
        self._boot_time = clock.now()
        self.tracking_requests = 0
        self.commands: list[str] = []
        self._power_on(stale_handles)

    def _power_on(self, stale: Sequence[int] = ()) -> None:
        self.baud = 9600
        self.initialised = False
        self.tracking = False
        # handle -> dict(rom=bytearray, initialised, enabled, stale)
        self.handles: dict[int, dict] = {
            h: {"rom": bytearray(), "initialised": True, "enabled": True, "stale": True} for h in stale
        }
        self._next_handle = 1

    @property
    def true_calibration(self) -> PlaneCalibration:
        """The exact tracker -> robot-plane calibration of this device's transform."""
        r, t = self.rotation, self.offset_mm
        return PlaneCalibration(tuple(t.tolist()), tuple(r[:, 0].tolist()), tuple(r[:, 1].tolist()))

    def tracker_position(self, now_s: float) -> np.ndarray:
        """The marker position (3,) mm in the tracker frame at ``now_s``."""
        xy = np.asarray(self.position_mm(now_s), float)
        return self.rotation @ np.array([xy[0], xy[1], 0.0]) + self.offset_mm

    # -- device interface (used by VirtualPort) ----------------------------------------------

    def on_break(self, now: float):
        # Simulation choice: handles allocated before the break survive as stale handles, so
        # the client's PHSR:01 / PHF clean-up is exercised.
        self._buffer = b""
        self._power_on(sorted(self.handles))
        return [(self.latency_s, self._text("RESET"), 9600)]

    def receive(self, data: bytes, now: float, host_baud: int):
        if host_baud != self.baud:
            return []  # framing errors: the device sees garbage and stays silent
        self._buffer += data
        replies = []
        while b"\r" in self._buffer:
            line, self._buffer = self._buffer.split(b"\r", 1)
            replies += self._handle(line, now)
        return replies

    # -- command handling ---------------------------------------------------------------------

    @staticmethod
    def _text(body: str) -> bytes:
        return (body + crc16_hex(body) + "\r").encode("ascii")

    def _error(self, code: int):
        return [(self.latency_s, self._text(f"ERROR{code:02X}"), self.baud)]

    def _reply(self, body: str):
        return [(self.latency_s, self._text(body), self.baud)]

    def _phsr(self, kind: str) -> str:
        selected = []
        for h, d in sorted(self.handles.items()):
            if (kind == "00" or (kind == "01" and d["stale"])
                    or (kind == "02" and d["rom"] and not d["initialised"])
                    or (kind == "03" and d["initialised"] and not d["enabled"] and not d["stale"])
                    or (kind == "04" and d["enabled"] and not d["stale"])):
                selected.append(f"{h:02X}{0x031 if d['enabled'] else 0x011:03X}")
        return f"{len(selected):02X}" + "".join(selected)

    def _handle(self, line: bytes, now: float):
        try:
            text = line.decode("ascii")
        except UnicodeDecodeError:
            return self._error(self.ERR_INVALID)
        if len(text) < 5 or text[-4:] != crc16_hex(text[:-4]):
            return self._error(self.ERR_CRC)
        text = text[:-4]
        self.commands.append(text)
        name, _, args = text.partition(":")
        if name == "INIT":
            self.initialised = True
            return self._reply("OKAY")
        if not self.initialised and name not in ("VER",):
            return self._error(self.ERR_INVALID)
        if name == "VER":
            return self._reply("Simulated Polaris Spectra (jaxsoft hw_bridge) 007")
        if name == "COMM":
            if len(args) != 5 or args[0] not in COMM_BAUD_CODES:
                return self._error(self.ERR_INVALID)
            reply = self._reply("OKAY")  # sent at the old baud, then the device switches
            self.baud = COMM_BAUD_CODES[args[0]]
            return reply
        if name == "PHSR":
            if args not in ("00", "01", "02", "03", "04"):
                return self._error(self.ERR_INVALID)
            return self._reply(self._phsr(args))
        if name in ("PHF", "PINIT", "PENA", "PVWR"):
            try:
                handle = int(args[:2], 16)
            except ValueError:
                return self._error(self.ERR_INVALID)
            entry = self.handles.get(handle)
            if entry is None:
                return self._error(self.ERR_NO_TOOL)
            if name == "PHF":
                del self.handles[handle]
            elif name == "PVWR":
                payload = args[2:]
                if len(payload) != 4 + 128:
                    return self._error(self.ERR_INVALID)
                try:
                    address, chunk = int(payload[:4], 16), bytes.fromhex(payload[4:])
                except ValueError:
                    return self._error(self.ERR_INVALID)
                rom = entry["rom"]
                if address % 64 or address > len(rom):
                    return self._error(self.ERR_INVALID)
                rom[address:address + 64] = chunk
            elif name == "PINIT":
                if len(entry["rom"]) < 64 or not entry["rom"].startswith(b"NDI"):
                    return self._error(self.ERR_PINIT)
                entry["initialised"] = True
            else:  # PENA
                if len(args) != 3 or args[2] not in "SDB" or not entry["initialised"]:
                    return self._error(self.ERR_INVALID)
                entry["enabled"] = True
            return self._reply("OKAY")
        if name == "PHRQ":
            handle = self._next_handle
            while handle in self.handles:
                handle += 1
            self._next_handle = handle + 1
            self.handles[handle] = {"rom": bytearray(), "initialised": False, "enabled": False, "stale": False}
            return self._reply(f"{handle:02X}")
        if name == "TSTART":
            self.tracking = True
            return self._reply("OKAY")
        if name == "TSTOP":
            self.tracking = False
            return self._reply("OKAY")
        if name in ("TX", "BX"):
            if not self.tracking:
                return self._error(self.ERR_NOT_TRACKING)
            return self._tracking_reply(name, now)
        return self._error(self.ERR_INVALID)

    def _tracking_reply(self, name: str, now: float):
        self.tracking_requests += 1
        if self.unplug_after is not None and self.tracking_requests > self.unplug_after:
            raise DeviceUnplugged()
        fault = None
        if self.faults is not None:
            allowed = TRACKER_FAULTS + ("reset",)
            fault = self.faults.draw("tracker", allowed, now)
        if fault == "reset":
            self._power_on()
            return [(self.latency_s, self._text("RESET"), 9600)]
        frame_number = int((now - self._boot_time) * 60.0) & 0xFFFFFFFF
        tools = []
        for handle, entry in sorted(self.handles.items()):
            if not entry["enabled"] or entry["stale"]:
                continue
            port = PORT_IN_PORT | PORT_INITIALISED | PORT_ENABLED
            if fault == "missing_marker":
                tools.append(ToolReport(handle, "MISSING", port_status=port, frame_number=frame_number))
                continue
            position = self.tracker_position(now)
            if not np.all(np.isfinite(position)):  # the model lost the tip: the tracker sees no marker
                tools.append(ToolReport(handle, "MISSING", port_status=port, frame_number=frame_number))
                continue
            if fault == "out_of_volume":
                port |= PORT_OUT_OF_VOLUME
            tools.append(ToolReport(handle, "VALID", self.quaternion, tuple(position.tolist()), 0.15,
                                    port, frame_number))
        frame = TrackingFrame(tuple(tools), 0)
        payload = self._text(format_tx(frame)) if name == "TX" else format_bx(frame)
        delay = self.latency_s
        if fault == "corrupt_crc":
            payload = self.faults.corrupt(payload)
        elif fault == "drop_bytes":
            payload = self.faults.drop(payload)
        elif fault == "late":
            delay += self.late_s
        return [(delay, payload, self.baud)]


# ---------------------------------------------------------------------------------------------
# Simulated valve board


class SimulatedValveBoard:
    """A byte-for-byte model of ``firmware/valve_safety.c`` (vent at boot, clamp, watchdog).

    Args:
        robot: the :class:`VirtualRobot` the applied pressures drive (or None).
        clock: the shared clock; the watchdog is evaluated whenever a byte arrives or
            :meth:`poll` is called.
        faults: the fault injector for ACKs (may be None).
        latency_s: processing time before an ACK starts, s.
        late_s: extra delay of a ``late`` fault, s.
        unplug_after: number of SET frames after which the board disappears (None: never).
    """

    def __init__(self, robot: VirtualRobot | None, clock, *, faults: FaultInjector | None = None,
                 latency_s: float = 0.0005, late_s: float = 0.5, unplug_after: int | None = None):
        self.robot = robot
        self.clock = clock
        self.faults = faults
        self.latency_s = latency_s
        self.late_s = late_s
        self.unplug_after = unplug_after
        self.baud = 115200
        self.applied_mbar = [0, 0, 0, 0]
        self.period_ms = 300
        self.last_valid_s = clock.now()
        self.pending_flags = FLAG_BOOT
        self.crc_errors = 0
        self.watchdog_vents = 0
        self.set_frames = 0
        self.vent_frames = 0
        self._rx = bytearray()
        self.history: list[tuple[float, tuple[int, ...]]] = [(clock.now(), (0, 0, 0, 0))]

    @property
    def vented(self) -> bool:
        return not any(self.applied_mbar)

    def _set_applied(self, mbar, now: float, seq: int | None) -> None:
        self.applied_mbar = list(mbar)
        self.history.append((now, tuple(mbar)))
        if self.robot is not None:
            self.robot.apply(np.asarray(mbar, float) / 1000.0, now, seq)

    def poll(self, now: float | None = None) -> bool:
        """Run the watchdog at ``now`` (default: the clock); return True if it vented."""
        now = self.clock.now() if now is None else now
        if now - self.last_valid_s <= 3 * self.period_ms / 1000.0 + 1e-9:  # as the firmware's "<=" in ms
            return False
        vent_time = self.last_valid_s + 3 * self.period_ms / 1000.0
        self.last_valid_s = now
        if self.vented:
            return False
        self._set_applied((0, 0, 0, 0), vent_time, None)
        self.watchdog_vents += 1
        self.pending_flags |= FLAG_WATCHDOG
        return True

    def on_break(self, now: float):
        return []

    def receive(self, data: bytes, now: float, host_baud: int):
        self.poll(now)
        if host_baud != self.baud:
            return []
        replies = []
        for byte in data:
            reply = self._feed(byte, now)
            if reply is not None:
                replies.append(reply)
        return replies

    def _feed(self, byte: int, now: float):
        rx = self._rx
        if not rx and byte != CMD_SYNC[0]:
            return None
        if len(rx) == 1 and byte != CMD_SYNC[1]:
            if byte != CMD_SYNC[0]:
                rx.clear()
            return None
        rx.append(byte)
        if len(rx) < CMD_LEN:
            return None
        kind, seq = rx[2], rx[3]
        if int.from_bytes(rx[12:14], "little") != crc16_arc(bytes(rx[2:12])):
            self.crc_errors += 1
            reply = encode_ack(NAK, seq, NAK_BAD_CRC, self.applied_mbar)
            # resynchronise on the next A5 5A inside the bad frame, as the firmware does
            for i in range(1, len(rx)):
                if rx[i] == CMD_SYNC[0] and (i + 1 == len(rx) or rx[i + 1] == CMD_SYNC[1]):
                    break
            else:
                i = len(rx)
            del rx[:i]
            return self._send(reply, now, inject=False)
        values = [int.from_bytes(rx[4 + 2 * i:6 + 2 * i], "little") for i in range(4)]
        rx.clear()
        flags = 0
        if kind == CMD_SET:
            if self.unplug_after is not None and self.set_frames >= self.unplug_after:
                raise DeviceUnplugged()
            self.set_frames += 1
            clamped = [min(v, MAX_MBAR) for v in values]
            if clamped != values:
                flags |= FLAG_CLAMPED
            self._set_applied(clamped, now, seq)
        elif kind == CMD_VENT:
            self.vent_frames += 1
            self._set_applied((0, 0, 0, 0), now, None)
        elif kind == CMD_CONFIG:
            period = min(max(values[0], 20), 1000)
            if period != values[0]:
                flags |= FLAG_CLAMPED
            self.period_ms = period
        else:
            return self._send(encode_ack(NAK, seq, NAK_BAD_TYPE, self.applied_mbar), now, inject=False)
        self.last_valid_s = now
        flags |= self.pending_flags
        self.pending_flags = 0
        if self.vented:
            flags |= FLAG_VENTED
        return self._send(encode_ack(ACK, seq, flags, self.applied_mbar), now, inject=kind == CMD_SET)

    def _send(self, payload: bytes, now: float, *, inject: bool):
        delay = self.latency_s
        fault = self.faults.draw("valve", VALVE_FAULTS, now) if (inject and self.faults) else None
        if fault == "corrupt_crc":
            payload = self.faults.corrupt(payload)
        elif fault == "drop_bytes":
            payload = self.faults.drop(payload)
        elif fault == "late":
            delay += self.late_s
        return (delay, payload, self.baud)


# ---------------------------------------------------------------------------------------------
# Assembly


class VirtualRig:
    """A simulated Polaris + valve board + robot on one clock, with two ports for the clients.

    Args:
        plant, params: the jaxsoft plant and robot parameters behind the devices.
        seed: seeds the plant noise (JAX key), the fault injector and the port garbling.
        clock: a :class:`VirtualClock` (default, accelerated) or :class:`RealClock`.
        fault_rate: probability of a fault per tracking reply and per valve ACK.
        fault_kinds: fault kinds to draw from (see the module docstring).
        late_s: delay of a ``late`` reply, s (should exceed the clients' time-outs).
        settle_s: robot settling time before the tracker sees a new position, s.
        unplug: ``("tracker", n)`` or ``("valve", n)``: that device disappears after n
            tracking requests / SET frames.
    """

    def __init__(self, plant, params, *, seed: int = 0, clock=None, fault_rate: float = 0.0,
                 fault_kinds: Sequence[str] = TRACKER_FAULTS, late_s: float = 0.5, settle_s: float = 0.1,
                 unplug: tuple[str, int] | None = None):
        import jax

        self.clock = VirtualClock() if clock is None else clock
        self.faults = FaultInjector(fault_rate, fault_kinds, seed=seed + 1)
        self.robot = VirtualRobot(plant, params, jax.random.PRNGKey(seed), settle_s=settle_s,
                                  now_s=self.clock.now())
        if unplug is not None and unplug[0] not in ("tracker", "valve"):
            raise ValueError(f"unplug device must be 'tracker' or 'valve', got {unplug[0]!r}")
        self.polaris = SimulatedPolaris(self.robot.position, self.clock, faults=self.faults, late_s=late_s,
                                        unplug_after=unplug[1] if unplug and unplug[0] == "tracker" else None)
        self.board = SimulatedValveBoard(self.robot, self.clock, faults=self.faults, late_s=late_s,
                                         unplug_after=unplug[1] if unplug and unplug[0] == "valve" else None)
        self.tracker_port = VirtualPort(self.polaris, self.clock, baudrate=9600, seed=seed + 2, name="polaris")
        self.valve_port = VirtualPort(self.board, self.clock, baudrate=115200, seed=seed + 3, name="valve board")
        self.rom = make_rom(seed)

    def connect(self, *, tracker_timeout_s: float = 0.1, valve_timeout_s: float = 0.05, start: bool = True):
        """Return (NDIClient, ValveBoardClient) on this rig's ports; ``start`` runs the tracker start-up."""
        from .ndi import NDIClient
        from .valve import ValveBoardClient

        tracker = NDIClient(self.tracker_port, timeout_s=tracker_timeout_s, sleep=self.clock.sleep)
        if start:
            tracker.start([self.rom])
        return tracker, ValveBoardClient(self.valve_port, timeout_s=valve_timeout_s)

    @property
    def true_calibration(self) -> PlaneCalibration:
        """The exact tracker -> robot-plane calibration of the simulated transform."""
        return self.polaris.true_calibration

    def final_valve_state(self, settle_s: float = 0.0) -> dict:
        """The board's state after letting ``settle_s`` of clock pass (so its watchdog can act)."""
        self.clock.sleep(settle_s)
        self.board.poll()
        return {
            "applied_mbar": list(self.board.applied_mbar),
            "vented": self.board.vented,
            "watchdog_vents": self.board.watchdog_vents,
            "crc_errors_seen_by_board": self.board.crc_errors,
        }


def serve_pty(device, *, name: str = "pty") -> tuple[str, Callable[[], None]]:
    """Serve ``device`` behind a pseudo-terminal pair (POSIX only), in real time.

    Returns:
        (slave_path, stop): open ``slave_path`` with ``serial.Serial``; call ``stop()`` to end
        the server thread and close the pair. Baud rates are not modelled on a pty (the device is
        told the host uses its own baud), and serial breaks cannot be sent through one.
    """
    import pty
    import select
    import tty

    master, slave = pty.openpty()
    tty.setraw(slave)
    path = os.ttyname(slave)
    clock = RealClock()
    stop_event = threading.Event()
    outgoing: list[tuple[float, bytes]] = []

    def serve() -> None:
        while not stop_event.is_set():
            now = clock.now()
            due = [item for item in outgoing if item[0] <= now]
            for item in due:
                outgoing.remove(item)
                os.write(master, item[1])
            wait = min([t for t, _ in outgoing], default=now + 0.01) - now
            ready, _, _ = select.select([master], [], [], max(0.0, min(wait, 0.01)))
            if ready:
                try:
                    data = os.read(master, 4096)
                except OSError:
                    return
                try:
                    replies = device.receive(data, clock.now(), device.baud)
                except DeviceUnplugged:
                    return
                for delay, payload, baud in replies:
                    outgoing.append((clock.now() + delay + 10.0 * len(payload) / baud, payload))

    thread = threading.Thread(target=serve, name=f"hw_bridge-{name}", daemon=True)
    thread.start()

    def stop() -> None:
        stop_event.set()
        thread.join(timeout=1.0)
        for fd in (master, slave):
            try:
                os.close(fd)
            except OSError:
                pass

    return path, stop

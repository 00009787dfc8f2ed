"""Fault injection for the simulated devices: which reply carries which fault, and how bytes are damaged."""

from __future__ import annotations

import collections
import math
from collections.abc import Sequence

import numpy as np

from .._errors import NDIProtocolError, NDIReplyError, ValveProtocolError
from .._ndi_codec import BX_MAGIC, parse_bx, parse_reply
from ..valve import ACK_LEN, ACK_SYNC, decode_ack

__all__ = ["ALL_FAULTS", "TRACKER_FAULTS", "VALVE_FAULTS", "FaultInjector", "host_accepts"]

# A corrupted reply the host would still accept is drawn again. With the host's parsers this never happens
# (CRC-16 detects every single-byte error, and a reply's hex digits are uppercase only), so the bound only
# turns a broken parser into an error instead of an endless loop.
_MAX_DRAWS = 1000


TRACKER_FAULTS = ("corrupt_crc", "drop_bytes", "late", "missing_marker", "out_of_volume")
VALVE_FAULTS = ("corrupt_crc", "drop_bytes", "late")
ALL_FAULTS = frozenset(TRACKER_FAULTS) | {"reset"}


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
        unknown = set(kinds) - ALL_FAULTS
        if unknown:
            raise ValueError(f"unknown fault kinds {sorted(unknown)}; allowed: {sorted(ALL_FAULTS)}")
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
        """Change exactly one byte to another value, so the frame's CRC no longer matches (CRC-16 detects
        every single-byte error). A text frame (ending in CR) keeps its terminator and gains no CR inside,
        so it stays one frame; an empty payload becomes one garbage byte. The result always differs, and the
        host's own parser for the frame's kind (:func:`host_accepts`) always refuses it: by construction,
        every injected corruption is a detected one."""
        if not payload:
            return b"\x00"
        text = len(payload) > 1 and payload.endswith(b"\r")
        for _ in range(_MAX_DRAWS):
            data = bytearray(payload)
            i = int(self.rng.integers(len(data) - 1 if text else len(data)))
            forbidden = {data[i], 0x0D} if text else {data[i]}
            choices = [v for v in range(256) if v not in forbidden]
            data[i] = choices[int(self.rng.integers(len(choices)))]
            if not host_accepts(payload, bytes(data)):
                return bytes(data)
        raise RuntimeError(f"no corruption of {payload[:40]!r} that the host refuses in {_MAX_DRAWS} draws")

    def drop(self, payload: bytes) -> bytes:
        """Remove 1 to 3 bytes at random positions. A frame that the host would still accept afterwards
        (:func:`host_accepts`; e.g. a text frame whose CRC matches again, a 1-in-65536 coincidence) loses
        more bytes, so that every drop is detected."""
        data = bytearray(payload)
        while data:
            for _ in range(min(int(self.rng.integers(1, 4)), len(data))):
                del data[int(self.rng.integers(len(data)))]
            if not host_accepts(payload, bytes(data)):
                break
        return bytes(data)

    def apply(self, fault: str | None, payload: bytes, delay_s: float, late_s: float) -> tuple[bytes, float]:
        """``(payload, delay)`` of a reply with ``fault`` applied: ``"corrupt_crc"`` corrupts a byte,
        ``"drop_bytes"`` drops bytes, ``"late"`` adds ``late_s`` to the delay; other faults change nothing."""
        if fault == "corrupt_crc":
            return self.corrupt(payload), delay_s
        if fault == "drop_bytes":
            return self.drop(payload), delay_s
        if fault == "late":
            return payload, delay_s + late_s
        return payload, delay_s


def host_accepts(original: bytes, damaged: bytes) -> bool:
    """True when the host would take ``damaged`` for a valid reply of ``original``'s kind, judged by the very
    parsers the clients use: a valve-board ACK (starts ``5A A5``, 15 bytes: :func:`~hw_bridge.valve.decode_ack`;
    its CRC may end in a CR byte), an NDI BX reply (starts ``C4 A5``: :func:`~hw_bridge.ndi.parse_bx`) or an NDI
    text reply (ends in CR: :func:`~hw_bridge.ndi.parse_reply`, an ``ERRORxx`` being a valid reply too).
    Other payloads have no frame check here (False)."""
    original, damaged = bytes(original), bytes(damaged)
    if original.startswith(ACK_SYNC) and len(original) == ACK_LEN:
        try:
            decode_ack(damaged)
        except ValveProtocolError:
            return False
        return True
    if original.startswith(BX_MAGIC):
        try:
            parse_bx(damaged)
        except NDIProtocolError:
            return False
        return True
    if len(original) > 1 and original.endswith(b"\r"):
        if not damaged.endswith(b"\r"):
            return False  # the client reads up to a CR: without one it times out
        try:
            parse_reply(damaged)
        except NDIReplyError:
            return True
        except NDIProtocolError:
            return False
        return True
    return False

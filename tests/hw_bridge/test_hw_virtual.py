"""The virtual devices' fault injector: every injected fault changes the bytes and is detectable, so a
fault run detects exactly what it injected."""

from __future__ import annotations

import jax.numpy as jnp
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from hw_bridge import (
    NDIProtocolError,
    NDIReplyError,
    RigConfig,
    RunLog,
    TrackingPolicy,
    ValveProtocolError,
    run_rig,
)
from hw_bridge._crc import crc16_hex
from hw_bridge.ndi import ToolReport, TrackingFrame, format_bx, parse_bx, parse_reply
from hw_bridge.valve import decode_ack, encode_ack
from hw_bridge.virtual import FaultInjector, LinearTestPlant, VirtualRig
from hw_bridge.virtual._faults import host_accepts


def _text_frame(body: str) -> bytes:
    return (body + crc16_hex(body) + "\r").encode()


# '0' (0x30) is the byte the old corrupt() could turn into CR and then "back" into '0'
FRAMES = [b"0\r", b"00000\r", _text_frame("0000"), _text_frame("OKAY"), b"\x5a\xa5" + bytes(13), b"0", b"\r"]


@pytest.mark.parametrize("payload", FRAMES)
def test_corrupt_always_changes_exactly_one_byte_and_keeps_the_terminator(payload):
    faults = FaultInjector(seed=7)
    for _ in range(3000):
        out = faults.corrupt(payload)
        assert len(out) == len(payload) and out != payload
        assert sum(a != b for a, b in zip(out, payload, strict=True)) == 1
        if payload.endswith(b"\r") and len(payload) > 1:
            assert out.endswith(b"\r") and b"\r" not in out[:-1]  # still one frame, just a wrong one


def test_corrupt_on_an_empty_payload_still_changes_the_bytes():
    assert FaultInjector(seed=0).corrupt(b"") != b""


def _host_accepts(raw: bytes) -> bool:
    """What NDIClient accepts as a reply: bytes up to a CR (else it times out) that pass parse_reply (an
    ERRORxx reply is a valid one)."""
    if not raw.endswith(b"\r"):
        return False
    try:
        parse_reply(raw)
    except NDIReplyError:
        return True
    except NDIProtocolError:
        return False
    return True


def test_corrupted_and_dropped_text_frames_never_pass_the_crc():
    good = _text_frame("0000000000000000")
    # a frame one byte longer than a valid one: dropping exactly that byte would make it valid again
    extra = good[:3] + b"7" + good[3:]
    for seed in range(600):
        faults = FaultInjector(seed=seed)
        for damaged in (faults.corrupt(good), faults.drop(good), faults.drop(extra)):
            assert damaged not in (good, b"") and not _host_accepts(damaged)


_REPLY_BODIES = st.text(alphabet=st.characters(min_codepoint=0x20, max_codepoint=0x7E), min_size=1, max_size=90)


def _any_frame():
    """A reply of any kind the injector damages: NDI text (any printable body, ERRORxx, RESET), BX, valve ACK."""
    named = st.sampled_from(["OKAY", "RESET", "ERROR0C", "0A", "RESETBEEF"])
    text = st.one_of(_REPLY_BODIES, named).map(_text_frame)
    bx = st.tuples(st.integers(1, 255), st.floats(-2000, 2000), st.integers(0, 0xFFFFFFFF)).map(
        lambda t: format_bx(TrackingFrame((ToolReport(t[0], "VALID", (1.0, 0.0, 0.0, 0.0), (t[1], 0.0, -1400.0),
                                                      0.1, 0x31, t[2]),), 0)))
    ack = st.tuples(st.integers(0, 255), st.integers(0, 15), st.lists(st.integers(0, 500), min_size=4,
                                                                        max_size=4)).map(
        lambda t: encode_ack(0x81, t[0], t[1], t[2]))
    return st.one_of(text, bx, ack)


@settings(max_examples=300, deadline=None)
@given(_any_frame(), st.integers(0, 2**32 - 1))
def test_injected_damage_is_always_refused_by_the_host_parser(frame, seed):
    """Property: the host's own parser accepts the clean reply and refuses every corrupted or dropped copy the
    injector makes of it, so that injected == detected holds by construction."""
    assert host_accepts(frame, frame)  # the check is the parser's: a clean reply passes it
    faults = FaultInjector(seed=seed)
    for damaged in [faults.corrupt(frame) for _ in range(20)] + [faults.drop(frame) for _ in range(5)]:
        assert damaged != frame and not host_accepts(frame, damaged)
        if frame.endswith(b"\r"):
            assert not _host_accepts(damaged)  # the NDI client's view, written out here on its own
        elif frame.startswith(b"\xc4\xa5"):
            with pytest.raises(NDIProtocolError):
                parse_bx(damaged)
        else:
            with pytest.raises(ValveProtocolError):
                decode_ack(damaged)


def test_a_crc_letter_changed_in_case_is_a_detected_fault():
    """The defect once seen: a corruption that only lowercased a CRC letter passed as a valid reply."""
    good = _text_frame("RESET")  # RESETBE6F: three CRC letters
    for i in range(len("RESET"), len(good) - 1):
        if chr(good[i]).isalpha():
            lowered = good[:i] + chr(good[i]).lower().encode() + good[i + 1:]
            assert not _host_accepts(lowered) and not host_accepts(good, lowered)


def test_every_corruption_in_a_long_fault_run_is_detected(tmp_path):
    """1000 ticks with every tracking reply corrupted (TX text, many '0' characters): the rig detects each."""
    rig = VirtualRig(LinearTestPlant(), (jnp.array([30.0, 25.0]), jnp.zeros(2)), seed=5, fault_rate=1.0,
                     fault_kinds=("corrupt_crc",))
    rig.board.faults = None  # the tracker's replies only: the valve ACKs stay clean
    tracker, valves = rig.connect()
    ticks = 1000
    targets = np.zeros((ticks, 2))
    result = run_rig(tracker, valves, TrackingPolicy(lambda o, t: np.zeros(2), targets), ticks=ticks,
                     calibration=rig.true_calibration, config=RigConfig(hold_ticks=ticks), clock=rig.clock,
                     log=RunLog(tmp_path / "log", {}, fsync=False))
    assert result.status == "completed" and result.ticks == ticks
    assert rig.faults.counts["tracker.corrupt_crc"] == ticks
    assert sum(result.faults.values()) == ticks  # one detected fault per injected one, none missed

"""NDI Polaris protocol: CRC vectors, framing, TX/BX round trips, fuzzing, and the client start-up."""

from __future__ import annotations

import struct

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from hw_bridge import NDIClient, NDIProtocolError, NDIReplyError, NDIResetError, NDITimeoutError, VirtualClock
from hw_bridge._crc import crc16_arc, crc16_hex
from hw_bridge.ndi import (
    PORT_OUT_OF_VOLUME,
    ToolReport,
    TrackingFrame,
    bx_reply_length,
    comm_args,
    format_bx,
    format_tx,
    frame_command,
    parse_bx,
    parse_phsr,
    parse_reply,
    parse_tx,
)
from hw_bridge.virtual import SimulatedPolaris, VirtualPort, make_rom

# shared/FACTS.md: command text -> full frame without CR
CRC_VECTORS = {
    "INIT:": "INIT:E3A5",
    "VER:0": "VER:065EE",
    "TSTART:": "TSTART:5423",
    "BX:0801": "BX:080100EC",
    "TX:0801": "TX:0801C19B",
    "PHSR:00": "PHSR:0020FF",
    "OKAY": "OKAYA896",
    "RESET": "RESETBE6F",
    "COMM:50000": "COMM:500000048",
}


@pytest.mark.parametrize("text,framed", sorted(CRC_VECTORS.items()))
def test_crc_vectors_from_facts(text, framed):
    assert text + crc16_hex(text) == framed
    assert frame_command(text) == (framed + "\r").encode()


def test_table_crc_matches_bitwise_reference():
    def bitwise(data: bytes) -> int:
        crc = 0
        for byte in data:
            crc ^= byte
            for _ in range(8):
                crc = (crc >> 1) ^ 0xA001 if crc & 1 else crc >> 1
        return crc

    rng = np.random.default_rng(0)
    for n in (0, 1, 7, 64, 301):
        data = bytes(rng.integers(0, 256, n, dtype=np.uint8))
        assert crc16_arc(data) == bitwise(data)
    assert crc16_arc(b"123456789") == 0xBB3D  # the CRC-16/ARC check value


def test_parse_reply_accepts_vectors_and_rejects_bad_crc():
    assert parse_reply(b"OKAYA896\r") == "OKAY"
    assert parse_reply(b"RESETBE6F") == "RESET"
    with pytest.raises(NDIProtocolError, match="CRC mismatch"):
        parse_reply(b"OKAYA897\r")
    with pytest.raises(NDIProtocolError, match="too short"):
        parse_reply(b"OK\r")
    with pytest.raises(NDIProtocolError, match="non-ASCII"):
        parse_reply(b"OK\xffA896\r")


def _framed(body: str) -> bytes:
    return (body + crc16_hex(body) + "\r").encode()


def test_reply_hex_digits_are_uppercase_only():
    """NDI replies carry uppercase hex: a CRC whose letter changed case (a damaged byte) is refused, as is a
    lowercase digit in the body behind a matching CRC."""
    assert parse_reply(b"OKAYA896\r") == "OKAY"
    for bad in (b"OKAYa896\r", b"RESETbE6F\r", b"RESETBe6f\r"):
        with pytest.raises(NDIProtocolError, match="not 4 uppercase hex digits"):
            parse_reply(bad)
    with pytest.raises(NDIProtocolError, match="malformed error reply"):
        parse_reply(_framed("ERROR0d"))
    assert parse_phsr("010A031") == [(0x0A, 0x031)]
    for text in ("010a031", "010A03f"):
        with pytest.raises(NDIProtocolError, match="uppercase hex"):
            parse_phsr(text)
    good = _TX_GOOD.replace("\n0000", "\n000A")
    assert parse_tx(good).system_status == 0x000A
    with pytest.raises(NDIProtocolError, match="uppercase hex"):
        parse_tx(good.replace("\n000A", "\n000a"))


@pytest.mark.parametrize("body", ["OKAY", "RESET", "ERROR0C", "0A", "02", "010A031", "Polaris 007"])
def test_every_single_byte_change_of_a_short_reply_is_refused(body):
    """Exhaustive: each byte of the reply but the CR, changed to each of the 254 other values but CR (the
    fault injector's corruption). None is accepted, not even a change of a CRC letter's case."""
    raw = _framed(body)
    accepted = []
    for i in range(len(raw) - 1):
        for value in range(256):
            if value in (raw[i], 0x0D):
                continue
            damaged = raw[:i] + bytes([value]) + raw[i + 1:]
            try:
                parse_reply(damaged)
            except NDIReplyError:
                accepted.append(damaged)  # a valid ERRORxx frame: the damage went unseen
            except NDIProtocolError:
                continue
            else:
                accepted.append(damaged)
    assert accepted == []


def test_error_reply_carries_code():
    body = "ERROR0D"
    with pytest.raises(NDIReplyError) as info:
        parse_reply((body + crc16_hex(body) + "\r").encode(), "PENA:01D")
    assert info.value.code == 0x0D
    assert "PENA:01D" in str(info.value)
    bad = "ERRORZZ"
    with pytest.raises(NDIProtocolError, match="malformed error reply"):
        parse_reply((bad + crc16_hex(bad)).encode())


def test_comm_args_digits():
    assert comm_args(115200) == "50000"
    assert comm_args(9600) == "00000"
    assert comm_args(230400, parity="E", stop_bits=2, handshake=True) == "A0211"
    with pytest.raises(ValueError, match="baud 12345"):
        comm_args(12345)


# ---- TX / BX round trips -------------------------------------------------------------------

_quat = st.floats(-1.0, 1.0, allow_nan=False)
_pos = st.floats(-3000.0, 3000.0, allow_nan=False)


@st.composite
def tracking_frames(draw, bx: bool = False):
    states = ["VALID", "MISSING", "DISABLED"] + ([] if bx else ["UNOCCUPIED"])
    tools = []
    for handle in draw(st.lists(st.integers(1, 255), min_size=0, max_size=4, unique=True)):
        status = draw(st.sampled_from(states))
        port = draw(st.integers(0, 0xFFFFFFFF))
        frame = draw(st.integers(0, 0xFFFFFFFF))
        if status == "VALID":
            tools.append(ToolReport(handle, status, tuple(draw(_quat) for _ in range(4)),
                                    tuple(draw(_pos) for _ in range(3)), draw(st.floats(0, 9.0)), port, frame))
        elif status == "DISABLED" and bx:
            tools.append(ToolReport(handle, status))
        else:
            tools.append(ToolReport(handle, status, port_status=port, frame_number=frame))
    return TrackingFrame(tuple(tools), draw(st.integers(0, 0xFFFF)))


@given(tracking_frames())
def test_tx_round_trip(frame):
    parsed = parse_tx(format_tx(frame))
    assert parsed.system_status == frame.system_status
    assert [t.handle for t in parsed.tools] == [t.handle for t in frame.tools]
    for got, want in zip(parsed.tools, frame.tools):
        assert got.status == want.status
        assert got.port_status == want.port_status and got.frame_number == want.frame_number
        if want.status == "VALID":
            np.testing.assert_allclose(got.quaternion, want.quaternion, atol=0.5e-4 + 1e-12)
            np.testing.assert_allclose(got.position_mm, want.position_mm, atol=0.005 + 1e-9)
            assert abs(got.rms_error_mm - want.rms_error_mm) <= 0.5e-4 + 1e-12


@given(tracking_frames(bx=True))
def test_bx_round_trip(frame):
    raw = format_bx(frame)
    assert len(raw) == struct.unpack("<H", raw[2:4])[0] + 8  # bytes on the wire = length + 8
    parsed = parse_bx(raw)
    assert parsed.system_status == frame.system_status
    for got, want in zip(parsed.tools, frame.tools, strict=True):
        assert (got.handle, got.status, got.port_status, got.frame_number) == (
            want.handle, want.status, want.port_status, want.frame_number)
        if want.status == "VALID":
            np.testing.assert_allclose(got.position_mm, want.position_mm, rtol=1e-6, atol=1e-30)
            np.testing.assert_allclose(got.quaternion, want.quaternion, rtol=1e-6, atol=1e-30)


def test_tx_fixed_layout_example():
    # one valid tool at (123.45, -6.78, -1500.00) mm, quaternion (1, 0, 0, 0), error 0.0123
    text = ("01" "01" "+10000+00000+00000+00000" "+012345-000678-150000" "+00123"
            "00000031" "0000002A" "\n" "0000")
    frame = parse_tx(text)
    tool = frame.tool(1)
    assert tool.status == "VALID" and tool.usable
    assert tool.position_mm == pytest.approx((123.45, -6.78, -1500.0))
    assert tool.quaternion == pytest.approx((1.0, 0.0, 0.0, 0.0))
    assert tool.rms_error_mm == pytest.approx(0.0123)
    assert tool.frame_number == 42 and tool.port_status == 0x31
    assert len("+10000+00000+00000+00000+012345-000678-150000+00123") == 51


def test_missing_disabled_and_out_of_volume_flags():
    frame = parse_tx("03" "01MISSING0000003100000010\n" "02DISABLED\n"
                     "03+10000+00000+00000+00000+000000+000000-100000+00010"
                     f"{0x31 | PORT_OUT_OF_VOLUME:08X}00000010\n" "0000")
    missing, disabled, outside = frame.tools
    assert missing.status == "MISSING" and not missing.usable and missing.frame_number == 16
    assert disabled.status == "DISABLED" and disabled.port_status is None
    assert outside.status == "VALID" and outside.out_of_volume and not outside.usable
    with pytest.raises(NDIProtocolError, match="no entry for handle 09"):
        frame.tool(9)


@pytest.mark.parametrize("text,message", [
    ("", "handle count"),
    ("01", "handle\\[0\\]"),
    ("0101+1000", "q0"),
    ("0101MISSING000000310000001", "frame number"),
    ("0101MISSING0000003100000010X0000", "not ended by LF"),
    ("0101MISSING0000003100000010\n000", "system status"),
    ("0101MISSING0000003100000010\n0000 ", "trailing"),
    ("0101MISSING 000003100000010\n0000", "port status"),
    ("0101+1000x+00000+00000+00000+000000+000000-100000+00010", "q0"),
])
def test_tx_malformed_examples(text, message):
    with pytest.raises(NDIProtocolError, match=message):
        parse_tx(text)


def test_bx_rejects_bad_header_body_and_nan():
    good = format_bx(TrackingFrame((ToolReport(1, "VALID", (1, 0, 0, 0), (1, 2, 3), 0.1, 0x31, 5),), 0))
    assert parse_bx(good).tool(1).position_mm == pytest.approx((1, 2, 3))
    with pytest.raises(NDIProtocolError, match="header CRC"):
        parse_bx(good[:4] + bytes([good[4] ^ 1]) + good[5:])
    with pytest.raises(NDIProtocolError, match="body CRC"):
        parse_bx(good[:10] + bytes([good[10] ^ 1]) + good[11:])
    with pytest.raises(NDIProtocolError, match="header says"):
        parse_bx(good[:-1])
    nan_body = bytearray(good[6:-2])
    nan_body[3:7] = struct.pack("<f", float("nan"))
    head = good[:2] + struct.pack("<H", len(nan_body))
    raw = head + struct.pack("<H", crc16_arc(head)) + bytes(nan_body) + struct.pack("<H", crc16_arc(bytes(nan_body)))
    with pytest.raises(NDIProtocolError, match="non-finite"):
        parse_bx(raw)


def test_phsr_parse():
    assert parse_phsr("020A03101011") == [(0x0A, 0x031), (0x01, 0x011)]
    assert parse_phsr("00") == []
    with pytest.raises(NDIProtocolError):
        parse_phsr("020A031")


@pytest.mark.parametrize("parser", [parse_reply, parse_tx, parse_bx, parse_phsr, bx_reply_length])
@pytest.mark.parametrize("value", [None, 0, 1.5, [], {}, object()])
def test_parsers_reject_any_wrong_type_with_a_protocol_error(parser, value):
    with pytest.raises(NDIProtocolError, match="must be"):
        parser(value)


# ---- fuzzing: only NDIProtocolError, never another exception -------------------------------

_FUZZ = settings(max_examples=300, deadline=None, suppress_health_check=[HealthCheck.too_slow])


def _only_protocol_errors(fn, arg):
    try:
        fn(arg)
    except NDIProtocolError:
        pass


@_FUZZ
@given(st.binary(max_size=300))
def test_fuzz_parse_reply_random_bytes(raw):
    _only_protocol_errors(parse_reply, raw)


@_FUZZ
@given(st.text(alphabet=st.characters(min_codepoint=0, max_codepoint=0x2FF), max_size=300))
def test_fuzz_parse_tx_random_text(text):
    _only_protocol_errors(parse_tx, text)


@_FUZZ
@given(st.binary(max_size=300))
def test_fuzz_parse_bx_random_bytes(raw):
    _only_protocol_errors(parse_bx, raw)
    _only_protocol_errors(parse_bx, b"\xc4\xa5" + raw)


@st.composite
def mutated(draw, base: bytes):
    data = bytearray(base)
    for _ in range(draw(st.integers(1, 4))):
        op = draw(st.sampled_from(["flip", "delete", "insert", "truncate"]))
        if op == "flip" and data:
            i = draw(st.integers(0, len(data) - 1))
            data[i] ^= 1 << draw(st.integers(0, 7))
        elif op == "delete" and data:
            del data[draw(st.integers(0, len(data) - 1))]
        elif op == "insert":
            data.insert(draw(st.integers(0, len(data))), draw(st.integers(0, 255)))
        elif op == "truncate":
            data = data[: draw(st.integers(0, len(data)))]
    return bytes(data)


_TX_GOOD = ("02" "01+10000+00000+00000+00000+012345-000678-150000+00123" "0000003100000010\n"
            "02MISSING0000003100000010\n" "0000")
_TX_FRAME = (_TX_GOOD + crc16_hex(_TX_GOOD) + "\r").encode()
_BX_FRAME = format_bx(TrackingFrame((ToolReport(1, "VALID", (1, 0, 0, 0), (12.5, -3.0, -1400.0), 0.2, 0x31, 99),
                                     ToolReport(2, "MISSING", port_status=0x31, frame_number=99)), 0))


@_FUZZ
@given(mutated(_TX_FRAME))
def test_fuzz_mutated_tx_frames(raw):
    try:
        parse_tx(parse_reply(raw))
    except NDIProtocolError:
        pass


@_FUZZ
@given(mutated(_BX_FRAME))
def test_fuzz_mutated_bx_frames(raw):
    _only_protocol_errors(parse_bx, raw)


@_FUZZ
@given(mutated(_TX_GOOD.encode()))
def test_fuzz_mutated_tx_text_without_crc(raw):
    # the TX parser alone, behind a (hypothetically) passing CRC
    _only_protocol_errors(parse_tx, raw.decode("latin-1"))


# ---- client against the simulated tracker --------------------------------------------------


def _sim(position=lambda now: np.array([5.0, -2.0]), **kwargs):
    clock = VirtualClock()
    device = SimulatedPolaris(position, clock, **kwargs)
    port = VirtualPort(device, clock, baudrate=9600)
    return clock, device, port, NDIClient(port, timeout_s=0.2, sleep=clock.sleep)


def test_client_startup_sequence_and_tracking():
    clock, device, port, client = _sim()
    handles = client.start([make_rom(0)])
    assert handles == [1]
    names = [c.split(":")[0] for c in device.commands]
    assert names[:3] == ["INIT", "COMM", "PHSR"]
    assert "PHF" in names  # the stale handle 0x0A was freed
    assert names.index("PHRQ") < names.index("PVWR") < names.index("PINIT") < names.index("PENA")
    assert names[-1] == "TSTART"
    assert names.count("PVWR") == 12  # 752-byte ROM in 64-byte chunks
    assert 0x0A not in device.handles
    assert device.baud == 115200 and port.baudrate == 115200
    frame = client.read_frame("TX")
    tool = frame.tool(1)
    assert tool.usable
    np.testing.assert_allclose(tool.position_mm, device.tracker_position(clock.now()), atol=0.006)
    bx = client.read_frame("BX").tool(1)
    np.testing.assert_allclose(bx.position_mm, device.tracker_position(clock.now()), atol=1e-3)
    assert bx.frame_number >= tool.frame_number
    client.close()
    assert device.commands[-1] == "TSTOP:" and not device.tracking


def test_client_error_timeout_and_reset():
    clock, device, port, client = _sim()
    client.reset()
    with pytest.raises(NDIReplyError) as info:  # not initialised yet
        client.command("TSTART:")
    assert info.value.code == SimulatedPolaris.ERR_INVALID
    client.start([make_rom(1)])
    port.baudrate = 9600  # host and device disagree: garbage, then silence
    t0 = clock.now()
    with pytest.raises(NDITimeoutError):
        client.read_frame("TX")
    assert clock.now() - t0 == pytest.approx(0.2, abs=1e-6)
    port.baudrate = 115200
    device.on_break(clock.now())  # a power blip: the device is back at 9600, the host is not
    with pytest.raises(NDITimeoutError):
        client.read_frame("TX")
    client.restart()
    assert client.read_frame("TX").tool(1).usable


def test_client_pinit_failure_reports_error_13():
    _clock, _device, _port, client = _sim()
    with pytest.raises(NDIReplyError) as info:
        client.start([b"\x00" * 64])  # not a ROM the simulated tracker accepts
    assert info.value.code == 0x13


def test_client_sees_reset_reply_as_reset_error():
    _clock, device, _port, client = _sim()
    client.start([make_rom(2)])
    reset = b"RESETBE6F\r"
    device.receive = lambda data, now, baud: [(0.001, reset, 115200)]
    with pytest.raises(NDIResetError, match="RESET"):
        client.read_frame("TX")
    assert not client.tracking


@settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(st.lists(st.binary(max_size=120), min_size=1, max_size=3), st.sampled_from(["TX", "BX"]))
def test_fuzz_client_read_frame_on_random_device_bytes(replies, mode):
    """Whatever a (broken) device sends, the client raises only NDIProtocolError, within its time-out."""
    clock, device, _port, client = _sim()
    client.start([make_rom(3)])
    chunks = iter(replies)
    device.receive = lambda data, now, baud: [(0.001, next(chunks, b""), 115200)]
    t0 = clock.now()
    try:
        client.read_frame(mode)
    except NDIProtocolError:
        pass
    assert clock.now() - t0 <= 3 * client.timeout_s + 0.05  # bounded: no hang


@_FUZZ
@given(st.text(alphabet="0123456789ABCDEFabcdefXYZ +-\n", max_size=60))
def test_fuzz_parse_phsr(text):
    _only_protocol_errors(parse_phsr, text)


_ANY_VALUE = st.one_of(st.none(), st.booleans(), st.integers(), st.floats(allow_nan=True), st.binary(max_size=12),
                       st.text(max_size=12), st.lists(st.integers(), max_size=3),
                       st.dictionaries(st.text(max_size=3), st.integers(), max_size=2))


@_FUZZ
@given(_ANY_VALUE)
def test_fuzz_parsers_on_values_of_any_type(value):
    for parser in (parse_reply, parse_tx, parse_bx, parse_phsr, bx_reply_length):
        _only_protocol_errors(parser, value)


@_FUZZ
@given(st.binary(min_size=0, max_size=8))
def test_fuzz_bx_header(raw):
    try:
        assert bx_reply_length(raw) >= 8
    except NDIProtocolError:
        pass

"""NDI Polaris wire format: command framing, CRC-checked text replies, TX (text) and BX (binary) tracking
replies, PHSR replies and COMM arguments.

Protocol facts (``shared/FACTS.md``, from the open ndicapi and scikit-surgerynditracker sources):
a command is ``NAME:args`` + four uppercase hex CRC-16/ARC digits + ``\\r``; a text reply is
text + CRC + ``\\r``; errors are ``ERRORxx``. BX replies are binary, little-endian, starting ``C4 A5``.

Hex fields of replies are uppercase only, as the device sends them: a lowercase digit (a damaged byte) is
refused like any other malformed field. Every parser here raises :class:`NDIProtocolError` (or a subclass)
on any malformed input, whatever its type, and nothing else. Positions are in mm in the tracker's frame;
quaternions are (q0, qx, qy, qz).
"""

from __future__ import annotations

import math
import struct

from ._crc import crc16_arc, crc16_hex
from ._errors import NDIProtocolError, NDIReplyError
from ._ndi_frames import ToolReport, TrackingFrame

__all__ = [
    "BX_MAGIC",
    "COMM_BAUD_CODES",
    "HEX_DIGITS",
    "MAX_TEXT_REPLY",
    "bx_reply_length",
    "comm_args",
    "format_bx",
    "format_tx",
    "frame_command",
    "parse_bx",
    "parse_phsr",
    "parse_reply",
    "parse_tx",
]

# COMM first digit -> baud rate.
COMM_BAUD_CODES: dict[str, int] = {
    "0": 9600,
    "1": 14400,
    "2": 19200,
    "3": 38400,
    "4": 57600,
    "5": 115200,
    "6": 921600,
    "7": 1228739,
    "A": 230400,
}

BX_MAGIC = b"\xc4\xa5"
_BX_VALID, _BX_MISSING, _BX_DISABLED = 0x01, 0x02, 0x04
_TEXT_STATES = ("MISSING", "DISABLED", "UNOCCUPIED")
# NDI replies carry uppercase hex digits only (the CRC, handles, status words, frame numbers): a lowercase
# digit is a damaged reply, never accepted (a byte that only changed a CRC letter's case used to pass).
HEX_DIGITS = "0123456789ABCDEF"
_HEX = frozenset(HEX_DIGITS)
_DIGITS = frozenset("0123456789")
# Longest text reply accepted: PHSR/TX with many handles stays far below this.
MAX_TEXT_REPLY = 4096


# ---------------------------------------------------------------------------------------------
# Framing


def frame_command(text: str) -> bytes:
    """Return the bytes on the wire for command ``text`` (e.g. ``"TX:0801"``): text + CRC + CR.

    Raises:
        ValueError: if ``text`` is not printable ASCII (a programming error, not a device fault).
    """
    if not text.isascii() or not text.isprintable() or not text:
        raise ValueError(f"NDI command must be non-empty printable ASCII, got {text!r}")
    return (text + crc16_hex(text) + "\r").encode("ascii")


def parse_reply(raw: bytes, command: str = "") -> str:
    """Check a text reply's CRC and return its text (CRC and CR removed).

    Args:
        raw: the reply bytes, with or without the trailing ``\\r``.
        command: the command that was answered, for error messages.

    Returns:
        The reply text, e.g. ``"OKAY"``; ``"RESET"`` is returned as is.

    Raises:
        NDIReplyError: the device answered ``ERRORxx``.
        NDIProtocolError: non-ASCII bytes, too short, a CRC field that is not 4 uppercase hex digits, a CRC
            mismatch, or an unparseable error code.
    """
    if not isinstance(raw, (bytes, bytearray)):
        raise NDIProtocolError(f"reply must be bytes, got {type(raw).__name__}")
    data = bytes(raw)
    if data.endswith(b"\r"):
        data = data[:-1]
    if len(data) > MAX_TEXT_REPLY:
        raise NDIProtocolError(f"reply of {len(data)} bytes exceeds {MAX_TEXT_REPLY}")
    if b"\r" in data:
        raise NDIProtocolError("reply contains more than one frame (CR inside the text)")
    try:
        text = data.decode("ascii")
    except UnicodeDecodeError as exc:
        raise NDIProtocolError(f"reply contains non-ASCII byte at offset {exc.start}") from None
    if len(text) < 5:
        raise NDIProtocolError(f"reply {text!r} is too short to hold text and a 4-digit CRC")
    body, crc_text = text[:-4], text[-4:]
    if not set(crc_text) <= _HEX:
        raise NDIProtocolError(f"reply CRC field {crc_text!r} is not 4 uppercase hex digits")
    if int(crc_text, 16) != crc16_arc(body.encode("ascii")):
        raise NDIProtocolError(
            f"reply CRC mismatch: got {crc_text}, computed {crc16_hex(body)} for {body[:40]!r}"
        )
    if body.startswith("ERROR"):
        code_text = body[5:]
        if len(code_text) != 2 or not set(code_text) <= _HEX:
            raise NDIProtocolError(f"malformed error reply {body!r}: want ERROR + 2 uppercase hex digits")
        raise NDIReplyError(int(code_text, 16), command)
    return body


def comm_args(baud: int, *, data_bits: int = 8, parity: str = "N", stop_bits: int = 1,
              handshake: bool = False) -> str:
    """Return the five COMM digits for a serial setting, e.g. ``comm_args(115200) == "50000"``.

    Raises:
        ValueError: for a baud rate or framing the Polaris does not offer.
    """
    codes = {v: k for k, v in COMM_BAUD_CODES.items()}
    if baud not in codes:
        raise ValueError(f"baud {baud} not offered; allowed: {sorted(codes)}")
    bits = {8: "0", 7: "1"}
    par = {"N": "0", "O": "1", "E": "2"}
    stops = {1: "0", 2: "1"}
    if data_bits not in bits or parity not in par or stop_bits not in stops:
        raise ValueError("data_bits in {7, 8}, parity in {N, O, E}, stop_bits in {1, 2}")
    return codes[baud] + bits[data_bits] + par[parity] + stops[stop_bits] + ("1" if handshake else "0")


# ---------------------------------------------------------------------------------------------
# Field helpers


def _hex_field(text: str, pos: int, width: int, name: str) -> tuple[int, int]:
    field = text[pos:pos + width]
    if len(field) != width or not set(field) <= _HEX:
        raise NDIProtocolError(f"field {name} at offset {pos}: want {width} uppercase hex digits, got {field!r}")
    return int(field, 16), pos + width


def _signed_field(text: str, pos: int, width: int, scale: float, name: str) -> tuple[float, int]:
    field = text[pos:pos + width]
    if len(field) != width or field[0] not in "+-" or not set(field[1:]) <= _DIGITS:
        raise NDIProtocolError(
            f"field {name} at offset {pos}: want sign + {width - 1} digits, got {field!r}"
        )
    value = int(field[1:]) * scale
    return (-value if field[0] == "-" else value), pos + width


def _format_signed(value: float, width: int, scale: float, name: str) -> str:
    if not math.isfinite(value):
        raise ValueError(f"{name} must be finite, got {value}")
    count = round(abs(value) / scale)
    if count >= 10 ** (width - 1):
        raise ValueError(f"{name}={value} does not fit in {width - 1} digits at scale {scale}")
    return ("-" if value < 0 and count else "+") + f"{count:0{width - 1}d}"


# ---------------------------------------------------------------------------------------------
# TX (text) replies


def parse_tx(text: str) -> TrackingFrame:
    """Parse the text of a ``TX:0801`` reply (CRC already removed by :func:`parse_reply`).

    Layout: 2 hex handle count; per handle: 2 hex handle, then ``MISSING``, ``DISABLED``,
    ``UNOCCUPIED`` or a 51-character transform (q0 qx qy qz: sign + 5 digits x 1e-4; x y z:
    sign + 6 digits x 0.01 mm; error: sign + 5 digits x 1e-4 mm), 8 hex port status,
    8 hex frame number, ``\\n``; then 4 hex system status. A DISABLED entry may omit the port
    status and frame number (some firmware does).

    Raises:
        NDIProtocolError: on any deviation from that layout.
    """
    if not isinstance(text, str):
        raise NDIProtocolError(f"TX reply must be str, got {type(text).__name__}")
    count, pos = _hex_field(text, 0, 2, "handle count")
    tools = []
    for index in range(count):
        handle, pos = _hex_field(text, pos, 2, f"handle[{index}]")
        state = next((s for s in _TEXT_STATES if text.startswith(s, pos)), None)
        quat = xyz = err = None
        if state is None:
            values = []
            for name in ("q0", "qx", "qy", "qz"):
                v, pos = _signed_field(text, pos, 6, 1e-4, f"{name}[{index}]")
                values.append(v)
            quat = tuple(values)
            values = []
            for name in ("x", "y", "z"):
                v, pos = _signed_field(text, pos, 7, 0.01, f"{name}[{index}]")
                values.append(v)
            xyz = tuple(values)
            err, pos = _signed_field(text, pos, 6, 1e-4, f"error[{index}]")
            state = "VALID"
        else:
            pos += len(state)
        port = frame = None
        if not (state == "DISABLED" and text.startswith("\n", pos)):
            port, pos = _hex_field(text, pos, 8, f"port status[{index}]")
            frame, pos = _hex_field(text, pos, 8, f"frame number[{index}]")
        if not text.startswith("\n", pos):
            raise NDIProtocolError(f"handle[{index}] entry not ended by LF at offset {pos}")
        pos += 1
        tools.append(ToolReport(handle, state, quat, xyz, err, port, frame))
    system, pos = _hex_field(text, pos, 4, "system status")
    if pos != len(text):
        raise NDIProtocolError(f"TX reply has {len(text) - pos} trailing characters")
    return TrackingFrame(tuple(tools), system)


def format_tx(frame: TrackingFrame) -> str:
    """Return the TX reply text (without CRC) for ``frame``; the inverse of :func:`parse_tx`.

    Values are rounded to the wire's resolution (1e-4 for quaternions and error, 0.01 mm for
    positions). Used by the simulated tracker.

    Raises:
        ValueError: for a value that does not fit the fixed-width fields.
    """
    parts = [f"{len(frame.tools):02X}"]
    for tool in frame.tools:
        parts.append(f"{tool.handle:02X}")
        if tool.status == "VALID":
            if tool.quaternion is None or tool.position_mm is None or tool.rms_error_mm is None:
                raise ValueError(f"VALID handle {tool.handle:02X} needs quaternion, position and error")
            parts += [_format_signed(q, 6, 1e-4, "quaternion") for q in tool.quaternion]
            parts += [_format_signed(x, 7, 0.01, "position_mm") for x in tool.position_mm]
            parts.append(_format_signed(tool.rms_error_mm, 6, 1e-4, "rms_error_mm"))
        elif tool.status in _TEXT_STATES:
            parts.append(tool.status)
        else:
            raise ValueError(f"status {tool.status!r} not in VALID, {', '.join(_TEXT_STATES)}")
        if tool.port_status is not None:
            parts.append(f"{tool.port_status:08X}{(tool.frame_number or 0) & 0xFFFFFFFF:08X}")
        parts.append("\n")
    parts.append(f"{frame.system_status:04X}")
    return "".join(parts)


# ---------------------------------------------------------------------------------------------
# BX (binary) replies


def bx_reply_length(header: bytes) -> int:
    """Check a 6-byte BX header (magic, length, header CRC) and return the total reply size in bytes.

    Raises:
        NDIProtocolError: not bytes, wrong size, wrong magic or header CRC mismatch.
    """
    if not isinstance(header, (bytes, bytearray)):
        raise NDIProtocolError(f"BX header must be bytes, got {type(header).__name__}")
    header = bytes(header)
    if len(header) != 6:
        raise NDIProtocolError(f"BX header must be 6 bytes, got {len(header)}")
    if header[:2] != BX_MAGIC:
        raise NDIProtocolError(f"BX reply starts {header[:2].hex()}, want c4a5")
    length, crc = struct.unpack("<HH", header[2:6])
    if crc != crc16_arc(header[:4]):
        raise NDIProtocolError(f"BX header CRC mismatch: got {crc:04X}, computed {crc16_arc(header[:4]):04X}")
    return length + 8


def parse_bx(raw: bytes) -> TrackingFrame:
    """Parse a complete binary ``BX:0801`` reply.

    Layout (little-endian): ``C4 A5``, uint16 body length, uint16 header CRC; body: uint8 handle
    count; per handle uint8 handle, uint8 status (0x01 valid, 0x02 missing, 0x04 disabled); if
    valid 8 float32 (q0 qx qy qz x y z rms); unless disabled uint32 port status, uint32 frame
    number; then uint16 system status; then uint16 CRC of the body.

    Raises:
        NDIProtocolError: on any deviation, including non-finite floats.
    """
    if not isinstance(raw, (bytes, bytearray)):
        raise NDIProtocolError(f"BX reply must be bytes, got {type(raw).__name__}")
    raw = bytes(raw)
    total = bx_reply_length(raw[:6])
    if len(raw) != total:
        raise NDIProtocolError(f"BX reply is {len(raw)} bytes, header says {total}")
    body, (crc,) = raw[6:-2], struct.unpack("<H", raw[-2:])
    if crc != crc16_arc(body):
        raise NDIProtocolError(f"BX body CRC mismatch: got {crc:04X}, computed {crc16_arc(body):04X}")

    def take(fmt: str, pos: int, name: str) -> tuple[tuple, int]:
        size = struct.calcsize(fmt)
        if pos + size > len(body):
            raise NDIProtocolError(f"BX body ends inside field {name} at offset {pos}")
        return struct.unpack_from(fmt, body, pos), pos + size

    (count,), pos = take("<B", 0, "handle count")
    tools = []
    for index in range(count):
        (handle, status), pos = take("<BB", pos, f"handle[{index}]")
        quat = xyz = err = port = frame = None
        if status == _BX_VALID:
            values, pos = take("<8f", pos, f"transform[{index}]")
            if not all(math.isfinite(v) for v in values):
                raise NDIProtocolError(f"BX transform[{index}] holds a non-finite value")
            quat, xyz, err = tuple(values[:4]), tuple(values[4:7]), values[7]
            name = "VALID"
        elif status == _BX_MISSING:
            name = "MISSING"
        elif status == _BX_DISABLED:
            name = "DISABLED"
        else:
            raise NDIProtocolError(f"BX handle[{index}] status {status:#04x} not in 0x01, 0x02, 0x04")
        if status != _BX_DISABLED:
            (port, frame), pos = take("<II", pos, f"port status[{index}]")
        tools.append(ToolReport(handle, name, quat, xyz, err, port, frame))
    (system,), pos = take("<H", pos, "system status")
    if pos != len(body):
        raise NDIProtocolError(f"BX body has {len(body) - pos} trailing bytes")
    return TrackingFrame(tuple(tools), system)


def format_bx(frame: TrackingFrame) -> bytes:
    """Return the complete binary BX reply for ``frame``; the inverse of :func:`parse_bx`.

    Raises:
        ValueError: for a status BX cannot carry (UNOCCUPIED) or a missing field.
    """
    body = bytearray(struct.pack("<B", len(frame.tools)))
    codes = {"VALID": _BX_VALID, "MISSING": _BX_MISSING, "DISABLED": _BX_DISABLED}
    for tool in frame.tools:
        if tool.status not in codes:
            raise ValueError(f"BX cannot carry status {tool.status!r}; allowed: {sorted(codes)}")
        body += struct.pack("<BB", tool.handle, codes[tool.status])
        if tool.status == "VALID":
            if tool.quaternion is None or tool.position_mm is None or tool.rms_error_mm is None:
                raise ValueError(f"VALID handle {tool.handle:02X} needs quaternion, position and error")
            body += struct.pack("<8f", *tool.quaternion, *tool.position_mm, tool.rms_error_mm)
        if tool.status != "DISABLED":
            body += struct.pack("<II", tool.port_status or 0, (tool.frame_number or 0) & 0xFFFFFFFF)
    body += struct.pack("<H", frame.system_status)
    head = BX_MAGIC + struct.pack("<H", len(body))
    return head + struct.pack("<H", crc16_arc(head)) + bytes(body) + struct.pack("<H", crc16_arc(body))


def parse_phsr(text: str) -> list[tuple[int, int]]:
    """Parse a PHSR reply: 2 hex count, then per handle 2 hex handle + 3 hex handle status.

    Returns:
        A list of (handle, status) pairs.

    Raises:
        NDIProtocolError: on a malformed reply, or one that is not a str.
    """
    if not isinstance(text, str):
        raise NDIProtocolError(f"PHSR reply must be str, got {type(text).__name__}")
    count, pos = _hex_field(text, 0, 2, "handle count")
    handles = []
    for index in range(count):
        handle, pos = _hex_field(text, pos, 2, f"handle[{index}]")
        status, pos = _hex_field(text, pos, 3, f"handle status[{index}]")
        handles.append((handle, status))
    if pos != len(text):
        raise NDIProtocolError(f"PHSR reply has {len(text) - pos} trailing characters")
    return handles

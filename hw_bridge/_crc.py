"""CRC-16/ARC (polynomial 0x8005 reflected as 0xA001, initial value 0, no final XOR).

Used by the NDI Polaris serial protocol and, for simplicity, by this project's valve-board frames.
The firmware (``firmware/valve_safety.c``) implements the same CRC bit by bit.
"""

from __future__ import annotations


def _make_table() -> tuple[int, ...]:
    table = []
    for byte in range(256):
        crc = byte
        for _ in range(8):
            crc = (crc >> 1) ^ 0xA001 if crc & 1 else crc >> 1
        table.append(crc)
    return tuple(table)


_TABLE = _make_table()


def crc16_arc(data: bytes | bytearray | memoryview, crc: int = 0) -> int:
    """Return the CRC-16/ARC of ``data`` as an int in [0, 0xFFFF].

    Args:
        data: the bytes to check.
        crc: a running CRC to continue from (0 to start).
    """
    for byte in bytes(data):
        crc = (crc >> 8) ^ _TABLE[(crc ^ byte) & 0xFF]
    return crc


def crc16_hex(text: str | bytes) -> str:
    """Return the CRC-16/ARC of ASCII ``text`` as four uppercase hex digits, as NDI frames carry it."""
    data = text.encode("ascii") if isinstance(text, str) else text
    return f"{crc16_arc(data):04X}"

"""Errors raised by the hardware bridge. Every one derives from :class:`HardwareError`.

Parsers raise only their own protocol's error type (:class:`NDIProtocolError` for the tracker,
:class:`ValveProtocolError` for the valve board), whatever bytes they are given.
"""

from __future__ import annotations

from jaxsoft import JaxsoftError


class HardwareError(JaxsoftError):
    """Base class of every error the hardware bridge raises on purpose."""


class NDIProtocolError(HardwareError):
    """A tracker reply is malformed: bad CRC, bad length, bad field, or an unexpected reply."""


class NDIReplyError(NDIProtocolError):
    """The tracker answered ``ERRORxx``. ``code`` is the integer error code (e.g. 0x0D: no tool)."""

    def __init__(self, code: int, command: str = ""):
        self.code = code
        self.command = command
        super().__init__(f"tracker replied ERROR{code:02X} to {command!r}")


class NDITimeoutError(NDIProtocolError):
    """No complete tracker reply arrived within the timeout."""


class NDIResetError(NDIProtocolError):
    """The tracker answered ``RESET`` (it saw a serial break or power-cycled and is back at 9600 baud)."""


class ValveProtocolError(HardwareError):
    """A valve-board frame is malformed (bad sync, type, length or CRC) or acknowledges the wrong frame."""


class ValveTimeoutError(ValveProtocolError):
    """No complete acknowledgement arrived from the valve board within the timeout."""


class RigSafetyStop(HardwareError):
    """The rig loop stopped itself for safety (after venting); the message says why."""


class LogDirectoryError(HardwareError, ValueError):
    """A run's log folder already holds files (another run's log: refused, so two runs never mix), or it
    cannot be created or written."""


class CalibrationError(HardwareError):
    """Calibration poses are degenerate (coincident or collinear points) or a calibration file is corrupt."""

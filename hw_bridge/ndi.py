"""NDI Polaris serial protocol: the client (:class:`NDIClient`) and, re-exported here, the wire format
(framing, reply parsers for TX text and BX binary; ``_ndi_codec``) and the report types (``_ndi_frames``).

Protocol facts (``shared/FACTS.md``, from the open ndicapi and scikit-surgerynditracker sources):
a command is ``NAME:args`` + four uppercase hex CRC-16/ARC digits + ``\\r``; a text reply is
text + CRC + ``\\r``; errors are ``ERRORxx``. BX replies are binary, little-endian, starting ``C4 A5``.

Every parser here raises :class:`NDIProtocolError` (or a subclass) on any malformed input, and
nothing else. Positions are in mm in the tracker's frame; quaternions are (q0, qx, qy, qz).
"""

from __future__ import annotations

import contextlib
import time
from collections.abc import Callable, Sequence

from . import _ndi_codec
from ._errors import NDIProtocolError, NDIReplyError, NDIResetError, NDITimeoutError
from ._ndi_codec import (
    BX_MAGIC,
    COMM_BAUD_CODES,
    MAX_TEXT_REPLY,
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
from ._ndi_frames import (
    PORT_ENABLED,
    PORT_IN_PORT,
    PORT_INITIALISED,
    PORT_OUT_OF_VOLUME,
    PORT_PARTIALLY_IN_VOLUME,
    ToolReport,
    TrackingFrame,
)
from ._serial import SerialLike, set_timeout

# The wire format and the report types are re-exported: ``from hw_bridge.ndi import parse_tx`` etc.
__all__ = [
    "PORT_ENABLED",
    "PORT_INITIALISED",
    "PORT_IN_PORT",
    "PORT_OUT_OF_VOLUME",
    "PORT_PARTIALLY_IN_VOLUME",
    "NDIClient",
    "SerialLike",
    "ToolReport",
    "TrackingFrame",
    *_ndi_codec.__all__,
]

_HEX = frozenset(_ndi_codec.HEX_DIGITS)  # uppercase only, as the device sends them
PROBE_QUIET_S = 0.02  # probe_reset waits this long for the line to go quiet before asking at 9600 baud


class NDIClient:
    """A Polaris client over a pyserial-like port.

    Args:
        port: an open ``serial.Serial`` (or a virtual port with the same methods).
        timeout_s: how long to wait for each tracking reply (TX/BX) and ``command`` call, in s.
        startup_timeout_s: how long to wait for each reply during start-up and reset, in s
            (replies at 9600 baud and PINIT take far longer than a tracking frame).
        sleep: the function used for the post-COMM pause (``time.sleep`` on a real rig; the
            virtual rig passes its own clock's sleep).
    """

    def __init__(self, port: SerialLike, *, timeout_s: float = 1.0, startup_timeout_s: float = 2.0,
                 sleep: Callable[[float], None] = time.sleep):
        self.port = port
        self.timeout_s = timeout_s
        self.startup_timeout_s = startup_timeout_s
        self._timeout = timeout_s
        self._sleep = sleep
        self.handles: list[int] = []
        self.tracking = False
        self._roms: list[bytes] = []
        self._baud = 115200
        self.last_reply = b""  # the bytes of the last reply read (or of the part that came), for diagnosis

    # -- low level -------------------------------------------------------------------------

    @property
    def reply_garbled(self) -> bool:
        """True when the last reply held bytes no tracker reply holds at the right baud rate (a byte outside
        printable ASCII, CR and LF, in a reply that is not binary BX): what a reply sent at another baud
        rate looks like, e.g. the RESET a tracker sends at 9600 baud after a break or a power blip."""
        data = self.last_reply
        if data.startswith(BX_MAGIC):
            return False
        return any(not (0x20 <= b <= 0x7E or b in (0x0A, 0x0D)) for b in data)

    def _read_text(self, first: bytes, command: str) -> bytes:
        rest = self.port.read_until(b"\r", MAX_TEXT_REPLY)
        data = first + rest
        self.last_reply = data
        if not data.endswith(b"\r"):
            if len(data) >= MAX_TEXT_REPLY:
                raise NDIProtocolError(f"reply to {command!r} exceeds {MAX_TEXT_REPLY} bytes without CR")
            raise NDITimeoutError(
                f"no complete reply to {command!r} within {self._timeout} s (got {len(data)} bytes)"
            )
        return data

    def command(self, text: str, *, expect_reset: bool = False) -> str:
        """Send one command and return the reply text (CRC checked, ``ERRORxx`` raised).

        Stale input (a late reply to an earlier command) is discarded before sending.

        Raises:
            NDIReplyError: ERRORxx reply.
            NDIResetError: the device answered RESET to a command that was not a reset.
            NDITimeoutError: no complete reply within ``timeout_s``.
            NDIProtocolError: a malformed reply.
        """
        set_timeout(self.port, self._timeout)
        self.port.reset_input_buffer()
        self.port.write(frame_command(text))
        first = self.port.read(1)
        self.last_reply = first
        if not first:
            raise NDITimeoutError(f"no reply to {text!r} within {self._timeout} s")
        reply = parse_reply(self._read_text(first, text), text)
        if reply == "RESET" and not expect_reset:
            self.tracking = False
            raise NDIResetError(f"tracker answered RESET to {text!r}: it was reset and is at 9600 baud")
        return reply

    def _expect_okay(self, text: str) -> None:
        reply = self.command(text)
        if reply != "OKAY":
            raise NDIProtocolError(f"{text!r} answered {reply!r}, want 'OKAY'")

    # -- start-up --------------------------------------------------------------------------

    def reset(self) -> None:
        """Send a serial break at 9600 baud and wait for ``RESET``.

        Raises:
            NDIProtocolError: the device did not answer RESET.
        """
        self.port.baudrate = 9600
        previous, self._timeout = self._timeout, self.startup_timeout_s
        try:
            set_timeout(self.port, self._timeout)
            self.port.reset_input_buffer()
            self.port.send_break(0.25)
            first = self.port.read(1)
            if not first:
                raise NDITimeoutError(f"no RESET after a serial break within {self._timeout} s")
            reply = parse_reply(self._read_text(first, "<break>"), "<break>")
        finally:
            self._timeout = previous
        if reply != "RESET":
            raise NDIProtocolError(f"serial break answered {reply!r}, want 'RESET'")
        self.tracking = False
        self.handles = []

    def start(self, roms: Sequence[bytes], *, baud: int = 115200, reset: bool = True) -> list[int]:
        """Run the full start-up and begin tracking; return the enabled port handles.

        Sequence: break -> RESET (if ``reset``), ``INIT:``, ``COMM`` to ``baud`` (pause 100 ms,
        then change the host baud), ``PHSR:01`` + ``PHF`` to free stale handles, per ROM
        ``PHRQ`` + ``PVWR`` in 64-byte chunks, ``PHSR:02`` -> ``PINIT``, ``PHSR:03`` -> ``PENA``
        (dynamic), ``TSTART:``.

        Args:
            roms: the tool definition (.rom) file contents, one per tool, in handle order.
            baud: the baud rate for tracking.
            reset: send a serial break first (recommended: the device state is unknown).

        Raises:
            NDIProtocolError (or a subclass): any step failed; the message names the step.
        """
        if not roms:
            raise ValueError("start() needs at least one tool ROM")
        self._roms = [bytes(r) for r in roms]
        self._baud = baud
        self._timeout = self.startup_timeout_s
        try:
            return self._start(reset)
        finally:
            self._timeout = self.timeout_s

    def _start(self, reset: bool) -> list[int]:
        baud = self._baud
        if reset:
            self.reset()
        else:
            self.port.baudrate = 9600
        self._expect_okay("INIT:")
        self._expect_okay("COMM:" + comm_args(baud))
        self._sleep(0.1)
        self.port.baudrate = baud
        for handle, _ in parse_phsr(self.command("PHSR:01")):
            self._expect_okay(f"PHF:{handle:02X}")
        requested = []
        for rom in self._roms:
            reply = self.command("PHRQ:*********1****")
            if len(reply) != 2 or not set(reply) <= _HEX:
                raise NDIProtocolError(f"PHRQ answered {reply!r}, want a 2-hex-digit handle")
            handle = int(reply, 16)
            for offset in range(0, len(rom), 64):
                chunk = rom[offset:offset + 64].ljust(64, b"\x00")
                self._expect_okay(f"PVWR:{handle:02X}{offset:04X}{chunk.hex().upper()}")
            requested.append(handle)
        for handle, _ in parse_phsr(self.command("PHSR:02")):
            self._expect_okay(f"PINIT:{handle:02X}")
        enabled = []
        for handle, _ in parse_phsr(self.command("PHSR:03")):
            self._expect_okay(f"PENA:{handle:02X}D")
            enabled.append(handle)
        missing = sorted(set(requested) - set(enabled))
        if missing:
            raise NDIProtocolError(f"handles {missing} were requested but never offered for enabling")
        self._expect_okay("TSTART:")
        self.handles = requested
        self.tracking = True
        return list(requested)

    def probe_reset(self) -> bool:
        """Ask, at 9600 baud, whether the tracker was reset (after a serial break or a power blip it is back at
        9600 baud, uninitialised, and the host at the tracking baud sees only garbage or silence).

        Sends the tracking command once at 9600 baud: a CRC-valid ``ERRORxx`` (what the uninitialised
        device answers) or ``RESET`` means the device is at 9600 baud, i.e. it was reset; tracking
        is then over (``tracking`` False, the port stays at 9600 for a restart). Otherwise the port goes
        back to the tracking baud and the client is unchanged. Takes about 45 ms when the device answers
        (a 20 ms quiet wait first, then the exchange), 20 ms + the per-frame time-out when it does not.

        Returns:
            True if the tracker was reset.
        """
        previous = self.port.baudrate
        if previous == 9600:
            return False  # tracking at 9600 baud already: a reset cannot be told apart this way
        self.port.baudrate = 9600
        # Let the rest of a garbled reply arrive first (it may hold a CR that ended the read early): a RESET
        # sent at 9600 baud takes 10.4 ms; whatever has come by then is dropped by command().
        self._sleep(PROBE_QUIET_S)
        try:
            reset = self.command("TX:0801", expect_reset=True) == "RESET"  # tracking data: not reset
        except NDIReplyError:
            reset = True  # a valid ERRORxx at 9600 baud: the device is there, uninitialised
        except NDIProtocolError:
            reset = False
        if reset:
            self.tracking = False
            self.handles = []
        else:
            self.port.baudrate = previous
        return reset

    def restart(self) -> list[int]:
        """Re-run :meth:`start` with the ROMs of the last start (after a RESET)."""
        return self.start(self._roms, baud=self._baud, reset=True)

    # -- tracking --------------------------------------------------------------------------

    def read_frame(self, mode: str = "TX") -> TrackingFrame:
        """Request and parse one tracking frame (``TX:0801`` text or ``BX:0801`` binary).

        Option 0x0800 includes out-of-volume transforms, flagged in the port status.

        Raises:
            NDIProtocolError (or a subclass) on a bad, late, or missing reply.
        """
        if mode == "TX":
            return parse_tx(self.command("TX:0801"))
        if mode != "BX":
            raise ValueError(f"mode must be 'TX' or 'BX', got {mode!r}")
        set_timeout(self.port, self._timeout)
        self.port.reset_input_buffer()
        self.port.write(frame_command("BX:0801"))
        head = self.port.read(2)
        self.last_reply = head
        if len(head) < 2:
            raise NDITimeoutError(f"no BX reply within {self._timeout} s")
        if head != BX_MAGIC:  # a text reply: ERRORxx or RESET
            reply = parse_reply(self._read_text(head, "BX:0801"), "BX:0801")
            if reply == "RESET":
                self.tracking = False
                raise NDIResetError("tracker answered RESET to 'BX:0801'")
            raise NDIProtocolError(f"BX answered text {reply[:40]!r}")
        header = head + self.port.read(4)
        self.last_reply = header
        total = bx_reply_length(header)
        rest = self.port.read(total - 6)
        self.last_reply = header + rest
        if len(rest) != total - 6:
            raise NDITimeoutError(f"BX reply cut short: {6 + len(rest)} of {total} bytes")
        return parse_bx(header + rest)

    def close(self) -> None:
        """Stop tracking (``TSTOP:``); never raises, so it is safe in ``finally`` blocks."""
        if not self.tracking:
            return
        with contextlib.suppress(Exception):  # closing must not mask the original error
            self.command("TSTOP:")
        self.tracking = False

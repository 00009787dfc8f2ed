"""Stop requests from signals: while a run is active, SIGINT (Ctrl-C), SIGTERM (a supervisor's stop) and
SIGHUP (the terminal went away) only set a flag, which the run checks at safe points.

No exception is ever raised from a signal handler in the middle of other code. That keeps a signal from
interrupting an XLA compile (unwinding out of one crashed the interpreter at exit), from aborting the
shutdown path (a second Ctrl-C used to skip the vent and the log's finalisation), and from being lost
(a KeyboardInterrupt raised inside a garbage-collector callback is swallowed). Repeated signals are
recorded and change nothing: the shutdown (vent, log) always runs to its end. SIGKILL still ends the
process at once; the valve board's firmware watchdog then vents within 3 control periods.

Signals that came while the ``jaxsoft`` command was still loading are taken over on entry: the command's
loading-window handler (in place until this one replaces it) offers them through its
``recorded_stop_signals()``. ``requested`` is then already True, so a Ctrl-C pressed before the imports
were done stops the run before it opens any port.
"""

from __future__ import annotations

import os
import signal
import threading
import time
from typing import Self

__all__ = ["STOP_SIGNALS", "RunInterrupted", "StopSignals"]

STOP_SIGNALS = tuple(getattr(signal, name) for name in ("SIGINT", "SIGTERM", "SIGHUP") if hasattr(signal, name))


class RunInterrupted(Exception):
    """Raised by :meth:`StopSignals.check` at a safe point after a stop signal; ``where`` says which."""

    def __init__(self, signal_name: str, where: str):
        super().__init__(f"interrupted by {signal_name} {where}")
        self.signal_name, self.where = signal_name, where


class StopSignals:
    """A context manager: while active (main thread only), SIGINT / SIGTERM / SIGHUP set a stop request.

    On exit the previous handlers come back. Outside the main thread Python cannot install handlers;
    there the object is inert (``requested`` stays False) and signals behave as before.

    Args:
        ignore_after_stop: once a stop signal has arrived, ignore these signals on exit instead of
            restoring the previous handlers. For a command that owns its process and exits after the
            stop: a repeated signal then cannot turn a stop that is vented, logged and reported into a
            kill, nor change the exit status. Without a stop signal the previous handlers come back.

    Attributes:
        received: the signal numbers received, in order (first those taken over from the loading window).
        received_unix_s: when each arrived (``time.time()``).
    """

    def __init__(self, *, ignore_after_stop: bool = False) -> None:
        self.received: list[int] = []
        self.received_unix_s: list[float] = []
        self.ignore_after_stop = ignore_after_stop
        self.announce_repeats = True  # False once the command has reported its end: no note after that
        self._previous: dict[int, object] = {}

    def __enter__(self) -> Self:
        if threading.current_thread() is threading.main_thread():
            for sig in STOP_SIGNALS:
                self._previous[sig] = signal.signal(sig, self._handle)
            # Our handlers are in place first, then what the loading window recorded is read: a signal
            # arrives either before the swap (recorded there, taken over here) or after it (ours).
            recorder = next((h for h in self._previous.values()
                             if callable(getattr(h, "recorded_stop_signals", None))), None)
            if recorder is not None:
                taken = list(recorder.recorded_stop_signals())  # [(signal number, time.time()), ...]
                self.received[:0] = [sig for sig, _ in taken]
                self.received_unix_s[:0] = [t for _, t in taken]
        return self

    def __exit__(self, *exc_info) -> None:
        for sig, handler in self._previous.items():
            signal.signal(sig, signal.SIG_IGN if (self.ignore_after_stop and self.received) else handler)
        self._previous = {}

    def _handle(self, signum: int, frame) -> None:
        self.received.append(signum)
        self.received_unix_s.append(time.time())
        if len(self.received) > 1 and self.announce_repeats:  # os.write: safe even while code is printing
            try:
                os.write(2, f"{signal.Signals(signum).name} again: still venting and closing the log, "
                            f"please wait\n".encode())
            except OSError:
                pass

    @property
    def requested(self) -> bool:
        """True once a stop signal has arrived."""
        return bool(self.received)

    @property
    def signal_name(self) -> str | None:
        """The name of the first stop signal received ("SIGINT", ...), or None."""
        return signal.Signals(self.received[0]).name if self.received else None

    def check(self, where: str) -> None:
        """Raise :class:`RunInterrupted` if a stop signal has arrived (``where``: e.g. "during start-up")."""
        if self.received:
            raise RunInterrupted(self.signal_name, where)

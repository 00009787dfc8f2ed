"""Stop requests that arrive while the ``jaxsoft`` command is still loading.

Importing jaxsoft (JAX, XLA, the subcommand's modules) takes seconds: 2-6 s, and more on a loaded machine.
A Ctrl-C in that window used to raise a ``KeyboardInterrupt`` wherever the interpreter happened to be: in
the middle of an import (a traceback, exit -2 or 1), or inside a garbage-collector callback of JAX's, where
Python swallows it (an "Exception ignored" traceback, and the command then ran as if nothing had happened).

While :func:`install`'s handler is in place, SIGINT, SIGTERM and SIGHUP are only *recorded* (nothing is
raised, so nothing can be swallowed); the command checks :func:`requested` once its imports are done and,
if a stop came, ends before doing anything (:mod:`jaxsoft.cli`'s ``main``: one line, exit 128 + the signal
number). A subcommand that guards its own run (``OWNS_STOP_SIGNALS = True`` in its module, as ``jaxsoft rig``
has) takes the recorded signals over when it installs its own handlers: the handler it replaces offers them
through ``recorded_stop_signals()``, so none falls between the two.

The handler is installed when :mod:`jaxsoft.cli` is imported by the ``jaxsoft`` command itself (the console
script or ``python -m jaxsoft``; :func:`launched_as_command`), which happens at the top of
``jaxsoft/__init__.py``, before JAX is imported; and again (a no-op then) at the top of ``main``. A library
user's ``import jaxsoft`` changes no signal handler.

This module imports only the standard library's ``os``, ``signal``, ``sys``, ``threading`` and ``time``.
"""

from __future__ import annotations

import os
import signal
import sys
import threading
import time

__all__ = [
    "STOP_SIGNALS",
    "ignore_stop_signals",
    "install",
    "install_if_command",
    "installed",
    "is_command",
    "is_recorder",
    "launched_as_command",
    "received",
    "received_times_unix_s",
    "release",
    "requested",
    "signal_name",
]

STOP_SIGNALS = tuple(getattr(signal, name) for name in ("SIGINT", "SIGTERM", "SIGHUP") if hasattr(signal, name))

#: Module names that ``python -m`` runs as the jaxsoft command.
_COMMAND_MODULES = ("jaxsoft", "jaxsoft.__main__")


class _Recorder:
    """The signal handler: records the signal number and the time (``time.time()``); raises nothing."""

    def __init__(self) -> None:
        self.events: list[tuple[int, float]] = []  # one append per signal: never half-recorded

    def recorded_stop_signals(self) -> list[tuple[int, float]]:
        """What was recorded, ``[(signal number, time.time()), ...]``: for the handler that takes over."""
        return list(self.events)

    def __call__(self, signum: int, frame) -> None:
        self.events.append((signum, time.time()))
        if len(self.events) > 1:  # os.write: safe whatever the interrupted code is doing
            try:
                os.write(2, f"{signal.Signals(signum).name} again: stopping as soon as loading ends, "
                            f"please wait\n".encode())
            except OSError:
                pass


_recorder = _Recorder()
_previous: dict[int, object] = {}


def launched_as_command(argv: list[str] | None = None, orig_argv: list[str] | None = None) -> bool:
    """True when this process is the ``jaxsoft`` command: the console script (``sys.argv[0]`` is the
    ``jaxsoft`` script) or ``python -m jaxsoft`` (while ``-m`` imports the package, ``sys.argv[0]`` is
    ``"-m"`` and the module named after ``-m`` in ``sys.orig_argv`` is ``jaxsoft``)."""
    argv = sys.argv if argv is None else argv
    if not argv:
        return False
    name = argv[0].replace("\\", "/").rsplit("/", 1)[-1]  # either separator: a Windows launcher too
    for suffix in (".exe", "-script.pyw", "-script.py"):
        name = name.removesuffix(suffix)
    if name == "jaxsoft":
        return True
    if argv[0] != "-m":
        return False
    orig = list(getattr(sys, "orig_argv", []) if orig_argv is None else orig_argv)
    for i, arg in enumerate(orig[1:], 1):
        if arg == "-m":
            return i + 1 < len(orig) and orig[i + 1] in _COMMAND_MODULES
        if arg.startswith("-m") and not arg.startswith("--"):
            return arg[2:] in _COMMAND_MODULES
    return False


def install() -> bool:
    """Record SIGINT / SIGTERM / SIGHUP from now on instead of acting on them (idempotent). Only the main
    thread can install signal handlers: elsewhere nothing changes. Return whether the recorder is in place."""
    if _previous:
        return True
    if threading.current_thread() is not threading.main_thread():
        return False
    _reset()  # a fresh install: what an earlier, finished command recorded does not carry over
    for sig in STOP_SIGNALS:
        _previous[sig] = signal.signal(sig, _recorder)
    return True


def installed() -> bool:
    """True while :func:`install`'s handlers are in place."""
    return bool(_previous)


def is_recorder(handler) -> bool:
    """True when ``handler`` (e.g. what ``signal.signal`` returned) is this module's recorder."""
    return handler is _recorder


def release() -> None:
    """Put back the handlers :func:`install` replaced, where the recorder is still the handler (one a command
    set itself, e.g. to ignore signals after its stop, stays). The recorded signals stay readable."""
    for sig, handler in list(_previous.items()):
        if signal.getsignal(sig) is _recorder:
            signal.signal(sig, handler)
    _previous.clear()


def ignore_stop_signals() -> None:
    """Ignore SIGINT / SIGTERM / SIGHUP from now on (main thread only): for the command's own process once it
    is ending after a stop, so that another Ctrl-C cannot turn its exit into a traceback."""
    if threading.current_thread() is threading.main_thread():
        for sig in STOP_SIGNALS:
            signal.signal(sig, signal.SIG_IGN)


def received() -> list[int]:
    """The signal numbers recorded so far, in order (a copy)."""
    return [sig for sig, _ in _recorder.recorded_stop_signals()]


def received_times_unix_s() -> list[float]:
    """When each recorded signal arrived (``time.time()``), in order (a copy)."""
    return [t for _, t in _recorder.recorded_stop_signals()]


def requested() -> bool:
    """True once a stop signal has been recorded."""
    return bool(_recorder.events)


def signal_name() -> str | None:
    """The first recorded signal's name ("SIGINT", ...), or None."""
    events = _recorder.recorded_stop_signals()
    return signal.Signals(events[0][0]).name if events else None


def _reset() -> None:
    """Forget the recorded signals (the handlers are left as they are)."""
    _recorder.events.clear()


_command = False


def install_if_command() -> bool:
    """:func:`install` when this process is the ``jaxsoft`` command (:func:`launched_as_command`); return
    whether the recorder is in place."""
    global _command
    _command = launched_as_command()
    return _command and install()


def is_command() -> bool:
    """True when :func:`install_if_command` found this process to be the ``jaxsoft`` command (the process
    is the command's own, so it may ignore signals while it exits)."""
    return _command

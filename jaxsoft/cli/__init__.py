"""The ``jaxsoft`` command line: a thin dispatcher over library modules.

Each subcommand is one module exposing ``add_arguments(parser)`` and ``run(args) -> int`` (and a
one-line ``HELP``). The built-in ones live in this package; other packages add theirs through the
entry-point group ``jaxsoft.subcommands`` (``name = "package.module"``), as the rig bridge adds ``rig``, so
the core never names them. Modules are imported lazily so that ``jaxsoft --help`` stays fast and one
broken subcommand cannot break the others.
"""

from __future__ import annotations

# First, before anything heavy: when this process is the jaxsoft command, a Ctrl-C / SIGTERM / SIGHUP from
# here until the command starts is recorded, not raised (see jaxsoft._early_signals). jaxsoft/__init__.py
# imports this module before JAX, so this covers ``import jaxsoft`` too.
from .. import _early_signals

_early_signals.install_if_command()

import argparse
import importlib
import importlib.util
import os
import signal
import sys
from importlib.metadata import entry_points

#: Entry-point group through which other packages add subcommands.
ENTRY_POINT_GROUP = "jaxsoft.subcommands"

# name -> (module, one-line help)
SUBCOMMANDS: dict[str, tuple[str, str]] = {
    "calibrate": ("jaxsoft.cli.calibrate", "check the simulated robots against the paper's physical facts"),
    "collect": ("jaxsoft.cli.collect", "collect a random-actuation dataset from a simulated robot or a user plant"),
    "train": ("jaxsoft.cli.train", "train the LSTM controller on a dataset"),
    "table1": ("jaxsoft.cli.table1", "train the five Table 1 LSTM configurations and report test errors"),
    "reproduce": ("jaxsoft.cli.reproduce", "reproduce the paper's experiments on the simulated robots"),
    "evaluate": ("jaxsoft.cli.evaluate", "run a controller on a plant outside JAX along a trajectory"),
    "sweep": ("jaxsoft.cli.sweep", "vmapped sweeps over w and robot variants"),
    "bench": ("jaxsoft.cli.bench", "throughput and latency benchmarks (JSON)"),
    "adapt": ("jaxsoft.cli.adapt", "adaptive hybrid weight, gradients w.r.t. w, LSTM fine-tuned through the population"),
    "elastica-study": ("jaxsoft.cli.elastica_study", "the simulation study on PyElastica rods, and the PRB arm's fidelity to the rod"),
    "controllers": ("jaxsoft.cli.controllers", "every controller (LSTM, GRU, K, Jacobian, ARX, hybrids, CC) on every robot"),
    "import": ("jaxsoft.cli.import_recording", "import a rig's recording (CSV or .npz) into jaxsoft datasets"),
    "fingerprint": ("jaxsoft.cli.fingerprint", "the memory of a dataset: FIR shares per lag, cubic-map residual, ARX errors"),
    "identify": ("jaxsoft.cli.identify", "fit the plant's physical parameters to a dataset: a digital twin and its report"),
    "interchange": ("jaxsoft.cli.interchange", "interchangeability ratio of shared controllers against robot-specific ones"),
    "memory-plane": ("jaxsoft.cli.memory_plane", "which physics makes the LSTM necessary: the line's lag x the body's relaxation"),
}


class CLIError(Exception):
    """A user error on the command line (bad flag value, missing file); printed without a traceback."""


def plant_argument(value: str) -> str:
    """``--plant``: a registered plant name, or a robot file (a path ending in ``.json``, kept as an absolute
    path so that a resumed run finds it from any folder)."""
    from ..plants._registry import plant_names
    from ..plants._robot_file import is_robot_file

    if is_robot_file(value):
        if not os.path.isfile(value):
            raise argparse.ArgumentTypeError(f"robot file {value} does not exist (give jaxsoft identify's "
                                             "twin.json or a registered plant name)")
        return os.path.abspath(value)
    if value not in plant_names():
        raise argparse.ArgumentTypeError(f"unknown plant {value!r}; known plants: {', '.join(plant_names())}, "
                                         "or a robot file (a path ending in .json)")
    return value


def check_output(path, flag: str = "--out", *, folder: bool = False) -> None:
    """Refuse, before any work, an output location that cannot be written (one line, exit 2)."""
    from .._io import check_writable

    try:
        check_writable(path, flag, folder=folder)
    except OSError as exc:
        raise CLIError(str(exc.args[-1] if exc.args else exc)) from None


def _available(module_name: str) -> bool:
    try:
        return importlib.util.find_spec(module_name) is not None
    except ImportError:  # the module's package is missing, or fails to import: only that subcommand is lost
        return False


def plugin_subcommands() -> dict[str, tuple[str, str]]:
    """Subcommands other installed packages register (``name -> (module, help)``); a plugin whose module
    is missing is listed with a note instead of breaking the command line."""
    found = {}
    for ep in entry_points(group=ENTRY_POINT_GROUP):
        if ep.name in SUBCOMMANDS:
            continue  # a built-in subcommand cannot be replaced
        module_name = ep.value.split(":")[0].strip()
        help_text = f"(from {module_name})"
        if _available(module_name):
            try:
                help_text = getattr(importlib.import_module(module_name), "HELP", help_text)
            except Exception as exc:  # noqa: BLE001 - a broken plugin must not break the other subcommands
                help_text = f"(unavailable: {module_name} failed to import: {type(exc).__name__})"
        found[ep.name] = (module_name, help_text)
    return found


def main(argv: list[str] | None = None) -> int:
    """Run one subcommand; return its exit status (2 for a user error, 128 + the signal number when a stop
    signal arrived before the subcommand started, 130 after a Ctrl-C)."""
    # Until the subcommand runs, stop signals are only recorded (a no-op when the command's import already
    # did this); a subcommand module with OWNS_STOP_SIGNALS = True takes them over with its own handlers.
    recording = _early_signals.install()
    stopped = False
    try:
        argv = sys.argv[1:] if argv is None else argv
        commands = {**SUBCOMMANDS, **plugin_subcommands()}
        # Build only the requested subcommand's arguments, to keep start-up fast.
        parser = argparse.ArgumentParser(prog="jaxsoft", description=__doc__.splitlines()[0])
        sub = parser.add_subparsers(dest="command", metavar="COMMAND")
        for name, (module_name, help_text) in commands.items():
            p = sub.add_parser(name, help=help_text, description=help_text)
            p.set_defaults(_module=module_name)
            if argv and argv[0] == name:
                if not _available(module_name):
                    parser.error(f"subcommand '{name}' is not available in this installation")
                importlib.import_module(module_name).add_arguments(p)
        args = parser.parse_args(argv)
        if args.command is None:
            parser.print_help()
            return 2
        module = importlib.import_module(args._module)
        from .._errors import JaxsoftError

        if recording and not getattr(module, "OWNS_STOP_SIGNALS", False):
            _early_signals.release()  # from here on a Ctrl-C is a KeyboardInterrupt again (caught below)
        if recording and _early_signals.requested():  # the loading is done: honour a stop that came during it
            stopped = True
            name = _early_signals.signal_name()
            print(f"jaxsoft {args.command}: interrupted by {name} while loading, before the command started; "
                  f"nothing was run", file=sys.stderr, flush=True)
            return 128 + signal.Signals[name].value
        try:
            return int(module.run(args) or 0)
        except (CLIError, JaxsoftError) as exc:
            print(f"jaxsoft {args.command}: error: {exc}", file=sys.stderr)
            return 2
        except KeyboardInterrupt:
            stopped = True
            print(f"jaxsoft {args.command}: interrupted", file=sys.stderr)
            return 130
    finally:
        if recording:  # handlers the subcommand set itself (e.g. ignoring signals after a stop) stay
            _early_signals.release()
            if stopped and _early_signals.is_command():  # the process is ending: no traceback on exit
                _early_signals.ignore_stop_signals()


if __name__ == "__main__":
    raise SystemExit(main())

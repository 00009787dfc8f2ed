"""A stop signal while the jaxsoft command is still loading (``import jaxsoft``, JAX, the subcommand) is
recorded, never raised, and the command then ends before it starts: one line, exit 128 + the signal number,
no run, no log, no port opened. See jaxsoft._early_signals."""

from __future__ import annotations

import importlib.machinery
import os
import signal
import subprocess
import sys
import textwrap
import types
from pathlib import Path

import pytest

from jaxsoft import _early_signals
from jaxsoft.cli import SUBCOMMANDS, main

ROOT = Path(__file__).resolve().parents[2]
_SIGNALS = (signal.SIGINT, signal.SIGTERM, signal.SIGHUP)


@pytest.fixture
def handlers():
    """The test process's own handlers, put back whatever a test leaves."""
    before = {s: signal.getsignal(s) for s in _SIGNALS}
    yield before
    _early_signals.release()
    for s, h in before.items():
        signal.signal(s, h)


@pytest.mark.parametrize("argv,orig_argv,expected", [
    (["/venv/bin/jaxsoft", "rig"], None, True),  # the console script
    (["C:\\venv\\Scripts\\jaxsoft.exe", "rig"], None, True),
    (["-m", "rig"], ["python", "-m", "jaxsoft", "rig"], True),  # python -m jaxsoft, while -m imports it
    (["-m", "rig"], ["python", "-u", "-X", "dev", "-m", "jaxsoft", "rig"], True),
    (["-m", "rig"], ["python", "-mjaxsoft", "rig"], True),
    (["-m", "rig"], ["python", "-m", "jaxsoft.__main__", "rig"], True),
    (["-m", "x"], ["python", "-m", "jaxsoft.studies.something", "x"], False),  # another module of the package
    (["-m", "x"], ["python", "-m", "pytest", "-q"], False),
    (["/venv/bin/pytest", "-q"], None, False),
    (["-c"], ["python", "-c", "import jaxsoft"], False),  # a library user
    (["script.py"], None, False),
    ([], None, False),
])
def test_launched_as_command(argv, orig_argv, expected):
    assert _early_signals.launched_as_command(argv, orig_argv) is expected


def test_the_recorder_only_records_and_release_restores(handlers):
    assert _early_signals.install() and _early_signals.installed()
    assert all(_early_signals.is_recorder(signal.getsignal(s)) for s in _SIGNALS)
    os.kill(os.getpid(), signal.SIGINT)  # no KeyboardInterrupt: only recorded
    os.kill(os.getpid(), signal.SIGTERM)  # no termination either
    assert _early_signals.requested() and _early_signals.signal_name() == "SIGINT"
    assert _early_signals.received() == [signal.SIGINT, signal.SIGTERM]
    assert len(_early_signals.received_times_unix_s()) == 2
    assert _early_signals.install()  # idempotent: keeps what was recorded
    assert _early_signals.received() == [signal.SIGINT, signal.SIGTERM]
    _early_signals.release()
    assert not _early_signals.installed() and {s: signal.getsignal(s) for s in _SIGNALS} == handlers
    assert _early_signals.received() == [signal.SIGINT, signal.SIGTERM]  # still readable after release
    assert _early_signals.install() and _early_signals.received() == []  # a fresh install starts clean


def test_release_keeps_a_handler_the_command_set_itself(handlers):
    _early_signals.install()
    signal.signal(signal.SIGHUP, signal.SIG_IGN)  # e.g. the rig ignoring signals after its stop
    _early_signals.release()
    assert signal.getsignal(signal.SIGHUP) is signal.SIG_IGN
    assert signal.getsignal(signal.SIGINT) is handlers[signal.SIGINT]


def test_stop_signals_take_over_what_was_recorded_while_loading(handlers):
    from hw_bridge import StopSignals

    _early_signals.install()
    os.kill(os.getpid(), signal.SIGTERM)
    with StopSignals() as stop:
        assert stop.requested and stop.signal_name == "SIGTERM" and stop.received == [signal.SIGTERM]
        assert stop.received_unix_s == _early_signals.received_times_unix_s()
        os.kill(os.getpid(), signal.SIGINT)
        assert stop.received == [signal.SIGTERM, signal.SIGINT]
    assert _early_signals.is_recorder(signal.getsignal(signal.SIGINT))  # the recorder is back
    _early_signals.release()
    with StopSignals() as stop:  # without the recorder in place nothing is taken over
        assert not stop.requested


def _fake_subcommand(monkeypatch, name: str, *, signal_while_loading=None, owns=False):
    """A subcommand whose loading (add_arguments) receives ``signal_while_loading``; records its runs."""
    module = types.ModuleType(f"_test_sub_{name}")
    module.__spec__ = importlib.machinery.ModuleSpec(module.__name__, None)
    module.HELP, module.runs = "a test subcommand", []
    if owns:
        module.OWNS_STOP_SIGNALS = True

    def add_arguments(parser):
        if signal_while_loading is not None:
            os.kill(os.getpid(), signal_while_loading)

    def run(args):
        module.runs.append(signal.getsignal(signal.SIGINT))
        return 0

    module.add_arguments, module.run = add_arguments, run
    monkeypatch.setitem(sys.modules, module.__name__, module)
    monkeypatch.setitem(SUBCOMMANDS, name, (module.__name__, module.HELP))
    return module


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM, signal.SIGHUP])
def test_main_ends_before_the_command_after_a_signal_while_loading(handlers, monkeypatch, capsys, sig):
    module = _fake_subcommand(monkeypatch, "early", signal_while_loading=sig)
    assert main(["early"]) == 128 + sig.value
    assert module.runs == []  # no run at all
    err = capsys.readouterr().err.strip().splitlines()
    line = f"jaxsoft early: interrupted by {sig.name} while loading, before the command started; nothing was run"
    assert err == [line]
    assert {s: signal.getsignal(s) for s in _SIGNALS} == handlers  # in process: the caller's handlers back


def test_main_runs_the_command_with_its_usual_handlers_when_no_signal_came(handlers, monkeypatch):
    plain = _fake_subcommand(monkeypatch, "plain")
    owner = _fake_subcommand(monkeypatch, "owner", owns=True)
    assert main(["plain"]) == 0 and main(["owner"]) == 0
    assert plain.runs == [handlers[signal.SIGINT]]  # a KeyboardInterrupt command: the default handler again
    assert _early_signals.is_recorder(owner.runs[0])  # an owner takes the recording over itself
    assert {s: signal.getsignal(s) for s in _SIGNALS} == handlers


def test_rig_ends_with_one_line_when_the_signal_came_while_loading(handlers, capsys, tmp_path):
    """In process, through the dispatcher: the recorded signal reaches the rig's own handlers, which stop
    before any flag is used, any log folder made or any device opened."""
    _early_signals.install()
    os.kill(os.getpid(), signal.SIGINT)
    import hw_bridge.cli

    assert hw_bridge.cli.OWNS_STOP_SIGNALS
    assert main(["rig", "--virtual", "--ticks", "5", "--log", str(tmp_path / "log")]) == 130
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "interrupted by SIGINT while loading" in err[0]
    assert not (tmp_path / "log").exists()


def test_run_session_never_opens_a_device_after_a_stop(tmp_path, monkeypatch):
    """A stop that arrives while the virtual rig's plant compiles: the rig is built, but its ports stay
    closed; the log says so."""
    import jax.numpy as jnp

    from hw_bridge import StopSignals, session
    from hw_bridge.rig import read_log
    from hw_bridge.virtual import LinearTestPlant, VirtualRig

    connected = []
    monkeypatch.setattr(VirtualRig, "connect", lambda self, **kw: connected.append(kw))

    class Plant(LinearTestPlant):
        def step(self, params, state, action, key):
            os.kill(os.getpid(), signal.SIGTERM)  # while JAX traces the plant step, i.e. during start-up
            return super().step(params, state, action, key)

    cfg = session.SessionConfig(virtual=True, ticks=5, log_dir=str(tmp_path / "log"), fsync="none")
    with StopSignals() as stop:
        summary = session.run_session(cfg, plant=Plant(), params=(jnp.array([30.0, 25.0]), jnp.zeros(2)),
                                      stop=stop)
    assert connected == []
    assert summary["status"] == "interrupted" and summary["signal"] == "SIGTERM" and summary["ticks"] == 0
    assert summary["reason"] == ("interrupted by SIGTERM during start-up, before the first tick; "
                                 "no device was opened")
    meta, records = read_log(tmp_path / "log")
    assert meta["status"] == "interrupted" and meta["devices_opened"] is False and records == []
    assert meta["devices_opened_unix_s"] is None and meta["signal_unix_s"] >= meta["started_unix_s"]

    with StopSignals() as stop:  # a stop before the call: nothing is built or written at all
        os.kill(os.getpid(), signal.SIGINT)
        summary = session.run_session(session.SessionConfig(virtual=True, ticks=5, log_dir=str(tmp_path / "l2")),
                                      stop=stop)
    assert summary["status"] == "interrupted" and summary["log_dir"] is None and not (tmp_path / "l2").exists()
    assert summary["devices_opened"] is False and "no device was opened" in summary["reason"]


# ---- end to end: the real command, a signal inside its imports ------------------------------------------

# Put on PYTHONPATH for the child: when the named module starts to import, send the signal, either directly
# or from inside a garbage-collector callback (where Python swallows an exception raised by a handler).
_SITECUSTOMIZE = textwrap.dedent("""
    import gc, os, signal, sys

    TRIGGER, IN_GC = os.environ["EARLY_TRIGGER"], os.environ["EARLY_IN_GC"]
    SIG = getattr(signal, os.environ["EARLY_SIGNAL"])

    def _in_gc(phase, info):
        gc.callbacks.remove(_in_gc)
        os.kill(os.getpid(), SIG)
        sum(range(1000))  # Python code after the kill, still inside the callback: the handler runs here

    class _Finder:
        def find_spec(self, name, path=None, target=None):
            if name == TRIGGER:
                sys.meta_path.remove(self)
                if IN_GC == "1":
                    gc.callbacks.append(_in_gc)
                    gc.collect()
                else:
                    os.kill(os.getpid(), SIG)
            return None

    sys.meta_path.insert(0, _Finder())
""")


def _console_script() -> list[str]:
    script = Path(sys.executable).with_name("jaxsoft")
    return [str(script)] if script.is_file() else [sys.executable, "-m", "jaxsoft"]


@pytest.mark.parametrize("launch,trigger,sig,in_gc", [
    ("-m", "jax", "SIGINT", "1"),  # python -m jaxsoft; Ctrl-C inside a gc callback while JAX imports
    ("script", "jaxsoft.controllers", "SIGTERM", "0"),  # the console script; a stop during import jaxsoft
])
@pytest.mark.slow
def test_a_signal_during_the_imports_stops_the_command_before_it_starts(tmp_path, launch, trigger, sig, in_gc):
    hook = tmp_path / "hook"
    hook.mkdir()
    (hook / "sitecustomize.py").write_text(_SITECUSTOMIZE)
    env = dict(os.environ, PYTHONPATH=os.pathsep.join([str(hook), str(ROOT)]), EARLY_TRIGGER=trigger,
               EARLY_SIGNAL=sig, EARLY_IN_GC=in_gc)
    env.pop("PYTHONFAULTHANDLER", None)
    cmd = [sys.executable, "-m", "jaxsoft"] if launch == "-m" else _console_script()
    # --ticks 30: were the signal lost, the run would end on its own (rc 0) instead of hanging the test
    proc = subprocess.run([*cmd, "rig", "--virtual", "--ticks", "30", "--log", str(tmp_path / "log"),
                           "--no-fsync"], cwd=tmp_path, env=env, capture_output=True, text=True, timeout=240,
                          check=False)
    assert proc.returncode == 128 + signal.Signals[sig].value, proc.stderr[-3000:]
    assert proc.stderr.strip().splitlines() == [
        f"jaxsoft rig: interrupted by {sig} while loading, before the command started; nothing was run"]
    assert proc.stdout == "" and not (tmp_path / "log").exists()  # no run, no log, no port

"""Output locations and rejected configurations: every CLI checks where it will write before the work
starts (one line, exit 2), and a refused sweep leaves nothing on disk."""

import json
import os

import numpy as np
import pytest

from jaxsoft._io import check_writable
from jaxsoft.cli import main


@pytest.fixture()
def a_file(tmp_path):
    f = tmp_path / "plain_file"
    f.write_text("x")
    return f


def _unwritable_cases(tmp_path, a_file, npz_only=False):
    cases = [str(a_file / "x.npz"), str(a_file / "deeper" / "x.npz")]  # a path under a regular file
    if os.path.isdir("/proc"):
        cases.append("/proc/x.npz")  # a pseudo file system that refuses new files, even to root
    if not npz_only:
        cases += [str(a_file / "m")] + (["/proc/x"] if os.path.isdir("/proc") else [])
    return cases


def test_check_writable_probes_and_leaves_nothing(tmp_path, a_file):
    assert check_writable(tmp_path / "new" / "deeper" / "out.npz") == tmp_path / "new" / "deeper" / "out.npz"
    assert not (tmp_path / "new").exists() and sorted(p.name for p in tmp_path.iterdir()) == ["plain_file"]
    with pytest.raises(NotADirectoryError, match="plain_file is a file, not a folder; give a path in a folder"):
        check_writable(a_file / "out.npz", "--out")
    with pytest.raises(IsADirectoryError, match="is a folder; give a file name"):
        check_writable(tmp_path, "--out")
    with pytest.raises(NotADirectoryError, match="is a file, not a folder; give a new or existing folder"):
        check_writable(a_file, "--out", folder=True)
    if os.path.isdir("/proc"):
        with pytest.raises(OSError, match=r"--log /proc/x: cannot write in /proc \(.*\); give a path in a "
                                          r"writable folder$"):
            check_writable("/proc/x", "--log", folder=True)


# Every flag of every subcommand that names where the command writes, with the least arguments that reach
# the command's output check ("{}": the output path; "{data}": a file that is never read, because the output
# check comes before any work). A new subcommand or output flag must be added here
# (test_every_output_flag_is_covered), so that it cannot go without the check.
OUTPUT_FLAGS = {
    ("collect", "--out"): ["collect", "--robot", "alpha0", "--samples", "50", "--out", "{}"],
    ("train", "--out"): ["train", "--data", "{data}", "--out", "{}"],
    ("table1", "--out"): ["table1", "--data", "{data}", "--out", "{}"],
    ("table1", "--checkpoints"): ["table1", "--data", "{data}", "--out", "{ok}/t1.md", "--checkpoints", "{}"],
    ("reproduce", "--out"): ["reproduce", "--quick", "--out", "{}"],
    ("evaluate", "--out"): ["evaluate", "--plant", "nowhere_module:Nothing", "--out", "{}"],
    ("sweep", "--out"): ["sweep", "--out", "{}", "--variants", "2", "--weights", "0.1", "--trials", "1",
                         "--targets", "4", "--trajectories", "A", "--no-progress", "--no-plot",
                         "--random-init", "1-2-4"],
    ("bench", "--out"): ["bench", "--batches", "1", "--ticks", "2", "--lstm", "1-2-4", "--out", "{}"],
    ("adapt", "--out"): ["adapt", "--quick", "--random-init", "1-2-4", "--out", "{}"],
    ("elastica-study", "--out"): ["elastica-study", "--out", "{}"],
    ("controllers", "--out"): ["controllers", "--quick", "--out", "{}"],
    ("rig", "--log"): ["rig", "--virtual", "--ticks", "3", "--no-fsync", "--log", "{}"],
    ("import", "--out"): ["import", "{data}", "--out", "{}", "--positions", "x,y", "--actions", "a,b",
                          "--position-unit", "mm", "--positions-after-actions"],
    ("fingerprint", "--out"): ["fingerprint", "{data}", "--out", "{}"],
    ("identify", "--out"): ["identify", "--data", "{data}", "--out", "{}"],
    ("interchange", "--out"): ["interchange", "--quick", "--out", "{}"],
    ("memory-plane", "--out"): ["memory-plane", "--quick", "--out", "{}"],
}
_NPZ_ONLY = {"collect", "import"}  # their --out must name a .npz file (another name: its own one-line refusal)
# Commands whose message does not yet say what to give instead (their own OSError text, still one line).
_NO_ADVICE_YET = {("controllers", "--out")}


def _output_flags(parser) -> set[str]:
    return {a.option_strings[0] for a in parser._actions
            if a.dest in ("out", "log_dir", "checkpoints")
            or any(o.startswith(("--out", "--log", "--save", "--checkpoints")) for o in a.option_strings)}


def test_every_output_flag_is_covered():
    import argparse
    import importlib

    from jaxsoft.cli import SUBCOMMANDS, plugin_subcommands

    found = set()
    for name, (module, _) in {**SUBCOMMANDS, **plugin_subcommands()}.items():
        parser = argparse.ArgumentParser()
        importlib.import_module(module).add_arguments(parser)
        found |= {(name, flag) for flag in _output_flags(parser)}
    assert ("rig", "--log") in found and ("adapt", "--out") in found
    assert found == set(OUTPUT_FLAGS), "add the new output flag to OUTPUT_FLAGS (and check it before any work)"


@pytest.mark.parametrize("key", sorted(OUTPUT_FLAGS), ids=lambda k: f"{k[0]}{k[1]}")
def test_unwritable_output_is_refused_before_the_work(tmp_path, a_file, capsys, monkeypatch, key):
    command, flag = key
    if command == "elastica-study":  # the output check must not depend on PyElastica being installed
        from jaxsoft.studies import _elastica_study

        monkeypatch.setattr(_elastica_study, "elastica_available", lambda: True)
    if command == "rig":
        from jax import numpy as jnp

        from hw_bridge import session
        from hw_bridge.virtual import LinearTestPlant

        monkeypatch.setattr(session, "_virtual_plant", lambda robot, period: (
            LinearTestPlant(period_s=period), (jnp.array([30.0, 25.0]), jnp.zeros(2))))
    data = tmp_path / "missing.npz"  # never read: the output check comes first
    ok = tmp_path / "ok"
    for target in _unwritable_cases(tmp_path, a_file, npz_only=command in _NPZ_ONLY):
        argv = [a.format(target, data=data, ok=ok) if "{" in a else a for a in OUTPUT_FLAGS[key]]
        assert main(argv) == 2, argv
        captured = capsys.readouterr()
        err = captured.err.strip().splitlines()
        assert len(err) == 1 and f"jaxsoft {command}: error: " in err[0] and flag in err[0], err
        assert target in err[0] and "Traceback" not in captured.err and "[Errno" not in err[0], err
        if key not in _NO_ADVICE_YET:
            assert "; give a" in err[0], err
    assert sorted(p.name for p in tmp_path.iterdir()) == ["plain_file"]  # nothing was created


def _sweep_args(out, *extra):
    return ["sweep", "--out", str(out), "--variants", "2", "--weights", "0.1", "--trials", "1",
            "--targets", "4", "--trajectories", "A", "--no-progress", "--no-plot", *extra]


@pytest.mark.parametrize("bad", [
    ["--random-init", "4-x-8"],
    ["--trajectories", "Z", "--random-init", "1-2-4"],
    ["--checkpoint", "{empty}"],
    ["--checkpoint", "{garbage}"],
])
@pytest.mark.slow
def test_a_refused_sweep_writes_nothing_and_the_corrected_one_runs(tmp_path, capsys, bad):
    empty = tmp_path / "empty.msgpack"
    empty.write_bytes(b"")
    garbage = tmp_path / "garbage.msgpack"
    garbage.write_bytes(np.random.default_rng(0).bytes(64))
    out = tmp_path / "sweep"
    args = [a.format(empty=empty, garbage=garbage) for a in bad]
    if "--trajectories" in args:
        argv = _sweep_args(out)
        i = argv.index("--trajectories")
        del argv[i:i + 2]
        argv += args
    else:
        argv = _sweep_args(out, *args)
    assert main(argv) == 2
    assert "error" in capsys.readouterr().err
    assert not out.exists() or not any(out.rglob("*"))  # no manifest, no chunk folder contents
    assert main(_sweep_args(out, "--random-init", "1-2-4")) == 0
    manifest = json.loads((out / "manifest.json").read_text())
    assert manifest["config"]["lstm"]["random_init"] == "1-2-4"


def test_elastica_study_rejects_bad_flags_by_name(capsys, monkeypatch):
    from jaxsoft.cli import main
    from jaxsoft.studies import _elastica_study

    assert main(["elastica-study", "--parts", "study,nothing"]) == 2
    assert "--parts must list study and/or fidelity" in capsys.readouterr().err
    assert main(["elastica-study", "--elements", "3"]) == 2
    assert "--elements must be >= 4" in capsys.readouterr().err
    monkeypatch.setattr(_elastica_study, "elastica_available", lambda: False)
    assert main(["elastica-study", "--quick"]) == 2
    assert 'pip install "jaxsoft[elastica]"' in capsys.readouterr().err


def test_sweep_robot_names_a_robot_file_as_plant_does(tmp_path, capsys):
    """``jaxsoft sweep --robot twin.json`` is ``--plant twin.json``; a registered plant there, or both flags,
    are refused by name."""
    import argparse

    import jaxsoft
    from jaxsoft.cli import sweep

    robot = tmp_path / "twin.json"
    jaxsoft.save_robot(robot, jaxsoft.named_robot("alpha0"), name="twin",
                       workspace={"side": 60.0, "centre": [0.0, 0.0]})

    def config(*argv):
        parser = argparse.ArgumentParser()
        sweep.add_arguments(parser)
        return sweep.config_from_args(parser.parse_args(["--out", str(tmp_path / "o"), "--random-init", "1-2-4",
                                                         *argv]))

    assert config("--robot", str(robot)) == config("--plant", str(robot))
    assert config("--robot", str(robot)).plant == str(robot)
    with pytest.raises(jaxsoft.ConfigError, match="give one of them"):
        config("--robot", str(robot), "--plant", "arm")
    assert main(["sweep", "--robot", "arm", "--out", str(tmp_path / "o")]) == 2
    assert "robot file" in capsys.readouterr().err

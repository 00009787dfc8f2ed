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


def _unwritable_cases(tmp_path, a_file):
    cases = [str(a_file / "m"), str(a_file / "x.npz")]  # a path under a regular file
    if os.path.isdir("/proc"):
        cases.append("/proc/x.npz")  # a pseudo file system that refuses new files, even to root
    return cases


def test_check_writable_probes_and_leaves_nothing(tmp_path, a_file):
    assert check_writable(tmp_path / "new" / "deeper" / "out.npz") == tmp_path / "new" / "deeper" / "out.npz"
    assert not (tmp_path / "new").exists() and sorted(p.name for p in tmp_path.iterdir()) == ["plain_file"]
    with pytest.raises(NotADirectoryError, match="plain_file is a file"):
        check_writable(a_file / "out.npz", "--out")
    with pytest.raises(IsADirectoryError, match="is a folder"):
        check_writable(tmp_path, "--out")
    with pytest.raises(NotADirectoryError, match="is a file, not a folder"):
        check_writable(a_file, "--out", folder=True)


@pytest.mark.parametrize("command", [
    ["collect", "--robot", "alpha0", "--samples", "50", "--out", "{}"],
    ["train", "--data", "{data}", "--out", "{}"],
    ["table1", "--data", "{data}", "--out", "{}"],
    ["bench", "--batches", "1", "--ticks", "2", "--lstm", "1-2-4", "--out", "{}"],
])
def test_unwritable_out_is_refused_before_the_work(tmp_path, a_file, capsys, command):
    data = tmp_path / "missing.npz"  # never read: the output check comes first
    for target in _unwritable_cases(tmp_path, a_file):
        if command[0] == "collect" and not target.endswith(".npz"):
            continue
        argv = [a.format(target, data=data) if "{" in a else a for a in command]
        assert main(argv) == 2, argv
        err = capsys.readouterr().err.strip().splitlines()
        assert len(err) == 1 and "--out" in err[0] and "Traceback" not in err[0], err


def _sweep_args(out, *extra):
    return ["sweep", "--out", str(out), "--variants", "2", "--weights", "0.1", "--trials", "1",
            "--targets", "4", "--trajectories", "A", "--no-progress", "--no-plot", *extra]


@pytest.mark.parametrize("bad", [
    ["--random-init", "4-x-8"],
    ["--trajectories", "Z", "--random-init", "1-2-4"],
    ["--checkpoint", "{empty}"],
    ["--checkpoint", "{garbage}"],
])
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

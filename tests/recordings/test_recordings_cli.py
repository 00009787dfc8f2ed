"""``jaxsoft import`` and ``jaxsoft fingerprint`` from the command line (in-process)."""

from __future__ import annotations

import json

import numpy as np
import pytest
from _rec_helpers import embed, high_rate, rotation, write_csv

from jaxsoft.cli import main
from jaxsoft.learn._dataset import load_dataset

FLAGS = ["--positions", "x,y,z", "--actions", "u0,u1,u2", "--position-unit", "m", "--positions-after-actions",
         "--period", "0.5"]


@pytest.fixture(scope="module")
def recordings(tmp_path_factory):
    folder = tmp_path_factory.mktemp("rig")
    paths = []
    for k in range(2):
        rng = np.random.default_rng(10 + k)
        t, tip, cmd, _ = high_rate(rng, n_commands=320, m=3)
        p = embed(tip, rotation()) / 1000
        cols = {"time": t, "x": p[:, 0], "y": p[:, 1], "z": p[:, 2], **{f"u{j}": cmd[:, j] for j in range(3)}}
        if k == 1:  # a frozen marker over a period boundary: cut into two segments
            for c in ("x", "y", "z"):
                cols[c][3991:4031] = cols[c][3990]
        paths.append(write_csv(folder / f"session{k}.csv", cols))
    return paths


def test_import_writes_datasets_and_says_what_it_cut(recordings, tmp_path, capsys):
    assert main(["import", str(recordings[1]), "--out", str(tmp_path / "s1.npz"), *FLAGS]) == 0
    out = capsys.readouterr().out
    assert "dropout (frozen)" in out and "rows 3992-4031 (lines 3993-4032)" in out and "cut periods" in out
    segs = sorted(tmp_path.glob("s1.seg*.npz"))
    assert [p.name for p in segs] == ["s1.seg00.npz", "s1.seg01.npz"] and not (tmp_path / "s1.npz").exists()
    for p in segs:
        ds = load_dataset(p)
        assert ds.actions.shape[1] == 3 and ds.positions.shape[1] == 2 and ds.metadata["recording"]["segment"]["of"] == 2


def test_import_several_into_a_folder_with_json(recordings, tmp_path, capsys):
    assert main(["import", *map(str, recordings), "--out", str(tmp_path / "all"), *FLAGS, "--json"]) == 0
    reports = json.loads(capsys.readouterr().out)
    assert [len(r["written"]) for r in reports] == [1, 2] and reports[0]["period_s"] == 0.5
    assert (tmp_path / "all" / "session0.npz").is_file()


def test_import_from_a_mapping_file(recordings, tmp_path, capsys):
    (tmp_path / "rig.toml").write_text('positions = ["x", "y", "z"]\nactions = ["u0", "u1", "u2"]\n'
                                       'position_unit = "m"\nalignment = "after"\naction_range = [0, 6]\n')
    assert main(["import", str(recordings[0]), "--out", str(tmp_path / "m.npz"), "--map", str(tmp_path / "rig.toml"),
                 "--period", "0.25"]) == 0
    ds = load_dataset(tmp_path / "m.npz")
    assert ds.period_s == 0.25 and ds.metadata["recording"]["actions"]["range"] == [[0.0, 6.0]] * 3


@pytest.mark.parametrize(("extra", "message"), [
    (["--actions", "u0,u9"], "no column 'u9'"),
    (["--period", "0.01"], "cannot support it"),
    (["--action-range", "0:3"], "outside the stated range [0, 3]"),
    (["--action-range", "zero:six"], "--action-range: 'zero:six' is not LO:HI"),
])
def test_import_errors_are_one_line_and_exit_2(recordings, tmp_path, capsys, extra, message):
    assert main(["import", str(recordings[0]), "--out", str(tmp_path / "e.npz"), *FLAGS, *extra]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("jaxsoft import: error: ") and message in err and "\n" not in err


def test_import_needs_the_unit_and_the_alignment(recordings, tmp_path, capsys):
    assert main(["import", str(recordings[0]), "--out", str(tmp_path / "e.npz"), "--positions", "x,y,z",
                 "--actions", "u0,u1,u2"]) == 2
    err = capsys.readouterr().err
    assert "give --position-unit" in err and "--positions-after-actions or --positions-before-actions" in err


def test_fingerprint_of_an_imported_recording(recordings, tmp_path, capsys):
    main(["import", str(recordings[1]), "--out", str(tmp_path / "s.npz"), *FLAGS])
    capsys.readouterr()
    segs = sorted(map(str, tmp_path.glob("s.seg*.npz")))
    assert main(["fingerprint", *segs, "--json", "--out", str(tmp_path / "fp"), "--lags", "6"]) == 0
    fp = json.loads(capsys.readouterr().out)
    assert fp["n_segments"] == 2 and len(fp["fir"]["shares"]) == 7 and fp["act_dim"] == 3
    # a first-order robot with tau = 0.2 s seen at 0.5 s periods: most of it within the period
    assert fp["fir"]["share_lag0"] > 0.6
    assert json.loads((tmp_path / "fp" / "fingerprint.json").read_text())["fir"] == fp["fir"]
    assert (tmp_path / "fp" / "fir_shares.png").read_bytes()[:4] == b"\x89PNG"
    assert main(["fingerprint", segs[1]]) == 0
    assert "FIR shares (tail dyadic): lag 0" in capsys.readouterr().out


def test_fingerprint_refuses_mixed_periods(recordings, tmp_path, capsys):
    main(["import", str(recordings[0]), "--out", str(tmp_path / "a.npz"), *FLAGS])
    main(["import", str(recordings[0]), "--out", str(tmp_path / "b.npz"), *FLAGS[:-1], "0.25"])
    capsys.readouterr()
    assert main(["fingerprint", str(tmp_path / "a.npz"), str(tmp_path / "b.npz")]) == 2
    assert "different periods" in capsys.readouterr().err

"""``jaxsoft.import_recording`` on synthetic recordings: every kind of bad input gets a specific error naming
the file, row and column; dropouts are cut into reported segments; units, the plane of motion, the
action ranges, the resampling and any number of actuators come out as stated."""

from __future__ import annotations

import json

import numpy as np
import pytest
from _rec_helpers import embed, high_rate, rotation, write_csv

from jaxsoft._errors import ConfigError, DatasetError
from jaxsoft.learn._dataset import load_dataset
from jaxsoft.recordings import ImportSpec, fit_plane, import_recording, load_mapping, write_import
from jaxsoft.recordings._import import segment_paths

POS = ("x", "y", "z")


def _rec(rng, m=2, n_commands=120, **kw):
    t, tip, cmd, B = high_rate(rng, n_commands=n_commands, m=m, **kw)
    return t, tip, cmd, B


def _columns(t, tip, cmd, R=None, unit_scale=1e-3):
    R = rotation() if R is None else R
    p = embed(tip, R) * unit_scale
    cols = {"time": t + 1.7e9, "x": p[:, 0], "y": p[:, 1], "z": p[:, 2]}
    cols.update({f"u{k}": cmd[:, k] for k in range(cmd.shape[1])})
    return cols


def _spec(m=2, **kw):
    base = {"positions": POS, "actions": tuple(f"u{k}" for k in range(m)), "alignment": "after", "position_unit": "m",
                "period_s": 0.5}
    base.update(kw)
    return ImportSpec(**base)


@pytest.fixture(scope="module")
def clean(tmp_path_factory):
    rng = np.random.default_rng(0)
    t, tip, cmd, _ = _rec(rng)
    path = write_csv(tmp_path_factory.mktemp("rec") / "clean.csv", _columns(t, tip, cmd))
    return path, t, tip, cmd


def test_clean_recording_resamples_to_held_commands_and_period_end_positions(clean):
    path, t, tip, cmd = clean
    res = import_recording(path, _spec())
    assert len(res.segments) == 1 and res.report["cuts"] == [] and res.report["dropouts"] == []
    seg = res.segments[0]
    # a period of 0.5 s on commands held 0.5 s holds one command: the actions are the commands themselves
    # (mapped from the data's own range onto [-1, 1]), up to the log's sampling at the period's edges
    lo, hi = cmd.min(axis=0), cmd.max(axis=0)
    scaled = 2 * (cmd - lo) / (hi - lo) - 1
    held = scaled[::50][1:1 + seg.n_samples]
    assert np.allclose(seg.actions, held, atol=0.03)
    assert res.report["resampling"]["mode"] == "resampled" and res.period_s == 0.5
    # positions: the in-plane tip, up to a rotation/reflection in the plane and the centroid
    pos = seg.positions - seg.positions.mean(axis=0)
    ref = tip[np.searchsorted(t, t[0] + res.report["resampling"]["grid_t0_s"] + 0.5 * np.arange(seg.n_samples + 1)
                              + 1e-9, side="right") - 1]
    ref = ref - ref.mean(axis=0)
    assert np.allclose(np.linalg.norm(pos[:, None] - pos[None], axis=-1),
                       np.linalg.norm(ref[:, None] - ref[None], axis=-1), atol=1e-3)


def test_default_period_is_the_commands_own_rate(clean):
    path, *_ = clean
    res = import_recording(path, _spec(period_s=None))
    assert res.period_s == pytest.approx(0.5)
    assert res.report["resampling"]["period_source"].startswith("the commands' own rate")


def test_written_segments_load_and_keep_every_choice(clean, tmp_path):
    path, *_ = clean
    res = import_recording(path, _spec(robot="rig7", action_range=((0.0, 6.0),)))
    (out,) = write_import(res, tmp_path / "rig7.npz")
    ds = load_dataset(out)
    assert ds.robot == "rig7" and ds.period_s == 0.5 and ds.metadata["source"] == "rig"
    rec = ds.metadata["recording"]
    assert rec["actions"]["range"] == [[0.0, 6.0], [0.0, 6.0]] and rec["actions"]["range_source"] == "stated"
    assert rec["plane"]["out_of_plane_rms_mm"] < 1e-6 and len(rec["plane"]["basis"]) == 2
    assert rec["spec"]["alignment"] == "after" and rec["segment"] == {**res.segments[0].record(), "index": 0,
                                                                       "of": 1, "files": ["rig7.npz"]}
    json.dumps(ds.metadata)  # all JSON


def test_missing_column_names_file_header_and_column(clean):
    path, *_ = clean
    with pytest.raises(DatasetError, match=r"clean\.csv, line 1 \(header\): no column 'u7'.*the header has"):
        import_recording(path, _spec(actions=("u0", "u7")))


def test_non_numeric_cell_names_row_line_and_column(tmp_path, clean):
    _, t, tip, cmd = clean
    path = write_csv(tmp_path / "bad.csv", _columns(t, tip, cmd), overrides={(41, "u1"): "3,1"})
    with pytest.raises(DatasetError, match=r"bad\.csv, row 42 \(line 43\), column 'u1': '3,1' is not a number"):
        import_recording(path, _spec())


def test_nan_in_an_action_is_an_error_nan_in_a_position_is_a_dropout(tmp_path, clean):
    _, t, tip, cmd = clean
    bad = write_csv(tmp_path / "nan_u.csv", _columns(t, tip, cmd), overrides={(100, "u0"): "nan"})
    with pytest.raises(DatasetError, match=r"nan_u\.csv, row 101 \(line 102\), column 'u0': value 'nan' is missing"):
        import_recording(bad, _spec())
    # a dropout strictly inside a period (boundaries at 0.49 + 0.5 k s: rows 49 + 50 k) is reported, cuts nothing
    inside = {(i, c): "" for i in range(3000, 3004) for c in ("x", "z")}
    res = import_recording(write_csv(tmp_path / "nan_in.csv", _columns(t, tip, cmd), overrides=inside), _spec())
    (ev,) = res.report["dropouts"]
    assert ev["kind"] == "missing" and ev["rows"] == [3000, 3003] and ev["columns"] == ["x", "z"]
    assert "rows 3001-3004 (lines 3002-3005)" in ev["where"]
    assert len(res.segments) == 1 and res.report["cuts"] == []
    # one over a boundary (row 2999, t = 29.99 s) cuts the two periods that share it
    across = {(i, "y"): "nan" for i in range(2996, 3003)}
    res = import_recording(write_csv(tmp_path / "nan_b.csv", _columns(t, tip, cmd), overrides=across), _spec())
    assert len(res.segments) == 2 and len(res.report["cuts"]) == 1
    cut = res.report["cuts"][0]
    assert cut["periods"] == [58, 59] and "missing marker samples" in cut["causes"][0]
    a, b = res.segments
    assert a.first_period + a.n_samples == 58 and b.first_period == 60


def test_frozen_marker_is_cut_and_a_marker_at_rest_is_kept(tmp_path, clean):
    _, t, tip, cmd = clean
    cols = _columns(t, tip, cmd)
    for c in POS:  # the tracker repeats row 4990 for 0.4 s while the robot moves on (over row 4999, a boundary)
        cols[c] = cols[c].copy()
        cols[c][4991:5031] = cols[c][4990]
    # and a stretch at rest: the robot holds still for 0.4 s, the marker repeats and leaves by 1 micrometre
    for c in POS:
        v = cols[c]
        v[4001:4040] = v[4000]
        v[4040:] += v[4000] - v[4040] + 1e-6
    path = write_csv(tmp_path / "frozen.csv", cols)
    res = import_recording(path, _spec(frozen_jump_mm=0.5))
    frozen = [e for e in res.report["dropouts"] if e["kind"] == "frozen"]
    assert [e["rows"] for e in frozen] == [[4991, 5030]]
    assert frozen[0]["duration_s"] == pytest.approx(0.40, abs=0.011) and frozen[0]["jump_mm"] > 0.5
    assert len(res.segments) == 2 and res.report["cuts"][0]["periods"] == [98, 99]
    # frozen_jump_mm = 0: every repeat of 0.1 s or more is a dropout, the stretch at rest too
    res0 = import_recording(path, _spec(frozen_jump_mm=0.0))
    assert [e["rows"][0] for e in res0.report["dropouts"] if e["kind"] == "frozen"] == [4001, 4991]


def test_time_going_backwards_names_the_row(tmp_path, clean):
    _, t, tip, cmd = clean
    cols = _columns(t, tip, cmd)
    cols["time"] = cols["time"].copy()
    cols["time"][777] = cols["time"][775]
    path = write_csv(tmp_path / "back.csv", cols, fmt="{:.6f}")
    with pytest.raises(DatasetError, match=r"back\.csv, row 778 \(line 779\), column 'time': time goes backwards"):
        import_recording(path, _spec())


def test_a_period_the_data_cannot_support(clean):
    path, *_ = clean
    with pytest.raises(DatasetError, match=r"clean\.csv, row \d+ \(line \d+\), column 'time'.*samples come every "
                                           r"0\.01 s.*cannot support it"):
        import_recording(path, _spec(period_s=0.015))


def test_a_gap_in_time_is_cut(tmp_path, clean):
    _, t, tip, cmd = clean
    keep = np.ones(t.size, bool)
    keep[4000:4100] = False  # one second missing from the log
    cols = {k: v[keep] for k, v in _columns(t, tip, cmd).items()}
    res = import_recording(write_csv(tmp_path / "gap.csv", cols), _spec())
    assert len(res.segments) == 2
    assert any("gap of 1.010 s" in c for c in res.report["cuts"][0]["causes"])


@pytest.mark.parametrize("m", [2, 3, 4])
def test_any_number_of_actuators(tmp_path, m):
    rng = np.random.default_rng(m)
    t, tip, cmd, _ = _rec(rng, m=m, n_commands=60)
    res = import_recording(write_csv(tmp_path / f"m{m}.csv", _columns(t, tip, cmd)), _spec(m=m))
    (seg,) = res.segments
    assert seg.actions.shape[1] == m and seg.positions.shape[1] == 2 and seg.n_samples == 59
    # the data's own range of each actuator onto [-1, 1]; a period of 0.5 s holds one command each
    lo, hi = cmd.min(axis=0), cmd.max(axis=0)
    assert np.allclose(seg.actions, (2 * (cmd - lo) / (hi - lo) - 1)[::50][1:60], atol=0.03)
    assert res.report["actions"]["columns"] == [f"u{k}" for k in range(m)]


def test_mm_and_m_give_the_same_dataset(tmp_path, clean):
    _, t, tip, cmd = clean
    in_m = import_recording(write_csv(tmp_path / "m.csv", _columns(t, tip, cmd, unit_scale=1e-3), fmt="{:.12g}"),
                            _spec())
    in_mm = import_recording(write_csv(tmp_path / "mm.csv", _columns(t, tip, cmd, unit_scale=1.0), fmt="{:.12g}"),
                             _spec(position_unit="mm"))
    assert np.allclose(in_m.segments[0].positions, in_mm.segments[0].positions, atol=1e-6)
    wrong = import_recording(tmp_path / "m.csv", _spec(position_unit="mm"))  # metres read as mm: 1000 x smaller
    span = np.ptp(in_mm.segments[0].positions, axis=0)
    assert np.allclose(np.ptp(wrong.segments[0].positions, axis=0) * 1000, span, rtol=1e-6)


def test_plane_projection_recovers_a_known_in_plane_trajectory():
    rng = np.random.default_rng(1)
    xy = np.cumsum(rng.normal(0, 1.0, (500, 2)), axis=0) * 3.0
    R = rotation(7)
    plane = fit_plane(embed(xy, R))
    got = plane.project(embed(xy, R))
    # a rigid motion in the plane: the orthogonal Procrustes fit is exact
    a, b = xy - xy.mean(axis=0), got - got.mean(axis=0)
    u, _, vt = np.linalg.svd(b.T @ a)
    assert np.allclose(b @ (u @ vt), a, atol=1e-9)
    assert plane.out_of_plane_rms_mm < 1e-9
    assert np.allclose(np.abs(plane.normal), np.abs(R[:, 2]), atol=1e-9)
    assert np.allclose(plane.basis @ plane.basis.T, np.eye(2), atol=1e-12)


def test_plane_axes_follow_the_tracker_axes():
    rng = np.random.default_rng(2)
    xz = rng.normal(0, 10, (300, 2))
    p = np.stack([xz[:, 0], 0.02 * xz[:, 1] + 353.0, xz[:, 1]], axis=1)  # moves in x and z, y almost still
    plane = fit_plane(p)
    assert plane.basis[0] @ [1, 0, 0] > 0.99 and plane.basis[1] @ [0, 0, 1] > 0.99


def test_positions_on_a_line_have_no_plane():
    s = np.linspace(0, 1, 50)[:, None]
    with pytest.raises(DatasetError, match="lie on a line"):
        fit_plane(s * np.array([[1.0, 2.0, 3.0]]))


def test_stated_range_refuses_values_outside_it(clean):
    path, *_ = clean
    with pytest.raises(DatasetError, match=r"clean\.csv, row \d+ \(line \d+\), column 'u\d': action .* outside the "
                                           r"stated range \[0, 5\]"):
        import_recording(path, _spec(action_range=((0.0, 5.0),)))


def test_npz_arrays_in_either_layout(tmp_path, clean):
    _, t, tip, cmd = clean
    p = embed(tip, rotation()) * 1e-3
    np.savez(tmp_path / "tn.npz", time=t, pos=p, cmd=cmd)
    np.savez(tmp_path / "nt.npz", time=t, pos=p.T, cmd=cmd.T)
    a = import_recording(tmp_path / "tn.npz", _spec(positions=("pos",), actions=("cmd",)))
    b = import_recording(tmp_path / "nt.npz", _spec(positions=("pos",), actions=("cmd",)))
    assert b.report["layout"] == {"pos": "(d, T)", "cmd": "(d, T)"} and a.report["layout"]["pos"] == "(T, d)"
    assert np.allclose(a.segments[0].positions, b.segments[0].positions)
    assert a.report["columns"]["actions"] == ["cmd[0]", "cmd[1]"]
    np.savez(tmp_path / "short.npz", time=t, pos=p, cmd=cmd[:-5])
    with pytest.raises(DatasetError, match=r"short\.npz: the arrays have different numbers of samples"):
        import_recording(tmp_path / "short.npz", _spec(positions=("pos",), actions=("cmd",)))
    cmd_nan = cmd.copy()
    cmd_nan[12, 1] = np.nan
    np.savez(tmp_path / "nan.npz", time=t, pos=p, cmd=cmd_nan)
    with pytest.raises(DatasetError, match=r"nan\.npz, index 12 of 'cmd\[1\]'"):
        import_recording(tmp_path / "nan.npz", _spec(positions=("pos",), actions=("cmd",)))
    with pytest.raises(DatasetError, match=r"tn\.npz: no array 'nope'"):
        import_recording(tmp_path / "tn.npz", _spec(positions=("pos",), actions=("nope",)))


def test_rows_that_are_periods_follow_the_declared_alignment(tmp_path):
    rng = np.random.default_rng(5)
    n = 80
    cols = {"px": rng.normal(size=n).cumsum(), "py": rng.normal(size=n).cumsum(), "a0": rng.uniform(-50, 50, n),
            "a1": rng.uniform(-50, 50, n)}
    path = write_csv(tmp_path / "rows.csv", cols)
    spec = {"positions": ("px", "py"), "actions": ("a0", "a1"), "position_unit": "mm", "period_s": 0.3,
                "action_range": ((-50.0, 50.0),), "time": None}
    after = import_recording(path, ImportSpec(alignment="after", **spec)).segments[0]
    before = import_recording(path, ImportSpec(alignment="before", **spec)).segments[0]
    a = np.stack([cols["a0"], cols["a1"]], axis=1) / 50.0
    assert np.allclose(after.actions, a[1:]) and np.allclose(before.actions, a[:-1])
    assert np.allclose(after.positions, np.stack([cols["px"], cols["py"]], axis=1))
    with pytest.raises(ConfigError, match="no time column; give the control period"):
        import_recording(path, ImportSpec(alignment="after", **{**spec, "period_s": None}))


def test_short_valid_stretches_are_dropped_and_reported(tmp_path, clean):
    _, t, tip, cmd = clean
    # dropouts over the boundaries at rows 1999 and 2299 (t = 19.99 and 22.99 s): 5 valid periods between them
    holes = {(i, "x"): "" for i in (*range(1997, 2002), *range(2297, 2302))}
    res = import_recording(write_csv(tmp_path / "short.csv", _columns(t, tip, cmd), overrides=holes),
                           _spec(min_segment_periods=10))
    whys = [c["why"] for c in res.report["cuts"]]
    assert any("shorter than the minimum segment of 10" in w for w in whys) and len(res.segments) == 2


def test_segment_files_are_named_per_segment(tmp_path):
    assert segment_paths(tmp_path / "s.npz", 1) == [tmp_path / "s.npz"]
    assert segment_paths(tmp_path / "s.npz", 2) == [tmp_path / "s.seg00.npz", tmp_path / "s.seg01.npz"]


def test_toml_mapping(tmp_path):
    (tmp_path / "map.toml").write_text('positions = ["1_x", "1_y", "1_z"]\nactions = "p0"\nposition_unit = "m"\n'
                                       'action_range = [[0, 6]]\ntime = false\nalignment = "before"\n')
    fields = load_mapping(tmp_path / "map.toml")
    spec = ImportSpec(**fields)
    assert spec.actions == ("p0",) and spec.time is None and spec.action_range == ((0.0, 6.0),)
    (tmp_path / "bad.toml").write_text('positons = ["x"]\n')
    with pytest.raises(ConfigError, match="unknown key 'positons'"):
        load_mapping(tmp_path / "bad.toml")


def test_spec_guards():
    with pytest.raises(ConfigError, match="alignment must be 'after'"):
        _spec(alignment="sideways")
    with pytest.raises(ConfigError, match="position_unit must be one of"):
        _spec(position_unit="inch")
    with pytest.raises(ConfigError, match="3 ranges for 2 actuators"):
        _spec(action_range=((0, 1), (0, 1), (0, 1)))
    with pytest.raises(ConfigError, match="named twice"):
        _spec(actions=("x", "u1"))

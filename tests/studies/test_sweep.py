import dataclasses
import errno
import json
import os

import jax
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from _sweep_helpers import TINY_ARGS, tiny_config, tiny_sweep_dir

from jaxsoft._errors import ConfigError
from jaxsoft.studies.sweep import (
    SweepConfig,
    SweepDiskError,
    SweepError,
    build_population,
    chunk_paths,
    load_errors,
    load_table,
    parse_weights,
    run_sweep,
)
from jaxsoft.cli import main
from jaxsoft._io import atomic_write_bytes as _atomic_write


@pytest.fixture(scope="module")
def tiny(tmp_path_factory):
    return tiny_sweep_dir(tmp_path_factory)


# --- --w (the former spelling --weights) ------------------------------------------------------------


def test_parse_weights_forms():
    w = parse_weights("0:1:21")
    assert len(w) == 21 and w[0] == 0.0 and w[-1] == 1.0 and np.allclose(np.diff(w), 0.05)
    assert parse_weights("0.1") == (0.1,)
    assert parse_weights(" 0, 0.5,1 ") == (0.0, 0.5, 1.0)
    assert parse_weights("0.5:0.5:1") == (0.5,)


@pytest.mark.parametrize(
    "text, needle",
    [
        ("0:1", "START:STOP:COUNT"),
        ("0:1:0", "COUNT in START:STOP:COUNT must be >= 1"),
        ("0:1:2.5", "must be a positive integer"),
        ("1:0:3", "STOP must not be below START"),
        ("0:2:3", "must lie in [0.0, 1.0]"),
        ("-0.1", "must lie in [0.0, 1.0]"),
        ("a,b", "START:STOP:COUNT"),
        ("", "empty"),
        ("0,0,1", "distinct"),
        ("nan", "START:STOP:COUNT"),
        ("0:1:1", "COUNT 1 needs START == STOP"),
    ],
)
def test_parse_weights_malformed(text, needle):
    with pytest.raises(ConfigError, match="--w") as exc:
        parse_weights(text)
    assert needle in str(exc.value)


@settings(max_examples=300, deadline=None)
@given(st.text(alphabet="0123456789.:,-+eE naxb", max_size=12))
def test_parse_weights_never_crashes(text):
    try:
        w = parse_weights(text)
    except ConfigError:
        return
    assert len(w) >= 1 and all(0.0 <= x <= 1.0 for x in w) and len(set(w)) == len(w)


def test_config_rejects_zero_variants_and_bad_fields():
    with pytest.raises(ConfigError, match="no robots.*--variants"):
        SweepConfig(variants=0)
    with pytest.raises(ConfigError, match="'trials' must be an integer >= 1"):
        SweepConfig(variants=1, trials=0)
    with pytest.raises(ConfigError, match="'weights'.*controller 'lstm'"):
        SweepConfig(variants=1, controller="lstm", weights=(0.5,))
    with pytest.raises(ConfigError, match="no arms"):
        SweepConfig(plant="arm", period_s=1.0)
    with pytest.raises(ConfigError, match="--arm-sampling uniform"):
        SweepConfig(plant="arm", period_s=1.0, arm_e_pa=(5e3,), arm_nu=(0.5,), variants=3)


def test_config_hash_tracks_every_field_and_checkpoint_content():
    base = tiny_config()
    assert base.config_hash == SweepConfig.from_dict(json.loads(json.dumps(base.to_dict()))).config_hash
    for change in ({"weights": (0.0, 1.0)}, {"trials": 3}, {"seed": 4}, {"n_targets": 9}, {"chunk_variants": 3}):
        assert dataclasses.replace(base, **change).config_hash != base.config_hash, change
    a = dataclasses.replace(base, lstm={"checkpoint": "/a/lstm.msgpack", "sha256": "00"})
    b = dataclasses.replace(base, lstm={"checkpoint": "/elsewhere/lstm.msgpack", "sha256": "00"})
    c = dataclasses.replace(base, lstm={"checkpoint": "/a/lstm.msgpack", "sha256": "01"})
    assert a.config_hash == b.config_hash != c.config_hash  # a moved checkpoint is the same sweep


# --- the tidy table ----------------------------------------------------------------------------------


@pytest.mark.slow
def test_table_has_one_row_per_variant_w_trajectory_trial(tiny):
    cfg = tiny_config()
    table = load_table(tiny / "results.csv")
    n_rows = 5 * 3 * 1 * 2
    assert all(len(v) == n_rows for v in table.values())
    assert list(table["name"][::6]) == ["alpha0", "beta3", "variant0", "variant1", "variant2"]
    assert list(table["population"][::6]) == ["alpha", "beta", "variant", "variant", "variant"]
    assert set(table["w"]) == {0.0, 0.5, 1.0} and set(table["trial"]) == {0.0, 1.0}
    assert set(table["trajectory"]) == {"A"} and set(table["n_targets"]) == {8.0}
    mean, std, mx = table["error_mean_pct"], table["error_std_pct"], table["error_max_pct"]
    assert np.all(np.isfinite(mean)) and np.all(std >= 0) and np.all(mx >= mean) and np.all(mean > 0)
    # parameter columns are the robots' parameters
    pop = build_population(cfg)
    gains = np.asarray(pop.params.chamber_gain)[:, 2]
    assert np.allclose(table["chamber_gain_2"][::6], gains, rtol=1e-6)
    # the chunk files hold the same rows, and the chunk arrays the same numbers
    assert all(np.array_equal(load_table(tiny)[k], v) for k, v in table.items() if v.dtype.kind == "f")
    manifest, errors = load_errors(tiny)
    assert errors.shape == (5, 3, 1, 2, 3) and manifest["n_chunks"] == 3
    assert np.allclose(errors[..., 0].ravel(), mean, rtol=1e-5)


@pytest.mark.slow
def test_errors_match_a_direct_closed_loop_run(tiny):
    """Row (variant 3, w 0.5, trajectory A, trial 1) against closed_loop + the metrics module."""
    from jaxsoft.loop._closed_loop import closed_loop
    from jaxsoft.loop._metrics import step_errors_pct
    from jaxsoft.studies.sweep import _plant, build_controller, run_keys, sweep_targets

    cfg = tiny_config()
    pop = build_population(cfg)
    controller, shared, make = build_controller(cfg)
    robot = jax.tree_util.tree_map(lambda x: x[3], pop.params)
    key = run_keys(jax.random.PRNGKey(cfg.seed), 3, 1, 2)[0, 1]
    targets = sweep_targets(cfg)[0]
    res = jax.jit(closed_loop, static_argnums=(0, 1))(_plant(cfg), controller, robot, make(shared, np.float32(0.5)),
                                                    targets, key)
    e = step_errors_pct(res.positions, targets)
    _, errors = load_errors(tiny)
    np.testing.assert_allclose(errors[3, 1, 0, 1], [e.mean(), e.std(), e.max()], rtol=2e-4)
    # noise is shared across w (common random numbers) but not across trials
    assert not np.allclose(errors[3, 1, 0, 0], errors[3, 1, 0, 1])


def test_summary_best_w_agrees_with_the_table(tiny):
    summary = json.loads((tiny / "summary.json").read_text())
    table = load_table(tiny / "results.csv")
    for g, s in summary["populations"].items():
        sel = table["population"] == g
        variants = np.unique(table["variant"][sel])
        best = []
        for v in variants:
            rows = table["variant"] == v
            by_w = {w: table["error_mean_pct"][rows & (table["w"] == w)].mean() for w in (0.0, 0.5, 1.0)}
            best.append(min(by_w, key=by_w.get))
        counts = {f"{w:g}": best.count(w) for w in (0.0, 0.5, 1.0)}
        assert s["best_w_per_variant_counts"] == counts and s["n_variants"] == len(variants)
    assert (tiny / "summary.png").stat().st_size > 5000


def test_diverged_variants_are_counted_not_averaged(tiny, tmp_path):
    """A variant whose closed loop diverged (NaN error) is left out of the means and has no best w where it
    diverged at every w; one that diverged at one w keeps a best w among the others."""
    import shutil

    from jaxsoft.studies.sweep import summarise_sweep
    from jaxsoft.studies.sweep._store import chunk_paths

    out = tmp_path / "nan"
    shutil.copytree(tiny, out)
    clean = summarise_sweep(out)
    _, npz = chunk_paths(out, 1)  # variants 2 and 3: the first two sampled ones (after alpha0, beta3)
    with np.load(npz) as z:
        arrays = dict(z)
    arrays["errors"][0, :, ..., 0] = np.nan  # variant 2 diverges at every w
    arrays["errors"][1, 2, ..., 0] = np.nan  # variant 3 at w = 1 only
    np.savez(npz, **arrays)
    got = summarise_sweep(out)["populations"]["variant"]
    ref = clean["populations"]["variant"]
    assert got["n_variants"] == 3 and got["n_variants_with_nonfinite_runs"] == 2
    assert got["n_variants_nonfinite_at_every_w"] == 1
    assert all(np.isfinite(got["error_mean_pct_by_w"]))
    _, errors = load_errors(out)
    pv = errors[..., 0].mean(axis=(2, 3))
    np.testing.assert_allclose(got["error_mean_pct_by_w"], np.round(pv[4], 4), atol=1e-4)  # the one finite variant
    assert sum(got["best_w_per_variant_counts"].values()) == 2  # variants 3 and 4
    assert ref["n_variants_with_nonfinite_runs"] == 0 and sum(ref["best_w_per_variant_counts"].values()) == 3


# --- resume, refusal, disk errors --------------------------------------------------------------------


def test_interrupted_sweep_resumes_from_finished_chunks(tiny, tmp_path):
    cfg = tiny_config()
    first = run_sweep(cfg, tmp_path, progress=False, max_chunks=1)
    assert first.computed == [0] and first.summary is None and not (tmp_path / "results.csv").exists()
    chunk0 = chunk_paths(tmp_path, 0)[1].read_bytes()
    second = run_sweep(cfg, tmp_path, progress=False, plot=False)
    assert second.resumed == [0] and second.computed == [1, 2] and second.summary is not None
    assert chunk_paths(tmp_path, 0)[1].read_bytes() == chunk0  # untouched
    _, a = load_errors(tmp_path)
    _, b = load_errors(tiny)
    np.testing.assert_array_equal(a, b)  # chunking into runs does not change a number
    assert (tmp_path / "results.csv").read_text() == (tiny / "results.csv").read_text()


def test_resume_with_another_configuration_is_refused_naming_the_difference(tiny):
    before = sorted(p.name for p in (tiny / "chunks").iterdir())
    other = dataclasses.replace(tiny_config(), weights=(0.0, 1.0), trials=3)
    with pytest.raises(SweepError) as exc:
        run_sweep(other, tiny, progress=False)
    msg = str(exc.value)
    assert "another configuration" in msg and "weights: on disk [0.0, 0.5, 1.0], requested [0.0, 1.0]" in msg
    assert "trials: on disk 2, requested 3" in msg
    assert sorted(p.name for p in (tiny / "chunks").iterdir()) == before


def test_full_disk_mid_sweep_keeps_finished_chunks(tiny, tmp_path):
    cfg = tiny_config()
    calls = []

    def failing_write(path, data):
        calls.append(path.name)
        if path.name == "chunk_00001.npz":
            raise OSError(errno.ENOSPC, "No space left on device")
        _atomic_write(path, data)

    with pytest.raises(SweepDiskError) as exc:
        run_sweep(cfg, tmp_path, progress=False, _write=failing_write)
    msg = str(exc.value)
    assert "no space left on device while writing chunk 1" in msg and "1 finished chunk(s) are intact" in msg
    assert exc.value.errno == errno.ENOSPC
    _, npz0 = chunk_paths(tmp_path, 0)
    _, ref = load_errors(tiny)
    with np.load(npz0) as z:
        np.testing.assert_array_equal(z["errors"], ref[:2])
    assert not chunk_paths(tmp_path, 1)[1].exists() and not chunk_paths(tmp_path, 2)[0].exists()
    assert not [p for p in tmp_path.rglob("*.tmp")]
    resumed = run_sweep(cfg, tmp_path, progress=False, plot=False)
    assert resumed.resumed == [0] and resumed.computed == [1, 2]
    np.testing.assert_array_equal(load_errors(tmp_path)[1], ref)


def test_atomic_write_leaves_nothing_behind_on_failure(tmp_path, monkeypatch):
    target = tmp_path / "chunk.npz"
    target.write_bytes(b"old")

    def no_space(fd):
        raise OSError(errno.ENOSPC, "No space left on device")

    monkeypatch.setattr(os, "fsync", no_space)
    with pytest.raises(OSError):
        _atomic_write(target, b"new")
    assert target.read_bytes() == b"old" and [p.name for p in tmp_path.iterdir()] == ["chunk.npz"]


def test_unreadable_chunk_is_reported(tiny, tmp_path):
    import shutil

    copy = tmp_path / "copy"
    shutil.copytree(tiny, copy)
    chunk_paths(copy, 1)[1].write_bytes(b"not an npz")
    with pytest.raises(SweepError, match="chunk_00001.npz: unreadable chunk"):
        run_sweep(tiny_config(), copy, progress=False)


# --- the command line --------------------------------------------------------------------------------


def test_cli_resumes_a_finished_sweep_without_recomputing(tiny, capsys):
    assert main(["sweep", "--out", str(tiny), *TINY_ARGS]) == 0
    report = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert report["chunks_computed"] == 0 and report["chunks_resumed"] == 3 and report["finished"]
    assert report["variants"] == 5 and set(report["best_w_by_population"]) == {"alpha", "beta", "variant"}


@pytest.mark.parametrize(
    "extra, needle",
    [
        (["--variants", "0"], "--variants must be an integer >= 1, got 0"),
        (["--w", "0:1"], "--w takes START:STOP:COUNT"),
        (["--w", "0:1.5:4"], "--w values must lie in [0.0, 1.0]"),
        (["--robots", "gamma1", "--variants", "1"], "unknown robots ['gamma1']"),
        (["--variants", "2", "--controller", "lstm", "--w", "0.5"], "--w applies to --controller hybrid"),
        (["--plant", "arm", "--E-pa", "5e3:15e3:2"], "needs --E-pa and --nu"),
        (["--plant", "arm", "--E-pa", "-1", "--nu", "0.5"], "--E-pa values must lie in (0.0, inf]"),
        (["--variants", "2", "--checkpoint", "/nonexistent/lstm.msgpack"], "cannot read"),
    ],
)
def test_cli_user_errors(tmp_path, capsys, extra, needle):
    args = ["sweep", "--out", str(tmp_path / "o"), "--no-progress"]
    if "--checkpoint" not in extra:
        args += ["--random-init", "1-3-8"]
    assert main(args + extra) == 2
    err = capsys.readouterr().err
    assert err.startswith("jaxsoft sweep: error: ") and needle in err, err
    assert not (tmp_path / "o").exists()


def test_cli_needs_the_lstm_weights(tmp_path, capsys, monkeypatch):
    monkeypatch.chdir(tmp_path)  # no results/cache/lstm.msgpack here
    assert main(["sweep", "--out", str(tmp_path / "o"), "--variants", "2"]) == 2
    assert "--checkpoint FILE" in capsys.readouterr().err


def test_cli_defaults_to_the_reproduce_checkpoint(tmp_path, monkeypatch):
    import argparse

    from jaxsoft.learn._checkpoint import save_checkpoint
    from jaxsoft.cli.sweep import DEFAULT_CHECKPOINT, add_arguments, config_from_args
    from jaxsoft.controllers._lstm import LSTMConfig, init_lstm_params
    from jaxsoft.studies.sweep import file_sha256

    monkeypatch.chdir(tmp_path)
    cfg = LSTMConfig(1, 3, 8)
    path = save_checkpoint(tmp_path / DEFAULT_CHECKPOINT, cfg, init_lstm_params(cfg, jax.random.PRNGKey(1)))
    parser = argparse.ArgumentParser()
    add_arguments(parser)
    config = config_from_args(parser.parse_args(["--out", "o", "--variants", "2"]))
    assert config.lstm == {"checkpoint": str(path), "sha256": file_sha256(path)}


def test_arm_populations_targets_and_controller_dims():
    from jaxsoft.studies.sweep import build_controller, sweep_targets

    grid = SweepConfig(plant="arm", period_s=1.0, arm_e_pa=(5e3, 10e3, 15e3), arm_nu=(0.25, 0.5),
                       trajectories=("arm",), n_targets=12, lstm={"random_init": "1-3-8", "seed": 0})
    pop = build_population(grid)
    assert len(pop) == 6 and pop.names[1] == "arm_E5000_nu0.5" and set(pop.groups) == {"arm"}
    np.testing.assert_allclose(np.asarray(pop.params.youngs_modulus_pa), [5e3, 5e3, 10e3, 10e3, 15e3, 15e3])
    targets = sweep_targets(grid)
    assert targets.shape == (1, 12, 1) and targets.min() >= 0.0 and targets.max() <= 2.4
    controller, _, _ = build_controller(grid)
    assert (controller.obs_dim, controller.act_dim) == (1, 1)
    uniform = dataclasses.replace(grid, arm_sampling="uniform", arm_e_pa=(5e3, 15e3), arm_nu=(0.25, 0.75),
                                  variants=50)
    e = np.asarray(build_population(uniform).params.youngs_modulus_pa)
    assert e.shape == (50,) and e.min() >= 5e3 and e.max() <= 15e3 and np.unique(e).size == 50
    with pytest.raises(ConfigError, match=r"unknown trajectories \['A'\] for plant 'arm'"):
        sweep_targets(dataclasses.replace(grid, trajectories=("A",)))


def test_one_compilation_for_every_batch_of_a_sweep(tiny):
    """New robots and new variant indices of the same shapes reuse the compiled batch function."""
    from jaxsoft.studies.sweep import make_engine

    cfg = tiny_config()
    engine = make_engine(cfg)
    pop = build_population(cfg)
    take = lambda a, b: jax.tree_util.tree_map(lambda x: np.asarray(x)[a:b], pop.params)
    first = engine(take(0, 2), np.arange(0, 2))
    n_compiled = engine.fn._cache_size()
    second = engine(take(2, 4), np.arange(2, 4))
    third = engine(take(4, 5), np.arange(4, 5))  # a short last batch is padded to the same shape
    assert engine.fn._cache_size() == n_compiled == 1
    _, ref = load_errors(tiny)
    np.testing.assert_array_equal(np.concatenate([first, second, third]), ref)


@pytest.mark.slow
def test_memory_strength_sweep_is_one_population_per_level(tmp_path):
    base = SweepConfig(robots=("alpha0", "beta3"), weights=(0.0, 1.0), trajectories=("A",), n_targets=6,
                       trials=1, lstm={"random_init": "1-3-8", "seed": 0}, chunk_variants=8)
    cfg = dataclasses.replace(base, memory_scales=(0.0, 1.0, 2.0))
    pop = build_population(cfg)
    assert pop.groups == ("m=0",) * 2 + ("m=1",) * 2 + ("m=2",) * 2
    assert pop.names[:2] == ("alpha0@m0", "beta3@m0")
    ratio = np.asarray(pop.params.relaxed_ratio)
    friction = np.asarray(pop.params.friction_moment)
    plain = build_population(base)
    np.testing.assert_allclose(ratio[:2], 1.0) and np.testing.assert_array_equal(friction[:2], 0.0)
    np.testing.assert_allclose(ratio[2:4], np.asarray(plain.params.relaxed_ratio), rtol=1e-6)
    np.testing.assert_allclose(friction[4:], 2 * np.asarray(plain.params.friction_moment), rtol=1e-6)
    assert base.config_hash != cfg.config_hash and "memory_scales" not in base.hashed_dict()
    res = run_sweep(cfg, tmp_path, progress=False, plot=False)
    summary = res.summary["populations"]
    assert set(summary) == {"m=0", "m=1", "m=2"}
    assert summary["m=0"]["error_mean_pct_by_w"] != summary["m=2"]["error_mean_pct_by_w"]
    with pytest.raises(ConfigError, match="memory_scales"):
        dataclasses.replace(base, memory_scales=(-1.0,))
    with pytest.raises(ConfigError, match="memory plant"):
        dataclasses.replace(base, plant="four_chamber_quasi_static", memory_scales=(1.0,))


# --- --controller cc ---------------------------------------------------------------------------------

# the quasi-static plant: cheaper to compile, and the CC must then be identified and tuned in it, not in
# the default (memory) model, for alpha0's figure to match
_CC_ARGS = ["--plant", "four_chamber_quasi_static", "--robots", "alpha0,beta3", "--trajectories", "A", "--targets", "12", "--trials", "1",
            "--controller", "cc", "--cc-samples", "300", "--cc-steps", "40", "--seed", "2", "--no-progress",
            "--no-plot"]


@pytest.mark.slow
def test_cc_sweep_runs_and_alpha0_matches_the_controllers_study_path(tmp_path, monkeypatch):
    """A tiny ``--controller cc`` sweep gives finite errors, and alpha0's figure equals the controllers
    study's closed loop of the CC it identifies on the same alpha0 data, with the sweep's noise key."""
    from jaxsoft.plants._pneumatic import FourChamberRobot
    from jaxsoft.studies import _controllers_study as study
    from jaxsoft.studies.sweep import run_keys

    out = tmp_path / "cc"
    assert main(["sweep", "--out", str(out), *_CC_ARGS]) == 0
    manifest, errors = load_errors(out)
    assert manifest["config"]["controller"] == "cc" and errors.shape == (2, 1, 1, 1, 3)
    assert np.all(np.isfinite(errors)) and np.all(errors[..., 0] > 0)

    c = study.ControllersStudyConfig.quick_config(seed=2, n_samples=300, cc_steps=40, n_targets=12, trials=1,
                                                  switch_steps=(5,), plant_models=("quasi_static",))
    plant = FourChamberRobot(period_s=0.3, model="quasi_static")
    (ctrl, params), _ = study.identify_cc(plant, *study.alpha0_dataset(plant, c.seed, c.n_samples),
                                          steps=c.cc_steps, seed=c.seed, log=None)
    key = run_keys(jax.random.PRNGKey(2), 0, 1, 1)[0, 0]  # variant 0 (alpha0), trajectory 0, trial 0
    monkeypatch.setattr(study, "_keys", lambda seed, specs: key[None])
    e, _ = study._closed_loops(c, "quasi_static", ctrl, params, [dict(robot="alpha0", traj="A", trial=0)], 0.3, "cc")
    np.testing.assert_allclose(errors[0, 0, 0, 0, 0], e.mean(), rtol=1e-4)
    np.testing.assert_allclose(errors[0, 0, 0, 0, 2], e.max(), rtol=1e-4)


def test_cc_sweep_config_errors_name_the_flag():
    with pytest.raises(ConfigError, match="plant' must be one of .*for controller 'cc'"):
        SweepConfig(plant="arm", controller="cc", weights=(1.0,), arm_e_pa=(1e4,), arm_nu=(0.5,))
    import argparse

    from jaxsoft.cli.sweep import add_arguments, config_from_args

    parser = argparse.ArgumentParser()
    add_arguments(parser)
    with pytest.raises(ConfigError, match="do not apply to --controller cc"):
        config_from_args(parser.parse_args(["--out", "unused", *_CC_ARGS, "--random-init", "1-3-8"]))
    with pytest.raises(ConfigError, match="apply to --controller cc only"):
        config_from_args(parser.parse_args(["--out", "unused", "--robots", "alpha0", "--random-init", "1-3-8",
                                            "--cc-samples", "500"]))
    cc = SweepConfig(robots=("alpha0",), controller="cc", weights=(1.0,))
    assert "lstm" not in cc.hashed_dict() and cc.hashed_dict()["cc_samples"] == 2000
    assert "cc_samples" not in SweepConfig(robots=("alpha0",)).hashed_dict()


def test_tiny_config_is_the_cli_config():
    cfg = tiny_config()
    assert cfg.weights == (0.0, 0.5, 1.0) and cfg.robots == ("alpha0", "beta3") and cfg.variants == 3
    assert cfg.lstm == {"random_init": "1-3-8", "seed": 0} and cfg.trajectories == ("A",)
    assert json.loads(json.dumps(cfg.to_dict())) == cfg.to_dict()
    assert np.isclose(cfg.period_s, 0.3)


def _levels_summary(errors_by_level: dict, best_medians=None):
    weights = [0.0, 0.1, 0.5, 1.0]
    pops = {}
    for i, (g, e) in enumerate(errors_by_level.items()):
        pops[g] = {"n_variants": 4, "error_mean_pct_by_w": e, "error_std_over_variants_pct_by_w": [0.1] * 4,
                   "best_w_of_population": None if e is None else weights[int(np.argmin(e))],
                   "best_w_per_variant_counts": {}, "n_variants_nonfinite_at_every_w": 0,
                   "best_w_per_variant_median": None if best_medians is None else best_medians[i],
                   "n_variants_with_nonfinite_runs": 0 if e is not None else 4}
    return {"weights": weights, "n_variants": 4 * len(pops), "populations": pops}


def test_levels_table_reads_each_population_and_its_sentences_follow_the_figures():
    from jaxsoft.studies.sweep import levels_table

    # LSTM better than K at low memory only, best w rising with memory, the best error growing
    t = levels_table(_levels_summary({"m=0": [1.0, 1.5, 2.0, 3.0], "m=1": [3.0, 2.5, 2.0, 2.6],
                                      "m=2": [5.0, 4.0, 3.5, 3.0]}, best_medians=[0.0, 0.5, 1.0]))
    assert t["rows"][0] == ["m=0", "1.00", "1.50", "3.00", "0", "1.00", "0"]
    assert t["levels"][1]["best_w"] == 0.5 and t["levels"][2]["k_alone"] == 3.0
    s = t["sentences"]
    assert s["best_w"] == "The best fixed w rises from 0 (m=0) to 1 (m=2), over 0, 0.5, 1."
    assert s["lstm_vs_k"] == "The LSTM alone is below K alone in 1 of 3 populations (m=0)."
    assert s["w0.1_vs_best"] == "The paper's w = 0.1 gives 1.25-1.50 times the best fixed w's error."
    assert s["best_error_trend"].startswith("The best fixed w's error grows")
    # the opposite figures give the opposite words
    t = levels_table(_levels_summary({"m=0": [5.0, 4.0, 3.5, 3.0], "m=1": [1.0, 1.5, 2.0, 3.0]}))
    assert t["sentences"]["best_w"].startswith("The best fixed w falls from 1 (m=0) to 0 (m=1)")
    assert t["sentences"]["lstm_vs_k"] == "The LSTM alone is below K alone in 1 of 2 populations (m=1)."
    assert t["sentences"]["best_error_trend"].startswith("The best fixed w's error falls")
    same = levels_table(_levels_summary({"a": [2.0, 1.0, 3.0, 4.0], "b": [2.0, 1.5, 3.0, 4.0]}))
    assert same["sentences"]["best_w"] == "The best fixed w is 0.1 in every population."
    assert same["sentences"]["lstm_vs_k"] == "The LSTM alone is below K alone in 2 of 2 populations (a, b)."
    # a population with no finite variant has no figures and is left out of the sentences
    gone = levels_table(_levels_summary({"a": [2.0, 1.0, 3.0, 4.0], "b": None}))
    assert gone["rows"][1][1:] == ["-", "-", "-", "-", "-", "-"]
    assert gone["sentences"]["best_w"] == "The best fixed w is 0.1 in every population."
    assert "best_error_trend" not in gone["sentences"]

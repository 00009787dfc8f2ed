"""identify's fast checks: bad inputs raise specific errors before any compilation, the fit's coordinates
round-trip, the uncertainty on a known Jacobian, robot files, and sample_variants(around=)."""

import dataclasses
import json

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import jaxsoft
from jaxsoft import ConfigError, DatasetError, ParameterError, UnknownRobotError
from jaxsoft.cli import CLIError, main
from jaxsoft.identify import QUICK, identify
from jaxsoft.identify._coords import ObservationMap, flat_names, from_fit, to_fit
from jaxsoft.identify._fit import FitResult, check_data, uncertainty, window_starts
from jaxsoft.plants._robot_file import load_robot, resolve_robot, save_robot
from jaxsoft.plants._robots import _params


def _walk(T, m=2, seed=0):
    rng = np.random.default_rng(seed)
    a = np.clip(np.cumsum(rng.uniform(-0.1, 0.1, (T, m)), axis=0), -1, 1)
    p = np.cumsum(rng.normal(size=(T + 1, 2)), axis=0)
    return a, p


def test_actuators_other_than_the_layouts_actions_are_refused_with_the_reason():
    a, p = _walk(400, m=3)
    with pytest.raises(DatasetError, match=r"the data has 3 actuators, but the chamber layout \(4 chambers at 0, 90, "
                                           r"180, 270 deg, one action per opposite pair\) takes 2 actions"):
        identify(p, a, period_s=0.3, quick=True, layout=jaxsoft.PAPER_LAYOUT)


def test_the_default_layout_follows_the_number_of_actuators():
    from jaxsoft.cli.identify import parse_layout
    from jaxsoft.identify._fit import default_layout

    assert default_layout(2) == jaxsoft.PAPER_LAYOUT
    assert default_layout(3) == jaxsoft.ChamberLayout((0.0, 120.0, 240.0), "each")
    assert parse_layout(None, None, 3) == default_layout(3)
    assert parse_layout(None, "pairs", 2) == jaxsoft.PAPER_LAYOUT
    assert parse_layout("10,130,250", None, 3) == jaxsoft.ChamberLayout((10.0, 130.0, 250.0), "each")
    assert parse_layout(None, "pairs", 3).n_chambers == 6
    with pytest.raises(CLIError, match="comma-separated angles"):
        parse_layout("a,b", None, 2)
    with pytest.raises(CLIError, match="even number of chambers"):
        parse_layout("0,120,240", "pairs", 3)


@pytest.mark.parametrize("case, error, match", [
    ("nan", DatasetError, r"positions hold a non-finite value at row 7"),
    ("short", DatasetError, r"too few samples to identify: 20"),
    ("range", DatasetError, r"actions must lie in \[-1, 1\]"),
    ("shape", DatasetError, r"need actions \(T, m\) and positions \(T \+ 1, d\)"),
    ("period", ConfigError, r"period_s must be a positive number"),
    ("model", ConfigError, r"model must be one of 'line', 'memory', 'quasi_static'"),
    ("dims", DatasetError, r"2D tip positions; the data has 3"),
])
def test_bad_inputs_raise_specific_errors(case, error, match):
    a, p = _walk(400)
    kw = {"period_s": 0.3, "model": "memory"}
    if case == "nan":
        p[7, 1] = np.nan
    elif case == "short":
        a, p = a[:20], p[:21]
    elif case == "range":
        a = 3.0 * a
    elif case == "shape":
        p = p[:-1]
    elif case == "period":
        kw["period_s"] = -0.3
    elif case == "model":
        kw["model"] = "neural"
    elif case == "dims":
        p = np.concatenate([p, p[:, :1]], axis=1)
    with pytest.raises(error, match=match):
        check_data(p, a, kw["period_s"], kw["model"], QUICK)


def test_windows_lie_in_the_fitted_part_and_spread_over_it():
    starts = window_starts(800, QUICK)
    assert len(starts) == QUICK.windows and starts[0] == 0 and starts[-1] == 800 - QUICK.window
    assert np.all(np.diff(starts) > 0)
    assert len(window_starts(QUICK.window + 3, QUICK)) == 4  # a short part: fewer, distinct windows


def test_fit_coordinates_round_trip():
    params = jaxsoft.named_robot("alpha3")
    obs = ObservationMap(jnp.array([250.0, -40.0]), jnp.array(0.3), jnp.array(1.2))
    back, obs2 = from_fit(to_fit(params, obs), params)
    for field in params._fields:
        np.testing.assert_allclose(getattr(back, field), getattr(params, field), rtol=2e-5, err_msg=field)
    np.testing.assert_allclose(obs2.apply(jnp.array([[1.0, 0.0]])), obs.apply(jnp.array([[1.0, 0.0]])), rtol=1e-6)
    np.testing.assert_allclose(obs.apply(jnp.array([[1.0, 0.0]]))[0], [250 + 1.2 * np.cos(0.3), -40 + 1.2 * np.sin(0.3)],
                               rtol=1e-6)
    assert len(flat_names(to_fit(params, obs))) == 31  # 24 of the memory model, 4 time constants, 3 of the line model


def test_uncertainty_flags_a_flat_direction_and_matches_gauss_newton():
    rng = np.random.default_rng(1)
    J = rng.normal(size=(400, 3))
    J[:, 2] = J[:, 1]  # coordinates 1 and 2 only enter as a sum: one flat direction
    r = rng.normal(scale=0.5, size=400)
    fit = FitResult(params=None, observation_map=None, z={"damping": np.zeros(()), "prony_tau_s": np.zeros(2)},
                    labels=["damping", "prony_tau_s[0]", "prony_tau_s[1]"], jacobian=J, residuals=r, steps=1,
                    converged=True)
    unc = uncertainty(fit, 1e-3)
    c = unc["coordinates"]
    assert not c["prony_tau_s[0]"]["identifiable"] and not c["prony_tau_s[1]"]["identifiable"]
    assert c["prony_tau_s[0]"]["sd_z"] is None and c["prony_tau_s[0]"]["reason"] == "flat direction of the loss"
    assert c["damping"]["identifiable"] and len(unc["flat_directions"]) == 1
    sigma2 = r @ r / (400 - 3)
    # damping is nearly orthogonal to the flat direction: its sd is the Gauss-Newton one of the reduced problem
    Jr = np.stack([J[:, 0], J[:, 1]], axis=1)
    ref = np.sqrt(sigma2 * np.linalg.solve(Jr.T @ Jr, np.eye(2))[0, 0])
    assert c["damping"]["sd_z"] == pytest.approx(ref, rel=0.05)
    assert unc["sigma_mm"] == pytest.approx(np.sqrt(sigma2))


def test_one_very_sensitive_coordinate_does_not_make_the_others_flat():
    """The SoRoLEX fit's defect: with the damping's column 1e5 times the others' norm, the unscaled singular values
    of every other coordinate fell below 1e-3 of the largest. On the column-scaled Jacobian only true collinearity
    is flat, and each coordinate keeps its own Gauss-Newton sd (the scaling is undone in the covariance)."""
    rng = np.random.default_rng(2)
    J = rng.normal(size=(400, 3))
    J[:, 0] *= 1e5
    r = rng.normal(scale=0.5, size=400)
    fit = FitResult(params=None, observation_map=None, z={"damping": np.zeros(()), "prony_tau_s": np.zeros(2)},
                    labels=["damping", "prony_tau_s[0]", "prony_tau_s[1]"], jacobian=J, residuals=r, steps=1,
                    converged=True)
    unc = uncertainty(fit, 1e-3)
    assert not unc["flat_directions"] and all(c["identifiable"] for c in unc["coordinates"].values())
    ref = np.sqrt(np.diag(r @ r / (400 - 3) * np.linalg.inv(J.T @ J)))
    got = [unc["coordinates"][k]["sd_z"] for k in ("damping", "prony_tau_s[0]", "prony_tau_s[1]")]
    np.testing.assert_allclose(got, ref, rtol=1e-6)
    J[:, 2] = 0.0  # a coordinate that moves no residual is flat
    unc = uncertainty(dataclasses.replace(fit, jacobian=J), 1e-3)
    assert not unc["coordinates"]["prony_tau_s[1]"]["identifiable"] and unc["coordinates"]["damping"]["identifiable"]


def test_robot_file_round_trip_and_errors(tmp_path):
    params = jaxsoft.named_robot("alpha2")
    path = tmp_path / "twin.json"
    save_robot(path, params, name="alpha2-twin", model="memory", period_s=0.25,
               observation_map={"offset_mm": [1.0, 2.0], "rotation_rad": 0.1, "scale": 1.1}, provenance={"x": 1})
    rf = load_robot(path)
    assert rf.name == "alpha2-twin" and rf.model == "memory" and rf.period_s == 0.25 and rf.provenance == {"x": 1}
    for field in params._fields:
        np.testing.assert_array_equal(getattr(rf.params, field), getattr(params, field), err_msg=field)
    name, p2, model, layout = resolve_robot(str(path))
    assert name == "alpha2-twin" and model == "memory"
    assert resolve_robot("beta1")[0] == "beta1" and resolve_robot("beta1")[2] is None
    doc = json.loads(path.read_text())
    for mutate, match in ((lambda d: d["params"].pop("damping"), "parameter 'damping' is missing"),
                          (lambda d: d["params"].update(damping=-1.0), "parameter 'damping' must lie in"),
                          (lambda d: d["params"].update(chamber_gain=[1.0]), r"'chamber_gain' must have shape \(4,\)"),
                          (lambda d: d.update(format="other"), "'format' must be 'jaxsoft-robot'"),
                          (lambda d: d.update(model="neural"), "'model' must be one of")):
        bad = json.loads(json.dumps(doc))
        mutate(bad)
        path.write_text(json.dumps(bad))
        with pytest.raises(ParameterError, match=match):
            load_robot(path)
    path.write_text("{not json")
    with pytest.raises(ParameterError, match="not readable JSON"):
        load_robot(path)
    with pytest.raises(UnknownRobotError, match="does not exist"):
        load_robot(tmp_path / "missing.json")


def test_sample_variants_around_the_mold_is_the_default_bit_for_bit():
    key = jax.random.PRNGKey(7)
    default = jaxsoft.sample_variants(key, 5)
    around = jaxsoft.sample_variants(key, 5, around=_params())
    for field in default._fields:
        np.testing.assert_array_equal(getattr(around, field), getattr(default, field), err_msg=field)


def test_sample_variants_around_a_robot_centres_on_it():
    twin = jaxsoft.named_robot("alpha1")
    pop = jaxsoft.sample_variants(jax.random.PRNGKey(3), 4000, spread=0.2, around=twin)
    np.testing.assert_allclose(np.mean(np.log(pop.chamber_gain), axis=0), np.log(twin.chamber_gain), atol=0.02)
    np.testing.assert_allclose(np.mean(pop.asymmetry, axis=0), twin.asymmetry, atol=0.02)
    np.testing.assert_allclose(np.std(np.log(pop.bend_stiffness)), 0.2, rtol=0.05)
    with pytest.raises(ParameterError, match="one robot's parameters"):
        jaxsoft.sample_variants(jax.random.PRNGKey(3), 2, around=jaxsoft.named_robots(["alpha0", "beta1"]))


def test_cli_refuses_missing_data_and_a_layout_the_actuators_do_not_fit(tmp_path, capsys):
    assert main(["identify", "--data", str(tmp_path / "none.npz"), "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "no such file" in err[0]
    a, p = _walk(400, m=3)
    jaxsoft.save_dataset(tmp_path / "three.npz", a, p, robot="sorolex-like", period_s=0.3)
    for flags, match in ((["--chambers", "0,90,180,270", "--chamber-rule", "pairs"], "the data has 3 actuators"),
                         (["--chambers", "0,120,240", "--chamber-rule", "pairs"], "even number of chambers"),
                         (["--chambers", "0,x"], "comma-separated angles"),
                         (["--starts", "1,0"], "--starts"), (["--starts", "1,x"], "--starts")):
        assert main(["identify", "--data", str(tmp_path / "three.npz"), "--out", str(tmp_path / "o"), *flags]) == 2
        err = capsys.readouterr().err.strip().splitlines()
        assert len(err) == 1 and match in err[-1], (flags, err)
    assert not (tmp_path / "o").exists()


def test_a_robot_file_joins_a_sweep_population(tmp_path):
    import argparse

    from jaxsoft.cli import sweep
    from jaxsoft.plants import PopulationSpec, plant_entry

    twin = jaxsoft.named_robot("beta3")._replace(damping=jnp.asarray(4e-4, jnp.float32))
    path = tmp_path / "twin.json"
    save_robot(path, twin, name="twin")
    parser = argparse.ArgumentParser()
    sweep.add_arguments(parser)
    args = parser.parse_args(["--out", str(tmp_path / "s"), "--robots", f"alpha0,{path}", "--random-init", "1-2-4"])
    config = sweep.config_from_args(args)
    assert config.robots == ("alpha0", str(path.resolve()))
    pop = plant_entry("four_chamber").population(PopulationSpec.of(config))
    assert pop.names == ("alpha0", "twin") and pop.groups == ("alpha", "twin")
    np.testing.assert_array_equal(pop.params.damping[1], twin.damping)
    np.testing.assert_array_equal(pop.params.chamber_gain[0], jaxsoft.named_robot("alpha0").chamber_gain)
    bad = parser.parse_args(["--out", str(tmp_path / "s"), "--robots", str(tmp_path / "no.json"), "--random-init", "1-2-4"])
    with pytest.raises(ConfigError, match="--robots: robot file .* does not exist"):
        sweep.config_from_args(bad)

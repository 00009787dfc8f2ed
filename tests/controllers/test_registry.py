"""The controller registry: one vocabulary for every command, one validator of w, and a new controller
is one module plus one registry line."""

import textwrap

import numpy as np
import pytest

import jaxsoft
from jaxsoft import ConfigError, ParameterError
from jaxsoft.controllers import _registry
from jaxsoft.controllers._registry import BuildSpec, ControllerEntry, build_controller, parse_w, register_controller
from jaxsoft.plants import WORKSPACE_HALF_SIDE_MM

from _synthetic import SMALL_LSTM


def test_every_name_builds_for_the_paper_robot():
    import jax

    from jaxsoft.controllers._lstm import init_lstm_params

    net = (SMALL_LSTM, init_lstm_params(SMALL_LSTM, jax.random.PRNGKey(0)))
    for name in jaxsoft.controller_names():
        entry = jaxsoft.controller_entry(name)
        if entry.needs_identification:
            with pytest.raises(ConfigError, match="identified"):
                build_controller(name, BuildSpec(pos_scale=WORKSPACE_HALF_SIDE_MM))
            continue
        spec = BuildSpec(pos_scale=WORKSPACE_HALF_SIDE_MM, network=net if entry.needs_network else None, w=0.3)
        ctrl, params = build_controller(name, spec)
        assert (ctrl.obs_dim, ctrl.act_dim) == (2, 2)
        if "w" in entry.vmapped:
            assert float(params.w) == pytest.approx(0.3)


def test_errors_name_the_allowed_values():
    with pytest.raises(ConfigError, match="unknown controller 'pid'; allowed: lstm, kinematics"):
        jaxsoft.controller_entry("pid")
    with pytest.raises(ConfigError, match="needs a trained network"):
        build_controller("hybrid", BuildSpec(pos_scale=1.0))
    with pytest.raises(ValueError, match="registered already"):
        register_controller(jaxsoft.controller_entry("lstm"))


def test_no_position_scale_is_assumed():
    for cls in (jaxsoft.KinematicsController, jaxsoft.JacobianController, jaxsoft.ARXController):
        with pytest.raises(ParameterError, match="pos_scale is required"):
            cls().default_params()
    # the paper's raw-millimetre fit needs none
    assert float(jaxsoft.KinematicsController().default_params(units="mm").pos_scale) == 1.0


@pytest.mark.parametrize("text, expect", [("0.1", (0.1,)), ("0,0.5,1", (0.0, 0.5, 1.0)),
                                          ("0:1:5", (0.0, 0.25, 0.5, 0.75, 1.0)), ("0:1:11", tuple(np.round(np.linspace(0, 1, 11), 12)))])
def test_parse_w_forms(text, expect):
    assert parse_w(text) == pytest.approx(expect)


@pytest.mark.parametrize("text, message", [("1.5", r"\[0.0, 1.0\]"), ("-0.1", r"\[0.0, 1.0\]"), ("", "empty"),
                                           ("a", "--w takes"), ("0.1,0.1", "distinct"), ("1:0:3", "STOP")])
def test_parse_w_refuses(text, message):
    with pytest.raises(ConfigError, match=message):
        parse_w(text)


def test_parse_w_single():
    assert parse_w("0.25", single=True) == 0.25
    with pytest.raises(ConfigError, match="one value"):
        parse_w("0,1", single=True)


TOY = textwrap.dedent('''
    """A toy online controller: a fixed proportional law, a = clip(g (target - p) / pos_scale)."""
    from typing import NamedTuple

    import dataclasses
    import jax.numpy as jnp


    class ToyParams(NamedTuple):
        gain: jnp.ndarray
        pos_scale: jnp.ndarray


    @dataclasses.dataclass(frozen=True)
    class ToyController:
        obs_dim: int = 2
        act_dim: int = 2

        def init(self, params, first_observation):
            return jnp.zeros((), jnp.int32)

        def step(self, params, state, observation, target):
            a = jnp.clip(params.gain * (target - observation) / params.pos_scale, -1.0, 1.0)
            return state + 1, a

        def observe_action(self, state, applied_action):
            return state


    def build(spec):
        return ToyController(spec.obs_dim, spec.actuators), ToyParams(jnp.float32(2.0), jnp.float32(spec.pos_scale))
''')


@pytest.mark.slow
def test_a_toy_controller_is_one_file_and_one_registry_line(tmp_path, monkeypatch):
    monkeypatch.setattr(_registry, "_REGISTRY", dict(_registry._REGISTRY))  # leave the real registry as it was
    (tmp_path / "toy_controller.py").write_text(TOY)
    monkeypatch.syspath_prepend(str(tmp_path))
    import toy_controller

    register_controller(ControllerEntry("toy", toy_controller.build, "a toy", online_only=True))  # the one line

    from jaxsoft.studies.sweep import SweepConfig, run_sweep

    assert "toy" in jaxsoft.controller_names()
    config = SweepConfig(plant="four_chamber_quasi_static", controller="toy", weights=(1.0,), robots=("alpha0",),
                         trials=1, trajectories=("A",), n_targets=8)
    result = run_sweep(config, tmp_path / "sweep", progress=False, plot=False)
    assert result.n_variants == 1
    import csv

    rows = list(csv.DictReader((tmp_path / "sweep" / "results.csv").open()))
    assert len(rows) == 1
    err = float(rows[0]["error_mean_pct"])
    assert np.isfinite(err) and 0 < err < 100

"""The online controllers beyond the paper's K: the Broyden Jacobian controller and the RLS ARX controller,
and the paper-faithful millimetre fit of K. Interface conformance (jit once, vmap over robots, finite for
degenerate histories) and oracle cases whose answers are known exactly."""

import functools

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from jaxsoft._errors import ConfigError, ParameterError
from jaxsoft.controllers._arx import ARXController, rls_update
from jaxsoft.controllers._hybrid import HybridController, hybrid_params
from jaxsoft.controllers._interface import Controller, HostController
from jaxsoft.controllers._jacobian import JacobianController, broyden_update
from jaxsoft.controllers._kinematics import KinematicsController
from jaxsoft.controllers._lstm import LSTMController, init_lstm_params
from jaxsoft.plants._robots import WORKSPACE_HALF_SIDE_MM
from jaxsoft.plants._robots import WORKSPACE_HALF_SIDE_MM as HALF_SIDE

from _synthetic import M_MM, SMALL_LSTM, circle_targets, closed_loop, jitted


@functools.lru_cache(maxsize=None)
def _jac():
    c = JacobianController()
    return c, c.default_params(HALF_SIDE)


@functools.lru_cache(maxsize=None)
def _arx(na=1, nb=1):
    c = ARXController(na=na, nb=nb)
    return c, c.default_params(HALF_SIDE)


CONTROLLERS = {"jacobian": _jac, "arx": _arx, "arx-2-2": lambda: _arx(2, 2)}


@pytest.mark.parametrize("name", sorted(CONTROLLERS))
def test_conformance_jit_once_shapes_and_bounds(name):
    ctrl, params = CONTROLLERS[name]()
    assert isinstance(ctrl, Controller)
    host = HostController(ctrl, params)
    rng = np.random.default_rng(0)
    actions = [host(rng.normal(size=2) * 10, rng.normal(size=2) * 10) for _ in range(6)]
    assert host.trace_count == 1
    assert all(a.shape == (2,) and np.all(np.abs(a) <= 1.0) and np.all(np.isfinite(a)) for a in actions)
    init, step = jitted(ctrl)
    s0 = init(params, jnp.zeros(2))
    s1, _ = step(params, s0, jnp.ones(2), jnp.ones(2))
    assert jax.tree_util.tree_structure(s0) == jax.tree_util.tree_structure(s1)
    assert all(a.shape == b.shape and a.dtype == b.dtype
               for a, b in zip(jax.tree_util.tree_leaves(s0), jax.tree_util.tree_leaves(s1)))


@pytest.mark.parametrize("name", sorted(CONTROLLERS))
def test_vmap_over_robots_matches_single_runs(name):
    ctrl, params = CONTROLLERS[name]()
    targets = circle_targets(12)
    gains = jnp.array([[[24.0, 6.0], [-4.0, 27.0]], [[0.0, 20.0], [-20.0, 0.0]], [[15.0, 0.0], [0.0, 35.0]]])
    run = lambda M: closed_loop(ctrl, params, targets, M=M)  # noqa: E731
    xs_b, a_b = jax.jit(jax.vmap(run))(gains)
    for i in range(3):
        xs, a = jax.jit(run)(gains[i])
        np.testing.assert_allclose(a_b[i], a, rtol=1e-5, atol=1e-6)
        np.testing.assert_allclose(xs_b[i], xs, rtol=1e-5, atol=1e-4)


@pytest.mark.parametrize("name", sorted(CONTROLLERS))
def test_finite_for_degenerate_histories(name):
    """Constant observations (no response), zero targets, a lost marker (NaN) and a huge target: finite, bounded."""
    ctrl, params = CONTROLLERS[name]()
    init, step = jitted(ctrl)
    state = init(params, jnp.zeros(2))
    for _ in range(60):  # no response at all: RLS windup, Broyden sees dp = 0
        state, a = step(params, state, jnp.zeros(2), jnp.array([5.0, -5.0]))
        assert np.all(np.isfinite(a)) and np.all(np.abs(a) <= 1)
    state, a = step(params, state, jnp.array([jnp.nan, 1.0]), jnp.zeros(2))
    assert np.all(np.isfinite(a))
    state, a = step(params, state, jnp.zeros(2), jnp.array([1e6, -1e6]))
    assert np.all(np.isfinite(a)) and np.all(np.abs(a) <= 1)
    assert all(np.all(np.isfinite(x)) for x in jax.tree_util.tree_leaves(state))


def test_broyden_recovers_a_constant_linear_map_from_two_orthogonal_increments():
    M = jnp.asarray(M_MM / WORKSPACE_HALF_SIDE_MM, jnp.float64 if jax.config.jax_enable_x64 else jnp.float32)
    J = jnp.eye(2, dtype=M.dtype)
    for da in (jnp.array([0.3, 0.0]), jnp.array([0.0, -0.2])):
        J = broyden_update(J, M @ da.astype(M.dtype), da.astype(M.dtype), 1.0, 1e-3)
    np.testing.assert_allclose(J, M, atol=1e-6)
    # an increment below min_step leaves J unchanged
    np.testing.assert_array_equal(broyden_update(J, jnp.ones(2, M.dtype), jnp.full(2, 1e-5, M.dtype), 1.0, 1e-3), J)


def test_jacobian_controller_on_a_static_linear_plant_learns_the_map_and_tracks():
    ctrl, params = _jac()
    targets = circle_targets(80)
    run = jax.jit(lambda p, t: closed_loop(ctrl, p, t, lag=1.0))
    xs, _ = run(params, targets)
    err = np.linalg.norm(np.asarray(xs) - np.asarray(targets), axis=1)
    assert err[40:].max() < 0.05  # mm: exact tracking once J is learnt (plant: p = M a)
    state = ctrl.init(params, jnp.zeros(2))
    x = jnp.zeros(2)
    step = jitted(ctrl)[1]
    for t in targets[:40]:
        before = state
        state, a = step(params, state, x, t)
        x = jnp.asarray(M_MM, x.dtype) @ a
    # the secant condition of the last update holds exactly; along a circle J is learnt to a few percent
    da = before.last_action - before.before_last_action
    np.testing.assert_allclose(state.J @ da, (M_MM / WORKSPACE_HALF_SIDE_MM) @ np.asarray(da), atol=1e-5)
    np.testing.assert_allclose(state.J, M_MM / WORKSPACE_HALF_SIDE_MM, atol=5e-2)


def test_rls_recovers_the_arx_model_of_the_lag_plant():
    """The lag plant x+ = (1 - lag) x + lag M a is ARX(1, 1): RLS with lam = 1 recovers it exactly."""
    lag = 0.6
    ctrl = ARXController()
    params = ctrl.default_params(HALF_SIDE, forgetting=1.0, prior_cov=1e4)
    rng = np.random.default_rng(3)
    x = np.zeros(2)
    state = jitted(ctrl)[0](params, jnp.asarray(x, jnp.float32))
    step = jitted(ctrl)[1]
    for _ in range(40):  # random targets: persistent excitation
        state, a = step(params, state, jnp.asarray(x, jnp.float32), jnp.asarray(rng.uniform(-25, 25, 2), jnp.float32))
        x = x + lag * (M_MM @ np.asarray(a, float) - x)
    theta = np.asarray(state.theta)  # rows: p_t (2), a_t (2), 1
    np.testing.assert_allclose(theta[0:2].T, (1 - lag) * np.eye(2), atol=2e-3)
    np.testing.assert_allclose(theta[2:4].T, lag * M_MM / WORKSPACE_HALF_SIDE_MM, atol=2e-3)
    np.testing.assert_allclose(theta[4], 0.0, atol=2e-3)


def test_arx_fit_recovers_the_lag_plant_offline_and_starts_the_online_fit_there():
    """The offline least squares of a dataset of the lag plant (ARX(1, 1)) gives its coefficients; vmapped over
    two robots' datasets it gives each its own; as ``theta0`` it is the controller's starting model."""
    ctrl = ARXController()
    params = ctrl.default_params(HALF_SIDE)
    rng = np.random.default_rng(4)

    def data(lag, T=300):
        a = rng.uniform(-1, 1, (T, 2))
        x = np.zeros((T + 1, 2))
        for t in range(T):
            x[t + 1] = x[t] + lag * (M_MM @ a[t] - x[t])
        return x, a

    (x1, a1), (x2, a2) = data(0.6), data(0.3)
    theta = np.asarray(ctrl.fit(params, jnp.asarray(x1), jnp.asarray(a1)))
    np.testing.assert_allclose(theta[0:2].T, 0.4 * np.eye(2), atol=1e-4)
    np.testing.assert_allclose(theta[2:4].T, 0.6 * M_MM / WORKSPACE_HALF_SIDE_MM, atol=1e-4)
    both = jax.vmap(lambda x, a: ctrl.fit(params, x, a))(jnp.stack([x1, x2]), jnp.stack([a1, a2]))
    np.testing.assert_allclose(both[0], theta, atol=1e-5)
    np.testing.assert_allclose(np.asarray(both[1])[0:2].T, 0.7 * np.eye(2), atol=1e-4)
    state = ctrl.init(params._replace(theta0=jnp.asarray(theta)), jnp.zeros(2))
    np.testing.assert_allclose(state.theta, theta, rtol=1e-6)
    prior = ctrl.init(params, jnp.zeros(2))
    np.testing.assert_array_equal(np.asarray(prior.theta)[2:4], np.eye(2))  # the kinematics prior without theta0
    with pytest.raises(ConfigError, match="too few"):
        ctrl.fit(params, jnp.zeros((6, 2)), jnp.zeros((5, 2)))
    with pytest.raises(ConfigError, match="must be"):
        ctrl.fit(params, jnp.zeros((10, 2)), jnp.zeros((10, 2)))


def test_rls_update_is_least_squares_on_a_batch():
    rng = np.random.default_rng(0)
    phi = rng.normal(size=(30, 3))
    y = phi @ rng.normal(size=(3, 2))
    theta, cov = jnp.zeros((3, 2)), 1e6 * jnp.eye(3)
    for i in range(30):
        theta, cov = rls_update(theta, cov, jnp.asarray(phi[i], jnp.float32), jnp.asarray(y[i], jnp.float32), 1.0, 1e9)
    np.testing.assert_allclose(theta, np.linalg.lstsq(phi, y, rcond=None)[0], atol=1e-3)
    theta2, cov2 = rls_update(theta, cov, jnp.ones(3), jnp.array([jnp.nan, 0.0]), 1.0, 1e9)
    np.testing.assert_array_equal(theta2, theta)


def test_arx_tracks_the_lag_plant_better_than_k():
    """ARX models the lag, K does not: on the lag plant ARX's steady error is far below K's."""
    targets = circle_targets(120)
    errs = {}
    for name, (ctrl, params) in {"arx": _arx(), "K": (KinematicsController(), KinematicsController().default_params(HALF_SIDE))}.items():
        xs, _ = jax.jit(lambda p, t, c=ctrl: closed_loop(c, p, t, lag=0.3))(params, targets)
        errs[name] = float(np.linalg.norm(np.asarray(xs) - np.asarray(targets), axis=1)[60:].mean())
    assert errs["arx"] < 0.1 < errs["K"]


@pytest.mark.slow
@pytest.mark.parametrize("name", ["jacobian", "arx"])
def test_usable_in_place_of_k_in_the_hybrid(name):
    ctrl, params = CONTROLLERS[name]()
    lc = LSTMController(SMALL_LSTM)
    lp = init_lstm_params(SMALL_LSTM, jax.random.PRNGKey(0))
    hc = HybridController(lc, ctrl)
    targets = circle_targets(20)
    run = jax.jit(closed_loop, static_argnums=0)
    _, a_on = run(ctrl, params, targets)
    _, a_h1 = run(hc, hybrid_params(lp, params, w=1.0), targets)
    np.testing.assert_array_equal(a_h1, a_on)
    _, a_h = run(hc, hybrid_params(lp, params, w=0.1), targets)
    assert np.all(np.isfinite(a_h)) and not np.allclose(a_h, a_on)


def test_bad_parameters_are_refused_with_the_field_named():
    with pytest.raises(ParameterError, match="rate"):
        JacobianController().default_params(HALF_SIDE, rate=1.5)
    with pytest.raises(ParameterError, match="damping"):
        JacobianController().default_params(HALF_SIDE, damping=0.0)
    with pytest.raises(ParameterError, match="forgetting"):
        ARXController().default_params(HALF_SIDE, forgetting=1.2)
    with pytest.raises(ParameterError, match="units"):
        KinematicsController().default_params(HALF_SIDE, units="inch")


def test_kinematics_mm_units_is_the_paper_fit():
    kc = KinematicsController()
    p = kc.default_params(units="mm", pos_scale=30.0, pos_offset=[1.0, 2.0])
    assert float(p.pos_scale) == 1.0 and np.all(np.asarray(p.pos_offset) == 0.0)
    assert (kc.solver, kc.fit_steps, kc.action_steps, float(p.lr)) == ("iterative", 5, 5, pytest.approx(0.02))
    state = kc.init(p, jnp.zeros(2))
    np.testing.assert_array_equal(state.K, np.eye(2))
    # In mm the identity start is 30 times too small: after 30 ticks K is still far from M_MM.
    xs, _ = jax.jit(lambda pp, t: closed_loop(kc, pp, t))(p, circle_targets(30))
    xn, _ = jax.jit(lambda pp, t: closed_loop(kc, pp, t))(kc.default_params(HALF_SIDE), circle_targets(30))
    e = lambda xs: float(np.linalg.norm(np.asarray(xs) - np.asarray(circle_targets(30)), axis=1).mean())  # noqa: E731
    assert e(xs) > 2 * e(xn)


# --- the CC baseline on the four-chamber robot -------------------------------------------------------

from jaxsoft.controllers._cc_pneumatic import (  # noqa: E402
    PneumaticCCController,
    PneumaticCCModel,
    identify_pneumatic_cc,
    pneumatic_cc_params,
    pneumatic_period_map,
)

_TRUE_CC = PneumaticCCModel(stiffness=np.array([90.0, 120.0]), damping=np.array([12.0, 15.0]),
                            gain=np.array([[2800.0, 300.0], [-200.0, 3300.0]]), rest=np.array([0.5, -0.3]))


def _simulate_cc(model, actions, period_s=0.3):
    phi, gamma = (np.asarray(x, np.float64) for x in pneumatic_period_map(
        PneumaticCCModel(*(jnp.asarray(v, jnp.float32) for v in model)), period_s))
    x = np.zeros(4)
    out = [model.rest.copy()]
    for a in actions:
        x = phi @ x + gamma @ a
        out.append(x[:2] + model.rest)
    return np.asarray(out)


@pytest.mark.slow
def test_pneumatic_cc_identification_recovers_the_model_it_was_simulated_from():
    from jaxsoft.plants._rollout import random_smooth_actions

    actions = np.asarray(random_smooth_actions(jax.random.PRNGKey(0), 400, 2, 0.1), np.float64)
    positions = _simulate_cc(_TRUE_CC, actions)
    res = identify_pneumatic_cc(positions, actions, period_s=0.3, steps=1500)
    assert res.rmse_mm < 0.1 < res.initial_rmse_mm
    static_true = np.linalg.solve(np.diag(_TRUE_CC.stiffness), _TRUE_CC.gain)  # mm per unit actuation
    static_fit = np.linalg.solve(np.diag(res.model.stiffness), res.model.gain)
    np.testing.assert_allclose(static_fit, static_true, rtol=0.05, atol=0.5)


def test_pneumatic_cc_controller_holds_a_constant_target_on_its_own_model_exactly():
    """On the model plant, the static inverse a = G^-1 K (pbar - rest) reaches a constant target."""
    ctrl = PneumaticCCController()
    params = pneumatic_cc_params(_TRUE_CC, integral_gain=0.0, period_s=0.3)
    phi, gamma = pneumatic_period_map(params.model, 0.3)
    target = jnp.array([10.0, -5.0])
    x = jnp.zeros(4)
    state = ctrl.init(params, jnp.asarray(_TRUE_CC.rest, jnp.float32))
    step = jax.jit(ctrl.step)
    for _ in range(40):
        p = x[:2] + params.model.rest
        state, a = step(params, state, p, target)
        x = phi @ x + gamma @ a
    np.testing.assert_allclose(x[:2] + params.model.rest, target, atol=1e-3)


def test_pneumatic_cc_conformance_vmap_and_degenerate_inputs():
    ctrl = PneumaticCCController()
    params = pneumatic_cc_params(_TRUE_CC, integral_gain=50.0, period_s=0.3)
    host = HostController(ctrl, params)
    acts = [host(np.array([0.0, np.nan]) if i == 2 else np.zeros(2), np.array([1e6, 3.0])) for i in range(5)]
    assert host.trace_count == 1 and all(np.all(np.isfinite(a)) and np.all(np.abs(a) <= 1) for a in acts)
    assert np.all(np.abs(np.asarray(host.state.integral) * 50.0) <= np.abs(_TRUE_CC.gain).sum(1) + 1e-3)
    obs = jnp.array([[0.0, 0.0], [5.0, -3.0]])
    states = jax.vmap(ctrl.init, in_axes=(None, 0))(params, obs)
    _, a_b = jax.vmap(ctrl.step, in_axes=(None, 0, 0, 0))(params, states, obs, obs + 1)
    for i in range(2):
        np.testing.assert_allclose(a_b[i], ctrl.step(params, ctrl.init(params, obs[i]), obs[i], obs[i] + 1)[1],
                                   rtol=1e-5, atol=1e-6)
    with pytest.raises(ParameterError, match="stiffness"):
        pneumatic_cc_params(_TRUE_CC._replace(stiffness=np.array([0.0, 1.0])), 0.0, 0.3)


# --- jaxsoft sweep --controller --------------------------------------------------------------------


def _sweep_config(kind, *extra):
    import argparse

    from jaxsoft.cli.sweep import add_arguments, config_from_args

    parser = argparse.ArgumentParser()
    add_arguments(parser)
    args = ["--out", "unused", "--robots", "alpha0,beta3", "--trajectories", "A", "--targets", "6", "--trials", "1",
            "--random-init", "1-3-8", "--controller", kind, "--no-progress", *extra]
    return config_from_args(parser.parse_args(args))


@pytest.mark.parametrize("kind, online", [("jacobian", JacobianController), ("arx", ARXController),
                                          ("hybrid-arx", ARXController), ("hybrid-jacobian", JacobianController)])
def test_sweep_accepts_the_new_controllers(kind, online):
    from jaxsoft._errors import ConfigError
    from jaxsoft.studies.sweep._engine import build_controller

    config = _sweep_config(kind)
    assert config.controller == kind and config.weights == ((0.1,) if kind.startswith("hybrid") else (1.0,))
    built = build_controller(config)[0]
    assert isinstance(built.online if kind.startswith("hybrid") else built, online)
    if not kind.startswith("hybrid"):
        with pytest.raises(ConfigError, match="--w applies"):
            _sweep_config(kind, "--w", "0.5")


def test_sweep_params_of_a_hybrid_with_the_jacobian_in_place_of_k():
    """The engine's per-run parameters for a traced w are a hybrid with the Jacobian's parameters."""
    from jaxsoft.controllers._hybrid import HybridParams
    from jaxsoft.controllers._jacobian import JacobianParams
    from jaxsoft.studies.sweep._engine import build_controller

    ctrl, shared, make = build_controller(_sweep_config("hybrid-jacobian"))
    params = make(shared, jnp.float32(0.25))
    assert isinstance(params, HybridParams) and isinstance(params.online, JacobianParams)
    state = ctrl.init(params, jnp.zeros(2))
    _, a = ctrl.step(params, state, jnp.zeros(2), jnp.array([5.0, -5.0]))
    _, a_on = ctrl.online.step(params.online, state.online, jnp.zeros(2), jnp.array([5.0, -5.0]))
    _, a_off = ctrl.offline.step(params.offline, state.offline, jnp.zeros(2), jnp.array([5.0, -5.0]))
    np.testing.assert_allclose(a, np.clip(0.25 * a_on + 0.75 * a_off, -1, 1), atol=1e-6)


# --- the study's configuration and command line ------------------------------------------------------


@pytest.mark.parametrize("field, value, needle", [
    ("trials", 0, "'trials' must be an integer >= 1"),
    ("gru", "4-10-128-0.1", "'gru' a GRU"),
    ("sections", ("table", "plots"), "unknown sections ['plots']"),
    ("switch_steps", (100, 500), "switch_steps must lie in [0, n_targets = 400)"),
    ("plant_models", ("memory", "elastic"), ("'plant_models' must list distinct plant models from line, memory, "
                                             "quasi_static, got ('memory', 'elastic') (unknown: 'elastic')")),
    ("plant_models", ("memory", "memory"), "'plant_models' must list distinct plant models"),
    ("plant_models", (), "'plant_models' must list distinct plant models"),
    ("rows", ("K", "PID"), "'rows' must list controllers from LSTM, Streaming LSTM, GRU, K"),
    ("stream", "4-10-128-0.1", "'stream' a streaming LSTM (stream-...)"),
    ("lstm", "stream-4-10-128-0.1", "'lstm' must name a window LSTM"),
])
def test_study_config_errors_name_the_field(field, value, needle):
    from jaxsoft._errors import ConfigError
    from jaxsoft.studies._controllers_study import ControllersStudyConfig

    with pytest.raises(ConfigError) as info:
        ControllersStudyConfig.quick_config(**{field: value})
    assert needle in str(info.value)


def test_controllers_cli_bad_input_is_one_line_and_exit_2(capsys):
    from jaxsoft.cli import main

    assert main(["controllers", "--quick", "--sections", "table,bogus"]) == 2
    err = capsys.readouterr().err.strip()
    assert err.count("\n") == 0 and "unknown sections ['bogus']" in err


def test_controllers_cli_unknown_plant_model_is_one_line_and_exit_2(capsys):
    from jaxsoft.cli import main

    assert main(["controllers", "--quick", "--plant-models", "memory,elastic"]) == 2
    err = capsys.readouterr().err.strip()
    assert err.count("\n") == 0 and "'plant_models'" in err and "unknown: 'elastic'" in err


def _tiny_study(**overrides):
    from jaxsoft.studies._controllers_study import ControllersStudyConfig

    # two rows (each row is one closed-loop compilation per model): K (no identification) and the CC
    # (identified on each model's own alpha0 run); no network is then trained
    base = dict(n_samples=300, lstm="1-3-8-0", gru="gru-1-3-8-0", max_epochs=1, cc_steps=20, n_targets=10,
                switch_steps=(5,), windows=(3,), trials=1, cost_batch=2, cost_repeats=1, sections=("table", "cost"),
                rows=("CC", "K"))
    base.update(overrides)
    return ControllersStudyConfig.quick_config(**base)


@pytest.fixture(scope="module")
def tiny_study():
    from jaxsoft.studies._controllers_study import run_controllers_study

    return run_controllers_study(_tiny_study())


@pytest.mark.slow
def test_quick_study_runs_every_plant_model_with_its_own_data(tiny_study):
    """Both plant models by default, each with its own alpha0 data, networks, CC and table; the cost (no
    plant) once, beside them."""
    import json

    r = tiny_study
    assert r["plant_models"] == ["line", "quasi_static"] == list(r["plants"]) and r["controllers"] == ["K", "CC"]
    assert "cost" in r and set(r["cost"]["rows"]) == set(r["controllers"])
    cols = [f"{g} {t}" for g in ("alpha0", "alpha*", "beta*") for t in "AB"]
    for model, rec in r["plants"].items():
        assert set(rec) >= {"dataset", "networks", "cc", "table"} and "cost" not in rec and "window" not in rec
        assert f"model={model!r}" in rec["table"]["plant"]
        assert list(rec["table"]["rows"]) == r["controllers"] and rec["table"]["columns"] == cols
        for row in rec["table"]["rows"].values():
            assert all(np.isfinite(row[c]["mean"]) and row[c]["n_steps"] == 10 * (1 if c.startswith("alpha0") else 3)
                       for c in cols)
    mem, qs = r["plants"]["line"], r["plants"]["quasi_static"]
    # the models' alpha0 runs differ, so do the CC models identified on them and the online controllers' errors
    assert mem["cc"]["model"] != qs["cc"]["model"]
    assert mem["table"]["rows"]["K"]["beta* A"]["mean"] != qs["table"]["rows"]["K"]["beta* A"]["mean"]
    assert json.loads(json.dumps(r["plants"])) == r["plants"]


def test_quick_study_one_model_equals_its_part_of_the_two_model_run(tiny_study):
    """A study of the quasi-static model alone gives the figures of the two-model run's quasi-static part."""
    from jaxsoft.studies._controllers_study import run_controllers_study

    one = run_controllers_study(_tiny_study(plant_models=("quasi_static",), sections=("table",)))
    assert one["plant_models"] == ["quasi_static"] and "cost" not in one
    assert one["plants"]["quasi_static"]["table"] == tiny_study["plants"]["quasi_static"]["table"]
    assert one["plants"]["quasi_static"]["cc"] == tiny_study["plants"]["quasi_static"]["cc"]


def test_report_has_one_table_per_model_and_computed_comparisons(tiny_study):
    from jaxsoft.studies._controllers_report import format_controllers_report, table_comparisons

    md = format_controllers_report(tiny_study)
    assert md.count("### The table on ") == 2 and "## Plant model: line" in md and "## Plant model: quasi_static" in md
    assert md.index("## Plant model: line") < md.index("## Plant model: quasi_static") < md.index("## Cost per step")
    rows = tiny_study["plants"]["line"]["table"]["rows"]
    best = min(rows, key=lambda n: rows[n]["beta* A"]["mean"] + rows[n]["beta* B"]["mean"])
    assert f"On beta* (mean of A and B) the lowest error is {best}'s" in " ".join(
        table_comparisons(tiny_study["plants"]["line"]["table"]))
    qs_rows = tiny_study["plants"]["quasi_static"]["table"]["rows"]
    beta = lambda r, n: (r[n]["beta* A"]["mean"] + r[n]["beta* B"]["mean"]) / 2  # noqa: E731
    up = sum(beta(rows, n) > beta(qs_rows, n) for n in rows)
    assert "## line vs quasi_static" in md
    assert f"{up} of {len(rows)} controllers have a higher error on line than on quasi_static" in md


@pytest.mark.slow
def test_streaming_lstm_rows_train_their_own_network_and_run_alone_and_in_the_hybrid():
    """The streaming LSTM (its state carried from tick to tick) is a network of its own: trained by truncated
    BPTT on the model's alpha0 data, run alone and under the hybrid with K; the report compares the hybrid
    with the streaming LSTM alone."""
    from jaxsoft.studies._controllers_report import table_comparisons
    from jaxsoft.studies._controllers_study import run_controllers_study

    r = run_controllers_study(_tiny_study(plant_models=("quasi_static",), sections=("table",),
                                          rows=("Streaming LSTM", "Hybrid streaming LSTM+K"), stream="stream-1-3-8-0"))
    rec = r["plants"]["quasi_static"]
    assert list(rec["networks"]) == ["Streaming LSTM"] and rec["networks"]["Streaming LSTM"]["label"] == "stream-1-3-8-0"
    rows = rec["table"]["rows"]
    assert list(rows) == ["Streaming LSTM", "Hybrid streaming LSTM+K"]
    assert all(np.isfinite(v["mean"]) for row in rows.values() for v in row.values())
    assert rows["Streaming LSTM"]["beta* A"] != rows["Hybrid streaming LSTM+K"]["beta* A"]
    said = " ".join(table_comparisons(rec["table"]))
    assert "Hybrid streaming LSTM+K on beta*:" in said and "the Streaming LSTM alone" in said


def test_combined_results_of_single_model_runs_keep_each_model():
    from jaxsoft._errors import ConfigError
    from jaxsoft.studies._controllers_study import combine_controllers_results

    a = {"config": {"plant_models": ["memory"]}, "plant_models": ["memory"], "plants": {"memory": {"x": 1}},
         "wall_time_s": 2.0}
    b = {"config": {"plant_models": ["quasi_static"]}, "plant_models": ["quasi_static"],
         "plants": {"quasi_static": {"x": 2}}, "wall_time_s": 3.0}
    both = combine_controllers_results([a, b])
    assert both["plant_models"] == ["memory", "quasi_static"] == both["config"]["plant_models"]
    assert both["plants"] == {"memory": {"x": 1}, "quasi_static": {"x": 2}} and both["wall_time_s"] == 5.0
    with pytest.raises(ConfigError, match="appears twice"):
        combine_controllers_results([a, a])

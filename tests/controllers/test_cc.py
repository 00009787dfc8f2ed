"""The CC model-based baseline (Eq. 6-7): identification, tracking on its own model, interface."""

import functools

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import jaxsoft
from jaxsoft.controllers._cc import (
    CCController,
    CCModel,
    IdentifyConfig,
    cc_model_from_arm,
    cc_params,
    identify_cc,
    simulate_cc,
)
from jaxsoft.loop._closed_loop import closed_loop
from jaxsoft.controllers._interface import Controller, HostController
from jaxsoft._errors import DatasetError, ParameterError
from jaxsoft.studies._sim_study import evaluation_trajectory as sim_test_trajectory

N_DATA = 1000  # as the study, so the identification compiled here is the study's too


@functools.lru_cache(maxsize=None)
def _one_link_data():
    """1000 periods of random smooth actuation on the nominal arm as a 1-link chain, no actuation noise."""
    arm = jaxsoft.SoftArm(n_links=1, joints="base")
    params = jaxsoft.arm_params(10e3, 0.5, actuation_noise=0.0)
    acts = jaxsoft.random_smooth_actions(jax.random.PRNGKey(0), N_DATA, 1, 0.1, low=0.0, high=0.75)
    obs = jax.jit(jaxsoft.rollout, static_argnums=0)(arm, params, acts, jax.random.PRNGKey(1))
    positions = np.concatenate([np.zeros((1, 1)), np.asarray(obs)], axis=0)
    return params, positions, np.asarray(acts)


@pytest.mark.slow
def test_simulate_cc_equals_one_link_arm():
    params, positions, acts = _one_link_data()
    model = cc_model_from_arm(params)
    q = simulate_cc(model, 0.0, 0.0, float(params.max_torque) * acts[:, 0], 1.0)
    np.testing.assert_allclose(np.asarray(q), positions[1:, 0], atol=1e-4)


@pytest.mark.slow
def test_identification_recovers_one_link_arm():
    """From a guess off by x2, x0.5, x1.5 the fit recovers B, C, K of the 1-link arm (noise-free data)
    within 2 % (B, the least observable at 1 Hz) and 0.5 % (C, K)."""
    params, positions, acts = _one_link_data()
    true = cc_model_from_arm(params)
    guess = CCModel(2.0 * true.inertia, 0.5 * true.damping, 1.5 * true.stiffness)
    res = identify_cc(positions, acts, max_torque=float(params.max_torque), period_s=1.0, init=guess)
    rel = np.asarray(res.model) / np.asarray([float(v) for v in true]) - 1.0
    assert abs(rel[0]) < 0.02, rel
    assert np.all(np.abs(rel[1:]) < 5e-3), rel
    assert res.rmse_rad < 1e-3 < res.initial_rmse_rad
    assert res.loss_history.shape == (IdentifyConfig().steps,) and np.all(np.isfinite(res.loss_history))


def test_identification_rejects_bad_data():
    params, positions, acts = _one_link_data()
    kw = dict(max_torque=1.5e-3, period_s=1.0, init=cc_model_from_arm(params))
    with pytest.raises(DatasetError, match="one row more"):
        identify_cc(positions[:-1], acts, **kw)
    with pytest.raises(DatasetError, match=r"\(T \+ 1, 1\)"):
        identify_cc(np.zeros((11, 2)), np.zeros((10, 1)), **kw)
    bad = positions.copy()
    bad[5] = np.nan
    with pytest.raises(DatasetError, match="non-finite"):
        identify_cc(bad, acts, **kw)
    with pytest.raises(ParameterError, match="max_torque"):
        identify_cc(positions, acts, **{**kw, "max_torque": 0.0})


def _cc(params, model=None, gain_per_torque=0.2):
    model = cc_model_from_arm(params) if model is None else model
    mt = float(params.max_torque)
    return CCController(), cc_params(model, gain_per_torque * mt, mt, 1.0)


@pytest.mark.slow
def test_cc_tracks_on_its_own_model():
    """On the 1-link arm it models exactly (no noise), Eq. 7 follows the study's test trajectory within
    2 % of the working space on average; without the dynamic terms (B = C = 0: statics plus integral)
    the error is several times larger, so the feedforward does the tracking."""
    params = jaxsoft.arm_params(10e3, 0.5, actuation_noise=0.0)
    arm = jaxsoft.SoftArm(n_links=1, joints="base")
    ctrl, p = _cc(params)
    tg = jnp.asarray(sim_test_trajectory(80), jnp.float32)
    run = jax.jit(jax.vmap(functools.partial(closed_loop, arm, ctrl), in_axes=(None, 0, None, None)))
    static = p._replace(inertia=jnp.asarray(1e-30, jnp.float32), damping=jnp.asarray(0.0, jnp.float32))
    both = jax.tree_util.tree_map(lambda a, b: jnp.stack([a, b]), p, static)
    res = run(params, both, tg, jax.random.PRNGKey(0))
    err = 100 * np.abs(np.asarray(res.true_positions)[..., 0] - np.asarray(tg)[None, :, 0]) / 2.4
    assert err[0].mean() < 2.0, err[0].mean()
    assert err[1].mean() > 3.0 * err[0].mean(), err.mean(axis=1)


def test_cc_law_by_hand():
    """Eq. 7 with backward differences over the period and the rectangle-rule integral, checked by hand."""
    model = CCModel(2.0, 3.0, 5.0)
    ctrl = CCController()
    p = cc_params(model, 0.5, 100.0, 0.5)
    s = ctrl.init(p, jnp.array([0.1]))
    s, a = ctrl.step(p, s, jnp.array([0.1]), jnp.array([0.3]))
    # qbar_prev = qbar_now = 0.1 (init), integral 0: tau = B (0.2 / 0.25) + C (0.2 / 0.5) + K 0.3
    np.testing.assert_allclose(np.asarray(a) * 100.0, [2.0 * 0.8 + 3.0 * 0.4 + 5.0 * 0.3], rtol=1e-6)
    s, a = ctrl.step(p, s, jnp.array([0.2]), jnp.array([0.4]))
    integral = 0.5 * (0.3 - 0.2)
    tau = 2.0 * (0.4 - 0.6 + 0.1) / 0.25 + 3.0 * 0.1 / 0.5 + 5.0 * 0.4 + 0.5 * integral
    np.testing.assert_allclose(np.asarray(a) * 100.0, [tau], rtol=1e-5)
    np.testing.assert_allclose(np.asarray(s.integral), [integral], rtol=1e-6)


def test_cc_saturates_and_limits_windup():
    model = CCModel(1e-4, 5e-4, 4e-4)
    ctrl = CCController()
    p = cc_params(model, 1e-3, 1.5e-3, 1.0)
    s = ctrl.init(p, jnp.zeros(1))
    for _ in range(50):  # the arm never moves: the integral grows until its clamp
        s, a = ctrl.step(p, s, jnp.zeros(1), jnp.array([2.4]))
    assert float(a[0]) == 1.0
    assert abs(float(p.integral_gain * s.integral[0])) <= float(p.max_torque) * (1 + 1e-6)
    s, a = ctrl.step(p, s, jnp.array([jnp.nan]), jnp.array([2.4]))
    assert np.all(np.isfinite(np.asarray(a))) and np.all(np.isfinite(np.asarray(s.integral)))


def test_cc_interface_jit_vmap_no_recompile():
    params = jaxsoft.arm_params(10e3, 0.5)
    ctrl, p = _cc(params)
    assert isinstance(ctrl, Controller)
    hash(ctrl)
    host = HostController(ctrl, p)
    for q, t in ((0.0, 0.1), (0.05, 0.3), (0.2, 0.5)):
        action = host(np.array([q]), np.array([t]))
        assert action.shape == (1,) and abs(action[0]) <= 1.0
    host.reset()
    host([0.3], [0.7])
    assert host.trace_count == 1
    # vmap over the 25 arms' (here: the grid's first-principles) models and over states
    grid, _, _ = jaxsoft.arm_grid()
    models = cc_model_from_arm(grid)
    mt = float(params.max_torque)
    ps = jax.vmap(lambda b, c, k: p._replace(inertia=b, damping=c, stiffness=k))(*models)
    obs = jnp.zeros((25, 1))
    states = jax.vmap(ctrl.init)(ps, obs)
    states, acts = jax.jit(jax.vmap(ctrl.step))(ps, states, obs, jnp.full((25, 1), 0.5))
    assert acts.shape == (25, 1)
    # first tick from rest at 0 toward 0.5 rad over T = 1 s: qbar' = qbar'' = 0.5, integral 0
    b, c, k = (np.asarray(v) for v in models)
    np.testing.assert_allclose(np.asarray(acts[:, 0]), np.clip(0.5 * (b + c + k) / mt, -1, 1), rtol=1e-5)


def test_cc_params_validation():
    m = CCModel(1e-4, 5e-4, 4e-4)
    with pytest.raises(ParameterError, match="inertia"):
        cc_params(m._replace(inertia=0.0), 0.1, 1.0, 1.0)
    with pytest.raises(ParameterError, match="integral_gain"):
        cc_params(m, -1.0, 1.0, 1.0)
    with pytest.raises(ParameterError, match="period_s"):
        cc_params(m, 0.1, 1.0, float("nan"))

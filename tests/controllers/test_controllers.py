import functools

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from jaxsoft.controllers._interface import Controller, HostController
from jaxsoft._errors import ParameterError
from jaxsoft.controllers._hybrid import HybridController, HybridParams, hybrid_params
from jaxsoft.controllers._kinematics import KinematicsController
from jaxsoft.controllers._lstm import LSTMController, init_lstm_params

from _synthetic import SMALL_LSTM, circle_targets, closed_loop, jitted
from jaxsoft.plants import WORKSPACE_HALF_SIDE_MM as HALF_SIDE

SMALL = SMALL_LSTM


@functools.lru_cache(maxsize=None)
def _lstm():
    ctrl = LSTMController(SMALL)
    return ctrl, init_lstm_params(SMALL, jax.random.PRNGKey(0))


@functools.lru_cache(maxsize=None)
def _kin(solver="iterative"):
    ctrl = KinematicsController(solver=solver)
    return ctrl, ctrl.default_params(HALF_SIDE)


def _hybrid(w=0.1, switch_step=None):
    lc, lp = _lstm()
    kc, kp = _kin()
    return HybridController(lc, kc), hybrid_params(lp, kp, w=w, switch_step=switch_step)


CONTROLLERS = {
    "lstm": _lstm,
    "kinematics-iterative": lambda: _kin("iterative"),
    "kinematics-ridge": lambda: _kin("ridge"),
    "hybrid": _hybrid,
}


@pytest.mark.parametrize("name", sorted(CONTROLLERS))
def test_interface_conformance_jit_and_shapes(name):
    ctrl, params = CONTROLLERS[name]()
    assert isinstance(ctrl, Controller)
    hash(ctrl)  # static configuration, closable by jit
    init, step = jitted(ctrl)
    state = init(params, jnp.zeros(2))
    state2, action = step(params, state, jnp.array([1.0, -2.0]), jnp.array([3.0, 4.0]))
    assert action.shape == (2,) and bool(jnp.all(jnp.abs(action) <= 1.0))
    assert jax.tree_util.tree_structure(state2) == jax.tree_util.tree_structure(state)
    for a, b in zip(jax.tree_util.tree_leaves(state), jax.tree_util.tree_leaves(state2)):
        assert a.shape == b.shape and a.dtype == b.dtype
    state3 = ctrl.observe_action(state2, jnp.array([0.5, -0.5]))
    assert jax.tree_util.tree_structure(state3) == jax.tree_util.tree_structure(state)


@pytest.mark.slow
@pytest.mark.parametrize("name", sorted(CONTROLLERS))
def test_vmap_over_state_matches_single(name):
    ctrl, params = CONTROLLERS[name]()
    obs0 = jnp.array([[0.0, 0.0], [5.0, -3.0], [-10.0, 2.0]])
    targets = jnp.array([[1.0, 1.0], [6.0, -2.0], [-9.0, 4.0]])
    states = jax.vmap(ctrl.init, in_axes=(None, 0))(params, obs0)
    _, actions = jax.vmap(ctrl.step, in_axes=(None, 0, 0, 0))(params, states, obs0, targets)
    init, step = jitted(ctrl)
    for i in range(3):
        _, a = step(params, init(params, obs0[i]), obs0[i], targets[i])
        np.testing.assert_allclose(actions[i], a, rtol=1e-5, atol=1e-6)


def test_hybrid_vmaps_over_w_and_blends_linearly():
    ctrl, params = _hybrid()
    ws = jnp.array([0.0, 0.25, 1.0])
    batched = hybrid_params(params.offline, params.online, w=ws)
    axes = HybridParams(None, None, 0, None)  # vmap over w only
    run = jax.vmap(
        lambda p: ctrl.step(p, ctrl.init(p, jnp.zeros(2)), jnp.zeros(2), jnp.array([5.0, 5.0]))[1], in_axes=(axes,)
    )
    actions = run(batched)
    a_lstm = actions[0]
    a_k = actions[2]
    np.testing.assert_allclose(actions[1], jnp.clip(0.25 * a_k + 0.75 * a_lstm, -1, 1), atol=1e-6)
    assert not np.allclose(a_lstm, a_k)


def test_hybrid_w0_equals_lstm_and_w1_equals_kinematics_exactly_in_closed_loop():
    lc, lp = _lstm()
    kc, kp = _kin()
    targets = circle_targets(30)
    hc = HybridController(lc, kc)
    run = jax.jit(closed_loop, static_argnums=0)
    xs_l, a_l = run(lc, lp, targets)
    xs_k, a_k = run(kc, kp, targets)
    xs_h0, a_h0 = run(hc, hybrid_params(lp, kp, w=0.0), targets)
    xs_h1, a_h1 = run(hc, hybrid_params(lp, kp, w=1.0), targets)
    np.testing.assert_array_equal(a_h0, a_l)
    np.testing.assert_array_equal(xs_h0, xs_l)
    np.testing.assert_array_equal(a_h1, a_k)
    np.testing.assert_array_equal(xs_h1, xs_k)


def test_switch_schedule_gives_kinematics_only_from_the_switch_step():
    lc, lp = _lstm()
    kc, kp = _kin()
    hc = HybridController(lc, kc)
    params = hybrid_params(lp, kp, w=0.1, switch_step=4)
    assert [float(hc.weight(params, jnp.asarray(t))) for t in (0, 3, 4, 10)] == pytest.approx([0.1, 0.1, 1.0, 1.0])
    state = hc.init(params, jnp.zeros(2))
    step, k_step, l_step = jitted(hc)[1], jitted(kc)[1], jitted(lc)[1]
    for t in range(6):
        target = jnp.array([2.0 * t, -1.0 * t])
        _, a_k = k_step(kp, state.online, jnp.zeros(2), target)
        _, a_l = l_step(lp, state.offline, jnp.zeros(2), target)
        state, a = step(params, state, jnp.zeros(2), target)
        expected = a_k if t >= 4 else jnp.clip(0.1 * a_k + 0.9 * a_l, -1, 1)
        np.testing.assert_allclose(a, expected, atol=1e-6)
    assert int(state.t) == 6


@pytest.mark.parametrize("w", [-0.1, 1.5, float("nan")])
def test_w_outside_unit_interval_is_a_clear_error(w):
    lc, lp = _lstm()
    kc, kp = _kin()
    with pytest.raises(ParameterError, match=r"w .* must be in \[0, 1\]"):
        hybrid_params(lp, kp, w=w)


def test_hand_built_params_with_a_bad_w_are_refused_at_init():
    lc, lp = _lstm()
    kc, kp = _kin()
    hc = HybridController(lc, kc)
    with pytest.raises(ParameterError, match=r"w .* must be in \[0, 1\]"):
        hc.init(HybridParams(lp, kp, w=1.5), jnp.zeros(2))
    state = hc.init(HybridParams(lp, kp), jnp.zeros(2))  # the defaults: w = 0.1, never switch
    assert int(state.t) == 0


def test_negative_switch_step_is_an_error():
    lc, lp = _lstm()
    kc, kp = _kin()
    with pytest.raises(ParameterError, match="switch_step"):
        hybrid_params(lp, kp, w=0.1, switch_step=-3)


def test_host_controller_compiles_once_and_resets():
    ctrl, params = _kin("ridge")
    host = HostController(ctrl, params)
    rng = np.random.default_rng(0)
    first = [host(rng.normal(size=2), rng.normal(size=2)) for _ in range(3)]
    assert host.trace_count == 1
    assert all(isinstance(a, np.ndarray) and a.shape == (2,) for a in first)
    host(np.array([3.0, 4.0], np.float64), [1, 2])  # other dtypes / Python lists: no retrace
    assert host.trace_count == 1
    assert int(host.state.t) == 4
    host.reset()
    assert host.state is None
    host.reset(np.zeros(2))
    assert int(host.state.t) == 0
    host(np.zeros(2), np.ones(2))
    assert host.trace_count == 1
    with pytest.raises(ValueError, match="shape"):
        host(np.zeros(3), np.ones(2))


def test_host_controller_matches_the_pure_step():
    ctrl, params = _kin("ridge")
    host = HostController(ctrl, params)
    init, step = jitted(ctrl)
    state = init(params, jnp.zeros(2))
    rng = np.random.default_rng(1)
    for _ in range(5):
        obs, tgt = rng.normal(size=(2, 2)).astype(np.float32) * 10
        state, a = step(params, state, obs, tgt)
        np.testing.assert_array_equal(host(obs, tgt), a)


def test_warmup_compiles_everything_before_the_first_tick():
    ctrl, params = _kin("ridge")
    host = HostController(ctrl, params)
    seconds = host.warmup()
    assert seconds > 0 and host.trace_count == 1 and host.state is None
    before = host._step._cache_size(), host._init._cache_size(), host._observe_action._cache_size()
    a = host(np.array([1.0, 2.0]), np.array([3.0, 4.0]))
    host.observe_action(a)
    assert host.trace_count == 1  # the first real tick reused the warm-up's compilation
    assert (host._step._cache_size(), host._init._cache_size(), host._observe_action._cache_size()) == before

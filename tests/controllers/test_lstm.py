import jax
import jax.numpy as jnp
import numpy as np
import pytest

from jaxsoft._errors import ConfigError
from jaxsoft.controllers._lstm import (
    LSTMConfig,
    LSTMController,
    Normalisation,
    _net,
    dropout_masks,
    init_lstm_params,
    lstm_features,
)
from jaxsoft.learn._train import make_windows

from _synthetic import SMALL_LSTM, jitted, synthetic_run

SMALL = SMALL_LSTM


def test_features_rows_are_next_position_position_previous_action():
    norm = Normalisation.identity(2, 2)
    positions = jnp.arange(8.0).reshape(4, 2)  # p_{t-2} .. p_{t+1}
    actions = -jnp.arange(6.0).reshape(3, 2)  # a_{t-3} .. a_{t-1}
    x = lstm_features(norm, positions, actions)
    assert x.shape == (3, 6)
    np.testing.assert_array_equal(x[-1], jnp.concatenate([positions[3], positions[2], actions[2]]))
    np.testing.assert_array_equal(x[0], jnp.concatenate([positions[1], positions[0], actions[0]]))


def test_controller_sees_exactly_the_training_windows():
    """Replaying a recorded run through the controller (target = measured next position, applied action
    = recorded action) gives the network the same inputs as the training windows, hence the same outputs."""
    actions, positions = synthetic_run(12, seed=3)
    ctrl = LSTMController(SMALL)
    params = init_lstm_params(SMALL, jax.random.PRNGKey(1))._replace(
        norm=Normalisation(jnp.array([1.0, -2.0]), jnp.array([10.0, 12.0]), jnp.zeros(2), jnp.full(2, 0.5))
    )
    win = make_windows(SMALL, positions, actions, params.norm)
    step = jitted(ctrl)[1]
    net = _net(SMALL)
    pred_windows = jax.jit(jax.vmap(lambda x: net.apply(params.variables, x)))(jnp.asarray(win.x))
    expected = np.clip(np.asarray(pred_windows) * 0.5, -1, 1)
    state = jitted(ctrl)[0](params, positions[0])
    got = []
    for t in range(12):
        state, a = step(params, state, positions[t], positions[t + 1])
        got.append(np.asarray(a))
        state = ctrl.observe_action(state, actions[t])
    np.testing.assert_allclose(np.stack(got)[SMALL.window:], expected, rtol=1e-4, atol=1e-5)


def test_initial_history_is_a_rested_robot():
    ctrl = LSTMController(SMALL)
    params = init_lstm_params(SMALL, jax.random.PRNGKey(0))
    state = ctrl.init(params, jnp.array([3.0, -4.0]))
    np.testing.assert_array_equal(state.pos_hist, np.tile([3.0, -4.0], (3, 1)))
    np.testing.assert_array_equal(state.act_hist, np.zeros((3, 2)))


@pytest.mark.parametrize(
    "kwargs, field",
    [({"layers": 0}, "layers"), ({"window": 2.5}, "window"), ({"hidden": -1}, "hidden"), ({"dropout": 1.0}, "dropout")],
)
def test_bad_config_names_the_field(kwargs, field):
    with pytest.raises(ConfigError, match=f"'{field}'"):
        LSTMConfig(**kwargs)


def test_label_is_table1_name():
    assert LSTMConfig().label == "4-10-128-0.1"
    assert LSTMConfig(layers=4, window=6).label == "4-6-128-0.1"


def test_dropout_masks_rate_and_scale():
    cfg = LSTMConfig(layers=3, window=4, hidden=32)
    masks = jax.jit(dropout_masks, static_argnums=(2, 3))
    m = masks(jax.random.PRNGKey(0), 0.3, 64, cfg)
    assert m.shape == (64, 2, 4, 32)
    assert abs(float(jnp.mean(m == 0)) - 0.3) < 0.02
    np.testing.assert_allclose(np.unique(np.asarray(m)), [0.0, 1 / 0.7], rtol=1e-6)
    assert bool(jnp.all(masks(jax.random.PRNGKey(1), 0.0, 64, cfg) == 1.0))  # traced rate: no recompile


@pytest.mark.slow
def test_gradient_matches_finite_differences_and_is_finite():
    cfg = LSTMConfig(layers=2, window=2, hidden=4)
    net = _net(cfg)
    variables = init_lstm_params(cfg, jax.random.PRNGKey(2)).variables
    x = jnp.asarray(np.random.default_rng(3).normal(size=(cfg.window, cfg.features)), jnp.float32)

    @jax.jit
    def f(v):
        return jnp.sum(net.apply(v, x) ** 2)

    g = jax.jit(jax.grad(f))(variables)
    assert all(bool(jnp.all(jnp.isfinite(leaf))) for leaf in jax.tree_util.tree_leaves(g))
    rng = np.random.default_rng(4)
    direction = jax.tree_util.tree_map(lambda a: jnp.asarray(rng.normal(size=a.shape), a.dtype), variables)
    eps = 1e-2
    shift = jax.jit(lambda v, d, e: jax.tree_util.tree_map(lambda a, b: a + e * b, v, d))
    fd = (f(shift(variables, direction, eps)) - f(shift(variables, direction, -eps))) / (2 * eps)
    dot = jax.jit(lambda a, b: sum(jnp.sum(x * y) for x, y in zip(jax.tree_util.tree_leaves(a), jax.tree_util.tree_leaves(b))))
    analytic = dot(g, direction)
    np.testing.assert_allclose(float(fd), float(analytic), rtol=2e-2, atol=1e-4)


def _reference_lstm(cfg, variables, x, mask=None):
    """Eq. 1 written plainly: one layer after the other, a ``lax.scan`` over the window each, the logistic
    function as ``jax.nn.sigmoid`` (the layer-by-layer form the wavefront replaced)."""
    p = variables["params"]
    h_seq = x
    for layer in range(cfg.layers):
        gates_in = h_seq @ p[f"w_in_{layer}"] + p[f"b_{layer}"]

        def cell(carry, g_in, w_h=p[f"w_h_{layer}"]):
            h, c = carry
            i, f, gg, o = jnp.split(g_in + h @ w_h, 4)
            c = jax.nn.sigmoid(f) * c + jax.nn.sigmoid(i) * jnp.tanh(gg)
            h = jax.nn.sigmoid(o) * jnp.tanh(c)
            return (h, c), h

        zeros = jnp.zeros((cfg.hidden,))
        _, h_seq = jax.lax.scan(cell, (zeros, zeros), gates_in)
        if mask is not None and layer < cfg.layers - 1:
            h_seq = h_seq * mask[layer]
    return h_seq[-1] @ p["head"]["kernel"] + p["head"]["bias"]


@pytest.mark.slow
@pytest.mark.parametrize("layers, window", [(4, 10), (3, 2), (1, 5)])
def test_wavefront_lstm_equals_layer_by_layer_scan(layers, window):
    """The unrolled wavefront (every anti-diagonal of the layer x step grid at once) computes Eq. 1 as the
    layer-by-layer scan does, with and without dropout masks, and with fewer steps than layers."""
    cfg = LSTMConfig(layers=layers, window=window, hidden=16)
    net = _net(cfg)
    variables = init_lstm_params(cfg, jax.random.PRNGKey(5)).variables
    x = jnp.asarray(np.random.default_rng(6).normal(size=(8, cfg.window, cfg.features)), jnp.float32)
    masks = dropout_masks(jax.random.PRNGKey(7), 0.3, 8, cfg)
    got = jax.jit(jax.vmap(lambda xx: net.apply(variables, xx)))(x)
    want = jax.jit(jax.vmap(lambda xx: _reference_lstm(cfg, variables, xx)))(x)
    np.testing.assert_allclose(np.asarray(got), np.asarray(want), rtol=0, atol=1e-5)
    got_m = jax.jit(jax.vmap(lambda xx, m: net.apply(variables, xx, m)))(x, masks)
    want_m = jax.jit(jax.vmap(lambda xx, m: _reference_lstm(cfg, variables, xx, m)))(x, masks)
    np.testing.assert_allclose(np.asarray(got_m), np.asarray(want_m), rtol=0, atol=1e-5)
    if layers > 1:  # the masks reached the network (one layer has no dropout between layers)
        assert float(jnp.max(jnp.abs(got_m - got))) > 1e-3
    else:
        np.testing.assert_array_equal(np.asarray(got_m), np.asarray(got))


@pytest.mark.slow
def test_default_lstm_forward_within_1e_5_of_the_scan_form():
    """Issue 15's numerics bound on the paper's 4-10-128 network at a trained-network scale of inputs."""
    cfg = LSTMConfig()
    variables = init_lstm_params(cfg, jax.random.PRNGKey(8)).variables
    x = jnp.asarray(np.random.default_rng(9).normal(size=(64, cfg.window, cfg.features)) * 2, jnp.float32)
    got = jax.jit(jax.vmap(lambda xx: _net(cfg).apply(variables, xx)))(x)
    want = jax.jit(jax.vmap(lambda xx: _reference_lstm(cfg, variables, xx)))(x)
    assert float(jnp.max(jnp.abs(got - want))) <= 1e-5

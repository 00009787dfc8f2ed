import jax
import jax.numpy as jnp
import numpy as np
import pytest

from jaxsoft._errors import ConfigError
from jaxsoft._lstm import (
    LSTMConfig,
    LSTMController,
    Normalisation,
    _net,
    dropout_masks,
    init_lstm_params,
    lstm_features,
)
from jaxsoft._train import make_windows

from test_controllers_synthetic import SMALL_LSTM, jitted, synthetic_run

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
    pred_windows = jax.vmap(lambda x: net.apply(params.variables, x))(jnp.asarray(win.x))
    expected = np.clip(np.asarray(pred_windows) * 0.5, -1, 1)
    state = ctrl.init(params, positions[0])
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
    masks = dropout_masks
    m = masks(jax.random.PRNGKey(0), 0.3, 64, LSTMConfig(layers=3, window=4, hidden=32))
    assert m.shape == (64, 2, 4, 32)
    assert abs(float(jnp.mean(m == 0)) - 0.3) < 0.02
    np.testing.assert_allclose(np.unique(np.asarray(m)), [0.0, 1 / 0.7], rtol=1e-6)
    assert bool(jnp.all(masks(jax.random.PRNGKey(0), 0.0, 4, SMALL) == 1.0))


def test_gradient_matches_finite_differences_and_is_finite():
    cfg = LSTMConfig(layers=2, window=2, hidden=4)
    net = _net(cfg)
    variables = init_lstm_params(cfg, jax.random.PRNGKey(2)).variables
    x = jax.random.normal(jax.random.PRNGKey(3), (cfg.window, cfg.features))

    @jax.jit
    def f(v):
        return jnp.sum(net.apply(v, x) ** 2)

    g = jax.jit(jax.grad(f))(variables)
    assert all(bool(jnp.all(jnp.isfinite(leaf))) for leaf in jax.tree_util.tree_leaves(g))
    direction = jax.tree_util.tree_map(lambda a: jax.random.normal(jax.random.PRNGKey(4), a.shape), variables)
    eps = 1e-2
    plus = jax.tree_util.tree_map(lambda a, d: a + eps * d, variables, direction)
    minus = jax.tree_util.tree_map(lambda a, d: a - eps * d, variables, direction)
    fd = (f(plus) - f(minus)) / (2 * eps)
    analytic = sum(jnp.sum(a * d) for a, d in zip(jax.tree_util.tree_leaves(g), jax.tree_util.tree_leaves(direction)))
    np.testing.assert_allclose(float(fd), float(analytic), rtol=2e-2, atol=1e-4)

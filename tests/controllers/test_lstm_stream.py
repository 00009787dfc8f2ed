"""The streaming LSTM: the same network stepped once per tick with its state carried; truncated-BPTT training."""

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from jaxsoft._errors import ConfigError
from jaxsoft.controllers._factory import make_hybrid
from jaxsoft.controllers._lstm import LSTMConfig, LSTMController, Normalisation, _net, init_lstm_params
from jaxsoft.controllers._lstm_stream import StreamState, rest_features, stream_cell
from jaxsoft.learn._checkpoint import load_checkpoint, save_checkpoint
from jaxsoft.learn._train import TrainConfig, split_bounds, train_lstm, train_lstm_group
from jaxsoft.learn._train_stream import stream_data, stream_predict

from _synthetic import circle_targets, closed_loop, synthetic_run
from jaxsoft.plants import WORKSPACE_HALF_SIDE_MM as HALF_SIDE

STREAM = LSTMConfig(layers=2, window=4, hidden=16, dropout=0.1, streaming=True)
TC = TrainConfig(max_epochs=25, patience=4, batch_size=32, lr=3e-3, seed=0)


@pytest.fixture(scope="module")
def run():
    return synthetic_run(1200, seed=0)


@pytest.fixture(scope="module")
def trained(run):
    actions, positions = run
    return train_lstm(STREAM, positions, actions, TC, progress=False)


def test_label_round_trip_and_bad_combinations():
    cfg = LSTMConfig.from_label("stream-4-10-128-0.1")
    assert cfg.streaming and cfg.cell == "lstm" and cfg.label == "stream-4-10-128-0.1"
    assert LSTMConfig.from_dict(cfg.to_dict()) == cfg
    assert not LSTMConfig.from_dict({k: v for k, v in LSTMConfig().to_dict().items() if k != "streaming"}).streaming
    with pytest.raises(ConfigError, match="streaming model is an LSTM"):
        LSTMConfig(cell="gru", streaming=True)
    with pytest.raises(ConfigError, match="'streaming'"):
        LSTMConfig(streaming="yes")


def test_w_ticks_from_zero_state_equal_the_window_network():
    """Same parameters, same equations: the streaming cell stepped over a window's rows from a zero state
    gives the window network's output on that window."""
    cfg = LSTMConfig(layers=3, window=5, hidden=16)
    variables = init_lstm_params(cfg, jax.random.PRNGKey(0)).variables
    x = jnp.asarray(np.random.default_rng(1).normal(size=(cfg.window, cfg.features)), jnp.float32)
    want = _net(cfg).apply(variables, x)
    h = c = jnp.zeros((cfg.layers, cfg.hidden))
    for t in range(cfg.window):
        h, c, out = stream_cell(variables["params"], cfg.layers, h, c, x[t])
    np.testing.assert_allclose(np.asarray(out), np.asarray(want), atol=1e-5, rtol=0)


def test_controller_replays_the_training_stream(run):
    """Driven with the recorded targets and actions, the controller's actions are the training-time
    predictions of the same run (teacher forcing), clipped: it sees exactly what training saw."""
    actions, positions = run
    actions, positions = actions[:40], positions[:41]
    norm = Normalisation(jnp.array([1.0, -2.0]), jnp.array([10.0, 12.0]), jnp.zeros(2), jnp.full(2, 0.5))
    params = init_lstm_params(STREAM, jax.random.PRNGKey(2))._replace(norm=norm)
    x, _ = stream_data(positions, actions, norm)
    rest_x = rest_features(norm, jnp.asarray(positions[0], jnp.float32), 2)
    want = np.clip(np.asarray(stream_predict(STREAM, params.variables, jnp.asarray(x), rest_x)) * 0.5, -1, 1)
    ctrl = LSTMController(STREAM)
    init, step = jax.jit(ctrl.init), jax.jit(ctrl.step)
    state = init(params, positions[0])
    assert isinstance(state, StreamState) and state.h.shape == (2, 16)
    got = []
    for t in range(40):
        state, a = step(params, state, positions[t], positions[t + 1])
        got.append(np.asarray(a))
        state = ctrl.observe_action(state, actions[t])
    np.testing.assert_allclose(np.stack(got), want, atol=2e-5, rtol=1e-4)


@pytest.mark.slow
def test_training_learns_and_stops_early(trained, run):
    actions, _ = run
    vals = [h["val_loss"] for h in trained.history]
    assert vals[trained.best_epoch - 1] == min(vals) and min(vals) < 0.5 * vals[0]
    n = len(actions) - STREAM.window
    i_val, i_test = split_bounds(n, TC.split)
    assert trained.split_sizes == (i_val, i_test - i_val, n - i_test)  # the window model's split
    test_labels = actions[STREAM.window + i_test:]
    mean_pred_err = 100 * np.mean(np.abs(test_labels - actions[: STREAM.window + i_val].mean(0))) / 2
    assert trained.test_error_pct < 0.5 * mean_pred_err
    assert trained.stopped_early == (trained.epochs_run < TC.max_epochs)


def test_same_seed_same_weights(trained, run):
    actions, positions = run
    again = train_lstm(STREAM, positions, actions, dataclasses.replace(TC, max_epochs=trained.epochs_run),
                       progress=False)
    for a, b in zip(jax.tree_util.tree_leaves(trained.params.variables), jax.tree_util.tree_leaves(again.params.variables)):
        np.testing.assert_array_equal(np.asarray(a), np.asarray(b))


@pytest.mark.slow
def test_checkpoint_and_hybrid_closed_loop(trained, tmp_path):
    """A streaming checkpoint loads as one, and the hybrid built from it closes the loop (jit, vmap)."""
    path = save_checkpoint(tmp_path / "s.msgpack", trained.config, trained.params)
    config, params, _ = load_checkpoint(path)
    assert config == STREAM
    hybrid, hp = make_hybrid(config, params, w=0.3, pos_scale=HALF_SIDE)
    targets = circle_targets(30)
    run_one = jax.jit(lambda p, x0: closed_loop(hybrid, p, targets, x0)[0])
    xs = jax.vmap(run_one, in_axes=(None, 0))(hp, jnp.zeros((3, 2)) + jnp.arange(3.0)[:, None])
    assert xs.shape == (3, 30, 2) and bool(jnp.all(jnp.isfinite(xs)))
    err = np.linalg.norm(np.asarray(xs[:, 10:]) - np.asarray(targets[10:]), axis=-1).mean()
    untrained = init_lstm_params(config, jax.random.PRNGKey(0), params.norm)
    _, hp0 = make_hybrid(config, untrained, w=0.3, pos_scale=HALF_SIDE)
    err0 = np.linalg.norm(np.asarray(run_one(hp0, jnp.zeros(2))[10:]) - np.asarray(targets[10:]), axis=-1).mean()
    assert err < 0.5 * err0  # the trained network tracks (about 9 against 25 mm on the 12 mm circle)


def test_streaming_models_train_one_at_a_time(run):
    actions, positions = run
    with pytest.raises(ConfigError, match="one at a time"):
        train_lstm_group([STREAM, STREAM], positions, actions, TC, progress=False)

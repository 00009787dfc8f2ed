"""The GRU in place of the LSTM: same interface, same training, same checkpoint format (cell recorded),
old checkpoints loading as LSTMs, and the LSTM's parameters and outputs unchanged by the GRU option."""

import json

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from flax import serialization

from jaxsoft._errors import ConfigError
from jaxsoft.controllers._interface import HostController
from jaxsoft.controllers._lstm import LSTMConfig, LSTMController, init_lstm_params, lstm_action, lstm_features
from jaxsoft.learn._checkpoint import load_checkpoint, save_checkpoint
from jaxsoft.learn._train import TrainConfig, train_lstm

from _synthetic import SMALL_LSTM, synthetic_run

GRU = LSTMConfig(layers=2, window=3, hidden=8, dropout=0.1, cell="gru")


def _sigmoid(x):
    return 1.0 / (1.0 + np.exp(-x))


def _reference(config, variables, x):
    """numpy reference of the stacked network: PyTorch's LSTM / GRU equations, then the linear head."""
    p = {k: np.asarray(v, np.float64) for k, v in variables["params"].items() if k != "head"}
    H = config.hidden
    h_seq = np.asarray(x, np.float64)
    for layer in range(config.layers):
        h, c, out = np.zeros(H), np.zeros(H), []
        for xt in h_seq:
            gi = xt @ p[f"w_in_{layer}"] + p[f"b_{layer}"]
            if config.cell == "gru":
                gh = h @ p[f"w_h_{layer}"] + p[f"b_h_{layer}"]
                r, z = _sigmoid(gi[:H] + gh[:H]), _sigmoid(gi[H:2 * H] + gh[H:2 * H])
                n = np.tanh(gi[2 * H:] + r * gh[2 * H:])
                h = (1 - z) * n + z * h
            else:
                g = gi + h @ p[f"w_h_{layer}"]
                i, f, gg, o = np.split(g, 4)
                c = _sigmoid(f) * c + _sigmoid(i) * np.tanh(gg)
                h = _sigmoid(o) * np.tanh(c)
            out.append(h)
        h_seq = np.stack(out)
    head = variables["params"]["head"]
    return h_seq[-1] @ np.asarray(head["kernel"], np.float64) + np.asarray(head["bias"], np.float64)


@pytest.mark.parametrize("config", [SMALL_LSTM, GRU], ids=["lstm", "gru"])
def test_network_matches_the_pytorch_equations(config):
    params = init_lstm_params(config, jax.random.PRNGKey(2))
    rng = np.random.default_rng(0)
    positions = rng.normal(size=(config.window + 1, 2)).astype(np.float32)
    actions = rng.uniform(-1, 1, (config.window, 2)).astype(np.float32)
    got = lstm_action(config, params, positions, actions)
    x = lstm_features(params.norm, positions, actions)
    np.testing.assert_allclose(got, _reference(config, params.variables, x), rtol=1e-5, atol=1e-6)


def test_lstm_parameters_unchanged_and_gru_has_three_gates():
    lstm = init_lstm_params(SMALL_LSTM, jax.random.PRNGKey(0)).variables["params"]
    gru = init_lstm_params(GRU, jax.random.PRNGKey(0)).variables["params"]
    assert sorted(lstm) == ["b_0", "b_1", "head", "w_h_0", "w_h_1", "w_in_0", "w_in_1"]
    assert lstm["w_h_0"].shape == (8, 32) and gru["w_h_0"].shape == (8, 24)
    assert sorted(gru) == ["b_0", "b_1", "b_h_0", "b_h_1", "head", "w_h_0", "w_h_1", "w_in_0", "w_in_1"]


def test_labels_and_config_dicts():
    assert GRU.label == "gru-2-3-8-0.1" and SMALL_LSTM.label == "2-3-8-0.1"
    assert LSTMConfig.from_label("gru-2-3-8-0.1") == GRU
    assert LSTMConfig.from_label("lstm-2-3-8").cell == "lstm"
    old = {k: v for k, v in SMALL_LSTM.to_dict().items() if k != "cell"}  # written before the GRU existed
    assert LSTMConfig.from_dict(old) == SMALL_LSTM
    with pytest.raises(ConfigError, match="cell"):
        LSTMConfig(cell="rnn")


@pytest.mark.slow
def test_gru_controller_jits_once_and_vmaps():
    ctrl = LSTMController(GRU)
    params = init_lstm_params(GRU, jax.random.PRNGKey(0))
    host = HostController(ctrl, params)
    acts = [host(np.full(2, float(i)), np.ones(2)) for i in range(4)]
    assert host.trace_count == 1 and all(np.all(np.abs(a) <= 1) for a in acts)
    obs = jnp.array([[0.0, 0.0], [5.0, -3.0]])
    states = jax.vmap(ctrl.init, in_axes=(None, 0))(params, obs)
    _, a_b = jax.vmap(ctrl.step, in_axes=(None, 0, 0, 0))(params, states, obs, obs + 1)
    for i in range(2):
        _, a = ctrl.step(params, ctrl.init(params, obs[i]), obs[i], obs[i] + 1)
        np.testing.assert_allclose(a_b[i], a, rtol=1e-5, atol=1e-6)


@pytest.mark.slow
def test_gru_trains_and_round_trips_through_a_checkpoint_with_its_cell(tmp_path):
    actions, positions = synthetic_run(300, seed=1)
    res = train_lstm(GRU, positions, actions, TrainConfig(max_epochs=3, patience=3, seed=0), progress=False)
    losses = [h["val_loss"] for h in res.history]
    assert min(losses[1:]) < losses[0] and np.isfinite(res.test_error_pct)
    path = save_checkpoint(tmp_path / "gru.msgpack", res.config, res.params)
    payload = serialization.msgpack_restore(path.read_bytes())
    assert json.loads(payload["config"])["cell"] == "gru"
    config, params, _ = load_checkpoint(path)
    assert config == GRU
    x = jnp.ones((GRU.window + 1, 2))
    a = jnp.zeros((GRU.window, 2))
    np.testing.assert_array_equal(lstm_action(config, params, x, a), lstm_action(GRU, res.params, x, a))


def test_checkpoint_without_a_cell_loads_as_an_lstm(tmp_path):
    params = init_lstm_params(SMALL_LSTM, jax.random.PRNGKey(0))
    path = save_checkpoint(tmp_path / "old.msgpack", SMALL_LSTM, params)
    payload = serialization.msgpack_restore(path.read_bytes())
    cfg = json.loads(payload["config"])
    del cfg["cell"]
    payload["config"] = json.dumps(cfg)
    path.write_bytes(serialization.msgpack_serialize(payload))
    config, loaded, _ = load_checkpoint(path, expected_config=SMALL_LSTM)
    assert config.cell == "lstm"
    # and a GRU's weights are refused for an LSTM configuration
    gru_path = save_checkpoint(tmp_path / "gru.msgpack", GRU, init_lstm_params(GRU, jax.random.PRNGKey(0)))
    with pytest.raises(Exception, match="cell"):
        load_checkpoint(gru_path, expected_config=SMALL_LSTM)


def test_table1_gru_rows_are_the_five_configurations_with_a_gru(tmp_path, capsys):
    from jaxsoft.cli import main
    from jaxsoft.studies._table1 import TABLE1_CONFIGS, TABLE1_GRU_CONFIGS

    assert [c.label for c in TABLE1_GRU_CONFIGS] == [f"gru-{c.label}" for c in TABLE1_CONFIGS]
    assert main(["table1", "--data", str(tmp_path / "none.npz"), "--out", str(tmp_path / "t.md"), "--cells", "rnn"]) == 2
    assert "--cells must list lstm and/or gru" in capsys.readouterr().err

import dataclasses
import json

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from jaxsoft.learn._collect import collect, collect_batch
from jaxsoft.learn._dataset import load_dataset
from jaxsoft.cli import main


@dataclasses.dataclass(frozen=True)
class LinearLagPlant:
    """A cheap stand-in with the plant interface: x += lag (gain * a - x), obs = x + noise (mm)."""

    period_s: float = 0.3
    obs_dim = 2
    act_dim = 2

    def init(self, params):
        return jnp.zeros(2)

    def position(self, params, state):
        return state

    def step(self, params, state, action, key):
        state = state + 0.5 * (params["gain"] * action - state)
        return state, state + 0.25 * jax.random.normal(key, (2,))


def test_collect_follows_the_convention_and_bounds_the_change():
    plant = LinearLagPlant()
    actions, positions = collect(plant, {"gain": jnp.array(25.0)}, jax.random.PRNGKey(0), 200, max_delta=0.05)
    assert actions.shape == (200, 2) and positions.shape == (201, 2)
    assert float(jnp.max(jnp.abs(actions))) <= 1.0
    assert float(jnp.max(jnp.abs(jnp.diff(actions, axis=0)))) <= 0.05 + 1e-6
    np.testing.assert_array_equal(positions[0], 0.0)  # at rest before any action
    # positions[t + 1] is measured after actions[t] is held: it follows the lag response.
    gain = 25.0
    pred = np.zeros(2)
    for t in range(5):
        pred = pred + 0.5 * (gain * np.asarray(actions[t]) - pred)
    assert np.linalg.norm(np.asarray(positions[5]) - pred) < 2.0


def test_collect_is_reproducible_from_the_key():
    plant = LinearLagPlant()
    p = {"gain": jnp.array(25.0)}
    a1, x1 = collect(plant, p, jax.random.PRNGKey(3), 50)
    a2, x2 = collect(plant, p, jax.random.PRNGKey(3), 50)
    np.testing.assert_array_equal(a1, a2)
    np.testing.assert_array_equal(x1, x2)


def test_collect_batch_vmaps_over_robots():
    plant = LinearLagPlant()
    params = {"gain": jnp.array([20.0, 30.0, 40.0])}
    actions, positions = collect_batch(plant, params, jax.random.PRNGKey(1), 40, shared_actions=True)
    assert actions.shape == (3, 40, 2) and positions.shape == (3, 41, 2)
    np.testing.assert_array_equal(actions[0], actions[2])
    # Same actions, larger gain: the robots spread further (noise is small against 10 mm gain steps).
    spread = [float(jnp.mean(jnp.abs(positions[i]))) for i in range(3)]
    assert spread[0] < spread[1] < spread[2]
    own, _ = collect_batch(plant, params, jax.random.PRNGKey(1), 40, shared_actions=False)
    assert not np.allclose(own[0], own[1])


def test_cli_collect_writes_a_valid_dataset(tmp_path, capsys, monkeypatch):
    """The CLI path end to end on the cheap stand-in plant (the real plant's rollout is tested with the plants)."""
    import jaxsoft.cli.collect as cli_collect

    real = cli_collect._plant_and_params

    def fake(robot, period_s):
        real(robot, period_s)  # keeps the real validation of the robot name and period
        return LinearLagPlant(period_s=period_s), {"gain": jnp.array(25.0)}

    monkeypatch.setattr(cli_collect, "_plant_and_params", fake)
    out = tmp_path / "a0.npz"
    rc = main(["collect", "--robot", "alpha0", "--samples", "30", "--out", str(out), "--seed", "4"])
    assert rc == 0
    summary = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert summary["n_samples"] == 30
    ds = load_dataset(out, expected_robot="alpha0", expected_period_s=0.3, expected_dims=(2, 2))
    assert ds.metadata["seed"] == 4 and ds.metadata["max_delta"] == 0.1
    assert np.all(np.abs(ds.positions) < 30.0)  # the stand-in's reach: gain 25 mm plus noise


@pytest.mark.parametrize(
    "argv, message",
    [
        (["--robot", "gamma9", "--samples", "10"], "unknown robot 'gamma9'"),
        (["--robot", "alpha0", "--samples", "0"], "--samples must be >= 1"),
        (["--robot", "alpha0", "--samples", "10", "--period", "-1"], "period_s"),
    ],
)
def test_cli_collect_user_errors(tmp_path, argv, message, capsys):
    rc = main(["collect", *argv, "--out", str(tmp_path / "x.npz")])
    assert rc == 2
    assert message in capsys.readouterr().err

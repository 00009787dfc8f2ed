"""Closed loop: the scan equals a step-by-step loop, an oracle tracks a known linear plant exactly,
batches (shared and per-run parameters, chunks with padding) equal single runs, no recompilation."""

import dataclasses
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import jaxsoft
from jaxsoft.loop._closed_loop import closed_loop, closed_loop_batch, closed_loop_body
from jaxsoft.controllers._kinematics import KinematicsController
from jaxsoft.loop._metrics import step_errors_pct, summarise
from jaxsoft.plants._trajectories import trajectory
from jaxsoft.plants import WORKSPACE_HALF_SIDE_MM as HALF_SIDE


class LinParams(NamedTuple):
    A: jax.Array  # (2, 2)
    B: jax.Array  # (2, 2)


@dataclasses.dataclass(frozen=True)
class LinearPlant:
    """x_{t+1} = A x_t + B a_t, observed without noise (the key is ignored)."""

    obs_dim = 2
    act_dim = 2

    def init(self, params):
        return jnp.zeros(2, jnp.float32)

    def step(self, params, state, action, key):
        x = params.A @ state + params.B @ action
        return x, x

    def position(self, params, state):
        return state


class OracleParams(NamedTuple):
    A: jax.Array
    B: jax.Array
    gain: jax.Array  # scalar: 1 tracks exactly


@dataclasses.dataclass(frozen=True)
class OracleController:
    """Knows the linear plant: a_t = gain * B^-1 (target - A p_t) (solved, not inverted), unclipped."""

    obs_dim = 2
    act_dim = 2

    def init(self, params, first_observation):
        return jnp.zeros((), jnp.int32)

    def step(self, params, state, observation, target):
        a = params.gain * jnp.linalg.solve(params.B, target - params.A @ observation)
        return state + 1, a

    def observe_action(self, state, applied_action):
        return state


def _linear():
    A = jnp.array([[0.6, 0.1], [-0.05, 0.7]], jnp.float32)
    B = jnp.array([[12.0, 3.0], [-2.0, 9.0]], jnp.float32)
    return LinParams(A, B), OracleParams(A, B, jnp.float32(1.0))


def test_oracle_tracks_known_linear_plant_exactly():
    plant_p, ctrl_p = _linear()
    targets = jnp.asarray(trajectory("A", 50) / 30.0)  # |a| stays small; the oracle is unclipped anyway
    res = jax.jit(closed_loop, static_argnums=(0, 1))(LinearPlant(), OracleController(), plant_p, ctrl_p, targets,
                                                      jax.random.PRNGKey(0))
    np.testing.assert_allclose(res.positions, targets, atol=1e-5)
    assert summarise(step_errors_pct(res.positions, targets))["mean"] < 1e-4
    # a wrong gain does not track: the test can fail
    bad = ctrl_p._replace(gain=jnp.float32(0.5))
    res_bad = closed_loop(LinearPlant(), OracleController(), plant_p, bad, targets, jax.random.PRNGKey(0))
    assert np.abs(np.asarray(res_bad.positions) - np.asarray(targets)).max() > 0.1


@pytest.mark.slow
def test_scan_equals_python_loop_over_same_compiled_steps():
    plant = jaxsoft.FourChamberRobot(period_s=0.3)
    robot = jaxsoft.named_robot("beta2")
    ctrl = KinematicsController()
    kp = ctrl.default_params(HALF_SIDE)
    targets = jnp.asarray(trajectory("B", 12))
    key = jax.random.PRNGKey(3)
    res = jax.jit(closed_loop, static_argnums=(0, 1))(plant, ctrl, robot, kp, targets, key)

    init_p = jax.jit(plant.init)
    pos = jax.jit(plant.position)
    c_init = jax.jit(ctrl.init)
    body = jax.jit(closed_loop_body(plant, ctrl, robot, kp))
    ps = init_p(robot)
    p0 = pos(robot, ps)
    carry = (ps, c_init(kp, p0), p0)
    obs, acts = [], []
    for t, k in zip(targets, jax.random.split(key, targets.shape[0])):
        carry, (o, _, a) = body(carry, (t, k))
        obs.append(np.asarray(o))
        acts.append(np.asarray(a))
    np.testing.assert_allclose(res.p0, p0, atol=1e-6)
    np.testing.assert_allclose(res.actions, np.stack(acts), atol=1e-5)
    np.testing.assert_allclose(res.positions, np.stack(obs), atol=1e-4)
    assert np.abs(np.diff(np.stack(obs), axis=0)).max() > 0.1  # the robot really moved


def test_batch_shared_and_per_run_params_chunks_equal_single_runs():
    plant_p, ctrl_p = _linear()
    n = 5
    gains = jnp.asarray([1.0, 0.9, 0.8, 0.7, 0.6], jnp.float32)
    ctrl_batch = ctrl_p._replace(gain=gains)
    axes = OracleParams(A=None, B=None, gain=0)
    targets = np.stack([trajectory("A", 20) / 30.0 * (1 + 0.1 * i) for i in range(n)])
    keys = jax.random.split(jax.random.PRNGKey(1), n)
    full = closed_loop_batch(LinearPlant(), OracleController(), plant_p, ctrl_batch, targets, keys,
                             robot_axes=None, ctrl_axes=axes, chunk=5)
    chunked = closed_loop_batch(LinearPlant(), OracleController(), plant_p, ctrl_batch, targets, keys,
                                robot_axes=None, ctrl_axes=axes, chunk=2)
    assert chunked.positions.shape == (n, 20, 2)
    np.testing.assert_allclose(chunked.positions, full.positions, atol=1e-6)
    for i in range(n):
        single = closed_loop(LinearPlant(), OracleController(), plant_p, ctrl_p._replace(gain=gains[i]),
                             jnp.asarray(targets[i]), keys[i])
        np.testing.assert_allclose(full.positions[i], single.positions, atol=1e-5)
    err = step_errors_pct(full.positions, targets).mean(axis=1)
    assert err[0] < 1e-3 and np.all(np.diff(err) > 0)  # lower gain, larger error


@pytest.mark.slow
def test_batch_over_robots_and_keys_no_recompilation():
    traces = []

    @dataclasses.dataclass(frozen=True)
    class CountingKinematics(KinematicsController):
        def step(self, params, state, observation, target):
            traces.append(1)
            return super().step(params, state, observation, target)

    plant = jaxsoft.FourChamberRobot(period_s=0.4)
    ctrl = CountingKinematics()
    kp = ctrl.default_params(HALF_SIDE)
    robots = jaxsoft.named_robots(["alpha0", "beta1", "beta3"])
    targets = np.broadcast_to(trajectory("A", 6), (3, 6, 2))
    keys = jax.random.split(jax.random.PRNGKey(0), 3)
    r1 = closed_loop_batch(plant, ctrl, robots, kp, targets, keys, ctrl_axes=None, chunk=2)
    n_traces = len(traces)
    r2 = closed_loop_batch(plant, ctrl, robots, kp, targets * 0.5, jax.random.split(jax.random.PRNGKey(9), 3),
                           ctrl_axes=None, chunk=2)
    assert len(traces) == n_traces  # new values, same shapes: no new trace
    assert r1.positions.shape == (3, 6, 2) and np.all(np.isfinite(r1.positions))
    assert not np.allclose(r1.positions, r2.positions)
    assert not np.allclose(r1.positions[0], r1.positions[1])  # different robots differ


def test_batch_pad_shares_one_trace_across_sizes_and_equals_unpadded():
    traces = []

    @dataclasses.dataclass(frozen=True)
    class CountingOracle(OracleController):
        def step(self, params, state, observation, target):
            traces.append(1)
            return super().step(params, state, observation, target)

    plant_p, ctrl_p = _linear()
    gains = jnp.asarray([1.0, 0.9, 0.8, 0.7, 0.6], jnp.float32)
    axes = OracleParams(A=None, B=None, gain=0)
    targets = np.stack([trajectory("A", 12) / 30.0 * (1 + 0.1 * i) for i in range(5)])
    keys = jax.random.split(jax.random.PRNGKey(2), 5)
    run = lambda n, pad: closed_loop_batch(LinearPlant(), CountingOracle(), plant_p, ctrl_p._replace(gain=gains[:n]),
                                           targets[:n], keys[:n], robot_axes=None, ctrl_axes=axes, chunk=4, pad=pad)
    padded = {n: run(n, True) for n in (5, 2, 1)}  # 2 calls of 4, then one call of 4 for 2 runs and for 1 run
    n_traces = len(traces)
    for n in (3, 4):
        padded[n] = run(n, True)
    assert len(traces) == n_traces  # every size reuses the one compiled shape of 4 runs
    for n, res in padded.items():
        assert res.positions.shape == (n, 12, 2)
        np.testing.assert_allclose(res.positions, run(n, False).positions, rtol=1e-6, atol=1e-6)
    assert len(traces) > n_traces  # without padding, a call of fewer than 4 runs compiles for its own size


def test_batch_rejects_mismatched_sizes():
    plant_p, ctrl_p = _linear()
    with pytest.raises(ValueError, match="keys"):
        closed_loop_batch(LinearPlant(), OracleController(), plant_p, ctrl_p, np.zeros((3, 4, 2)),
                          jax.random.split(jax.random.PRNGKey(0), 2), robot_axes=None, ctrl_axes=None)

import hypothesis.extra.numpy as hnp
import jax
import jax.numpy as jnp
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from jaxsoft._errors import ConfigError, ParameterError
from jaxsoft.controllers._kinematics import (
    KinematicsController,
    KinematicsState,
    action_damped,
    fit_k_iterative,
    fit_k_ridge,
)

from _synthetic import M_MM, circle_targets, closed_loop, jitted
from jaxsoft.plants import WORKSPACE_HALF_SIDE_MM as HALF_SIDE

K_TRUE = np.array([[0.8, 0.2], [-0.1, 0.9]], np.float32)


def _full_rank_history(n=5, seed=0):
    rng = np.random.default_rng(seed)
    A = rng.uniform(-1, 1, size=(n, 2)).astype(np.float32)
    return A @ K_TRUE.T, A


def test_ridge_fit_recovers_known_map():
    P, A = _full_rank_history()
    K = fit_k_ridge(jnp.eye(2), P, A, jnp.ones(5), 1e-6)
    np.testing.assert_allclose(K, K_TRUE, atol=1e-4)


def test_iterative_fit_converges_to_known_map_with_many_steps():
    P, A = _full_rank_history()
    K = fit_k_iterative(jnp.eye(2), P, A, jnp.ones(5), 0.02, 400)
    np.testing.assert_allclose(K, K_TRUE, atol=2e-2)


def test_iterative_fit_moves_each_entry_at_most_lr_per_step():
    P, A = _full_rank_history()
    K = fit_k_iterative(jnp.eye(2), 10 * P, A, jnp.ones(5), 0.02, 5)
    assert float(jnp.max(jnp.abs(K - jnp.eye(2)))) <= 5 * 0.02 * 1.01


def test_masked_rows_do_not_enter_the_fit():
    P, A = _full_rank_history(n=5)
    P = P.copy()
    P[0] = 1e3  # garbage in a masked row
    mask = jnp.array([0.0, 1, 1, 1, 1])
    K = fit_k_ridge(jnp.eye(2), P, A, mask, 1e-6)
    np.testing.assert_allclose(K, K_TRUE, atol=1e-3)


def test_damped_action_inverts_a_regular_map_and_keeps_previous_for_zero_map():
    target = jnp.array([0.3, -0.2])
    a = action_damped(jnp.asarray(K_TRUE), target, jnp.zeros(2), 1e-8)
    np.testing.assert_allclose(K_TRUE @ np.asarray(a), target, atol=1e-5)
    a_prev = jnp.array([0.4, -0.7])
    np.testing.assert_allclose(action_damped(jnp.zeros((2, 2)), target, a_prev, 1e-3), a_prev, atol=1e-6)


@pytest.mark.parametrize("solver", ["iterative", "ridge"])
def test_closed_loop_tracks_a_circle_on_a_linear_lag_plant(solver):
    ctrl = KinematicsController(solver=solver)
    params = ctrl.default_params(HALF_SIDE)
    targets = jnp.tile(circle_targets(60), (3, 1))
    xs, actions = jax.jit(lambda p, tg: closed_loop(ctrl, p, tg))(params, targets)
    err = jnp.linalg.norm(xs - targets, axis=1)
    assert bool(jnp.all(jnp.isfinite(xs)))
    assert float(jnp.max(jnp.abs(actions))) <= 1.0
    # The last lap is tracked far better than the start (K has adapted), within a few mm.
    assert float(err[-60:].mean()) < 0.5 * float(err[:20].mean())
    assert float(err[-60:].mean()) < 4.0


def _k_error_after(pos_scale, n_ticks=40):
    ctrl = KinematicsController(solver="iterative")
    params = ctrl.default_params(pos_scale=pos_scale)
    rng = np.random.default_rng(1)
    init, step = jitted(ctrl)
    state = init(params, jnp.zeros(2))
    x = np.zeros(2)
    for _ in range(n_ticks):
        state, a = step(params, state, jnp.asarray(x, jnp.float32), jnp.asarray(rng.uniform(-20, 20, 2), jnp.float32))
        # A static plant so the pairs are exactly p = M a; random actions excite K.
        a_applied = rng.uniform(-1, 1, 2).astype(np.float32)
        state = ctrl.observe_action(state, jnp.asarray(a_applied))
        x = M_MM @ a_applied
    K_true_units = M_MM / pos_scale  # the map in the controller's units
    return float(np.linalg.norm(np.asarray(state.K) - K_true_units) / np.linalg.norm(K_true_units))


def test_normalised_units_fit_faster_than_mm():
    """The documented units choice: scaled by the working space half-side, 40 ticks of the paper's
    5 Adam steps fit K to within 20 %; in raw mm the same budget leaves it far from the truth."""
    err_normalised = _k_error_after(30.47)
    err_mm = _k_error_after(1.0)
    assert err_normalised < 0.2
    assert err_mm > 0.5


def test_bad_solver_and_parameters_are_clear_errors():
    with pytest.raises(ConfigError, match="solver"):
        KinematicsController(solver="newton")
    with pytest.raises(ParameterError, match="pos_scale"):
        KinematicsController().default_params(pos_scale=0.0)
    with pytest.raises(ParameterError, match="ridge"):
        KinematicsController(solver="ridge").default_params(HALF_SIDE, ridge=0.0)


def test_one_dof_arm_shapes():
    ctrl = KinematicsController(obs_dim=1, act_dim=1, solver="ridge")
    params = ctrl.default_params(pos_scale=1.2)
    init, step = jitted(ctrl)
    state, a = step(params, init(params, jnp.zeros(1)), jnp.zeros(1), jnp.array([0.6]))
    assert a.shape == (1,) and state.K.shape == (1, 1)


finite = st.floats(-1e4, 1e4, allow_nan=False, width=32)


@settings(max_examples=40, deadline=None)
@given(
    solver=st.sampled_from(["iterative", "ridge"]),
    K=hnp.arrays(np.float32, (2, 2), elements=st.one_of(st.just(0.0), finite)),
    positions=hnp.arrays(np.float32, (5, 2), elements=finite),
    const_action=hnp.arrays(np.float32, (2,), elements=st.floats(-1, 1, width=32)),
    target=hnp.arrays(np.float32, (2,), elements=finite),
    n_valid=st.integers(0, 5),
)
def test_degenerate_histories_never_give_nan(solver, K, positions, const_action, target, n_valid):
    """Constant actions (rank-1 or zero A), singular or zero K, huge positions: the action is finite, in [-1, 1]."""
    ctrl = KinematicsController(solver=solver)
    params = ctrl.default_params(HALF_SIDE)
    state = KinematicsState(
        K=jnp.asarray(K),
        pos_hist=jnp.asarray(positions) / params.pos_scale,
        act_hist=jnp.broadcast_to(jnp.asarray(const_action), (5, 2)),
        n_valid=jnp.asarray(n_valid, jnp.int32),
        prev_action=jnp.asarray(const_action),
        t=jnp.asarray(n_valid, jnp.int32),
    )
    state, a = jitted(ctrl)[1](params, state, jnp.asarray(positions[-1]), jnp.asarray(target))
    assert bool(jnp.all(jnp.isfinite(a))) and float(jnp.max(jnp.abs(a))) <= 1.0
    assert bool(jnp.all(jnp.isfinite(state.K)))


@pytest.mark.parametrize("glitch_mm", [1e5, 1e20])
def test_one_glitched_sample_does_not_wedge_the_ridge_solver(glitch_mm):
    """One tracker sample far outside the working space (the largest a TX reply carries, and beyond) is
    left out of the ridge fit: K stays near the plant's map and tracking recovers within a window."""
    ctrl = KinematicsController(solver="ridge")
    params = ctrl.default_params(HALF_SIDE)
    targets = jnp.asarray(circle_targets(120), jnp.float32)
    M = jnp.asarray(M_MM, jnp.float32)
    step = jax.jit(ctrl.step)

    def run(glitch_at):
        x = jnp.zeros(2, jnp.float32)
        state = ctrl.init(params, x)
        errors, k_norms = [], []
        for t in range(targets.shape[0]):
            obs = jnp.full(2, glitch_mm, jnp.float32) if t == glitch_at else x
            state, a = step(params, state, obs, targets[t])
            x = x + 0.6 * (M @ a - x)
            errors.append(float(jnp.linalg.norm(x - targets[t])))
            k_norms.append(float(jnp.linalg.norm(state.K)))
        return np.asarray(errors), np.asarray(k_norms)

    clean_err, clean_k = run(glitch_at=-1)
    err, k_norms = run(glitch_at=50)
    true_k = float(np.linalg.norm(M_MM / 30.47))  # the plant's map in normalised units
    assert np.all(np.isfinite(k_norms)) and k_norms.max() < 3 * max(true_k, clean_k.max())
    after = slice(50 + ctrl.history, None)
    assert err[after].mean() < 2 * clean_err[after].mean() + 0.05, (err[after].mean(), clean_err[after].mean())


def test_outlier_gate_is_validated():
    with pytest.raises(ConfigError, match="outlier_gate"):
        KinematicsController(solver="ridge", outlier_gate=0.5)

import functools
import json

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from _synthetic import SMALL_LSTM, circle_targets, closed_loop
from hypothesis import given, settings
from hypothesis import strategies as st

from jaxsoft._errors import ParameterError
from jaxsoft.controllers._adaptive import (
    AdaptiveHybridController,
    AdaptiveParams,
    adaptive_params,
    adaptive_weight,
)
from jaxsoft.controllers._hybrid import HybridController, hybrid_params
from jaxsoft.controllers._interface import Controller, HostController
from jaxsoft.controllers._kinematics import KinematicsController
from jaxsoft.controllers._lstm import LSTMController, init_lstm_params
from jaxsoft.plants import WORKSPACE_HALF_SIDE_MM as HALF_SIDE

T_SHORT = 40


@functools.lru_cache(maxsize=None)
def _parts():
    lc = LSTMController(SMALL_LSTM)
    lp = init_lstm_params(SMALL_LSTM, jax.random.PRNGKey(0))  # an untrained LSTM: a poor offline controller
    kc = KinematicsController()
    return lc, lp, kc, kc.default_params(HALF_SIDE)


def _adaptive(**hyper):
    lc, lp, kc, kp = _parts()
    return AdaptiveHybridController(lc, kc), adaptive_params(lp, kp, **hyper)


@functools.lru_cache(maxsize=None)
def _run_fn(ctrl):
    return jax.jit(lambda params, targets: closed_loop(ctrl, params, targets))


def _w_trace(ctrl, params, targets):
    """``w_t`` of a synthetic closed loop (scan over ticks)."""
    state = ctrl.init(params, jnp.zeros(2))

    def body(carry, target):
        state, x = carry
        state, a = ctrl.step(params, state, x, target)
        from _synthetic import plant_step

        return (state, plant_step(x, a)), state.w

    _, w = jax.lax.scan(body, (state, jnp.zeros(2)), targets)
    return w


def test_interface_conformance_jit_once_and_state_shapes():
    ctrl, params = _adaptive()
    assert isinstance(ctrl, Controller)
    hash(ctrl)
    host = HostController(ctrl, params)
    rng = np.random.default_rng(0)
    for _ in range(2):
        host.reset()
        for _ in range(5):
            a = host(rng.normal(size=2) * 5, rng.normal(size=2) * 5)
            assert a.shape == (2,) and np.all(np.abs(a) <= 1.0)
    assert host.trace_count == 1  # new values, same shapes: one compilation
    state = host.state
    state2 = ctrl.observe_action(state, jnp.array([0.3, -0.2]))
    assert jax.tree_util.tree_structure(state2) == jax.tree_util.tree_structure(state)
    np.testing.assert_allclose(np.asarray(state2.last_a), [0.3, -0.2], rtol=1e-6)
    np.testing.assert_allclose(np.asarray(state2.hybrid.online.prev_action), [0.3, -0.2], rtol=1e-6)


@pytest.mark.slow
def test_vmap_over_robots_and_hyper_parameters():
    ctrl, params = _adaptive()
    targets = circle_targets(T_SHORT)
    # over robots: two synthetic plants with different gains (vmapped closed loop, shared controller params)
    Ms = jnp.stack([jnp.eye(2) * 25.0, jnp.array([[20.0, 5.0], [-3.0, 30.0]])])
    xs, acts = jax.vmap(lambda M: closed_loop(ctrl, params, targets, M=M))(Ms)
    assert xs.shape == (2, T_SHORT, 2) and acts.shape == (2, T_SHORT, 2)
    single, _ = closed_loop(ctrl, params, targets, M=Ms[1])
    np.testing.assert_allclose(np.asarray(xs[1]), np.asarray(single), rtol=1e-4, atol=1e-4)
    # over hyper-parameters: a batch of forgetting factors, one closed loop each
    lams = jnp.array([0.5, 0.9, 1.0])
    axes = AdaptiveParams(None, None, None, 0, None, None, None)
    batched = params._replace(forgetting=lams)
    xs_h, _ = jax.vmap(lambda p: closed_loop(ctrl, p, targets), in_axes=(axes,))(batched)
    assert xs_h.shape == (3, T_SHORT, 2)
    one, _ = closed_loop(ctrl, params._replace(forgetting=lams[0]), targets)
    np.testing.assert_allclose(np.asarray(xs_h[0]), np.asarray(one), rtol=1e-4, atol=1e-4)
    assert not np.allclose(np.asarray(xs_h[0]), np.asarray(xs_h[2]))  # the hyper-parameter matters


def test_adaptation_off_equals_fixed_hybrid_exactly():
    lc, lp, kc, kp = _parts()
    targets = circle_targets(T_SHORT)
    for w0 in (0.1, 0.5):
        hx, ha = _run_fn(HybridController(lc, kc))(hybrid_params(lp, kp, w=w0), targets)
        ctrl, params = _adaptive(w0=w0, adapt=False)
        ax, aa = _run_fn(ctrl)(params, targets)
        np.testing.assert_array_equal(np.asarray(aa), np.asarray(ha))
        np.testing.assert_array_equal(np.asarray(ax), np.asarray(hx))
    # forgetting = 1 takes in no evidence either: the same actions up to rounding of w0
    ctrl, params = _adaptive(w0=0.1, forgetting=1.0)
    _, aa = _run_fn(ctrl)(params, targets)
    _, ha = _run_fn(HybridController(lc, kc))(hybrid_params(lp, kp, w=0.1), targets)
    np.testing.assert_allclose(np.asarray(aa), np.asarray(ha), atol=1e-5)


@pytest.mark.slow
def test_weight_moves_to_the_better_controller():
    """An untrained LSTM misses by far more than the kinematics controller on the synthetic plant: ``w_t``
    must rise from ``w0`` toward 1, and the adaptive hybrid must track better than the fixed ``w = 0.1``
    (and than the fixed ``w = w0``)."""
    lc, lp, kc, kp = _parts()
    targets = circle_targets(60)
    ctrl, params = _adaptive()
    w = np.asarray(_w_trace(ctrl, params, targets))
    assert w[0] == pytest.approx(float(params.w0), abs=1e-6)  # no evidence before the first action
    assert w[-20:].mean() > 0.8
    xa, _ = _run_fn(ctrl)(params, targets)
    xh, _ = _run_fn(HybridController(lc, kc))(hybrid_params(lp, kp, w=0.1), targets)
    err = lambda x: float(jnp.mean(jnp.linalg.norm(x - targets, axis=1)))
    assert err(xa) < 0.5 * err(xh)
    xw0, _ = _run_fn(HybridController(lc, kc))(hybrid_params(lp, kp, w=float(params.w0)), targets)
    assert err(xa) < err(xw0)


@settings(max_examples=200, deadline=None)
@given(
    st.floats(min_value=0, max_value=1e30, allow_nan=False) | st.sampled_from([0.0, np.inf, np.nan]),
    st.floats(min_value=0, max_value=1e30, allow_nan=False) | st.sampled_from([0.0, np.inf, np.nan]),
    st.floats(min_value=0, max_value=1),
    st.floats(min_value=0, max_value=16),
    st.floats(min_value=1e-12, max_value=1e3),
)
def test_weight_in_unit_interval_and_finite(var_k, var_l, w0, gamma, eps):
    w = float(adaptive_weight(jnp.float32(var_k), jnp.float32(var_l), jnp.float32(w0), jnp.float32(gamma),
                              jnp.float32(eps)))
    assert np.isfinite(w) and 0.0 <= w <= 1.0
    if var_k == var_l and np.isfinite(var_k):
        assert w == pytest.approx(w0, abs=1e-5)  # equal evidence: the prior


def test_degenerate_histories_give_finite_weights_and_actions():
    ctrl, params = _adaptive()
    step = jax.jit(ctrl.step)
    state = ctrl.init(params, jnp.zeros(2))
    # constant observations and targets (rank-deficient history), then NaN and huge observations
    obs_seq = [jnp.zeros(2)] * 5 + [jnp.array([jnp.nan, 0.0])] + [jnp.array([1e8, -1e8])] * 3
    for obs in obs_seq:
        state, a = step(params, state, obs, jnp.zeros(2))
        assert np.all(np.isfinite(np.asarray(a))) and np.all(np.abs(np.asarray(a)) <= 1.0)
        assert np.isfinite(float(state.w)) and 0.0 <= float(state.w) <= 1.0
        assert np.isfinite(float(state.var_k)) and np.isfinite(float(state.var_l))


def test_validating_constructor_names_the_field():
    _, lp, _, kp = _parts()
    for field, bad in (("w0", 1.5), ("forgetting", -0.1), ("gamma", -1.0), ("eps", 0.0), ("w0", np.nan)):
        with pytest.raises(ParameterError, match=field):
            adaptive_params(lp, kp, **{field: bad})


@pytest.mark.slow
def test_grad_through_the_adaptive_closed_loop_matches_finite_differences():
    lc, lp, kc, kp = _parts()
    ctrl = AdaptiveHybridController(lc, kc)
    targets = circle_targets(T_SHORT)

    def loss(gamma, lam):
        x, _ = closed_loop(ctrl, adaptive_params(lp, kp, gamma=gamma, forgetting=lam), targets)
        return jnp.mean(jnp.linalg.norm(x - targets, axis=1))

    g = jax.jit(jax.grad(loss, argnums=(0, 1)))(jnp.float32(2.0), jnp.float32(0.9))
    assert all(np.isfinite(float(v)) for v in g)
    h = 1e-2
    fd = (loss(jnp.float32(2.0 + h), jnp.float32(0.9)) - loss(jnp.float32(2.0 - h), jnp.float32(0.9))) / (2 * h)
    assert float(g[0]) == pytest.approx(float(fd), rel=0.15, abs=1e-3)


@pytest.mark.slow  # about 1 min (3 min on a loaded 2-core machine): reverse mode through the plant compiles
def test_grad_of_the_plant_rollout_wrt_w_matches_finite_differences():
    """jax.grad of the mean error of a real-plant rollout (four-chamber plant, LSTM, kinematics solver) w.r.t.
    a per-tick schedule of w, against central differences along the scalar-w direction and a random one.

    The ridge solver: its closed loop is smooth in w. The iterative Adam solver's gradient is exact too, but
    its loss is rough in w (docs/concepts/adaptive.md), so no finite-difference step agrees everywhere."""
    from jaxsoft.plants import named_robot, plant_entry
    from jaxsoft.studies.adapt._gradients import ScheduledHybridController, _robot_loss_fn

    lc, lp, _, _ = _parts()
    kc = KinematicsController(solver="ridge")
    # the memory plant: on the line plant (the default) these central differences and jax.grad disagree
    # (-1.40 against -0.69 at h = 5e-3); its plant gradients agree (tests/plants/test_line_model.py)
    entry = plant_entry("four_chamber_memory")
    plant = entry.make(0.3)
    kp = kc.default_params(pos_scale=entry.position_scale)
    T = 12
    targets = jnp.asarray(entry.target_array(["A"], T))
    keys = jax.random.split(jax.random.PRNGKey(0), 1)[None]  # (NT=1, NR=1, 2)
    robot = named_robot("beta1")

    class S:  # the minimal setup the loss helper reads
        pass

    s = S()
    s.plant, s.entry = plant, entry
    sched = ScheduledHybridController(lc, kc)
    loss = _robot_loss_fn(s, sched, lambda w: hybrid_params(lp, kp, w=w))
    vg = jax.jit(jax.value_and_grad(lambda w: loss(w, robot, targets, keys)))
    w = jnp.full((T,), 0.5, jnp.float32)
    _, g = vg(w)
    assert np.all(np.isfinite(np.asarray(g))) and float(jnp.abs(g).sum()) > 0
    h = 5e-3
    rand = jax.random.normal(jax.random.PRNGKey(1), (T,))
    for u in (jnp.ones((T,)) / np.sqrt(T), rand / jnp.linalg.norm(rand)):  # scalar-w direction, a random one
        fd = (vg(w + h * u)[0] - vg(w - h * u)[0]) / (2 * h)
        assert float(g @ u) == pytest.approx(float(fd), rel=0.03, abs=1e-3)


@pytest.mark.slow
def test_cli_quick_prints_one_json_object(capsys, tmp_path):
    from jaxsoft.cli import main

    rc = main(["adapt", "--quick", "--random-init", "1-3-8", "--variants", "2", "--targets", "20",
               "--parts", "eval", "--json", "--no-progress", "--out", str(tmp_path)])
    assert rc == 0
    out = capsys.readouterr().out
    result = json.loads(out)  # exactly one JSON object
    for key in ("adaptive", "best_fixed", "oracle", "w0.1", "lstm", "per_robot", "goals", "w_trace"):
        assert key in result
    assert set(result["per_robot"]) == {"alpha0", "beta3"}
    assert result["oracle"]["mean"] <= result["best_fixed"]["mean"] + 1e-9  # hindsight can only help
    assert result["best_fixed"]["mean"] <= result["w0.1"]["mean"] + 1e-9
    assert len(result["w_trace"]["w"]) == 20 and all(0.0 <= w <= 1.0 for w in result["w_trace"]["w"])
    assert (tmp_path / "adapt.json").exists() and (tmp_path / "adapt_w.png").stat().st_size > 1000
    from jaxsoft.studies.adapt import beyond_markdown, beyond_summary

    summary = beyond_summary(result)
    assert summary["oracle"]["mean"] == result["oracle"]["mean"] and set(summary["per_robot"]) == {"alpha0", "beta3"}
    text = "\n".join(beyond_markdown(result))
    assert f"{result['adaptive']['mean']:.2f}" in text and "| beta3 |" in text


@pytest.mark.parametrize("argv", [["--variants", "0"], ["--parts", "eval,nope"], ["--weights", "0.5,1"],
                                  ["--robots", "gamma9"]])
def test_cli_bad_flags_exit_2(argv, capsys):
    from jaxsoft.cli import main

    rc = main(["adapt", "--quick", "--random-init", "1-3-8", "--json", "--no-progress", *argv])
    assert rc == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "error" in err[0]


def test_goals_text_says_met_or_not_met_from_the_figures():
    from jaxsoft.studies.adapt._study import goals_text

    good = {"goals": {"adaptive_le_oracle": True, "adaptive_over_oracle": 0.95, "adaptive_lt_w0.1_every_named": True,
                      "alpha0_ratio_to_best_fixed": 0.97, "alpha0_within_5pct_of_best_fixed": True}}
    bad = {"goals": {"adaptive_le_oracle": False, "adaptive_over_oracle": 1.2, "adaptive_lt_w0.1_every_named": False,
                     "alpha0_ratio_to_best_fixed": 1.1, "alpha0_within_5pct_of_best_fixed": False}}
    assert goals_text(good) == ("Adaptive / oracle = 0.950 (goal <= 1: met); below w = 0.1 on every named robot: yes; "
                                "alpha0 adaptive / best fixed = 0.970 (goal <= 1.05: met).")
    assert "(goal <= 1: not met)" in goals_text(bad) and "named robot: no" in goals_text(bad)
    assert "(goal <= 1.05: not met)" in goals_text(bad)

"""The PRB plants: shapes, compilation, gradients, convergence, physics, determinism, bad input."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import jaxsoft
from jaxsoft import FourChamberRobot, SoftArm


def _quiet(params):
    """The same robot without noise (for deterministic physics checks)."""
    fields = {f: jnp.zeros_like(getattr(params, f)) for f in ("actuation_noise_bar", "sensor_noise_mm")
              if hasattr(params, f)}
    fields.update({f: jnp.zeros_like(getattr(params, f)) for f in ("actuation_noise", "sensor_noise_rad")
                   if hasattr(params, f)})
    return params._replace(**fields)


@pytest.mark.slow
def test_step_shapes_under_vmap():
    plant = FourChamberRobot()
    pop = jaxsoft.named_robots(jaxsoft.ROBOT_NAMES)
    states = jax.vmap(plant.init)(pop)
    keys = jax.random.split(jax.random.PRNGKey(0), 7)
    actions = jnp.tile(jnp.array([0.5, -0.3]), (7, 1))
    new_states, obs = jax.jit(jax.vmap(plant.step))(pop, states, actions, keys)
    assert obs.shape == (7, 2)
    assert new_states.q.shape == (7, plant.dof)
    assert new_states.pressure.shape == (7, 4)
    assert np.all(np.isfinite(np.asarray(obs)))
    # the robots differ, so their responses differ
    assert np.ptp(np.asarray(obs)[:, 0]) > 0.1


@pytest.mark.slow
def test_population_compiles_once():
    plant = FourChamberRobot()
    traces = []

    def rollout_pop(params, actions, keys):
        traces.append(1)
        return jax.vmap(lambda p, k: jaxsoft.rollout(plant, p, actions, k))(params, keys)

    fn = jax.jit(rollout_pop)
    actions = jaxsoft.random_smooth_actions(jax.random.PRNGKey(1), 20)
    keys = jax.random.split(jax.random.PRNGKey(2), 16)
    a = fn(jaxsoft.sample_variants(jax.random.PRNGKey(3), 16), actions, keys)
    b = fn(jaxsoft.sample_variants(jax.random.PRNGKey(4), 16), actions * 0.5, keys)
    assert a.shape == b.shape == (16, 20, 2)
    assert len(traces) == 1
    assert not np.allclose(a, b)


@pytest.mark.slow
def test_gradients_match_finite_differences():
    plant = FourChamberRobot()
    params = _quiet(jaxsoft.named_robot("alpha0"))
    key = jax.random.PRNGKey(0)
    actions = jnp.array([[0.6, -0.2], [0.7, 0.1], [0.4, 0.5]])

    @jax.jit
    def tip_x(stiffness, act):
        p = params._replace(bend_stiffness=stiffness)
        return jaxsoft.rollout(plant, p, act, key)[-1, 0]

    k0 = params.bend_stiffness
    g_k, g_a = jax.jit(jax.grad(tip_x, argnums=(0, 1)))(k0, actions)
    assert np.all(np.isfinite(np.asarray(g_a))) and np.isfinite(float(g_k))
    h = 1e-2 * k0
    fd_k = (tip_x(k0 + h, actions) - tip_x(k0 - h, actions)) / (2 * h)
    np.testing.assert_allclose(float(g_k), float(fd_k), rtol=2e-2)
    e = jnp.zeros_like(actions).at[1, 0].set(1e-2)
    fd_a = (tip_x(k0, actions + e) - tip_x(k0, actions - e)) / 2e-2
    np.testing.assert_allclose(float(g_a[1, 0]), float(fd_a), rtol=2e-2)
    assert float(g_k) < 0  # a stiffer robot bends less
    assert float(g_a[-1, 0]) > 0  # more +x actuation in the last period moves the tip toward +x


@pytest.mark.slow
def test_arm_gradient_wrt_material_is_finite_and_signed():
    arm = SoftArm(n_links=1)

    @jax.jit
    def tip(e_pa):
        p = _quiet(jaxsoft.arm_params(e_pa, 0.5))
        return jaxsoft.rollout(arm, p, jnp.full((3, 1), 0.4), jax.random.PRNGKey(0))[-1, 0]

    g = jax.jit(jax.grad(tip))(10e3)
    h = 50.0
    fd = (tip(10e3 + h) - tip(10e3 - h)) / (2 * h)
    assert np.isfinite(float(g)) and float(g) < 0
    np.testing.assert_allclose(float(g), float(fd), rtol=3e-2)


@pytest.mark.slow
def test_chain_converges_as_links_grow():
    params = _quiet(jaxsoft.arm_params(10e3, 0.5))
    actions = jnp.full((2, 1), 0.5)
    key = jax.random.PRNGKey(0)
    tips = {}
    for n, sub in ((1, 20), (2, 20), (4, 20), (8, 80)):
        arm = SoftArm(n_links=n, n_substeps=sub, joints="base")
        tips[n] = float(jax.jit(lambda p: jaxsoft.rollout(arm, p, actions, key))(params)[-1, 0])
    d1, d2, d3 = abs(tips[2] - tips[1]), abs(tips[4] - tips[2]), abs(tips[8] - tips[4])
    assert d2 < d1 and d3 < d2, tips
    # each doubling of N roughly halves the change (first-order convergence of a base-jointed chain)
    assert d3 < 0.3 * d1, tips


@pytest.mark.slow
def test_linear_steady_state_matches_k_q_equals_tau():
    # arm: uniform moment tau, stiffness k -> tip angle tau / k for any number of links
    for n in (1, 3):
        arm = SoftArm(n_links=n, n_substeps=60)
        p = _quiet(jaxsoft.arm_params(12.5e3, 0.375))
        obs = jax.jit(lambda pp: jaxsoft.rollout(arm, pp, jnp.full((40, 1), 0.3), jax.random.PRNGKey(0)))(p)
        expected = 0.3 * float(p.max_torque / p.bend_stiffness)
        np.testing.assert_allclose(float(obs[-1, 0]), expected, rtol=1e-3)
    # four-chamber robot with linear, symmetric stiffness: bend = gain * pressure / k (the memory-free
    # plant; the memory model's counterpart is in test_memory.py)
    plant = FourChamberRobot(model="quasi_static")
    p = _quiet(jaxsoft.named_robot("alpha0"))._replace(stiffening=jnp.asarray(0.0), asymmetry=jnp.zeros(2))
    state = plant.init(p)

    @jax.jit
    def settle(pp, s):
        return jax.lax.fori_loop(0, 40, lambda i, s: plant.step(pp, s, jnp.array([0.8, 0.0]), jax.random.PRNGKey(i))[0], s)

    state = settle(p, state)
    expected = float(p.chamber_gain[2]) * 0.8 * jaxsoft.MAX_PRESSURE_BAR / float(p.bend_stiffness)
    np.testing.assert_allclose(float(state.q[0]), expected, rtol=1e-3)
    assert abs(float(state.q[1])) < 1e-6


@pytest.mark.slow
def test_integrator_order_by_refinement():
    p = _quiet(jaxsoft.arm_params(10e3, 0.5))
    actions = jnp.full((1, 1), 0.7)

    def tip(n_sub):
        arm = SoftArm(n_links=1, n_substeps=n_sub)
        return float(jax.jit(lambda pp: jaxsoft.rollout(arm, pp, actions, jax.random.PRNGKey(0)))(p)[-1, 0])

    ref = tip(256)
    e1, e2 = abs(tip(2) - ref), abs(tip(4) - ref)
    assert e2 < e1 / 8  # Tsit5 is 5th order; at these steps at least 3rd order is observed


@pytest.mark.slow
def test_robot_is_deterministic():
    a = jaxsoft.sample_variants(jax.random.PRNGKey(7), 5)
    b = jaxsoft.sample_variants(jax.random.PRNGKey(7), 5)
    for x, y in zip(a, b):
        np.testing.assert_array_equal(np.asarray(x), np.asarray(y))
    plant = FourChamberRobot()
    acts = jaxsoft.random_smooth_actions(jax.random.PRNGKey(1), 30)
    np.testing.assert_array_equal(acts, jaxsoft.random_smooth_actions(jax.random.PRNGKey(1), 30))
    run = jax.jit(lambda p, k: jaxsoft.rollout(plant, p, acts, k))
    r1 = run(jaxsoft.named_robot("beta2"), jax.random.PRNGKey(3))
    r2 = run(jaxsoft.named_robot("beta2"), jax.random.PRNGKey(3))
    np.testing.assert_array_equal(np.asarray(r1), np.asarray(r2))


def test_random_smooth_actions_respect_bounds_and_delta():
    acts = np.asarray(jaxsoft.random_smooth_actions(jax.random.PRNGKey(0), 5000, 2, max_delta=0.1))
    assert acts.min() >= -1.0 and acts.max() <= 1.0
    assert np.abs(np.diff(acts, axis=0)).max() <= 0.1 + 1e-6
    assert acts.min() < -0.9 and acts.max() > 0.9  # the walk explores the whole range


def test_alpha_configurations_are_rotations_of_one_robot():
    a0, a1 = jaxsoft.named_robot("alpha0"), jaxsoft.named_robot("alpha1")
    np.testing.assert_allclose(np.asarray(a1.chamber_gain), np.roll(np.asarray(a0.chamber_gain), 1))
    np.testing.assert_allclose(np.asarray(a1.asymmetry), [-float(a0.asymmetry[1]), float(a0.asymmetry[0])], atol=1e-7)
    a4 = jaxsoft.rotate_on_base(a0, 4)
    np.testing.assert_allclose(np.asarray(a4.asymmetry), np.asarray(a0.asymmetry), atol=1e-7)


def test_arm_grid_is_the_papers_25_arms():
    params, e, nu = jaxsoft.arm_grid()
    assert params.bend_stiffness.shape == (25,)
    assert sorted(set(e)) == [5e3, 7.5e3, 10e3, 12.5e3, 15e3]
    assert sorted(set(nu)) == [0.25, 0.375, 0.5, 0.625, 0.75]
    k = np.asarray(params.bend_stiffness).reshape(5, 5)
    assert np.all(np.diff(k, axis=0) > 0)  # stiffer with E
    assert np.all(np.diff(k, axis=1) < 0)  # slightly softer with nu (lower G, more shear flexibility)
    assert np.ptp(k, axis=1).max() / k.mean() < 0.05  # nu matters only a little


@pytest.mark.parametrize(
    "call, field",
    [
        (lambda: jaxsoft.named_robot("gamma9"), "gamma9"),
        (lambda: jaxsoft.arm_params(0.0, 0.5), "youngs_modulus_pa"),
        (lambda: jaxsoft.arm_params(-5e3, 0.5), "youngs_modulus_pa"),
        (lambda: jaxsoft.arm_params(10e3, 1.2), "poisson_ratio"),
        (lambda: jaxsoft.arm_params(float("nan"), 0.5), "youngs_modulus_pa"),
        (lambda: FourChamberRobot(period_s=-0.3), "period_s"),
        (lambda: SoftArm(period_s=0.0), "period_s"),
        (lambda: FourChamberRobot(n_links=0), "n_links"),
        (lambda: jaxsoft.sample_variants(jax.random.PRNGKey(0), 0), "variants"),
        (lambda: FourChamberRobot().init(jaxsoft.named_robot("alpha0")._replace(bend_stiffness=jnp.asarray(-1.0))),
         "bend_stiffness"),
        (lambda: FourChamberRobot().init(jaxsoft.named_robot("alpha0")._replace(delay_s=jnp.asarray(jnp.nan))),
         "delay_s"),
    ],
)
def test_bad_input_raises_specific_error(call, field):
    with pytest.raises(jaxsoft.JaxsoftError, match=field):
        call()


def test_poisson_ratio_above_half_is_accepted():
    p = jaxsoft.arm_params(10e3, 0.75)
    assert np.isfinite(float(p.bend_stiffness))


@pytest.mark.slow
def test_softest_arm_survives_full_actuation_reversal():
    arm = SoftArm()
    p = jaxsoft.arm_params(5e3, 0.75)
    actions = jnp.concatenate([jnp.ones((10, 1)), -jnp.ones((10, 1))])
    obs = np.asarray(jax.jit(lambda pp: jaxsoft.rollout(arm, pp, actions, jax.random.PRNGKey(0)))(p))
    assert np.all(np.isfinite(obs))
    assert obs[9, 0] > 6.0 and obs[19, 0] < -6.0  # curls past a full turn each way (tau / k is about 7.8 rad)


def _first_mode(n_links, joints):
    from jaxsoft.studies._elastica_check import prb_first_mode

    return prb_first_mode(jaxsoft.arm_params(10e3, 0.5), n_links, joints=joints)


@pytest.mark.slow
def test_midpoint_joints_converge_at_second_order_base_joints_at_first():
    """The first bending mode of the N-link chain against its continuum limit, the Euler-Bernoulli cantilever
    with the chain's stiffness ``k = E I / L / (1 + phi)`` (``omega_EB / sqrt(1 + phi)``): joints at the
    segments' midpoints (the midpoint rule) cut the error about 4x from 2 to 4 links, joints at their bases
    (the left-endpoint rule) about 2x (measured 4.5x and 1.7x)."""
    from jaxsoft.studies._elastica_check import cantilever_first_mode

    p = jaxsoft.arm_params(10e3, 0.5)
    phi = 10e3 * np.pi * 0.01**4 / 4 / 0.2 / float(p.bend_stiffness) - 1.0
    limit = cantilever_first_mode(p) / np.sqrt(1.0 + phi)
    err = {(j, n): abs(_first_mode(n, j) - limit) for j in ("base", "midpoint") for n in (2, 4)}
    assert err["midpoint", 2] / err["midpoint", 4] > 3.0, err
    assert err["base", 2] / err["base", 4] < 2.5, err
    assert err["midpoint", 4] < 0.2 * err["base", 4], err  # 0.018 against 0.277 rad/s


@pytest.mark.slow
def test_midpoint_links_keep_the_static_bend_and_the_moving_mass():
    from jaxsoft.plants._chain import midpoint_links

    lengths, masses, _ = midpoint_links(jnp.asarray(0.2), jnp.asarray(0.0628), jnp.asarray(0.01), 4)
    np.testing.assert_allclose(np.asarray(lengths), [0.05, 0.05, 0.05, 0.025], rtol=1e-6)
    np.testing.assert_allclose(float(masses.sum()), 0.0628 * 0.175 / 0.2, rtol=1e-6)  # the clamped stub is fixed
    arm = SoftArm(joints="midpoint", n_substeps=60)
    p = _quiet(jaxsoft.arm_params(10e3, 0.5))
    tips = jax.jit(lambda pp: jaxsoft.rollout(arm, pp, jnp.full((12, 1), 0.4), jax.random.PRNGKey(0)))(p)
    assert abs(float(tips[-1, 0]) / float(0.4 * p.max_torque / p.bend_stiffness) - 1.0) < 1e-3  # tau / k, either layout
    with pytest.raises(jaxsoft.ParameterError, match="joints must be one of"):
        SoftArm(joints="tip")

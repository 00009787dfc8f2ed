"""SoftArm (the PRB chain) against a PyElastica Cosserat rod of the same arm (jaxsoft.studies._elastica_check).

Runs only where PyElastica is installed (``pip install ".[elastica]"``). Short on purpose: a 20-element
rod, a few simulated seconds; the first run also pays numba's compilation of PyElastica (about 20-40 s).
The tolerances come from the figures measured in ``docs/measurements/rods.md``.
"""

import math
import sys

import jax
import jax.numpy as jnp
import numpy as np
import pytest

pytest.importorskip("elastica")

import jaxsoft
from jaxsoft.controllers._interface import HostController
from jaxsoft.studies._elastica_check import ElasticaArm, _diff_stats, import_elastica, prb_response
from jaxsoft.controllers._kinematics import KinematicsController

N_ELEMENTS = 20
ACTION = 0.4


def _quiet(params):
    return params._replace(actuation_noise=jnp.asarray(0.0), sensor_noise_rad=jnp.asarray(0.0))


@pytest.mark.slow
@pytest.mark.parametrize("youngs_modulus", [10e3, 15e3])
def test_static_bend_matches_tau_over_k(youngs_modulus):
    p = jaxsoft.arm_params(youngs_modulus, 0.5)
    rod = ElasticaArm(p, n_elements=N_ELEMENTS)
    tau = ACTION * rod.max_torque
    tips = rod.advance(tau, 10.0, sample_every_s=1.0)
    tip = float(tips[-1])
    assert abs(tips[-1] - tips[-2]) < 1e-4  # settled (measured drift over the last second: 6e-6 rad)

    tau_over_k = float(tau / p.bend_stiffness)
    inertia = math.pi * rod.radius_m**4 / 4.0
    phi = youngs_modulus * inertia / rod.length_m / float(p.bend_stiffness) - 1.0
    # The two known terms between the rod and tau / k: the clamped element does not bend (1 - 1/n) and
    # k carries the Timoshenko shear factor 1 / (1 + phi) that a pure moment does not load.
    explained = tau_over_k * (1.0 - 1.0 / N_ELEMENTS) / (1.0 + phi)
    assert abs(tip / explained - 1.0) < 1e-4  # measured 3e-7
    assert abs(tip / rod.discrete_static_bend(tau) - 1.0) < 1e-4
    # So the shortfall against tau / k is the discretisation's, known in closed form (not a measured bound):
    # -7.3 % at 20 elements, -5.7 % at 30, -3.4 % at 100.
    predicted = (1.0 - 1.0 / N_ELEMENTS) / (1.0 + phi) - 1.0
    assert abs((tip / tau_over_k - 1.0) - predicted) < 1e-4


@pytest.fixture(scope="module")
def rod_step_response():
    p = jaxsoft.arm_params(10e3, 0.5)
    rod = ElasticaArm(p, n_elements=N_ELEMENTS)
    return p, rod.advance(ACTION * rod.max_torque, 4.0, sample_every_s=0.1)


@pytest.mark.slow
def test_prb_step_response_within_its_discretisation_error_of_elastica(rod_step_response):
    """The tolerance is derived, not measured: the N-link chain with joints at its segments' midpoints
    converges at second order in 1/N (test_plants' convergence test), so Richardson's estimate of its error
    is (4 / 3) |theta_N - theta_2N|; the rod's own discretisation error is at most its clamped element's
    share, theta_final / n_elements (the static test above), and the chain's shear factor phi
    (``k = E I / L / (1 + phi)``, which a pure moment does not load) adds phi theta_final. Their sum bounds
    the chain-rod difference, pointwise (max) and in RMS."""
    p, tips = rod_step_response
    assert tips.shape == (40,)
    prb = {n: prb_response(p, ACTION, 4.0, 0.1, n) for n in (2, 4, 8)}
    phi = 10e3 * math.pi * 0.01**4 / 4 / 0.2 / float(p.bend_stiffness) - 1.0
    rod_err = abs(float(tips[-1])) * (1.0 / N_ELEMENTS + phi)
    for n in (2, 4):
        d = _diff_stats(prb[n], tips)
        richardson = 4.0 / 3.0 * (prb[n] - prb[2 * n])
        assert d["max_rad"] <= np.max(np.abs(richardson)) + rod_err, (n, d)
        assert d["rms_rad"] <= np.sqrt(np.mean(richardson**2)) + rod_err, (n, d)
    # The midpoint chain (4 links, the default) is closer to the rod than the base-jointed chain of the
    # first releases (measured at 30 elements: RMS 3.3 % against 6.0 % of 2.4 rad, most of the rest the
    # rod's static 1/n and the shear factor).
    base4 = prb_response(p, ACTION, 4.0, 0.1, 4, joints="base")
    assert _diff_stats(prb[4], tips)["rms_rad"] < _diff_stats(base4, tips)["rms_rad"]


def test_host_controller_drives_the_rod_with_one_compiled_step():
    p = jaxsoft.arm_params(10e3, 0.5)  # actuation noise +-0.05 on
    kin = KinematicsController(obs_dim=1, act_dim=1)
    host = HostController(kin, kin.default_params(pos_scale=jaxsoft.ARM_WORKSPACE_RAD, pos_offset=[0.0]))
    rod = ElasticaArm(p, n_elements=N_ELEMENTS, seed=3)
    obs, tips, actions = rod.reset(), [], []
    for target in (0.5, 1.0, 1.5):
        action = host(obs, np.array([target]))
        obs = rod.step(action)
        assert obs.shape == (1,) and np.isfinite(obs[0])
        tips.append(obs[0])
        actions.append(action)
    assert host.trace_count == 1
    assert 0.0 < tips[0] < tips[1] < tips[2]  # positive actions bend the arm into its working space
    # reset() rebuilds the rod and replays the noise: the same actions give the same angles.
    rod.reset()
    replay = [rod.step(a)[0] for a in actions]
    np.testing.assert_allclose(replay, tips, rtol=0, atol=1e-12)


def test_time_step_and_params_are_checked():
    p = jaxsoft.arm_params(10e3, 0.5)
    limit = 0.2 / N_ELEMENTS * math.sqrt(1000.0 / 10e3)
    with pytest.raises(jaxsoft.ParameterError, match="stability limit"):
        ElasticaArm(p, n_elements=N_ELEMENTS, dt=1.01 * limit)
    batched = jax.tree_util.tree_map(lambda x: jnp.stack([x, x]), p)
    with pytest.raises(jaxsoft.ParameterError, match="scalar"):
        ElasticaArm(batched)
    with pytest.raises(jaxsoft.ParameterError, match="n_elements"):
        ElasticaArm(p, n_elements=3)
    rod = ElasticaArm(_quiet(p), n_elements=N_ELEMENTS)
    assert rod.dt < 0.3 * rod.stability_limit_s and math.isclose(rod.stability_limit_s, limit, rel_tol=1e-3)


def test_missing_pyelastica_names_the_extra(monkeypatch):
    monkeypatch.setitem(sys.modules, "elastica", None)
    with pytest.raises(ImportError, match=r'pip install "jaxsoft\[elastica\]"'):
        import_elastica()

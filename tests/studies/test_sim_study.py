"""The simulation study (hybrid vs CC on the 1-DOF arms): its trajectories and the study controller that
lets every closed loop share one compiled function. The quick study end to end is checked on the quick
reproduce run, which computes the same call (``tests/studies/test_reproduce.py``)."""

import functools

import jax
import jax.numpy as jnp
import numpy as np

import jaxsoft
from jaxsoft.controllers._cc import CCController, CCModel, cc_params
from jaxsoft.controllers._hybrid import HybridController, hybrid_params
from jaxsoft.controllers._kinematics import KinematicsController
from jaxsoft.controllers._lstm import LSTMConfig, LSTMController, init_lstm_params
from jaxsoft.studies._sim_study import (
    StudyController,
    StudyParams,
    evaluation_trajectory as sim_test_trajectory,
    tuning_trajectory,
)


def test_trajectories_inside_the_working_space():
    for tg in (sim_test_trajectory(80), tuning_trajectory(80)):
        assert tg.shape == (80, 1)
        assert tg.min() >= 0.0 and tg.max() <= jaxsoft.ARM_WORKSPACE_RAD
        assert np.abs(np.diff(tg[:, 0])).max() < 0.2  # smooth at 1 Hz
    assert sim_test_trajectory(80).max() > 2.3  # reaches the top of the working space
    assert not np.allclose(sim_test_trajectory(80), tuning_trajectory(80), atol=0.1)


@functools.lru_cache(maxsize=None)
def _study_controller():
    cfg = LSTMConfig(layers=1, window=4, hidden=8, dropout=0.0, obs_dim=1, act_dim=1)
    kin = KinematicsController(obs_dim=1, act_dim=1)
    hybrid = HybridController(LSTMController(cfg), kin)
    hp = hybrid_params(init_lstm_params(cfg, jax.random.PRNGKey(0)), kin.default_params(pos_scale=2.4), w=0.1)
    cp = cc_params(CCModel(3e-5, 6e-4, 3.8e-4), 1.5e-5, 1.5e-3, 1.0)
    return StudyController(CCController(), hybrid), hybrid, hp, cp


def test_study_controller_applies_the_selected_controller_exactly():
    """Stepping the study controller equals stepping the selected controller alone (and recording its
    action in the hybrid), for both selections, with one compiled step (``use_cc`` is traced)."""
    ctrl, hybrid, hp, cp = _study_controller()
    step = jax.jit(ctrl.step)
    cc_step, h_step, h_obs = jax.jit(CCController().step), jax.jit(hybrid.step), jax.jit(hybrid.observe_action)
    for use_cc in (True, False):
        params = StudyParams(cc=cp, hybrid=hp, use_cc=jnp.asarray(use_cc))
        s = ctrl.init(params, jnp.zeros(1))
        s_cc, s_h = CCController().init(cp, jnp.zeros(1)), hybrid.init(hp, jnp.zeros(1))
        for q, t in ((0.0, 0.1), (0.08, 0.3), (0.25, 0.5), (0.4, 0.6)):
            obs, tg = jnp.array([q]), jnp.array([t])
            s, a = step(params, s, obs, tg)
            s_cc, a_cc = cc_step(cp, s_cc, obs, tg)
            s_h, a_h = h_step(hp, s_h, obs, tg)
            ref = a_cc if use_cc else a_h
            s_h = h_obs(s_h, ref)  # the hybrid records what was applied
            np.testing.assert_array_equal(np.asarray(a), np.asarray(ref))
        for x, y in zip(jax.tree_util.tree_leaves(s.hybrid), jax.tree_util.tree_leaves(s_h)):
            np.testing.assert_allclose(np.asarray(x), np.asarray(y), rtol=1e-6, atol=1e-7)
    assert step._cache_size() == 1

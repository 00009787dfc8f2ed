"""Identify the CC model (Eq. 6) of the nominal 1-DOF arm and print B, C, K as JSON.

Thin entry point over jaxsoft._cc: 1000 periods (1 Hz) of random smooth actuation on the nominal arm
(E 10 kPa, nu 0.5; the 4-link chain), then the windowed Adam fit through the diffrax period map.

    python experiments/identify_cc.py [--seed 0] [--samples 1000]
"""

import argparse
import json

import jax
import jax.numpy as jnp
import numpy as np

import jaxsoft
from jaxsoft._cc import cc_model_from_arm, identify_cc

if __name__ == "__main__":
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--samples", type=int, default=1000)
    args = parser.parse_args()
    plant = jaxsoft.SoftArm(period_s=1.0)
    nominal = jaxsoft.arm_params(10e3, 0.5)
    k_act, k_plant = jax.random.split(jax.random.PRNGKey(args.seed))
    actions = jaxsoft.random_smooth_actions(k_act, args.samples, 1, 0.1, low=0.0, high=0.75, start=jnp.zeros(1))
    obs = jax.jit(jaxsoft.rollout, static_argnums=0)(plant, nominal, actions, k_plant)
    positions = np.concatenate([np.zeros((1, 1)), np.asarray(obs)], axis=0)
    guess = cc_model_from_arm(nominal)
    res = identify_cc(positions, np.asarray(actions), max_torque=float(nominal.max_torque), period_s=1.0, init=guess)
    print(json.dumps({
        "identified": res.model.as_dict(),
        "first_principles_guess": {k: float(v) for k, v in zip("BCK", guess)},
        "rmse_rad": res.rmse_rad,
        "initial_rmse_rad": res.initial_rmse_rad,
        "time_constant_s": res.model.damping / res.model.stiffness,
    }, indent=2))

"""The 1-DOF soft arm of the paper's simulation study (section V-D) as a planar PRB chain.

A rod of length ``L`` and radius ``r`` (default 0.2 m and 0.01 m, the authors' PyElastica arm), Young's
modulus ``E``, Poisson ratio ``nu`` and density ``rho``, bends in one plane under a uniform internal bending
moment ``tau = a * max_torque`` (a muscle along the whole body), ``a`` in [-1, 1] with uniform actuation noise
of +-0.05 as in the authors' sister code. The observation is the tip bending angle (rad); the working space
is 0 to 2.4 rad.

The N-link chain is the pseudo-rigid-body discretisation: N equal segments, each one's compliance a joint
of stiffness ``N k`` at its midpoint (``joints="midpoint"``, the default) or its base, so
that a uniform bend has the whole-body stiffness ``k`` for every N; ``N = 1`` is the constant-curvature (CC)
model ``B q'' + C q' + K q = tau`` of Eq. 6.

Material to model (see ``docs/concepts/model.md``):

* ``k = E I / L / (1 + phi)``, ``I = pi r^4 / 4``; ``phi = 12 E I / (kappa G A L^2)`` is the Timoshenko
  shear-flexibility factor of a cantilever under a transverse (inertial) load, ``G = E / (2 (1 + nu))``,
  ``kappa = 6 (1 + nu) / (7 + 6 nu)``. This is the only place ``nu`` enters; for this slender rod it changes
  ``k`` by a few percent. ``nu > 0.5`` is accepted because the paper's grid uses it, though it is not physical
  for an isotropic solid.
* mass ``rho pi r^2 L``, spread over the links; damping is mass-proportional (a force ``-r M(q) q'`` on
  the links' absolute velocities, as PyElastica's analytical linear damper), rate ``r`` in 1/s.
"""

from __future__ import annotations

import dataclasses
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from ._chain import JOINT_LAYOUTS, chain_acceleration, chain_links, check_plant_config
from .._errors import ParameterError
from ._integrate import SOLVER_NAMES, hold_solve
from ._pneumatic import validate_params
from .._types import Array, Float, PRNGKeyArray

ARM_WORKSPACE_RAD = 2.4
"""The arm's working space (rad): its tip bending angle spans 0 to 2.4 rad. The scale of the arm's tracking
error (percent of this span); the arm's plant entry (``plant_entry("arm")``) uses it as its workspace and
position scale."""
#: 1/s, mass-proportional. The rods of the paper's study are damped at this rate (an assumption: the
#: authors' damping is not published); the arm's is chosen from the rod comparison: fitted by gradients to
#: the 25 PyElastica rods (``jaxsoft elastica-study``, docs/measurements/rods.md), the midpoint PRB arm's
#: damping rate is 2.84 1/s (median, 2.77 to 3.14), within 1.3 % of the rods'; so both keep 2.8.
DEFAULT_DAMPING_RATE = 2.8
DEFAULT_MAX_TORQUE = 1.5e-3  # N m: the stiffest arm of the grid (15 kPa) reaches 2.4 rad at |a| < 1


class ArmParams(NamedTuple):
    """Parameters of one 1-DOF arm (leaves are arrays; a population has a leading axis).

    Attributes:
        length_m: rod length (m), base to tip.
        radius_m: rod radius (m).
        mass_kg: rod mass (kg).
        bend_stiffness: whole-body bending stiffness ``k`` (N m / rad).
        damping_rate: mass-proportional damping rate (1/s), as PyElastica's analytical damper.
        max_torque: bending moment at ``|a| = 1`` (N m).
        actuation_noise: half-width of the uniform noise added to the action (dimensionless).
        sensor_noise_rad: std of the angle measurement noise (rad).
        youngs_modulus_pa: Young's modulus (Pa) the stiffness was derived from (kept for reports).
        poisson_ratio: Poisson ratio (dimensionless) the stiffness was derived from (kept for reports).
    """

    length_m: Float[Array, ""]
    radius_m: Float[Array, ""]
    mass_kg: Float[Array, ""]
    bend_stiffness: Float[Array, ""]
    damping_rate: Float[Array, ""]
    max_torque: Float[Array, ""]
    actuation_noise: Float[Array, ""]
    sensor_noise_rad: Float[Array, ""]
    youngs_modulus_pa: Float[Array, ""]
    poisson_ratio: Float[Array, ""]


_ARM_BOUNDS = {
    "length_m": (0.0, 10.0, True),
    "radius_m": (0.0, 1.0, True),
    "mass_kg": (0.0, 100.0, True),
    "bend_stiffness": (0.0, 1e3, True),
    "damping_rate": (0.0, 1e3, False),
    "max_torque": (0.0, 1e3, True),
    "actuation_noise": (0.0, 1.0, False),
    "sensor_noise_rad": (0.0, 1.0, False),
    "youngs_modulus_pa": (0.0, 1e12, True),
    "poisson_ratio": (-1.0, 1.0, True),
}


def arm_params(
    youngs_modulus_pa=10e3,
    poisson_ratio=0.5,
    *,
    density=1000.0,
    length_m=0.2,
    radius_m=0.01,
    damping_rate=DEFAULT_DAMPING_RATE,
    max_torque=DEFAULT_MAX_TORQUE,
    actuation_noise=0.05,
    sensor_noise_rad=0.0,
) -> ArmParams:
    """Arm parameters from material and geometry (SI units). Pure ``jnp``: vmappable over E and nu.

    Args:
        youngs_modulus_pa: Young's modulus ``E`` (Pa), a scalar or an array (a population, any shape).
        poisson_ratio: Poisson ratio ``nu`` (dimensionless, in (-1, 1)), broadcast against ``E``.
        density: rod density (kg / m^3).
        length_m: rod length (m).
        radius_m: rod radius (m).
        damping_rate: mass-proportional damping rate (1/s).
        max_torque: bending moment at ``|a| = 1`` (N m).
        actuation_noise: half-width of the uniform noise added to the action (dimensionless).
        sensor_noise_rad: std of the angle measurement noise (rad).

    Returns:
        ``ArmParams`` whose leaves have the broadcast shape of ``E`` and ``nu`` (``()`` for scalars).

    Raises:
        ParameterError: for concrete non-finite or out-of-range values (E <= 0, nu outside (-1, 1),
            non-positive geometry or density).
    """
    concrete = not any(isinstance(v, jax.core.Tracer) for v in (youngs_modulus_pa, poisson_ratio))
    if concrete:
        e_np, nu_np = np.asarray(youngs_modulus_pa, float), np.asarray(poisson_ratio, float)
        if not np.all(np.isfinite(e_np)) or not np.all(e_np > 0):
            raise ParameterError(f"youngs_modulus_pa must be finite and > 0 Pa, got {youngs_modulus_pa}")
        if not np.all(np.isfinite(nu_np)) or not np.all((nu_np > -1.0) & (nu_np < 1.0)):
            raise ParameterError(f"poisson_ratio must lie in (-1, 1), got {poisson_ratio}")
        for name, value in (("density", density), ("length_m", length_m), ("radius_m", radius_m)):
            if not (np.isfinite(value) and value > 0):
                raise ParameterError(f"{name} must be finite and > 0, got {value}")
    e = jnp.asarray(youngs_modulus_pa, dtype=jnp.result_type(float))
    nu = jnp.asarray(poisson_ratio, dtype=e.dtype)
    area = jnp.pi * radius_m**2
    inertia = jnp.pi * radius_m**4 / 4.0
    shear = e / (2.0 * (1.0 + nu))
    kappa = 6.0 * (1.0 + nu) / (7.0 + 6.0 * nu)
    phi = 12.0 * e * inertia / (kappa * shear * area * length_m**2)
    k = e * inertia / length_m / (1.0 + phi)
    full = lambda v: jnp.broadcast_to(jnp.asarray(v, e.dtype), e.shape)
    params = ArmParams(
        length_m=full(length_m),
        radius_m=full(radius_m),
        mass_kg=full(density * area * length_m),
        bend_stiffness=k,
        damping_rate=full(damping_rate),
        max_torque=full(max_torque),
        actuation_noise=full(actuation_noise),
        sensor_noise_rad=full(sensor_noise_rad),
        youngs_modulus_pa=e,
        poisson_ratio=jnp.broadcast_to(nu, e.shape),
    )
    if concrete:
        validate_params(params, _ARM_BOUNDS)
    return params


class ArmState(NamedTuple):
    """Joint angles (rad) and rates (rad/s) of the arm's chain.

    Attributes:
        q: joint angles (rad), shape ``(n_links,)``; their sum is the tip bending angle.
        qd: joint rates (rad/s), shape ``(n_links,)``.
    """

    q: Float[Array, " n"]
    qd: Float[Array, " n"]


@dataclasses.dataclass(frozen=True)
class SoftArm:
    """Static configuration of the 1-DOF arm plant.

    Attributes:
        period_s: control period (s); 1 s in the authors' sister code.
        n_links: links of the PRB chain; 1 is the CC model.
        n_substeps: integrator steps per period. The 4-link midpoint chain's fastest mode at rest is
            about 49 rad/s (34 with joints at the bases), and the softest arm of the grid (5 kPa) swinging at
            full actuation from +7.9 to -7.9 rad needs 60 steps per second (40 did for the base layout); use
            more for more links.
        solver: ``"tsit5"`` (default) or ``"kvaerno3"``.
        joints: where each segment's joint sits: ``"midpoint"`` (default; see
            :func:`jaxsoft.plants._chain.midpoint_links`) or ``"base"`` (the first releases' layout). The
            midpoint chain converges to the continuum rod at second order in ``1 / N`` (its first mode 1.39
            rad/s at 4 links against the Euler-Bernoulli cantilever's 1.39 and the base layout's 1.10), and
            on the 25 PyElastica rods it is 0.63 % of the working space from the rod in RMS where the base
            layout is 3.3 % (``docs/measurements/rods.md``).
        forward_mode: differentiate the integration in forward mode (``jax.jacfwd`` w.r.t. a few
            parameters; reverse mode is then unavailable). Default: reverse mode.
    """

    period_s: float = 1.0
    n_links: int = 4
    n_substeps: int = 60
    solver: str = "tsit5"
    joints: str = "midpoint"
    forward_mode: bool = False

    obs_dim = 1
    act_dim = 1

    def __post_init__(self):
        check_plant_config(self.period_s, self.n_links, self.n_substeps, max_links=64, max_substeps=10000)
        if self.solver not in SOLVER_NAMES:
            raise ParameterError(f"solver must be one of {SOLVER_NAMES}, got {self.solver!r}")
        if self.joints not in JOINT_LAYOUTS:
            raise ParameterError(f"joints must be one of {JOINT_LAYOUTS}, got {self.joints!r}")

    def init(self, params: ArmParams) -> ArmState:
        """Arm at rest, straight."""
        validate_params(params, _ARM_BOUNDS)
        zeros = jnp.zeros(self.n_links, jnp.asarray(params.bend_stiffness).dtype)
        return ArmState(q=zeros, qd=zeros)

    def _geometry(self, params):
        return chain_links(self.joints, params.length_m, params.mass_kg, params.radius_m, self.n_links)

    def torque(self, params: ArmParams, action: Float[Array, "1"]) -> Float[Array, ""]:
        """Bending moment (N m) for a (clipped) action, before noise."""
        return params.max_torque * jnp.clip(action[0], -1.0, 1.0)

    def _vector_field(self, t, y, args):
        params, tau = args
        q, qd = y
        n = self.n_links
        lengths, masses, rot = self._geometry(params)
        k_joint = n * params.bend_stiffness
        qdd = chain_acceleration(
            q,
            qd,
            jnp.full((n,), tau),
            lengths=lengths,
            masses=masses,
            rot_inertias=rot,
            damping=jnp.zeros((n,), q.dtype),
            damping_rate=params.damping_rate,
            potential=lambda qq: 0.5 * k_joint * jnp.sum(qq * qq),
            n_links=n,
            bend_dims=1,
        )
        return qd, qdd

    def step(
        self, params: ArmParams, state: ArmState, action: Float[Array, "1"], key: PRNGKeyArray
    ) -> tuple[ArmState, Float[Array, "1"]]:
        """One control period with the torque held; returns the new state and the measured tip angle."""
        k_act, k_obs = jax.random.split(key)
        noise = params.actuation_noise * jax.random.uniform(k_act, (), minval=-1.0, maxval=1.0)
        tau = params.max_torque * (jnp.clip(action[0], -1.0, 1.0) + noise)
        q, qd = hold_solve(
            self._vector_field, (state.q, state.qd), (params, tau), self.period_s,
            n_steps=self.n_substeps, solver=self.solver, forward_mode=self.forward_mode,
        )
        new_state = ArmState(q=q, qd=qd)
        obs = self.position(params, new_state)
        obs = obs + params.sensor_noise_rad * jax.random.normal(k_obs, (1,), obs.dtype)
        return new_state, obs

    def position(self, params: ArmParams, state: ArmState) -> Float[Array, "1"]:
        """Noise-free tip bending angle (rad)."""
        return jnp.sum(state.q, keepdims=True)


def arm_trajectory(n_targets: int) -> np.ndarray:
    """The arm's tracking target: a smooth sweep of the bending angle over the 0-2.4 rad working space,
    ``0.2 + 1.0 (1 - cos(2 pi s))`` rad for ``s`` in ``[0, 1]`` (up to 2.2 rad and back), ``(n, 1)``."""
    s = np.linspace(0.0, 1.0, int(n_targets))
    return (0.2 + 1.0 * (1.0 - np.cos(2 * np.pi * s)))[:, None].astype(np.float32)

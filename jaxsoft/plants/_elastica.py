"""Optional PyElastica plant: the 1-DOF soft arm of the simulation study as a Cosserat rod (a host plant).

PyElastica (``pip install "jaxsoft[elastica]"``, pinned to 1.0.0) is imported lazily, on the first
:class:`ElasticaArm` built; nothing else in jaxsoft needs it.

The rod (:class:`ElasticaArm`) has the geometry, material and density of the :class:`~jaxsoft.ArmParams` it
is built from (length, radius, mass / volume, ``E``, shear modulus ``G = E / (2 (1 + nu))``), starts
straight along +z, and is clamped at the base (``OneEndFixedBC``: node 0 and the directors of element 0).

**Actuation (a uniform internal bending moment).** Our PRB arm puts the same moment ``tau`` on every joint:
each joint pushes its two links apart with ``+tau`` / ``-tau``, so every interior link feels no net couple,
the last link feels ``+tau`` and the base takes ``-tau``. The rod gets the same thing between its elements:
across each of its ``n - 1`` inner joints (Voronoi points) a couple ``+tau`` on element ``j + 1`` and
``-tau`` on element ``j``, about the director ``d2`` (the bending-plane normal, global +y; external torques
are in the local director frame in PyElastica). The interior couples cancel, the tip element carries
``+tau`` and the clamped element 0 passes ``-tau`` to the wall. In the plane this is exactly a muscle
moment that is constant along the body (its derivative along the body, the distributed couple, vanishes),
statically and dynamically; its bent shape is a circular arc, as for the PRB arm. The moment follows the
body (it is in the director frame), as the PRB joint torques do.

**Damping.** ``AnalyticalLinearDamper`` with ``uniform_damping_constant = damping_rate`` (2.8 1/s):
every node's velocity and every element's angular velocity decay as ``exp(-rate t)``, i.e. a force
``-rate m v`` and a couple ``-rate J omega`` on absolute velocities. This is the same mass-proportional
damping, at the same rate, as the PRB arm's ``-rate M(q) q'`` (which damps each link's translation and
rotation alike). No gravity, as in ``SoftArm``.

**Observation.** The tip bending angle (rad): the angle in the x-z plane between the tangent director
``d3`` of the last element and that of the (clamped) first element, unwrapped along the body, so that it
is continuous beyond pi. Positive actions bend toward +x, as the PRB arm's positive angles.

**Time step.** ``dt = period / ceil(period / (safety * dl * sqrt(rho / max(E, G))))`` with ``safety = 0.25``
by default (the stability rule of thumb ``dt < dl sqrt(rho / max(E, G))`` with a margin; the authors'
100-element arm ran at 2.5e-4 s, about 0.4 of that limit). Position Verlet, called through the stepper's
own ``.step(system, time, dt)`` (the module-level ``do_step`` of PyElastica 1.0.0 is broken).

**Known, expected differences from the PRB arm** (measured figures in ``docs/measurements/rods.md``; the
comparison is ``jaxsoft.studies._elastica``):

* The clamped element does not bend: only the ``n - 1`` Voronoi lengths between element centres do, so a
  rod of ``n`` elements bends ``tau (L - L / n) / (E I)`` under a moment, a ``1 / n`` discretisation error
  (3.3 % at 30 elements, 1 % at 100) that vanishes as ``n`` grows.
* ``SoftArm``'s stiffness ``k = E I / L / (1 + phi)`` includes Timoshenko shear flexibility ``phi``
  (2.5 % at nu 0.5). A Cosserat rod under a pure moment carries no shear force, so its static bend has no
  shear term: ``tau L / (E I)``, not ``tau / k``.
"""

from __future__ import annotations

import functools
import math

import numpy as np

from ._arm import ArmParams, arm_params
from .._errors import ParameterError

__all__ = ["ElasticaArm", "import_elastica"]

_INSTALL_HINT = 'PyElastica is needed for jaxsoft.ElasticaArm: pip install "jaxsoft[elastica]" (pyelastica==1.0.0)'


def import_elastica():
    """Import and return the ``elastica`` module, or raise ``ImportError`` with the install command."""
    try:
        import elastica
    except ImportError as exc:  # pragma: no cover - depends on the environment
        raise ImportError(_INSTALL_HINT) from exc
    return elastica


@functools.lru_cache(maxsize=1)
def _classes():
    """The PyElastica classes this module defines (built on first use, after the lazy import)."""
    ea = import_elastica()

    class Simulator(ea.BaseSystemCollection, ea.Constraints, ea.Forcing, ea.Damping):
        pass

    class UniformBendingMoment(ea.NoForces):
        """Equal and opposite couples about ``d2`` across every inner joint: a body-constant muscle moment.

        ``moment`` is a shared one-element array (N m), changed by the host between control periods.
        """

        def __init__(self, moment: np.ndarray):
            super().__init__()
            self.moment = moment

        def apply_torques(self, system, time: float = 0.0) -> None:
            m = self.moment[0]
            system.external_torques[1, 1:] += m  # element j + 1 of joint j
            system.external_torques[1, :-1] -= m  # element j of joint j

    return ea, Simulator, UniformBendingMoment


def _scalar(params: ArmParams, name: str) -> float:
    value = np.asarray(getattr(params, name), np.float64)
    if value.shape != ():
        raise ParameterError(f"ElasticaArm takes one arm: params.{name} must be a scalar, got shape {value.shape}")
    return float(value)


class ElasticaArm:
    """A PyElastica Cosserat rod with ``SoftArm``'s interface on the host: numpy in, numpy out.

    Drive it with the same compiled controller step as the PRB arm, through
    :class:`jaxsoft.controllers._interface.HostController`::

        arm = ElasticaArm(jaxsoft.arm_params(10e3, 0.5))
        host = HostController(controller, controller_params)
        obs = arm.reset()
        for target in targets:
            obs = arm.step(host(obs, target))

    Args:
        params: one arm's parameters (``jaxsoft.arm_params(...)``, unbatched); the rod takes its length,
            radius, density (``mass / (pi r^2 L)``), ``E``, ``nu``, damping rate, ``max_torque``,
            actuation noise and sensor noise from it. Default: the nominal arm (10 kPa, nu 0.5).
        n_elements: rod elements (30 by default, for speed; the authors' arm has 100). At least 4.
        period_s: control period (s) of :meth:`step` (1 s, the sister code's 1 Hz).
        safety: the time step as a fraction of the stability limit ``dl sqrt(rho / max(E, G))``, in (0, 1].
        dt: an explicit time step (s), overriding ``safety``; must be below the stability limit.
        seed: seed of the numpy generator that draws the actuation and sensor noise.

    Raises:
        ParameterError: batched params, ``n_elements < 4``, a non-positive period, ``safety`` outside
            (0, 1], or ``dt`` not below the stability limit.
        ImportError: PyElastica is not installed.
    """

    obs_dim = 1
    act_dim = 1

    def __init__(
        self,
        params: ArmParams | None = None,
        *,
        n_elements: int = 30,
        period_s: float = 1.0,
        safety: float = 0.25,
        dt: float | None = None,
        seed: int = 0,
    ):
        params = arm_params() if params is None else params
        if not (isinstance(n_elements, (int, np.integer)) and 4 <= n_elements <= 10000):
            raise ParameterError(f"n_elements must be an integer in [4, 10000], got {n_elements!r}")
        if not (np.isfinite(period_s) and period_s > 0):
            raise ParameterError(f"period_s must be a positive finite number of seconds, got {period_s!r}")
        if not (np.isfinite(safety) and 0 < safety <= 1):
            raise ParameterError(f"safety must lie in (0, 1], got {safety!r}")
        self.n_elements = int(n_elements)
        self.period_s = float(period_s)
        self.length_m = _scalar(params, "length_m")
        self.radius_m = _scalar(params, "radius_m")
        self.youngs_modulus_pa = _scalar(params, "youngs_modulus_pa")
        self.poisson_ratio = _scalar(params, "poisson_ratio")
        self.shear_modulus_pa = self.youngs_modulus_pa / (2.0 * (1.0 + self.poisson_ratio))
        self.density = _scalar(params, "mass_kg") / (math.pi * self.radius_m**2 * self.length_m)
        self.damping_rate = _scalar(params, "damping_rate")
        self.max_torque = _scalar(params, "max_torque")
        self.actuation_noise = _scalar(params, "actuation_noise")
        self.sensor_noise_rad = _scalar(params, "sensor_noise_rad")

        dl = self.length_m / self.n_elements
        #: the stability rule of thumb ``dl sqrt(rho / max(E, G))`` (s)
        self.stability_limit_s = dl * math.sqrt(self.density / max(self.youngs_modulus_pa, self.shear_modulus_pa))
        if dt is None:
            self.steps_per_period = max(1, math.ceil(self.period_s / (safety * self.stability_limit_s)))
            self.dt = self.period_s / self.steps_per_period
        else:
            if not (np.isfinite(dt) and 0 < dt < self.stability_limit_s):
                raise ParameterError(
                    f"dt must be positive and below the stability limit {self.stability_limit_s:.3g} s, got {dt!r}"
                )
            self.dt = float(dt)
            self.steps_per_period = max(1, round(self.period_s / self.dt))
        self._seed = seed
        self.reset()

    def reset(self, seed: int | None = None) -> np.ndarray:
        """Rebuild the rod straight and at rest (and the noise generator); returns the tip angle ``(1,)``.

        Args:
            seed: a new noise seed; by default the one given to the constructor (so a reset replays).
        """
        ea, Simulator, UniformBendingMoment = _classes()
        self._rng = np.random.default_rng(self._seed if seed is None else seed)
        self._moment = np.zeros(1)
        sim = Simulator()
        rod = ea.CosseratRod.straight_rod(
            self.n_elements,
            np.zeros(3),
            np.array([0.0, 0.0, 1.0]),  # direction: d3 along +z
            np.array([1.0, 0.0, 0.0]),  # normal: d1 along +x, so d2 = d3 x d1 = +y, the bending axis
            self.length_m,
            self.radius_m,
            self.density,
            youngs_modulus=self.youngs_modulus_pa,
            shear_modulus=self.shear_modulus_pa,
        )
        sim.append(rod)
        sim.constrain(rod).using(ea.OneEndFixedBC, constrained_position_idx=(0,), constrained_director_idx=(0,))
        sim.add_forcing_to(rod).using(UniformBendingMoment, self._moment)
        sim.dampen(rod).using(ea.AnalyticalLinearDamper, uniform_damping_constant=self.damping_rate, time_step=self.dt)
        sim.finalize()
        self._sim, self._rod = sim, rod
        self._stepper = ea.PositionVerlet()
        self.time_s = 0.0
        return self.tip_angle()

    def tip_angle(self) -> np.ndarray:
        """Noise-free tip bending angle ``(1,)`` (rad), unwrapped along the body."""
        d3 = self._rod.director_collection[2]  # (3, n): tangent director of each element
        angles = np.unwrap(np.arctan2(d3[0], d3[2]))
        return np.array([angles[-1] - angles[0]])

    def advance(self, moment_nm: float, duration_s: float, sample_every_s: float | None = None) -> np.ndarray:
        """Hold the bending moment ``moment_nm`` (N m, noise-free) for ``duration_s``.

        Returns the noise-free tip angles (rad), shape ``(n_samples,)``: at the time steps nearest to
        ``sample_every_s, 2 sample_every_s, ...`` up to ``duration_s`` (``round(duration_s / sample_every_s)``
        samples, within ``dt / 2`` of their times); just the final angle when ``sample_every_s`` is None.
        """
        if sample_every_s is None:
            marks = [max(1, round(duration_s / self.dt))]
        else:
            n_samples = max(1, round(duration_s / sample_every_s))
            marks = [max(1, round(i * sample_every_s / self.dt)) for i in range(1, n_samples + 1)]
        self._moment[0] = moment_nm
        out = []
        t = np.float64(self.time_s)
        done = 0
        for mark in marks:
            for _ in range(mark - done):
                t = self._stepper.step(self._sim, t, self.dt)
            done = mark
            out.append(self.tip_angle()[0])
        self.time_s = float(t)
        if not np.all(np.isfinite(self._rod.position_collection)):
            raise FloatingPointError(f"the rod diverged (dt {self.dt:.3g} s, limit {self.stability_limit_s:.3g} s)")
        return np.asarray(out)

    def step(self, action: np.ndarray) -> np.ndarray:
        """One control period with ``tau = max_torque (clip(a, -1, 1) + noise)`` held.

        Args:
            action: ``(1,)`` in [-1, 1] (clipped).

        Returns:
            the measured tip bending angle ``(1,)`` (rad) at the end of the period (plus sensor noise).
        """
        a = np.asarray(action, np.float64).reshape(-1)
        if a.shape != (1,):
            raise ValueError(f"action must have shape (1,), got {np.shape(action)}")
        noise = self.actuation_noise * self._rng.uniform(-1.0, 1.0)
        tau = self.max_torque * (float(np.clip(a[0], -1.0, 1.0)) + noise)
        self.advance(tau, self.steps_per_period * self.dt)
        obs = self.tip_angle()
        if self.sensor_noise_rad > 0:
            obs = obs + self.sensor_noise_rad * self._rng.standard_normal(1)
        return obs

    __call__ = step

    def discrete_static_bend(self, moment_nm: float) -> float:
        """The rod's exact static tip angle (rad) under ``moment_nm``: ``M (L - L / n) / (E I)``."""
        inertia = math.pi * self.radius_m**4 / 4.0
        return moment_nm * (self.length_m - self.length_m / self.n_elements) / (self.youngs_modulus_pa * inertia)

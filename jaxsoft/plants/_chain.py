"""Pseudo-rigid-body (PRB) chain: N rigid links joined by elastic bending joints.

The chain stands along the body z axis. Joint ``i`` has a bend vector ``b_i = (bx, by)`` (rad): a rotation
by ``|b_i|`` about the in-plane axis ``(-by, bx, 0)``, so ``bx > 0`` bends the tip toward +x and
``by > 0`` toward +y. A planar chain (``bend_dims = 1``) keeps ``by = 0``.

The mass of each link sits at its midpoint; each link also has a rotational inertia about its midpoint.
The equations of motion come from the Lagrangian by automatic differentiation:

    M(q) q'' = f(t) - dV/dq - D q' - J(q)^T m (d^2/ds^2 x(q + s q'))|_{s=0}

with ``M = J^T m J + L^T I_rot L`` (``J`` the Jacobian of the link midpoints, ``L`` the map from joint
rates to absolute link rotation rates, exact for a planar chain and a small-angle approximation in 3D),
``D`` the joint damping and ``V`` the elastic energy supplied by the caller. The last term is the exact
velocity-product (Coriolis and centrifugal) force of the translational kinetic energy.

Nothing here is batched: one chain, one state. Populations vmap over it.
"""

from __future__ import annotations

from typing import Callable

import jax
import jax.numpy as jnp

from .._types import Array, Float

_SMALL_ANGLE2 = 1e-6  # below this |b|^2 the Rodrigues coefficients use their Taylor series


def bend_vectors(q: Float[Array, " dof"], n_links: int, bend_dims: int) -> Float[Array, "n 2"]:
    """Joint bend vectors ``(n_links, 2)`` (rad) from the generalised coordinates ``q``."""
    if bend_dims == 2:
        return q.reshape(n_links, 2)
    return jnp.stack([q, jnp.zeros_like(q)], axis=-1)


def _rotation(b: Float[Array, "2"]) -> Float[Array, "3 3"]:
    """Rotation matrix of one joint with bend vector ``b`` (Rodrigues, safe and smooth at ``b = 0``)."""
    w = jnp.array([-b[1], b[0], 0.0], dtype=b.dtype)
    th2 = w @ w
    small = th2 < _SMALL_ANGLE2
    th2_safe = jnp.where(small, 1.0, th2)
    th = jnp.sqrt(th2_safe)
    s1 = jnp.where(small, 1.0 - th2 / 6.0, jnp.sin(th) / th)  # sin(t)/t
    s2 = jnp.where(small, 0.5 - th2 / 24.0, (1.0 - jnp.cos(th)) / th2_safe)  # (1-cos t)/t^2
    wx = jnp.array([[0.0, -w[2], w[1]], [w[2], 0.0, -w[0]], [-w[1], w[0], 0.0]], dtype=b.dtype)
    return jnp.eye(3, dtype=b.dtype) + s1 * wx + s2 * (wx @ wx)


def link_frames(
    q: Float[Array, " dof"], lengths: Float[Array, " n"], n_links: int, bend_dims: int
) -> tuple[Float[Array, "n 3"], Float[Array, "3"], Float[Array, "3 3"]]:
    """Forward kinematics.

    Returns the link midpoints ``(n_links, 3)`` (m), the tip position ``(3,)`` (m) and the tip
    orientation ``(3, 3)``. Joint ``i`` sits at the base of link ``i``.
    """
    bends = bend_vectors(q, n_links, bend_dims)
    ez = jnp.array([0.0, 0.0, 1.0], dtype=q.dtype)
    base = jnp.zeros(3, dtype=q.dtype)
    rot = jnp.eye(3, dtype=q.dtype)
    mids = []
    # N is static and small: an unrolled loop is much cheaper than a scan on the CPU.
    for i in range(n_links):
        rot = rot @ _rotation(bends[i])
        axis = rot @ ez
        mids.append(base + 0.5 * lengths[i] * axis)
        base = base + lengths[i] * axis
    return jnp.stack(mids), base, rot


def uniform_links(
    length_m: Float[Array, ""], mass_kg: Float[Array, ""], radius_m: Float[Array, ""], n_links: int
) -> tuple[Float[Array, " n"], Float[Array, " n"], Float[Array, " n"]]:
    """Lengths (m), masses (kg) and rotational inertias (kg m^2) of ``n_links`` equal links of a uniform
    body: each link a solid cylinder, ``I = m (l^2 / 12 + r^2 / 4)`` about its midpoint."""
    dtype = jnp.asarray(length_m).dtype
    seg = length_m / n_links
    lengths = jnp.full((n_links,), seg, dtype)
    masses = jnp.full((n_links,), mass_kg / n_links, dtype)
    return lengths, masses, masses * (seg**2 / 12.0 + radius_m**2 / 4.0)


def midpoint_links(
    length_m: Float[Array, ""], mass_kg: Float[Array, ""], radius_m: Float[Array, ""], n_links: int
) -> tuple[Float[Array, " n"], Float[Array, " n"], Float[Array, " n"]]:
    """Links of a uniform body cut into ``n_links`` equal segments with each segment's compliance lumped in a
    joint at the segment's *midpoint* (joint ``i`` at ``(i + 1/2) L / n``): a rigid clamped stub ``L / (2n)``
    (it never moves, so it is left out), ``n - 1`` links of ``L / n`` and a tip link of ``L / (2n)``.

    Lengths (m), masses (kg, ``mass / L`` per metre) and rotational inertias (kg m^2) of the ``n_links``
    moving links. Against joints at the segments' bases (:func:`uniform_links`) this is the midpoint rule
    instead of the left-endpoint rule for the bent shape: the chain's modes converge to the continuum's at
    second order in ``1 / n`` instead of first (measured in ``docs/measurements/rods.md``).
    """
    dtype = jnp.asarray(length_m).dtype
    seg = length_m / n_links
    lengths = jnp.concatenate([jnp.full((n_links - 1,), seg, dtype), jnp.full((1,), 0.5 * seg, dtype)])
    masses = mass_kg / length_m * lengths
    return lengths, masses, masses * (lengths**2 / 12.0 + radius_m**2 / 4.0)


#: Where a chain's joints sit in their segments: ``"base"`` (:func:`uniform_links`) or ``"midpoint"``.
JOINT_LAYOUTS = ("base", "midpoint")


def chain_links(layout: str, length_m, mass_kg, radius_m, n_links: int):
    """:func:`uniform_links` or :func:`midpoint_links` by ``layout`` (one of :data:`JOINT_LAYOUTS`)."""
    return (midpoint_links if layout == "midpoint" else uniform_links)(length_m, mass_kg, radius_m, n_links)


def check_plant_config(period_s, n_links, n_substeps, max_links: int, max_substeps: int) -> None:
    """Raise ``ParameterError`` for a bad static plant configuration, naming the field and its range."""
    from .._errors import ParameterError

    if not (isinstance(period_s, (int, float)) and period_s > 0 and jnp.isfinite(period_s)):
        raise ParameterError(f"period_s must be a positive finite number of seconds, got {period_s!r}")
    if not (isinstance(n_links, int) and 1 <= n_links <= max_links):
        raise ParameterError(f"n_links must be an integer in [1, {max_links}], got {n_links!r}")
    if not (isinstance(n_substeps, int) and 1 <= n_substeps <= max_substeps):
        raise ParameterError(f"n_substeps must be an integer in [1, {max_substeps}], got {n_substeps!r}")


def _rate_map(n_links: int, bend_dims: int, dtype) -> Float[Array, "dof dof"]:
    """Map from joint rates to absolute link rotation rates (block lower-triangular ones)."""
    lower = jnp.tril(jnp.ones((n_links, n_links), dtype=dtype))
    return jnp.kron(lower, jnp.eye(bend_dims, dtype=dtype))


def chain_acceleration(
    q: Float[Array, " dof"],
    qd: Float[Array, " dof"],
    force: Float[Array, " dof"],
    *,
    lengths: Float[Array, " n"],
    masses: Float[Array, " n"],
    rot_inertias: Float[Array, " n"],
    damping: Float[Array, " dof"],
    damping_rate: Float[Array, ""] | float = 0.0,
    potential: Callable[[Float[Array, " dof"]], Float[Array, ""]],
    n_links: int,
    bend_dims: int,
) -> Float[Array, " dof"]:
    """Joint accelerations ``q''`` (rad/s^2) of the chain.

    Args:
        q, qd: joint bend coordinates (rad) and rates (rad/s), ``(n_links * bend_dims,)``.
        force: generalised joint forces (N m), same shape.
        lengths, masses, rot_inertias: per link, in m, kg and kg m^2.
        damping: viscous joint damping (N m s / rad), per coordinate (material, stiffness-like).
        damping_rate: mass-proportional damping rate (1/s): a force ``-rate M(q) q'`` that damps the links'
            absolute velocities, as PyElastica's analytical linear damper does.
        potential: elastic energy ``V(q)`` (J).
    """

    def mids(qq):
        return link_frames(qq, lengths, n_links, bend_dims)[0].reshape(-1)

    jac = jax.jacfwd(mids)(q)  # (3n, dof)
    # Second directional derivative of the midpoints along qd: the velocity-product acceleration.
    first = lambda qq: jax.jvp(mids, (qq,), (qd,))[1]
    bias = jax.jvp(first, (q,), (qd,))[1]  # (3n,)
    m3 = jnp.repeat(masses, 3)
    rate = _rate_map(n_links, bend_dims, q.dtype)
    i_rot = jnp.repeat(rot_inertias, bend_dims)
    mass_matrix = jac.T @ (m3[:, None] * jac) + rate.T @ (i_rot[:, None] * rate)
    grad_v = jax.grad(potential)(q)
    rhs = force - grad_v - damping * qd - damping_rate * (mass_matrix @ qd) - jac.T @ (m3 * bias)
    return spd_solve(mass_matrix, rhs)


_UNROLL_MAX_DOF = 8


def spd_solve(a: Float[Array, "n n"], b: Float[Array, " n"]) -> Float[Array, " n"]:
    """Solve ``a x = b`` for a symmetric positive-definite ``a`` by Cholesky (never an inverse).

    Small systems (n <= 8, every default plant) use an unrolled factorisation that XLA fuses into the
    surrounding vector field; a LAPACK call per right-hand side costs more than the whole chain there.
    """
    n = a.shape[0]
    if n > _UNROLL_MAX_DOF:
        return jax.scipy.linalg.cho_solve(jax.scipy.linalg.cho_factor(a, lower=True), b)
    lower = [[None] * n for _ in range(n)]
    for j in range(n):
        diag = a[j, j] - sum(lower[j][k] ** 2 for k in range(j))
        lower[j][j] = jnp.sqrt(diag)
        for i in range(j + 1, n):
            lower[i][j] = (a[i, j] - sum(lower[i][k] * lower[j][k] for k in range(j))) / lower[j][j]
    y = []
    for i in range(n):
        y.append((b[i] - sum(lower[i][k] * y[k] for k in range(i))) / lower[i][i])
    x = [None] * n
    for i in reversed(range(n)):
        x[i] = (y[i] - sum(lower[k][i] * x[k] for k in range(i + 1, n))) / lower[i][i]
    return jnp.stack(x)

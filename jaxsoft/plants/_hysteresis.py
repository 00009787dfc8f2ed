"""Rate-independent hysteresis of the body (friction of the origami sleeve, internal friction of the
silicone): a smoothed Maxwell-slip element per joint, acting on the joint's bend vector.

The element is a spring of stiffness ``k_h = F / delta`` in series with a slider that slips at the
moment ``F``; ``z`` (rad, a 2-vector per joint) is the spring's deflection. The slider's stick-slip
switch is smoothed as in the Bouc-Wen model (``A = 1``, ``beta = gamma = 1/2``, exponent 2), written for
a vector with a circular slip limit ``|z| = delta``:

    z' = q' - z (z . q')_+ / delta^2,        m_h = -k_h z

(with a small viscous regularisation of the slider, see ``slip_rate``).
Moving away from the slip limit the element is a spring; moving outward the spring's rate falls
smoothly to zero as ``|z| -> delta`` (in one dimension, ``z = delta tanh(q / delta)`` from rest). The
right-hand side is homogeneous of degree one in ``q'``, so the loop depends on the path of ``q`` only,
not on its speed: it does not close as the input slows. The power dissipated,
``k_h |z|^2 (z . q')_+ / delta^2``, is never negative.

Why this element (see ``docs/concepts/model.md`` for the comparison): it is one ODE per joint that diffrax
integrates with the rest of the plant, smooth enough for gradients, passive by construction, and its
two parameters have a physical reading (the slip moment and the pre-slip bend). A sum of such elements
with different slip limits is the generalised Maxwell-slip / Prandtl-Ishlinskii (stop operator) model;
with no measured loop of the paper's robots, one element is what the available facts support.
"""

from __future__ import annotations

import jax.numpy as jnp

from .._types import Array, Float

SLIP_VISCOSITY_S = 0.05  # s, viscous (Perzyna) regularisation of the slider; see slip_rate


def slip_rate(z: Float[Array, "n 2"], qd: Float[Array, "n 2"], slip_angle: Float[Array, ""],
              viscosity_s: float = SLIP_VISCOSITY_S) -> Float[Array, "n 2"]:
    """Rate (rad/s) of the element deflections ``z`` (one bend vector per joint) for joint rates ``qd``
    (rad/s) and the slip limit ``slip_angle`` (rad, per joint).

    The slip term ``A z``, ``A = (z . q')_+ / delta^2``, is divided by ``1 + tau_v A``: a viscous
    (Perzyna-type) regularisation of the slider with time ``tau_v``. It caps the ODE's stiffness at
    about ``1 / tau_v`` (the bare element's grows as ``|q'| / delta``, beyond what a fixed explicit step
    can follow during a full-range swing) and changes nothing while ``|q'| << delta / tau_v``: slow
    loops stay rate-independent; a fast swing briefly loads the spring past ``delta``.
    """
    a = jnp.maximum(jnp.sum(z * qd, axis=-1, keepdims=True), 0.0) / slip_angle**2
    return qd - z * a / (1.0 + viscosity_s * a)


def slip_moment(z: Float[Array, "n 2"], friction_moment: Float[Array, ""], slip_angle: Float[Array, ""]) -> Float[Array, "n 2"]:
    """Moment (N m) of the elements on the joints: ``-(F / delta) z``."""
    return -(friction_moment / slip_angle) * z


def slip_power(z: Float[Array, "n 2"], qd: Float[Array, "n 2"], friction_moment: Float[Array, ""],
               slip_angle: Float[Array, ""], viscosity_s: float = SLIP_VISCOSITY_S) -> Float[Array, ""]:
    """Power (W) dissipated in the sliders: the input power ``k_h z . q'`` less the rate of the springs'
    energy; never negative."""
    a = jnp.maximum(jnp.sum(z * qd, axis=-1), 0.0) / slip_angle**2
    return jnp.sum((friction_moment / slip_angle) * jnp.sum(z * z, axis=-1) * a / (1.0 + viscosity_s * a))

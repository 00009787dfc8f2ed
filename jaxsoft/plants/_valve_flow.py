"""Air flow through a valve orifice (ISO 6358) and the pressure of a compliant chamber behind it.

The valve of each chamber is modelled as a proportional pressure regulator (the paper's Camozzi K8P
is one): a supply path (supply -> chamber) and an exhaust path (chamber -> atmosphere), each an orifice
of sonic conductance ``C`` and critical pressure ratio ``b``, opened in proportion to the pressure
error ``u - p`` with a smooth saturation (``tanh`` over the regulator's proportional band). Mass flow
through an orifice from absolute pressure ``p1`` to ``p2`` (ISO 6358-1, air at the reference
temperature):

    m' = C rho_ANR p1 psi(p2 / p1),   psi(r) = 1                              r <= b  (choked)
                                       psi(r) = sqrt(1 - ((r - b) / (1 - b))^2)  r > b  (subsonic)

The square root has an infinite slope at ``r -> 1``; ``flow_function`` replaces it by
``sqrt(1 + eps) w / sqrt(w + eps)`` (``w = 1 - x^2``, ``eps = 1e-3``), within 1 % of it for ``w > 0.05``
(``r`` below about 0.985 at ``b = 0.4``) and linear in the pressure difference near zero (a laminar limit), so the vector field and its gradients stay finite
when a chamber is vented to atmosphere.

The chamber (with its tube) holds the volume ``V(p) = V0 (1 + kappa p)`` (gauge ``p``): a soft chamber
grows as it is pressurised. A polytropic mass balance gives

    dp/dt = n R T m' / (V + n p_abs dV/dp)

Filling is driven by the supply-to-chamber ratio (choked at low chamber pressure) and venting by the
chamber-to-atmosphere ratio (subsonic, slowing as the chamber approaches atmosphere), so the two
differ and the response depends on the operating point. Every function acts on one chamber or
elementwise on arrays; nothing is batched. Values and sources: ``docs/concepts/model.md``.
"""

from __future__ import annotations

import jax.numpy as jnp

from .._types import Array, Float

P_ATM_BAR = 1.01325  # bar, standard atmosphere (absolute)
R_AIR = 287.05  # J / (kg K), specific gas constant of dry air
T_AIR_K = 293.15  # K, supply and chamber air at 20 C (ISO 8778 reference temperature)
RHO_ANR = 1.185  # kg / m^3, air at the ISO 8778 reference atmosphere (20 C, 100 kPa, 65 % RH)
POLYTROPIC_INDEX = 1.2  # between isothermal (1.0) and adiabatic (1.4): fast fills of small soft chambers
_LAMINAR_EPS = 1e-3  # regularisation of the subsonic branch near r = 1 (see module docstring)
_BAR = 1e5  # Pa per bar
_CONDUCTANCE_SI = 1e-3 / _BAR  # dm^3 / (s bar) -> m^3 / (s Pa)


def flow_function(pressure_ratio: Float[Array, "..."], critical_ratio: Float[Array, "..."]) -> Float[Array, "..."]:
    """ISO 6358 flow function ``psi`` in [0, 1] of the downstream / upstream absolute pressure ratio:
    1 when choked (``r <= b``), the elliptic subsonic branch above, 0 at ``r >= 1`` (no reverse flow),
    regularised near ``r = 1`` so that its derivative stays finite."""
    x = jnp.clip((pressure_ratio - critical_ratio) / (1.0 - critical_ratio), 0.0, 1.0)
    w = 1.0 - x * x
    return jnp.sqrt(1.0 + _LAMINAR_EPS) * w / jnp.sqrt(w + _LAMINAR_EPS)


def orifice_mass_flow(
    p_up_bar: Float[Array, "..."], p_down_bar: Float[Array, "..."], conductance: Float[Array, "..."],
    critical_ratio: Float[Array, "..."],
) -> Float[Array, "..."]:
    """Mass flow (kg/s) through a fully open orifice from gauge pressure ``p_up_bar`` to ``p_down_bar``
    (bar); ``conductance`` is the sonic conductance ``C`` in dm^3 / (s bar) (ISO 6358)."""
    p_up = (p_up_bar + P_ATM_BAR) * _BAR
    ratio = (p_down_bar + P_ATM_BAR) / (p_up_bar + P_ATM_BAR)
    return conductance * _CONDUCTANCE_SI * RHO_ANR * p_up * flow_function(ratio, critical_ratio)


def regulator_mass_flow(
    pressure_bar: Float[Array, " chambers"],
    setpoint_bar: Float[Array, " chambers"],
    supply_bar: Float[Array, ""],
    conductance: Float[Array, ""],
    critical_ratio: Float[Array, ""],
    band_bar: Float[Array, ""],
) -> Float[Array, " chambers"]:
    """Mass flow (kg/s) into each chamber from a proportional pressure regulator: the supply path opens
    by ``tanh((u - p) / band)`` when the chamber is below its set-point ``u``, the exhaust path by the
    opposite amount when it is above. Gauge pressures in bar."""
    opening = jnp.tanh((setpoint_bar - pressure_bar) / band_bar)
    fill = jnp.maximum(opening, 0.0) * orifice_mass_flow(supply_bar, pressure_bar, conductance, critical_ratio)
    vent = jnp.maximum(-opening, 0.0) * orifice_mass_flow(pressure_bar, jnp.zeros_like(pressure_bar),
                                                          conductance, critical_ratio)
    return fill - vent


def chamber_pressure_rate(
    pressure_bar: Float[Array, " chambers"],
    mass_flow: Float[Array, " chambers"],
    volume_ml: Float[Array, " chambers"],
    compliance_per_bar: Float[Array, ""],
) -> Float[Array, " chambers"]:
    """``dp/dt`` (bar/s) of chambers of dead volume ``volume_ml`` (mL at 0 bar gauge, tube included)
    that grow as ``V0 (1 + kappa p)``, for the inflowing ``mass_flow`` (kg/s); polytropic air."""
    v0 = volume_ml * 1e-6
    volume = v0 * (1.0 + compliance_per_bar * pressure_bar)
    dv_dp = v0 * compliance_per_bar / _BAR  # m^3 / Pa
    p_abs = (pressure_bar + P_ATM_BAR) * _BAR
    n = POLYTROPIC_INDEX
    return n * R_AIR * T_AIR_K * mass_flow / (volume + n * p_abs * dv_dp) / _BAR

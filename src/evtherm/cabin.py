"""The cabin and its climate control (issue 12): the documented NumPy form of each equation.

The cabin is one lumped mass (model notes, "Beyond the paper"; FASTSim 3's lumped cabin is the
same family)::

    C_cab dT_cab/dt = UA_cab (T_amb - T_cab) + Q_solar + Q_int + Q_cabin

The controller asks for the heat that holds the cabin against its losses and closes the gap
to the set point with a time constant ``tau``::

    Q = UA_cab (T_cab - T_amb) - Q_solar - Q_int + C_cab/tau (T_set - T_cab)

so that, unsaturated, ``dT_cab/dt = (T_set - T_cab)/tau``. ``Q > 0`` is heat from the heater,
which delivers ``Q_h = min(Q/(1 - f), Q_h,max)``: a share ``f`` (``hvac.heater_to_pack_fraction``)
goes into the pack through the coolant loop (the BMW i3), ``(1 - f) Q_h`` into the cabin.
``Q < 0`` is heat the A/C removes, ``Q_c = min(-Q, Q_c,max)``. Electrical power drawn from the
pack: ``Q_h/COP_h(T_amb) + Q_c/COP_c(T_amb)``, each COP a line in the ambient
(:func:`cop`). The coefficients are evaluated at the start of a step and held over it; the
cabin temperature then moves by the exact step of ``dT/dt = tau_c - eta_c T`` (the pack's
Eq. 16).

The compiled engine computes the same in :func:`evtherm.engine.step.cabin_terms` (held equal
to :func:`controller` by ``tests/test_cabin.py``). With the heater's coolant loop
(:func:`loop_controller`, :func:`loop_step`) and with the cabin's interior mass
(:func:`nodes_controller`, :func:`nodes_step`: the cabin node is then the air, a third node
exchanges ``g (T_cab - T_int)`` with it) the nodes are stepped exactly with their inputs held.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike

from .params import HVAC_COP_AMBIENT_RANGE_C, HvacParams
from .thermal import exact_step

__all__ = [
    "ac_cop", "controller", "cop", "core_conductance", "exact_step", "heater_cop",
    "loop_controller", "loop_matrix", "loop_step", "nodes_controller", "nodes_matrix", "nodes_step",
]  # fmt: skip


def cop(ambient_C: ArrayLike, cop_ref: float, cop_per_K: float, reference_C: float) -> np.ndarray:
    """``cop_ref + cop_per_K (T - T_ref)`` at the ambient clamped to -40..60 C [-]."""
    low, high = HVAC_COP_AMBIENT_RANGE_C
    t = np.clip(np.asarray(ambient_C, dtype=float), low, high)
    return cop_ref + cop_per_K * (t - reference_C)


def heater_cop(hvac: HvacParams, ambient_C: ArrayLike) -> np.ndarray:
    """The heater's COP against the ambient (a PTC heater: 1)."""
    return cop(ambient_C, hvac.heater_cop_at_0C, hvac.heater_cop_per_K, 0.0)


def ac_cop(hvac: HvacParams, ambient_C: ArrayLike) -> np.ndarray:
    """The A/C's COP against the ambient."""
    return cop(ambient_C, hvac.ac_cop_at_25C, hvac.ac_cop_per_K, 25.0)


def _demand_and_cooler(hvac: HvacParams, cabin: np.ndarray, ambient: np.ndarray, to_interior=0.0):
    """The cabin's heat demand ``Q = UA (T_cab - T_amb) - gains + C_cab/tau (T_set - T_cab)
    + g (T_cab - T_int)`` [W] (heating when positive; ``to_interior``, the loss to the interior
    mass, 0 without it) and the A/C's heat ``min(max(-Q, 0), Q_c,max)``: the one controller of
    :func:`controller`, :func:`loop_controller` and :func:`nodes_controller`."""
    want = (
        hvac.cabin_conductance_W_K * (cabin - ambient)
        - (hvac.solar_gain_W + hvac.internal_gain_W)
        + hvac.cabin_heat_capacity_J_K / hvac.control_time_constant_s * (hvac.setpoint_C - cabin)
        + to_interior
    )
    return want, np.minimum(np.maximum(-want, 0.0), hvac.ac_max_W)


def _per_heater_W(hvac: HvacParams) -> float:
    """Heater heat per W that stays in the car, ``1/(1 - f)`` (0 when all goes to the pack)."""
    f = hvac.heater_to_pack_fraction
    return 1.0 / (1.0 - f) if f < 1.0 else 0.0


def _direct_heater(hvac: HvacParams, want: np.ndarray) -> np.ndarray:
    """The heater without the loop: ``min(max(Q, 0)/(1 - f), Q_h,max)`` [W]."""
    return np.minimum(np.maximum(want, 0.0) * _per_heater_W(hvac), hvac.heater_max_W)


def core_conductance(hvac: HvacParams, want: ArrayLike) -> np.ndarray:
    """The heater core's conductance at the cabin's demand ``Q`` [W/K]: ``k + dk min(max(Q,
    0)/Q_h,max, 1)`` (``hvac.blower_conductance_W_K`` ``dk``, an automatic blower moving more
    air at a higher demand; ``k`` alone with ``dk = 0`` or no heater)."""
    q = np.maximum(np.asarray(want, dtype=float), 0.0)
    dk, q_max = hvac.blower_conductance_W_K, hvac.heater_max_W
    if dk == 0.0 or q_max <= 0.0:
        return np.full_like(q, hvac.heater_core_conductance_W_K)
    return hvac.heater_core_conductance_W_K + dk * np.minimum(q / q_max, 1.0)


def _loop_heater(hvac: HvacParams, want, cabin, loop):
    """``(supply_C, core_W, heater_W)`` with the loop: the supply temperature of the demand
    ``min(T_cab + max(Q, 0)/k, T_sup,max)``, the core's heat into the cabin ``k (T_loop -
    T_cab)`` and the heater tracking the supply while ``Q > 0``. The automatic blower raises the
    core's conductance with the demand, ``k = k_core + dk min(max(Q, 0)/Q_h,max, 1)``
    (:func:`core_conductance`)."""
    c_loop = hvac.loop_heat_capacity_J_K
    k = core_conductance(hvac, want)
    supply = np.minimum(cabin + np.maximum(want, 0.0) / k, hvac.loop_supply_max_C)
    core = k * (loop - cabin)
    ask = core + c_loop / hvac.loop_time_constant_s * (supply - loop)
    heater = np.where(want > 0.0, np.minimum(np.maximum(ask, 0.0) * _per_heater_W(hvac),
                                             hvac.heater_max_W), 0.0)  # fmt: skip
    return supply, core, heater


def controller(hvac: HvacParams, cabin_C: ArrayLike, ambient_C: ArrayLike) -> dict:
    """The climate control at a cabin and ambient temperature (arrays broadcast).

    Returns
    -------
    dict
        ``heater_W`` (heat from the heater), ``cooler_W`` (heat the A/C removes),
        ``electrical_W`` (drawn from the pack), ``to_pack_W``, ``to_cabin_W`` (net heat into
        the cabin) and ``tau_K_s``, ``eta_per_s``: the coefficients of
        ``dT_cab/dt = tau - eta T_cab``.
    """
    cabin = np.asarray(cabin_C, dtype=float)
    ambient = np.asarray(ambient_C, dtype=float)
    ua, c_cab = hvac.cabin_conductance_W_K, hvac.cabin_heat_capacity_J_K
    gains = hvac.solar_gain_W + hvac.internal_gain_W
    f = hvac.heater_to_pack_fraction
    want, cooler = _demand_and_cooler(hvac, cabin, ambient)
    heater = _direct_heater(hvac, want)
    electrical = heater / heater_cop(hvac, ambient) + cooler / ac_cop(hvac, ambient)
    to_cabin = (1.0 - f) * heater - cooler
    return {
        "heater_W": heater,
        "cooler_W": cooler,
        "electrical_W": electrical,
        "to_pack_W": f * heater,
        "to_cabin_W": to_cabin,
        "tau_K_s": (ua * ambient + gains + to_cabin) / c_cab,
        "eta_per_s": np.full_like(cabin, ua / c_cab),
    }


def loop_matrix(hvac: HvacParams) -> np.ndarray:
    """``A`` of the two nodes (cabin, heater loop), ``dx/dt = A x + b``: ``[[-(UA + k)/C_cab,
    k/C_cab], [k/C_loop, -k/C_loop]]`` [1/s]."""
    ua, k = hvac.cabin_conductance_W_K, hvac.heater_core_conductance_W_K
    c_cab, c_loop = hvac.cabin_heat_capacity_J_K, hvac.loop_heat_capacity_J_K
    return np.array([[-(ua + k) / c_cab, k / c_cab], [k / c_loop, -k / c_loop]])


def loop_controller(
    hvac: HvacParams, cabin_C: ArrayLike, loop_C: ArrayLike, ambient_C: ArrayLike
) -> dict:
    """The climate control with the heater's coolant loop (``hvac.heater_loop = 1``).

    The cabin's demand ``Q`` and the A/C as :func:`controller`; while ``Q > 0`` the heater
    tracks the supply temperature ``T_sup = min(T_cab + Q/k, T_sup,max)``:
    ``Q_h = min(max(k (T_loop - T_cab) + C_loop/tau_loop (T_sup - T_loop), 0)/(1 - f),
    Q_h,max)``. Returns ``heater_W``, ``cooler_W``, ``electrical_W``, ``to_pack_W``,
    ``supply_C``, ``core_W`` (heat from the loop into the cabin) and the rates
    ``rate_cabin_K_s``, ``rate_loop_K_s`` of the two nodes. The compiled engine computes the
    same in :func:`evtherm.engine.step.loop_terms`.
    """
    cabin = np.asarray(cabin_C, dtype=float)
    loop = np.asarray(loop_C, dtype=float)
    ambient = np.asarray(ambient_C, dtype=float)
    ua, c_cab = hvac.cabin_conductance_W_K, hvac.cabin_heat_capacity_J_K
    c_loop = hvac.loop_heat_capacity_J_K
    gains = hvac.solar_gain_W + hvac.internal_gain_W
    f = hvac.heater_to_pack_fraction
    want, cooler = _demand_and_cooler(hvac, cabin, ambient)
    supply, core, heater = _loop_heater(hvac, want, cabin, loop)
    electrical = cooler / ac_cop(hvac, ambient) + heater / heater_cop(hvac, ambient)
    return {
        "heater_W": heater,
        "cooler_W": cooler,
        "electrical_W": electrical,
        "to_pack_W": heater * f,
        "supply_C": supply,
        "core_W": core,
        "rate_cabin_K_s": (ua * (ambient - cabin) + gains + core - cooler) / c_cab,
        "rate_loop_K_s": ((1.0 - f) * heater - core) / c_loop,
    }


def loop_step(
    hvac: HvacParams, cabin_C: float, loop_C: float, rates: ArrayLike, dt: float,
    exact: bool = True,
) -> np.ndarray:  # fmt: skip
    """The two nodes after ``dt`` with their inputs held: ``x + dt phi(A dt) r``,
    ``phi(M) = (e^M - I) M^-1`` through the eigenvectors of ``A`` (:func:`loop_matrix`),
    ``r = (dT_cab/dt, dT_loop/dt)`` at the start; explicit Euler ``x + dt r`` when ``exact`` is
    False. The compiled engine: :func:`evtherm.engine.step.loop_phi` and ``loop_step``."""
    x = np.array([cabin_C, loop_C], dtype=float)
    r = np.asarray(rates, dtype=float)
    if not exact:
        return x + dt * r
    values, vectors = np.linalg.eig(loop_matrix(hvac) * dt)
    weights = np.expm1(values) / values
    phi = (vectors * weights) @ np.linalg.inv(vectors)
    return x + dt * (phi @ r).real


def nodes_matrix(hvac: HvacParams) -> np.ndarray:
    """``A`` of the three nodes (air, interior, loop), ``dx/dt = A x + b``, with the cabin's
    interior mass on: ``[[-(UA + g + k)/C_cab, g/C_cab, k/C_cab], [g/C_int, -g/C_int, 0],
    [k/C_loop, 0, -k/C_loop]]`` [1/s], ``k = 0`` without the heater loop."""
    ua, g = hvac.cabin_conductance_W_K, hvac.interior_conductance_W_K
    k = hvac.heater_core_conductance_W_K if hvac.heater_loop else 0.0
    c_cab, c_int = hvac.cabin_heat_capacity_J_K, hvac.interior_heat_capacity_J_K
    c_loop = hvac.loop_heat_capacity_J_K
    return np.array([
        [-(ua + g + k) / c_cab, g / c_cab, k / c_cab],
        [g / c_int, -g / c_int, 0.0],
        [k / c_loop, 0.0, -k / c_loop],
    ])  # fmt: skip


def nodes_controller(
    hvac: HvacParams, cabin_C: ArrayLike, interior_C: ArrayLike, loop_C: ArrayLike,
    ambient_C: ArrayLike,
) -> dict:  # fmt: skip
    """The climate control with the cabin's interior mass (``hvac.interior_*`` > 0).

    The cabin node is the air; the demand holds it against its losses to the ambient and to
    the interior, ``Q = UA (T_cab - T_amb) + g (T_cab - T_int) - gains + C_cab/tau (T_set -
    T_cab)``; the heater is :func:`controller`'s without the loop (heat into the air) and
    :func:`loop_controller`'s with it (``loop_C`` is ignored without the loop). Returns
    ``heater_W``, ``cooler_W``, ``electrical_W``, ``to_pack_W``, ``to_interior_W`` and the
    rates ``rate_cabin_K_s``, ``rate_interior_K_s``, ``rate_loop_K_s`` (0 without the loop).
    The compiled engine: :func:`evtherm.engine.step.nodes_terms`.
    """
    cabin = np.asarray(cabin_C, dtype=float)
    interior = np.asarray(interior_C, dtype=float)
    ambient = np.asarray(ambient_C, dtype=float)
    ua, c_cab = hvac.cabin_conductance_W_K, hvac.cabin_heat_capacity_J_K
    g, c_int = hvac.interior_conductance_W_K, hvac.interior_heat_capacity_J_K
    gains = hvac.solar_gain_W + hvac.internal_gain_W
    f = hvac.heater_to_pack_fraction
    to_interior = g * (cabin - interior)
    want, cooler = _demand_and_cooler(hvac, cabin, ambient, to_interior)
    if hvac.heater_loop:
        loop = np.asarray(loop_C, dtype=float)
        _, core, heater = _loop_heater(hvac, want, cabin, loop)
        into_air = core
        rate_loop = ((1.0 - f) * heater - core) / hvac.loop_heat_capacity_J_K
    else:
        heater = _direct_heater(hvac, want)
        into_air = (1.0 - f) * heater
        rate_loop = np.zeros_like(cabin)
    electrical = cooler / ac_cop(hvac, ambient) + heater / heater_cop(hvac, ambient)
    return {
        "heater_W": heater,
        "cooler_W": cooler,
        "electrical_W": electrical,
        "to_pack_W": heater * f,
        "to_interior_W": to_interior,
        "rate_cabin_K_s": (ua * (ambient - cabin) + gains - to_interior + into_air - cooler)
        / c_cab,
        "rate_interior_K_s": to_interior / c_int,
        "rate_loop_K_s": rate_loop,
    }


def nodes_step(
    hvac: HvacParams, state: ArrayLike, rates: ArrayLike, dt: float, exact: bool = True
) -> np.ndarray:
    """The three nodes ``(air, interior, loop)`` after ``dt`` with their inputs held:
    ``x + dt phi(A dt) r`` (:func:`nodes_matrix`), through the eigenvectors of the symmetric
    ``C^(1/2) A C^(-1/2)`` (``A = C^-1 G`` with the conductance matrix ``G`` symmetric);
    explicit Euler ``x + dt r`` when ``exact`` is False. The compiled engine: its
    :func:`~evtherm.engine.step.nodes_phi` (scaling and squaring) and ``nodes_step``."""
    x = np.asarray(state, dtype=float)
    r = np.asarray(rates, dtype=float)
    if not exact:
        return x + dt * r
    root = np.sqrt([hvac.cabin_heat_capacity_J_K, hvac.interior_heat_capacity_J_K,
                    hvac.loop_heat_capacity_J_K])  # fmt: skip
    sym = nodes_matrix(hvac) * dt * root[:, None] / root[None, :]
    values, vectors = np.linalg.eigh(0.5 * (sym + sym.T))
    small = np.abs(values) < 1e-6
    safe = np.where(small, 1.0, values)
    weights = np.where(small, 1.0 + values / 2.0 + values**2 / 6.0, np.expm1(safe) / safe)
    phi_sym = (vectors * weights) @ vectors.T
    phi = phi_sym / root[:, None] * root[None, :]
    return x + dt * (phi @ r)


def preconditioned_loop_C(hvac: HvacParams, ambient_C: float) -> float:
    """The heater loop's temperature [C] of a car held at its set point (pre-conditioned): the
    supply that carries the cabin's losses at ``T_set``,
    ``min(T_set + max(UA (T_set - T_amb) - gains, 0)/k, T_sup,max)`` (``k`` of
    :func:`core_conductance` at that demand; the cabin and the loop
    at rest there when the supply is below its maximum)."""
    losses = (
        hvac.cabin_conductance_W_K * (hvac.setpoint_C - ambient_C)
        - hvac.solar_gain_W
        - hvac.internal_gain_W
    )
    supply = hvac.setpoint_C + max(losses, 0.0) / float(core_conductance(hvac, losses))
    return float(min(supply, hvac.loop_supply_max_C))

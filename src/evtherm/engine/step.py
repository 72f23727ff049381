"""The physics of one time step, written once: small functions on scalars.

Every run of the engine (:mod:`.loop` one run, :mod:`.lanes` many runs in lock-step,
:mod:`.online` one sample at a time, and the identification's temperature kernel) computes a
step with these functions and nothing else. :mod:`.compile` compiles them with ``numba.njit``
(called from the one run, the online step and the identification; ``inline="always"`` into the
lock-step lanes, whose loop vectorises only through inlined code); without numba (or in a
process that has not imported it) they run as plain Python, the same source and the same
arithmetic.

They are written branch-free where a lock-step caller needs it: each alternative is computed
and then selected (``a if cond else b`` on values LLVM turns into a select), and a division
that a not-selected alternative would make by zero is guarded, so that the plain-Python run
raises nothing the compiled one would not. The documented NumPy functions
(:mod:`evtherm.vehicle`, :mod:`evtherm.powertrain`, :mod:`evtherm.battery`,
:mod:`evtherm.thermal`) compute the same equations on arrays; ``tests/test_engine_step.py``
holds the two equal on random states.

Time discretisation (``../shared/docs/model-notes.md``, Conventions): inputs are held over each
interval from its left sample; row ``j`` holds the state at ``t_j`` and the current, voltage
and power computed from the inputs and state at ``t_j``, which act over ``[t_j, t_{j+1})``.

Per row (:func:`row`), with the state at ``t_j`` known:

1. thermostat mode from ``T_j`` and the previous mode (hysteresis), BTMS terms;
2. traction force (Eq. 9, 10 or the road-load form) and electrical demand ``V*F/eps`` (Eq. 8,
   12, 13) plus the auxiliary and BTMS power;
3. current: measured, or the physical root of ``(U_oc - R*i)*(i - i_0) = P`` (Eq. 11 when
   ``R = 0``); a demand above ``(U_oc - R*i_0)^2/(4R)`` is infeasible; the constant-voltage
   clip of a CC-CV charge; terminal voltage ``U = U_oc - R*i``;
4. heat coefficients tau, eta (Eq. 5, 6 plus BTMS terms).

Then :func:`advance` moves the state over the step: temperature by the exact step (Eq. 16) or
explicit Euler (Eq. 17), charge, energy (Eq. 18, 19) and SOC (Eq. 21, corrected).

To add a per-step coefficient (a resistance that depends on T and SOC, a loss term...): compute
it in :func:`row` from the state and the run constants, add its parameters as slots in
:mod:`.layout` and, if it is a per-run constant, in :func:`run_constants`.
"""

from __future__ import annotations

import math

from ..constants import (
    AIR_GAS_CONSTANT_J_KG_K,
    BAROMETRIC_EXPONENT,
    BAROMETRIC_K_PER_M,
    GAS_CONSTANT_J_MOL_K,
    KELVIN_OFFSET,
    PHI_SERIES_LIMIT,
    SEA_LEVEL_PRESSURE_PA,
    SECONDS_PER_HOUR,
)
from .layout import (
    K_A11,
    K_A12,
    K_A21,
    K_A22,
    K_AC_COP,
    K_AC_COP_SLOPE,
    K_AC_MAX,
    K_ACCESSORY_W,
    K_AIR_DENSITY,
    K_AIR_FROM_AMBIENT,
    K_BLOWER_PER_W,
    K_BLOWER_UA,
    K_CAB_C_OVER_TAU,
    K_CAB_GAINS,
    K_CAB_INITIAL,
    K_CAB_SETPOINT,
    K_CAB_SHARE,
    K_CAB_UA,
    K_CABIN,
    K_CHARGE_COLD,
    K_CHARGE_LADDER,
    K_CHARGE_LOW_COLD,
    K_CHARGE_LOW_TAPER,
    K_CHARGE_LOW_WARM,
    K_CHARGE_TAPER,
    K_CHARGE_W,
    K_COOL_ELEC,
    K_COOL_OFF,
    K_COOL_ON,
    K_COOL_W,
    K_CORE_UA,
    K_CUTOFF_V,
    K_DET_A,
    K_DISCHARGE_COLD,
    K_DISCHARGE_FLOOR,
    K_DISCHARGE_LADDER,
    K_DISCHARGE_LOW_FLOOR_COLD,
    K_DISCHARGE_LOW_FLOOR_WARM,
    K_DISCHARGE_LOW_FULL_COLD,
    K_DISCHARGE_LOW_FULL_WARM,
    K_DISCHARGE_TAPER,
    K_DISCHARGE_W,
    K_DRAG,
    K_EA_OVER_RG,
    K_ENTROPIC,
    K_ENTROPIC_OFFSET,
    K_HALF_CDA,
    K_HEAT_ELEC,
    K_HEAT_OFF,
    K_HEAT_ON,
    K_HEAT_W,
    K_HEATER_COP,
    K_HEATER_COP_SLOPE,
    K_HEATER_MAX,
    K_I0,
    K_I_CUTOFF,
    K_INERTIA,
    K_INT_INITIAL,
    K_INT_UA,
    K_INTERIOR,
    K_INV_AIR_DENSITY,
    K_INV_C_CAB,
    K_INV_C_INT,
    K_INV_C_LOOP,
    K_INV_C_THERM,
    K_INV_CAB_SHARE,
    K_INV_CORE_UA,
    K_INV_EFF_DRIVE,
    K_INV_EFF_REGEN,
    K_INV_T_REF,
    K_LIMIT_COLD,
    K_LIMIT_WARM,
    K_LOAD_A,
    K_LOAD_B,
    K_LOAD_C,
    K_LOOP,
    K_LOOP_C_OVER_TAU,
    K_LOOP_INITIAL,
    K_LOSS_C0,
    K_LOSS_C1,
    K_LOSS_C2,
    K_N_AA,
    K_N_AI,
    K_N_AL,
    K_N_IA,
    K_N_LA,
    K_N_LL,
    K_OCV_SLOPE,
    K_PRESSURE,
    K_Q0,
    K_R_BATT,
    K_R_HEAT,
    K_RESPONSIVE,
    K_ROAD,
    K_ROLLING,
    K_ROLLING_PER_K,
    K_ROLLING_REF_C,
    K_RSOC_F0,
    K_RSOC_ON,
    K_RSOC_S0,
    K_RSOC_X0,
    K_SOC_FLOOR,
    K_SOC_PER_AS,
    K_SOC_TARGET,
    K_SUPPLY_MAX,
    K_T_REF,
    K_TO_PACK,
    K_UA,
    K_UA_COOL,
    K_UA_COOL_SINK,
    K_V_MAX,
    K_WEIGHT,
    LIMIT_LADDER,
    LIMIT_NONE,
    LIMIT_REGEN,
    LIMIT_TRACE_MISS,
    MODE_COOL,
    MODE_HEAT,
    MODE_OFF,
    P_AC_COP,
    P_AC_COP_SLOPE,
    P_AC_MAX,
    P_ACTIVATION_ENERGY,
    P_BLOWER_UA,
    P_C_THERM,
    P_CAB_C,
    P_CAB_INITIAL,
    P_CAB_INTERNAL,
    P_CAB_SETPOINT,
    P_CAB_SOLAR,
    P_CAB_TAU,
    P_CAB_UA,
    P_CAPACITY_AH,
    P_CHARGE_COLD_FRACTION,
    P_CHARGE_LIMIT_W,
    P_CHARGE_TAPER,
    P_COOL_OFF,
    P_COOL_ON,
    P_COOL_W,
    P_COP_COOL,
    P_COP_HEAT,
    P_CORE_UA,
    P_CUTOFF_V,
    P_DISCHARGE_COLD_FRACTION,
    P_DISCHARGE_FLOOR_FRACTION,
    P_DISCHARGE_LIMIT_W,
    P_DISCHARGE_TAPER,
    P_ENTROPIC,
    P_HEAT_OFF,
    P_HEAT_ON,
    P_HEAT_W,
    P_HEATER_COP,
    P_HEATER_COP_SLOPE,
    P_HEATER_MAX,
    P_HVAC_ENABLED,
    P_I_CUTOFF,
    P_INT_C,
    P_INT_INITIAL,
    P_INT_UA,
    P_LIMIT_COLD,
    P_LIMIT_WARM,
    P_LOOP_C,
    P_LOOP_INITIAL,
    P_LOOP_ON,
    P_LOOP_TAU,
    P_OCV_SHIFT,
    P_Q0,
    P_R_BATTERY,
    P_R_THERMAL,
    P_RSOC_F0,
    P_RSOC_ON,
    P_RSOC_X0,
    P_SOC_FLOOR,
    P_SOC_TARGET,
    P_SUPPLY_MAX,
    P_T_COOLANT,
    P_T_REF,
    P_TO_PACK,
    P_UA,
    P_UA_COOL,
    P_V_MAX,
    RSOC_POINTS,
    V_ACCESSORY_W,
    V_AIR_DENSITY,
    V_AIR_FROM_AMBIENT,
    V_AUX_CURRENT_A,
    V_DRAG_COEFFICIENT,
    V_EFFICIENCY_DRIVE,
    V_EFFICIENCY_REGEN,
    V_ELEVATION_M,
    V_FRONTAL_AREA_M2,
    V_GRAVITY,
    V_LOSS_LINEAR,
    V_LOSS_NOLOAD_W,
    V_LOSS_QUADRATIC,
    V_MASS_KG,
    V_ROAD_LOAD,
    V_ROAD_LOAD_A,
    V_ROAD_LOAD_B,
    V_ROAD_LOAD_C,
    V_ROLLING_PER_K,
    V_ROLLING_REF_C,
    V_ROLLING_RESISTANCE,
    V_ROTATING_MASS_FACTOR,
)

HOURS_PER_SECOND = 1.0 / SECONDS_PER_HOUR
KM_PER_M = 1.0 / 1000.0

#: The functions :mod:`.compile` compiles for the kernels (see the module's docstring).
STEP_FUNCTIONS = (
    "min_of", "max_of", "phi_series", "phi", "temperature_step", "segment_index", "interp_segment",
    "interp_offset", "table_position", "table_segment", "in_segment", "thermostat", "btms_terms",
    "traction_force", "traction_power",
    "battery_demand", "solve_current", "cv_clip", "terminal_voltage", "heat_coefficients",
    "run_constants", "row", "row_at", "ambient_terms", "row_demand", "row_limits", "row_finish",
    "advance",
    "distance_step", "motion_row",
    # responses to temperature and load (issue 11)
    "exp_small", "two_to", "resistance_factor", "soc_knot", "soc_factor", "soc_segment",
    "soc_factor_segment", "ocv_at_temperature", "pressure_at_elevation", "air_density",
    "rolling_factor", "drive_power", "derating", "charge_limit", "discharge_limit",
    "current_at_power", "limit_current", "within_limits", "limit_bounds", "limit_ladder",
    "ladder_level", "within_limit_bounds",
    "below_cutoff", "responsive_terms",
    # the cabin and its climate control (issue 12)
    "hvac_cop", "cabin_terms", "cabin_eta", "cabin_phi", "cabin_step",
    "cabin_demand", "heater_direct", "loop_heater", "hvac_power", "loop_terms", "loop_phi",
    "loop_step",
    "nodes_terms", "mul3", "nodes_phi", "nodes_step",
)  # fmt: skip
#: ``nodes_phi``: the scaled matrix's norm bound and the Taylor terms of ``phi`` at it (the
#: remainder ``0.25**13/14!`` is 2e-19 of ``phi``).
NODES_SCALED_NORM = 0.25
NODES_TAYLOR_TERMS = 12
#: Ambient range over which the COP lines are evaluated [C] (params.HVAC_COP_AMBIENT_RANGE_C).
COP_AMBIENT_LOW_C = -40.0
COP_AMBIENT_HIGH_C = 60.0


# --------------------------------------------------------------------------------------------
# Selects
# --------------------------------------------------------------------------------------------
def min_of(a, b):
    """``min(a, b)`` of Python (``a`` unless ``b < a``) as one select. numba's ``min`` of a
    value and a constant kept the lock-step loop over lanes from vectorising."""
    return b if b < a else a


def max_of(a, b):
    """``max(a, b)`` of Python (``a`` unless ``b > a``) as one select (see :func:`min_of`)."""
    return b if b > a else a


# --------------------------------------------------------------------------------------------
# Thermal step (Eq. 16, 17)
# --------------------------------------------------------------------------------------------
def phi_series(x):
    """The Taylor series of ``expm1(x)/x`` through ``x^9/10!`` (Estrin's scheme).

    Below ``|x| < PHI_SERIES_LIMIT = 0.05`` its truncation error is below ``x^10/11! < 3e-21``
    relative: as accurate as ``expm1(x)/x`` and several times faster (and it vectorises).
    Estrin's scheme (pairs of terms, then powers ``x^2, x^4, x^8``) instead of Horner's: four
    dependent multiply-adds instead of nine, which matters because the series lies on the
    step's chain from the current to the next temperature. Works on floats and on NumPy
    arrays alike.
    """
    x2 = x * x
    x4 = x2 * x2
    a0 = 1.0 + x * 0.5
    a1 = 1.0 / 6.0 + x * (1.0 / 24.0)
    a2 = 1.0 / 120.0 + x * (1.0 / 720.0)
    a3 = 1.0 / 5040.0 + x * (1.0 / 40320.0)
    a4 = 1.0 / 362880.0 + x * (1.0 / 3628800.0)
    b0 = a0 + x2 * a1
    b1 = a2 + x2 * a3
    return (b0 + x4 * b1) + (x4 * x4) * a4


def phi(x: float) -> float:
    """``expm1(x)/x``, continuous at 0: the series below ``PHI_SERIES_LIMIT``, else expm1."""
    if abs(x) < PHI_SERIES_LIMIT:
        return phi_series(x)
    return math.expm1(x) / x


def temperature_step(temperature: float, tau: float, eta: float, dt: float, phi_value: float):
    """``T + (tau - eta*T)*dt*phi``: the exact step (Eq. 16) with ``phi = phi(-eta*dt)``,
    explicit Euler (Eq. 17, corrected) with ``phi = 1`` (``x*1.0`` is ``x`` to the bit)."""
    return temperature + (tau - eta * temperature) * dt * phi_value


def heat_coefficients(
    current: float,
    ua_total: float,
    ua_temp_sum: float,
    btms_heat: float,
    r_heat: float,
    entropic: float,
    entropic_offset: float,
    q0: float,
    inv_c_therm: float,
):
    """``(tau [K/s], eta [1/s])`` of ``dT/dt = tau - eta*T`` (Eq. 5, 6 plus BTMS terms).

    ``ua_temp_sum = UA*T_amb (+ UA_cool*T_coolant)``, ``entropic_offset = C_entrop*273`` and
    ``inv_c_therm = 1/C_therm``.
    """
    heat_input = r_heat * current * current + entropic_offset * current + ua_temp_sum - q0
    tau = (heat_input + btms_heat) * inv_c_therm
    eta = (ua_total - entropic * current) * inv_c_therm
    return tau, eta


# --------------------------------------------------------------------------------------------
# Open-circuit voltage: linear interpolation in a uniform SOC table
# --------------------------------------------------------------------------------------------
def segment_index(pos: float, n: int) -> int:
    """The table segment ``k <= pos < k + 1`` of an interior position (0 at and outside the
    ends, where :func:`interp_segment` takes the end values)."""
    return int(pos) if pos > 0.0 and pos < n - 1 else 0


def interp_segment(pos, pos_max, pos_k, first, last, value_k, value_k1):
    """Linear interpolation at ``pos`` in the segment ``[pos_k, pos_k + 1]``, clamped to the
    table's end values ``first`` (``pos <= 0``) and ``last`` (``pos >= pos_max``)."""
    inside = value_k + (value_k1 - value_k) * (pos - pos_k)
    return first if pos <= 0.0 else (last if pos >= pos_max else inside)


def interp_offset(tables, offset: int, n: int, soc_pct: float) -> float:
    """Linear interpolation in the uniform SOC table ``tables[offset : offset + n]``."""
    if n == 1:
        return tables[offset]
    pos = table_position(soc_pct, n)
    k, value_k, value_k1 = table_segment(tables, offset, n, pos)
    return interp_segment(
        pos, n - 1, k, tables[offset], tables[offset + n - 1], value_k, value_k1
    )  # fmt: skip


def table_position(soc_pct: float, n: int) -> float:
    """The position of ``soc_pct`` in a uniform SOC table of ``n > 1`` points (0 to n - 1):
    ``soc * ((n - 1)/100)``, one product on the chain from one SOC to the next (the scale, 10
    for the 1001 points of ``layout.OCV_TABLE_POINTS``, is the run's), where ``soc/100*(n - 1)``
    put a division on it (full histories of the paper's model on the preset curve 1.03-1.05x,
    docs/performance.md, "Session 6"). The lock-step lanes compute it alike."""
    return soc_pct * ((n - 1) / 100.0)


def table_segment(tables, offset: int, n: int, pos: float):
    """``(k, value_k, value_k1)``: the segment of :func:`segment_index` at ``pos`` (as a float)
    and the table's values at its two ends, for :func:`interp_segment`.

    A caller that walks the SOC (the one-run loop) keeps them while ``k <= pos < k + 1``
    (:func:`in_segment`), over which :func:`interp_segment` gives :func:`interp_offset`'s bits
    with them: inside the table ``segment_index`` is ``k`` there, at ``pos = 0`` the first
    value is taken either way, and ``pos >= n - 1`` (the last value) and NaN are in no kept
    segment and are looked up again."""
    k = segment_index(pos, n)
    return float(k), tables[offset + k], tables[offset + min(k + 1, n - 1)]


def in_segment(pos: float, k: float) -> bool:
    """True while ``pos`` stays in the kept segment ``k <= pos < k + 1`` (False for NaN)."""
    return pos >= k and pos < k + 1.0


# --------------------------------------------------------------------------------------------
# Thermostat and BTMS
# --------------------------------------------------------------------------------------------
def thermostat(mode, temperature, enable, heat_on, heat_off, cool_on, cool_off):
    """Thermostat mode at ``t_j`` from the temperature and the previous mode (hysteresis).

    A mode switches off past its off threshold; an idle thermostat allowed to run
    (``enable > 0``) starts heating below ``heat_on`` or cooling above ``cool_on``; with
    ``enable <= 0`` it is off.
    """
    turn_off = ((mode == MODE_HEAT) & (temperature >= heat_off)) | (
        (mode == MODE_COOL) & (temperature <= cool_off)
    )
    mode = MODE_OFF if turn_off else mode
    can_start = (mode == MODE_OFF) & (enable > 0.0)
    below_on = temperature < heat_on
    to_heat = can_start & below_on
    to_cool = can_start & (below_on ^ True) & (temperature > cool_on)
    mode = MODE_HEAT if to_heat else (MODE_COOL if to_cool else mode)
    return MODE_OFF if enable <= 0.0 else mode


def btms_terms(mode, ambient, ua, heat_w, heat_elec_w, cool_w, cool_elec_w, ua_cool, ua_cool_sink):
    """``(btms_heat_W, btms_elec_W, ua_total_W_K, ua_temp_sum_W)`` for a thermostat mode.

    ``heat_elec_w``, ``cool_elec_w`` are the electrical powers (thermal power / COP) and
    ``ua_cool_sink`` is ``ua_cool * T_coolant``, all per-run constants.
    """
    heating = mode == MODE_HEAT
    cooling = mode == MODE_COOL
    minus_cool_w = -cool_w
    btms_heat = heat_w if heating else (minus_cool_w if cooling else 0.0)
    btms_elec = heat_elec_w if heating else (cool_elec_w if cooling else 0.0)
    ua_air = ua * ambient
    ua_with_cool = ua + ua_cool
    ua_air_sink = ua_air + ua_cool_sink
    ua_total = ua_with_cool if cooling else ua
    ua_temp_sum = ua_air_sink if cooling else ua_air
    return btms_heat, btms_elec, ua_total, ua_temp_sum


# --------------------------------------------------------------------------------------------
# Vehicle and powertrain (Eq. 8-13)
# --------------------------------------------------------------------------------------------
def traction_force(
    speed, accel, sin_grade, cos_grade, wind, road_load, inertia_mass, weight, rolling_weight,
    drag_factor, load_a, load_b, load_c,
):  # fmt: skip
    """Traction force [N] (Eq. 9, 10, or the road-load form), in the operation order of
    :func:`evtherm.vehicle.traction_force` / :func:`evtherm.vehicle.road_load_force`.

    ``inertia_mass = k*M``, ``weight = M*g``, ``rolling_weight = M*g*mu`` and
    ``drag_factor = 0.5*C_D*A_f*rho`` are per-run constants (:func:`run_constants`).
    """
    relative_air_speed = speed + wind
    moving = speed > 0.0
    inertia_N = inertia_mass * accel
    grade_N = weight * sin_grade
    rolling_all_N = rolling_weight * cos_grade
    rolling_N = rolling_all_N if moving else 0.0
    drag_N = drag_factor * relative_air_speed * abs(relative_air_speed)
    physical_N = inertia_N + grade_N + rolling_N + drag_N
    constant_N = load_a if moving else 0.0
    road_N = (
        constant_N
        + load_b * speed
        + load_c * relative_air_speed * abs(relative_air_speed)
        + inertia_N
        + grade_N
    )
    return road_N if road_load else physical_N


def traction_power(force, speed, inv_eff_drive, inv_eff_regen):
    """Electrical traction power ``V*F/eps`` [W], eps by the sign of F (Eq. 8, 12, 13)."""
    efficiency = inv_eff_drive if force > 0.0 else inv_eff_regen
    return force * speed * efficiency


def battery_demand(traction, extra, btms_elec):
    """Power asked of the pack beyond ``i_0``: traction, extra loads (HVAC...), BTMS [W]."""
    return (traction + extra) + btms_elec


# --------------------------------------------------------------------------------------------
# Battery current and voltage
# --------------------------------------------------------------------------------------------
def solve_current(u_oc, i0, power, r_batt, resistive):
    """``(current_A, feasible)``: the physical root of ``(U_oc - R*i)*(i - i_0) = P``.

    ``R = 0``: ``i = i_0 + P/U_oc`` (Eq. 11). An infeasible demand
    (``P > (U_oc - R*i_0)^2/(4R)``) gives the current of the maximum-power point. With
    ``resistive`` False the caller knows ``R = 0`` (Eq. 11 only).
    """
    u_eff = u_oc - r_batt * i0
    if not resistive:
        return i0 + power / u_eff, True
    # the root of (u_eff - R*x)*x = P in x = i - i0 (the peak u_eff/(2R) when infeasible)
    current = i0 + current_at_power(power, u_eff, r_batt)
    feasible = (r_batt == 0.0) | ((u_eff * u_eff - 4.0 * r_batt * power < 0.0) ^ True)
    return current, feasible


def cv_clip(current, u_oc, r_batt, v_max):
    """``(current, cv_phase)``: the constant-voltage phase of a CC-CV charge.

    While charging (``i < 0``) with ``R > 0`` the terminal voltage ``U_oc - R*i`` is held at
    ``v_max``: ``i = (U_oc - v_max)/R``, never a discharge (a pack above the cap gets 0).
    """
    cv_phase = (current < 0.0) & (r_batt > 0.0) & (u_oc - r_batt * current > v_max)
    r_safe = r_batt if r_batt > 0.0 else 1.0
    current_cv = min_of((u_oc - v_max) / r_safe, 0.0)
    return (current_cv if cv_phase else current), cv_phase


def terminal_voltage(u_oc, r_batt, current):
    """Terminal voltage ``U = U_oc - R*i`` [V]."""
    return u_oc - r_batt * current


# --------------------------------------------------------------------------------------------
# Responses to temperature and load (issue 11; model notes, "Beyond the paper")
# --------------------------------------------------------------------------------------------
#: ln 2 split for the range reduction of :func:`exp_small` (Cody and Waite): the high part has
#: few bits, so ``k*LN2_HI`` is exact for the k used here.
LN2_HI = 0.693145751953125
LN2_LO = 1.4286068203094173e-06
INV_LN2 = 1.4426950408889634
#: Adding and subtracting 1.5 * 2^52 rounds a float below 2^51 to the nearest integer.
ROUND_MAGIC = 6755399441055744.0
#: :func:`exp_small` clamps its argument to this [-]: exp(+-40) covers every Arrhenius factor
#: the parameter checks allow (E_a <= 100 kJ/mol, -80 to 150 C: |x| < 25).
EXP_SMALL_LIMIT = 40.0


def exp_small(x):
    """``exp(x)`` for ``|x| <= 40`` without a library call, so that the lanes vectorise it.

    Range reduction ``x = k*ln2 + r`` (``|r| <= ln2/2``), the Taylor series of ``exp(r)``
    through ``r^13/13!`` (truncation below ``(ln2/2)^14/14! < 5e-18`` relative) and the
    exact scale ``2^k`` (:func:`two_to`; a power of two multiplies exactly). The series by
    Estrin's scheme (pairs of terms combined with ``r^2, r^4, r^8``: four dependent
    multiply-adds instead of Horner's thirteen; the Arrhenius factor lies on the step's chain
    from one temperature to the next). Within a few ulp of ``numpy.exp``
    (``tests/test_engine_step.py``).
    """
    x = min_of(max_of(x, -EXP_SMALL_LIMIT), EXP_SMALL_LIMIT)
    k = (x * INV_LN2 + ROUND_MAGIC) - ROUND_MAGIC
    r = (x - k * LN2_HI) - k * LN2_LO
    r2 = r * r
    r4 = r2 * r2
    a0 = 1.0 + r
    a1 = 0.5 + r * (1.0 / 6.0)
    a2 = 1.0 / 24.0 + r * (1.0 / 120.0)
    a3 = 1.0 / 720.0 + r * (1.0 / 5040.0)
    a4 = 1.0 / 40320.0 + r * (1.0 / 362880.0)
    a5 = 1.0 / 3628800.0 + r * (1.0 / 39916800.0)
    a6 = 1.0 / 479001600.0 + r * (1.0 / 6227020800.0)
    b0 = a0 + r2 * a1
    b1 = a2 + r2 * a3
    b2 = a4 + r2 * a5
    p = (b0 + r4 * b1) + (r4 * r4) * (b2 + r4 * a6)
    # p * 2^k: 2^k exact (a power of two), so the product is the one rounding of p * 2^k
    return p * two_to(k)


def two_to(k):
    """``2^k`` [-] of an integer-valued float ``|k| <= 1022``, exactly (:func:`exp_small`'s
    scale). Plain Python: ``math.ldexp``; compiled (:mod:`.compile`): the exponent field
    ``k + 1023`` shifted into place, three integer instructions that vectorise, instead of a
    chain of compares and selects on the binary digits of ``k`` (which lay on the step's chain
    from one temperature to the next: docs/performance.md, "Session 5")."""
    return math.ldexp(1.0, int(k))


def resistance_factor(temperature_C, ea_over_rg_K, inv_reference_K):
    """Arrhenius factor ``exp(E_a/R_g*(1/T - 1/T_ref))`` of both resistances; exactly 1 when
    ``E_a = 0``. ``ea_over_rg_K = E_a/8.314`` [K], ``inv_reference_K = 1/(T_ref + 273)``.
    Twin: :func:`evtherm.battery.arrhenius_factor`."""
    kelvin = temperature_C + KELVIN_OFFSET
    safe = kelvin if kelvin > 0.0 else 1.0
    factor = exp_small(ea_over_rg_K * (1.0 / safe - inv_reference_K))
    return 1.0 if ea_over_rg_K == 0.0 else factor


def soc_knot(value, soc_pct, soc_k, factor_k, slope_k):
    """One point of :func:`soc_factor`: the line of the segment starting at ``soc_k`` when
    ``soc_pct >= soc_k``, else ``value`` (the lower segments' result), as one select."""
    inside = factor_k + slope_k * (soc_pct - soc_k)
    return inside if soc_pct >= soc_k else value


def soc_factor(c, stride, lane, soc_pct):
    """Relative resistance against SOC ``f_SOC`` [-] from the run constants
    (``battery.resistance_soc_factor``): linear between the table's points, the end values
    beyond them, exactly 1 with no table. A loop of ``RSOC_POINTS`` (a constant) fixed
    points: written out as twelve calls it made the row too large for LLVM to inline into the
    one-run loop, which then ran 2x slower with or without a table (UDDS kernel 212 against
    144 us, the paper's model 132 against 77 us; session 3); the lock-step lanes, which inline
    the row, take the loop unrolled and vectorise as before (18.4 against 16.7 M/s, load 4).
    Twin: :func:`evtherm.battery.soc_resistance_factor`."""
    x, f, g = K_RSOC_X0 * stride + lane, K_RSOC_F0 * stride + lane, K_RSOC_S0 * stride + lane
    value = c[f]
    for k in range(RSOC_POINTS):
        value = soc_knot(value, soc_pct, c[x + k * stride], c[f + k * stride], c[g + k * stride])
    return value if c[K_RSOC_ON * stride + lane] != 0.0 else 1.0


def soc_segment(c, stride, lane, soc_pct):
    """``(soc_k, factor_k, slope_k, low, high)``: the point of :func:`soc_factor` that decides
    its value at ``soc_pct`` and the SOC interval ``low <= soc < high`` over which it does.

    :func:`soc_factor` is the line of the last point ``k`` with ``soc >= soc_k`` (its first
    factor when there is none); that point stays the same while ``soc_k <= soc`` and ``soc``
    is below every later point (``high``, ``inf`` after the last point; ``low = -inf`` and
    ``high`` the lowest point when there is none). A run keeps it and evaluates
    :func:`soc_factor_segment` (one point instead of ``RSOC_POINTS``) until its SOC leaves the
    interval; NaN is in none (the segment is looked up again, and gives the first factor)."""
    x, f, g = K_RSOC_X0 * stride + lane, K_RSOC_F0 * stride + lane, K_RSOC_S0 * stride + lane
    point = -1
    soc_k, factor_k, slope_k, low = c[x], c[f], c[g], -math.inf
    for k in range(RSOC_POINTS):
        if soc_pct >= c[x + k * stride]:
            point = k
            soc_k, factor_k, slope_k = c[x + k * stride], c[f + k * stride], c[g + k * stride]
            low = soc_k
    high = math.inf
    for k in range(point + 1, RSOC_POINTS):
        high = min_of(high, c[x + k * stride])
    return soc_k, factor_k, slope_k, low, high


def soc_factor_segment(c, stride, lane, soc_pct, soc_k, factor_k, slope_k):
    """:func:`soc_factor` at ``soc_pct`` from the point :func:`soc_segment` gave for an SOC
    in the same interval: the same arithmetic (:func:`soc_knot`), so the same bits."""
    value = soc_knot(c[K_RSOC_F0 * stride + lane], soc_pct, soc_k, factor_k, slope_k)
    return value if c[K_RSOC_ON * stride + lane] != 0.0 else 1.0


def ocv_at_temperature(ocv_reference_V, temperature_C, slope_V_K, reference_C):
    """``U_oc(SOC, T_ref) + dU/dT*(T - T_ref)`` with ``dU/dT = -thermal.entropic_V_K`` (0 when
    the shift is off: ``x + 0.0`` is ``x``). Twin:
    :func:`evtherm.battery.open_circuit_voltage_at_temperature_V`."""
    return ocv_reference_V + slope_V_K * (temperature_C - reference_C)


def pressure_at_elevation(elevation_m):
    """Standard-atmosphere pressure ``101325*(1 - 2.25577e-5*h)**5.25588`` [Pa] (once per run).
    Twin: :func:`evtherm.vehicle.pressure_at_elevation_Pa`."""
    return SEA_LEVEL_PRESSURE_PA * (1.0 - BAROMETRIC_K_PER_M * elevation_m) ** BAROMETRIC_EXPONENT


def air_density(ambient_C, pressure_Pa):
    """``rho = p/(287.05*(T_amb + 273))`` [kg/m^3].

    Twin: :func:`evtherm.vehicle.air_density_kg_m3`."""
    return pressure_Pa / (AIR_GAS_CONSTANT_J_KG_K * (ambient_C + KELVIN_OFFSET))


def rolling_factor(ambient_C, per_K, reference_C):
    """Rolling resistance at the ambient relative to its value at the reference,
    ``max(0, 1 + per_K (T_ref - T_amb))``. Twin: :func:`evtherm.vehicle.rolling_temperature_factor`.
    """
    return max_of(0.0, 1.0 + per_K * (reference_C - ambient_C))


def drive_power(force, speed, inv_eff_drive, inv_eff_regen, loss_noload_W, loss_linear,
                loss_quadratic_per_W):  # fmt: skip
    """Battery-side drive power ``F*V/eps + c0 + c1*|F*V| + c2*(F*V)^2`` [W]: the paper's
    :func:`traction_power` plus the powertrain losses (0 when off: ``x + 0.0`` is ``x``).
    Twin: :func:`evtherm.powertrain.battery_power_W`."""
    traction = traction_power(force, speed, inv_eff_drive, inv_eff_regen)
    wheel = force * speed
    losses = loss_noload_W + loss_linear * abs(wheel) + loss_quadratic_per_W * wheel * wheel
    return traction + losses


def derating(temperature_C, cold_C, warm_C, cold_fraction):
    """Share of a BMS limit at T: ``cold_fraction`` at and below ``cold_C``, 1 at and above
    ``warm_C``, linear between. Twin: :func:`evtherm.bms.temperature_derating`."""
    span = warm_C - cold_C
    ramp = span > 0.0
    x_ramp = min_of(max_of((temperature_C - cold_C) / (span if ramp else 1.0), 0.0), 1.0)
    x_step = 1.0 if temperature_C >= warm_C else 0.0
    x = x_ramp if ramp else x_step
    return cold_fraction + (1.0 - cold_fraction) * x


def charge_limit(soc_pct, temperature_C, limit_W, taper_soc_pct, cold_C, warm_C, cold_fraction):
    """Charge (regen) power limit [W]: ``limit_W`` tapered to 0 at 100 % SOC from
    ``taper_soc_pct`` and derated cold; ``inf`` when ``limit_W = 0`` (no limit).
    Twin: :func:`evtherm.bms.charge_power_limit_W`."""
    span = 100.0 - taper_soc_pct
    ramp = span > 0.0
    s_ramp = min_of(max_of((100.0 - soc_pct) / (span if ramp else 1.0), 0.0), 1.0)
    s_step = 1.0 if soc_pct < 100.0 else 0.0
    share = s_ramp if ramp else s_step
    limit = limit_W * share * derating(temperature_C, cold_C, warm_C, cold_fraction)
    return limit if limit_W > 0.0 else math.inf


def discharge_limit(soc_pct, temperature_C, limit_W, taper_soc_pct, floor_pct, floor_fraction,
                    cold_C, warm_C, cold_fraction):  # fmt: skip
    """Discharge power limit [W]: tapered from ``taper_soc_pct`` to ``floor_fraction`` of it at
    the SOC floor and derated cold; ``inf`` when ``limit_W = 0``.

    Twin: :func:`evtherm.bms.discharge_power_limit_W`."""
    span = taper_soc_pct - floor_pct
    ramp = span > 0.0
    s_ramp = min_of(max_of((soc_pct - floor_pct) / (span if ramp else 1.0), 0.0), 1.0)
    s_step = 1.0 if soc_pct > floor_pct else 0.0
    share = floor_fraction + (1.0 - floor_fraction) * (s_ramp if ramp else s_step)
    limit = limit_W * share * derating(temperature_C, cold_C, warm_C, cold_fraction)
    return limit if limit_W > 0.0 else math.inf


def current_at_power(power_W, u_oc_V, resistance_ohm):
    """Physical root of ``(U_oc - R*i)*i = P`` [A]; ``U_oc/(2R)`` above the power maximum.
    Twin: :func:`evtherm.battery.current_for_power_A`."""
    disc = u_oc_V * u_oc_V - 4.0 * resistance_ohm * power_W
    negative = disc < 0.0
    root = math.sqrt(0.0 if negative else disc)
    no_r = resistance_ohm == 0.0
    r_safe = 1.0 if no_r else resistance_ohm
    # P/U_oc, U_oc/(2R) or 2P/(U_oc + root): one division (see solve_current)
    twice_power = 2.0 * power_W
    u_root = u_oc_V + root
    twice_r = 2.0 * r_safe
    num_r = u_oc_V if negative else twice_power
    den_r = twice_r if negative else u_root
    num = power_W if no_r else num_r
    den = u_oc_V if no_r else den_r
    return num / den


def limit_current(current, u_oc, r_batt, charge_W, discharge_W):
    """``(current, limit)``: the current within the BMS limits on the terminal power.

    ``U*i = (U_oc - R*i)*i`` rises with i up to the power maximum, so the limits are
    ``i >= i(-P_charge)`` and ``i <= i(P_discharge)`` (:func:`current_at_power`); ``inf``: no
    limit. ``limit`` is ``LIMIT_REGEN`` when the charge limit cut the current (friction brakes
    take the rest), ``LIMIT_TRACE_MISS`` when the discharge limit did, else ``LIMIT_NONE``.
    Twin: :func:`evtherm.bms.limit_current`.
    """
    has_charge = charge_W < math.inf
    has_discharge = discharge_W < math.inf
    i_min = current_at_power(-(charge_W if has_charge else 0.0), u_oc, r_batt)
    i_max = current_at_power(discharge_W if has_discharge else 0.0, u_oc, r_batt)
    regen = has_charge & (current < i_min)
    miss = has_discharge & (current > i_max) & (regen ^ True)
    limited = i_min if regen else (i_max if miss else current)
    flag = LIMIT_REGEN if regen else (LIMIT_TRACE_MISS if miss else LIMIT_NONE)
    return limited, flag


#: Relative margin of :func:`within_limits`: far above the rounding of the limits' roots.
LIMIT_MARGIN = 1e-6


def within_limits(current, u_oc, r_batt, charge_W, discharge_W):
    """True when :func:`limit_current` certainly returns ``(current, LIMIT_NONE)``: the
    terminal power ``(U_oc - R*i)*i`` lies inside both limits by ``LIMIT_MARGIN`` of them and
    ``i`` below the power maximum ``U_oc/(2R)`` by as much (``U_oc > 0``). There ``U*i``
    rises with ``i``, so ``i(-P_charge) < i < i(P_discharge)`` by a gap of at least
    ``1e-6 P/U_oc``, some 1e9 times the rounding of the roots. Lets a caller that can branch
    (the one-run loop) skip the two roots, and leaves every other case (a limit near or
    binding, NaN) to them: the same result, to the bit."""
    power = (u_oc - r_batt * current) * current
    inside = 1.0 - LIMIT_MARGIN
    return (
        (power <= discharge_W * inside)
        & (power >= -charge_W * inside)
        & (2.0 * r_batt * current < u_oc * inside)
        & (u_oc > 0.0)
    )


#: Relative margin of the limits' lower bounds (:func:`limit_bounds`): far above the rounding
#: of the limits' products (a few 1e-16 of them).
LIMIT_BOUND_MARGIN = 1e-9


def limit_bounds(charge_W, discharge_W, charge_cold, discharge_cold, floor_fraction):
    """Lower bounds of :func:`charge_limit` and :func:`discharge_limit` (once per run, the
    ``K_*_LOW_*`` constants): ``(charge below its taper SOC warm, cold, charge above its
    taper, discharge above its taper warm, cold, below it warm, cold)`` [W].

    Warm (``T >= limit_warm_C``) the derating is 1, else at least its cold fraction; below the
    charge taper SOC the charge share is 1, above it at least 0; above the discharge taper (and
    the floor) the discharge share is 1, else at least its floor fraction: the products of the
    limits are monotone, so each bound, ``LIMIT_BOUND_MARGIN`` below its exact product, is below
    the limit computed in the same state (``inf``: no limit). Fractions outside 0-1 (refused by
    the parameter check): ``-inf``, no bound."""
    low = 1.0 - LIMIT_BOUND_MARGIN
    sound = (
        (charge_cold >= 0.0) & (charge_cold <= 1.0) & (discharge_cold >= 0.0)
        & (discharge_cold <= 1.0) & (floor_fraction >= 0.0) & (floor_fraction <= 1.0)
    )  # fmt: skip
    has_charge = charge_W > 0.0
    has_discharge = discharge_W > 0.0
    c_warm = charge_W * low if has_charge else math.inf
    c_cold = charge_W * charge_cold * low if has_charge else math.inf
    c_taper = 0.0 if has_charge else math.inf
    d_full_warm = discharge_W * low if has_discharge else math.inf
    d_full_cold = discharge_W * discharge_cold * low if has_discharge else math.inf
    d_floor = discharge_W * floor_fraction
    d_floor_warm = d_floor * low if has_discharge else math.inf
    d_floor_cold = d_floor * discharge_cold * low if has_discharge else math.inf
    if not sound:
        return -math.inf, -math.inf, -math.inf, -math.inf, -math.inf, -math.inf, -math.inf
    return c_warm, c_cold, c_taper, d_full_warm, d_full_cold, d_floor_warm, d_floor_cold


#: The smallest taper span [% SOC] for which :func:`limit_ladder` gives levels: the rounding of
#: a level's SOC threshold (1e-14 of 100 %) is then below 1e-11 of its share.
LADDER_MIN_SPAN = 1e-3


def limit_ladder(c, stride, lane, charge_W, discharge_W, charge_taper, discharge_taper,
                 floor_pct, charge_cold, discharge_cold, floor_fraction):  # fmt: skip
    """The ladders of :func:`within_limit_bounds` (once per run, into ``c``): within the charge
    taper (``taper < SOC < 100``) the charge share ``(100 - SOC)/span`` is at least ``f`` at
    and below ``100 - span*f``; within the discharge taper (``floor < SOC < taper``) the
    discharge share ``ff + (1 - ff)(SOC - floor)/span`` is at least ``ff + (1 - ff) f`` at and
    above ``floor + span*f``; for ``f = 1/4, 1/2, 3/4``, each bound warm and cold, and
    ``LIMIT_BOUND_MARGIN`` below the product (which covers the thresholds' rounding for a span
    of at least ``LADDER_MIN_SPAN``). No level (threshold at -inf, +inf) for a shorter span, a
    step, no limit or fractions outside 0-1."""
    low = 1.0 - LIMIT_BOUND_MARGIN
    sound = (
        (charge_cold >= 0.0) & (charge_cold <= 1.0) & (discharge_cold >= 0.0)
        & (discharge_cold <= 1.0) & (floor_fraction >= 0.0) & (floor_fraction <= 1.0)
    )  # fmt: skip
    span_c = 100.0 - charge_taper
    span_d = discharge_taper - floor_pct
    ladder_c = sound & (charge_W > 0.0) & (span_c >= LADDER_MIN_SPAN)
    ladder_d = sound & (discharge_W > 0.0) & (span_d >= LADDER_MIN_SPAN)
    for i in range(LIMIT_LADDER):
        f = (i + 1.0) / (LIMIT_LADDER + 1.0)
        at = (K_CHARGE_LADDER + 3 * i) * stride + lane
        c[at] = 100.0 - span_c * f if ladder_c else -math.inf
        c[at + stride] = charge_W * f * low
        c[at + 2 * stride] = charge_W * f * charge_cold * low
        share = floor_fraction + (1.0 - floor_fraction) * f
        at = (K_DISCHARGE_LADDER + 3 * i) * stride + lane
        c[at] = floor_pct + span_d * f if ladder_d else math.inf
        c[at + stride] = discharge_W * share * low
        c[at + 2 * stride] = discharge_W * share * discharge_cold * low


def ladder_level(value, reached, warm, c, at, stride):
    """One level of :func:`limit_ladder` at ``c[at]`` (threshold, bound warm, bound cold):
    its bound when ``reached`` (the SOC on its side of the threshold), else ``value``."""
    level_warm = c[at + stride]
    level_cold = c[at + 2 * stride]
    level = level_warm if warm else level_cold
    return level if reached else value


def within_limit_bounds(c, stride, lane, current, u_oc, r_batt, soc_pct, temperature_C):
    """True when :func:`within_limits` certainly holds for the limits of this state
    (:func:`charge_limit`, :func:`discharge_limit` at ``soc_pct``, ``temperature_C``), found
    without their divisions: :func:`within_limits` with the run's lower bounds of the limits
    (:func:`limit_bounds`) chosen by comparisons only. ``within_limits`` only gets stricter as
    a limit gets smaller, and each bound is below the limit. Lets the lock-step lanes leave
    the limits' divisions and roots to the blocks where some lane may reach a limit; NaN in
    the state: False."""
    warm = temperature_C >= c[K_LIMIT_WARM * stride + lane]
    below_taper = soc_pct < c[K_CHARGE_TAPER * stride + lane]
    charge_warm = c[K_CHARGE_LOW_WARM * stride + lane]
    charge_cold = c[K_CHARGE_LOW_COLD * stride + lane]
    charge_taper = c[K_CHARGE_LOW_TAPER * stride + lane]
    charge_below = charge_warm if warm else charge_cold
    # within the taper: the highest level of the ladder whose threshold the SOC is at or below
    # (written out: a loop here kept the lanes' loop from vectorising, 0.5x)
    at = K_CHARGE_LADDER * stride + lane
    charge_ladder = ladder_level(charge_taper, soc_pct <= c[at], warm, c, at, stride)
    at += 3 * stride
    charge_ladder = ladder_level(charge_ladder, soc_pct <= c[at], warm, c, at, stride)
    at += 3 * stride
    charge_ladder = ladder_level(charge_ladder, soc_pct <= c[at], warm, c, at, stride)
    charge_low = charge_below if below_taper else charge_ladder
    full = (soc_pct >= c[K_DISCHARGE_TAPER * stride + lane]) & (
        soc_pct > c[K_SOC_FLOOR * stride + lane]
    )
    full_warm = c[K_DISCHARGE_LOW_FULL_WARM * stride + lane]
    full_cold = c[K_DISCHARGE_LOW_FULL_COLD * stride + lane]
    floor_warm = c[K_DISCHARGE_LOW_FLOOR_WARM * stride + lane]
    floor_cold = c[K_DISCHARGE_LOW_FLOOR_COLD * stride + lane]
    discharge_full = full_warm if warm else full_cold
    discharge_floor = floor_warm if warm else floor_cold
    at = K_DISCHARGE_LADDER * stride + lane
    discharge_ladder = ladder_level(discharge_floor, soc_pct >= c[at], warm, c, at, stride)
    at += 3 * stride
    discharge_ladder = ladder_level(discharge_ladder, soc_pct >= c[at], warm, c, at, stride)
    at += 3 * stride
    discharge_ladder = ladder_level(discharge_ladder, soc_pct >= c[at], warm, c, at, stride)
    discharge_low = discharge_full if full else discharge_ladder
    state = (soc_pct == soc_pct) & (temperature_C == temperature_C)
    return state & within_limits(current, u_oc, r_batt, charge_low, discharge_low)


def below_cutoff(voltage, current, cutoff_V):
    """True where a discharge has reached the BMS cut-off: ``U < U_cut`` while ``i > 0``
    (``U_cut = 0``: off). Twin: :func:`evtherm.bms.below_cutoff`."""
    return (cutoff_V > 0.0) & (voltage < cutoff_V) & (current > 0.0)


# --------------------------------------------------------------------------------------------
# The cabin and its climate control (issue 12; model notes, "Beyond the paper")
# --------------------------------------------------------------------------------------------
def hvac_cop(ambient_C, cop_ref, cop_per_K, reference_C):
    """``cop_ref + cop_per_K (T - T_ref)`` at the ambient clamped to -40..60 C (positive there by
    the parameter check). Twin: :func:`evtherm.cabin.cop`."""
    t = min_of(max_of(ambient_C, COP_AMBIENT_LOW_C), COP_AMBIENT_HIGH_C)
    return cop_ref + cop_per_K * (t - reference_C)


def cabin_demand(c, stride, lane, cabin_C, ambient_C, to_interior):
    """``(Q [W], Q_c [W])``: the heat the controller asks into the cabin,
    ``Q = UA (T_cab - T_amb) - gains + C/tau (T_set - T_cab) + g (T_cab - T_int)``
    (``to_interior``, the loss to the interior mass: 0 without it, which adds nothing), and
    the A/C's share of it, ``Q_c = min(max(-Q, 0), Q_c,max)`` (heat removed). Used by
    :func:`cabin_terms`, :func:`loop_terms` and :func:`nodes_terms`."""
    want = (
        c[K_CAB_UA * stride + lane] * (cabin_C - ambient_C)
        - c[K_CAB_GAINS * stride + lane]
        + c[K_CAB_C_OVER_TAU * stride + lane] * (c[K_CAB_SETPOINT * stride + lane] - cabin_C)
        + to_interior
    )
    cooler = min_of(max_of(-want, 0.0), c[K_AC_MAX * stride + lane])
    return want, cooler


def heater_direct(c, stride, lane, want):
    """The PTC heater without the coolant loop [W]: ``Q_h = min(max(Q, 0)/(1 - f), Q_h,max)``
    (the cabin gets ``(1 - f) Q_h``). Used by :func:`cabin_terms` and :func:`nodes_terms`."""
    # min_of/max_of: Python's min/max as selects (the lock-step lanes vectorise them)
    return min_of(
        max_of(want, 0.0) * c[K_INV_CAB_SHARE * stride + lane], c[K_HEATER_MAX * stride + lane]
    )


def loop_heater(c, stride, lane, want, cabin_C, loop_C):
    """``(core [W], Q_h [W])`` with the heater's coolant loop: the heater core's heat into
    the cabin ``k (T_loop - T_cab)``, and the heater tracking the supply temperature of the
    demand, ``T_sup = min(T_cab + max(Q, 0)/k, T_sup,max)``, ``Q_h = min(max(k (T_loop -
    T_cab) + C_loop/tau_loop (T_sup - T_loop), 0)/(1 - f), Q_h,max)`` while ``Q > 0``, else 0.
    Used by :func:`loop_terms` and :func:`nodes_terms`.

    The automatic blower (``hvac.blower_conductance_W_K`` ``dk``, 0: off) raises the core's
    conductance with the demand, ``k_eff = k + dk min(max(Q, 0)/Q_h,max, 1)``, in the core's
    heat and in the supply (``T_cab + Q/k_eff``); the step's matrix keeps ``k``, the blower's
    extra ``(k_eff - k)(T_loop - T_cab)`` is held over the step in the rates (with ``dk = 0``:
    ``k_eff`` is ``k`` and ``1/k`` the run's own, today's bits)."""
    demand = max_of(want, 0.0)
    extra = min_of(demand * c[K_BLOWER_PER_W * stride + lane], c[K_BLOWER_UA * stride + lane])
    k_eff = c[K_CORE_UA * stride + lane] + extra
    inv_k = c[K_INV_CORE_UA * stride + lane] if extra == 0.0 else 1.0 / k_eff
    supply = min_of(cabin_C + demand * inv_k, c[K_SUPPLY_MAX * stride + lane])
    core = k_eff * (loop_C - cabin_C)
    ask = core + c[K_LOOP_C_OVER_TAU * stride + lane] * (supply - loop_C)
    tracking = min_of(
        max_of(ask, 0.0) * c[K_INV_CAB_SHARE * stride + lane], c[K_HEATER_MAX * stride + lane]
    )
    return core, (tracking if want > 0.0 else 0.0)


def hvac_power(c, stride, lane, heater, cooler, ambient_C):
    """Electrical power of the climate control [W]: ``Q_h/COP_h(T_amb) + Q_c/COP_c(T_amb)``."""
    cop_h = hvac_cop(ambient_C, c[K_HEATER_COP * stride + lane],
                     c[K_HEATER_COP_SLOPE * stride + lane], 0.0)  # fmt: skip
    cop_c = hvac_cop(ambient_C, c[K_AC_COP * stride + lane], c[K_AC_COP_SLOPE * stride + lane],
                     25.0)  # fmt: skip
    # the controller heats or cools, never both (the other is 0): one division serves both
    # (Q_h/COP_h + 0/COP_c is Q_h/COP_h, and the other way round, to the bit but a zero's sign)
    cooling = cooler > 0.0
    elec = (cooler if cooling else heater) / (cop_c if cooling else cop_h)
    return elec


def cabin_terms(c, stride, lane, cabin_C, ambient_C):
    """The climate control of a row, from the cabin temperature at ``t_j``, held over the step.

    The controller asks for ``Q = UA (T_cab - T_amb) - gains + C/tau (T_set - T_cab)`` of heat
    into the cabin; the heater delivers ``Q_h = min(max(Q, 0)/(1 - f), Q_h,max)`` of which the
    cabin gets ``(1 - f) Q_h`` and the pack ``f Q_h``; the A/C removes
    ``Q_c = min(max(-Q, 0), Q_c,max)``. Electrical power ``Q_h/COP_h(T_amb) + Q_c/COP_c(T_amb)``.

    Returns ``(hvac_elec_W, heat_to_pack_W, heater_W, cooler_W, tau_cab [K/s], eta_cab [1/s])``
    of ``dT_cab/dt = tau_cab - eta_cab T_cab``. Twin: :func:`evtherm.cabin.controller`.
    """
    ua = c[K_CAB_UA * stride + lane]
    gains = c[K_CAB_GAINS * stride + lane]
    want, cooler = cabin_demand(c, stride, lane, cabin_C, ambient_C, 0.0)
    heater = heater_direct(c, stride, lane, want)
    elec = hvac_power(c, stride, lane, heater, cooler, ambient_C)
    to_pack = c[K_TO_PACK * stride + lane] * heater
    into_cabin = c[K_CAB_SHARE * stride + lane] * heater - cooler
    tau = (ua * ambient_C + gains + into_cabin) * c[K_INV_C_CAB * stride + lane]
    return elec, to_pack, heater, cooler, tau, cabin_eta(c, stride, lane)


def cabin_eta(c, stride, lane):
    """``eta_cab = UA_cab/C_cab`` [1/s] of ``dT_cab/dt = tau_cab - eta_cab T_cab``: a run
    constant (so is :func:`cabin_phi` for a step ``dt``, which the lock-step lanes keep)."""
    return c[K_CAB_UA * stride + lane] * c[K_INV_C_CAB * stride + lane]


def cabin_phi(eta, dt, exact):
    """The ``phi`` of the cabin's step: :func:`phi` of ``-eta dt`` (the exact step), or 1
    (explicit Euler, ``exact`` False)."""
    return phi(-eta * dt) if exact else 1.0


def cabin_step(cabin_C, tau, eta, dt, exact):
    """The cabin temperature after ``dt`` of ``dT/dt = tau - eta T`` with its coefficients held:
    the exact step (:func:`temperature_step` with :func:`phi`, as the pack's Eq. 16), or
    explicit Euler when the run's integrator is (``exact`` False)."""
    return temperature_step(cabin_C, tau, eta, dt, cabin_phi(eta, dt, exact))


def loop_terms(c, stride, lane, cabin_C, loop_C, ambient_C):
    """The climate control of a row with the heater's coolant loop (``hvac.heater_loop``).

    The cabin's demand ``Q`` and the A/C as :func:`cabin_terms` (:func:`cabin_demand`). The
    heater heats the loop, the loop the cabin through the heater core (conductance ``k``).
    While ``Q > 0`` the controller asks the loop for the supply temperature that delivers it,
    ``T_sup = min(T_cab + Q/k, T_sup,max)``, and the heater tracks it with time constant
    ``tau_loop``: ``Q_h = min(max(k (T_loop - T_cab) + C_loop/tau_loop (T_sup - T_loop),
    0)/(1 - f), Q_h,max)``; ``Q_h = 0`` while ``Q <= 0``. The pack gets ``f Q_h``, the loop
    ``(1 - f) Q_h``. Held over the step, the two nodes follow ``dx/dt = A x + b`` with ``A`` a
    run constant (:func:`loop_phi`, :func:`loop_step`).

    Returns ``(hvac_elec_W, heat_to_pack_W, heater_W, cooler_W, rate_cabin [K/s],
    rate_loop [K/s])``, the rates ``dT/dt`` of the two nodes at ``t_j``.
    Twin: :func:`evtherm.cabin.loop_controller`.
    """
    want, cooler = cabin_demand(c, stride, lane, cabin_C, ambient_C, 0.0)
    core, heater = loop_heater(c, stride, lane, want, cabin_C, loop_C)
    elec = hvac_power(c, stride, lane, heater, cooler, ambient_C)
    pack_share = c[K_TO_PACK * stride + lane] * heater
    into_loop = c[K_CAB_SHARE * stride + lane] * heater
    rate_cabin = (
        c[K_CAB_UA * stride + lane] * (ambient_C - cabin_C)
        + c[K_CAB_GAINS * stride + lane]
        + core
        - cooler
    ) * c[K_INV_C_CAB * stride + lane]
    rate_loop = (into_loop - core) * c[K_INV_C_LOOP * stride + lane]
    return elec, pack_share, heater, cooler, rate_cabin, rate_loop


def loop_phi(c, stride, lane, dt, exact):
    """``(alpha, beta)`` of ``Phi = phi(A dt) = alpha I + beta A dt``, ``phi(x) = expm1(x)/x``
    of the two nodes' matrix ``A`` (a run constant), so that :func:`loop_step` is the exact
    step of ``dx/dt = A x + b`` with ``b`` held; ``(1, 0)``: explicit Euler (``exact`` False).

    ``A = [[-(UA + k)/C_cab, k/C_cab], [k/C_loop, -k/C_loop]]`` has two distinct negative
    eigenvalues ``l1 > l2`` (``UA, k > 0``). Newton's form of the interpolation of ``phi`` at
    them: ``Phi = phi(l2) I + phi[l1, l2] (M - l2 I)``, ``M = A dt``. ``l2 = m - h`` from the
    half trace ``m`` and ``h = dt sqrt(((a11 - a22)/2)^2 + a12 a21)`` (no cancellation), ``l1
    = det(M)/l2`` (``det(A) = UA k/(C_cab C_loop)``, a product of positive terms). The divided
    difference loses ``eps/(l1 - l2)`` relative, but multiplies ``M - l2 I``, whose size is
    that of ``l1 - l2``: the step keeps full precision. ``l1 = l2`` is out of reach for
    ``k > 0`` (``h >= dt k/sqrt(C_cab C_loop)``); at ``h = 0`` (underflow) ``phi' = 1/2``.
    """
    a11 = c[K_A11 * stride + lane]
    a22 = c[K_A22 * stride + lane]
    half_gap = 0.5 * (a11 - a22)
    h = dt * math.sqrt(half_gap * half_gap + c[K_A12 * stride + lane] * c[K_A21 * stride + lane])
    m = 0.5 * (a11 + a22) * dt
    l2 = m - h
    l1 = c[K_DET_A * stride + lane] * dt * dt / l2
    p1 = phi(l1)
    p2 = phi(l2)
    gap = 2.0 * h
    distinct = gap > 0.0
    divided = (p1 - p2) / (gap if distinct else 1.0)
    beta = divided if distinct else 0.5
    alpha = p2 - beta * l2
    return (alpha if exact else 1.0), (beta if exact else 0.0)


def loop_step(c, stride, lane, cabin_C, loop_C, rate_cabin, rate_loop, dt, alpha, beta):
    """The two nodes after ``dt``: ``x + dt Phi r = x + dt (alpha r + beta dt A r)`` with
    ``r = A x + b`` the rates at ``t_j`` (:func:`loop_terms`) and ``(alpha, beta)`` of
    :func:`loop_phi`. Returns ``(cabin_C, loop_C)``."""
    ar_cabin = c[K_A11 * stride + lane] * rate_cabin + c[K_A12 * stride + lane] * rate_loop
    ar_loop = c[K_A21 * stride + lane] * rate_cabin + c[K_A22 * stride + lane] * rate_loop
    bdt = beta * dt
    new_cabin = cabin_C + dt * (alpha * rate_cabin + bdt * ar_cabin)
    new_loop = loop_C + dt * (alpha * rate_loop + bdt * ar_loop)
    return new_cabin, new_loop


def nodes_terms(c, stride, lane, cabin_C, interior_C, loop_C, ambient_C):
    """The climate control of a row with the cabin's interior mass (``hvac.interior_*``), with
    or without the heater loop (``K_LOOP``).

    The cabin node is the air the sensor reads; the interior mass takes ``g (T_cab - T_int)``
    from it. The controller holds the air against both its losses,
    ``Q = UA (T_cab - T_amb) + g (T_cab - T_int) - gains + C_cab/tau (T_set - T_cab)``, the
    A/C removes ``Q_c = min(max(-Q, 0), Q_c,max)``; the heater is :func:`cabin_terms`'s (into
    the air) without the loop, :func:`loop_terms`'s (tracking the supply of ``Q``) with it.
    Held over the step, the three nodes (air, interior, loop) follow ``dx/dt = A x + b`` with
    ``A`` a run constant (:func:`nodes_phi`, :func:`nodes_step`); without the loop its node is
    decoupled (its rate 0, its row and column of ``A`` zero).

    Returns ``(hvac_elec_W, heat_to_pack_W, heater_W, cooler_W, rate_cabin, rate_interior,
    rate_loop)`` [K/s] at ``t_j``. Twin: :func:`evtherm.cabin.nodes_controller`.
    """
    to_interior = c[K_INT_UA * stride + lane] * (cabin_C - interior_C)
    want, cooler = cabin_demand(c, stride, lane, cabin_C, ambient_C, to_interior)
    # without the loop: the heater's share straight into the air
    direct = heater_direct(c, stride, lane, want)
    # with it: the heater tracks the supply temperature of the demand
    core, tracking = loop_heater(c, stride, lane, want, cabin_C, loop_C)
    loop_on = c[K_LOOP * stride + lane] != 0.0
    heater = tracking if loop_on else direct
    share = c[K_CAB_SHARE * stride + lane] * heater
    into_air = core if loop_on else share
    elec = hvac_power(c, stride, lane, heater, cooler, ambient_C)
    pack_share = c[K_TO_PACK * stride + lane] * heater
    rate_cabin = (
        c[K_CAB_UA * stride + lane] * (ambient_C - cabin_C)
        + c[K_CAB_GAINS * stride + lane]
        - to_interior
        + into_air
        - cooler
    ) * c[K_INV_C_CAB * stride + lane]
    rate_interior = to_interior * c[K_INV_C_INT * stride + lane]
    rate_loop = (share - core) * c[K_INV_C_LOOP * stride + lane] if loop_on else 0.0
    return elec, pack_share, heater, cooler, rate_cabin, rate_interior, rate_loop


def mul3(a00, a01, a02, a10, a11, a12, a20, a21, a22,
         b00, b01, b02, b10, b11, b12, b20, b21, b22):  # fmt: skip
    """The product of two 3x3 matrices given row by row, row by row."""
    return (
        a00 * b00 + a01 * b10 + a02 * b20, a00 * b01 + a01 * b11 + a02 * b21,
        a00 * b02 + a01 * b12 + a02 * b22,
        a10 * b00 + a11 * b10 + a12 * b20, a10 * b01 + a11 * b11 + a12 * b21,
        a10 * b02 + a11 * b12 + a12 * b22,
        a20 * b00 + a21 * b10 + a22 * b20, a20 * b01 + a21 * b11 + a22 * b21,
        a20 * b02 + a21 * b12 + a22 * b22,
    )  # fmt: skip


def nodes_phi(c, stride, lane, dt, exact):
    """``Phi = phi(A dt)``, ``phi(M) = (e^M - I) M^-1``, of the three nodes (air, interior,
    loop) row by row (9 values), so that :func:`nodes_step` is the exact step of
    ``dx/dt = A x + b`` with ``b`` held; the identity (explicit Euler) when ``exact`` is False.

    ``A = [[-(UA + g + k)/C_cab, g/C_cab, k/C_cab], [g/C_int, -g/C_int, 0],
    [k/C_loop, 0, -k/C_loop]]`` (``k = 0`` without the loop: its node decoupled, its entries of
    ``Phi`` exactly 0 and 1). Scaling and squaring: ``N = M/2^s`` with ``|N|_inf <=
    NODES_SCALED_NORM``, ``phi(N)`` by its Taylor series (Horner, ``NODES_TAYLOR_TERMS``
    terms), then ``s`` times ``phi(2N) = phi(N) (e^N + I)/2`` with ``e^N = I + N phi(N)``
    (every factor a function of ``M``: they commute).
    """
    if not exact:
        return 1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0
    m00 = c[K_N_AA * stride + lane] * dt
    m01 = c[K_N_AI * stride + lane] * dt
    m02 = c[K_N_AL * stride + lane] * dt
    m10 = c[K_N_IA * stride + lane] * dt
    m11 = -m10
    m20 = c[K_N_LA * stride + lane] * dt
    m22 = c[K_N_LL * stride + lane] * dt
    norm = max_of(max_of(abs(m00) + abs(m01) + abs(m02), abs(m10) + abs(m11)),
                  abs(m20) + abs(m22))  # fmt: skip
    s = 0
    scale = 1.0
    while norm * scale > NODES_SCALED_NORM:
        scale *= 0.5
        s += 1
    n00, n01, n02 = m00 * scale, m01 * scale, m02 * scale
    n10, n11, n12 = m10 * scale, m11 * scale, 0.0
    n20, n21, n22 = m20 * scale, 0.0, m22 * scale
    p00, p01, p02, p10, p11, p12, p20, p21, p22 = 1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0
    for m in range(NODES_TAYLOR_TERMS + 1, 1, -1):
        inv = 1.0 / m
        q00, q01, q02, q10, q11, q12, q20, q21, q22 = mul3(
            n00, n01, n02, n10, n11, n12, n20, n21, n22,
            p00, p01, p02, p10, p11, p12, p20, p21, p22,
        )  # fmt: skip
        p00, p01, p02 = 1.0 + q00 * inv, q01 * inv, q02 * inv
        p10, p11, p12 = q10 * inv, 1.0 + q11 * inv, q12 * inv
        p20, p21, p22 = q20 * inv, q21 * inv, 1.0 + q22 * inv
    for _ in range(s):
        # e^N + I = 2 I + N phi(N); phi(2N) = phi(N) (e^N + I)/2; N = 2N
        q00, q01, q02, q10, q11, q12, q20, q21, q22 = mul3(
            n00, n01, n02, n10, n11, n12, n20, n21, n22,
            p00, p01, p02, p10, p11, p12, p20, p21, p22,
        )  # fmt: skip
        p00, p01, p02, p10, p11, p12, p20, p21, p22 = mul3(
            p00, p01, p02, p10, p11, p12, p20, p21, p22,
            1.0 + 0.5 * q00, 0.5 * q01, 0.5 * q02,
            0.5 * q10, 1.0 + 0.5 * q11, 0.5 * q12,
            0.5 * q20, 0.5 * q21, 1.0 + 0.5 * q22,
        )  # fmt: skip
        n00, n01, n02, n10, n11, n12, n20, n21, n22 = (
            2.0 * n00, 2.0 * n01, 2.0 * n02, 2.0 * n10, 2.0 * n11, 2.0 * n12, 2.0 * n20,
            2.0 * n21, 2.0 * n22,
        )  # fmt: skip
    return p00, p01, p02, p10, p11, p12, p20, p21, p22


def nodes_step(cabin_C, interior_C, loop_C, rate_cabin, rate_interior, rate_loop, dt,
               p00, p01, p02, p10, p11, p12, p20, p21, p22):  # fmt: skip
    """The three nodes after ``dt``: ``x + dt Phi r`` with ``r`` the rates at ``t_j``
    (:func:`nodes_terms`) and ``Phi`` of :func:`nodes_phi`. Returns ``(cabin_C, interior_C,
    loop_C)``."""
    new_cabin = cabin_C + dt * (p00 * rate_cabin + p01 * rate_interior + p02 * rate_loop)
    new_interior = interior_C + dt * (p10 * rate_cabin + p11 * rate_interior + p12 * rate_loop)
    new_loop = loop_C + dt * (p20 * rate_cabin + p21 * rate_interior + p22 * rate_loop)
    return new_cabin, new_interior, new_loop


# --------------------------------------------------------------------------------------------
# One row and the step to the next
# --------------------------------------------------------------------------------------------
def run_constants(scalars, vehicle, c, stride, lane):
    """Fill the per-run constants ``K_*`` of one run into ``c[K_* * stride + lane]``.

    ``stride = 1, lane = 0`` for a vector of one run; a lock-step block keeps lane ``k`` of
    constant ``K_X`` at ``c[K_X * LANES + k]``.
    """
    mass = vehicle[V_MASS_KG]
    weight = mass * vehicle[V_GRAVITY]
    c[K_R_BATT * stride + lane] = scalars[P_R_BATTERY]
    c[K_I0 * stride + lane] = vehicle[V_AUX_CURRENT_A]
    c[K_INERTIA * stride + lane] = vehicle[V_ROTATING_MASS_FACTOR] * mass
    c[K_WEIGHT * stride + lane] = weight
    c[K_ROLLING * stride + lane] = weight * vehicle[V_ROLLING_RESISTANCE]
    c[K_DRAG * stride + lane] = (
        0.5 * vehicle[V_DRAG_COEFFICIENT] * vehicle[V_FRONTAL_AREA_M2] * vehicle[V_AIR_DENSITY]
    )
    c[K_ROAD * stride + lane] = 1.0 if vehicle[V_ROAD_LOAD] > 0.0 else 0.0
    c[K_LOAD_A * stride + lane] = vehicle[V_ROAD_LOAD_A]
    c[K_LOAD_B * stride + lane] = vehicle[V_ROAD_LOAD_B]
    c[K_LOAD_C * stride + lane] = vehicle[V_ROAD_LOAD_C]
    c[K_INV_EFF_DRIVE * stride + lane] = 1.0 / vehicle[V_EFFICIENCY_DRIVE]
    c[K_INV_EFF_REGEN * stride + lane] = 1.0 / vehicle[V_EFFICIENCY_REGEN]
    c[K_UA * stride + lane] = scalars[P_UA]
    c[K_HEAT_W * stride + lane] = scalars[P_HEAT_W]
    c[K_HEAT_ELEC * stride + lane] = scalars[P_HEAT_W] / scalars[P_COP_HEAT]
    c[K_COOL_W * stride + lane] = scalars[P_COOL_W]
    c[K_COOL_ELEC * stride + lane] = scalars[P_COOL_W] / scalars[P_COP_COOL]
    c[K_UA_COOL * stride + lane] = scalars[P_UA_COOL]
    c[K_UA_COOL_SINK * stride + lane] = scalars[P_UA_COOL] * scalars[P_T_COOLANT]
    c[K_HEAT_ON * stride + lane] = scalars[P_HEAT_ON]
    c[K_HEAT_OFF * stride + lane] = scalars[P_HEAT_OFF]
    c[K_COOL_ON * stride + lane] = scalars[P_COOL_ON]
    c[K_COOL_OFF * stride + lane] = scalars[P_COOL_OFF]
    c[K_R_HEAT * stride + lane] = scalars[P_R_THERMAL]
    c[K_ENTROPIC * stride + lane] = scalars[P_ENTROPIC]
    c[K_ENTROPIC_OFFSET * stride + lane] = scalars[P_ENTROPIC] * KELVIN_OFFSET
    c[K_Q0 * stride + lane] = scalars[P_Q0]
    c[K_INV_C_THERM * stride + lane] = 1.0 / scalars[P_C_THERM]
    c[K_SOC_PER_AS * stride + lane] = 100.0 / (scalars[P_CAPACITY_AH] * SECONDS_PER_HOUR)
    c[K_V_MAX * stride + lane] = scalars[P_V_MAX]
    c[K_SOC_TARGET * stride + lane] = scalars[P_SOC_TARGET]
    c[K_I_CUTOFF * stride + lane] = scalars[P_I_CUTOFF]
    c[K_SOC_FLOOR * stride + lane] = scalars[P_SOC_FLOOR]
    # responses to temperature and load (issue 11)
    ea_over_rg = scalars[P_ACTIVATION_ENERGY] / GAS_CONSTANT_J_MOL_K
    ocv_slope = -scalars[P_ENTROPIC] if scalars[P_OCV_SHIFT] != 0.0 else 0.0
    air_from_ambient = 1.0 if vehicle[V_AIR_FROM_AMBIENT] != 0.0 else 0.0
    accessory = vehicle[V_ACCESSORY_W]
    responsive = responsive_terms(scalars, vehicle)
    c[K_RESPONSIVE * stride + lane] = 1.0 if responsive else 0.0
    c[K_EA_OVER_RG * stride + lane] = ea_over_rg
    c[K_INV_T_REF * stride + lane] = 1.0 / (scalars[P_T_REF] + KELVIN_OFFSET)
    c[K_T_REF * stride + lane] = scalars[P_T_REF]
    c[K_OCV_SLOPE * stride + lane] = ocv_slope
    c[K_CUTOFF_V * stride + lane] = scalars[P_CUTOFF_V]
    c[K_CHARGE_W * stride + lane] = scalars[P_CHARGE_LIMIT_W]
    c[K_DISCHARGE_W * stride + lane] = scalars[P_DISCHARGE_LIMIT_W]
    c[K_CHARGE_TAPER * stride + lane] = scalars[P_CHARGE_TAPER]
    c[K_DISCHARGE_TAPER * stride + lane] = scalars[P_DISCHARGE_TAPER]
    c[K_LIMIT_COLD * stride + lane] = scalars[P_LIMIT_COLD]
    c[K_LIMIT_WARM * stride + lane] = scalars[P_LIMIT_WARM]
    c[K_CHARGE_COLD * stride + lane] = scalars[P_CHARGE_COLD_FRACTION]
    c[K_DISCHARGE_COLD * stride + lane] = scalars[P_DISCHARGE_COLD_FRACTION]
    c[K_DISCHARGE_FLOOR * stride + lane] = scalars[P_DISCHARGE_FLOOR_FRACTION]
    (c[K_CHARGE_LOW_WARM * stride + lane], c[K_CHARGE_LOW_COLD * stride + lane],
     c[K_CHARGE_LOW_TAPER * stride + lane], c[K_DISCHARGE_LOW_FULL_WARM * stride + lane],
     c[K_DISCHARGE_LOW_FULL_COLD * stride + lane], c[K_DISCHARGE_LOW_FLOOR_WARM * stride + lane],
     c[K_DISCHARGE_LOW_FLOOR_COLD * stride + lane]) = limit_bounds(
        scalars[P_CHARGE_LIMIT_W], scalars[P_DISCHARGE_LIMIT_W], scalars[P_CHARGE_COLD_FRACTION],
        scalars[P_DISCHARGE_COLD_FRACTION], scalars[P_DISCHARGE_FLOOR_FRACTION],
    )  # fmt: skip
    limit_ladder(
        c, stride, lane, scalars[P_CHARGE_LIMIT_W], scalars[P_DISCHARGE_LIMIT_W],
        scalars[P_CHARGE_TAPER], scalars[P_DISCHARGE_TAPER], scalars[P_SOC_FLOOR],
        scalars[P_CHARGE_COLD_FRACTION], scalars[P_DISCHARGE_COLD_FRACTION],
        scalars[P_DISCHARGE_FLOOR_FRACTION],
    )  # fmt: skip
    # the resistance against SOC: points, factors, and the slope of the segment at each point
    c[K_RSOC_ON * stride + lane] = 1.0 if scalars[P_RSOC_ON] != 0.0 else 0.0
    for k in range(RSOC_POINTS):
        x_k = scalars[P_RSOC_X0 + k]
        f_k = scalars[P_RSOC_F0 + k]
        last = k == RSOC_POINTS - 1
        x_next = x_k if last else scalars[P_RSOC_X0 + k + 1]
        f_next = f_k if last else scalars[P_RSOC_F0 + k + 1]
        width = x_next - x_k
        c[(K_RSOC_X0 + k) * stride + lane] = x_k
        c[(K_RSOC_F0 + k) * stride + lane] = f_k
        c[(K_RSOC_S0 + k) * stride + lane] = (f_next - f_k) / width if width > 0.0 else 0.0
    c[K_LOSS_C0 * stride + lane] = vehicle[V_LOSS_NOLOAD_W]
    c[K_LOSS_C1 * stride + lane] = vehicle[V_LOSS_LINEAR]
    c[K_LOSS_C2 * stride + lane] = vehicle[V_LOSS_QUADRATIC]
    c[K_ACCESSORY_W * stride + lane] = accessory
    c[K_AIR_FROM_AMBIENT * stride + lane] = air_from_ambient
    c[K_HALF_CDA * stride + lane] = 0.5 * vehicle[V_DRAG_COEFFICIENT] * vehicle[V_FRONTAL_AREA_M2]
    c[K_PRESSURE * stride + lane] = pressure_at_elevation(vehicle[V_ELEVATION_M])
    c[K_AIR_DENSITY * stride + lane] = vehicle[V_AIR_DENSITY]
    c[K_INV_AIR_DENSITY * stride + lane] = 1.0 / vehicle[V_AIR_DENSITY]
    c[K_ROLLING_PER_K * stride + lane] = vehicle[V_ROLLING_PER_K]
    c[K_ROLLING_REF_C * stride + lane] = vehicle[V_ROLLING_REF_C]
    # the cabin and its climate control (issue 12)
    cabin = scalars[P_HVAC_ENABLED] != 0.0
    c[K_CABIN * stride + lane] = 1.0 if cabin else 0.0
    c[K_CAB_SETPOINT * stride + lane] = scalars[P_CAB_SETPOINT]
    c[K_CAB_UA * stride + lane] = scalars[P_CAB_UA]
    c[K_CAB_GAINS * stride + lane] = scalars[P_CAB_SOLAR] + scalars[P_CAB_INTERNAL]
    c[K_CAB_C_OVER_TAU * stride + lane] = scalars[P_CAB_C] / scalars[P_CAB_TAU]
    c[K_INV_C_CAB * stride + lane] = 1.0 / scalars[P_CAB_C]
    c[K_HEATER_MAX * stride + lane] = scalars[P_HEATER_MAX]
    c[K_AC_MAX * stride + lane] = scalars[P_AC_MAX]
    share = 1.0 - scalars[P_TO_PACK]
    c[K_CAB_SHARE * stride + lane] = share
    c[K_INV_CAB_SHARE * stride + lane] = 1.0 / share if share > 0.0 else 0.0
    c[K_TO_PACK * stride + lane] = scalars[P_TO_PACK]
    c[K_HEATER_COP * stride + lane] = scalars[P_HEATER_COP]
    c[K_HEATER_COP_SLOPE * stride + lane] = scalars[P_HEATER_COP_SLOPE]
    c[K_AC_COP * stride + lane] = scalars[P_AC_COP]
    c[K_AC_COP_SLOPE * stride + lane] = scalars[P_AC_COP_SLOPE]
    c[K_CAB_INITIAL * stride + lane] = scalars[P_CAB_INITIAL]
    # the heater's coolant loop (a second node between the heater and the cabin)
    c_cab = scalars[P_CAB_C]
    c_loop = scalars[P_LOOP_C]
    ua_cab = scalars[P_CAB_UA]
    k_core = scalars[P_CORE_UA]
    c[K_LOOP * stride + lane] = 1.0 if cabin and scalars[P_LOOP_ON] != 0.0 else 0.0
    c[K_CORE_UA * stride + lane] = k_core
    c[K_INV_CORE_UA * stride + lane] = 1.0 / k_core
    c[K_SUPPLY_MAX * stride + lane] = scalars[P_SUPPLY_MAX]
    c[K_LOOP_C_OVER_TAU * stride + lane] = c_loop / scalars[P_LOOP_TAU]
    c[K_INV_C_LOOP * stride + lane] = 1.0 / c_loop
    c[K_LOOP_INITIAL * stride + lane] = scalars[P_LOOP_INITIAL]
    c[K_A11 * stride + lane] = -(ua_cab + k_core) / c_cab
    c[K_A12 * stride + lane] = k_core / c_cab
    c[K_A21 * stride + lane] = k_core / c_loop
    c[K_A22 * stride + lane] = -k_core / c_loop
    c[K_DET_A * stride + lane] = ua_cab * k_core / (c_cab * c_loop)
    # the cabin's interior mass (a third node; on when its capacity and conductance are > 0)
    c_int = scalars[P_INT_C]
    g_int = scalars[P_INT_UA]
    interior = cabin and c_int > 0.0 and g_int > 0.0
    k_nodes = k_core if scalars[P_LOOP_ON] != 0.0 else 0.0
    c[K_INTERIOR * stride + lane] = 1.0 if interior else 0.0
    c[K_INT_UA * stride + lane] = g_int if interior else 0.0
    c[K_INV_C_INT * stride + lane] = 1.0 / c_int if interior else 0.0
    c[K_INT_INITIAL * stride + lane] = scalars[P_INT_INITIAL]
    c[K_N_AA * stride + lane] = -(ua_cab + (g_int if interior else 0.0) + k_nodes) / c_cab
    c[K_N_AI * stride + lane] = (g_int if interior else 0.0) / c_cab
    c[K_N_AL * stride + lane] = k_nodes / c_cab
    c[K_N_IA * stride + lane] = g_int / c_int if interior else 0.0
    c[K_N_LA * stride + lane] = k_nodes / c_loop
    c[K_N_LL * stride + lane] = -k_nodes / c_loop
    # the heater loop's automatic blower: extra core conductance up to dk at full demand
    blower = scalars[P_BLOWER_UA]
    heater_max = scalars[P_HEATER_MAX]
    c[K_BLOWER_UA * stride + lane] = blower
    c[K_BLOWER_PER_W * stride + lane] = blower / heater_max if heater_max > 0.0 else 0.0


def responsive_terms(scalars, vehicle):
    """True when some response to temperature and load (issue 11) is on: the run then takes
    the responsive version of :func:`row`. Works on one parameter set's vectors and on
    columns of many (``scalars[P_X]`` an array: the lock-step batch chooses its versions)."""
    return (
        (scalars[P_ACTIVATION_ENERGY] / GAS_CONSTANT_J_MOL_K != 0.0)
        | (scalars[P_RSOC_ON] != 0.0)
        | ((scalars[P_OCV_SHIFT] != 0.0) & (scalars[P_ENTROPIC] != 0.0))
        | (scalars[P_CUTOFF_V] > 0.0)
        | (scalars[P_CHARGE_LIMIT_W] > 0.0)
        | (scalars[P_DISCHARGE_LIMIT_W] > 0.0)
        | (vehicle[V_AIR_FROM_AMBIENT] != 0.0)
        | (vehicle[V_ACCESSORY_W] != 0.0)
        | (vehicle[V_LOSS_NOLOAD_W] != 0.0)
        | (vehicle[V_LOSS_LINEAR] != 0.0)
        | (vehicle[V_LOSS_QUADRATIC] != 0.0)
        | (vehicle[V_ROLLING_PER_K] != 0.0)
    )


def row(
    c, stride, lane, mode, temperature, soc, u_oc, i0, speed, accel, sin_grade, cos_grade, wind,
    extra_W, ambient, pressure, btms_enable, measured, use_measured, general, resistive,
    responsive, heat_W,
):  # fmt: skip
    """The physics of row ``j`` of one run, from the state at ``t_j`` and the row's inputs.

    ``c``, ``stride``, ``lane``: the run constants (:func:`run_constants`). ``mode`` is the
    previous thermostat mode, ``soc`` the row's SOC, ``u_oc`` the open-circuit voltage of the
    curve at it (at the reference temperature), ``i0`` the auxiliary current, ``extra_W``
    electrical power on top of traction (HVAC...), ``pressure`` the air pressure of the
    drive's elevation (NaN: the run's ``vehicle.elevation_m``), ``measured`` the measured
    current (used when ``use_measured``), ``heat_W`` heat into the pack from outside its own
    balance (the heater loop's share, :func:`cabin_terms`, or a drive's ``heat_W`` channel).

    ``general``, ``resistive`` and ``responsive`` say what may happen (constants of the
    caller): without ``general`` the BTMS cannot switch on and the force has the physical
    form; without ``resistive`` ``R = 0`` (Eq. 11, always feasible, no constant-voltage
    phase); without ``responsive`` every response to temperature and load of issue 11 is off
    (the paper). Leaving them out leaves out only work whose result is known.

    The responses' coefficients are evaluated from the state at ``t_j`` and held over the
    step (the exact step of Eq. 16 stays exact for them; the coupling is first order in dt):
    the Arrhenius and SOC factors of both resistances, ``U_oc(SOC, T)``, the air density of the
    ambient, the powertrain losses and accessory load, the BMS power limits.

    Returns ``(mode, btms_heat_W, btms_elec_W, force_N, current_A, feasible, cv_phase,
    voltage_V, tau, eta, u_oc_V, resistance_factor, air_density, limit)``.
    """
    soc_f = soc_factor(c, stride, lane, soc) if responsive else 1.0
    return row_at(
        c, stride, lane, mode, temperature, soc, u_oc, i0, speed, accel, sin_grade, cos_grade,
        wind, extra_W, ambient, pressure, btms_enable, measured, use_measured, general,
        resistive, responsive, heat_W, soc_f, False,
    )  # fmt: skip


def row_at(
    c, stride, lane, mode, temperature, soc, u_oc, i0, speed, accel, sin_grade, cos_grade, wind,
    extra_W, ambient, pressure, btms_enable, measured, use_measured, general, resistive,
    responsive, heat_W, soc_f, branches,
):  # fmt: skip
    """:func:`row` with the resistance's factor against SOC given, ``soc_f`` =
    :func:`soc_factor` at ``soc`` (used only when ``responsive``): the one-run loop and the
    lock-step lanes keep the table's point of their SOC (:func:`soc_segment`) and evaluate it
    with :func:`soc_factor_segment`, which gives the same bits at one point's cost.

    ``branches`` (a constant of the caller): True for a caller of one run, which may branch
    around work whose result is known (the BMS limits' roots when the current is well inside
    them, :func:`within_limits`); False in the lock-step lanes, whose loop must stay
    branch-free. The results are the same either way.

    The row in its three parts, which the lock-step lanes call one loop over the block's lanes
    each (so that a block skips the limits' roots when every lane is within them):
    :func:`row_demand` (to the current before the limits, with :func:`ambient_terms`, which
    the lanes compute only when the ambient or the pressure changes), :func:`row_limits` (the BMS
    limits, when ``responsive``), :func:`row_finish` (measured current, constant-voltage
    clip, terminal voltage, heat coefficients)."""
    rho, drag, rolling, load_a, load_c = ambient_terms(
        c, stride, lane, ambient, pressure, general, responsive
    )
    (mode, btms_heat, btms_elec, ua_total, ua_temp_sum, force, current, feasible, u_oc, r_batt,
     r_heat, factor, rho) = row_demand(
        c, stride, lane, mode, temperature, soc, u_oc, i0, speed, accel, sin_grade, cos_grade,
        wind, extra_W, ambient, btms_enable, general, resistive, responsive, soc_f, rho, drag,
        rolling, load_a, load_c, False,
    )  # fmt: skip
    if responsive:
        current, feasible, limit = row_limits(
            c, stride, lane, current, feasible, u_oc, r_batt, soc, temperature, branches
        )
    else:
        limit = LIMIT_NONE
    current, feasible, cv_phase, voltage, tau, eta, limit = row_finish(
        c, stride, lane, current, feasible, limit, u_oc, r_batt, r_heat, ua_total, ua_temp_sum,
        btms_heat, heat_W, measured, use_measured, resistive,
    )  # fmt: skip
    return (
        mode, btms_heat, btms_elec, force, current, feasible, cv_phase, voltage, tau, eta, u_oc,
        factor, rho, limit,
    )  # fmt: skip


def ambient_terms(c, stride, lane, ambient, pressure, general, responsive):
    """The terms of :func:`row_demand` that depend on the ambient and the air pressure only:
    ``(air_density, drag_factor, rolling_weight, load_a, load_c)`` (the air density from the
    ambient, the drag factor and the road-load ``C`` at it, the rolling resistance in the cold
    for ``M g mu`` and the road-load ``A``). Per run for a run of constant ambient and
    pressure: the lock-step lanes compute them when these change, not every step."""
    if general:
        load_a = c[K_LOAD_A * stride + lane]
        load_c = c[K_LOAD_C * stride + lane]
    else:
        load_a = 0.0
        load_c = 0.0
    drag = c[K_DRAG * stride + lane]
    rolling = c[K_ROLLING * stride + lane]
    if responsive:
        from_ambient = c[K_AIR_FROM_AMBIENT * stride + lane] != 0.0
        own_pressure = c[K_PRESSURE * stride + lane]
        rho_ambient = air_density(ambient, pressure if pressure == pressure else own_pressure)
        rho = rho_ambient if from_ambient else c[K_AIR_DENSITY * stride + lane]
        drag_ambient = c[K_HALF_CDA * stride + lane] * rho_ambient
        drag = drag_ambient if from_ambient else drag
        load_c_ambient = load_c * (rho_ambient * c[K_INV_AIR_DENSITY * stride + lane])
        load_c = load_c_ambient if from_ambient else load_c
        # rolling resistance in the cold: one factor for M g mu and for the road-load A
        # (x*1.0 is x: with the term off the force is unchanged to the bit)
        cold = rolling_factor(
            ambient, c[K_ROLLING_PER_K * stride + lane], c[K_ROLLING_REF_C * stride + lane]
        )
        rolling = rolling * cold
        load_a = load_a * cold
    else:
        rho = c[K_AIR_DENSITY * stride + lane]
    return rho, drag, rolling, load_a, load_c


def row_demand(
    c, stride, lane, mode, temperature, soc, u_oc, i0, speed, accel, sin_grade, cos_grade, wind,
    extra_W, ambient, btms_enable, general, resistive, responsive, soc_f, rho, drag, rolling,
    load_a, load_c, no_btms,
):  # fmt: skip
    """The first part of :func:`row_at`: thermostat and BTMS, the responses' factors, the
    force, the power asked of the pack and its current before the BMS limits; ``rho``,
    ``drag``, ``rolling``, ``load_a``, ``load_c`` are :func:`ambient_terms` at the row's
    ambient and pressure. ``no_btms`` (a constant of the caller, with ``general``): no run of
    the caller can switch its BTMS on (heating and cooling thresholds at -inf and inf), so the
    thermostat, whose mode stays off, is left out (the lock-step lanes' blocks of such runs;
    :func:`row_at` passes False).

    Returns ``(mode, btms_heat_W, btms_elec_W, ua_total, ua_temp_sum, force_N, current_A,
    feasible, u_oc_V, r_batt, r_heat, resistance_factor, air_density)``."""
    ua = c[K_UA * stride + lane]
    if general and not no_btms:
        mode = thermostat(
            mode, temperature, btms_enable, c[K_HEAT_ON * stride + lane],
            c[K_HEAT_OFF * stride + lane], c[K_COOL_ON * stride + lane],
            c[K_COOL_OFF * stride + lane],
        )  # fmt: skip
        btms_heat, btms_elec, ua_total, ua_temp_sum = btms_terms(
            mode, ambient, ua, c[K_HEAT_W * stride + lane], c[K_HEAT_ELEC * stride + lane],
            c[K_COOL_W * stride + lane], c[K_COOL_ELEC * stride + lane],
            c[K_UA_COOL * stride + lane], c[K_UA_COOL_SINK * stride + lane],
        )  # fmt: skip
    else:
        # the mode stays off: without general no run can switch its BTMS on, with no_btms
        # (heat_on = -inf, cool_on = inf in every run of the caller) neither; these are
        # btms_terms of the off mode, the thermostat's own result there, to the bit
        btms_heat, btms_elec, ua_total, ua_temp_sum = btms_terms(
            MODE_OFF, ambient, ua, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0
        )
    if general:
        road_load = c[K_ROAD * stride + lane] != 0.0
        load_b = c[K_LOAD_B * stride + lane]
    else:
        road_load = False
        load_b = 0.0
    r_batt = c[K_R_BATT * stride + lane]
    r_heat = c[K_R_HEAT * stride + lane]
    if responsive:
        # R(T, SOC) = R_ref f_T(T) f_SOC(SOC): one factor, at the row's T and SOC (x*1.0 is x)
        arrhenius = resistance_factor(
            temperature, c[K_EA_OVER_RG * stride + lane], c[K_INV_T_REF * stride + lane]
        )
        factor = arrhenius * soc_f
        r_batt = r_batt * factor
        r_heat = r_heat * factor
        u_oc = ocv_at_temperature(
            u_oc, temperature, c[K_OCV_SLOPE * stride + lane], c[K_T_REF * stride + lane]
        )
    else:
        factor = 1.0
    force = traction_force(
        speed, accel, sin_grade, cos_grade, wind, road_load, c[K_INERTIA * stride + lane],
        c[K_WEIGHT * stride + lane], rolling, drag, load_a, load_b, load_c,
    )  # fmt: skip
    if responsive:
        traction = drive_power(
            force, speed, c[K_INV_EFF_DRIVE * stride + lane], c[K_INV_EFF_REGEN * stride + lane],
            c[K_LOSS_C0 * stride + lane], c[K_LOSS_C1 * stride + lane],
            c[K_LOSS_C2 * stride + lane],
        )  # fmt: skip
        power = battery_demand(traction, extra_W, btms_elec) + c[K_ACCESSORY_W * stride + lane]
    else:
        traction = traction_power(
            force, speed, c[K_INV_EFF_DRIVE * stride + lane], c[K_INV_EFF_REGEN * stride + lane]
        )
        power = battery_demand(traction, extra_W, btms_elec)
    current, feasible = solve_current(u_oc, i0, power, r_batt, resistive)
    return (
        mode, btms_heat, btms_elec, ua_total, ua_temp_sum, force, current, feasible, u_oc,
        r_batt, r_heat, factor, rho,
    )  # fmt: skip


def row_limits(c, stride, lane, current, feasible, u_oc, r_batt, soc, temperature, branches):
    """The BMS limits of :func:`row_at` (:func:`charge_limit`, :func:`discharge_limit` at the
    row's SOC and temperature) on the current of :func:`row_demand`: ``(current, feasible,
    limit)``. With ``branches`` (a constant of the caller) the limits' two roots are skipped
    where :func:`within_limits` holds (the same result). Where :func:`within_limit_bounds`
    holds, this returns ``(current, feasible, LIMIT_NONE)``: the lock-step lanes skip the
    call for a block whose every active lane is within the bounds."""
    charge_W = charge_limit(
        soc, temperature, c[K_CHARGE_W * stride + lane], c[K_CHARGE_TAPER * stride + lane],
        c[K_LIMIT_COLD * stride + lane], c[K_LIMIT_WARM * stride + lane],
        c[K_CHARGE_COLD * stride + lane],
    )  # fmt: skip
    discharge_W = discharge_limit(
        soc, temperature, c[K_DISCHARGE_W * stride + lane],
        c[K_DISCHARGE_TAPER * stride + lane], c[K_SOC_FLOOR * stride + lane],
        c[K_DISCHARGE_FLOOR * stride + lane], c[K_LIMIT_COLD * stride + lane],
        c[K_LIMIT_WARM * stride + lane], c[K_DISCHARGE_COLD * stride + lane],
    )  # fmt: skip
    if branches and within_limits(current, u_oc, r_batt, charge_W, discharge_W):
        limit = LIMIT_NONE  # what limit_current gives here, without its two roots
    else:
        current, limit = limit_current(current, u_oc, r_batt, charge_W, discharge_W)
    # a demand the BMS caps at its discharge limit is served (at the limit), not infeasible
    feasible = feasible | (limit == LIMIT_TRACE_MISS)
    return current, feasible, limit


def row_finish(
    c, stride, lane, current, feasible, limit, u_oc, r_batt, r_heat, ua_total, ua_temp_sum,
    btms_heat, heat_W, measured, use_measured, resistive,
):  # fmt: skip
    """The last part of :func:`row_at`, after the limits: the measured current when used, the
    constant-voltage clip, the terminal voltage and the heat coefficients. Returns
    ``(current_A, feasible, cv_phase, voltage_V, tau, eta, limit)``."""
    current = measured if use_measured else current
    limit = LIMIT_NONE if use_measured else limit
    feasible = feasible | use_measured
    if resistive:
        current, cv_phase = cv_clip(current, u_oc, r_batt, c[K_V_MAX * stride + lane])
    else:
        cv_phase = False
    voltage = terminal_voltage(u_oc, r_batt, current)
    tau, eta = heat_coefficients(
        current, ua_total, ua_temp_sum, btms_heat + heat_W, r_heat, c[K_ENTROPIC * stride + lane],
        c[K_ENTROPIC_OFFSET * stride + lane], c[K_Q0 * stride + lane],
        c[K_INV_C_THERM * stride + lane],
    )  # fmt: skip
    return current, feasible, cv_phase, voltage, tau, eta, limit


def advance(temperature, charge_Ah, energy_Wh, soc, tau, eta, current, voltage, dt, phi_value,
            soc_per_As):  # fmt: skip
    """The state after ``dt`` at the row's current (zero-order hold).

    Temperature by :func:`temperature_step`; charge ``+= i*dt`` [Ah] (Eq. 18), energy
    ``+= U*i*dt`` [Wh] (Eq. 19), SOC ``-= 100*i*dt/(3600*C_Ah)`` (Eq. 21, corrected).
    Returns ``(temperature, charge_Ah, energy_Wh, soc)``.
    """
    new_temperature = temperature_step(temperature, tau, eta, dt, phi_value)
    charge_As = current * dt
    new_charge = charge_Ah + charge_As * HOURS_PER_SECOND
    new_energy = energy_Wh + voltage * charge_As * HOURS_PER_SECOND
    new_soc = soc - charge_As * soc_per_As
    return new_temperature, new_charge, new_energy, new_soc


def distance_step(distance_km, speed, dt):
    """Distance after ``dt`` at the row's speed [km] (Eq. 20)."""
    return distance_km + speed * dt * KM_PER_M


def motion_row(time_s, speed_mps, j, n, interval):
    """``(speed, acceleration)`` row ``j`` of a drive of ``n`` samples is computed with, in the
    convention of :func:`evtherm.vehicle.step_motion` (the documented NumPy function, held
    equal to this by ``tests/test_output_check.py``): ``interval`` False (the paper, Eq. 15),
    the sample speed and the backward difference (0 at the first row); True, the interval's
    mean speed and its acceleration (the last row, held over nothing, the last speed and 0)."""
    if interval:
        if j < n - 1:
            return (
                0.5 * (speed_mps[j] + speed_mps[j + 1]),
                (speed_mps[j + 1] - speed_mps[j]) / (time_s[j + 1] - time_s[j]),
            )
        return speed_mps[j], 0.0
    if j == 0:
        return speed_mps[0], 0.0
    return speed_mps[j], (speed_mps[j] - speed_mps[j - 1]) / (time_s[j] - time_s[j - 1])

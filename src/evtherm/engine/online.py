"""One sample at a time: the step of :mod:`.step` on a preallocated state vector.

:func:`online_step` is the compiled function behind :class:`evtherm.online.OnlineStepper`;
code compiled with numba can call it directly on the state vector (it allocates nothing).
"""

from __future__ import annotations

import math

from .layout import (
    C_CONSTANTS,
    C_INTEGRATOR,
    C_INTERVAL,
    C_USE_MEASURED,
    INTEGRATOR_EXACT,
    K_CAB_INITIAL,
    K_CABIN,
    K_CUTOFF_V,
    K_I0,
    K_INT_INITIAL,
    K_INTERIOR,
    K_LOOP,
    K_LOOP_INITIAL,
    K_RESPONSIVE,
    K_SOC_FLOOR,
    K_SOC_PER_AS,
    LIMIT_REGEN,
    LIMIT_TRACE_MISS,
    X_BTMS_ELEC,
    X_CAB_ETA,
    X_CAB_TAU,
    X_CABIN,
    X_CHARGE_AH,
    X_CURRENT,
    X_DISTANCE_KM,
    X_ENERGY_WH,
    X_ETA,
    X_ETA_NEG_COUNT,
    X_HVAC_ELEC,
    X_INFEASIBLE_COUNT,
    X_INT_RATE,
    X_INTERIOR,
    X_LIMIT,
    X_LOOP,
    X_LOOP_RATE,
    X_MODE,
    X_OCV,
    X_PREV_AMBIENT,
    X_PREV_BTMS,
    X_PREV_GRADE,
    X_PREV_POWER,
    X_PREV_WIND,
    X_R_FACTOR,
    X_SOC,
    X_SPEED,
    X_STARTED,
    X_STATUS,
    X_STEPS,
    X_TAU,
    X_TEMPERATURE,
    X_TIME_S,
    X_VOLTAGE,
)
from .step import (
    advance,
    below_cutoff,
    cabin_step,
    cabin_terms,
    distance_step,
    interp_offset,
    loop_phi,
    loop_step,
    loop_terms,
    nodes_phi,
    nodes_step,
    nodes_terms,
    phi,
    row,
)

FLAG_SOC_FLOOR = 1
FLAG_INFEASIBLE = 2
FLAG_ETA_NEGATIVE = 4
FLAG_REGEN_LIMITED = 8  # the BMS charge limit cut regeneration (friction brakes take the rest)
FLAG_TRACE_MISS = 16  # the BMS discharge limit kept the car from the demanded power
FLAG_VOLTAGE_CUTOFF = 32  # the terminal voltage under load is below battery.cutoff_voltage_V


def online_step(state, config, ocv_table_V, value, ambient_C, dt_s, grade, wind_mps, power_W,
                btms_enable):  # fmt: skip
    """Advance the online state by one sample, in place, without allocating.

    Parameters
    ----------
    state : numpy.ndarray
        State vector (``X_*``, length ``N_STATE``), updated in place.
    config : numpy.ndarray
        Configuration vector (``C_*``: the run constants ``K_*``, then flags).
    ocv_table_V : numpy.ndarray
        Open-circuit voltage on a uniform SOC grid [V] (one entry when constant).
    value : float
        Speed [m/s], or battery current [A] (discharge positive) when the configuration says
        the current is measured.
    ambient_C : float
        Ambient temperature at this sample [C].
    dt_s : float
        Time since the previous sample [s] (ignored on the first call).
    grade : float
        Road grade, rise over run [-].
    wind_mps : float
        Headwind [m/s].
    power_W : float
        Extra electrical demand (HVAC, ...) [W].
    btms_enable : float
        > 0 where the thermal-management system may run.

    Returns
    -------
    int
        Status flags of this sample: 1 SOC at or below the floor, 2 infeasible demand (clipped
        to the maximum-power point), 4 eta < 0, 8 regeneration limited by the BMS, 16 demand
        above the BMS discharge limit (trace miss), 32 terminal voltage below the cut-off.

    Notes
    -----
    The first call returns the state at the first sample, as row 0 of a run. In the paper's
    convention (``vehicle.interval_speed = 0``) call ``k`` first advances the state held since
    the previous sample over ``dt_s`` (zero-order hold, the same :func:`.step.advance` as the
    loop) and then computes the row at the new sample (:func:`.step.row`): the values are row
    ``k`` of a run. In the interval convention the row of the interval ``[t_{k-1}, t_k]``
    needs sample ``k``'s speed: call ``k`` computes that row from the state and inputs of
    sample ``k - 1`` (row ``k - 1`` of a run) and advances over it, so the state is that of
    row ``k`` of a run and the current, voltage and flags are those of the interval just
    ended (row ``k - 1``); the first call gives the row at rest (no acceleration).
    """
    use_measured = config[C_USE_MEASURED] > 0.0
    exact = int(config[C_INTEGRATOR]) == INTEGRATOR_EXACT
    interval = config[C_INTERVAL] > 0.0 and not use_measured
    speed = 0.0 if use_measured else value
    started = state[X_STARTED] > 0.0
    if config[C_CONSTANTS + K_CABIN] != 0.0 and not started:
        # the cabin (issue 12): its start, soaked at the first ambient unless set
        cabin0 = config[C_CONSTANTS + K_CAB_INITIAL]
        state[X_CABIN] = cabin0 if cabin0 == cabin0 else ambient_C
        loop0 = config[C_CONSTANTS + K_LOOP_INITIAL]
        state[X_LOOP] = loop0 if loop0 == loop0 else ambient_C
        # the interior mass (a third node), at the cabin's start unless set
        interior0 = config[C_CONSTANTS + K_INT_INITIAL]
        state[X_INTERIOR] = interior0 if interior0 == interior0 else state[X_CABIN]
        if config[C_CONSTANTS + K_INTERIOR] != 0.0 and config[C_CONSTANTS + K_LOOP] == 0.0:
            state[X_LOOP] = 0.0  # the decoupled loop node of nodes_step (its rate 0)
    if interval and started:
        # the row of the interval [t_{k-1}, t_k] just ended: the state and inputs of sample
        # k-1 with the interval's mean speed and acceleration (vehicle.step_motion), then
        # the step over it
        dt = dt_s
        previous = state[X_SPEED]  # the previous sample's speed
        flags = _row_into(
            state, config, ocv_table_V, 0.5 * (previous + speed), (speed - previous) / dt,
            value, state[X_PREV_AMBIENT], state[X_PREV_GRADE], state[X_PREV_WIND],
            state[X_PREV_POWER], state[X_PREV_BTMS], use_measured,
        )  # fmt: skip
        _advance_state(state, config, dt, exact, 0.5 * (previous + speed))
        if state[X_SOC] <= config[C_CONSTANTS + K_SOC_FLOOR]:
            flags |= FLAG_SOC_FLOOR
        state[X_STATUS] = flags
    elif interval:
        # the first sample: nothing has happened yet; the row at rest in the interval's sense
        # (the speed of the sample, no acceleration) until the next sample says more. The
        # thermostat mode is not committed: the first interval's row starts from it again.
        mode = state[X_MODE]
        infeasible_count = state[X_INFEASIBLE_COUNT]
        eta_count = state[X_ETA_NEG_COUNT]
        flags = _row_into(
            state, config, ocv_table_V, speed, 0.0, value, ambient_C, grade, wind_mps,
            power_W, btms_enable, use_measured,
        )  # fmt: skip
        state[X_MODE] = mode
        state[X_INFEASIBLE_COUNT] = infeasible_count
        state[X_ETA_NEG_COUNT] = eta_count
        state[X_STARTED] = 1.0
    else:
        if started:
            _advance_state(state, config, dt_s, exact, state[X_SPEED])
            accel = (speed - state[X_SPEED]) / dt_s
        else:
            accel = 0.0
            state[X_STARTED] = 1.0
        flags = _row_into(
            state, config, ocv_table_V, speed, accel, value, ambient_C, grade, wind_mps,
            power_W, btms_enable, use_measured,
        )  # fmt: skip
    state[X_SPEED] = speed
    state[X_PREV_AMBIENT] = ambient_C
    state[X_PREV_GRADE] = grade
    state[X_PREV_WIND] = wind_mps
    state[X_PREV_POWER] = power_W
    state[X_PREV_BTMS] = btms_enable
    state[X_STEPS] += 1.0
    return flags


def _advance_state(state, config, dt, exact, speed):
    """The step of the held row over ``dt`` (:func:`.step.advance`), distance at ``speed``."""
    eta = state[X_ETA]
    temperature, charge, energy, soc = advance(
        state[X_TEMPERATURE], state[X_CHARGE_AH], state[X_ENERGY_WH], state[X_SOC],
        state[X_TAU], eta, state[X_CURRENT], state[X_VOLTAGE], dt,
        phi(-eta * dt) if exact else 1.0, config[C_CONSTANTS + K_SOC_PER_AS],
    )  # fmt: skip
    state[X_TEMPERATURE] = temperature
    state[X_CHARGE_AH] = charge
    state[X_ENERGY_WH] = energy
    state[X_SOC] = soc
    state[X_DISTANCE_KM] = distance_step(state[X_DISTANCE_KM], speed, dt)
    state[X_TIME_S] += dt
    if config[C_CONSTANTS + K_INTERIOR] != 0.0:
        # the interior mass: X_CAB_TAU, X_INT_RATE, X_LOOP_RATE hold the nodes' rates
        p = nodes_phi(config, 1, C_CONSTANTS, dt, exact)
        cabin_C, interior_C, loop_C = nodes_step(
            state[X_CABIN], state[X_INTERIOR], state[X_LOOP], state[X_CAB_TAU],
            state[X_INT_RATE], state[X_LOOP_RATE], dt, p[0], p[1], p[2], p[3], p[4], p[5],
            p[6], p[7], p[8],
        )  # fmt: skip
        state[X_CABIN] = cabin_C
        state[X_INTERIOR] = interior_C
        state[X_LOOP] = loop_C
    elif config[C_CONSTANTS + K_LOOP] != 0.0:
        # the heater loop: X_CAB_TAU, X_CAB_ETA hold the two nodes' rates at the row
        alpha, beta = loop_phi(config, 1, C_CONSTANTS, dt, exact)
        cabin_C, loop_C = loop_step(
            config, 1, C_CONSTANTS, state[X_CABIN], state[X_LOOP], state[X_CAB_TAU],
            state[X_CAB_ETA], dt, alpha, beta,
        )  # fmt: skip
        state[X_CABIN] = cabin_C
        state[X_LOOP] = loop_C
    elif config[C_CONSTANTS + K_CABIN] != 0.0:
        state[X_CABIN] = cabin_step(state[X_CABIN], state[X_CAB_TAU], state[X_CAB_ETA], dt, exact)


def _row_into(state, config, ocv_table_V, speed, accel, value, ambient_C, grade, wind_mps,
              power_W, btms_enable, use_measured):  # fmt: skip
    """:func:`.step.row` at the state's temperature and SOC, its results into the state;
    returns the row's flags."""
    temperature = state[X_TEMPERATURE]
    soc = state[X_SOC]
    alpha = math.atan(grade)
    u_curve = interp_offset(ocv_table_V, 0, ocv_table_V.shape[0], soc)
    extra = power_W
    heat = 0.0
    if config[C_CONSTANTS + K_CABIN] != 0.0:
        if config[C_CONSTANTS + K_INTERIOR] != 0.0:
            # the interior mass: X_CAB_TAU, X_INT_RATE, X_LOOP_RATE hold the nodes' rates
            hvac_elec, to_pack, _heater, _cooler, cab_tau, int_rate, loop_rate = nodes_terms(
                config, 1, C_CONSTANTS, state[X_CABIN], state[X_INTERIOR], state[X_LOOP],
                ambient_C,
            )  # fmt: skip
            cab_eta = 0.0
            state[X_INT_RATE] = int_rate
            state[X_LOOP_RATE] = loop_rate
        elif config[C_CONSTANTS + K_LOOP] != 0.0:
            # the heater loop: X_CAB_TAU, X_CAB_ETA hold the two nodes' rates
            hvac_elec, to_pack, _heater, _cooler, cab_tau, cab_eta = loop_terms(
                config, 1, C_CONSTANTS, state[X_CABIN], state[X_LOOP], ambient_C
            )
        else:
            hvac_elec, to_pack, _heater, _cooler, cab_tau, cab_eta = cabin_terms(
                config, 1, C_CONSTANTS, state[X_CABIN], ambient_C
            )
        extra = extra + hvac_elec
        heat = to_pack
        state[X_CAB_TAU] = cab_tau
        state[X_CAB_ETA] = cab_eta
        state[X_HVAC_ELEC] = hvac_elec
    (mode, btms_heat, btms_elec, force, current, feasible, cv_phase, voltage, tau, eta, u_oc,
     r_factor, _rho, limit) = row(
        config, 1, C_CONSTANTS, int(state[X_MODE]), temperature, soc, u_curve,
        config[C_CONSTANTS + K_I0], speed, accel, math.sin(alpha), math.cos(alpha), wind_mps,
        extra, ambient_C, math.nan, btms_enable, value, use_measured, True, True,
        config[C_CONSTANTS + K_RESPONSIVE] != 0.0, heat,
    )  # fmt: skip
    flags = 0
    if limit == LIMIT_REGEN:
        flags |= FLAG_REGEN_LIMITED
    if limit == LIMIT_TRACE_MISS:
        flags |= FLAG_TRACE_MISS
    if below_cutoff(voltage, current, config[C_CONSTANTS + K_CUTOFF_V]):
        flags |= FLAG_VOLTAGE_CUTOFF
    if not feasible:
        flags |= FLAG_INFEASIBLE
        state[X_INFEASIBLE_COUNT] += 1.0
    if eta < 0.0:
        flags |= FLAG_ETA_NEGATIVE
        state[X_ETA_NEG_COUNT] += 1.0
    if soc <= config[C_CONSTANTS + K_SOC_FLOOR]:
        flags |= FLAG_SOC_FLOOR
    state[X_MODE] = mode
    state[X_CURRENT] = current
    state[X_VOLTAGE] = voltage
    state[X_OCV] = u_oc
    state[X_TAU] = tau
    state[X_ETA] = eta
    state[X_BTMS_ELEC] = btms_elec
    state[X_R_FACTOR] = r_factor
    state[X_LIMIT] = limit
    state[X_STATUS] = flags
    return flags

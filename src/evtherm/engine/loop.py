"""One run: the time loop that strings the step functions of :mod:`.step` together.

:func:`run` is the loop of :func:`evtherm.simulate` and :func:`evtherm.batch.run_arrays`;
:func:`runs_kernel` runs many of them in parallel (``prange`` over runs, the ``layout="runs"``
path of the batch, and the fallback of a lock-step lane that must stop at an infeasible
demand). Only bookkeeping lives here (rows, summary accumulators, stop tests); the physics of a
row is :func:`.step.row` and the step to the next row :func:`.step.advance`.
"""

from __future__ import annotations

import math

import numpy as np

from .arrays import magnitude
from .layout import (
    INTEGRATOR_EXACT,
    K_CAB_INITIAL,
    K_CABIN,
    K_COOL_ON,
    K_CUTOFF_V,
    K_HEAT_ON,
    K_I_CUTOFF,
    K_INT_INITIAL,
    K_INTERIOR,
    K_LOOP,
    K_LOOP_INITIAL,
    K_R_BATT,
    K_RESPONSIVE,
    K_ROAD,
    K_SOC_FLOOR,
    K_SOC_PER_AS,
    K_SOC_TARGET,
    LIMIT_NONE,
    LIMIT_REGEN,
    LIMIT_TRACE_MISS,
    MODE_OFF,
    N_CONSTANTS,
    O_AIR_DENSITY,
    O_BTMS_ELEC,
    O_BTMS_HEAT,
    O_CABIN,
    O_CHARGE,
    O_CURRENT,
    O_DISTANCE,
    O_ENERGY,
    O_ETA,
    O_FORCE,
    O_HEAT_TO_PACK,
    O_HVAC_ELEC,
    O_HVAC_HEAT,
    O_INTERIOR,
    O_LIMIT,
    O_LOOP,
    O_MODE,
    O_OCV,
    O_R_FACTOR,
    O_SOC,
    O_TEMPERATURE,
    O_VOLTAGE,
    ON_INFEASIBLE_STOP,
    P_COOL_ON,
    P_HEAT_ON,
    P_HVAC_ENABLED,
    ROWS_VARYING,
    S_BELOW_DIST,
    S_BELOW_DIST_PREV,
    S_BELOW_ROW,
    S_BELOW_SOC,
    S_BELOW_SOC_PREV,
    S_BELOW_TIME,
    S_BELOW_TIME_PREV,
    S_BTMS_ENERGY_J,
    S_CABIN_LAST,
    S_CHARGE_AH,
    S_CURRENT_MAX,
    S_CURRENT_MIN,
    S_CURRENT_SQ_SUM,
    S_CUTOFF_ROW,
    S_DISTANCE_KM,
    S_ENERGY_WH,
    S_ETA_NEG_COUNT,
    S_ETA_NEG_ROW,
    S_FLOOR_ROW,
    S_HVAC_ENERGY_J,
    S_INFEASIBLE_ROW,
    S_REGEN_LIMITED_S,
    S_ROWS,
    S_SOC_FIRST,
    S_SOC_LAST,
    S_SOC_MAX,
    S_STATUS,
    S_TEMP_FIRST,
    S_TEMP_LAST,
    S_TEMP_MAX,
    S_TEMP_MIN,
    S_TIME_FIRST,
    S_TIME_LAST,
    S_TRACE_MISS_S,
    S_VOLTAGE_MAX,
    S_VOLTAGE_MIN,
    STATUS_COMPLETE,
    STATUS_INFEASIBLE,
    STATUS_SOC_FLOOR,
    STATUS_TARGET,
    STATUS_VOLTAGE_CUTOFF,
    V_AUX_CURRENT_A,
    V_ROAD_LOAD,
    pack_scalars,
    pack_vehicle,
)
from .step import (
    advance,
    below_cutoff,
    cabin_step,
    cabin_terms,
    distance_step,
    in_segment,
    interp_segment,
    loop_phi,
    loop_step,
    loop_terms,
    motion_row,
    nodes_phi,
    nodes_step,
    nodes_terms,
    phi,
    responsive_terms,
    row_at,
    run_constants,
    soc_factor_segment,
    soc_segment,
    table_position,
    table_segment,
)

#: ``range`` in plain Python; :mod:`.compile` gives the compiled kernels ``numba.prange``.
prange = range

#: The version of :func:`run` (and of the batch kernels that call it): True decides at run
#: time whether the BTMS thermostat and road-load form (``GENERAL``), the responses to
#: temperature and load (``RESPONSIVE``) and the cabin (``CABIN``) are in the step; False
#: leaves them out at compile time. :mod:`.compile` compiles a version with these names set,
#: once per version (:func:`run_version` picks the lean or the full one); the plain-Python
#: module keeps them True. Leaving out only work whose result is known, every version gives
#: the same results to the bit; a version without a part the run needs raises instead.
VERSION_GENERAL = True
VERSION_RESPONSIVE = True
VERSION_CABIN = True


#: ``motion`` of :func:`run`: ``speed_mps`` and ``accel_mps2`` are the rows' speed and
#: acceleration (a batch computes them beforehand), or the drive's sample speeds, the rows'
#: computed in the loop (:func:`.step.motion_row`) in the paper's or the interval's convention
MOTION_ROWS = 0
MOTION_PAPER = 1
MOTION_INTERVAL = 2


def run_parts(scalars, vehicle):
    """``{"general": ..., "responsive": ..., "cabin": ...}``: whether a run with these
    parameter vectors uses the BTMS thermostat or road-load form, a response to temperature
    and load, the cabin: the same tests as :func:`run` makes on its run constants, elementwise
    on the columns of many sets (``scalars[P_X]`` an array)."""
    general = ~(
        (np.asarray(scalars[P_HEAT_ON]) == -math.inf)
        & (np.asarray(scalars[P_COOL_ON]) == math.inf)
        & (np.asarray(vehicle[V_ROAD_LOAD]) <= 0.0)
    )
    responsive = np.asarray(responsive_terms(scalars, vehicle))
    cabin = np.asarray(scalars[P_HVAC_ENABLED]) != 0.0
    return {"general": general, "responsive": responsive, "cabin": cabin}


def run_version(scalars, vehicle) -> tuple[bool, bool, bool]:
    """The compiled version ``(general, responsive, cabin)`` for runs with these parameter
    vectors (for the columns of many sets: one version for all of them).

    Two versions are used: the paper's step alone, ``(False, False, False)``, when no run needs
    any part (:func:`run_parts`), and the full one, every part decided at run time, otherwise.
    Measured (docs/performance.md, "Session 4"): leaving out all three parts runs the paper's
    model 1.7x faster; leaving out only the cabin for the default preset, 4 %, which does not
    pay for one more compile of each kernel."""
    parts = run_parts(scalars, vehicle)
    if any(bool(np.any(parts[k])) for k in ("general", "responsive", "cabin")):
        return (True, True, True)
    return (False, False, False)


def params_version(params) -> tuple[bool, bool, bool]:
    """:func:`run_version` of one parameter set, computed once and kept on it (a parameter
    set is immutable; the run options a caller sets in its vectors do not change it)."""
    cached = params.__dict__.get("_run_version")
    if cached is None:
        cached = run_version(pack_scalars(params), pack_vehicle(params))
        object.__setattr__(params, "_run_version", cached)
    return cached


def run_plain(
    time_s, speed_mps, motion, aux_current_A, ambient_C, ocv_table_V, scalars, vehicle, t0_C,
    soc0_pct, integrator, on_infeasible, stop_at_floor, out, write_rows, summary, c, written,
):  # fmt: skip
    """:func:`run` on a drive without channels (no grade, wind, extra power or heat, a
    constant ambient and auxiliary current, the run's own air pressure, the BTMS enabled, the
    current from the speed): :func:`evtherm.simulate`'s common case, in half the arguments
    (the call's cost is about 45 ns an argument). Returns :func:`run`'s four results and
    :func:`.arrays.magnitude` of the rows ``written`` (int64 row indices) over the rows run,
    the bound simulate() checks its outputs by, in the same call (0.0 for no rows)."""
    zero = np.zeros(1)
    one = np.ones(1)
    rows, status, infeasible_row, floor_row = run(
        time_s, speed_mps, zero, zero, one, zero, 0, zero, 0, zero, 0, aux_current_A, 0,
        ambient_C, 0, np.full(1, math.nan), 0, zero, False, one, 0, ocv_table_V, scalars,
        vehicle, t0_C, soc0_pct, integrator, on_infeasible, stop_at_floor, out, write_rows,
        summary, c, motion,
    )  # fmt: skip
    return rows, status, infeasible_row, floor_row, magnitude(out, written, rows)


def run(
    time_s, speed_mps, accel_mps2, sin_grade, cos_grade, wind_mps, grade_stride, extra_W,
    extra_stride, heat_W, heat_stride, aux_current_A, aux_stride, ambient_C, ambient_stride,
    pressure_Pa, pressure_stride, measured_current_A, use_measured, btms_enable, btms_stride,
    ocv_table_V, scalars, vehicle, t0_C, soc0_pct, integrator, on_infeasible, stop_at_floor, out,
    write_rows, summary, c, motion=MOTION_ROWS,
):  # fmt: skip
    """The one time loop. Inputs indexed ``x[j * stride]`` (stride 1, or 0: a constant channel).

    The traction demand is computed from the speed, acceleration, grade (its sine and cosine)
    and wind and the ``vehicle`` vector; ``extra_W`` is electrical power added to it, ``heat_W``
    heat into the pack from outside its own balance (a drive's ``heat_W`` channel); with the
    cabin on (``hvac.enabled``) the climate control's power and heat are added to both;
    ``pressure_Pa`` is the air pressure of the drive's elevation (NaN: the run's
    ``vehicle.elevation_m``). Rows are written to ``out[:, j]`` when ``write_rows``; the
    summary vector is always filled; ``c`` (``N_CONSTANTS`` long) receives the run constants.
    A discharge whose terminal voltage falls below the cut-off ends the run there
    (``STATUS_VOLTAGE_CUTOFF``) when ``stop_at_floor``, as the SOC floor does. Every argument
    may also be a list (of lists for ``out``): plain Python then runs on floats, not NumPy
    scalars (several times faster; :func:`evtherm.engine.compile.kernel` does it for a plain
    run). Returns ``(rows, status, infeasible_row, floor_row)``.

    ``motion`` (:data:`MOTION_ROWS` when left out, a constant the compiled loop is pruned by):
    ``speed_mps`` and ``accel_mps2`` are the rows' speed and acceleration, as a batch computes
    them beforehand; :data:`MOTION_PAPER` or :data:`MOTION_INTERVAL` (:func:`evtherm.simulate`):
    ``speed_mps`` holds the drive's sample speeds and the loop computes each row's in that
    convention (:func:`.step.motion_row`), ``accel_mps2`` is not read.
    """
    n = len(time_s)
    # a channel's row j is x[j & mask]: mask -1 (every bit) for stride 1, 0 for stride 0; an
    # index known not negative, which spares the wraparound of a negative one on every load
    for stride in (grade_stride, extra_stride, heat_stride, aux_stride, ambient_stride,
                   pressure_stride, btms_stride):  # fmt: skip
        if stride != 0 and stride != 1:
            raise ValueError("engine.loop.run: a channel's stride is 0 or 1")
    grade_mask = -grade_stride
    extra_mask = -extra_stride
    heat_mask = -heat_stride
    aux_mask = -aux_stride
    ambient_mask = -ambient_stride
    pressure_mask = -pressure_stride
    btms_mask = -btms_stride
    run_constants(scalars, vehicle, c, 1, 0)
    soc_floor = c[K_SOC_FLOOR]
    soc_target = c[K_SOC_TARGET]
    i_cutoff = c[K_I_CUTOFF]
    soc_per_As = c[K_SOC_PER_AS]
    cutoff_V = c[K_CUTOFF_V]
    responsive = c[K_RESPONSIVE] != 0.0
    n_ocv = len(ocv_table_V)
    # the row's version: without a BTMS that can switch on and with the physical force form,
    # step.row leaves out the thermostat and the road-load form (their results are known)
    general = not (c[K_HEAT_ON] == -math.inf and c[K_COOL_ON] == math.inf and c[K_ROAD] == 0.0)
    exact = integrator == INTEGRATOR_EXACT
    resistive = c[K_R_BATT] != 0.0
    stop_infeasible = on_infeasible == ON_INFEASIBLE_STOP
    # the cabin (issue 12): its state, soaked at the first ambient unless set
    cabin = c[K_CABIN] != 0.0
    if (
        (general and not VERSION_GENERAL)
        or (responsive and not VERSION_RESPONSIVE)
        or (cabin and not VERSION_CABIN)
    ):
        raise ValueError("engine.loop.run: this compiled version lacks a part the run needs")
    # a compiled version without a part: a constant False, the part's code left out (numba
    # prunes the branch on a global constant)
    if not VERSION_GENERAL:
        general = False
    if not VERSION_RESPONSIVE:
        responsive = False
    if not VERSION_CABIN:
        cabin = False
    cabin_C = c[K_CAB_INITIAL]
    if cabin and not cabin_C == cabin_C:
        cabin_C = ambient_C[0]
    # the heater's coolant loop between the heater and the cabin, soaked alike unless set
    heater_loop = c[K_LOOP] != 0.0  # K_LOOP is 1 only with the cabin on
    if not VERSION_CABIN:
        heater_loop = False
    loop_C = c[K_LOOP_INITIAL]
    if heater_loop and not loop_C == loop_C:
        loop_C = ambient_C[0]
    # the cabin's interior mass (a third node), at the cabin's start unless set
    interior = c[K_INTERIOR] != 0.0  # K_INTERIOR is 1 only with the cabin on
    if not VERSION_CABIN:
        interior = False
    interior_C = c[K_INT_INITIAL]
    if interior and not interior_C == interior_C:
        interior_C = cabin_C
    if interior and not heater_loop:
        loop_C = 0.0  # the decoupled loop node of nodes_step (its rate 0)
    int_rate = 0.0
    loop_rate = 0.0
    nodes_dt = math.nan
    n00 = n01 = n02 = n10 = n11 = n12 = n20 = n21 = n22 = 0.0
    hvac_elec = 0.0
    to_pack = 0.0
    hvac_heat = 0.0
    cab_tau = 0.0
    cab_eta = 0.0
    hvac_energy_J = 0.0
    prev_hvac_elec = 0.0

    temperature = t0_C
    soc = soc0_pct
    charge_Ah = 0.0
    energy_Wh = 0.0
    distance_km = 0.0
    mode = int(MODE_OFF)  # an int64 from the start: one typing of the row, not two
    status = STATUS_COMPLETE
    infeasible_row = -1
    floor_row = -1
    rows = n
    # summary accumulators
    temp_max = -math.inf
    temp_min = math.inf
    current_max = -math.inf
    current_min = math.inf
    voltage_max = -math.inf
    voltage_min = math.inf
    current_sq_sum = 0.0
    btms_energy_J = 0.0
    prev_btms_elec = 0.0
    eta_neg_count = 0
    eta_neg_row = -1
    below_row = -1
    below_soc_prev = math.nan
    below_dist_prev = math.nan
    below_time_prev = math.nan
    below_soc = math.nan
    below_dist = math.nan
    below_time = math.nan
    prev_soc = math.nan
    prev_dist = math.nan
    prev_time = math.nan
    last_temperature = math.nan
    last_charge = math.nan
    last_energy = math.nan
    trace_miss_s = 0.0
    regen_limited_s = 0.0
    prev_limit = LIMIT_NONE
    cutoff_row = -1
    soc_max = -math.inf
    # the resistance-SOC table's point of the current SOC (step.soc_segment), looked up again
    # when the SOC leaves its interval: one point a step instead of the table's twelve
    soc_k, factor_k, slope_k, soc_low, soc_high = soc_segment(c, 1, 0, soc)
    # the voltage table's segment of the current SOC (step.table_segment), kept while the SOC
    # stays in it: the table look-up off the chain from one SOC to the next
    ocv_first = ocv_table_V[0]
    ocv_last = ocv_table_V[n_ocv - 1]
    ocv_k, ocv_v0, ocv_v1 = math.nan, ocv_first, ocv_first
    for j in range(n):
        g = j & grade_mask
        if motion == MOTION_ROWS:
            speed = speed_mps[j]
            accel = accel_mps2[j]
        else:
            speed, accel = motion_row(time_s, speed_mps, j, n, motion == MOTION_INTERVAL)
        if n_ocv == 1:
            u_curve = ocv_first
        else:
            pos = table_position(soc, n_ocv)
            if not in_segment(pos, ocv_k):
                ocv_k, ocv_v0, ocv_v1 = table_segment(ocv_table_V, 0, n_ocv, pos)
            u_curve = interp_segment(pos, n_ocv - 1, ocv_k, ocv_first, ocv_last, ocv_v0, ocv_v1)
        measured = measured_current_A[j] if use_measured else 0.0
        ambient = ambient_C[j & ambient_mask]
        pressure = pressure_Pa[j & pressure_mask]
        extra = extra_W[j & extra_mask]
        heat = heat_W[j & heat_mask]
        if cabin:
            if interior:
                # the interior mass: cab_tau, int_rate, loop_rate are the nodes' rates at t_j
                hvac_elec, to_pack, heater, cooler, cab_tau, int_rate, loop_rate = nodes_terms(
                    c, 1, 0, cabin_C, interior_C, loop_C, ambient
                )
            elif heater_loop:
                # the heater loop: cab_tau, cab_eta are the two nodes' rates at t_j
                hvac_elec, to_pack, heater, cooler, cab_tau, cab_eta = loop_terms(
                    c, 1, 0, cabin_C, loop_C, ambient
                )
            else:
                hvac_elec, to_pack, heater, cooler, cab_tau, cab_eta = cabin_terms(
                    c, 1, 0, cabin_C, ambient
                )
            hvac_heat = heater - cooler
            extra = extra + hvac_elec
            heat = heat + to_pack
        soc_f = 1.0
        if responsive:
            if not (soc >= soc_low and soc < soc_high):
                soc_k, factor_k, slope_k, soc_low, soc_high = soc_segment(c, 1, 0, soc)
            soc_f = soc_factor_segment(c, 1, 0, soc, soc_k, factor_k, slope_k)
        # one call site (one compiled version of the row): ``general`` is a run-time flag here,
        # a branch the processor predicts; the lock-step lanes take it as a constant instead
        (mode, btms_heat, btms_elec, force, current, feasible, cv_phase, voltage, tau, eta,
         u_oc, r_factor, rho, limit) = row_at(
            c, 1, 0, mode, temperature, soc, u_curve, aux_current_A[j & aux_mask], speed,
            accel, sin_grade[g], cos_grade[g], wind_mps[g], extra, ambient, pressure,
            btms_enable[j & btms_mask], measured, use_measured, general, resistive, responsive,
            heat, soc_f, True,
        )  # fmt: skip
        if not feasible:
            if infeasible_row < 0:
                infeasible_row = j
            if stop_infeasible:
                status = STATUS_INFEASIBLE
                rows = j
                break
        t_j = time_s[j]

        if write_rows:
            out[O_CURRENT][j] = current
            out[O_VOLTAGE][j] = voltage
            out[O_OCV][j] = u_oc
            out[O_TEMPERATURE][j] = temperature
            out[O_SOC][j] = soc
            out[O_CHARGE][j] = charge_Ah
            out[O_ENERGY][j] = energy_Wh
            out[O_DISTANCE][j] = distance_km
            out[O_ETA][j] = eta
            out[O_FORCE][j] = force
            # ROWS_VARYING (a batch's histories): the rows constant in this run are the
            # caller's (layout.CONSTANT_ROWS), half the stores of a run without the parts
            every = write_rows != ROWS_VARYING
            if every or general:
                out[O_BTMS_HEAT][j] = btms_heat
                out[O_BTMS_ELEC][j] = btms_elec
                out[O_MODE][j] = mode
            if every or responsive:
                out[O_R_FACTOR][j] = r_factor
                out[O_AIR_DENSITY][j] = rho
                out[O_LIMIT][j] = limit
            if every or cabin or heat_stride != 0:
                out[O_HEAT_TO_PACK][j] = heat
            if every or cabin:
                out[O_CABIN][j] = cabin_C if cabin else math.nan
                out[O_HVAC_ELEC][j] = hvac_elec
                out[O_HVAC_HEAT][j] = hvac_heat
                out[O_LOOP][j] = loop_C if heater_loop else math.nan
                out[O_INTERIOR][j] = interior_C if interior else math.nan
        # the summary of the rows written so far
        if j == 0:
            summary[S_TIME_FIRST] = t_j
            summary[S_SOC_FIRST] = soc
            summary[S_TEMP_FIRST] = temperature
        else:
            step_s = t_j - prev_time
            # without a part its sums stay 0.0 (its power is 0.0 and its limit LIMIT_NONE on
            # every row; 0.0 * step_s is 0.0, the steps being finite): left out
            if general:
                btms_energy_J += prev_btms_elec * step_s
            if cabin:
                hvac_energy_J += prev_hvac_elec * step_s
            if responsive:
                trace_miss_s += step_s if prev_limit == LIMIT_TRACE_MISS else 0.0
                regen_limited_s += step_s if prev_limit == LIMIT_REGEN else 0.0
        temp_max = max(temp_max, temperature)
        temp_min = min(temp_min, temperature)
        current_max = max(current_max, current)
        current_min = min(current_min, current)
        voltage_max = max(voltage_max, voltage)
        voltage_min = min(voltage_min, voltage)
        current_sq_sum += current * current
        if eta < 0.0:
            eta_neg_count += 1
            if eta_neg_row < 0:
                eta_neg_row = j
        if below_row < 0 and soc <= soc_floor:
            below_row = j
            below_soc_prev = prev_soc
            below_dist_prev = prev_dist
            below_time_prev = prev_time
            below_soc = soc
            below_dist = distance_km
            below_time = t_j
        soc_max = max(soc_max, soc)
        prev_btms_elec = btms_elec
        prev_hvac_elec = hvac_elec
        prev_limit = limit
        prev_soc = soc
        prev_dist = distance_km
        prev_time = t_j
        last_temperature = temperature
        last_charge = charge_Ah
        last_energy = energy_Wh

        if j > 0 and (soc >= soc_target or (cv_phase and -current < i_cutoff)):
            status = STATUS_TARGET
            rows = j + 1
            break
        if soc <= soc_floor and j > 0:
            if floor_row < 0:
                floor_row = j
            if stop_at_floor:
                status = STATUS_SOC_FLOOR
                rows = j + 1
                break
        if below_cutoff(voltage, current, cutoff_V):
            if cutoff_row < 0:
                cutoff_row = j
            if stop_at_floor:
                status = STATUS_VOLTAGE_CUTOFF
                rows = j + 1
                break
        if j == n - 1:
            break
        dt = time_s[j + 1] - t_j
        temperature, charge_Ah, energy_Wh, soc = advance(
            temperature, charge_Ah, energy_Wh, soc, tau, eta, current, voltage, dt,
            phi(-eta * dt) if exact else 1.0, soc_per_As,
        )  # fmt: skip
        distance_km = distance_step(distance_km, speed, dt)
        if interior:
            # the three nodes' exact step, Phi redone when dt changes
            if dt != nodes_dt:
                n00, n01, n02, n10, n11, n12, n20, n21, n22 = nodes_phi(c, 1, 0, dt, exact)
                nodes_dt = dt
            cabin_C, interior_C, loop_C = nodes_step(
                cabin_C, interior_C, loop_C, cab_tau, int_rate, loop_rate, dt,
                n00, n01, n02, n10, n11, n12, n20, n21, n22,
            )  # fmt: skip
        elif heater_loop:
            # the two nodes' exact step; cab_tau, cab_eta hold their rates at t_j here
            alpha, beta = loop_phi(c, 1, 0, dt, exact)
            cabin_C, loop_C = loop_step(c, 1, 0, cabin_C, loop_C, cab_tau, cab_eta, dt, alpha,
                                        beta)  # fmt: skip
        elif cabin:
            cabin_C = cabin_step(cabin_C, cab_tau, cab_eta, dt, exact)

    summary[S_ROWS] = rows
    summary[S_STATUS] = status
    summary[S_INFEASIBLE_ROW] = infeasible_row
    summary[S_FLOOR_ROW] = floor_row
    summary[S_TIME_LAST] = prev_time
    summary[S_DISTANCE_KM] = prev_dist
    summary[S_CHARGE_AH] = last_charge
    summary[S_ENERGY_WH] = last_energy
    summary[S_SOC_LAST] = prev_soc
    summary[S_TEMP_LAST] = last_temperature
    summary[S_TEMP_MAX] = temp_max
    summary[S_TEMP_MIN] = temp_min
    summary[S_CURRENT_MAX] = current_max
    summary[S_CURRENT_MIN] = current_min
    summary[S_CURRENT_SQ_SUM] = current_sq_sum
    summary[S_BTMS_ENERGY_J] = btms_energy_J
    summary[S_ETA_NEG_COUNT] = eta_neg_count
    summary[S_ETA_NEG_ROW] = eta_neg_row
    summary[S_BELOW_ROW] = below_row
    summary[S_BELOW_SOC_PREV] = below_soc_prev
    summary[S_BELOW_SOC] = below_soc
    summary[S_BELOW_DIST_PREV] = below_dist_prev
    summary[S_BELOW_DIST] = below_dist
    summary[S_BELOW_TIME_PREV] = below_time_prev
    summary[S_BELOW_TIME] = below_time
    summary[S_VOLTAGE_MIN] = voltage_min
    summary[S_VOLTAGE_MAX] = voltage_max
    summary[S_TRACE_MISS_S] = trace_miss_s
    summary[S_REGEN_LIMITED_S] = regen_limited_s
    summary[S_CUTOFF_ROW] = cutoff_row
    summary[S_SOC_MAX] = soc_max
    summary[S_HVAC_ENERGY_J] = hvac_energy_J
    summary[S_CABIN_LAST] = cabin_C if cabin else math.nan
    if rows == 0:
        summary[S_TIME_FIRST] = math.nan
        summary[S_SOC_FIRST] = math.nan
        summary[S_TEMP_FIRST] = math.nan
    return rows, status, infeasible_row, floor_row


def batch_run(
    r, drive_offsets, time_all, speed_all, accel_all, sin_grade_all, cos_grade_all, wind_all,
    power_all, ambient_all, pressure_all, measured_all, btms_all, run_param, run_drive,
    run_ambient, run_t0, run_soc0, scalars_all, vehicle_all, ocv_bounds, ocv_all, use_measured,
    integrator, on_infeasible, stop_at_floor, out, write_rows, summary,
):  # fmt: skip
    """Run ``r`` of a batch through :func:`run` (the arguments of :func:`runs_kernel`)."""
    p = run_param[r]
    d = run_drive[r]
    a = drive_offsets[d]
    b = drive_offsets[d + 1]
    amb_value = run_ambient[r]
    if amb_value == amb_value:
        ambient = run_ambient[r : r + 1]
        ambient_stride = 0
    else:
        ambient = ambient_all[a:b]
        ambient_stride = 1
    vehicle = vehicle_all[p]
    aux = vehicle_all[p, V_AUX_CURRENT_A : V_AUX_CURRENT_A + 1]
    # out[k, r] is row k of run r: each output one block over the runs, so that the rows a
    # run leaves to the caller (ROWS_VARYING) are memory no one touches
    rows_out = out[:, r, :] if write_rows else out[:, 0, :]
    rows_mode = ROWS_VARYING if write_rows else 0
    run(
        time_all[a:b], speed_all[a:b], accel_all[a:b], sin_grade_all[a:b],
        cos_grade_all[a:b], wind_all[a:b], 1, power_all[a:b], 1, np.zeros(1), 0, aux, 0,
        ambient, ambient_stride, pressure_all[a:b], 1, measured_all[a:b], use_measured,
        btms_all[a:b], 1, ocv_all[ocv_bounds[p, 0] : ocv_bounds[p, 1]], scalars_all[p],
        vehicle, run_t0[r], run_soc0[r], integrator, on_infeasible, stop_at_floor, rows_out,
        rows_mode, summary[r], np.empty(N_CONSTANTS),
    )  # fmt: skip


def runs_kernel(
    drive_offsets, time_all, speed_all, accel_all, sin_grade_all, cos_grade_all, wind_all,
    power_all, ambient_all, pressure_all, measured_all, btms_all, run_param, run_drive,
    run_ambient, run_t0, run_soc0, scalars_all, vehicle_all, ocv_bounds, ocv_all, use_measured,
    integrator, on_infeasible, stop_at_floor, out, write_rows, summary,
):  # fmt: skip
    """Run many (parameter set, drive) pairs in parallel, one :func:`run` per run.

    Drives are concatenated (``drive_offsets[d]:drive_offsets[d + 1]`` is drive ``d``); run
    ``r`` uses parameter row ``run_param[r]``, drive ``run_drive[r]``, a constant ambient
    ``run_ambient[r]`` (NaN: the drive's own channel), initial temperature ``run_t0[r]`` [C] and
    SOC ``run_soc0[r]`` [%]. ``summary[r]`` receives the run's summary vector (``S_*``);
    ``out[:, r]`` its rows when ``write_rows`` (those that vary in it: ``ROWS_VARYING``).
    """
    for r in prange(run_param.shape[0]):
        batch_run(
            r, drive_offsets, time_all, speed_all, accel_all, sin_grade_all, cos_grade_all,
            wind_all, power_all, ambient_all, pressure_all, measured_all, btms_all, run_param,
            run_drive, run_ambient, run_t0, run_soc0, scalars_all, vehicle_all, ocv_bounds,
            ocv_all, use_measured, integrator, on_infeasible, stop_at_floor, out, write_rows,
            summary,
        )  # fmt: skip

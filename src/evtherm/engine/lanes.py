"""Many runs in lock-step: blocks of ``LANES`` runs of one drive, time outside, runs inside.

:func:`lanes_kernel` runs the blocks in parallel (``prange``); :func:`lanes_block` advances
the runs of a block together with :func:`lanes_step`, whose inner loop over the block's runs is
branch-free so that LLVM vectorises it (SIMD across runs). A row of every lane is the same
:func:`.step.row_at` (in its three parts) and :func:`.step.advance` as :func:`.loop.run`, so
the results agree with it
to the last bit; what is written here is the bookkeeping done with selects instead of branches
(summary accumulators, stop tests, masks of the runs that stopped) and the lanes' table
segments of the open-circuit voltage.
"""

from __future__ import annotations

import math

import numpy as np

from ..constants import PHI_SERIES_LIMIT
from .layout import (
    CONSTANT_ROWS,
    INTEGRATOR_EXACT,
    K_AIR_DENSITY,
    K_CAB_INITIAL,
    K_CABIN,
    K_CUTOFF_V,
    K_I0,
    K_I_CUTOFF,
    K_INT_INITIAL,
    K_INTERIOR,
    K_LOOP,
    K_LOOP_INITIAL,
    K_SOC_FLOOR,
    K_SOC_PER_AS,
    K_SOC_TARGET,
    LIMIT_NONE,
    LIMIT_REGEN,
    LIMIT_TRACE_MISS,
    MODE_OFF,
    N_CONSTANTS,
    N_OUTPUTS,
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
    P_INT_C,
    P_INT_UA,
    P_LOOP_ON,
    P_R_BATTERY,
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
    STATUS_SOC_FLOOR,
    STATUS_TARGET,
    STATUS_VOLTAGE_CUTOFF,
    V_ROAD_LOAD,
)
from .loop import batch_run
from .step import (
    advance,
    ambient_terms,
    below_cutoff,
    cabin_eta,
    cabin_phi,
    cabin_terms,
    distance_step,
    interp_segment,
    loop_phi,
    loop_step,
    loop_terms,
    nodes_phi,
    nodes_step,
    nodes_terms,
    phi,
    phi_series,
    responsive_terms,
    row_demand,
    row_finish,
    row_limits,
    run_constants,
    segment_index,
    soc_factor_segment,
    soc_segment,
    temperature_step,
    within_limit_bounds,
)

#: ``range`` in plain Python; :mod:`.compile` gives the compiled kernel ``numba.prange``.
prange = range


def literally(value):
    """Plain Python: ``value``; :mod:`.compile` gives ``numba.literally`` (compile per value)."""
    return value


#: Runs advanced in lock-step. A block of ``LANES`` runs on one drive shares the time loop; the
#: inner loop over the block's runs is branch-free, so LLVM vectorises it (SIMD across runs).
#: 16 lanes keep a block's working set (its ``N_LANE_ROWS`` rows of 16 floats, about 31 KiB)
#: within a core's L1 data cache (48 KiB here); 64 lanes (113 KiB) ran from L2: 16 lanes are
#: 1.2-1.6x faster per lane-step, 32 lanes between, 8 lanes slower (the block's work per step
#: outside the lanes' loops; docs/performance.md, "Session 6").
LANES = 16

#: Steps of a block's history buffer. A history-writing block stores each step's rows of its
#: 16 lanes into this buffer (``lanes_block``'s ``hist[row, lane, step]``, in cache) and copies
#: them to the runs' rows every ``HISTORY_CHUNK`` steps (:func:`flush_rows`, whole cache lines
#: in order): stored straight into the runs' rows, 16 lanes x 10-22 rows are as many write
#: streams, which stall on memory (docs/performance.md, "Session 9": 172 against 101 ms for
#: 4096 runs of UDDS in a model of the stores alone). Not a power of two: a row stride of
#: 2^k bytes maps the lanes' rows onto the same cache sets (1024 steps: 176 ms, 1032: 85 ms).
HISTORY_CHUNK = 1032

#: Which lanes store an output row: 0 every block, 1 a block that is not lean (the rows
#: constant without the BTMS thermostat and the responses), 2 a block with the cabin
#: (layout.CONSTANT_ROWS: the rows the caller fills in for runs without those parts), 3 none:
#: the distance, the same for every run of a drive (the caller takes it from
#: :func:`evtherm.engine.arrays.distance_rows`).
ROW_GROUP = np.zeros(N_OUTPUTS, dtype=np.int64)
for _part, _rows in CONSTANT_ROWS.items():
    for _row, _value in _rows:
        ROW_GROUP[_row] = 2 if _part == "cabin" else 1
ROW_GROUP[O_DISTANCE] = 3
del _part, _rows, _row, _value

#: Rows of a block's working array, flat: lane ``k`` of row ``L_X`` is ``w[L_X + k]`` (the
#: constants are row offsets, multiples of ``LANES``, so that LLVM sees constant distances
#: between rows). The first ``N_CONSTANTS`` rows are the run constants ``K_*`` of
#: :func:`.step.run_constants` (lane ``k`` of ``K_X`` at ``w[K_X * LANES + k]``); then the
#: lane's ambient, state, summary accumulators and the current row's quantities; flags and
#: integers are stored as floats.
(
    L_AMBIENT, L_USE_CHANNEL,
    L_TEMPERATURE, L_SOC, L_CHARGE, L_ENERGY, L_MODE, L_SOC_PREV, L_ACTIVE, L_OCV,
    L_STATUS, L_ROWS, L_INFEASIBLE_ROW, L_FLOOR_ROW, L_ETA_NEG_COUNT, L_ETA_NEG_ROW,
    L_BELOW_ROW, L_BELOW_SOC_PREV, L_BELOW_SOC, L_TEMP_MAX, L_TEMP_MIN, L_CURRENT_MAX,
    L_CURRENT_MIN, L_VOLTAGE_MAX, L_VOLTAGE_MIN, L_CURRENT_SQ_SUM, L_BTMS_ENERGY, L_FALLBACK,
    L_TAU, L_ETA, L_ROW_TEMPERATURE, L_ROW_CHARGE, L_ROW_ENERGY, L_CURRENT, L_VOLTAGE,
    L_BTMS_HEAT, L_BTMS_ELEC, L_FORCE, L_WROTE, L_OCV_FIRST, L_OCV_LAST, L_OCV_K, L_OCV_K1,
    L_OCV_POS_K, L_OCV_POS_MAX, L_OCV_POS, L_OCV_MISS,
    L_TRACE_MISS, L_REGEN_LIMITED, L_CUTOFF_ROW, L_SOC_MAX, L_R_FACTOR, L_RHO, L_LIMIT,
    L_CABIN, L_ROW_CABIN, L_CAB_PHI, L_HVAC_ENERGY, L_HVAC_ELEC, L_HEAT_TO_PACK, L_HVAC_HEAT,
    L_LOOP, L_ROW_LOOP, L_LOOP_ALPHA, L_LOOP_BETA,
    L_INTERIOR, L_ROW_INTERIOR, L_NP00, L_NP01, L_NP02, L_NP10, L_NP11, L_NP12, L_NP20, L_NP21,
    L_NP22,
    L_RSOC_K, L_RSOC_F, L_RSOC_S, L_RSOC_LOW, L_RSOC_HIGH,
    L_UA_TOTAL, L_UA_SUM, L_FEASIBLE, L_R_BATT, L_R_HEAT,
    L_CABIN_NEXT, L_LOOP_NEXT, L_INTERIOR_NEXT,
    L_AMB_RHO, L_AMB_DRAG, L_AMB_ROLLING, L_AMB_LOAD_A, L_AMB_LOAD_C,
) = range(N_CONSTANTS * LANES, (N_CONSTANTS + 94) * LANES, LANES)  # fmt: skip
N_LANE_ROWS = N_CONSTANTS + 94
#: The ``cabin`` version of :func:`lanes_step`: no cabin, a cabin, a cabin with its heater loop
#: in some lane (``hvac.heater_loop``).
CABIN_NONE = 0
CABIN_ON = 1
CABIN_LOOP = 2
#: ... and the cabin's interior mass in some lane (``hvac.interior_*``): the three nodes of
#: :func:`.step.nodes_terms` (this version does the heater loop's work too)
CABIN_NODES = 3


def lanes_step(
    w, j, last, dt, speed, accel, sin_g, cos_g, wind, demand, ambient_channel, pressure,
    measured, btms, use_measured, exact, stop_infeasible, stop_at_floor, channel, lean,
    resistive, history, table, cabin, no_btms,
):  # fmt: skip
    """Row ``j`` of every lane of a block and the step to ``j + 1``: the loops that vectorise.

    Inputs of the row (speed, ..., BTMS enable) are the drive's, the same in every lane; the
    result is ``(active lanes after the row, lanes whose |eta*dt| needs expm1, lanes that
    left their table segment)``. No branch depends on a lane: every branch of
    :func:`.loop.run` is computed and then selected, and every load is unconditional.

    Three loops over the lanes, the three parts of :func:`.step.row_at`: the row to the
    current before the BMS limits (:func:`.step.row_demand`, then a count of the active lanes
    that :func:`.step.within_limit_bounds` does not clear), the limits
    (:func:`.step.row_limits`, only when that count is not 0: where ``within_limit_bounds``
    holds the limits return the current unchanged, to the bit, so a block whose every lane is
    inside the run's lower bounds of the limits skips their divisions and two roots, as the
    one-run loop skips the roots per step), then the rest of the row (:func:`.step.row_finish`),
    the summary, the stop tests and the step. The loops hand over through the lane's rows of
    ``w`` (``L_CURRENT``, ``L_R_BATT``, ..., the cabin's next state ``L_CABIN_NEXT``...).

    ``lean``, ``resistive``, ``history`` and ``table`` are compile-time constants (one
    machine-code version each): with ``lean`` no lane of the block can switch its BTMS on,
    every lane has the physical force form, takes its ambient from the same place
    (``channel``: the drive's channel) and has every response to temperature and load off;
    without ``resistive`` every lane has ``R = 0``; with ``no_btms`` (a block that is not
    lean) no lane of the block can switch its BTMS on either (both thresholds at infinity):
    the general row without its thermostat (``no_btms`` of :func:`.step.row_demand`), the
    same bits;
    ``history`` stores the row's outputs for :func:`lanes_block` to copy; ``table``
    interpolates the open-circuit voltage in the lane's current table segment (a lane whose
    SOC leaves its segment is counted in the third result, and :func:`lanes_block` loads the
    new segment before the next row). Each leaves out only work whose result is known.
    With ``cabin`` (issue 12) some lane of the block has its cabin on: the lane's cabin state
    and climate control (:func:`.step.cabin_terms`, whose power and pack heat enter
    :func:`.step.row` as in :func:`.loop.run`); a lane with its cabin off selects the row of
    :func:`.loop.run` without them. The cabin's ``phi`` (a run constant for a step ``dt``,
    :func:`.step.cabin_phi`) is the lane's ``L_CAB_PHI``, set by :func:`lanes_block` when
    ``dt`` changes. ``cabin`` is ``CABIN_LOOP`` when some lane has the heater loop: such a lane
    takes :func:`.step.loop_terms` and :func:`.step.loop_step` (its ``alpha``, ``beta`` of
    :func:`.step.loop_phi` kept like the cabin's ``phi``), the others of the block the cabin
    without it, selected per lane as :func:`.loop.run` branches. ``cabin`` is ``CABIN_NODES``
    when some lane has the cabin's interior mass: such a lane takes :func:`.step.nodes_terms`
    and :func:`.step.nodes_step` (its ``Phi`` of :func:`.step.nodes_phi` in ``L_NP*``, kept
    alike), on top of the work of ``CABIN_LOOP``.
    """
    literally(lean)
    literally(resistive)
    literally(history)
    literally(table)
    literally(cabin)
    literally(no_btms)
    fj = float(j)
    not_first = j > 0
    continues = last ^ True
    n_active = 0
    n_big = 0
    n_segment = 0
    # 1. the row to the current before the BMS limits (step.row_demand), and the cabin's step;
    # what the next loops need is stored in the lane's rows (the state is not changed here)
    n_limits = 0
    for k in range(LANES):
        active = w[L_ACTIVE + k] != 0.0
        temperature = w[L_TEMPERATURE + k]
        soc = w[L_SOC + k]
        own_ambient = w[L_AMBIENT + k]
        if table:
            pos_max = w[L_OCV_POS_MAX + k]
            pos_k = w[L_OCV_POS_K + k]
            pos = w[L_OCV_POS + k]  # soc * (pos_max / 100), from the previous row
            u_curve = interp_segment(
                pos, pos_max, pos_k, w[L_OCV_FIRST + k], w[L_OCV_LAST + k], w[L_OCV_K + k],
                w[L_OCV_K1 + k],
            )  # fmt: skip
        else:
            u_curve = w[L_OCV_FIRST + k]
        if lean:
            mode = float(MODE_OFF)
            ambient = ambient_channel if channel else own_ambient
        else:
            mode = w[L_MODE + k]
            ambient = ambient_channel if w[L_USE_CHANNEL + k] != 0.0 else own_ambient
        if cabin:
            # the climate control of loop.run, selected per lane (off: the row without it)
            cabin_on = w[K_CABIN * LANES + k] != 0.0
            cabin_C = w[L_CABIN + k]
            hvac_elec_on, to_pack, heater, cooler, cab_tau, cab_eta = cabin_terms(
                w, LANES, k, cabin_C, ambient
            )
            if cabin >= CABIN_LOOP:
                # the heater loop's lanes: loop_terms instead (its rates in cab_tau, cab_eta)
                loop_on = w[K_LOOP * LANES + k] != 0.0
                loop_C = w[L_LOOP + k]
                l_elec, l_pack, l_heater, l_cooler, rate_cab, rate_loop = loop_terms(
                    w, LANES, k, cabin_C, loop_C, ambient
                )
                hvac_elec_on = l_elec if loop_on else hvac_elec_on
                to_pack = l_pack if loop_on else to_pack
                heater = l_heater if loop_on else heater
                cooler = l_cooler if loop_on else cooler
            if cabin == CABIN_NODES:
                # the interior mass's lanes: nodes_terms instead (with or without the loop)
                interior_on = w[K_INTERIOR * LANES + k] != 0.0
                interior_C = w[L_INTERIOR + k]
                n_elec, n_pack, n_heater, n_cooler, n_cab, n_int, n_loop = nodes_terms(
                    w, LANES, k, cabin_C, interior_C, loop_C, ambient
                )
                hvac_elec_on = n_elec if interior_on else hvac_elec_on
                to_pack = n_pack if interior_on else to_pack
                heater = n_heater if interior_on else heater
                cooler = n_cooler if interior_on else cooler
            hvac_heat_on = heater - cooler
            extra_on = demand + hvac_elec_on
            heat_on = 0.0 + to_pack
            hvac_elec = hvac_elec_on if cabin_on else 0.0
            hvac_heat = hvac_heat_on if cabin_on else 0.0
            extra = extra_on if cabin_on else demand
            heat = heat_on if cabin_on else 0.0
            # the cabin's step (step.cabin_step with its phi kept by lanes_block), taken by the
            # last loop when the lane goes on
            new_cabin = temperature_step(cabin_C, cab_tau, cab_eta, dt, w[L_CAB_PHI + k])
            if cabin >= CABIN_LOOP:
                loop_cabin, new_loop = loop_step(
                    w, LANES, k, cabin_C, loop_C, rate_cab, rate_loop, dt, w[L_LOOP_ALPHA + k],
                    w[L_LOOP_BETA + k],
                )  # fmt: skip
                new_cabin = loop_cabin if loop_on else new_cabin
                if cabin == CABIN_NODES:
                    nodes_cabin, new_interior, nodes_loop = nodes_step(
                        cabin_C, interior_C, loop_C, n_cab, n_int, n_loop, dt, w[L_NP00 + k],
                        w[L_NP01 + k], w[L_NP02 + k], w[L_NP10 + k], w[L_NP11 + k],
                        w[L_NP12 + k], w[L_NP20 + k], w[L_NP21 + k], w[L_NP22 + k],
                    )  # fmt: skip
                    new_cabin = nodes_cabin if interior_on else new_cabin
                    new_loop = nodes_loop if interior_on else new_loop
                    w[L_INTERIOR_NEXT + k] = new_interior if interior_on else interior_C
                w[L_LOOP_NEXT + k] = new_loop if loop_on else loop_C
            w[L_CABIN_NEXT + k] = new_cabin
            w[L_HVAC_ELEC + k] = hvac_elec
            w[L_HEAT_TO_PACK + k] = heat
            w[L_HVAC_HEAT + k] = hvac_heat
        else:
            extra = demand

        if lean:
            soc_f = 1.0
        else:
            # the resistance-SOC factor at the lane's table point (step.soc_segment, reloaded by
            # lanes_block when the SOC leaves its interval): the bits of step.soc_factor
            soc_f = soc_factor_segment(
                w, LANES, k, soc, w[L_RSOC_K + k], w[L_RSOC_F + k], w[L_RSOC_S + k]
            )

        # the row to the current before the limits: the one step of every run
        (mode, btms_heat, btms_elec, ua_total, ua_temp_sum, force, current, feasible, u_oc,
         r_batt, r_heat, r_factor, rho) = row_demand(
            w, LANES, k, mode, temperature, soc, u_curve, w[K_I0 * LANES + k], speed, accel,
            sin_g, cos_g, wind, extra, ambient, btms, not lean, resistive, not lean, soc_f,
            w[L_AMB_RHO + k], w[L_AMB_DRAG + k], w[L_AMB_ROLLING + k], w[L_AMB_LOAD_A + k],
            w[L_AMB_LOAD_C + k], no_btms,
        )  # fmt: skip
        if not lean:
            # an active lane the limits may cut: not within the run's lower bounds of the
            # limits (step.within_limit_bounds, comparisons only, no division)
            within = within_limit_bounds(w, LANES, k, current, u_oc, r_batt, soc, temperature)
            n_limits += 0 if within | (active ^ True) else 1
            w[L_MODE + k] = mode
        w[L_BTMS_HEAT + k] = btms_heat
        w[L_BTMS_ELEC + k] = btms_elec
        w[L_UA_TOTAL + k] = ua_total
        w[L_UA_SUM + k] = ua_temp_sum
        w[L_FORCE + k] = force
        w[L_CURRENT + k] = current
        w[L_FEASIBLE + k] = 1.0 if feasible else 0.0
        w[L_OCV + k] = u_oc
        w[L_R_BATT + k] = r_batt
        w[L_R_HEAT + k] = r_heat
        w[L_R_FACTOR + k] = r_factor
        w[L_RHO + k] = rho

    # 2. the BMS limits (step.row_limits), only when an active lane of the block may need them:
    # where step.within_limit_bounds holds, row_limits returns the current unchanged with no
    # limit, to the bit (and a measured current replaces the current and the limit in
    # row_finish)
    limited = False
    if not lean:
        if n_limits > 0 and not use_measured:
            limited = True
            for k in range(LANES):
                current, feasible, limit = row_limits(
                    w, LANES, k, w[L_CURRENT + k], w[L_FEASIBLE + k] != 0.0, w[L_OCV + k],
                    w[L_R_BATT + k], w[L_SOC + k], w[L_TEMPERATURE + k], False,
                )  # fmt: skip
                w[L_CURRENT + k] = current
                w[L_FEASIBLE + k] = 1.0 if feasible else 0.0
                w[L_LIMIT + k] = limit

    # 3. the rest of the row (step.row_finish), the summary, the stop tests and the step
    for k in range(LANES):
        # every load of the lane, up front
        active = w[L_ACTIVE + k] != 0.0
        temperature = w[L_TEMPERATURE + k]
        soc = w[L_SOC + k]
        if table:
            pos_max = w[L_OCV_POS_MAX + k]
            pos_k = w[L_OCV_POS_K + k]
            pos = w[L_OCV_POS + k]
        soc_floor = w[K_SOC_FLOOR * LANES + k]
        soc_target = w[K_SOC_TARGET * LANES + k]
        i_cutoff = w[K_I_CUTOFF * LANES + k]
        soc_per_As = w[K_SOC_PER_AS * LANES + k]
        charge_Ah = w[L_CHARGE + k]
        energy_Wh = w[L_ENERGY + k]
        soc_prev = w[L_SOC_PREV + k]
        fallback = w[L_FALLBACK + k]
        rows = w[L_ROWS + k]
        infeasible_row = w[L_INFEASIBLE_ROW + k]
        floor_row = w[L_FLOOR_ROW + k]
        status = w[L_STATUS + k]
        temp_max = w[L_TEMP_MAX + k]
        temp_min = w[L_TEMP_MIN + k]
        current_max = w[L_CURRENT_MAX + k]
        current_min = w[L_CURRENT_MIN + k]
        voltage_max = w[L_VOLTAGE_MAX + k]
        voltage_min = w[L_VOLTAGE_MIN + k]
        current_sq_sum = w[L_CURRENT_SQ_SUM + k]
        eta_count = w[L_ETA_NEG_COUNT + k]
        eta_row = w[L_ETA_NEG_ROW + k]
        below_row = w[L_BELOW_ROW + k]
        below_soc_prev = w[L_BELOW_SOC_PREV + k]
        below_soc = w[L_BELOW_SOC + k]
        btms_energy_J = w[L_BTMS_ENERGY + k]
        trace_miss_s = w[L_TRACE_MISS + k]
        regen_limited_s = w[L_REGEN_LIMITED + k]
        cutoff_row = w[L_CUTOFF_ROW + k]
        soc_max = w[L_SOC_MAX + k]
        cutoff_V = w[K_CUTOFF_V * LANES + k]
        u_oc = w[L_OCV + k]
        r_batt = w[L_R_BATT + k]
        btms_elec = w[L_BTMS_ELEC + k]
        if cabin:
            heat = w[L_HEAT_TO_PACK + k]
        else:
            heat = 0.0
        # (loaded, then selected: a load inside a conditional expression makes numba emit a
        # branch, and then the loop does not vectorise)
        limit_row = w[L_LIMIT + k]
        limit_in = limit_row if limited else float(LIMIT_NONE)

        (current, feasible, cv_phase, voltage, tau, eta, limit) = row_finish(
            w, LANES, k, w[L_CURRENT + k], w[L_FEASIBLE + k] != 0.0, limit_in, u_oc, r_batt,
            w[L_R_HEAT + k], w[L_UA_TOTAL + k], w[L_UA_SUM + k], w[L_BTMS_HEAT + k], heat,
            measured, use_measured, resistive,
        )  # fmt: skip

        infeasible = active & (feasible ^ True)
        infeasible_row = fj if infeasible & (infeasible_row < 0.0) else infeasible_row
        redo = infeasible & stop_infeasible
        fallback = 1.0 if redo else fallback
        row_ok = active & (redo ^ True)
        # summary accumulators of the rows written
        # (each value computed first, then selected: an expression inside a conditional makes
        # numba emit a branch that LLVM may keep, and then the loop does not vectorise)
        rows_next = fj + 1.0
        rows = rows_next if row_ok else rows
        temp_max_next = max(temp_max, temperature)
        temp_max = temp_max_next if row_ok else temp_max
        temp_min_next = min(temp_min, temperature)
        temp_min = temp_min_next if row_ok else temp_min
        current_max_next = max(current_max, current)
        current_max = current_max_next if row_ok else current_max
        current_min_next = min(current_min, current)
        current_min = current_min_next if row_ok else current_min
        voltage_max_next = max(voltage_max, voltage)
        voltage_max = voltage_max_next if row_ok else voltage_max
        voltage_min_next = min(voltage_min, voltage)
        voltage_min = voltage_min_next if row_ok else voltage_min
        current_sq = current_sq_sum + current * current
        current_sq_sum = current_sq if row_ok else current_sq_sum
        eta_negative = row_ok & (eta < 0.0)
        eta_row = fj if eta_negative & (eta_row < 0.0) else eta_row
        eta_count_next = eta_count + 1.0
        eta_count = eta_count_next if eta_negative else eta_count
        now_below = row_ok & (below_row < 0.0) & (soc <= soc_floor)
        below_row = fj if now_below else below_row
        below_soc_prev = soc_prev if now_below else below_soc_prev
        below_soc = soc if now_below else below_soc
        soc_max_next = max(soc_max, soc)
        soc_max = soc_max_next if row_ok else soc_max
        # stop tests, in the order of loop.run
        target = not_first & ((soc >= soc_target) | (cv_phase & (-current < i_cutoff)))
        at_floor = not_first & (target ^ True) & (soc <= soc_floor)
        floor_row = fj if row_ok & at_floor & (floor_row < 0.0) else floor_row
        floor_stop = at_floor & stop_at_floor
        at_cutoff = (target ^ True) & (floor_stop ^ True) & below_cutoff(voltage, current, cutoff_V)
        cutoff_row = fj if row_ok & at_cutoff & (cutoff_row < 0.0) else cutoff_row
        cutoff_stop = at_cutoff & stop_at_floor
        status = STATUS_SOC_FLOOR if row_ok & floor_stop else status
        status = STATUS_TARGET if row_ok & target else status
        status = STATUS_VOLTAGE_CUTOFF if row_ok & cutoff_stop else status
        go_on = row_ok & (target ^ True) & (floor_stop ^ True) & (cutoff_stop ^ True) & continues
        n_active += 1 if go_on else 0
        # advance over [t_j, t_j+1): the series phi here, expm1 redone by lanes_block
        x = -eta * dt
        series = (abs(x) < PHI_SERIES_LIMIT) | (exact ^ True)
        n_big += 0 if series | (go_on ^ True) else 1
        new_temperature, new_charge, new_energy, new_soc = advance(
            temperature, charge_Ah, energy_Wh, soc, tau, eta, current, voltage, dt,
            phi_series(x) if exact else 1.0, soc_per_As,
        )  # fmt: skip
        new_btms_energy = btms_energy_J + btms_elec * dt
        miss_dt = dt if limit == LIMIT_TRACE_MISS else 0.0
        new_trace_miss = trace_miss_s + miss_dt
        regen_dt = dt if limit == LIMIT_REGEN else 0.0
        new_regen_limited = regen_limited_s + regen_dt
        if cabin:
            # the cabin's step of the first loop, taken when the lane goes on
            cabin_C = w[L_CABIN + k]
            cabin_next = w[L_CABIN_NEXT + k]
            w[L_CABIN + k] = cabin_next if go_on else cabin_C
            if cabin >= CABIN_LOOP:
                loop_C = w[L_LOOP + k]
                loop_next = w[L_LOOP_NEXT + k]
                w[L_LOOP + k] = loop_next if go_on else loop_C
                if history:
                    w[L_ROW_LOOP + k] = loop_C
                if cabin == CABIN_NODES:
                    interior_C = w[L_INTERIOR + k]
                    interior_next = w[L_INTERIOR_NEXT + k]
                    w[L_INTERIOR + k] = interior_next if go_on else interior_C
                    if history:
                        w[L_ROW_INTERIOR + k] = interior_C
            hvac_energy_J = w[L_HVAC_ENERGY + k]
            new_hvac_energy = hvac_energy_J + w[L_HVAC_ELEC + k] * dt
            w[L_HVAC_ENERGY + k] = new_hvac_energy if go_on else hvac_energy_J
            if history:
                w[L_ROW_CABIN + k] = cabin_C
        # a lane whose SOC left its table segment (the voltage's, the resistance's) gets both
        # reloaded by lanes_block before the next row
        miss = False
        if table:
            new_pos = new_soc * (pos_max / 100.0)  # step.table_position
            interior = (new_pos > 0.0) & (new_pos < pos_max)
            in_segment = (new_pos >= pos_k) & (new_pos < pos_k + 1.0)
            miss = go_on & interior & (in_segment ^ True)
            w[L_OCV_POS + k] = new_pos if go_on else pos
        if not lean:
            soc_low = w[L_RSOC_LOW + k]
            soc_high = w[L_RSOC_HIGH + k]
            in_interval = (new_soc >= soc_low) & (new_soc < soc_high)
            miss = miss | (go_on & (in_interval ^ True))
        if table or not lean:
            n_segment += 1 if miss else 0
            w[L_OCV_MISS + k] = 1.0 if miss else 0.0

        # every store of the lane
        w[L_ACTIVE + k] = 1.0 if go_on else 0.0
        w[L_WROTE + k] = 1.0 if row_ok else 0.0
        w[L_TAU + k] = tau
        w[L_ETA + k] = eta
        w[L_ROW_TEMPERATURE + k] = temperature
        if history:
            # the row's outputs (the first loop stored the others)
            w[L_ROW_CHARGE + k] = charge_Ah
            w[L_ROW_ENERGY + k] = energy_Wh
            w[L_CURRENT + k] = current
            w[L_VOLTAGE + k] = voltage
            w[L_LIMIT + k] = limit
        w[L_SOC_PREV + k] = soc if row_ok else soc_prev
        w[L_FALLBACK + k] = fallback
        w[L_ROWS + k] = rows
        w[L_INFEASIBLE_ROW + k] = infeasible_row
        w[L_FLOOR_ROW + k] = floor_row
        w[L_STATUS + k] = status
        w[L_TEMP_MAX + k] = temp_max
        w[L_TEMP_MIN + k] = temp_min
        w[L_CURRENT_MAX + k] = current_max
        w[L_CURRENT_MIN + k] = current_min
        w[L_VOLTAGE_MAX + k] = voltage_max
        w[L_VOLTAGE_MIN + k] = voltage_min
        w[L_CURRENT_SQ_SUM + k] = current_sq_sum
        w[L_ETA_NEG_COUNT + k] = eta_count
        w[L_ETA_NEG_ROW + k] = eta_row
        w[L_BELOW_ROW + k] = below_row
        w[L_BELOW_SOC_PREV + k] = below_soc_prev
        w[L_BELOW_SOC + k] = below_soc
        w[L_TEMPERATURE + k] = new_temperature if go_on else temperature
        w[L_CHARGE + k] = new_charge if go_on else charge_Ah
        w[L_ENERGY + k] = new_energy if go_on else energy_Wh
        w[L_SOC + k] = new_soc if go_on else soc
        if not lean:
            w[L_BTMS_ENERGY + k] = new_btms_energy if go_on else btms_energy_J
            w[L_TRACE_MISS + k] = new_trace_miss if go_on else trace_miss_s
            w[L_REGEN_LIMITED + k] = new_regen_limited if go_on else regen_limited_s
            w[L_CUTOFF_ROW + k] = cutoff_row
        w[L_SOC_MAX + k] = soc_max
    return n_active, n_big, n_segment


def same_input(a, b):
    """True when the drive's input ``a`` certainly gives the results of ``b``: equal and not
    zero (``-0.0 == 0.0``), or both NaN."""
    return ((a == b) & (a != 0.0)) | ((a != a) & (b != b))


def load_ambient(w, k, ambient_channel, pressure, lean):
    """Lane ``k``'s :func:`.step.ambient_terms` at its ambient (its own, or the drive's
    channel) and the drive's pressure, into its ``L_AMB_*`` rows."""
    own = w[L_AMBIENT + k]
    ambient = ambient_channel if w[L_USE_CHANNEL + k] != 0.0 else own
    rho, drag, rolling, load_a, load_c = ambient_terms(
        w, LANES, k, ambient, pressure, not lean, not lean
    )
    w[L_AMB_RHO + k] = rho
    w[L_AMB_DRAG + k] = drag
    w[L_AMB_ROLLING + k] = rolling
    w[L_AMB_LOAD_A + k] = load_a
    w[L_AMB_LOAD_C + k] = load_c


def load_segment(w, k, ocv_all, offset, n):
    """Lane ``k``'s table segments for its SOC: the voltage's (see ``table`` in
    :func:`lanes_step`) and the resistance-SOC factor's (:func:`.step.soc_segment`)."""
    pos = w[L_SOC + k] * ((n - 1) / 100.0)  # step.table_position
    w[L_OCV_POS + k] = pos
    i = segment_index(pos, n)
    w[L_OCV_K + k] = ocv_all[offset + i]
    w[L_OCV_K1 + k] = ocv_all[offset + min(i + 1, n - 1)]
    w[L_OCV_POS_K + k] = i
    # the resistance-SOC table's point (step.soc_segment)
    soc_k, factor_k, slope_k, low, high = soc_segment(w, LANES, k, w[L_SOC + k])
    w[L_RSOC_K + k] = soc_k
    w[L_RSOC_F + k] = factor_k
    w[L_RSOC_S + k] = slope_k
    w[L_RSOC_LOW + k] = low
    w[L_RSOC_HIGH + k] = high


def flush_rows(out, hist, lane_runs, wrote, j0, m, lean, cabin):
    """Copy the buffered steps ``[j0, j0 + m)`` of a history block (``hist[row, lane, step -
    j0]``, :data:`HISTORY_CHUNK`) to its runs' rows ``out[row, run, step]``: for each lane with
    a run, the steps it wrote (``wrote[k]``: one past its last written step; a run writes its
    rows from the first step on until it stops), the rows a block of the version stores
    (:data:`ROW_GROUP`)."""
    for k in range(LANES):
        r = lane_runs[k]
        stop = min(wrote[k], j0 + m)
        if r < 0 or stop <= j0:
            continue
        for row in range(N_OUTPUTS):
            group = ROW_GROUP[row]
            if group == 0 or (group == 1 and not lean) or (group == 2 and cabin != 0):
                copy_steps(out[row, r], hist[row, k], j0, stop - j0)


def copy_steps(dst, src, j0, span):
    """``dst[j0 : j0 + span] = src[:span]`` (:func:`flush_rows`' copy, compiled once)."""
    for q in range(span):
        dst[j0 + q] = src[q]


def lanes_block(
    lane_runs, drive, drive_offsets, time_all, speed_all, accel_all, sin_grade_all,
    cos_grade_all, wind_all, power_all, ambient_all, pressure_all, measured_all, btms_all,
    run_param,
    run_drive, run_ambient, run_t0, run_soc0, scalars_all, vehicle_all, ocv_bounds, ocv_all,
    use_measured, integrator, on_infeasible, stop_at_floor, out, write_rows, summary, lean,
    resistive, table, cabin, no_btms,
):  # fmt: skip
    """Up to ``LANES`` runs of drive ``drive`` in lock-step: time outside, runs inside.

    ``lean``, ``resistive``, ``table``, ``cabin``, ``no_btms`` (compile-time constants, see
    :func:`lanes_step`) are the version of the step that fits every lane of the block
    (:func:`block_variants`).

    A run that stops stays in its lane, masked (``L_ACTIVE``). Two rare cases leave the
    branch-free path: ``|eta*dt| >= PHI_SERIES_LIMIT`` (the exact step's ``expm1``: those
    lanes are redone after the vector loop with :func:`.step.phi`) and an infeasible demand
    with ``on_infeasible`` "stop" (the run is redone by :func:`.loop.run`).
    ``lane_runs[k]`` is the run in lane ``k`` (-1: an empty lane).
    """
    a = drive_offsets[drive]
    n = drive_offsets[drive + 1] - a
    t = time_all[a : a + n]
    speed_all_d = speed_all[a : a + n]
    w = np.zeros(N_LANE_ROWS * LANES)
    table_off = np.zeros(LANES, dtype=np.int64)
    table_len = np.ones(LANES, dtype=np.int64)
    first_run = lane_runs[0]
    for k in range(LANES):
        r = lane_runs[k]
        if r < 0:
            r = first_run  # an empty lane computes a copy of lane 0, masked
        p = run_param[r]
        run_constants(scalars_all[p], vehicle_all[p], w, LANES, k)
        amb_value = run_ambient[r]
        if amb_value == amb_value:
            w[L_AMBIENT + k] = amb_value
            w[L_USE_CHANNEL + k] = 0.0
        else:
            w[L_AMBIENT + k] = 0.0
            w[L_USE_CHANNEL + k] = 1.0
        o0 = ocv_bounds[p, 0]
        table_off[k] = o0
        table_len[k] = ocv_bounds[p, 1] - o0
        w[L_OCV + k] = ocv_all[o0]
        w[L_OCV_FIRST + k] = ocv_all[o0]
        w[L_OCV_LAST + k] = ocv_all[o0 + table_len[k] - 1]
        w[L_OCV_POS_MAX + k] = table_len[k] - 1
        # state and accumulators as at the start of loop.run
        w[L_TEMPERATURE + k] = run_t0[r]
        w[L_SOC + k] = run_soc0[r]
        w[L_CHARGE + k] = 0.0
        w[L_ENERGY + k] = 0.0
        w[L_MODE + k] = MODE_OFF
        w[L_SOC_PREV + k] = math.nan
        # the cabin (issue 12), soaked at the first ambient unless set (as loop.run)
        cabin0 = w[K_CAB_INITIAL * LANES + k]
        if not cabin0 == cabin0:
            cabin0 = amb_value if amb_value == amb_value else (ambient_all[a] if n > 0 else 0.0)
        w[L_CABIN + k] = cabin0 if w[K_CABIN * LANES + k] != 0.0 else math.nan
        w[L_ROW_CABIN + k] = w[L_CABIN + k]
        w[L_CAB_PHI + k] = 1.0
        loop0 = w[K_LOOP_INITIAL * LANES + k]
        if not loop0 == loop0:
            loop0 = amb_value if amb_value == amb_value else (ambient_all[a] if n > 0 else 0.0)
        w[L_LOOP + k] = loop0 if w[K_LOOP * LANES + k] != 0.0 else math.nan
        w[L_ROW_LOOP + k] = w[L_LOOP + k]
        w[L_LOOP_ALPHA + k] = 1.0
        w[L_LOOP_BETA + k] = 0.0
        # the interior mass (a third node), at the cabin's start unless set (as loop.run)
        interior0 = w[K_INT_INITIAL * LANES + k]
        if not interior0 == interior0:
            interior0 = cabin0
        w[L_INTERIOR + k] = interior0 if w[K_INTERIOR * LANES + k] != 0.0 else math.nan
        w[L_ROW_INTERIOR + k] = w[L_INTERIOR + k]
        w[L_NP00 + k] = w[L_NP11 + k] = w[L_NP22 + k] = 1.0
        w[L_NP01 + k] = w[L_NP02 + k] = w[L_NP10 + k] = 0.0
        w[L_NP12 + k] = w[L_NP20 + k] = w[L_NP21 + k] = 0.0
        w[L_HVAC_ENERGY + k] = 0.0
        w[L_HVAC_ELEC + k] = 0.0
        w[L_HEAT_TO_PACK + k] = 0.0
        w[L_HVAC_HEAT + k] = 0.0
        w[L_ACTIVE + k] = 1.0 if lane_runs[k] >= 0 and n > 0 else 0.0
        w[L_STATUS + k] = STATUS_COMPLETE
        w[L_ROWS + k] = 0.0
        w[L_INFEASIBLE_ROW + k] = -1.0
        w[L_FLOOR_ROW + k] = -1.0
        w[L_ETA_NEG_COUNT + k] = 0.0
        w[L_ETA_NEG_ROW + k] = -1.0
        w[L_BELOW_ROW + k] = -1.0
        w[L_BELOW_SOC_PREV + k] = math.nan
        w[L_BELOW_SOC + k] = math.nan
        w[L_TEMP_MAX + k] = -math.inf
        w[L_TEMP_MIN + k] = math.inf
        w[L_CURRENT_MAX + k] = -math.inf
        w[L_CURRENT_MIN + k] = math.inf
        w[L_VOLTAGE_MAX + k] = -math.inf
        w[L_VOLTAGE_MIN + k] = math.inf
        w[L_CURRENT_SQ_SUM + k] = 0.0
        w[L_BTMS_ENERGY + k] = 0.0
        w[L_FALLBACK + k] = 1.0 if lane_runs[k] >= 0 and n == 0 else 0.0
        w[L_WROTE + k] = 0.0
        w[L_TRACE_MISS + k] = 0.0
        w[L_REGEN_LIMITED + k] = 0.0
        w[L_CUTOFF_ROW + k] = -1.0
        w[L_SOC_MAX + k] = -math.inf
        w[L_R_FACTOR + k] = 1.0
        w[L_RHO + k] = w[K_AIR_DENSITY * LANES + k]
        w[L_LIMIT + k] = 0.0
        load_segment(w, k, ocv_all, o0, table_len[k])

    exact = integrator == INTEGRATOR_EXACT
    stop_infeasible = on_infeasible == ON_INFEASIBLE_STOP
    channel = w[L_USE_CHANNEL] != 0.0
    distance = np.empty(n)
    distance_km = 0.0
    n_segment = 0
    cabin_dt = math.nan  # the step of the lanes' cabin phi (L_CAB_PHI)
    ambient_prev = math.nan  # the inputs of the lanes' L_AMB_* rows
    pressure_prev = math.nan
    # the history's buffer (flush_rows) and each lane's rows written so far
    hist = np.empty((N_OUTPUTS, LANES, HISTORY_CHUNK) if write_rows else (1, 1, 1))
    wrote = np.zeros(LANES, dtype=np.int64)
    j0 = 0
    for j in range(n):
        distance[j] = distance_km
        if n_segment > 0:
            for k in range(LANES):
                if w[L_OCV_MISS + k] != 0.0:
                    load_segment(w, k, ocv_all, table_off[k], table_len[k])
        g = a + j
        last = j == n - 1
        dt = 0.0 if last else t[j + 1] - t[j]
        ambient_j = ambient_all[g]
        pressure_j = pressure_all[g]
        if j == 0 or not (
            same_input(ambient_j, ambient_prev) and same_input(pressure_j, pressure_prev)
        ):
            # the ambient's terms of the row: once for a run of constant ambient and pressure
            for k in range(LANES):
                load_ambient(w, k, ambient_j, pressure_j, lean)
            ambient_prev = ambient_j
            pressure_prev = pressure_j
        # (not on the last row: no step follows it, and its dt = 0 would give the heater
        # loop's phi 0/0)
        if cabin and dt != cabin_dt and not last:
            for k in range(LANES):
                w[L_CAB_PHI + k] = cabin_phi(cabin_eta(w, LANES, k), dt, exact)
                if cabin >= CABIN_LOOP:
                    alpha, beta = loop_phi(w, LANES, k, dt, exact)
                    w[L_LOOP_ALPHA + k] = alpha
                    w[L_LOOP_BETA + k] = beta
                if cabin == CABIN_NODES:
                    (w[L_NP00 + k], w[L_NP01 + k], w[L_NP02 + k], w[L_NP10 + k], w[L_NP11 + k],
                     w[L_NP12 + k], w[L_NP20 + k], w[L_NP21 + k],
                     w[L_NP22 + k]) = nodes_phi(w, LANES, k, dt, exact)  # fmt: skip
            cabin_dt = dt
        n_active, n_big, n_segment = lanes_step(
            w, j, last, dt, speed_all[g], accel_all[g], sin_grade_all[g], cos_grade_all[g],
            wind_all[g], power_all[g], ambient_all[g], pressure_all[g], measured_all[g],
            btms_all[g],
            use_measured, exact, stop_infeasible, stop_at_floor, channel, lean, resistive,
            write_rows, table, cabin, no_btms,
        )  # fmt: skip
        if n_big > 0:
            # |eta*dt| beyond the series: the exact step with expm1 (step.phi)
            for k in range(LANES):
                eta = w[L_ETA + k]
                x = -eta * dt
                if w[L_ACTIVE + k] != 0.0 and not abs(x) < PHI_SERIES_LIMIT:
                    w[L_TEMPERATURE + k] = temperature_step(
                        w[L_ROW_TEMPERATURE + k], w[L_TAU + k], eta, dt, phi(x)
                    )
        if write_rows:
            jj = j - j0
            for k in range(LANES):
                if w[L_WROTE + k] != 0.0:
                    wrote[k] = j + 1
                    hist[O_CURRENT, k, jj] = w[L_CURRENT + k]
                    hist[O_VOLTAGE, k, jj] = w[L_VOLTAGE + k]
                    hist[O_OCV, k, jj] = w[L_OCV + k]
                    hist[O_TEMPERATURE, k, jj] = w[L_ROW_TEMPERATURE + k]
                    hist[O_SOC, k, jj] = w[L_SOC_PREV + k]
                    hist[O_CHARGE, k, jj] = w[L_ROW_CHARGE + k]
                    hist[O_ENERGY, k, jj] = w[L_ROW_ENERGY + k]
                    hist[O_ETA, k, jj] = w[L_ETA + k]
                    hist[O_FORCE, k, jj] = w[L_FORCE + k]
                    # a lean block's runs have neither a BTMS that can switch on nor a
                    # response (layout.CONSTANT_ROWS "general", "responsive"), a block
                    # without the cabin no cabin: those rows are constants, filled in by the
                    # caller (batch._histories), as the one-run loop leaves them (ROWS_VARYING)
                    if not lean:
                        hist[O_BTMS_HEAT, k, jj] = w[L_BTMS_HEAT + k]
                        hist[O_BTMS_ELEC, k, jj] = w[L_BTMS_ELEC + k]
                        hist[O_MODE, k, jj] = w[L_MODE + k]
                        hist[O_R_FACTOR, k, jj] = w[L_R_FACTOR + k]
                        hist[O_AIR_DENSITY, k, jj] = w[L_RHO + k]
                        hist[O_LIMIT, k, jj] = w[L_LIMIT + k]
                    if cabin:
                        hist[O_CABIN, k, jj] = w[L_ROW_CABIN + k]
                        hist[O_HVAC_ELEC, k, jj] = w[L_HVAC_ELEC + k]
                        hist[O_HEAT_TO_PACK, k, jj] = w[L_HEAT_TO_PACK + k]
                        hist[O_HVAC_HEAT, k, jj] = w[L_HVAC_HEAT + k]
                        if cabin >= CABIN_LOOP:
                            hist[O_LOOP, k, jj] = w[L_ROW_LOOP + k]
                        else:
                            hist[O_LOOP, k, jj] = math.nan
                        if cabin == CABIN_NODES:
                            hist[O_INTERIOR, k, jj] = w[L_ROW_INTERIOR + k]
                        else:
                            hist[O_INTERIOR, k, jj] = math.nan
            if jj == HISTORY_CHUNK - 1:
                flush_rows(out, hist, lane_runs, wrote, j0, HISTORY_CHUNK, lean, cabin)
                j0 = j + 1
        if n_active == 0:
            break
        distance_km = distance_step(distance_km, speed_all_d[j], dt)
    if write_rows:
        # before the runs redone by the one-run loop below write their own rows
        flush_rows(out, hist, lane_runs, wrote, j0, HISTORY_CHUNK, lean, cabin)

    for k in range(LANES):
        r = lane_runs[k]
        if r < 0:
            continue
        if w[L_FALLBACK + k] != 0.0:
            batch_run(
                r, drive_offsets, time_all, speed_all, accel_all, sin_grade_all,
                cos_grade_all, wind_all, power_all, ambient_all, pressure_all, measured_all,
                btms_all, run_param, run_drive, run_ambient, run_t0, run_soc0, scalars_all,
                vehicle_all, ocv_bounds, ocv_all, use_measured, integrator, on_infeasible,
                stop_at_floor, out, write_rows, summary,
            )  # fmt: skip
            continue
        srow = summary[r]
        rows = int(w[L_ROWS + k])
        last_row = rows - 1
        below = int(w[L_BELOW_ROW + k])
        srow[S_ROWS] = rows
        srow[S_STATUS] = w[L_STATUS + k]
        srow[S_INFEASIBLE_ROW] = w[L_INFEASIBLE_ROW + k]
        srow[S_FLOOR_ROW] = w[L_FLOOR_ROW + k]
        srow[S_TIME_FIRST] = t[0]
        srow[S_TIME_LAST] = t[last_row]
        srow[S_DISTANCE_KM] = distance[last_row]
        srow[S_CHARGE_AH] = w[L_CHARGE + k]
        srow[S_ENERGY_WH] = w[L_ENERGY + k]
        srow[S_SOC_FIRST] = run_soc0[r]
        srow[S_SOC_LAST] = w[L_SOC + k]
        srow[S_TEMP_FIRST] = run_t0[r]
        srow[S_TEMP_LAST] = w[L_TEMPERATURE + k]
        srow[S_TEMP_MAX] = w[L_TEMP_MAX + k]
        srow[S_TEMP_MIN] = w[L_TEMP_MIN + k]
        srow[S_CURRENT_MAX] = w[L_CURRENT_MAX + k]
        srow[S_CURRENT_MIN] = w[L_CURRENT_MIN + k]
        srow[S_CURRENT_SQ_SUM] = w[L_CURRENT_SQ_SUM + k]
        srow[S_BTMS_ENERGY_J] = w[L_BTMS_ENERGY + k]
        srow[S_ETA_NEG_COUNT] = w[L_ETA_NEG_COUNT + k]
        srow[S_ETA_NEG_ROW] = w[L_ETA_NEG_ROW + k]
        srow[S_BELOW_ROW] = below
        srow[S_BELOW_SOC_PREV] = w[L_BELOW_SOC_PREV + k]
        srow[S_BELOW_SOC] = w[L_BELOW_SOC + k]
        srow[S_BELOW_DIST_PREV] = distance[below - 1] if below > 0 else math.nan
        srow[S_BELOW_DIST] = distance[below] if below >= 0 else math.nan
        srow[S_BELOW_TIME_PREV] = t[below - 1] if below > 0 else math.nan
        srow[S_BELOW_TIME] = t[below] if below >= 0 else math.nan
        srow[S_VOLTAGE_MIN] = w[L_VOLTAGE_MIN + k]
        srow[S_VOLTAGE_MAX] = w[L_VOLTAGE_MAX + k]
        srow[S_TRACE_MISS_S] = w[L_TRACE_MISS + k]
        srow[S_REGEN_LIMITED_S] = w[L_REGEN_LIMITED + k]
        srow[S_CUTOFF_ROW] = w[L_CUTOFF_ROW + k]
        srow[S_SOC_MAX] = w[L_SOC_MAX + k]
        srow[S_HVAC_ENERGY_J] = w[L_HVAC_ENERGY + k]
        srow[S_CABIN_LAST] = w[L_CABIN + k] if w[K_CABIN * LANES + k] != 0.0 else math.nan


def lanes_kernel(
    block_runs, block_drive, drive_offsets, time_all, speed_all, accel_all, sin_grade_all,
    cos_grade_all, wind_all, power_all, ambient_all, pressure_all, measured_all, btms_all,
    run_param,
    run_drive, run_ambient, run_t0, run_soc0, scalars_all, vehicle_all, ocv_bounds, ocv_all,
    use_measured, integrator, on_infeasible, stop_at_floor, out, write_rows, summary, lean,
    resistive, table, cabin, no_btms,
):  # fmt: skip
    """The batch in blocks of ``LANES`` runs of one drive, blocks in parallel (``prange``).

    ``block_runs[b]`` holds the runs of block ``b`` (-1: an empty lane), all on drive
    ``block_drive[b]``; the other arguments are those of :func:`.loop.runs_kernel`, and the
    results (``summary[r]``, ``out[r]``) are the same as there, to the last bit. Every block
    takes the step's version ``lean``, ``resistive``, ``table`` (with ``write_rows`` the
    fourth flag, ``history``; :func:`block_variants` groups the blocks). Compiled, this is
    :func:`lanes_version`, one kernel per version (:func:`evtherm.engine.compile.kernel`), so
    numba compiles a version only when a batch needs it.
    """
    for b in prange(block_runs.shape[0]):
        lanes_block(
            block_runs[b], block_drive[b], drive_offsets, time_all, speed_all, accel_all,
            sin_grade_all, cos_grade_all, wind_all, power_all, ambient_all, pressure_all,
            measured_all, btms_all, run_param, run_drive, run_ambient, run_t0, run_soc0,
            scalars_all, vehicle_all, ocv_bounds, ocv_all, use_measured, integrator,
            on_infeasible, stop_at_floor, out, write_rows, summary, lean, resistive, table,
            cabin, no_btms,
        )  # fmt: skip


#: The version of :func:`lanes_version`: :mod:`.compile` compiles one copy of it per version,
#: with these globals set (numba takes globals as compile-time constants). Passing the flags as
#: ``numba.literally`` arguments instead costs a partial recompile (about 25 ms) on every call.
VERSION_LEAN = False
VERSION_RESISTIVE = True
VERSION_TABLE = True
VERSION_HISTORY = False
VERSION_CABIN = CABIN_NONE
VERSION_NO_BTMS = False


def lanes_version(
    block_runs, block_drive, drive_offsets, time_all, speed_all, accel_all, sin_grade_all,
    cos_grade_all, wind_all, power_all, ambient_all, pressure_all, measured_all, btms_all,
    run_param,
    run_drive, run_ambient, run_t0, run_soc0, scalars_all, vehicle_all, ocv_bounds, ocv_all,
    use_measured, integrator, on_infeasible, stop_at_floor, out, write_rows, summary,
):  # fmt: skip
    """:func:`lanes_kernel` in one version of the step (the ``VERSION_*`` globals);
    ``write_rows`` must equal ``VERSION_HISTORY``."""
    for b in prange(block_runs.shape[0]):
        lanes_block(
            block_runs[b], block_drive[b], drive_offsets, time_all, speed_all, accel_all,
            sin_grade_all, cos_grade_all, wind_all, power_all, ambient_all, pressure_all,
            measured_all, btms_all, run_param, run_drive, run_ambient, run_t0, run_soc0,
            scalars_all, vehicle_all, ocv_bounds, ocv_all, use_measured, integrator,
            on_infeasible, stop_at_floor, out, VERSION_HISTORY, summary, VERSION_LEAN,
            VERSION_RESISTIVE, VERSION_TABLE, VERSION_CABIN, VERSION_NO_BTMS,
        )  # fmt: skip


def block_variants(block_runs, run_param, run_ambient, scalars_all, vehicle_all, ocv_bounds,
                   history):  # fmt: skip
    """The version ``(lean, resistive, table, cabin, no_btms)`` of :func:`lanes_step` per
    block (NumPy).

    ``lean``: no lane can switch its BTMS on, every lane has the physical force form, takes
    its ambient from the same place and has every response to temperature and load off
    (:func:`.step.responsive_terms`, the predicate of the run constants); ``resistive``: some
    lane has ``R > 0``; ``table``: some lane has a voltage table. Histories take the version
    with the resistance and the table, lean or not (storing them costs more than the step; the
    lean one stores only the rows that vary in its runs), and a table implies ``resistive``
    (which handles R = 0 lanes exactly), so a batch needs at most 7 versions, usually one.
    ``cabin``: some lane has its cabin on (issue 12, ``CABIN_ON``; ``CABIN_LOOP`` when some
    lane has its heater loop too, ``CABIN_NODES`` when some lane has the cabin's interior
    mass); such a block takes the general version (not lean,
    resistive, table) with the cabin, so the cabin adds one version (two with histories), the
    loop one more. ``no_btms``: a block that is not lean and in which no lane can switch its
    BTMS on (summaries only; the default presets' blocks with a response on), which takes the
    general step without its thermostat.
    """
    runs = np.where(block_runs >= 0, block_runs, block_runs[:, :1])
    p = run_param[runs]
    # each predicate per parameter set (columns of the packed rows), then per lane
    s, v = scalars_all.T, vehicle_all.T
    no_btms = ((s[P_HEAT_ON] == -math.inf) & (s[P_COOL_ON] == math.inf))[p]
    physical = (v[V_ROAD_LOAD] == 0.0)[p]
    channel = np.isnan(run_ambient[runs])
    same_channel = channel == channel[:, :1]
    paper = ~np.asarray(responsive_terms(s, v), dtype=bool)[p]
    lean = np.all(no_btms & physical & same_channel & paper, axis=1)
    resistive = np.any((s[P_R_BATTERY] != 0.0)[p], axis=1)
    table = np.any((ocv_bounds[:, 1] - ocv_bounds[:, 0] > 1)[p], axis=1)
    cabin_on = np.any((s[P_HVAC_ENABLED] != 0.0)[p], axis=1)
    loop_on = np.any(((s[P_HVAC_ENABLED] != 0.0) & (s[P_LOOP_ON] != 0.0))[p], axis=1)
    interior_on = np.any(
        ((s[P_HVAC_ENABLED] != 0.0) & (s[P_INT_C] > 0.0) & (s[P_INT_UA] > 0.0))[p], axis=1
    )
    cabin = np.where(loop_on, CABIN_LOOP, np.where(cabin_on, CABIN_ON, CABIN_NONE))
    cabin = np.where(interior_on, CABIN_NODES, cabin)
    general = cabin_on ^ True
    if history:
        # lean or general, each with the resistance and the table: two versions, the lean one
        # storing the ten rows that vary in its runs, not twenty-two (and the thermostat kept:
        # the stores cost more than it)
        return lean & general, np.ones_like(lean), np.ones_like(lean), cabin, np.zeros_like(lean)
    # a block that is not lean and whose every lane has no BTMS: the general step without its
    # thermostat (3-5 % of a lane-step with every issue-11 response on, docs/performance.md)
    no_btms_block = np.all(no_btms, axis=1) & ((lean & general) ^ True)
    return lean & general, resistive | table | cabin_on, table | cabin_on, cabin, no_btms_block

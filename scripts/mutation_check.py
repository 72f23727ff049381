"""Hand-made mutation check: put one small bug into a copy of the tree, run the tests, repeat.

Each mutant is ``(id, file, original snippet, replacement, description)``; a mutant may change
several snippets at once (the same bug in every copy of a piece of code). The original must
occur exactly once in its file (or, for a file marked ``every(...)``, at least once: the same bug
in every copy of code that is still written more than once), so that a refactoring that moves the code makes the mutant
*not applicable* (reported as such, never silently counted) until it is re-targeted.

The engine-step mutants target ``src/evtherm/engine/`` (the one copy of the step's physics
since the engine refactor, issue 10); the "engine" group also holds the columns built from it.

For every mutant the script copies ``src/`` and ``tests/`` (and ``pyproject.toml``) into a
temporary directory, applies the edit, and runs the mutant's group of tests there with
``pytest -x``. A mutant is *killed* when pytest fails (exit code 1), *survives* when it passes;
a *timeout* counts against the score (re-run it alone with a longer ``--timeout``).
A collection or import error (exit code 2-4) counts as killed but is flagged ``error``: a mutant
should be a behaviour change, not a syntax error.

Run by hand, from the repository root (a few minutes per group on two cores; numba compiles the
kernels afresh in every copy)::

    python scripts/mutation_check.py              # every mutant, score per group
    python scripts/mutation_check.py --group engine --jobs 2
    python scripts/mutation_check.py --only E01,M04 -v   # show pytest's output
    python scripts/mutation_check.py --list       # list, and check that every snippet applies
    python scripts/mutation_check.py --only C17 --tests tests/test_cabin.py::test_x  # one test

The score is ``killed / applicable`` per group; docs/testing.md records the last run.
"""

from __future__ import annotations

import argparse
import os
import queue
import shutil
import subprocess
import sys
import tempfile
import time
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


@dataclass(frozen=True)
class Mutant:
    id: str
    group: str
    edits: tuple[tuple[str, str, str], ...]  # (file, original, replacement); "*file": every copy
    description: str


def m(id_, group, file, original, replacement, description, *more):
    edits = [(file, original, replacement), *more]
    return Mutant(id_, group, tuple(edits), description)


def every(file: str) -> str:
    """Mark ``file`` so that the edit replaces every copy of the snippet (at least one)."""
    return "*" + file


STEP = "src/evtherm/engine/step.py"
LOOP = "src/evtherm/engine/loop.py"
LANES = "src/evtherm/engine/lanes.py"
ONLINE = "src/evtherm/engine/online.py"
LAYOUT = "src/evtherm/engine/layout.py"
SIM = "src/evtherm/simulation.py"
THERMAL = "src/evtherm/thermal.py"
VEHICLE = "src/evtherm/vehicle.py"
ARRAYS = "src/evtherm/engine/arrays.py"
POWERTRAIN = "src/evtherm/powertrain.py"
BATTERY = "src/evtherm/battery.py"
IDENT = "src/evtherm/identify/thermal.py"
CABIN = "src/evtherm/cabin.py"
BATCH = "src/evtherm/batch.py"
GUARDS = "src/evtherm/guards.py"
VALIDATE = "src/evtherm/validate.py"

#: The tests each group runs (the reference tests first: they are the fast killers).
GROUP_TESTS = {
    "engine": ["tests/test_reference_model.py", "tests/test_reference_laws.py"],
    "model": [
        "tests/test_reference_laws.py", "tests/test_thermal.py",
        "tests/test_vehicle_powertrain.py", "tests/test_battery.py",
    ],
    "voltage": ["tests/test_reference_laws.py", "tests/test_reference_model.py",
                "tests/test_battery.py"],
    "identify": ["tests/test_identify.py"],
    # issue 11: the step's terms (checked against independent references in
    # test_reference_responses.py and against the twins in test_stepterms.py), then whole runs
    "responses": ["tests/test_reference_responses.py", "tests/test_stepterms.py",
                  "tests/test_responses_run.py"],
    "twins": ["tests/test_reference_responses.py", "tests/test_response_terms.py",
              "tests/test_stepterms.py"],
    # issue 12: the cabin and its climate control (engine step, the loops' coupling, the NumPy
    # twin in cabin.py); the reference model's cabin in test_cabin.py first
    "cabin": ["tests/test_cabin.py", "tests/test_reference_model.py"],
    # the heater's coolant loop (hvac.heater_loop): closed forms, the twin, every path
    "loop": ["tests/test_cabin_loop.py"],
    # the cabin's interior mass (hvac.interior_*): closed forms, the reference, the twin, every
    # path
    "interior": ["tests/test_cabin_interior.py"],
    # the heater loop's automatic blower (hvac.blower_conductance_W_K): the controller written
    # out, the closed-form rest, solve_ivp, the twins, every path
    "blower": ["tests/test_cabin_blower.py"],
    # the loop's compiled versions and the batch histories' constant rows
    "versions": ["tests/test_run_versions.py", "tests/test_batch.py"],
    # the interval rows (vehicle.step_motion, the online stepper's own interval row)
    "motion": ["tests/test_interval_speed.py", "tests/test_reference_model.py",
               "tests/test_reference_laws.py", "tests/test_online.py"],
    # simulate()'s one-run path (session 7): the loop's own motion rows, its lean entry, the
    # channels' masks, the zero test of a grade, the guard cut's rerun, the thread's scratch
    "simpath": ["tests/test_simulate_path.py", "tests/test_output_check.py",
                "tests/test_btms.py"],
    # simulate()'s work around the loop (session 5): the constant rows, the one check, the
    # passes, the warnings from the loop's sums, the kept vectors
    "outputs": ["tests/test_output_check.py", "tests/test_reliability.py"],
    # the lanes' shortcuts (session 6): the bounds against the limits, the lanes against
    # simulate() with limits in one lane of a block and a changing ambient
    "shortcuts": ["tests/test_step_shortcuts.py", "tests/test_batch_lanes.py"],
    # the public batch's Python around its kernels (session 7): the kept rows of pack_params,
    # its tables, the summary's guard on the columns
    "packing": ["tests/test_responses_run.py", "tests/test_online.py", "tests/test_batch.py",
                "tests/test_reliability.py"],
    # the lanes' histories (session 8): the rows a block stores by its version, lean blocks
    # with histories; the filling of rows zero-read by a grade file
    "histories": ["tests/test_batch_lanes.py", "tests/test_robustness.py"],
    # the temperature channel's own limits in validate (session 11): its step, the rises
    # faster than the lumped pack's heat bound (written out in the tests)
    "sensor": ["tests/test_validate.py"],
}  # fmt: skip

MUTANTS = [
    # --- the engine step (src/evtherm/engine/: step.py, and the loops that call it) ---------
    m("E01", "engine", STEP,
      "    if abs(x) < PHI_SERIES_LIMIT:\n        return phi_series(x)",
      "    if abs(x) < 10.0:\n        return phi_series(x)",
      "exact step's series used beyond its range (threshold changed inside phi only)"),
    m("E02", "engine", STEP, "    a0 = 1.0 + x * 0.5\n", "    a0 = 1.0 + x * 0.4\n",
      "wrong coefficient in the phi series"),
    m("E03", "engine", STEP, "    return math.expm1(x) / x\n", "    return math.exp(x) / x\n",
      "expm1 branch of phi uses exp"),
    m("E04", "engine", STEP,
      "return first if pos <= 0.0 else (last if pos >= pos_max else inside)",
      "return last if pos <= 0.0 else (last if pos >= pos_max else inside)",
      "OCV at or below 0 % SOC clamped to the 100 % voltage"),
    m("E05", "engine", STEP,
      "return first if pos <= 0.0 else (last if pos >= pos_max else inside)",
      "return first if pos <= 0.0 else (first if pos >= pos_max else inside)",
      "OCV at or above 100 % SOC clamped to the 0 % voltage"),
    m("E40", "engine", STEP, "    return pos >= k and pos < k + 1.0\n",
      "    return pos >= k - 1.0 and pos < k + 1.0\n",
      "the one-run loop keeps the voltage table's segment after the SOC has left it downwards"),
    m("E41", "engine", LOOP, "            if not in_segment(pos, ocv_k):\n",
      "            if ocv_k != ocv_k:\n",
      "the one-run loop never looks the voltage table's segment up again"),
    m("E06", "engine", STEP, "    inside = value_k + (value_k1 - value_k) * (pos - pos_k)\n",
      "    inside = value_k + 0.0 * (value_k1 - value_k) * (pos - pos_k)\n",
      "OCV table not interpolated (step function)"),
    m("E07", "engine", STEP, "(mode == MODE_HEAT) & (temperature >= heat_off)",
      "(mode == MODE_HEAT) & (temperature >= heat_on)", "heating switches off at the on threshold"),
    m("E08", "engine", STEP, "(mode == MODE_COOL) & (temperature <= cool_off)",
      "(mode == MODE_COOL) & (temperature <= cool_on)", "cooling switches off at the on threshold"),
    m("E09", "engine", STEP, "    return MODE_OFF if enable <= 0.0 else mode\n",
      "    return mode\n", "BTMS schedule (enable = 0) does not stop a running mode"),
    m("E10", "engine", STEP, "    minus_cool_w = -cool_w\n", "    minus_cool_w = cool_w\n",
      "cooling power heats the pack"),
    m("E11", "engine", STEP, "    ua_total = ua_with_cool if cooling else ua\n",
      "    ua_total = ua\n", "coolant conductance left out of eta"),
    m("E12", "engine", STEP, "    ua_air_sink = ua_air + ua_cool_sink\n",
      "    ua_air_sink = ua_air - ua_cool_sink\n", "coolant sink with the wrong sign"),
    m("E13", "engine", STEP, "btms_elec = heat_elec_w if heating else",
      "btms_elec = heat_w if heating else", "heater's electrical power ignores its COP"),
    m("E14", "engine", STEP, "    current = i0 + current_at_power(power, u_eff, r_batt)\n",
      "    current = i0 + current_at_power(power, u_oc, r_batt)\n",
      "current root uses U_oc instead of U_oc - R*i0"),
    m("E15", "engine", STEP,
      "    feasible = (r_batt == 0.0) | ((u_eff * u_eff - 4.0 * r_batt * power < 0.0) ^ True)\n",
      "    feasible = (r_batt == 0.0) | ((u_oc * u_oc - 4.0 * r_batt * power < 0.0) ^ True)\n",
      "feasibility judged at U_oc instead of U_oc - R*i0 (the maximum power)"),
    m("E16", "engine", STEP,
      "    heat_input = r_heat * current * current + entropic_offset * current + ua_temp_sum - q0",
      "    heat_input = r_heat * current * current + entropic_offset * current + ua_temp_sum + q0",
      "heat offset Q0 with the wrong sign in tau"),
    m("E17", "engine", STEP, "    eta = (ua_total - entropic * current) * inv_c_therm\n",
      "    eta = (ua_total + entropic * current) * inv_c_therm\n", "eta with the wrong sign of C_e"),
    m("E18", "engine", STEP, "    tau = (heat_input + btms_heat) * inv_c_therm\n",
      "    tau = heat_input * inv_c_therm\n", "BTMS heat left out of tau"),
    m("E19", "engine", STEP,
      "    return temperature + (tau - eta * temperature) * dt * phi_value\n",
      "    return temperature + (tau + eta * temperature) * dt * phi_value\n",
      "temperature step with +eta*T"),
    m("E20", "engine", LOOP, "phi(-eta * dt) if exact else 1.0",
      "phi(-eta * dt) if exact else phi(-eta * dt)",
      "explicit Euler silently exact, in every loop",
      (ONLINE, "phi(-eta * dt) if exact else 1.0", "phi(-eta * dt) if exact else phi(-eta * dt)"),
      (LANES, "phi_series(x) if exact else 1.0", "phi_series(x)")),
    m("E21", "engine", STEP, "(u_oc - r_batt * current > v_max)",
      "(u_oc - r_batt * current > v_max + 1.0)", "constant-voltage clip 1 V late"),
    m("E22", "engine", STEP,
      "    new_energy = energy_Wh + voltage * charge_As * HOURS_PER_SECOND\n",
      "    new_energy = energy_Wh + voltage * current * HOURS_PER_SECOND\n",
      "energy integrates U*i without dt"),
    m("E23", "engine", STEP, "    new_soc = soc - charge_As * soc_per_As\n",
      "    new_soc = soc + charge_As * soc_per_As\n", "Eq. 21 as printed (SOC rises while driving)"),
    m("E24", "engine", STEP, "    return distance_km + speed * dt * KM_PER_M\n",
      "    return distance_km + speed * KM_PER_M\n", "distance without dt"),
    m("E25", "engine", STEP,
      "    drag_N = drag_factor * relative_air_speed * abs(relative_air_speed)\n",
      "    drag_N = drag_factor * relative_air_speed * relative_air_speed\n",
      "drag loses its sign when the relative wind reverses"),
    # (rolling resistance or road-load A at standstill alone is equivalent: V*F = 0 there)
    m("E26", "engine", STEP, "    moving = speed > 0.0\n", "    moving = speed > 1.0\n",
      "rolling resistance and road-load A missing below 1 m/s"),
    m("E27", "engine", STEP, "    efficiency = inv_eff_drive if force > 0.0 else inv_eff_regen\n",
      "    efficiency = inv_eff_drive\n", "regen uses the drive efficiency"),
    m("E28", "engine", STEP, "        + load_c * relative_air_speed * abs(relative_air_speed)\n",
      "        + load_c * speed * speed\n", "road-load quadratic term ignores the wind"),
    m("E29", "engine", THERMAL, '"heat_entropic_W": entropic_V_K * i * (temp + KELVIN_OFFSET),',
      '"heat_entropic_W": entropic_V_K * i * (temp + 273.15),',
      "entropic column with 273.15 (the kernel keeps 273)"),
    m("E30", "engine", THERMAL, '"heat_ohmic_W": resistance_ohm * i * i,',
      '"heat_ohmic_W": resistance_ohm * i * abs(i) * 0.5 + resistance_ohm * i * i * 0.5,',
      "ohmic column negative while charging"),
    m("E31", "engine", THERMAL, "        + heat_offset_W,\n    }", "\n    }",
      "heat-to-ambient column without Q0"),
    m("E32", "engine", SIM, '"heat_btms_W": out[L.O_BTMS_HEAT],',
      '"heat_btms_W": out[L.O_BTMS_ELEC],', "BTMS heat column shows the electrical power"),
    m("E33", "engine", STEP, "    grade_N = weight * sin_grade\n",
      "    grade_N = -weight * sin_grade\n", "grade force with the wrong sign"),
    m("E34", "engine", STEP,
      "c[K_INERTIA * stride + lane] = vehicle[V_ROTATING_MASS_FACTOR] * mass",
      "c[K_INERTIA * stride + lane] = mass", "rotating-mass factor dropped (run constants)"),
    m("E35", "engine", STEP,
      "c[K_INV_EFF_REGEN * stride + lane] = 1.0 / vehicle[V_EFFICIENCY_REGEN]",
      "c[K_INV_EFF_REGEN * stride + lane] = vehicle[V_EFFICIENCY_REGEN]",
      "regen efficiency multiplied instead of divided (run constants)"),
    m("E36", "engine", STEP,
      "c[K_ENTROPIC_OFFSET * stride + lane] = scalars[P_ENTROPIC] * KELVIN_OFFSET",
      "c[K_ENTROPIC_OFFSET * stride + lane] = scalars[P_ENTROPIC] * 273.15",
      "tau with 273.15 (run constants)"),
    m("E37", "engine", STEP, "    return u_oc - r_batt * current\n",
      "    return u_oc + r_batt * current\n", "terminal voltage rises under discharge"),
    m("E38", "engine", STEP,
      "c[K_HEAT_ELEC * stride + lane] = scalars[P_HEAT_W] / scalars[P_COP_HEAT]",
      "c[K_HEAT_ELEC * stride + lane] = scalars[P_HEAT_W] * scalars[P_COP_HEAT]",
      "heater COP multiplied (run constants)"),
    m("E39", "engine", LANES, "and not abs(x) < PHI_SERIES_LIMIT:", "and not abs(x) < 10.0:",
      "lanes: series used beyond its range (the expm1 redo skipped)",
      (LANES, "series = (abs(x) < PHI_SERIES_LIMIT)", "series = (abs(x) < 10.0)")),
    # --- the step's responses to temperature and load (issue 11) -----------------------------
    m("R01", "responses", STEP, "exp_small(ea_over_rg_K * (1.0 / safe - inv_reference_K))",
      "exp_small(ea_over_rg_K * (inv_reference_K - 1.0 / safe))",
      "Arrhenius factor falls in the cold (1/T_ref - 1/T)"),
    m("R02", "responses", STEP, "    kelvin = temperature_C + KELVIN_OFFSET\n",
      "    kelvin = temperature_C + 273.15\n", "Arrhenius with 273.15 (the model keeps 273)"),
    m("R03", "responses", STEP, "    return 1.0 if ea_over_rg_K == 0.0 else factor\n",
      "    return 1.0 if ea_over_rg_K == 0.0 else 1.0\n", "Arrhenius factor always 1"),
    m("R04", "responses", STEP, "    return ocv_reference_V + slope_V_K * (temperature_C - reference_C)\n",
      "    return ocv_reference_V + slope_V_K * (reference_C - temperature_C)\n",
      "OCV shift with the wrong sign of T - T_ref"),
    m("R05", "responses", STEP,
      "    ocv_slope = -scalars[P_ENTROPIC] if scalars[P_OCV_SHIFT] != 0.0 else 0.0\n",
      "    ocv_slope = scalars[P_ENTROPIC] if scalars[P_OCV_SHIFT] != 0.0 else 0.0\n",
      "dU_oc/dT = +C_entrop (run constants)"),
    m("R06", "responses", STEP,
      "    return SEA_LEVEL_PRESSURE_PA * (1.0 - BAROMETRIC_K_PER_M * elevation_m) ** BAROMETRIC_EXPONENT\n",
      "    return SEA_LEVEL_PRESSURE_PA * (1.0 + BAROMETRIC_K_PER_M * elevation_m) ** BAROMETRIC_EXPONENT\n",
      "pressure rises with elevation"),
    m("R07", "responses", STEP,
      "    return pressure_Pa / (AIR_GAS_CONSTANT_J_KG_K * (ambient_C + KELVIN_OFFSET))\n",
      "    return pressure_Pa / (AIR_GAS_CONSTANT_J_KG_K * (ambient_C + 273.15))\n",
      "air density with 273.15"),
    m("R08", "responses", STEP,
      "rho_ambient = air_density(ambient, pressure if pressure == pressure else own_pressure)",
      "rho_ambient = air_density(ambient, own_pressure)",
      "the drive's pressure (elevation) channel ignored"),
    m("R09", "responses", STEP,
      "        load_c_ambient = load_c * (rho_ambient * c[K_INV_AIR_DENSITY * stride + lane])\n",
      "        load_c_ambient = load_c\n", "road-load C not scaled by the ambient air density"),
    m("R10", "responses", STEP, "        drag = drag_ambient if from_ambient else drag\n",
      "        drag = drag if from_ambient else drag\n",
      "physical drag keeps the constant air density"),
    m("R11", "responses", STEP,
      "    losses = loss_noload_W + loss_linear * abs(wheel) + loss_quadratic_per_W * wheel * wheel\n",
      "    losses = loss_noload_W + loss_linear * wheel + loss_quadratic_per_W * wheel * wheel\n",
      "linear loss negative while braking"),
    m("R12", "responses", STEP,
      "    losses = loss_noload_W + loss_linear * abs(wheel) + loss_quadratic_per_W * wheel * wheel\n",
      "    losses = loss_noload_W + loss_linear * abs(wheel) + loss_quadratic_per_W * wheel * abs(wheel)\n",
      "quadratic loss negative while braking"),
    m("R13", "responses", STEP,
      "    losses = loss_noload_W + loss_linear * abs(wheel) + loss_quadratic_per_W * wheel * wheel\n",
      "    losses = loss_linear * abs(wheel) + loss_quadratic_per_W * wheel * wheel\n",
      "no-load loss dropped"),
    m("R14", "responses", STEP,
      "        power = battery_demand(traction, extra_W, btms_elec) + c[K_ACCESSORY_W * stride + lane]\n",
      "        power = battery_demand(traction, extra_W, btms_elec)\n",
      "accessory load dropped"),
    m("R15", "responses", STEP,
      "    x_ramp = min_of(max_of((temperature_C - cold_C) / (span if ramp else 1.0), 0.0), 1.0)\n",
      "    x_ramp = min_of(max_of((warm_C - temperature_C) / (span if ramp else 1.0), 0.0), 1.0)\n",
      "derating ramp inverted (more power in the cold)"),
    m("R16", "responses", STEP, "    x = x_ramp if ramp else x_step\n", "    x = x_ramp\n",
      "derating without ramp (cold = warm) takes the clamped ramp"),
    m("R17", "responses", STEP, "    return cold_fraction + (1.0 - cold_fraction) * x\n",
      "    return cold_fraction + (1.0 - cold_fraction) * x * x\n",
      "derating quadratic instead of linear"),
    m("R18", "responses", STEP,
      "    s_ramp = min_of(max_of((100.0 - soc_pct) / (span if ramp else 1.0), 0.0), 1.0)\n",
      "    s_ramp = min_of(max_of((100.0 - soc_pct) / (span if ramp else 1.0), 0.1), 1.0)\n",
      "a full pack still takes 10 % of the charge limit"),
    m("R19", "responses", STEP, "    s_step = 1.0 if soc_pct < 100.0 else 0.0\n",
      "    s_step = 1.0\n", "no taper (taper at 100 %): a full pack takes charge"),
    m("R20", "responses", STEP,
      "    limit = limit_W * share * derating(temperature_C, cold_C, warm_C, cold_fraction)\n    return limit if limit_W > 0.0 else math.inf\n\n\ndef discharge_limit",
      "    limit = limit_W * share * derating(temperature_C, cold_C, warm_C, cold_fraction)\n    return limit\n\n\ndef discharge_limit",
      "charge limit 0 blocks regen instead of meaning no limit"),
    m("R21", "responses", STEP, "        c[K_CHARGE_COLD * stride + lane],\n",
      "        c[K_DISCHARGE_COLD * stride + lane],\n",
      "charge limit derated with the discharge cold fraction"),
    m("R22", "responses", STEP,
      "    share = floor_fraction + (1.0 - floor_fraction) * (s_ramp if ramp else s_step)\n",
      "    share = s_ramp if ramp else s_step\n",
      "discharge limit falls to 0 at the floor (floor fraction dropped)"),
    m("R23", "responses", STEP, "    span = taper_soc_pct - floor_pct\n",
      "    span = taper_soc_pct\n", "discharge taper ramps to 0 % SOC, not to the floor"),
    m("R24", "responses", STEP, "    u_root = u_oc_V + root\n",
      "    u_root = u_oc_V - root + 1e-300\n",
      "limit current on the non-physical (high-current) root"),
    m("R25", "responses", STEP, "    num_r = u_oc_V if negative else twice_power\n",
      "    num_r = 2.0 * u_oc_V if negative else twice_power\n",
      "current above the power maximum U_oc/R"),
    m("R26", "responses", STEP,
      "    i_min = current_at_power(-(charge_W if has_charge else 0.0), u_oc, r_batt)\n",
      "    i_min = current_at_power(-(charge_W if has_charge else 0.0), u_oc, 0.0)\n",
      "charge limit ignores the resistance (limit on U_oc*i)"),
    m("R27", "responses", STEP,
      "    flag = LIMIT_REGEN if regen else (LIMIT_TRACE_MISS if miss else LIMIT_NONE)\n",
      "    flag = LIMIT_TRACE_MISS if regen else (LIMIT_REGEN if miss else LIMIT_NONE)\n",
      "regen-limited and trace-miss flags swapped"),
    m("R28", "responses", STEP,
      "    feasible = feasible | (limit == LIMIT_TRACE_MISS)\n",
      "    feasible = feasible\n", "a demand capped at the discharge limit reported infeasible"),
    m("R29", "responses", STEP,
      "    return (cutoff_V > 0.0) & (voltage < cutoff_V) & (current > 0.0)\n",
      "    return (cutoff_V > 0.0) & (voltage < cutoff_V)\n",
      "cut-off also while charging"),
    m("R30", "responses", STEP, "        r_heat = r_heat * factor\n", "        r_heat = r_heat\n",
      "Arrhenius factor left out of the ohmic heat"),
    m("R31", "responses", STEP, "        r_batt = r_batt * factor\n", "        r_batt = r_batt\n",
      "Arrhenius factor left out of the voltage drop"),
    m("R32", "responses", STEP, "        | (vehicle[V_ACCESSORY_W] != 0.0)\n", "",
      "an accessory load alone does not switch the responses on"),
    m("R33", "responses", STEP, "        | (vehicle[V_AIR_FROM_AMBIENT] != 0.0)\n", "",
      "air density from ambient alone does not switch the responses on"),
    m("R34", "responses", STEP,
      "c[K_INV_T_REF * stride + lane] = 1.0 / (scalars[P_T_REF] + KELVIN_OFFSET)",
      "c[K_INV_T_REF * stride + lane] = 1.0 / (scalars[P_T_REF] + 273.15)",
      "Arrhenius reference with 273.15 (run constants)"),
    m("R35", "responses", STEP, "    a2 = 1.0 / 24.0 + r * (1.0 / 120.0)\n",
      "    a2 = 1.0 / 25.0 + r * (1.0 / 120.0)\n", "exp_small: wrong Taylor coefficient"),
    m("R36", "responses", STEP, "    return p * two_to(k)\n",
      "    return p * two_to(k) * (1.0 - 1.52587890625e-05)\n",
      "exp_small: the scale 2^k off by 2^-16 relative"),
    m("R37", "responses", STEP,
      "            u_oc, temperature, c[K_OCV_SLOPE * stride + lane], c[K_T_REF * stride + lane]\n",
      "            u_oc, ambient, c[K_OCV_SLOPE * stride + lane], c[K_T_REF * stride + lane]\n",
      "OCV shifted by the ambient, not the pack temperature"),
    m("R38", "responses", STEP,
      "            temperature, c[K_EA_OVER_RG * stride + lane], c[K_INV_T_REF * stride + lane]\n",
      "            ambient, c[K_EA_OVER_RG * stride + lane], c[K_INV_T_REF * stride + lane]\n",
      "Arrhenius factor at the ambient, not the pack temperature"),
    m("R39", "responses", STEP,
      "            c, stride, lane, current, feasible, u_oc, r_batt, soc, temperature, branches\n",
      "            c, stride, lane, current, feasible, u_oc, r_batt, soc, ambient, branches\n",
      "the BMS limits derated at the ambient, not the pack temperature",
      (LANES, "w[L_R_BATT + k], w[L_SOC + k], w[L_TEMPERATURE + k], False,",
       "w[L_R_BATT + k], w[L_SOC + k], w[L_AMBIENT + k], False,")),
    m("R40", "responses", STEP, "    miss = has_discharge & (current > i_max) & (regen ^ True)\n",
      "    miss = has_discharge & (current > i_max + 1.0) & (regen ^ True)\n",
      "discharge limit 1 A late"),
    # --- the documented NumPy model modules ----------------------------------------------------
    m("M01", "model", THERMAL, "    small = np.abs(x) < PHI_SERIES_LIMIT\n",
      "    small = np.abs(x) < 10.0\n", "NumPy phi's series used beyond its range"),
    m("M02", "model", THERMAL, "np.where(small, phi_series(x), np.expm1(safe) / safe)",
      "np.where(small, 1.0 + x / 2.0, np.expm1(safe) / safe)", "NumPy phi's series too short"),
    m("M04", "model", THERMAL, "entropic_offset_W = entropic_V_K * KELVIN_OFFSET * i",
      "entropic_offset_W = entropic_V_K * 273.15 * i", "tau with 273.15"),
    m("M05", "model", THERMAL, "    eta = (ua - entropic_V_K * i) / heat_capacity_J_K\n",
      "    eta = (ua + entropic_V_K * i) / heat_capacity_J_K\n", "eta with the wrong sign of C_e"),
    m("M06", "model", THERMAL,
      "    heat_input_W = heat_input_W + np.asarray(btms_heat_W, dtype=float)\n",
      "    heat_input_W = heat_input_W + 0.0 * np.asarray(btms_heat_W, dtype=float)\n",
      "BTMS heat ignored in heat_coefficients"),
    m("M07", "model", THERMAL, "    return initial_C + (tau - eta * initial_C) * t * _phi(-eta * t)\n",
      "    return initial_C + (tau - eta * initial_C) * t * _phi(eta * t)\n",
      "Eq. 14 with exp(+eta t)"),
    m("M08", "model", THERMAL,
      "    return previous + (tau - eta * previous) * dt * _phi(-np.asarray(eta) * dt)\n",
      "    return previous + (tau - eta * previous) * dt\n", "exact_step is Euler"),
    m("M09", "model", THERMAL, "    return previous + (tau - eta * previous) * np.asarray(dt_s, dtype=float)\n",
      "    return previous + tau * np.asarray(dt_s, dtype=float)\n", "euler_step drops -eta*T"),
    m("M10", "model", THERMAL,
      '"heat_to_ambient_W": np.asarray(conductance_W_K) * (temp - np.asarray(ambient_C))',
      '"heat_to_ambient_W": np.asarray(conductance_W_K) * (np.asarray(ambient_C) - temp)',
      "heat to ambient with the wrong sign"),
    m("M11", "model", THERMAL, "np.copysign(np.inf, tau))", "np.inf)",
      "equilibrium +inf whatever the sign of tau"),
    m("M12", "model", VEHICLE,
      "    rolling_N = np.where(moving, mass_kg * gravity_m_s2 * rolling_resistance * cos_alpha, 0.0)\n",
      "    rolling_N = mass_kg * gravity_m_s2 * rolling_resistance * cos_alpha + 0.0 * moving\n",
      "rolling resistance at standstill"),
    m("M13", "model", VEHICLE, "        * relative_air_speed\n        * np.abs(relative_air_speed)\n",
      "        * relative_air_speed\n        * relative_air_speed\n", "drag loses its sign (Eq. 9 as printed)"),
    m("M14", "model", VEHICLE, "    return np.sin(alpha), np.cos(alpha)\n",
      "    return g, np.ones_like(g)\n",
      "small-angle grade (sin = grade, cos = 1)"),
    m("M15", "model", VEHICLE, "    constant_N = np.where(v > 0, road_load_A_N, 0.0)\n",
      "    constant_N = road_load_A_N + 0.0 * v\n", "road-load A at standstill"),
    m("M16", "model", VEHICLE,
      "    relative_air_speed = v + np.asarray(wind_speed_mps, dtype=float)\n    constant_N",
      "    relative_air_speed = v - np.asarray(wind_speed_mps, dtype=float)\n    constant_N",
      "road-load wind with the wrong sign"),
    m("M17", "model", VEHICLE,
      "        accel[0] = 0.0\n        np.divide(v[1:] - v[:-1], t[1:] - t[:-1], out=accel[1:])\n",
      "        accel[-1] = 0.0\n        np.divide(v[1:] - v[:-1], t[1:] - t[:-1], out=accel[:-1])\n",
      "forward instead of backward difference"),
    m("M18", "model", VEHICLE,
      "    inertia_N = rotating_mass_factor * mass_kg * a\n    grade_N = mass_kg * gravity_m_s2 * sin_alpha\n    rolling_N",
      "    inertia_N = mass_kg * a\n    grade_N = mass_kg * gravity_m_s2 * sin_alpha\n    rolling_N",
      "rotating-mass factor dropped"),
    m("M19", "model", POWERTRAIN,
      "efficiency = np.where(np.asarray(force_N) > 0, efficiency_drive, efficiency_regen)",
      "efficiency = np.where(np.asarray(force_N) > 0, efficiency_drive, efficiency_drive)",
      "regen uses the drive efficiency"),
    m("M20", "model", POWERTRAIN,
      "    return np.asarray(aux_current_A, dtype=float) + traction_W / np.asarray(voltage_V, dtype=float)",
      "    return 0.0 * np.asarray(aux_current_A, dtype=float) + traction_W / np.asarray(voltage_V, dtype=float)",
      "auxiliary current dropped"),
    m("M21", "model", BATTERY, "out = np.where(feasible, 2.0 * p / (u + np.sqrt(disc)), np.nan)",
      "out = np.where(feasible, 2.0 * p / (u + np.sqrt(disc) + 1e-3), np.nan)",
      "current_for_power_A slightly off"),
    m("M22", "model", BATTERY, "out = np.where(r > 0.0, u * u / (4.0 * r), np.inf)",
      "out = np.where(r > 0.0, u * u / (2.0 * r), np.inf)", "maximum power U^2/(2R)"),
    m("M23", "model", BATTERY,
      "out = np.asarray(soc0_pct, dtype=float) - PCT_PER_UNIT * np.asarray(charge_Ah, float) / cap",
      "out = np.asarray(soc0_pct, dtype=float) + PCT_PER_UNIT * np.asarray(charge_Ah, float) / cap",
      "Eq. 21 as printed"),
    m("M24", "model", BATTERY,
      "    out = np.asarray(curve.open_circuit_V(soc_pct), dtype=float) - r * np.asarray(",
      "    out = np.asarray(curve.open_circuit_V(soc_pct), dtype=float) + r * np.asarray(",
      "terminal voltage rises under discharge"),
    # --- the NumPy twins of the responses (issue 11) -------------------------------------------
    m("N01", "twins", BATTERY, "(1.0 / t_k - 1.0 / t_ref_k)", "(1.0 / t_ref_k - 1.0 / t_k)",
      "Arrhenius factor falls in the cold"),
    m("N02", "twins", BATTERY,
      "    t_k = np.asarray(temperature_C, dtype=float) + KELVIN_OFFSET\n",
      "    t_k = np.asarray(temperature_C, dtype=float) + 273.15\n", "Arrhenius with 273.15"),
    m("N03", "twins", BATTERY, "    slope_V_K = -float(entropic_V_K)\n",
      "    slope_V_K = float(entropic_V_K)\n", "dU_oc/dT = +C_entrop"),
    m("N04", "twins", VEHICLE,
      "(1.0 - BAROMETRIC_K_PER_M * h) ** BAROMETRIC_EXPONENT",
      "(1.0 - BAROMETRIC_K_PER_M * h) ** (BAROMETRIC_EXPONENT - 1.0)",
      "barometric exponent off by one"),
    m("N05", "twins", VEHICLE,
      "    temperature_K = np.asarray(ambient_C, dtype=float) + KELVIN_OFFSET\n",
      "    temperature_K = np.asarray(ambient_C, dtype=float) + 273.15\n",
      "air density with 273.15"),
    m("N06", "twins", VEHICLE,
      "    out = pressure_at_elevation_Pa(elevation_m) / (AIR_GAS_CONSTANT_J_KG_K * temperature_K)\n",
      "    out = SEA_LEVEL_PRESSURE_PA / (AIR_GAS_CONSTANT_J_KG_K * temperature_K) + 0.0 * np.asarray(elevation_m)\n",
      "air density ignores the elevation"),
    m("N07", "twins", VEHICLE,
      "    h = vehicle.elevation_m if elevation_m is None else elevation_m\n",
      "    h = vehicle.elevation_m\n", "the drive's elevation channel ignored"),
    m("N08", "twins", POWERTRAIN,
      "    losses = loss_noload_W + loss_linear * np.abs(wheel) + loss_quadratic_per_W * wheel * wheel\n",
      "    losses = loss_noload_W + loss_linear * wheel + loss_quadratic_per_W * wheel * wheel\n",
      "linear loss negative while braking"),
    m("N09", "twins", POWERTRAIN,
      "    losses = loss_noload_W + loss_linear * np.abs(wheel) + loss_quadratic_per_W * wheel * wheel\n",
      "    losses = loss_noload_W + loss_linear * np.abs(wheel) + loss_quadratic_per_W * wheel * np.abs(wheel)\n",
      "quadratic loss negative while braking"),
    m("N10", "twins", "src/evtherm/bms.py",
      "        x = np.clip((t - cold_C) / (warm_C - cold_C), 0.0, 1.0)\n",
      "        x = np.clip((t - cold_C) / (warm_C - cold_C), 0.0, 1.5)\n",
      "derating above 1 when warmer than warm_C"),
    m("N11", "twins", "src/evtherm/bms.py", "        x = np.where(t >= warm_C, 1.0, 0.0)\n",
      "        x = np.where(t > warm_C, 1.0, 0.0)\n", "step derating: warm_C itself counts as cold"),
    m("N12", "twins", "src/evtherm/bms.py",
      "np.clip((SOC_FULL_PCT - soc) / (SOC_FULL_PCT - taper_soc_pct), 0.0, 1.0)",
      "np.clip((SOC_FULL_PCT - soc) / (SOC_FULL_PCT - taper_soc_pct), 0.1, 1.0)",
      "a full pack still takes 10 % of the charge limit"),
    m("N13", "twins", "src/evtherm/bms.py", "        out = np.where(soc < SOC_FULL_PCT, 1.0, 0.0)\n",
      "        out = np.where(soc <= SOC_FULL_PCT, 1.0, 0.0)\n",
      "no taper: a pack at exactly 100 % takes charge"),
    m("N14", "twins", "src/evtherm/bms.py", "    out = floor_fraction + (1.0 - floor_fraction) * x\n",
      "    out = x\n", "discharge limit falls to 0 at the floor"),
    m("N15", "twins", "src/evtherm/bms.py",
      "        x = np.clip((soc - floor_pct) / (taper_soc_pct - floor_pct), 0.0, 1.0)\n",
      "        x = np.clip(soc / taper_soc_pct, 0.0, 1.0)\n",
      "discharge taper ramps to 0 % SOC, not to the floor"),
    m("N16", "twins", "src/evtherm/bms.py", "            battery.charge_limit_cold_fraction,\n",
      "            battery.discharge_limit_cold_fraction,\n",
      "charge limit derated with the discharge cold fraction"),
    m("N17", "twins", "src/evtherm/bms.py",
      "        i_dis = np.where(np.isnan(i_dis), u / (2.0 * r), i_dis)\n",
      "        i_dis = np.where(np.isnan(i_dis), u / r, i_dis)\n",
      "discharge limit above the power maximum clips at U_oc/R"),
    m("N18", "twins", "src/evtherm/bms.py", "current_for_power_A(-np.where(",
      "current_for_power_A(np.where(", "charge limit applied as a discharge power"),
    m("N19", "twins", "src/evtherm/bms.py",
      "    return (cutoff_voltage_V > 0) & (v < cutoff_voltage_V) & (np.asarray(current_A) > 0)\n",
      "    return (cutoff_voltage_V > 0) & (v < cutoff_voltage_V)\n", "cut-off also while charging"),
    m("N20", "twins", "src/evtherm/bms.py", "    if battery.charge_power_limit_W <= 0:\n",
      "    if battery.charge_power_limit_W < 0:\n",
      "charge limit 0 blocks regen instead of meaning no limit"),
    # --- the voltage curve ------------------------------------------------------------------
    m("V01", "voltage", BATTERY,
      "        soc = np.clip(np.asarray(soc_pct, dtype=float), SOC_MIN_PCT, SOC_MAX_PCT)\n        return self.epsilon",
      "        soc = np.asarray(soc_pct, dtype=float)\n        return self.epsilon",
      "scaled-SOC curve not flat beyond 0 and 100 %"),
    m("V02", "voltage", BATTERY,
      "        return self.epsilon + (1.0 - 2.0 * self.epsilon) * soc / PCT_PER_UNIT\n",
      "        return self.epsilon + (1.0 - self.epsilon) * soc / PCT_PER_UNIT\n",
      "scaled SOC without the upper margin"),
    m("V03", "voltage", BATTERY, "np.log(s), np.log1p(-s)]", "np.log(s), np.log1p(s)]",
      "ln(1 + s) instead of ln(1 - s)"),
    m("V04", "voltage", BATTERY,
      "soc = np.clip(np.asarray(soc_pct, dtype=float), self.soc_pct[0], self.soc_pct[-1])",
      "soc = np.asarray(soc_pct, dtype=float)", "table curve extrapolates beyond its ends"),
    m("V05", "voltage", BATTERY, "        soc = np.linspace(SOC_MIN_PCT, SOC_MAX_PCT, int(n))\n",
      "        soc = np.linspace(SOC_MIN_PCT, SOC_MAX_PCT, int(n) + 1)[1:]\n",
      "kernel table on a shifted grid"),
    m("V06", "voltage", LAYOUT, "            _, voltage = curve.table(OCV_TABLE_POINTS)\n",
      "            _, voltage = curve.table(11)\n", "coarse 11-point table handed to the kernel"),
    # --- the identification's temperature kernel ---------------------------------------------
    m("I01", "identify", IDENT, "            i = current_A[jp]\n",
      "            i = current_A[max(jp - 1, 0)]\n", "one-sample lag of the current"),
    m("I02", "identify", IDENT, "ua * ambient_C[jp], heat_gain", "ua * ambient_C[j], heat_gain",
      "ambient taken from the right sample"),
    m("I03", "identify", IDENT, "heat_gain * heat_W[jp], r * factor,", "heat_W[jp], r * factor,",
      "heater gain ignored"),
    m("I04", "identify", IDENT, "            dt = time_s[j] - time_s[jp]\n",
      "            dt = 1.0\n", "unit step assumed"),
    m("I05", "identify", IDENT, "            temperature[j] = initial_C[k]\n",
      "            temperature[j] = initial_C[0]\n", "every drive starts at the first one's T0"),
    m("I06", "identify", IDENT, "    entropic_offset = ce * KELVIN_OFFSET\n",
      "    entropic_offset = ce * 273.15\n", "273.15 in the identification"),
    m("I07", "identify", IDENT, "            ph = phi(x)\n", "            ph = phi(-x)\n",
      "identification step with phi(+eta*dt)"),
    # --- the cabin and its climate control (issue 12) ----------------------------------------
    m("C01", "cabin", STEP,
      "max_of(want, 0.0) * c[K_INV_CAB_SHARE * stride + lane], c[K_HEATER_MAX * stride + lane]",
      "max_of(want, 0.0), c[K_HEATER_MAX * stride + lane]",
      "heater delivers the cabin's need, not need/(1 - f) (the pack's share not added)"),
    m("C02", "cabin", STEP,
      "    cooler = min_of(max_of(-want, 0.0), c[K_AC_MAX * stride + lane])\n",
      "    cooler = max_of(-want, 0.0)\n", "A/C not capped at its maximum"),
    m("C03", "cabin", STEP, "c[K_HEATER_COP_SLOPE * stride + lane], 0.0)",
      "c[K_HEATER_COP_SLOPE * stride + lane], 25.0)", "heater COP line referenced at 25 C, not 0 C"),
    m("C04", "cabin", STEP, "c[K_AC_COP_SLOPE * stride + lane],\n                     25.0)",
      "c[K_AC_COP_SLOPE * stride + lane],\n                     0.0)",
      "A/C COP line referenced at 0 C, not 25 C"),
    m("C05", "cabin", STEP,
      "    t = min_of(max_of(ambient_C, COP_AMBIENT_LOW_C), COP_AMBIENT_HIGH_C)\n",
      "    t = ambient_C\n", "COP lines not clamped to -40..60 C"),
    m("C06", "cabin", STEP,
      "    elec = (cooler if cooling else heater) / (cop_c if cooling else cop_h)\n",
      "    elec = (0.0 if cooling else heater) / (cop_c if cooling else cop_h)\n",
      "the A/C draws no electrical power"),
    m("C07", "cabin", STEP,
      "    elec = (cooler if cooling else heater) / (cop_c if cooling else cop_h)\n",
      "    elec = (cooler if cooling else heater) / (cop_c if cooling else 1.0)\n",
      "the heater at COP 1 whatever its COP"),
    m("C08", "cabin", STEP, "    to_pack = c[K_TO_PACK * stride + lane] * heater\n",
      "    to_pack = 0.0 * heater\n", "heater-to-pack fraction lost (no heat to the pack)"),
    m("C09", "cabin", STEP, "    into_cabin = c[K_CAB_SHARE * stride + lane] * heater - cooler\n",
      "    into_cabin = heater - cooler\n", "the pack's share of the heater also heats the cabin"),
    m("C10", "cabin", STEP,
      "    tau = (ua * ambient_C + gains + into_cabin) * c[K_INV_C_CAB * stride + lane]\n",
      "    tau = (ua * ambient_C + into_cabin) * c[K_INV_C_CAB * stride + lane]\n",
      "solar and internal gains left out of the cabin's dynamics"),
    m("C11", "cabin", STEP,
      "    return phi(-eta * dt) if exact else 1.0\n",
      "    return phi(eta * dt) if exact else 1.0\n",
      "cabin's exact step with phi(+eta*dt)"),
    m("C12", "cabin", STEP,
      "c[K_CAB_GAINS * stride + lane] = scalars[P_CAB_SOLAR] + scalars[P_CAB_INTERNAL]",
      "c[K_CAB_GAINS * stride + lane] = scalars[P_CAB_SOLAR]",
      "internal gain dropped (run constants)"),
    m("C13", "cabin", LOOP, "            extra = extra + hvac_elec\n            heat = heat + to_pack\n",
      "            extra = extra + hvac_elec\n            heat = heat\n",
      "the run kernel forgets the heater's heat to the pack"),
    m("C14", "cabin", LOOP, "            extra = extra + hvac_elec\n            heat = heat + to_pack\n",
      "            extra = extra\n            heat = heat + to_pack\n",
      "the run kernel does not draw the climate control's power"),
    m("C15", "cabin", ONLINE, "        extra = extra + hvac_elec\n        heat = to_pack\n",
      "        extra = extra + hvac_elec\n        heat = 0.0\n",
      "the online stepper forgets the heater's heat to the pack"),
    m("C16", "cabin", LOOP, "        cabin_C = ambient_C[0]\n", "        cabin_C = 20.0\n",
      "the cabin starts at 20 C, not soaked at the first ambient"),
    m("C17", "cabin", CABIN,
      "    t = np.clip(np.asarray(ambient_C, dtype=float), low, high)\n",
      "    t = np.asarray(ambient_C, dtype=float)\n", "twin: COP lines not clamped"),
    m("C18", "cabin", CABIN,
      "    return cop(ambient_C, hvac.heater_cop_at_0C, hvac.heater_cop_per_K, 0.0)\n",
      "    return cop(ambient_C, hvac.heater_cop_at_0C, hvac.heater_cop_per_K, 25.0)\n",
      "twin: heater COP referenced at 25 C"),
    m("C19", "cabin", CABIN, "    return 1.0 / (1.0 - f) if f < 1.0 else 0.0\n",
      "    return 1.0\n", "twin: the heater delivers the cabin's need only"),
    m("C20", "cabin", CABIN, '        "to_pack_W": f * heater,\n',
      '        "to_pack_W": (1.0 - f) * heater,\n', "twin: the cabin's share reported as the pack's"),
    m("C21", "cabin", CABIN, '        "tau_K_s": (ua * ambient + gains + to_cabin) / c_cab,\n',
      '        "tau_K_s": (ua * ambient + to_cabin) / c_cab,\n', "twin: gains left out of tau"),
    m("C22", "cabin", CABIN,
      "    electrical = heater / heater_cop(hvac, ambient) + cooler / ac_cop(hvac, ambient)\n",
      "    electrical = heater / heater_cop(hvac, ambient) + cooler\n",
      "twin: the A/C at COP 1"),
    # --- the heater's coolant loop (issue 12, hvac.heater_loop) -----------------------------
    m("L01", "loop", STEP,
      "    supply = min_of(cabin_C + demand * inv_k, c[K_SUPPLY_MAX * stride + lane])\n",
      "    supply = min_of(cabin_C + demand * inv_k, 1.0e9)\n",
      "loop: supply temperature not capped"),
    m("L02", "loop", STEP, "    return core, (tracking if want > 0.0 else 0.0)\n",
      "    return core, tracking\n", "loop: the heater tracks the supply with no heating demand"),
    m("L03", "loop", STEP,
      "    pack_share = c[K_TO_PACK * stride + lane] * heater\n    into_loop = ",
      "    pack_share = 0.0 * heater\n    into_loop = ", "loop: the heater's pack share lost"),
    m("L04", "loop", STEP, "    alpha = p2 - beta * l2\n", "    alpha = p2\n",
      "loop: Newton's form without its -beta l2 term (not the exact step)"),
    m("L05", "loop", STEP, "    beta = divided if distinct else 0.5\n", "    beta = 0.0\n",
      "loop: phi(A dt) as a scalar (the coupling of the nodes left out of the step)"),
    m("L06", "loop", LANES, "                new_cabin = loop_cabin if loop_on else new_cabin\n",
      "                new_cabin = new_cabin\n", "lanes: the loop's lanes step their cabin alone"),
    m("L07", "loop", VALIDATE,
      '                values["hvac.loop_initial_C"] = core0\n', "                pass\n",
      "validate: the loop soaked, not at the logged heater core"),
    m("L09", "loop", VALIDATE, "for x in (d.ambient_C, d.heater_core_C) if",
      "for x in (d.ambient_C,) if", "validate: a cabin at the sensor's floor soaked at the "
      "ambient, not at the heater core's coolant"),
    m("L10", "loop", VALIDATE,
      "    return min(floor_C, max(evidence)) if evidence else floor_C\n",
      "    return max(evidence) if evidence else floor_C\n",
      "validate: a cabin at the sensor's floor started above the floor"),
    m("L08", "loop", LOOP, "        loop_C = ambient_C[0]\n", "        loop_C = cabin_C\n",
      "the loop starts at the cabin, not soaked at the first ambient"),
    # --- the heater loop's automatic blower (issue 12, hvac.blower_conductance_W_K) ---------
    m("W01", "blower", STEP, "    core = k_eff * (loop_C - cabin_C)\n",
      "    core = c[K_CORE_UA * stride + lane] * (loop_C - cabin_C)\n",
      "blower: the core's heat at k alone (the supply still at k_eff)"),
    m("W02", "blower", STEP,
      "    inv_k = c[K_INV_CORE_UA * stride + lane] if extra == 0.0 else 1.0 / k_eff\n",
      "    inv_k = c[K_INV_CORE_UA * stride + lane]\n",
      "blower: the supply at k alone (the core's heat at k_eff)"),
    m("W03", "blower", STEP,
      "    c[K_BLOWER_PER_W * stride + lane] = blower / heater_max if heater_max > 0.0 else 0.0\n",
      "    c[K_BLOWER_PER_W * stride + lane] = blower / 1000.0 if heater_max > 0.0 else 0.0\n",
      "blower: full at a fixed 1 kW demand, not the heater's maximum"),
    m("W04", "blower", STEP, "    demand = max_of(want, 0.0)\n", "    demand = abs(want)\n",
      "blower: a cooling demand runs the heater core's blower too"),
    m("W05", "blower", CABIN,
      "    return hvac.heater_core_conductance_W_K + dk * np.minimum(q / q_max, 1.0)\n",
      "    return hvac.heater_core_conductance_W_K + dk * q / q_max\n",
      "twin: the blower not capped at full demand"),
    # --- the cabin's interior mass (issue 12, hvac.interior_*) -----------------------------
    m("T01", "interior", STEP,
      "        + to_interior\n    )\n    cooler = min_of(max_of(-want, 0.0), c[K_AC_MAX",
      "    )\n    cooler = min_of(max_of(-want, 0.0), c[K_AC_MAX",
      "interior: the demand ignores the air's loss to the interior"),
    m("T02", "interior", STEP, "        - to_interior\n        + into_air\n",
      "        + into_air\n", "interior: the air does not lose the heat the interior takes"),
    m("T03", "interior", STEP,
      "    rate_interior = to_interior * c[K_INV_C_INT * stride + lane]\n",
      "    rate_interior = to_interior * c[K_INV_C_CAB * stride + lane]\n",
      "interior: its rate over the air's capacity"),
    m("T04", "interior", STEP, "    into_air = core if loop_on else share\n",
      "    into_air = core if loop_on else heater\n",
      "interior, no loop: the pack's share of the heater also heats the air"),
    m("T05", "interior", STEP, "        inv = 1.0 / m\n", "        inv = 1.0 / (m + 1)\n",
      "nodes_phi: the Taylor series of exp, not of phi"),
    m("T06", "interior", STEP, "            1.0 + 0.5 * q00, 0.5 * q01, 0.5 * q02,\n",
      "            1.0 + q00, 0.5 * q01, 0.5 * q02,\n",
      "nodes_phi: one entry of (e^N + I)/2 wrong (large steps only)"),
    m("T07", "interior", STEP,
      "    c[K_N_AA * stride + lane] = -(ua_cab + (g_int if interior else 0.0) + k_nodes) / c_cab\n",
      "    c[K_N_AA * stride + lane] = -(ua_cab + k_nodes) / c_cab\n",
      "nodes' matrix: the air's loss to the interior left out of A"),
    m("T08", "interior", STEP, "    c[K_N_LA * stride + lane] = k_nodes / c_loop\n",
      "    c[K_N_LA * stride + lane] = k_nodes / c_cab\n",
      "nodes' matrix: the core's heat out of the loop over the air's capacity"),
    m("T09", "interior", LOOP, "        interior_C = cabin_C\n", "        interior_C = ambient_C[0]\n",
      "the interior soaked at the ambient, not at the cabin's start"),
    m("T10", "interior", LANES, "                    new_cabin = nodes_cabin if interior_on else new_cabin\n",
      "                    new_cabin = new_cabin\n",
      "lanes: the interior's lanes step their cabin without it"),
    m("T11", "interior", ONLINE,
      "        state[X_INTERIOR] = interior0 if interior0 == interior0 else state[X_CABIN]\n",
      "        state[X_INTERIOR] = interior0 if interior0 == interior0 else ambient_C\n",
      "online: the interior soaked at the ambient, not at the cabin's start"),
    m("T12", "interior", LOOP, "            if dt != nodes_dt:\n", "            if nodes_dt != nodes_dt:\n",
      "loop.run: the nodes' Phi of the first step kept on an uneven grid"),
    m("T13", "interior", CABIN,
      "    want, cooler = _demand_and_cooler(hvac, cabin, ambient, to_interior)\n",
      "    want, cooler = _demand_and_cooler(hvac, cabin, ambient)\n",
      "twin: the demand ignores the air's loss to the interior"),
    m("T14", "interior", CABIN, "    phi = phi_sym / root[:, None] * root[None, :]\n",
      "    phi = phi_sym * root[:, None] / root[None, :]\n",
      "twin: the symmetrised Phi transformed back the wrong way"),
    m("T15", "interior", "src/evtherm/params.py",
      "        return self.interior_heat_capacity_J_K > 0.0 and self.interior_conductance_W_K > 0.0\n",
      "        return self.interior_heat_capacity_J_K > 0.0 or self.interior_conductance_W_K > 0.0\n",
      "params: the interior on with one of its constants zero"),
    # --- the interval rows (vehicle.step_motion; the online stepper's interval row) ----------
    # the interval rows are written twice, NumPy (vehicle.step_motion, the batch's drives) and
    # compiled (engine.arrays.motion_rows, simulate's): each mutant changes both alike, so that
    # only the independent references can kill it
    m("S01", "motion", VEHICLE,
      "        np.add(v[:-1], v[1:], out=speed[:-1])\n"
      "        np.multiply(speed[:-1], 0.5, out=speed[:-1])\n",
      "        speed[:-1] = v[:-1]\n", "interval row at the left sample's speed, not the mean",
      (STEP, "                0.5 * (speed_mps[j] + speed_mps[j + 1]),\n",
       "                speed_mps[j],\n")),
    m("S02", "motion", VEHICLE,
      "        np.add(v[:-1], v[1:], out=speed[:-1])\n"
      "        np.multiply(speed[:-1], 0.5, out=speed[:-1])\n",
      "        speed[:-1] = v[1:]\n", "interval row at the right sample's speed",
      (STEP, "                0.5 * (speed_mps[j] + speed_mps[j + 1]),\n",
       "                speed_mps[j + 1],\n")),
    m("S03", "motion", VEHICLE,
      "        np.subtract(v[1:], v[:-1], out=accel[:-1])\n"
      "        np.divide(accel[:-1], t[1:] - t[:-1], out=accel[:-1])\n"
      "        accel[-1] = 0.0\n",
      "        accel[1:] = np.diff(v) / np.diff(t)\n        accel[0] = 0.0\n",
      "interval row with the previous interval's acceleration",
      (STEP,
       "                (speed_mps[j + 1] - speed_mps[j]) / (time_s[j + 1] - time_s[j]),\n"
       "            )\n        return speed_mps[j], 0.0\n",
       "                (speed_mps[j] - speed_mps[j - 1]) / (time_s[j] - time_s[j - 1])\n"
       "                if j > 0 else 0.0,\n"
       "            )\n"
       "        return speed_mps[j], (speed_mps[j] - speed_mps[j - 1]) / (time_s[j] - time_s[j - 1])\n")),
    m("S04", "motion", VEHICLE, "        speed[-1] = v[-1]\n", "        speed[-1] = 0.0\n",
      "the last row (held over nothing) at speed 0, not V_n",
      (STEP, "            )\n        return speed_mps[j], 0.0\n", "            )\n        return 0.0, 0.0\n")),
    m("S05", "motion", VEHICLE, "    if not interval:\n        return v, acceleration_backward(t, v)\n",
      "    if True:\n        return v, acceleration_backward(t, v)\n",
      "vehicle.interval_speed ignored (always the paper's rows)"),
    m("S06", "motion", ONLINE,
      "            state, config, ocv_table_V, 0.5 * (previous + speed), (speed - previous) / dt,\n",
      "            state, config, ocv_table_V, speed, (speed - previous) / dt,\n",
      "online interval row at the new sample's speed"),
    m("S07", "motion", ONLINE,
      "        _advance_state(state, config, dt, exact, 0.5 * (previous + speed))\n",
      "        _advance_state(state, config, dt, exact, speed)\n",
      "online interval distance at the new sample's speed"),
    # --- the temperature channel's own limits (session 11, evtherm.validate) --------------
    m("G01", "sensor", VALIDATE, "                r_max * factor_t * (i2[jb] - i2[ja])\n",
      "                r_max * (i2[jb] - i2[ja])\n",
      "sensor: the heat bound without the Arrhenius factor at the colder end"),
    m("G02", "sensor", VALIDATE,
      "                + (gain_W + th.conductance_W_K * warm_air) * span\n",
      "                + gain_W * span\n", "sensor: the heat bound without the warmer air's heat"),
    m("G03", "sensor", VALIDATE, "    for step in RESOLUTIONS_C:\n",
      "    for step in RESOLUTIONS_C[::-1]:\n",
      "sensor: the finest grid taken first (every channel reads in 0.1 C)"),
    m("G04", "sensor", VALIDATE, "            if ratio > FAST_RISE_FACTOR:\n",
      "            if ratio > 0.5:\n", "sensor: a rise flagged at half the bound"),
    # --- the loop's versions and the batch's constant rows (session 4) ----------------------
    m("K01", "versions", LOOP,
      "        & (np.asarray(vehicle[V_ROAD_LOAD]) <= 0.0)\n",
      "",
      "the road-load form forgotten in the parts a run uses (a road-load car takes the lean "
      "version)"),
    m("K02", "versions", LAYOUT,
      '"responsive": ((O_R_FACTOR, 1.0),', '"responsive": ((O_R_FACTOR, 0.0),',
      "a batch's constant resistance factor history wrong without the responses"),
    m("K03", "versions", LAYOUT,
      '"general": ((O_BTMS_HEAT, 0.0), (O_BTMS_ELEC, 0.0), (O_MODE, float(MODE_OFF))),',
      '"general": ((O_BTMS_HEAT, 0.0), (O_BTMS_ELEC, 0.0)),',
      "the BTMS mode history left unwritten without the BTMS"),
    m("K04", "versions", "src/evtherm/batch.py",
      "            if lacking.all() and complete:\n",
      "            if lacking.all():\n",
      "constant histories broadcast although a run stopped early (no NaN after its end)"),
    m("F01", "outputs", "src/evtherm/simulation.py",
      "self.out[k] = self.air_density if value is None else value",
      "self.out[k] = 1.2 if value is None else value",
      "simulate: a run without the responses gets the standard air density, not its own"),
    m("F02", "outputs", "src/evtherm/simulation.py",
      "            rows += [L.O_R_FACTOR, L.O_AIR_DENSITY, L.O_LIMIT]\n",
      "            rows += [L.O_LIMIT]\n",
      "simulate: the resistance factor and air density rows left out of the check"),
    m("F03", "outputs", ARRAYS, "            total += abs(row[j])\n",
      "            total = max(total, abs(row[j]))\n",
      "the magnitude bound as a max, which drops a NaN"),
    m("F04", "outputs", "src/evtherm/simulation.py",
      "        regen_any = sv[L.S_REGEN_LIMITED_S] > 0.0 or last == L.LIMIT_REGEN\n",
      "        regen_any = sv[L.S_REGEN_LIMITED_S] > 0.0\n",
      "a regen limit on the last row only goes unsaid"),
    m("F05", "outputs", "src/evtherm/simulation.py", "        scalars = scalars.copy()\n",
      "        pass\n",
      "the charge options written into the parameter set's kept vector"),
    m("F06", "outputs", ARRAYS, "                if count < limit:\n                    starts[count] = j\n",
      "                if count < limit:\n                    starts[count] = j + 1\n",
      "a span of flagged rows starts a row late"),
    m("Q01", "simpath", LOOP,
      "            speed, accel = motion_row(time_s, speed_mps, j, n, motion == MOTION_INTERVAL)\n",
      "            speed, accel = motion_row(time_s, speed_mps, j, n, motion == MOTION_PAPER)\n",
      "the loop's own motion rows in the other convention"),
    m("Q02", "simpath", LOOP,
      "        time_s, speed_mps, zero, zero, one, zero, 0, zero, 0, zero, 0, aux_current_A, 0,\n",
      "        time_s, speed_mps, zero, zero, zero, zero, 0, zero, 0, zero, 0, aux_current_A, 0,\n",
      "run_plain: the flat road's cosine 0 instead of 1"),
    m("Q03", "simpath", LOOP,
      "        if stride != 0 and stride != 1:\n",
      "        if stride < 0:\n",
      "a channel stride of 2 read through the mask"),
    m("Q04", "simpath", ARRAYS, "    return total == 0.0\n", "    return total < 1e-300\n",
      "all_zero: a subnormal grade taken for a flat road"),
    m("Q05", "simpath", SIM,
      "    rows = (time_s, speed_row, accel, *inputs[3:])\n",
      "    rows = inputs\n",
      "the guard cut's rerun on the cut sample speeds (the interval's last kept row wrong)",
      (SIM, "_WRITE_ROWS, summary_vector, constants, MOTION_ROWS,",
       "_WRITE_ROWS, summary_vector, constants, plan.motion,")),
    m("Q06", "simpath", SIM,
      '        if parts["responsive"] or summary_vector[L.S_SOC_MAX] > 100.0:\n',
      '        if parts["responsive"]:\n',
      "the SOC > 100 % warning skipped without the responses"),
    m("Q07", "simpath", SIM, "_SCRATCH = threading.local()\n",
      "_SCRATCH = type('Shared', (), {})()\n",
      "one scratch vector pair for every thread"),
    m("Q08", "simpath", LOOP,
      "            if general:\n                btms_energy_J += prev_btms_elec * step_s\n",
      "            if cabin:\n                btms_energy_J += prev_btms_elec * step_s\n",
      "the BTMS energy summed only with the cabin on"),
    m("Q09", "simpath", LOOP,
      "    return rows, status, infeasible_row, floor_row, magnitude(out, written, rows)\n",
      "    return rows, status, infeasible_row, floor_row, 0.0\n",
      "run_plain's check of the rows it wrote always passing"),
    m("Q10", "simpath", "src/evtherm/cycles.py",
      "    return x if x.flags.writeable else x.copy()\n",
      "    return x\n",
      "a Cycle keeps read-only time and speed arrays (the loop compiled again for them)"),
    m("Q11", "simpath", SIM,
      "        out = np.empty(n)\n        out[:] = x\n        return out\n",
      "        return np.ascontiguousarray(np.broadcast_to(np.asarray(x, dtype=float), (n,)))\n",
      "the grade and wind channels as read-only broadcast views (the loop compiled again)"),
    m("K05", "versions", LOOP,
      "            if every or responsive:\n",
      "            if every:\n",
      "the per-run kernel leaves the responses' rows unwritten in a run that has them"),
    # session 6: the lanes' shortcuts (the limits' loop per block, the bounds, the ambient's
    # terms once per run)
    m("B01", "shortcuts", STEP, "    warm = temperature_C >= c[K_LIMIT_WARM * stride + lane]\n",
      "    warm = True\n", "the limits' lower bounds taken warm in the cold"),
    m("B02", "shortcuts", STEP, "    below_taper = soc_pct < c[K_CHARGE_TAPER * stride + lane]\n",
      "    below_taper = soc_pct <= c[K_CHARGE_TAPER * stride + lane]\n",
      "the full charge bound at the taper SOC itself (a step taper at 100 %: full at full)"),
    m("B03", "shortcuts", every(STEP),
      "charge_ladder = ladder_level(charge_ladder, soc_pct <= c[at], warm, c, at, stride)",
      "charge_ladder = ladder_level(charge_ladder, soc_pct >= c[at], warm, c, at, stride)",
      "the charge ladder's levels on the wrong side of their thresholds"),
    m("B04", "shortcuts", STEP, "LIMIT_BOUND_MARGIN = 1e-9\n", "LIMIT_BOUND_MARGIN = -1e-3\n",
      "the limits' bounds above the limits"),
    m("B05", "shortcuts", STEP,
      "        c[at] = floor_pct + span_d * f if ladder_d else math.inf\n",
      "        c[at] = floor_pct + span_d * (1.0 - f) if ladder_d else math.inf\n",
      "the discharge ladder's thresholds in the wrong order"),
    m("B06", "shortcuts", LANES, "        if n_limits > 0 and not use_measured:\n",
      "        if False:\n", "the lanes never take the BMS limits"),
    m("B07", "shortcuts", LANES,
      "            n_limits += 0 if within | (active ^ True) else 1\n",
      "            n_limits = 0 if within | (active ^ True) else 1\n",
      "the block's limits decided by its last lane"),
    m("B08", "shortcuts", LANES, "        if j == 0 or not (\n", "        if j == 0 or False and not (\n",
      "the ambient's terms never computed again for a changing ambient or elevation"),
    m("K06", "versions", LOOP,
      "    resistive = c[K_R_BATT] != 0.0\n",
      "    resistive = c[K_R_BATT] == 0.0\n",
      "the one-run loop skips the current's root for a pack with a resistance"),
    m("H01", "histories", LANES,
      "                    if not lean:\n                        hist[O_BTMS_HEAT, k, jj]",
      "                    if False:\n                        hist[O_BTMS_HEAT, k, jj]",
      "lanes' histories: no block stores its BTMS and response rows"),
    m("H02", "histories", LANES,
      "                    if cabin:\n                        hist[O_CABIN, k, jj]",
      "                    if False:\n                        hist[O_CABIN, k, jj]",
      "lanes' histories: no block stores its cabin rows"),
    m("H03", "histories", LANES,
      "        return lean & general, np.ones_like(lean), np.ones_like(lean), cabin, np.zeros_like(lean)\n",
      "        return general, np.ones_like(lean), np.ones_like(lean), cabin, np.zeros_like(lean)\n",
      "lanes' histories: every block without the cabin takes the lean step"),
    m("H05", "histories", LANES,
      "        # before the runs redone by the one-run loop below write their own rows\n"
      "        flush_rows(",
      "        # before the runs redone by the one-run loop below write their own rows\n"
      "        0 and flush_rows(",
      "lanes' histories: the buffer's last, part-filled chunk never copied out"),
    m("H06", "histories", LANES,
      "                j0 = j + 1\n",
      "                j0 = j\n",
      "lanes' histories: the chunks after the first copied one step off"),
    m("H07", "histories", LANES,
      "            if group == 0 or (group == 1 and not lean) or (group == 2 and cabin != 0):\n",
      "            if group == 0 or (group == 1 and not lean):\n",
      "lanes' histories: the buffered cabin rows never copied out"),
    m("H08", "histories", BATCH,
      "                block[kernel_drive == d, : row.size] = row\n",
      "                block[:, : row.size] = row\n",
      "batch histories: every run takes the distance row of the last drive"),
    m("H09", "histories", BATCH,
      "        if complete and len(per_drive) == 1:\n",
      "        if len(per_drive) == 1:\n",
      "batch histories: one drive's distance row shared by runs that stopped early"),
    m("H04", "histories", "src/evtherm/cycles.py",
      "    return grade if np.count_nonzero(grade) else None\n",
      "    return grade if np.count_nonzero(grade - grade[0]) else None\n",
      "a file's constant grade column read as no grade"),
    m("P01", "packing", BATCH,
      "        bounds[:, 0], bounds[:, 1] = 0, first.size\n",
      "        bounds[:, 0], bounds[:, 1] = 0, first.size - 1\n",
      "pack_params: one shared table read one point short"),
    m("P02", "packing", BATCH,
      "            bounds[i] = start, start + table.size\n",
      "            bounds[i] = 0, table.size\n",
      "pack_params: every set of a batch with several tables reads the first"),
    m("P03", "packing", BATCH,
      "        matrix[:, s + v + _ROW_INITIAL].copy(),\n",
      "        matrix[:, s + v + _ROW_AMBIENT].copy(),\n",
      "pack_params: the sets' initial temperature taken from their ambient column"),
    m("P04", "packing", GUARDS,
      "            out_of_range |= (soc < -1e-9) | (soc > 100.0 + 1e-9)\n",
      "            out_of_range |= soc < -1e-9\n",
      "finish_batch: an SOC above 100 not marked soc_out_of_range"),
    m("P05", "packing", GUARDS,
      "                bad |= ~np.isfinite(columns[col])\n",
      "                pass\n",
      "finish_batch: a non-finite summary value not a numerical_failure"),
    m("P06", "packing", BATCH,
      "    level = sorted(drive_labels)\n",
      "    level = list(drive_labels)\n",
      "summary index: the drive level in the drives' order, not sorted as from_product"),
    m("P07", "packing", BATCH,
      "    if len(unique) == 1:\n",
      "    if len(unique) >= 1:\n",
      "summary: every run labelled with the first set's (or drive's) name"),
    m("P08", "packing", BATCH,
      "        plist[k] = loaded[key]\n",
      "        plist[k] = load_params(p)\n",
      "pack_params: a preset name given for many sets loaded once per set"),
    m("P09", "packing", BATCH,
      "    if param_labels is not None or not (kinds <= {str} or kinds <= {int}):\n",
      "    if param_labels is not None:\n",
      "summary index: a drive without a name sorted with the named ones (TypeError)"),
    # the lanes' blocks without a BTMS (session 10): the general step without its thermostat
    m("S20", "shortcuts", LANES,
      "    no_btms_block = np.all(no_btms, axis=1) & ((lean & general) ^ True)\n",
      "    no_btms_block = np.any(no_btms, axis=1) & ((lean & general) ^ True)\n",
      "lanes: a block with one lane without a BTMS leaves out every lane's thermostat"),
    m("S21", "shortcuts", LANES,
      "            w[L_AMB_LOAD_C + k], no_btms,\n",
      "            w[L_AMB_LOAD_C + k], not lean,\n",
      "lanes: every block that is not lean leaves out the thermostat"),
]  # fmt: skip


def check_applicable(mutant: Mutant) -> str | None:
    """None when every edit applies once, else the reason it does not."""
    for file, original, _ in mutant.edits:
        all_copies = file.startswith("*")
        file = file.lstrip("*")
        path = ROOT / file
        if not path.exists():
            return f"{file} does not exist"
        count = path.read_text().count(original)
        if count != 1 and not (all_copies and count > 1):
            return f"snippet found {count} times in {file}: {original.strip()[:60]!r}"
    return None


#: Files whose code numba compiles (with the step's functions inlined from engine/step.py).
COMPILED = ("src/evtherm/engine/", "src/evtherm/identify/thermal.py")
_SLOTS: queue.Queue = queue.Queue()


def _copy_tree(dest: Path) -> None:
    """``src/``, ``tests/``, ``pyproject.toml`` into ``dest`` (modification times kept)."""
    shutil.rmtree(dest, ignore_errors=True)
    ignore = shutil.ignore_patterns("__pycache__", "*.pyc", ".pytest_cache")
    shutil.copytree(ROOT / "src", dest / "src", ignore=ignore)
    shutil.copytree(ROOT / "tests", dest / "tests", ignore=ignore)
    shutil.copy2(ROOT / "pyproject.toml", dest / "pyproject.toml")


def run_mutant(
    mutant: Mutant, verbose: bool, timeout_s: float, tests: list[str] | None = None
) -> tuple[str, float, str]:
    """``(outcome, seconds, detail)``: outcome killed / survived / error / timeout / n/a.
    ``tests``: these test ids instead of the group's (which test kills it)."""
    reason = check_applicable(mutant)
    if reason:
        return "n/a", 0.0, reason
    start = time.perf_counter()
    slot = _SLOTS.get()  # a fixed folder per worker, so that a warm numba cache can be reused
    try:
        tree = slot / "tree"
        _copy_tree(tree)
        compiled = any(f.lstrip("*").startswith(COMPILED) for f, _, _ in mutant.edits)
        for file, original, replacement in mutant.edits:
            path = tree / file.lstrip("*")
            count = -1 if file.startswith("*") else 1
            path.write_text(path.read_text().replace(original, replacement, count))
        env = dict(os.environ)
        env["PYTHONPATH"] = str(tree / "src")
        env.setdefault("EVTHERM_SHARED_DATA", str(ROOT.parent / "shared" / "data"))
        # numba's cache does not see a change in a function inlined from another module: a
        # mutant of compiled code gets a fresh cache; the others share the worker's warm cache
        # (same paths, same file times: the compiled code is the unmutated code)
        cache = slot / "numba-fresh" if compiled else slot / "numba-warm"
        if compiled:
            shutil.rmtree(cache, ignore_errors=True)
        env["NUMBA_CACHE_DIR"] = str(cache)
        cmd = [sys.executable, "-m", "pytest", "-x", "-q", "-p", "no:cacheprovider",
               "-o", "addopts=", *(tests or GROUP_TESTS[mutant.group])]  # fmt: skip
        try:
            proc = subprocess.run(
                cmd, cwd=tree, env=env, capture_output=True, text=True, timeout=timeout_s
            )
        except subprocess.TimeoutExpired:
            return "timeout", time.perf_counter() - start, ""
    finally:
        _SLOTS.put(slot)
    seconds = time.perf_counter() - start
    lines = [ln for ln in proc.stdout.splitlines() if ln.startswith("FAILED")]
    detail = lines[0].removeprefix("FAILED ").split(" - ")[0] if lines else ""
    if verbose:
        print(proc.stdout[-3000:], proc.stderr[-2000:])
    if proc.returncode == 0:
        return "survived", seconds, ""
    if proc.returncode == 1:
        return "killed", seconds, detail
    return "error", seconds, (proc.stdout + proc.stderr).strip().splitlines()[-1][:100]


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--group", choices=sorted(GROUP_TESTS), action="append")
    parser.add_argument("--only", help="comma-separated mutant ids")
    parser.add_argument("--tests", help="comma-separated test ids to run instead of the group's")
    parser.add_argument("--list", action="store_true", help="list mutants and applicability")
    parser.add_argument("--jobs", type=int, default=1)
    parser.add_argument("--timeout", type=float, default=900.0, help="per mutant [s]")
    parser.add_argument("-v", "--verbose", action="store_true")
    args = parser.parse_args(argv)
    chosen = [
        mu for mu in MUTANTS
        if (not args.group or mu.group in args.group)
        and (not args.only or mu.id in args.only.split(","))
    ]  # fmt: skip
    if args.list:
        for mu in chosen:
            reason = check_applicable(mu)
            print(f"{mu.id}  {mu.group:8s} {'ok ' if reason is None else 'N/A'} {mu.description}"
                  + (f"  [{reason}]" if reason else ""))  # fmt: skip
        return 0
    results = {}
    workdir = Path(tempfile.mkdtemp(prefix="evtherm-mutation-"))
    for k in range(max(1, args.jobs)):
        _SLOTS.put(workdir / f"worker-{k}")
    with ThreadPoolExecutor(max_workers=max(1, args.jobs)) as pool:
        tests = args.tests.split(",") if args.tests else None
        futures = {
            mu.id: pool.submit(run_mutant, mu, args.verbose, args.timeout, tests) for mu in chosen
        }
        for mu in chosen:
            outcome, seconds, detail = futures[mu.id].result()
            results[mu.id] = outcome
            print(f"{mu.id}  {mu.group:8s} {outcome:8s} {seconds:6.1f} s  {mu.description}"
                  + (f"  <- {detail}" if detail else ""), flush=True)  # fmt: skip
    shutil.rmtree(workdir, ignore_errors=True)
    print()
    total_killed = total_applicable = 0
    for group in GROUP_TESTS:
        ids = [mu.id for mu in chosen if mu.group == group]
        if not ids:
            continue
        applicable = [i for i in ids if results[i] != "n/a"]
        # a timeout is not a kill (R28 timed out under load and survived when re-run alone):
        # it counts against the score and is listed, to be re-run alone with a longer timeout
        killed = [i for i in applicable if results[i] in ("killed", "error")]
        timeouts = [i for i in applicable if results[i] == "timeout"]
        total_killed += len(killed)
        total_applicable += len(applicable)
        score = 100.0 * len(killed) / len(applicable) if applicable else float("nan")
        survived = [i for i in applicable if results[i] == "survived"]
        print(f"{group:8s} {len(killed)}/{len(applicable)} killed = {score:.0f} %"
              + (f"; survived: {', '.join(survived)}" if survived else "")
              + (f"; timed out (re-run alone): {', '.join(timeouts)}" if timeouts else "")
              + (f"; not applicable: {len(ids) - len(applicable)}" if len(ids) > len(applicable)
                 else ""))  # fmt: skip
    if total_applicable:
        print(f"all      {total_killed}/{total_applicable} killed = "
              f"{100.0 * total_killed / total_applicable:.0f} %")  # fmt: skip
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

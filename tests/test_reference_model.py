"""The public API against a plain-Python model that shares no code with the package.

The reference, :mod:`reference_model`, imports neither evtherm nor NumPy; it restates the model
notes one sample at a time and evaluates the exact step in 50-digit decimal arithmetic. Every
output column of ``simulate`` is compared with it, over the whole range of each input:

- ``|eta*dt|`` from 1e-9 up to 50 and negative ``eta`` (hourly steps, 1000 s steps, tiny steps);
- SOC from above 100 % to below 0 %, beyond the voltage table on both sides;
- both signs of every flow: current (traction and regen, charging), force, grade, wind (the
  relative air speed reverses), entropic heat, heat to ambient, BTMS heating and cooling;
- the constant-voltage clip of a charge and the maximum-power clip of an infeasible demand;
- the physical and the road-load vehicle forms.

These tests hold through any refactoring of the engine: they use only ``simulate``,
``load_params`` and the documented ``timeseries`` columns.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

import reference_model as ref
from evtherm import load_params, simulate
from evtherm.cycles import Cycle
from modelsets import PAPER_TERMS

LEAF = "nissan-leaf-2013"
#: A complete parameter set written out here (the reference reads it, the package gets the
#: same values through ``with_values``).
BASE = {
    "vehicle.mass_kg": 1500.0,
    "vehicle.rotating_mass_factor": 1.08,
    "vehicle.rolling_resistance": 0.011,
    "vehicle.drag_coefficient": 0.29,
    "vehicle.frontal_area_m2": 2.3,
    "vehicle.air_density_kg_m3": 1.2,
    "vehicle.gravity_m_s2": 9.81,
    "vehicle.road_load_A_N": None,
    "vehicle.road_load_B_N_per_mps": None,
    "vehicle.road_load_C_N_per_mps2": None,
    "powertrain.aux_current_A": 6.0,
    "powertrain.efficiency_drive": 0.88,
    "powertrain.efficiency_regen": 1.12,
    "battery.capacity_Ah": 56.0,
    "battery.voltage_V": 355.0,
    "battery.resistance_ohm": 0.0,
    "battery.soc_floor_pct": 0.0,
    "battery.voltage_curve": None,
    "thermal.heat_capacity_J_K": 200000.0,
    "thermal.conductance_W_K": 25.0,
    "thermal.resistance_ohm": 0.09,
    "thermal.entropic_V_K": -0.012,
    "thermal.heat_offset_W": 40.0,
    "thermal.ambient_C": 22.0,
    "btms.heating_setpoint_C": None,
    "btms.cooling_setpoint_C": None,
    "btms.hysteresis_K": 2.0,
    "btms.heating_power_W": 0.0,
    "btms.cooling_power_W": 0.0,
    "btms.cop_heating": 1.0,
    "btms.cop_cooling": 2.5,
    "btms.cooling_conductance_W_K": 0.0,
    "btms.coolant_C": 20.0,
}
#: A monotone scaled-SOC curve (docs/voltage-curve.md), 315 V at 0 % to 389 V at 100 %.
CURVE_K = [330.0, -6.0, 0.4, 0.0, 0.0, 70.0, 4.0, -5.0]
CURVE_EPS = 0.175
CURVE = ("scaled-soc", CURVE_K, CURVE_EPS)
CURVE_DICT = {"type": "scaled-soc", "epsilon": CURVE_EPS, "coefficients": CURVE_K}


def package_params(values):
    flat = {**PAPER_TERMS, **dict(values)}  # the reference is the paper's model
    return load_params(LEAF).with_values(flat)


def run_both(values, cycle_kwargs, *, curve, t0_C, soc0_pct, integrator="exact", **options):
    """``(timeseries, reference columns, status)`` of the same run in both models."""
    values = dict(values)
    if curve is not None:
        values["battery.voltage_curve"] = CURVE_DICT
    params = package_params(values)
    cycle = Cycle(
        **{k: v if isinstance(v, str) else np.asarray(v, float) for k, v in cycle_kwargs.items()}
    )
    drive_from = "current" if cycle.current_A is not None else "speed"
    result = simulate(
        cycle, params, t0_C=t0_C, soc0_pct=soc0_pct, integrator=integrator,
        drive_from=drive_from, **options,
    )  # fmt: skip
    ref_opts = dict(options)
    if "charge_voltage_max_V" in ref_opts:
        ref_opts["charge_voltage_max_V"] = float(ref_opts["charge_voltage_max_V"])
    columns, status = ref.run(
        values,
        [float(x) for x in cycle.time_s],
        [float(x) for x in cycle.speed_mps],
        curve=curve if curve is not None else values["battery.voltage_V"],
        t0_C=t0_C,
        soc0_pct=soc0_pct,
        integrator=integrator,
        grade=cycle.grade,
        wind_mps=cycle.wind_mps,
        ambient_C=cycle.ambient_C,
        aux_power_W=cycle.aux_power_W,
        current_A=cycle.current_A,
        btms_enable=cycle.btms_enable,
        **ref_opts,
    )
    return result, columns, status


def assert_columns_agree(result, columns, rtol=1e-9):
    ts = result.timeseries
    assert len(ts) == len(columns["time_s"]), "row count"
    for name in ref.COLUMNS:
        expected = np.asarray(columns[name], dtype=float)
        got = ts[name].to_numpy(dtype=float)
        scale = max(float(np.max(np.abs(expected))), 1e-300)
        np.testing.assert_allclose(got, expected, rtol=rtol, atol=rtol * scale, err_msg=name)


# --- drives ------------------------------------------------------------------------------------
def city(n_repeat=3, seed=1):
    """Stop-and-go with regen on an uneven grid; grade of both signs; wind that outruns the car."""
    rng = np.random.default_rng(seed)
    knots_t, knots_v, t = [0.0], [0.0], 0.0
    for _ in range(12 * n_repeat):
        t += rng.uniform(8, 60)
        knots_t.append(t)
        knots_v.append(rng.choice([0.0, rng.uniform(3, 35)]))
    time = np.cumsum(rng.uniform(0.4, 2.5, size=int(t / 1.4)))
    time = time[time < t]
    speed = np.interp(time, knots_t, knots_v)
    n = time.size
    return {
        "time_s": time,
        "speed_mps": speed,
        "grade": 0.09 * np.sin(time / 97.0),
        "wind_mps": 12.0 * np.sin(time / 53.0),  # tail wind faster than the car at times
        "ambient_C": 10.0 + 20.0 * np.sin(time / 400.0),
        "aux_power_W": 800.0 + 600.0 * np.sin(time / 31.0),
        "name": "city",
    } | ({} if n else {})


@pytest.mark.parametrize("integrator", ["exact", "euler"])
def test_city_constant_voltage_every_column(integrator):
    result, columns, status = run_both(
        BASE, city(), curve=None, t0_C=24.0, soc0_pct=90.0, integrator=integrator
    )
    assert result.status == status == "complete"
    ts = result.timeseries
    # the drive really exercises both signs of each flow
    assert (ts["force_N"] < 0).any() and (ts["force_N"] > 0).any()
    assert (ts["current_A"] < 0).any() and (ts["current_A"] > 0).any()
    assert (ts["heat_to_ambient_W"] < 0).any() and (ts["heat_to_ambient_W"] > 0).any()
    assert (ts["heat_entropic_W"] < 0).any() and (ts["heat_entropic_W"] > 0).any()
    assert_columns_agree(result, columns)


def test_road_load_vehicle_every_column():
    values = BASE | {
        "vehicle.road_load_A_N": 130.0,
        "vehicle.road_load_B_N_per_mps": 1.9,
        "vehicle.road_load_C_N_per_mps2": 0.42,
    }
    result, columns, _ = run_both(values, city(seed=4), curve=None, t0_C=15.0, soc0_pct=80.0)
    assert_columns_agree(result, columns)


def test_coupled_voltage_curve_runs_past_empty():
    """Scaled-SOC curve with a pack resistance, from 4 % to below 0 %: the table's lower end."""
    values = BASE | {"battery.resistance_ohm": 0.11, "battery.capacity_Ah": 8.0}
    t = np.arange(0.0, 1500.0, 1.0)
    drive = {"time_s": t, "speed_mps": np.minimum(t / 10.0, 31.0), "name": "empty"}
    result, columns, _ = run_both(
        values, drive, curve=CURVE, t0_C=20.0, soc0_pct=4.0, stop_at_floor=False
    )
    soc = result.timeseries["soc_pct"].to_numpy()
    assert soc[-1] < -5.0 and (soc < 0).sum() > 100
    # below 0 % the voltage is the 0 % end of the curve, from the formula itself
    below = soc < 0
    np.testing.assert_allclose(
        result.timeseries["ocv_V"].to_numpy()[below],
        ref.scaled_soc_voltage(CURVE_K, CURVE_EPS, 0.0),
        rtol=1e-12,
    )
    assert_columns_agree(result, columns)


def test_charge_past_full_with_constant_voltage_clip():
    """A measured charging current from 92 % to beyond 100 %; CV cap held in the reference."""
    values = BASE | {"battery.resistance_ohm": 0.09, "battery.capacity_Ah": 6.0}
    t = np.arange(0.0, 1200.0, 2.0)
    current = -30.0 - 10.0 * np.sin(t / 50.0)
    drive = {"time_s": t, "speed_mps": np.zeros_like(t), "current_A": current, "name": "plug"}
    result, columns, _ = run_both(
        values, drive, curve=CURVE, t0_C=30.0, soc0_pct=92.0, charge_voltage_max_V=392.0
    )
    ts = result.timeseries
    assert ts["soc_pct"].max() > 100.0
    assert (ts["voltage_V"] - 392.0).abs().min() < 1e-9  # the clip was reached
    top = ts["soc_pct"] >= 100.0
    np.testing.assert_allclose(
        ts["ocv_V"][top], ref.scaled_soc_voltage(CURVE_K, CURVE_EPS, 100.0), rtol=1e-12
    )
    assert_columns_agree(result, columns)


def test_downhill_regen_charges_past_full():
    values = BASE | {"battery.resistance_ohm": 0.05, "battery.capacity_Ah": 2.0}
    t = np.arange(0.0, 900.0, 1.0)
    drive = {"time_s": t, "speed_mps": np.full_like(t, 20.0), "grade": np.full_like(t, -0.08)}
    result, columns, _ = run_both(values, drive, curve=CURVE, t0_C=22.0, soc0_pct=97.0)
    assert result.timeseries["soc_pct"].iloc[-1] > 101.0
    assert_columns_agree(result, columns)


def test_infeasible_demand_clipped_to_maximum_power():
    values = BASE | {"battery.resistance_ohm": 2.5}
    t = np.arange(0.0, 120.0, 1.0)
    drive = {"time_s": t, "speed_mps": np.minimum(t * 1.5, 40.0)}
    result, columns, _ = run_both(
        values, drive, curve=None, t0_C=22.0, soc0_pct=90.0, on_infeasible="clip"
    )
    assert any("maximum-power" in w for w in result.warnings)
    assert_columns_agree(result, columns)


@pytest.mark.parametrize("integrator", ["exact", "euler"])
def test_btms_heating_and_cooling_with_schedule(integrator):
    values = BASE | {
        "btms.heating_setpoint_C": 8.0,
        "btms.heating_power_W": 5000.0,
        "btms.cop_heating": 0.9,
        "btms.cooling_setpoint_C": 30.0,
        "btms.cooling_power_W": 2500.0,
        "btms.cooling_conductance_W_K": 60.0,
        "btms.coolant_C": 15.0,
        "btms.hysteresis_K": 1.5,
        "thermal.conductance_W_K": 120.0,
        "thermal.heat_capacity_J_K": 60000.0,
    }
    drive = city(n_repeat=6, seed=7)
    t = drive["time_s"]
    drive["ambient_C"] = 15.0 + 35.0 * np.sin(t / 300.0)  # -20 .. 50 C
    drive["btms_enable"] = (np.sin(t / 170.0) > -0.6).astype(float)
    result, columns, _ = run_both(
        values, drive, curve=CURVE, t0_C=2.0, soc0_pct=95.0, integrator=integrator
    )
    modes = result.timeseries["btms_mode"].to_numpy()
    assert (modes == 1).sum() > 20 and (modes == 2).sum() > 20
    assert_columns_agree(result, columns)


# --- big and tiny |eta*dt|, negative eta ----------------------------------------------------
@pytest.mark.parametrize(
    ("conductance", "entropic", "dt_values", "eta_dt_range"),
    [
        (200.0, 0.0, [3600.0], (3.6, 3.6)),  # eta = 1e-3 /s, hourly steps
        (10000.0, 0.0, [1000.0, 20.0, 0.01, 300.0], (5e-4, 50.0)),
        (2e-4, 0.0, [1.0, 1000.0, 1e-3], (1e-12, 1e-6)),  # the series side
        (20.0, 2.0, [100.0, 1000.0, 7.0], (-1.0, -0.005)),  # eta < 0, to the guard
    ],
)
def test_thermal_step_over_the_whole_range_of_eta_dt(
    conductance, entropic, dt_values, eta_dt_range
):
    values = BASE | {"thermal.conductance_W_K": conductance, "thermal.entropic_V_K": entropic}
    steps = np.tile(dt_values, 6)
    t = np.concatenate([[0.0], np.cumsum(steps)])
    current = 100.0 + 50.0 * np.sin(np.arange(t.size))
    drive = {"time_s": t, "speed_mps": np.zeros_like(t), "current_A": current}
    values["battery.capacity_Ah"] = 1e6  # SOC stays in range whatever the step
    result, columns, _ = run_both(values, drive, curve=None, t0_C=20.0, soc0_pct=50.0)
    eta_dt = result.timeseries["eta_per_s"].to_numpy()[:-1] * np.diff(t[: len(result.timeseries)])
    low, high = eta_dt_range
    n = len(result.timeseries)
    if n < t.size:  # a run-away pack: the finite-and-physical guard ends the run at 1000 C
        assert result.summary["status"] == "numerical_failure"
        assert columns["temperature_C"][n] > 1000.0
        columns = {k: v[:n] for k, v in columns.items()}
        eta_dt = np.asarray(columns["eta_per_s"][:-1]) * np.diff(t[:n])
    else:
        # the run reaches both ends of the range it is meant to cover
        assert eta_dt.min() <= low * (1 + 1e-9) and eta_dt.max() >= high * (1 - 1e-9)
    assert_columns_agree(result, columns, rtol=1e-10)


def test_one_hourly_step_at_eta_1e_3_by_hand():
    """The issue's case: one 3600 s step at eta = 1e-3 /s from 20 C towards 21 C."""
    values = BASE | {
        "thermal.conductance_W_K": 200.0, "thermal.entropic_V_K": 0.0,
        "thermal.resistance_ohm": 0.0, "thermal.heat_offset_W": 0.0, "thermal.ambient_C": 21.0,
    }  # fmt: skip
    drive = {"time_s": [0.0, 3600.0], "speed_mps": [0.0, 0.0], "current_A": [0.0, 0.0]}
    result, _, _ = run_both(values, drive, curve=None, t0_C=20.0, soc0_pct=50.0)
    expected = 21.0 - math.exp(-3.6)  # 20.9727
    assert result.timeseries["temperature_C"].iloc[-1] == pytest.approx(expected, rel=1e-13)


def test_phi_near_zero_eta_exactly_zero():
    """eta = 0 exactly (UA = C_entrop*i): the limit T = T0 + tau*t, no division by zero."""
    values = BASE | {
        "thermal.conductance_W_K": 10.0, "thermal.entropic_V_K": 0.5, "thermal.resistance_ohm": 0.1,
        "thermal.heat_offset_W": 0.0, "thermal.ambient_C": 0.0,
    }  # fmt: skip
    t = np.array([0.0, 10.0, 1000.0, 5000.0])
    drive = {"time_s": t, "speed_mps": np.zeros(4), "current_A": np.full(4, 20.0)}
    result, columns, _ = run_both(values, drive, curve=None, t0_C=5.0, soc0_pct=50.0)
    assert np.all(result.timeseries["eta_per_s"].to_numpy() == 0.0)
    tau = (0.1 * 400 + 0.5 * 273 * 20) / 200000.0
    np.testing.assert_allclose(result.timeseries["temperature_C"], 5.0 + tau * t, rtol=1e-14)
    assert_columns_agree(result, columns)


# --- the batch and online fronts against the same reference --------------------------------
BATCH_VALUES = BASE | {
    "btms.heating_setpoint_C": 8.0, "btms.heating_power_W": 5000.0, "btms.cop_heating": 0.9,
    "btms.cooling_setpoint_C": 30.0, "btms.cooling_power_W": 2500.0,
    "btms.cooling_conductance_W_K": 60.0, "btms.coolant_C": 15.0, "btms.hysteresis_K": 1.5,
    "thermal.conductance_W_K": 120.0, "thermal.heat_capacity_J_K": 60000.0,
    "battery.resistance_ohm": 0.08,
}  # fmt: skip
ROAD_LOAD = {
    "vehicle.road_load_A_N": 130.0, "vehicle.road_load_B_N_per_mps": 1.9,
    "vehicle.road_load_C_N_per_mps2": 0.42,
}  # fmt: skip


def batch_drive():
    drive = city(n_repeat=4, seed=11)
    t = drive["time_s"]
    drive["ambient_C"] = 15.0 + 35.0 * np.sin(t / 300.0)
    del drive["aux_power_W"]
    return drive


@pytest.mark.parametrize("integrator", ["exact", "euler"])
def test_simulate_batch_histories_against_the_reference(integrator):
    """The force, current and heat computed inside the batch loop (physical and road-load)."""
    from evtherm import simulate_batch

    drive = batch_drive()
    cycle = Cycle(**{k: v for k, v in drive.items() if k != "name"})
    sets = [BATCH_VALUES | {"battery.voltage_curve": CURVE_DICT}, BATCH_VALUES | ROAD_LOAD]
    params = [package_params(v) for v in sets]
    batch = simulate_batch(
        cycle, params, outputs="full", t0_C=2.0, soc0_pct=95.0, integrator=integrator, threads=1
    )
    for k, values in enumerate(sets):
        columns, _ = ref.run(
            values, list(cycle.time_s), list(cycle.speed_mps),
            curve=CURVE if values.get("battery.voltage_curve") else values["battery.voltage_V"],
            t0_C=2.0, soc0_pct=95.0, integrator=integrator, grade=cycle.grade,
            wind_mps=cycle.wind_mps, ambient_C=cycle.ambient_C,
        )  # fmt: skip
        ts = batch.timeseries(k)
        assert len(ts) == len(columns["time_s"])
        for name in ("current_A", "voltage_V", "ocv_V", "temperature_C", "soc_pct",
                     "charge_Ah", "energy_Wh", "distance_km"):  # fmt: skip
            expected = np.asarray(columns[name])
            np.testing.assert_allclose(
                ts[name].to_numpy(), expected, rtol=1e-9,
                atol=1e-9 * np.abs(expected).max(), err_msg=f"set {k}: {name}",
            )  # fmt: skip


def test_online_stepper_against_the_reference():
    from evtherm import OnlineStepper

    drive = batch_drive()
    t = drive["time_s"]
    values = BATCH_VALUES | ROAD_LOAD
    columns, _ = ref.run(
        values, list(t), list(drive["speed_mps"]), curve=values["battery.voltage_V"], t0_C=2.0,
        soc0_pct=95.0, grade=drive["grade"], wind_mps=drive["wind_mps"],
        ambient_C=drive["ambient_C"],
    )  # fmt: skip
    stepper = OnlineStepper(package_params(values), 2.0, 95.0)
    got = []
    for j in range(t.size):
        got.append(
            stepper.step(
                drive["speed_mps"][j],
                drive["ambient_C"][j],
                t[j] - t[j - 1] if j else 0.0,
                grade=drive["grade"][j],
                wind_mps=drive["wind_mps"][j],
            )  # fmt: skip
        )
    got = np.array(got)
    for k, name in enumerate(("temperature_C", "soc_pct", "current_A")):
        expected = np.asarray(columns[name])
        np.testing.assert_allclose(
            got[:, k], expected, rtol=1e-9, atol=1e-9 * np.abs(expected).max(), err_msg=name
        )


def test_btms_schedule_switches_a_running_heater_off():
    """enable = 0 turns the thermostat off at once, even in the middle of a heating phase."""
    values = BASE | {
        "btms.heating_setpoint_C": 15.0, "btms.heating_power_W": 3000.0,
        "btms.hysteresis_K": 4.0, "thermal.conductance_W_K": 150.0,
    }  # fmt: skip
    t = np.arange(0.0, 3000.0, 5.0)
    enable = ((t // 300) % 2 == 0).astype(float)  # 300 s on, 300 s off
    drive = {"time_s": t, "speed_mps": np.full_like(t, 15.0), "btms_enable": enable,
             "ambient_C": np.full_like(t, -15.0)}  # fmt: skip
    result, columns, _ = run_both(values, drive, curve=None, t0_C=5.0, soc0_pct=90.0)
    mode = result.timeseries["btms_mode"].to_numpy()
    assert (mode[enable == 0] == 0).all() and (mode[enable == 1] == 1).sum() > 100
    # the heater was running when the schedule cut it
    cut = np.flatnonzero((enable[1:] == 0) & (enable[:-1] == 1)) + 1
    assert (mode[cut - 1] == 1).any()
    assert_columns_agree(result, columns)


def test_simulate_batch_with_ten_minute_steps_against_the_reference():
    """|eta*dt| up to 6: the exact step's expm1 branch in the batch, in both layouts (a batch
    of three sets takes the per-run kernel; the lock-step lanes redo those steps after their
    vector loop, checked on the summary's temperatures)."""
    from evtherm import simulate_batch

    t = np.arange(0.0, 6 * 3600.0, 600.0)
    drive = {"time_s": t, "speed_mps": 10.0 + 5.0 * np.sin(t / 3000.0)}
    cycle = Cycle(t, drive["speed_mps"], name="sparse")
    sets = [BASE | {"thermal.conductance_W_K": ua, "thermal.heat_capacity_J_K": 4e4}
            for ua in (5.0, 60.0, 400.0)]  # fmt: skip
    params = [package_params(v) for v in sets]
    batch = simulate_batch(cycle, params, outputs="full", t0_C=35.0, soc0_pct=90.0)
    for k, values in enumerate(sets):
        columns, _ = ref.run(
            values, list(t), list(drive["speed_mps"]), curve=values["battery.voltage_V"],
            t0_C=35.0, soc0_pct=90.0,
        )  # fmt: skip
        expected = np.asarray(columns["temperature_C"])
        got = batch.timeseries(k)["temperature_C"].to_numpy()
        ua = values["thermal.conductance_W_K"]
        np.testing.assert_allclose(got, expected, rtol=1e-10, err_msg=f"UA = {ua}")
    # the lock-step layout (what a large batch of summaries takes), forced: a small batch whose
    # kernel is not compiled yet would run through the one-run kernel. Plain Python: the same
    # source (engine/lanes.py) without compiling a version of the lock-step kernel for it
    # (test_batch_lanes.py and test_responses_run.py run the compiled lanes)
    from evtherm.batch import _run, pack_drives, pack_params

    sets = [BASE | {"thermal.conductance_W_K": ua, "thermal.heat_capacity_J_K": 4e4}
            for ua in np.geomspace(5.0, 400.0, 12)]  # fmt: skip
    lanes = _run(pack_params([package_params(v) for v in sets]), pack_drives([cycle]),
                 t0_C=35.0, soc0_pct=90.0, layout="lanes", jit=False).summary  # fmt: skip
    for k, values in enumerate(sets):
        columns, _ = ref.run(
            values, list(t), list(drive["speed_mps"]), curve=values["battery.voltage_V"],
            t0_C=35.0, soc0_pct=90.0,
        )  # fmt: skip
        expected = np.asarray(columns["temperature_C"])
        for key, value in (("temperature_final_C", expected[-1]),
                           ("temperature_max_C", expected.max())):  # fmt: skip
            assert lanes[key].iloc[k] == pytest.approx(value, rel=1e-10), (k, key)
    assert 400.0 / 4e4 * 600.0 == pytest.approx(6.0)

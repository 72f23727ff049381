"""OnlineStepper against simulate and the batch loop on the same drive."""

from __future__ import annotations

import numpy as np
import pytest

from evtherm import simulate
from evtherm.batch import simulate_batch
from evtherm.cycles import Cycle, segments
from evtherm.errors import InputError
from evtherm.online import FLAG_INFEASIBLE, OnlineStepper
from modelsets import TABLE, base_params


def drive() -> Cycle:
    base = segments(
        [
            (0, 50, 15),
            (50, 50, 60),
            (50, 0, 12),
            (0, 0, 20),
            (0, 110, 30),
            (110, 110, 200),
            (110, 0, 25),
            (0, 0, 10),
        ],
        name="stop-go",
    )
    reps = 4
    period = base.time_s[-1] + 1.0
    t = np.concatenate([base.time_s + k * period for k in range(reps)])
    t = t + 0.25 * np.sin(np.arange(t.size))  # uneven sampling
    ambient = 5.0 + 3.0 * np.sin(t / 300.0)
    return Cycle(
        t,
        np.tile(base.speed_mps, reps),
        name="stop-go",
        ambient_C=ambient,
        grade=0.03 * np.sin(t / 90.0),
    )


def run_online(stepper, cyc, values):
    dt = np.diff(cyc.time_s)
    grade = cyc.grade if cyc.grade is not None else np.zeros(len(cyc))
    out = np.empty((3, len(cyc)))
    for j in range(len(cyc)):
        out[:, j] = stepper.step(
            values[j], cyc.ambient_C[j], dt[j - 1] if j else 0.0, grade=grade[j]
        )
    return out


PARAMS = {
    "constant-voltage": {},
    "table-resistance": {"battery.voltage_curve": TABLE, "battery.resistance_ohm": 0.1},
    "btms": {
        "btms.heating_setpoint_C": 8.0,
        "btms.heating_power_W": 5000.0,
        "thermal.conductance_W_K": 150.0,
        "btms.hysteresis_K": 1.0,
    },
    "responses": {  # issue 11: every response to temperature and load on
        "battery.voltage_curve": TABLE,
        "battery.resistance_ohm": 0.1,
        "battery.activation_energy_J_mol": 35000.0,
        "battery.ocv_temperature_shift": 1.0,
        "battery.cutoff_voltage_V": 250.0,
        "battery.resistance_soc_factor": {
            "soc_pct": [5.0, 30.0, 70.0, 90.0, 100.0],
            "factor": [1.5, 1.1, 0.95, 1.05, 1.3],
        },
        "battery.charge_power_limit_W": 15000.0,
        "battery.discharge_power_limit_W": 30000.0,
        "powertrain.loss_noload_W": 250.0,
        "powertrain.loss_linear": 0.02,
        "powertrain.loss_quadratic_per_W": 1e-6,
        "powertrain.accessory_power_W": 400.0,
        "vehicle.air_density_from_ambient": 1.0,
        "vehicle.elevation_m": 800.0,
    },
}


@pytest.mark.parametrize("integrator", ["exact", "euler"])
@pytest.mark.parametrize("case", sorted(PARAMS))
def test_online_agrees_with_simulate_and_batch(case, integrator):
    params = base_params().replace(**PARAMS[case])
    cyc = drive()
    stepper = OnlineStepper(params, t0_C=4.0, soc0_pct=92.0, integrator=integrator)
    state = stepper.state
    got = run_online(stepper, cyc, cyc.speed_mps)
    assert stepper.state is state and state.size < 40  # O(1) memory, the same vector
    ts = simulate(cyc, params, t0_C=4.0, soc0_pct=92.0, integrator=integrator).timeseries
    assert len(ts) == len(cyc)
    for k, column in enumerate(("temperature_C", "soc_pct", "current_A")):
        np.testing.assert_allclose(got[k], ts[column], rtol=1e-12, atol=1e-12, err_msg=column)
    batch = simulate_batch(
        [cyc], [params], outputs="full", t0_C=4.0, soc0_pct=92.0, integrator=integrator
    )
    np.testing.assert_allclose(got[0], batch.histories["temperature_C"][0], rtol=1e-12)
    assert stepper.charge_Ah == pytest.approx(ts["charge_Ah"].iloc[-1], rel=1e-12)
    assert stepper.distance_km == pytest.approx(ts["distance_km"].iloc[-1], rel=1e-12)
    assert stepper.elapsed_s == pytest.approx(cyc.duration_s, rel=1e-12)
    if case == "btms":
        assert (ts["btms_mode"] == 1).any()


def test_online_current_driven():
    t = np.arange(0.0, 1200.0, 0.5)
    current = 50.0 + 40.0 * np.sin(t / 40.0)
    cyc = Cycle(
        t, np.zeros(t.size), name="bench", current_A=current, ambient_C=np.full(t.size, 30.0)
    )
    params = base_params()
    stepper = OnlineStepper(params, 30.0, 80.0, drive_from="current")
    got = run_online(stepper, cyc, current)
    ts = simulate(cyc, params, t0_C=30.0, soc0_pct=80.0, drive_from="current").timeseries
    np.testing.assert_allclose(got[0], ts["temperature_C"], rtol=1e-12)
    np.testing.assert_allclose(got[1], ts["soc_pct"], rtol=1e-12)
    np.testing.assert_array_equal(got[2], current)


def test_reset_flags_and_errors():
    params = base_params().replace(**{"battery.resistance_ohm": 3.0})
    stepper = OnlineStepper(params, 20.0, 50.0)
    first = stepper.step(0.0, 20.0, 0.0)
    assert first[0] == 20.0 and first[1] == 50.0
    stepper.step(30.0, 20.0, 1.0)  # a hard launch the weak pack cannot deliver
    assert stepper.flags & FLAG_INFEASIBLE and stepper.infeasible_steps == 1
    with pytest.raises(InputError, match="dt_s"):
        stepper.step(10.0, 20.0, 0.0)
    stepper.reset(t0_C=10.0)
    assert stepper.steps == 0 and stepper.step(0.0, 20.0, 0.0)[0] == 10.0
    with pytest.raises(InputError):
        OnlineStepper(params, 20.0, 150.0)
    assert "OnlineStepper" in repr(stepper)

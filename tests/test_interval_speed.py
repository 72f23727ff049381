"""The row speed convention ``vehicle.interval_speed`` (:func:`evtherm.vehicle.step_motion`).

References that share no code with the package: the kinetic-energy theorem (a lossless car's
battery energy is the change of its kinetic energy), the closed form of the paper
convention's bias, the trapezoidal rule for the distance, and the plain-Python model of
``tests/reference_model.py``.
"""

from __future__ import annotations

import numpy as np
import pytest

import reference_model as ref
from evtherm import Cycle, OnlineStepper, simulate, simulate_batch
from modelsets import PAPER_TERMS
from test_reference_model import BASE, assert_columns_agree, city, package_params, run_both

#: A lossless car: no drag, no rolling, efficiency 1 both ways, no auxiliary current, R = 0.
LOSSLESS = {
    **PAPER_TERMS,
    "vehicle.drag_coefficient": 0.0,
    "vehicle.rolling_resistance": 0.0,
    "powertrain.efficiency_drive": 1.0,
    "powertrain.efficiency_regen": 1.0,
    "powertrain.aux_current_A": 0.0,
    "battery.voltage_curve": None,
    "battery.voltage_V": 360.0,
    "battery.resistance_ohm": 0.0,
}


def stop_and_go(seed, uniform=False, n=400):
    rng = np.random.default_rng(seed)
    dt = np.full(n - 1, 1.0) if uniform else rng.uniform(0.2, 3.0, n - 1)
    time = np.concatenate([[0.0], np.cumsum(dt)])
    speed = np.clip(np.cumsum(rng.normal(0.0, 1.2, n)), 0.0, 30.0)
    speed[0] = rng.uniform(0.0, 5.0)
    return time, speed


def lossless(interval):
    return package_params(LOSSLESS | {"vehicle.interval_speed": float(interval)})


@pytest.mark.parametrize("seed", [1, 2, 3])
def test_interval_rows_conserve_kinetic_energy_on_any_grid(seed):
    """Battery energy of a lossless car = k M (V_end^2 - V_0^2) / 2, on an uneven grid."""
    time, speed = stop_and_go(seed)
    params = lossless(True)
    result = simulate(Cycle(time_s=time, speed_mps=speed), params, t0_C=20.0, soc0_pct=50.0)
    energy_J = result.timeseries["energy_Wh"].to_numpy()[-1] * 3600.0
    k_m = 1.15 * 1285.0
    expected_J = 0.5 * k_m * (speed[-1] ** 2 - speed[0] ** 2)
    assert energy_J == pytest.approx(expected_J, rel=1e-9, abs=1e-6)
    # and the distance is the trapezoidal rule of the speed samples
    trapezoid_km = float(np.sum(0.5 * (speed[1:] + speed[:-1]) * np.diff(time))) / 1000.0
    assert result.timeseries["distance_km"].to_numpy()[-1] == pytest.approx(trapezoid_km, 1e-12)


def test_paper_rows_overstate_kinetic_energy_by_the_closed_form():
    """Eq. 15 at the sample speed: k M/2 (V_{n-2}^2 - V_0^2 + sum_{j=1}^{n-2} dV_j^2) at
    uniform steps (row n-1 is held over nothing), a bias the interval rows do not have."""
    time, speed = stop_and_go(7, uniform=True)
    k_m = 1.15 * 1285.0
    dv = np.diff(speed)[: speed.size - 2]
    expected_J = 0.5 * k_m * (speed[-2] ** 2 - speed[0] ** 2 + np.sum(dv**2))
    cycle = Cycle(time_s=time, speed_mps=speed)
    paper = simulate(cycle, lossless(False), t0_C=20.0, soc0_pct=50.0)
    energy_J = paper.timeseries["energy_Wh"].to_numpy()[-1] * 3600.0
    assert energy_J == pytest.approx(expected_J, rel=1e-9, abs=1e-6)
    # the bias is large at 1 s steps: a good share of the kinetic energy handled
    bias_J = 0.5 * k_m * np.sum(dv**2)
    assert bias_J > 0.05 * 0.5 * k_m * np.sum(np.abs(np.diff(speed**2)))


def test_interval_energy_converges_with_the_step_and_paper_energy_does_not_at_1s():
    """On a smooth speed trace sampled at 1 s and at 0.05 s, the interval rows agree with the
    fine trace within 0.5 % of the energy; the paper's rows at 1 s are off by more."""
    params_interval = package_params(BASE | {"vehicle.interval_speed": 1.0})
    params_paper = package_params(BASE)

    def trace(dt):
        t = np.arange(0.0, 600.0 + dt / 2, dt)
        v = 12.0 + 10.0 * np.sin(t / 9.0) * np.sin(t / 41.0)
        return Cycle(time_s=t, speed_mps=v)

    def wh(cycle, params):
        ts = simulate(cycle, params, t0_C=20.0, soc0_pct=90.0).timeseries
        return ts["energy_Wh"].to_numpy()[-1]

    fine = wh(trace(0.05), params_interval)
    assert wh(trace(1.0), params_interval) == pytest.approx(fine, rel=5e-3)
    assert abs(wh(trace(1.0), params_paper) / wh(trace(0.05), params_paper) - 1.0) > 5e-3


@pytest.mark.parametrize("integrator", ["exact", "euler"])
def test_interval_rows_every_column_against_the_reference(integrator):
    values = BASE | {"vehicle.interval_speed": 1.0}
    result, columns, status = run_both(
        values, city(seed=3), curve=None, t0_C=24.0, soc0_pct=90.0, integrator=integrator
    )
    assert result.status == status == "complete"
    assert_columns_agree(result, columns)


def test_batch_with_both_conventions_against_the_reference():
    """One batch, sets of both conventions: each run is the reference's run."""
    drive = city(seed=5)
    cycle = Cycle(**{k: v for k, v in drive.items() if k != "name"})
    sets = [BASE, BASE | {"vehicle.interval_speed": 1.0}]
    batch = simulate_batch(
        cycle, [package_params(v) for v in sets], outputs="full", t0_C=10.0, soc0_pct=95.0
    )
    for k, values in enumerate(sets):
        columns, _ = ref.run(
            values, list(cycle.time_s), list(cycle.speed_mps), curve=values["battery.voltage_V"],
            t0_C=10.0, soc0_pct=95.0, grade=cycle.grade, wind_mps=cycle.wind_mps,
            ambient_C=cycle.ambient_C, aux_power_W=cycle.aux_power_W,
        )  # fmt: skip
        ts = batch.timeseries(k)
        for name in ("accel_mps2", "force_N", "current_A", "temperature_C", "soc_pct",
                     "energy_Wh", "distance_km"):  # fmt: skip
            expected = np.asarray(columns[name])
            np.testing.assert_allclose(
                ts[name].to_numpy(), expected, rtol=1e-9,
                atol=1e-9 * np.abs(expected).max(), err_msg=f"set {k}: {name}",
            )  # fmt: skip


def test_online_interval_state_is_the_run_and_current_is_the_interval_just_ended():
    drive = city(seed=6)
    t, v = drive["time_s"], drive["speed_mps"]
    values = BASE | {"vehicle.interval_speed": 1.0}
    columns, _ = ref.run(
        values, list(t), list(v), curve=values["battery.voltage_V"], t0_C=5.0, soc0_pct=95.0,
        grade=drive["grade"], wind_mps=drive["wind_mps"], ambient_C=drive["ambient_C"],
        aux_power_W=drive["aux_power_W"],
    )  # fmt: skip
    stepper = OnlineStepper(package_params(values), 5.0, 95.0)
    got = []
    for j in range(t.size):
        temperature, soc, current = stepper.step(
            v[j], drive["ambient_C"][j], t[j] - t[j - 1] if j else 0.0,
            grade=drive["grade"][j], wind_mps=drive["wind_mps"][j],
            aux_power_W=drive["aux_power_W"][j],
        )  # fmt: skip
        got.append((temperature, soc, current, stepper.distance_km))
    got = np.array(got)
    for k, name in enumerate(("temperature_C", "soc_pct")):
        expected = np.asarray(columns[name])
        np.testing.assert_allclose(got[:, k], expected, rtol=1e-9, atol=1e-9, err_msg=name)
    np.testing.assert_allclose(got[:, 3], columns["distance_km"], rtol=1e-9, atol=1e-12)
    expected = np.asarray(columns["current_A"])
    np.testing.assert_allclose(got[1:, 2], expected[:-1], rtol=1e-9, atol=1e-9)

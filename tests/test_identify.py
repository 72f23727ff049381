"""Identification: linear stages against the normal equations, recovery of known parameters.

Tolerances of the recovery tests come from the fit's own uncertainty: every estimate must lie
within ``Z_TOL`` standard errors of the truth, the standard errors being those the fit reports
(residual variance, inflated for the residuals' autocorrelation). With ``Z_TOL = 4`` a correct
fit fails such a check with probability about 6e-5 per parameter.
"""

from __future__ import annotations

import numpy as np
import pytest

import reference_model
from evtherm.constants import KELVIN_OFFSET
from evtherm.identify import (
    DriveArrays,
    fit_current,
    fit_force,
    fit_thermal,
    fit_thermal_linear,
    fit_vehicle_current,
    identify,
    simulate_temperature,
)
from evtherm.identify.estimates import autocorrelation_factor
from evtherm.params import load_params
from evtherm.vehicle import acceleration_backward
from modelsets import PAPER_TERMS

Z_TOL = 4.0
#: The Leaf preset in the paper's model (issue 11 terms off): the references are its equations.
BASE = load_params("nissan-leaf-2013").with_values(PAPER_TERMS)
TRUE_THERMAL = {
    "thermal.conductance_W_K": 12.0,
    "thermal.entropic_V_K": 0.03,
    "thermal.heat_offset_W": 30.0,
    "thermal.resistance_ohm": 0.09,
}


def speed_trace(n: int, rng: np.random.Generator, dt: float = 1.0) -> np.ndarray:
    """A random but car-like speed trace [m/s]: smoothed random accelerations, stops."""
    accel = rng.normal(0.0, 0.6, n)
    accel = np.convolve(accel, np.ones(8) / 8, mode="same")
    v = np.zeros(n)
    for j in range(1, n):
        v[j] = min(max(v[j - 1] + accel[j] * dt, 0.0), 38.0)
    return v


def make_drive(
    name,
    n,
    rng,
    params,
    *,
    ambient=22.0,
    t0=24.0,
    force_noise=0.0,
    current_noise=0.0,
    temp_noise=0.0,
    quantise=False,
    grade_amp=0.0,
) -> DriveArrays:
    """A drive whose truth comes from the plain-Python reference (tests/reference_model.py),
    not from the functions being fitted: force (Eq. 9), current (Eq. 11-13 at the measured
    voltage), temperature (Eq. 16 in 50-digit arithmetic)."""
    values = params.flat()
    t = np.arange(n, dtype=float)
    v = speed_trace(n, rng)
    grade = grade_amp * np.sin(2 * np.pi * t / 600.0)
    voltage = np.full(n, 360.0) + rng.normal(0, 2.0, n)
    force = np.empty(n)
    current = np.empty(n)
    temp = np.empty(n)
    temp[0] = t0
    i0, c = values["powertrain.aux_current_A"], values["thermal.heat_capacity_J_K"]
    r, ce = values["thermal.resistance_ohm"], values["thermal.entropic_V_K"]
    ua, q0 = values["thermal.conductance_W_K"], values["thermal.heat_offset_W"]
    for j in range(n):
        accel = 0.0 if j == 0 else v[j] - v[j - 1]
        force[j] = reference_model.force_N(values, float(v[j]), accel, float(grade[j]))
        current[j], _ = reference_model.current_for_demand(
            float(voltage[j]), 0.0, i0,
            v[j] * force[j] / values["powertrain.efficiency_drive" if force[j] > 0
                                     else "powertrain.efficiency_regen"],
        )  # fmt: skip
        if j:
            i = current[j - 1]
            tau = (r * i * i + ce * 273.0 * i + ua * ambient - q0) / c
            temp[j] = reference_model.exact_step(temp[j - 1], tau, (ua - ce * i) / c, 1.0)
    d = DriveArrays(name, t, v, acceleration_backward(t, v), grade, voltage_V=voltage,
                    ambient_C=np.full(n, ambient))  # fmt: skip
    d.force_N = force + rng.normal(0, force_noise, n) if force_noise else force
    d.current_A = current + rng.normal(0, current_noise, n) if current_noise else current
    measured = temp + rng.normal(0, temp_noise, n) if temp_noise else temp
    d.temperature_C = np.round(measured) if quantise else measured
    d.meta["true_temperature_C"] = temp
    return d


def assert_within(result, truth: dict, z: float = Z_TOL) -> None:
    for key, true in truth.items():
        est, se = result.values[key], result.stderr[key]
        assert np.isfinite(se) and se > 0, f"{key}: no standard error ({se})"
        assert abs(est - true) < z * se, f"{key}: {est} vs true {true}, {z} x se = {z * se}"


# ------------------------------------------------------------------------------------------
# Each linear stage is the normal-equations solution of its design matrix


def test_force_stage_equals_normal_equations():
    t = np.arange(8.0)
    v = np.array([0.0, 2.0, 5.0, 9.0, 12.0, 12.0, 10.0, 6.0])
    grade = np.array([0.0, 0.01, 0.02, 0.0, -0.01, 0.03, 0.0, 0.0])
    force = np.array([0.0, 3100.0, 4400.0, 5200.0, 3900.0, 900.0, -2400.0, -4100.0])
    d = DriveArrays("hand", t, v, acceleration_backward(t, v), grade, force_N=force)
    veh = BASE.vehicle
    a = acceleration_backward(t, v)
    alpha = np.arctan(grade)
    x_mass = veh.rotating_mass_factor * a + veh.gravity_m_s2 * np.sin(alpha)
    x_mass += veh.rolling_resistance * np.where(v > 0, veh.gravity_m_s2 * np.cos(alpha), 0.0)
    x_drag = 0.5 * veh.frontal_area_m2 * veh.air_density_kg_m3 * v * v
    A = np.column_stack([x_mass, x_drag])
    expected = np.linalg.solve(A.T @ A, A.T @ force)
    result = fit_force([d], BASE, bounds={"vehicle.drag_coefficient": (-10, 10)})
    got = [result.values["vehicle.mass_kg"], result.values["vehicle.drag_coefficient"]]
    np.testing.assert_allclose(got, expected, rtol=1e-10)


def test_current_stage_equals_normal_equations():
    t = np.arange(7.0)
    v = np.array([0.0, 3.0, 8.0, 12.0, 12.0, 7.0, 2.0])
    force = np.array([0.0, 2500.0, 3000.0, 1500.0, 400.0, -2800.0, -1500.0])
    u = np.array([370.0, 368.0, 365.0, 366.0, 369.0, 372.0, 371.0])
    aux = np.array([500.0, 500.0, 600.0, 600.0, 600.0, 450.0, 450.0])
    current = np.array([4.0, 26.0, 75.0, 58.0, 20.0, -46.0, -5.0])
    d = DriveArrays("hand", t, v, acceleration_backward(t, v), np.zeros(7), force_N=force,
                    current_A=current, voltage_V=u, aux_power_W=aux)  # fmt: skip
    wheel = force * v / u
    A = np.column_stack([np.ones(7), np.where(force > 0, wheel, 0), np.where(force < 0, wheel, 0)])
    theta = np.linalg.solve(A.T @ A, A.T @ (current - aux / u))
    result = fit_current(
        [d],
        BASE,
        force_N=force,
        bounds={
            "powertrain.efficiency_drive": (1e-3, 100),
            "powertrain.efficiency_regen": (1e-3, 100),
        },
    )
    got = [result.values["powertrain.aux_current_A"],
           1 / result.values["powertrain.efficiency_drive"],
           1 / result.values["powertrain.efficiency_regen"]]  # fmt: skip
    np.testing.assert_allclose(got, theta, rtol=1e-10)


@pytest.mark.parametrize("method", ["derivative", "integral"])
def test_thermal_linear_stage_equals_normal_equations(method):
    t = np.array([0.0, 10.0, 20.0, 30.0, 45.0, 60.0, 75.0, 90.0])
    temp = np.array([25.0, 25.2, 25.3, 25.5, 25.6, 25.9, 26.0, 26.3])
    i = np.array([10.0, 80.0, -30.0, 120.0, 60.0, 150.0, 20.0, 90.0])
    amb = np.array([22.0, 22.0, 22.5, 23.0, 23.0, 22.0, 21.5, 21.0])
    d = DriveArrays("hand", t, np.zeros(8), np.zeros(8), np.zeros(8), current_A=i,
                    temperature_C=temp, ambient_C=amb)  # fmt: skip
    c = BASE.thermal.heat_capacity_J_K
    regs = np.column_stack([-(temp - amb), i * (temp + KELVIN_OFFSET), -np.ones(8), i * i])
    if method == "derivative":
        A = regs[:-1]
        y = c * np.diff(temp) / np.diff(t)
    else:
        integ = np.vstack([np.zeros(4), np.cumsum(regs[:-1] * np.diff(t)[:, None], axis=0)])
        A = np.column_stack([integ, np.full(8, c)])
        y = c * temp
    theta = np.linalg.solve(A.T @ A, A.T @ y)
    wide = {k: (-1e9, 1e9) for k in TRUE_THERMAL}
    result = fit_thermal_linear([d], BASE, bounds=wide, method=method)
    keys = ["thermal.conductance_W_K", "thermal.entropic_V_K", "thermal.heat_offset_W",
            "thermal.resistance_ohm"]  # fmt: skip
    np.testing.assert_allclose([result.values[k] for k in keys], theta[:4], rtol=1e-8)


def test_bounds_hold_and_are_reported():
    rng = np.random.default_rng(5)
    truth = BASE.with_values(
        {
            "thermal.resistance_ohm": 0.0,
            **{k: v for k, v in TRUE_THERMAL.items() if k != "thermal.resistance_ohm"},
        }
    )
    d = make_drive("d", 3000, rng, truth, temp_noise=0.3)
    result = fit_thermal_linear([d], BASE, bounds={"thermal.resistance_ohm": (0.05, 1.0)})
    assert result.values["thermal.resistance_ohm"] >= 0.05 - 1e-12


# ------------------------------------------------------------------------------------------
# Recovery of known parameters from model-generated data with noise


def test_force_and_current_recovery_within_stated_uncertainty():
    rng = np.random.default_rng(11)
    truth = BASE.with_values({"vehicle.mass_kg": 1420.0, "vehicle.drag_coefficient": 0.31,
                              "powertrain.aux_current_A": 5.5,
                              "powertrain.efficiency_drive": 0.88,
                              "powertrain.efficiency_regen": 1.25})  # fmt: skip
    drives = [make_drive(f"d{k}", 4000, rng, truth, force_noise=60.0, current_noise=2.0,
                         grade_amp=0.03) for k in range(3)]  # fmt: skip
    force = fit_force(drives, BASE)
    assert_within(force, {"vehicle.mass_kg": 1420.0, "vehicle.drag_coefficient": 0.31})
    # the noise level is what the fit reports
    assert force.metrics["rmse"] == pytest.approx(60.0, rel=0.05)
    current = fit_current(drives, truth)
    assert_within(current, {"powertrain.aux_current_A": 5.5,
                            "powertrain.efficiency_drive": 0.88,
                            "powertrain.efficiency_regen": 1.25})  # fmt: skip


def test_joint_vehicle_current_recovery_and_scale_warning():
    rng = np.random.default_rng(12)
    truth = BASE.with_values({"vehicle.drag_coefficient": 0.29,
                              "powertrain.aux_current_A": 3.0,
                              "powertrain.efficiency_drive": 0.86,
                              "powertrain.efficiency_regen": 1.15})  # fmt: skip
    drives = [make_drive(f"d{k}", 4000, rng, truth, current_noise=3.0, grade_amp=0.04)
              for k in range(2)]  # fmt: skip
    for d in drives:
        d.force_N = None  # road data: no force channel
    joint = fit_vehicle_current(drives, BASE)
    assert joint.info["converged"]
    assert_within(joint, {"vehicle.drag_coefficient": 0.29, "powertrain.aux_current_A": 3.0,
                          "powertrain.efficiency_drive": 0.86,
                          "powertrain.efficiency_regen": 1.15})  # fmt: skip
    # mass and efficiencies scale together: freeing the mass must be flagged
    all_free = fit_vehicle_current(drives, BASE, free=["vehicle.mass_kg",
                                   "vehicle.drag_coefficient", "powertrain.efficiency_drive",
                                   "powertrain.efficiency_regen"])  # fmt: skip
    assert any("not separately identifiable" in w or "rank-deficient" in w
               for w in all_free.warnings)  # fmt: skip


def _thermal_drives(rng, n_drives=3, n=5400, quantise=True, noise=0.15):
    truth = BASE.with_values(TRUE_THERMAL)
    return truth, [
        make_drive(f"d{k}", n, rng, truth, ambient=15.0 + 7.0 * k, t0=17.0 + 6.5 * k,
                   temp_noise=noise, quantise=quantise)
        for k in range(n_drives)
    ]  # fmt: skip


def test_thermal_output_error_recovers_parameters_from_quantised_data():
    rng = np.random.default_rng(21)
    truth, drives = _thermal_drives(rng)
    assert all(np.all(d.temperature_C == np.round(d.temperature_C)) for d in drives)
    result = fit_thermal(drives, BASE)
    assert result.info["converged"], result.info["message"]
    assert result.info["iterations"] > 0
    assert_within(result, TRUE_THERMAL)
    # the fitted initial temperatures recover the truth too
    for d in drives:
        se = result.info["initial_C_stderr"][d.name]
        assert abs(result.info["initial_C"][d.name] - d.meta["true_temperature_C"][0]) < Z_TOL * se
    # residuals of a quantised sensor are correlated: the correction must be active
    assert result.metrics["autocorrelation_factor"] > 2.0


def test_thermal_output_error_without_quantisation_is_tight():
    rng = np.random.default_rng(22)
    truth, drives = _thermal_drives(rng, quantise=False, noise=0.05)
    result = fit_thermal(drives, BASE)
    assert_within(result, TRUE_THERMAL)
    assert result.metrics["rmse"] == pytest.approx(0.05, rel=0.1)


def test_thermal_all_five_free_is_flagged_rank_deficient():
    rng = np.random.default_rng(23)
    _, drives = _thermal_drives(rng, n_drives=2, n=3000)
    free = [*TRUE_THERMAL, "thermal.heat_capacity_J_K"]
    result = fit_thermal(drives, BASE, free=free)
    assert any("rank-deficient" in w or "not separately identifiable" in w
               for w in result.warnings)  # fmt: skip


def test_simulate_temperature_matches_the_package_pipeline():
    from evtherm.cycles import Cycle
    from evtherm.simulation import simulate

    rng = np.random.default_rng(3)
    truth, drives = _thermal_drives(rng, n_drives=1, n=1500, quantise=False, noise=0.0)
    d = drives[0]
    mine = simulate_temperature([d], truth, initial_C=[d.temperature_C[0]])[0]
    cycle = Cycle(d.time_s, d.speed_mps, ambient_C=d.ambient_C, current_A=d.current_A)
    ref = simulate(cycle, truth, t0_C=d.temperature_C[0], drive_from="current",
                   stop_at_floor=False).timeseries["temperature_C"].to_numpy()  # fmt: skip
    np.testing.assert_allclose(mine, ref, atol=1e-9)
    np.testing.assert_allclose(mine, d.meta["true_temperature_C"], atol=1e-9)


def test_autocorrelation_factor_white_and_correlated():
    rng = np.random.default_rng(4)
    white = rng.normal(size=20000)
    assert autocorrelation_factor(white) == pytest.approx(1.0, abs=0.1)
    ar = np.zeros(20000)
    for j in range(1, ar.size):  # AR(1), phi = 0.9: factor (1 + phi)/(1 - phi) = 19
        ar[j] = 0.9 * ar[j - 1] + rng.normal()
    assert autocorrelation_factor(ar) == pytest.approx(19.0, rel=0.25)


def test_identify_pipeline_runs_the_stages_the_channels_allow():
    rng = np.random.default_rng(31)
    truth, drives = _thermal_drives(rng, n_drives=2, n=3000)
    for d in drives:
        d.force_N = None
    ident = identify(drives, BASE)
    # the voltage channel and the set's battery resistance let the resistance stage run too
    assert [s.stage for s in ident.stages] == ["vehicle+current", "resistance", "thermal"]
    assert "vehicle.mass_kg" not in ident.stages[0].names  # imposed without a force channel
    assert any("mass" in n for n in ident.notes)
    src = ident.params.sources["thermal.conductance_W_K"]
    assert "evtherm fit" in src and "95 % interval" in src


def test_identification_kernel_against_the_reference_step_by_step():
    """The identification's temperature kernel is Eq. 16 with the current of the step's left
    sample, against the plain-Python reference; steps up to |eta*dt| = 18 and a heater input."""
    rng = np.random.default_rng(5)
    n = 400
    t = np.concatenate([[0.0], np.cumsum(rng.choice([0.1, 1.0, 30.0, 600.0], n - 1))])
    current = rng.uniform(-150, 250, n) * np.where(np.arange(n) % 2, 1, -1)
    ambient = rng.uniform(-10, 35, n)
    heater = np.where(rng.random(n) < 0.3, 4000.0, 0.0)
    values = {"thermal.conductance_W_K": 6000.0, "thermal.entropic_V_K": 0.4,
              "thermal.heat_offset_W": 30.0, "thermal.resistance_ohm": 0.09,
              "thermal.heat_capacity_J_K": 200000.0}  # fmt: skip
    params = BASE.with_values(values)
    d = DriveArrays("k", t, np.zeros(n), np.zeros(n), np.zeros(n), current_A=current,
                    ambient_C=ambient, temperature_C=np.full(n, 20.0))  # fmt: skip
    got = simulate_temperature([d], params, initial_C=[20.0], heat_W=[heater], heat_gain=0.7)[0]
    ua, ce, q0 = values["thermal.conductance_W_K"], values["thermal.entropic_V_K"], 30.0
    r, c = values["thermal.resistance_ohm"], values["thermal.heat_capacity_J_K"]
    expected = [20.0]
    for j in range(1, n):
        i = current[j - 1]
        tau = (r * i * i + ce * 273.0 * i + ua * ambient[j - 1] - q0 + 0.7 * heater[j - 1]) / c
        eta = (ua - ce * i) / c
        expected.append(reference_model.exact_step(expected[-1], tau, eta, t[j] - t[j - 1]))
    assert max(abs((ua - ce * current) / c * 600.0)) > 15
    np.testing.assert_allclose(got, expected, rtol=1e-11, atol=1e-10)


def test_identification_kernel_scales_the_ohmic_heat_by_the_arrhenius_factor():
    """With E_a > 0 the kernel's ohmic heat is R*exp(E_a/R_g*(1/T - 1/T_ref))*i^2 at the
    model's temperature of the step's left sample, as the engine's row: against a plain-Python
    loop written from the formula (model notes, "Beyond the paper"), and against simulate."""
    from evtherm.cycles import Cycle
    from evtherm.simulation import simulate

    rng = np.random.default_rng(8)
    n = 2000
    t = np.arange(n, dtype=float)
    current = 120.0 * np.abs(np.sin(t / 40.0)) + rng.normal(0, 5, n)
    ambient = np.full(n, 0.0)
    ea, t_ref = 30000.0, 25.0
    params = BASE.with_values({**TRUE_THERMAL, "thermal.heat_capacity_J_K": 30000.0,
                               "battery.activation_energy_J_mol": ea,
                               "battery.reference_temperature_C": t_ref})  # fmt: skip
    d = DriveArrays("a", t, np.zeros(n), np.zeros(n), np.zeros(n), current_A=current,
                    ambient_C=ambient, temperature_C=np.full(n, 0.0))  # fmt: skip
    got = simulate_temperature([d], params, initial_C=[0.0])[0]
    ua, ce, q0, r, c = 12.0, 0.03, 30.0, 0.09, 30000.0
    expected = [0.0]
    for j in range(1, n):
        i, temp = current[j - 1], expected[-1]
        factor = np.exp(ea / 8.314 * (1.0 / (temp + 273.0) - 1.0 / (t_ref + 273.0)))
        tau = (r * factor * i * i + ce * 273.0 * i + ua * ambient[j - 1] - q0) / c
        eta = (ua - ce * i) / c
        expected.append(reference_model.exact_step(temp, tau, eta, 1.0))
    expected = np.array(expected)
    np.testing.assert_allclose(got, expected, rtol=1e-10, atol=1e-9)
    # the factor matters here: below T_ref the pack heats faster than with E_a = 0, above it
    # slower (the pack crosses 25 C during the drive)
    flat = simulate_temperature([d], params.with_values(
        {"battery.activation_energy_J_mol": 0.0}), initial_C=[0.0])[0]  # fmt: skip
    cold = np.flatnonzero(expected < 15.0)[-1]
    assert expected[cold] - flat[cold] > 0.5
    assert expected[-1] > 30.0 and (expected[-1] - expected[-300]) < (flat[-1] - flat[-300])
    cycle = Cycle(t, np.zeros(n), ambient_C=ambient, current_A=current)
    ref = simulate(cycle, params, t0_C=0.0, drive_from="current",
                   stop_at_floor=False).timeseries["temperature_C"].to_numpy()  # fmt: skip
    np.testing.assert_allclose(got, ref, atol=1e-8)


def test_identification_kernel_scales_the_ohmic_heat_by_the_soc_factor():
    """With a resistance-SOC table the kernel's ohmic heat is R*f_T(T)*f_SOC(SOC)*i^2, the SOC
    counted from the drive's first reading with the current: against a plain-Python loop
    written from the definition (linear between the points), and against simulate."""
    import reference_responses as ref
    from evtherm.cycles import Cycle
    from evtherm.simulation import simulate

    n = 2400
    t = np.arange(n, dtype=float)
    current = 110.0 * np.abs(np.sin(t / 50.0)) + 10.0
    ambient = np.full(n, 5.0)
    table = {"soc_pct": [10.0, 40.0, 70.0, 95.0], "factor": [1.8, 1.2, 0.9, 1.3]}
    params = BASE.with_values({**TRUE_THERMAL, "thermal.heat_capacity_J_K": 30000.0,
                               "battery.activation_energy_J_mol": 20000.0,
                               "battery.resistance_soc_factor": table})  # fmt: skip
    soc0 = 90.0
    d = DriveArrays("a", t, np.zeros(n), np.zeros(n), np.zeros(n), current_A=current,
                    ambient_C=ambient, temperature_C=np.full(n, 5.0),
                    soc_pct=np.full(n, soc0))  # fmt: skip
    got = simulate_temperature([d], params, initial_C=[5.0])[0]
    ua, ce, q0, r, c = 12.0, 0.03, 30.0, 0.09, 30000.0
    cap = params.battery.capacity_Ah
    expected, soc = [5.0], soc0
    for j in range(1, n):
        i, temp = current[j - 1], expected[-1]
        factor = ref.arrhenius(temp, 20000.0, 25.0) * ref.soc_factor(
            soc, table["soc_pct"], table["factor"]
        )
        tau = (r * factor * i * i + ce * 273.0 * i + ua * ambient[j - 1] - q0) / c
        eta = (ua - ce * i) / c
        expected.append(reference_model.exact_step(temp, tau, eta, 1.0))
        soc -= 100.0 * i * 1.0 / (3600.0 * cap)
    assert soc < 40.0  # the drive crosses the 70 and 40 % points
    np.testing.assert_allclose(got, expected, rtol=1e-10, atol=1e-9)
    off = simulate_temperature([d], params.with_values(
        {"battery.resistance_soc_factor": None}), initial_C=[5.0])[0]  # fmt: skip
    assert abs(got[-1] - off[-1]) > 0.5
    cycle = Cycle(t, np.zeros(n), ambient_C=ambient, current_A=current)
    sim = simulate(cycle, params, t0_C=5.0, soc0_pct=soc0, drive_from="current",
                   stop_at_floor=False).timeseries["temperature_C"].to_numpy()  # fmt: skip
    np.testing.assert_allclose(got, sim, atol=1e-8)


def test_temperature_sensitivities_match_finite_differences_with_arrhenius():
    """The analytic dT/dtheta of the kernel (the factor makes tau depend on the state) against
    central differences of the temperature, for every kernel parameter and T_0."""
    from evtherm.identify import thermal as th

    rng = np.random.default_rng(9)
    n = 3000
    t = np.arange(n, dtype=float)
    i = 80 * np.sin(t / 50) + 30 + rng.normal(0, 10, n)
    # with a resistance-SOC table (its factor depends on the current only, not on theta)
    from evtherm.engine.layout import N_CONSTANTS, pack_scalars, pack_vehicle
    from evtherm.engine.step import run_constants

    table = {"soc_pct": [20.0, 60.0, 90.0], "factor": [1.5, 1.0, 1.2]}
    constants = np.empty(N_CONSTANTS)
    soc_params = BASE.with_values({"battery.resistance_soc_factor": table})
    run_constants(pack_scalars(soc_params), pack_vehicle(soc_params), constants, 1, 0)
    arrays = {"t": t, "i": i, "amb": np.full(n, 15.0), "heat": np.zeros(n),
              "starts": np.array([0, 1500]), "inv_ref": 1 / 298.0,
              "soc0": np.array([95.0, 70.0]), "constants": constants}  # fmt: skip
    theta = np.array([15.0, 0.01, 5.0, 0.1, 2e4, 30000.0])
    t0 = np.array([10.0, 12.0])
    _, sens, s0, _ = th._run(arrays, t0, theta, 0.0, True, False)
    for m in range(theta.size):
        h = 1e-6 * abs(theta[m])
        up, down = theta.copy(), theta.copy()
        up[m] += h
        down[m] -= h
        fd = (th._run(arrays, t0, up, 0.0, False, False)[0]
              - th._run(arrays, t0, down, 0.0, False, False)[0]) / (2 * h)  # fmt: skip
        assert np.max(np.abs(fd - sens[:, m])) < 1e-5 * np.max(np.abs(fd)), m
    h = 1e-5
    fd = (th._run(arrays, t0 + [h, 0], theta, 0.0, False, False)[0]
          - th._run(arrays, t0 - [h, 0], theta, 0.0, False, False)[0]) / (2 * h)  # fmt: skip
    np.testing.assert_allclose(s0[:1500], fd[:1500], atol=1e-7)

"""Conservation laws, closed forms and convergence order, checked on the public API's output,
and the documented NumPy model functions against the plain-Python reference.

Nothing here compares two evtherm paths: the expected values come from the equations
(``../shared/docs/model-notes.md``) evaluated in this file or in :mod:`reference_model`.
"""

from __future__ import annotations

import math
from decimal import Decimal, localcontext

import numpy as np
import pytest

import reference_model as ref
from evtherm import battery, powertrain, simulate, thermal, vehicle
from evtherm.cycles import Cycle
from test_reference_model import BASE, CURVE_DICT, CURVE_EPS, CURVE_K, city, package_params

KELVIN = 273.0


def cooling_flow_W(ts, values):
    """The coolant loop's conductance flow ``UA_cool (T - T_coolant)`` while cooling, from its
    definition (the ``heat_coolant_W`` column is minus it)."""
    cooling = ts["btms_mode"].to_numpy() == 2
    return np.where(
        cooling,
        values["btms.cooling_conductance_W_K"]
        * (ts["temperature_C"].to_numpy() - values["btms.coolant_C"]),
        0.0,
    )


BTMS = BASE | {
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
    "battery.resistance_ohm": 0.08,
    "battery.voltage_curve": CURVE_DICT,
}


def btms_run(integrator, seed=7, dt_scale=1.0):
    drive = city(n_repeat=6, seed=seed)
    t = drive["time_s"] * dt_scale
    drive["time_s"] = t
    drive["ambient_C"] = 15.0 + 35.0 * np.sin(t / 300.0)
    cycle = Cycle(**{k: v for k, v in drive.items() if k != "name"})
    result = simulate(cycle, package_params(BTMS), t0_C=2.0, soc0_pct=95.0, integrator=integrator)
    return result, result.timeseries


@pytest.mark.parametrize("dt_scale", [1.0, 40.0])
def test_heat_terms_sum_to_heat_capacity_times_dT_exact_step(dt_scale):
    """C (T_{j+1} - T_j) = integral over the step of (ohmic + entropic - to ambient + BTMS).

    The current (so the ohmic heat and the BTMS heat) is held over the step; the entropic and
    ambient terms are affine in T, so their integral is their value at the step's mean
    temperature, which the exact step's trajectory gives in closed form.
    """
    result, ts = btms_run("exact", dt_scale=dt_scale)
    v = BTMS
    c = v["thermal.heat_capacity_J_K"]
    t = ts["time_s"].to_numpy()
    temp = ts["temperature_C"].to_numpy()
    i = ts["current_A"].to_numpy()
    ce, ua = v["thermal.entropic_V_K"], v["thermal.conductance_W_K"]
    cooling = ts["btms_mode"].to_numpy() == 2
    ua_total = ua + np.where(cooling, v["btms.cooling_conductance_W_K"], 0.0)
    np.testing.assert_allclose(ts["conductance_W_K"], ua_total, rtol=1e-15)
    ohmic = ts["heat_ohmic_W"].to_numpy()
    entropic = ts["heat_entropic_W"].to_numpy()
    to_ambient = ts["heat_to_ambient_W"].to_numpy()
    btms = ts["heat_btms_W"].to_numpy()
    cool = cooling_flow_W(ts, v)
    np.testing.assert_allclose(ts["heat_coolant_W"], -cool, rtol=1e-12, atol=1e-12)
    assert (ts["btms_mode"] == 2).any() and (ts["btms_mode"] == 1).any()
    dt = np.diff(t)
    # C dT/dt at T_j: the heat columns, summed as the README says
    rate = ohmic + entropic - to_ambient + btms + ts["heat_coolant_W"].to_numpy()
    eta = (ua_total - ce * i) / c
    np.testing.assert_allclose(ts["eta_per_s"], eta, rtol=1e-12, atol=1e-18)
    tau = (rate + c * eta * temp) / c
    for j in range(t.size - 1):
        mean_t = ref.mean_temperature_over_step(temp[j], tau[j], eta[j], dt[j])
        # affine terms at the mean temperature: entropic + C_e i dT, ambient + UA_total dT
        shift = mean_t - temp[j]
        integral = (rate[j] + (ce * i[j] - ua_total[j]) * shift) * dt[j]
        scale = (abs(ohmic[j]) + abs(entropic[j]) + abs(to_ambient[j]) + abs(btms[j]) + 1) * dt[j]
        assert c * (temp[j + 1] - temp[j]) == pytest.approx(integral, abs=1e-9 * scale), j
    assert result.summary["temperature_max_C"] == pytest.approx(temp.max())


def test_heat_terms_sum_to_heat_capacity_times_dT_euler():
    """Explicit Euler (Eq. 17): C (T_{j+1} - T_j) = dt * (sum of the heat columns at T_j)."""
    _, ts = btms_run("euler")
    c = BTMS["thermal.heat_capacity_J_K"]
    rate = (
        ts["heat_ohmic_W"]
        + ts["heat_entropic_W"]
        - ts["heat_to_ambient_W"]
        + ts["heat_btms_W"]
        + ts["heat_coolant_W"]
    ).to_numpy()
    d_temp = np.diff(ts["temperature_C"].to_numpy())
    dt = np.diff(ts["time_s"].to_numpy())
    np.testing.assert_allclose(c * d_temp, rate[:-1] * dt, rtol=1e-9, atol=1e-6)


def test_heat_columns_from_their_definitions():
    """Each heat column from the current, temperature and ambient columns (Eq. 2, 3)."""
    _, ts = btms_run("exact")
    v = BTMS
    i, temp = ts["current_A"].to_numpy(), ts["temperature_C"].to_numpy()
    np.testing.assert_allclose(ts["heat_ohmic_W"], v["thermal.resistance_ohm"] * i**2, rtol=1e-14)
    np.testing.assert_allclose(
        ts["heat_entropic_W"], v["thermal.entropic_V_K"] * i * (temp + KELVIN), rtol=1e-13
    )
    np.testing.assert_allclose(
        ts["heat_to_ambient_W"],
        v["thermal.conductance_W_K"] * (temp - ts["ambient_C"].to_numpy())
        + v["thermal.heat_offset_W"],
        rtol=1e-13,
    )
    mode = ts["btms_mode"].to_numpy()
    expected_btms = np.select(
        [mode == 1, mode == 2], [v["btms.heating_power_W"], -v["btms.cooling_power_W"]], 0.0
    )
    np.testing.assert_array_equal(ts["heat_btms_W"], expected_btms)
    expected_elec = np.select(
        [mode == 1, mode == 2],
        [v["btms.heating_power_W"] / 0.9, v["btms.cooling_power_W"] / 2.5],
        0.0,
    )
    np.testing.assert_allclose(ts["btms_power_W"], expected_elec, rtol=1e-14)


@pytest.mark.parametrize("integrator", ["exact", "euler"])
def test_energy_charge_soc_distance_are_the_sums_of_their_rates(integrator):
    """Eq. 18-21 on the output columns: E = sum U i dt, Ah = sum i dt, SOC drop = 100 Ah/cap."""
    values = BASE | {"battery.resistance_ohm": 0.1, "battery.voltage_curve": CURVE_DICT}
    drive = city(seed=3)
    cycle = Cycle(**{k: v for k, v in drive.items() if k != "name"})
    result = simulate(cycle, package_params(values), t0_C=20, soc0_pct=88, integrator=integrator)
    ts = result.timeseries
    t = ts["time_s"].to_numpy()
    dt = np.diff(t)
    i, u = ts["current_A"].to_numpy(), ts["voltage_V"].to_numpy()
    np.testing.assert_allclose(ts["power_W"], u * i, rtol=1e-14)
    np.testing.assert_allclose(u, ts["ocv_V"] - 0.1 * i, rtol=1e-13)
    charge = np.concatenate([[0.0], np.cumsum(i[:-1] * dt) / 3600.0])
    energy = np.concatenate([[0.0], np.cumsum(u[:-1] * i[:-1] * dt) / 3600.0])
    distance = np.concatenate([[0.0], np.cumsum(ts["speed_mps"].to_numpy()[:-1] * dt) / 1000.0])
    np.testing.assert_allclose(ts["charge_Ah"], charge, rtol=1e-10, atol=1e-10)
    np.testing.assert_allclose(ts["energy_Wh"], energy, rtol=1e-10, atol=1e-8)
    np.testing.assert_allclose(ts["distance_km"], distance, rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(88.0 - ts["soc_pct"], 100.0 * charge / 56.0, rtol=1e-10, atol=1e-9)
    s = result.summary
    assert s["energy_kWh"] == pytest.approx(energy[-1] / 1000.0, rel=1e-10)
    assert s["charge_Ah"] == pytest.approx(charge[-1], rel=1e-10)
    assert s["distance_km"] == pytest.approx(distance[-1], rel=1e-12)
    # the acceleration column is the backward difference (Eq. 15) and the force is Eq. 9
    v = ts["speed_mps"].to_numpy()
    np.testing.assert_allclose(ts["accel_mps2"], np.concatenate([[0.0], np.diff(v) / dt]))
    force = [
        ref.force_N(values, sp, a, g, w)
        for sp, a, g, w in zip(v, ts["accel_mps2"], drive["grade"], drive["wind_mps"], strict=True)
    ]
    np.testing.assert_allclose(ts["force_N"], force, rtol=1e-12, atol=1e-9)


# --- closed forms (Eq. 14) and convergence order -------------------------------------------
def eq14_decimal(t, t0, tau, eta):
    """Eq. 14, ``tau/eta + (T0 - tau/eta) exp(-eta t)`` in 50 digits (T0 + tau t at eta = 0)."""
    with localcontext() as ctx:
        ctx.prec = 50
        ta, et, tt, t0d = Decimal(tau), Decimal(eta), Decimal(t), Decimal(t0)
        if et == 0:
            return float(t0d + ta * tt)
        steady = ta / et
        return float(steady + (t0d - steady) * (-et * tt).exp())


def constant_current_run(current, values, dt_list, integrator="exact", t0=20.0):
    t = np.concatenate([[0.0], np.cumsum(dt_list)])
    cycle = Cycle(t, np.zeros_like(t), current_A=np.full(t.size, float(current)))
    v = BASE | {"battery.capacity_Ah": 1e7} | values
    result = simulate(
        cycle, package_params(v), t0_C=t0, soc0_pct=50.0, integrator=integrator,
        drive_from="current",
    )  # fmt: skip
    th = {k.split(".")[1]: v[k] for k in v if k.startswith("thermal.")}
    tau = (
        th["resistance_ohm"] * current**2 + th["entropic_V_K"] * KELVIN * current
        + th["conductance_W_K"] * th["ambient_C"] - th["heat_offset_W"]
    ) / th["heat_capacity_J_K"]  # fmt: skip
    eta = (th["conductance_W_K"] - th["entropic_V_K"] * current) / th["heat_capacity_J_K"]
    return t, result.timeseries["temperature_C"].to_numpy(), tau, eta


@pytest.mark.parametrize(
    ("conductance", "entropic", "current"),
    [(10.0, -0.012, 80.0), (5000.0, 0.0, 30.0), (1e-3, 0.0, 10.0), (10.0, 0.5, 20.0), (5, 1, 60)],
)
def test_exact_step_equals_eq14_for_any_step_length(conductance, entropic, current):
    """At constant current the exact step is Eq. 14 at every sample whatever dt is:
    steps from 1 ms to 3 h, |eta*dt| from 1e-11 to 75, eta positive, zero and negative."""
    dts = np.array([1e-3, 0.5, 3600.0, 7.0, 10800.0, 0.02, 600.0, 1e-2, 1.0, 60.0] * 3)
    values = {"thermal.conductance_W_K": conductance, "thermal.entropic_V_K": entropic}
    t, temp, tau, eta = constant_current_run(current, values, dts)
    if entropic == 0.5:
        assert eta == 0.0  # UA = C_entrop i exactly: the eta -> 0 limit
    expected = np.array([eq14_decimal(x, 20.0, tau, eta) for x in t])
    # a run-away pack (eta < 0) ends where the finite-and-physical guard stops it: the next
    # sample of the closed form is beyond the guard's limit, the rows before equal Eq. 14
    n = temp.size
    if n < t.size:
        assert expected[n] > 1000.0 and np.all(expected[:n] <= 1000.0), (n, expected[n])
    np.testing.assert_allclose(
        temp, expected[:n], rtol=1e-11, atol=1e-11 * np.abs(expected[:n]).max()
    )


def test_euler_converges_to_eq14_at_first_order():
    """Halving dt halves the error of explicit Euler (order 1); the exact step has none."""
    values = {"thermal.conductance_W_K": 400.0, "thermal.entropic_V_K": -0.01}
    horizon = 1200.0
    errors = []
    for n in (10, 20, 40, 80, 160):
        t, temp, tau, eta = constant_current_run(
            120.0, values, np.full(n, horizon / n), integrator="euler"
        )
        errors.append(abs(temp[-1] - eq14_decimal(horizon, 20.0, tau, eta)))
    ratios = [a / b for a, b in zip(errors, errors[1:], strict=False)]
    assert all(1.8 < r < 2.2 for r in ratios), ratios
    _, temp, tau, eta = constant_current_run(120.0, values, np.full(10, horizon / 10))
    assert temp[-1] == pytest.approx(eq14_decimal(horizon, 20.0, tau, eta), rel=1e-13)


# --- the documented NumPy model functions against the reference ------------------------------
X_GRID = np.concatenate(
    [-np.geomspace(1e-12, 50, 60), [0.0], np.geomspace(1e-12, 50, 60), [1e-6, 0.05, 0.0126, 3.6]]
)


def test_thermal_exact_step_and_eq14_over_the_whole_range():
    """thermal.exact_step / temperature_constant_current at |eta*dt| from 1e-12 to 50."""
    rng = np.random.default_rng(0)
    dt = rng.uniform(1.0, 3600.0, X_GRID.size)
    eta = X_GRID / dt
    tau = rng.uniform(-0.05, 0.05, X_GRID.size)
    previous = rng.uniform(-20, 60, X_GRID.size)
    got = thermal.exact_step(previous, tau, eta, dt)
    expected = [ref.exact_step(*args) for args in zip(previous, tau, eta, dt, strict=True)]
    np.testing.assert_allclose(got, expected, rtol=1e-13, atol=1e-12)
    closed = thermal.temperature_constant_current(dt, 15.0, tau[5], eta[5])
    expected = [eq14_decimal(x, 15.0, tau[5], eta[5]) for x in dt]
    np.testing.assert_allclose(closed, expected, rtol=1e-13)
    for k in range(X_GRID.size):
        got_k = thermal.temperature_constant_current(dt[k], previous[k], tau[k], eta[k])
        assert got_k == pytest.approx(ref.exact_step(previous[k], tau[k], eta[k], dt[k]), 1e-13)
    euler = thermal.euler_step(previous, tau, eta, dt)
    np.testing.assert_allclose(euler, previous + (tau - eta * previous) * dt, rtol=1e-15)


def test_engine_phi_over_the_whole_range():
    """phi(x) = (e^x - 1)/x of the engine's step (also the identification kernel's)."""
    from evtherm.engine.step import phi

    for x in X_GRID:
        with localcontext() as ctx:
            ctx.prec = 50
            d = Decimal(float(x))
            exact = 1.0 if d == 0 else float((d.exp() - 1) / d)
        assert phi(float(x)) == pytest.approx(exact, rel=2e-15), x


def test_thermal_coefficients_terms_and_equilibrium():
    rng = np.random.default_rng(1)
    i = rng.uniform(-300, 300, 50)
    temp = rng.uniform(-30, 60, 50)
    amb = rng.uniform(-30, 45, 50)
    r, ce, ua, q0, c, qb = 0.09, -0.012, 25.0, 40.0, 2e5, 300.0
    tau, eta = thermal.heat_coefficients(i, r, ce, ua, amb, q0, c, qb)
    np.testing.assert_allclose(tau, (r * i**2 + ce * 273 * i + ua * amb - q0 + qb) / c)
    np.testing.assert_allclose(eta, (ua - ce * i) / c)
    terms = thermal.heat_terms_W(i, temp, r, ce, ua, amb, q0)
    np.testing.assert_allclose(terms["heat_ohmic_W"], r * i**2)
    np.testing.assert_allclose(terms["heat_entropic_W"], ce * i * (temp + 273.0))
    np.testing.assert_allclose(terms["heat_to_ambient_W"], ua * (temp - amb) + q0)
    rate = terms["heat_ohmic_W"] + terms["heat_entropic_W"] - terms["heat_to_ambient_W"] + qb
    np.testing.assert_allclose(rate, c * (tau - eta * temp), rtol=1e-9, atol=1e-9)
    eq = thermal.equilibrium_temperature_C(tau, eta)
    np.testing.assert_allclose(eq, tau / eta, rtol=1e-14)
    assert thermal.equilibrium_temperature_C(1e-3, 0.0) == math.inf
    assert thermal.equilibrium_temperature_C(-1e-3, 0.0) == -math.inf


def test_vehicle_forces_against_the_reference():
    rng = np.random.default_rng(2)
    n = 200
    speed = np.where(rng.random(n) < 0.2, 0.0, rng.uniform(0, 45, n))
    accel = rng.uniform(-4, 4, n)
    grade = rng.uniform(-0.3, 0.3, n)
    wind = rng.uniform(-30, 30, n)
    p = BASE
    got = vehicle.traction_force(
        speed, accel, p["vehicle.mass_kg"], p["vehicle.rotating_mass_factor"],
        p["vehicle.rolling_resistance"], p["vehicle.drag_coefficient"],
        p["vehicle.frontal_area_m2"], p["vehicle.air_density_kg_m3"], p["vehicle.gravity_m_s2"],
        grade, wind,
    )  # fmt: skip
    expected = [ref.force_N(p, *a) for a in zip(speed, accel, grade, wind, strict=True)]
    np.testing.assert_allclose(got, expected, rtol=1e-12, atol=1e-9)
    rl = p | {
        "vehicle.road_load_A_N": 130.0, "vehicle.road_load_B_N_per_mps": 1.9,
        "vehicle.road_load_C_N_per_mps2": 0.42,
    }  # fmt: skip
    got = vehicle.road_load_force(
        speed, accel, p["vehicle.mass_kg"], p["vehicle.rotating_mass_factor"], 130.0, 1.9, 0.42,
        p["vehicle.gravity_m_s2"], grade, wind,
    )  # fmt: skip
    expected = [ref.force_N(rl, *a) for a in zip(speed, accel, grade, wind, strict=True)]
    np.testing.assert_allclose(got, expected, rtol=1e-12, atol=1e-9)
    t = np.cumsum(rng.uniform(0.1, 3, n))
    a = vehicle.acceleration_backward(t, speed)
    assert a[0] == 0.0
    for j in range(1, n):
        assert a[j] == pytest.approx((speed[j] - speed[j - 1]) / (t[j] - t[j - 1]), rel=1e-14)


def test_powertrain_and_battery_current_against_the_reference():
    rng = np.random.default_rng(3)
    n = 300
    force = rng.uniform(-6000, 6000, n)
    speed = rng.uniform(0, 40, n)
    u = rng.uniform(250, 420, n)
    i0 = rng.uniform(0, 20, n)
    got = powertrain.battery_current(force, speed, u, i0, 0.88, 1.12)
    eps = np.where(force > 0, 0.88, 1.12)
    np.testing.assert_allclose(got, i0 + speed * force / eps / u, rtol=1e-13)
    np.testing.assert_allclose(
        powertrain.electrical_traction_power_W(force, speed, 0.88, 1.12), speed * force / eps
    )
    # the coupled root: both signs of power, feasible and not
    r = rng.uniform(0.0, 0.5, n)
    power = rng.uniform(-3e5, 3e5, n)
    got = battery.current_for_power_A(power, u, r)
    for k in range(n):
        i_ref, feasible = ref.current_for_demand(u[k], r[k], 0.0, power[k])
        if feasible:
            assert got[k] == pytest.approx(i_ref, rel=1e-11, abs=1e-9)
        else:
            assert math.isnan(got[k])
    assert np.isnan(got).any() and (got < 0).any() and (got > 0).any()
    np.testing.assert_allclose(
        battery.max_deliverable_power_W(u, r), np.where(r > 0, u * u / (4 * r), np.inf)
    )
    curve = battery.ConstantVoltage(360.0)
    np.testing.assert_allclose(battery.terminal_voltage_V(curve, 50.0, power / 360, r),
                               360.0 - r * power / 360)  # fmt: skip
    charge = rng.uniform(-20, 60, n)
    np.testing.assert_allclose(
        battery.state_of_charge_pct(97.0, charge, 56.0), 97.0 - 100.0 * charge / 56.0
    )


@pytest.mark.parametrize("share", [0.95, 1.05])
def test_the_feasible_power_is_that_of_the_voltage_left_after_the_auxiliary_current(share):
    """With an auxiliary current ``i_0`` the pack delivers at most ``(U - R i_0)^2/(4R)`` on
    top of it, not ``U^2/(4R)``: a demand just above the first (below the second) is
    infeasible, one just below it draws ``i_0 + (U_eff - sqrt(U_eff^2 - 4RP))/(2R)``. At
    standstill the demand is the drive's ``aux_power_W`` alone."""
    from evtherm.errors import InfeasibleError

    u, r, i0 = 360.0, 1.0, 100.0
    u_eff = u - r * i0  # 260 V
    p_max = u_eff**2 / (4.0 * r)  # 16.9 kW, against U^2/(4R) = 32.4 kW
    demand = share * p_max
    params = package_params(BASE | {"battery.resistance_ohm": r, "battery.voltage_V": u,
                                    "powertrain.aux_current_A": i0})  # fmt: skip
    t = np.arange(0.0, 5.0)
    cyc = Cycle(t, np.zeros(t.size), name="parked", aux_power_W=np.full(t.size, demand))
    if share > 1.0:
        with pytest.raises(InfeasibleError, match="exceeds"):
            simulate(cyc, params)
        clipped = simulate(cyc, params, on_infeasible="clip")
        assert clipped.timeseries["current_A"].iloc[0] == pytest.approx(i0 + u_eff / (2 * r))
    else:
        current = simulate(cyc, params).timeseries["current_A"].to_numpy()
        x = (u_eff - math.sqrt(u_eff**2 - 4.0 * r * demand)) / (2.0 * r)
        np.testing.assert_allclose(current, i0 + x, rtol=1e-12)


def test_voltage_curves_against_their_formulas_beyond_both_ends():
    curve = battery.ScaledSOCCurve(CURVE_K, CURVE_EPS)
    soc = np.linspace(-30, 130, 321)
    expected = [ref.scaled_soc_voltage(CURVE_K, CURVE_EPS, s) for s in soc]
    np.testing.assert_allclose(curve.open_circuit_V(soc), expected, rtol=1e-13)
    assert curve.open_circuit_V(-5.0) == pytest.approx(315.0154924470844, rel=1e-12)
    assert curve.open_circuit_V(0.0) == curve.open_circuit_V(-5.0)
    assert curve.open_circuit_V(100.0) == curve.open_circuit_V(120.0)
    knots = [0.0, 10.0, 50.0, 90.0, 100.0]
    volts = [300.0, 335.0, 360.0, 385.0, 398.0]
    table = battery.TableCurve(knots, volts)
    np.testing.assert_allclose(table.open_circuit_V(knots), volts, rtol=1e-14)
    np.testing.assert_allclose(table.open_circuit_V([-10.0, -1e-9, 100.5, 300]),
                               [300.0, 300.0, 398.0, 398.0], rtol=1e-12)  # fmt: skip
    inner = table.open_circuit_V(np.linspace(0, 100, 101))
    assert np.all(np.diff(inner) >= 0)  # PCHIP keeps the knots' monotonicity
    grid, tab = curve.table(1001)
    np.testing.assert_allclose(grid, np.linspace(0, 100, 1001))
    np.testing.assert_allclose(tab, ref.Ocv(("scaled-soc", CURVE_K, CURVE_EPS)).table, rtol=1e-13)

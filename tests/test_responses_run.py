"""Issue 11's responses in whole runs, against closed forms and an independent ODE solution.

Each test builds the drive by code and checks a quantity derived without evtherm's own step:
the cut-off SOC from the terminal-voltage equation, the exact current of a loss polynomial,
the drag of the air density, the SOC of a downhill from full, the convergence order of the
frozen-coefficient coupling against scipy's ODE solver.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from evtherm import simulate
from evtherm.cycles import Cycle
from modelsets import base_params

HALF_CDA_RHO = None


def _constant(kmh: float, duration_s: float, dt_s: float = 1.0, **channels) -> Cycle:
    t = np.arange(0.0, duration_s + 1e-9, dt_s)
    v = np.full(t.size, kmh / 3.6)
    return Cycle(t, v, name=f"constant {kmh:g}", **{k: np.full(t.size, x) for k, x in
                                                    channels.items()})  # fmt: skip


def _flat(values=None):
    """A constant-voltage pack, no auxiliary current, no heat offset: clean closed forms."""
    v = {"powertrain.aux_current_A": 0.0, "thermal.heat_offset_W": 0.0}
    v.update(values or {})
    return base_params().with_values(v)


# -- all off ------------------------------------------------------------------------------
def test_every_term_at_its_off_value_changes_nothing():
    p = base_params()
    off = p.with_values({
        "vehicle.air_density_from_ambient": 0.0, "powertrain.loss_noload_W": 0.0,
        "powertrain.accessory_power_W": 0.0, "battery.activation_energy_J_mol": 0.0,
        "battery.ocv_temperature_shift": 0.0, "battery.cutoff_voltage_V": 0.0,
        "battery.charge_power_limit_W": 0.0, "battery.discharge_power_limit_W": 0.0,
        "battery.reference_temperature_C": 5.0, "vehicle.elevation_m": 2000.0,
        "battery.resistance_soc_factor": {"soc_pct": [], "factor": []},
    })  # fmt: skip
    a = simulate("sinusoid", p, ambient_C=-10.0)
    b = simulate("sinusoid", off, ambient_C=-10.0)
    for col in ("current_A", "voltage_V", "temperature_C", "soc_pct"):
        assert np.array_equal(a.timeseries[col], b.timeseries[col])
    # a resistance-SOC table at 1 everywhere switches the responsive row on, and changes nothing
    unity = p.with_values({"battery.resistance_ohm": 0.1, "battery.resistance_soc_factor": {
        "soc_pct": [0.0, 35.0, 100.0], "factor": [1.0, 1.0, 1.0]}})  # fmt: skip
    plain = simulate("sinusoid", unity.with_values({"battery.resistance_soc_factor": None}),
                     ambient_C=-10.0)  # fmt: skip
    c = simulate("sinusoid", unity, ambient_C=-10.0)
    for col in ("current_A", "voltage_V", "temperature_C", "soc_pct", "resistance_ohm"):
        np.testing.assert_allclose(c.timeseries[col], plain.timeseries[col], rtol=1e-12,
                                   atol=1e-12, err_msg=col)  # fmt: skip
    assert (b.timeseries["regen_limited"] == 0).all() and (b.timeseries["trace_miss"] == 0).all()
    assert b.summary["trace_miss_s"] == 0.0


# -- losses and accessories: the current of a constant-speed drive by hand ------------------
def test_losses_and_accessory_give_the_hand_current():
    c0, c1, c2, acc = 400.0, 0.03, 2e-6, 300.0
    p = _flat({"powertrain.loss_noload_W": c0, "powertrain.loss_linear": c1,
               "powertrain.loss_quadratic_per_W": c2, "powertrain.accessory_power_W": acc,
               "battery.resistance_ohm": 0.1})  # fmt: skip
    res = simulate(_constant(90.0, 60.0), p)
    ts = res.timeseries
    v = 90.0 / 3.6
    force = float(ts["force_N"].iloc[5])
    wheel = force * v
    demand = wheel / p.powertrain.efficiency_drive + c0 + c1 * wheel + c2 * wheel**2 + acc
    u = 360.0
    i_hand = (u - math.sqrt(u * u - 4 * 0.1 * demand)) / (2 * 0.1)  # (U - R i) i = P
    assert ts["current_A"].iloc[5] == pytest.approx(i_hand, rel=1e-12)


# -- air density from the ambient ----------------------------------------------------------
def test_drag_follows_the_air_density_of_the_ambient_and_elevation():
    p = _flat({"vehicle.air_density_from_ambient": 1.0})
    v = p.vehicle
    for ambient, elevation in ((-5.0, 0.0), (25.0, 0.0), (10.0, 1600.0)):
        cyc = _constant(100.0, 30.0, elevation_m=elevation)
        ts = simulate(cyc, p, ambient_C=ambient).timeseries
        pressure = 101325.0 * (1 - 2.25577e-5 * elevation) ** 5.25588
        rho = pressure / (287.05 * (ambient + 273.0))
        assert ts["air_density_kg_m3"].iloc[3] == pytest.approx(rho, rel=1e-13)
        speed = 100.0 / 3.6
        if v.uses_road_load:
            hand = (
                v.road_load_A_N
                + v.road_load_B_N_per_mps * speed
                + v.road_load_C_N_per_mps2 * rho / v.air_density_kg_m3 * speed**2
            )
        else:
            hand = (
                v.mass_kg * v.gravity_m_s2 * v.rolling_resistance
                + 0.5 * v.drag_coefficient * v.frontal_area_m2 * rho * speed**2
            )
        assert ts["force_N"].iloc[3] == pytest.approx(hand, rel=1e-12)
    cold = simulate(_constant(100.0, 600.0), p, ambient_C=-5.0).summary
    warm = simulate(_constant(100.0, 600.0), p, ambient_C=25.0).summary
    assert cold["energy_kWh"] > warm["energy_kWh"]


# -- Arrhenius: the resistance column and the hand current ---------------------------------
def test_resistance_column_is_the_arrhenius_value_at_the_row_temperature():
    ea = 35000.0
    p = _flat({"battery.resistance_ohm": 0.1, "battery.activation_energy_J_mol": ea})
    ts = simulate(_constant(80.0, 600.0), p, ambient_C=0.0, t0_C=0.0).timeseries
    temp = ts["temperature_C"].to_numpy()
    hand = 0.1 * np.exp(ea / 8.314 * (1 / (temp + 273.0) - 1 / 298.0))
    np.testing.assert_allclose(ts["resistance_ohm"], hand, rtol=1e-13)
    # the ohmic heat uses the same factor on the thermal resistance
    np.testing.assert_allclose(ts["heat_ohmic_W"], 0.08 * hand / 0.1 * ts["current_A"] ** 2,
                               rtol=1e-12)  # fmt: skip


# -- cut-off voltage: the SOC where U_oc(SOC) - R*i = U_cut, solved by hand ------------------
def test_cutoff_ends_the_drive_at_the_hand_soc():
    # linear curve U_oc = 300 + 1.0*SOC; constant power P: at the cut-off U_cut*i = P
    curve = {"type": "table", "soc_pct": [0.0, 100.0], "voltage_V": [300.0, 400.0]}
    r, u_cut = 0.15, 320.0
    p = _flat({"battery.voltage_curve": curve, "battery.resistance_ohm": r,
               "battery.cutoff_voltage_V": u_cut, "thermal.resistance_ohm": 0.0})  # fmt: skip
    res = simulate(_constant(110.0, 20000.0), p, soc0_pct=95.0)
    ts = res.timeseries
    power = float((ts["voltage_V"] * ts["current_A"]).iloc[10])  # the constant demand
    soc_star = (u_cut + r * power / u_cut - 300.0) / 1.0
    assert res.summary["range_basis"] == "voltage_cutoff"
    assert res.status == "voltage-cutoff"
    last = ts.iloc[-1]
    assert last["voltage_V"] < u_cut <= ts["voltage_V"].iloc[-2]
    step_soc = ts["soc_pct"].iloc[-2] - ts["soc_pct"].iloc[-1]
    assert abs(last["soc_pct"] - soc_star) <= step_soc
    assert res.summary["range_km"] == pytest.approx(last["distance_km"], rel=1e-12)
    assert any("cut-off" in w for w in res.warnings)


def test_a_cold_pack_reaches_the_cutoff_sooner():
    curve = {"type": "table", "soc_pct": [0.0, 100.0], "voltage_V": [300.0, 400.0]}
    p = _flat({"battery.voltage_curve": curve, "battery.resistance_ohm": 0.1,
               "battery.cutoff_voltage_V": 320.0, "battery.activation_energy_J_mol": 40000.0,
               "thermal.resistance_ohm": 0.0})  # fmt: skip
    ranges = [simulate(_constant(110.0, 20000.0), p, ambient_C=a, t0_C=a).summary["range_km"]
              for a in (-15.0, 5.0, 25.0)]  # fmt: skip
    assert ranges[0] < ranges[1] < ranges[2]


# -- BMS limits: downhill from full, and a trace the car cannot follow ----------------------
def test_downhill_from_full_never_lifts_the_soc_above_100_and_says_regen_was_limited():
    p = base_params().with_values({"battery.charge_power_limit_W": 50000.0})
    cyc = _constant(60.0, 1800.0, grade=-0.08)
    res = simulate(cyc, p, soc0_pct=100.0)
    ts = res.timeseries
    assert ts["soc_pct"].max() <= 100.0
    assert ts["regen_limited"].sum() > 0.9 * len(ts)
    assert res.summary["regen_limited_s"] > 0.9 * 1800.0
    assert any("regen" in w and "friction" in w for w in res.warnings)
    # the same drive without the limit: the SOC rises past 100 % (as in the paper) and says so
    free = simulate(cyc, base_params(), soc0_pct=100.0)
    assert free.timeseries["soc_pct"].max() > 100.0
    assert any("above 100" in w for w in free.warnings)


def test_trace_miss_is_flagged_with_its_time_span():
    # 0 -> 100 km/h in 5 s asks far more than a 30 kW discharge limit gives
    t = np.arange(0.0, 60.0)
    v = np.minimum(t / 5.0, 1.0) * 100 / 3.6
    p = base_params().with_values({"battery.discharge_power_limit_W": 30000.0})
    res = simulate(Cycle(t, v, name="launch"), p)
    ts = res.timeseries
    miss = ts["trace_miss"].to_numpy() == 1
    assert miss[1:6].all() and not miss[0] and not miss[-1]
    dt = np.diff(ts["time_s"].to_numpy(), append=np.nan)
    assert res.summary["trace_miss_s"] == pytest.approx(np.nansum(dt[miss]), abs=1e-12)
    power = (ts["voltage_V"] * ts["current_A"]).to_numpy()
    assert power[miss].max() == pytest.approx(30000.0, rel=1e-9)
    warning = next(w for w in res.warnings if "cannot follow" in w)
    assert "t = 1" in warning


# -- numerics: first order in the coupling, against an independent ODE solution ------------
def test_halving_dt_halves_the_error_of_the_coupled_step():
    from scipy.integrate import solve_ivp

    r_ref, r_heat_ref, ea, ua, cap_j, ah = 0.12, 0.25, 45000.0, 15.0, 60000.0, 56.0
    amb, u_oc, duration = -10.0, 360.0, 1200.0
    p = _flat({"battery.resistance_ohm": r_ref, "battery.activation_energy_J_mol": ea,
               "thermal.resistance_ohm": r_heat_ref, "thermal.conductance_W_K": ua,
               "thermal.heat_capacity_J_K": cap_j, "thermal.entropic_V_K": 0.0,
               "powertrain.efficiency_drive": 1.0})  # fmt: skip
    v = 120 / 3.6
    probe = simulate(_constant(120.0, 10.0), p, ambient_C=amb, t0_C=amb).timeseries
    power = float(probe["force_N"].iloc[3]) * v  # the constant demand (efficiency 1, no loss)

    def rhs(_t, y):
        f = math.exp(ea / 8.314 * (1 / (y[0] + 273.0) - 1 / 298.0))
        r = r_ref * f
        i = (u_oc - math.sqrt(u_oc * u_oc - 4 * r * power)) / (2 * r)
        heat = r_heat_ref * f * i * i - ua * (y[0] - amb)
        return [heat / cap_j, -100 * i / (3600 * ah)]

    ode = solve_ivp(rhs, (0.0, duration), [amb, 97.0], method="LSODA", rtol=1e-12, atol=1e-12)
    t_ref, soc_ref = ode.y[0, -1], ode.y[1, -1]
    errors = []
    for dt in (40.0, 20.0, 10.0, 5.0):
        ts = simulate(_constant(120.0, duration, dt), p, ambient_C=amb, t0_C=amb,
                      soc0_pct=97.0).timeseries  # fmt: skip
        errors.append((abs(ts["temperature_C"].iloc[-1] - t_ref),
                       abs(ts["soc_pct"].iloc[-1] - soc_ref)))  # fmt: skip
    assert t_ref - amb > 5.0  # the coupling matters: the pack warms and R falls
    for k in range(len(errors) - 1):
        for q in range(2):
            ratio = errors[k][q] / errors[k + 1][q]
            assert 1.8 < ratio < 2.2, (k, q, errors)


def test_halving_dt_halves_the_error_with_the_resistance_against_soc():
    """R(T, SOC) = R_ref f_T(T) f_SOC(SOC), both factors held from each step's start: first
    order in dt against scipy's ODE solution of the coupled temperature and SOC (the table's
    line written out by hand, tests/reference_responses.py)."""
    from scipy.integrate import solve_ivp

    import reference_responses as ref

    r_ref, r_heat_ref, ea, ua, cap_j, ah = 0.12, 0.25, 30000.0, 15.0, 60000.0, 56.0
    amb, u_oc, duration = 0.0, 360.0, 1200.0
    table = {"soc_pct": [60.0, 85.0, 100.0], "factor": [2.2, 1.5, 1.0]}
    p = _flat(
        {
            "battery.resistance_ohm": r_ref,
            "battery.activation_energy_J_mol": ea,
            "thermal.resistance_ohm": r_heat_ref,
            "thermal.conductance_W_K": ua,
            "thermal.heat_capacity_J_K": cap_j,
            "thermal.entropic_V_K": 0.0,
            "powertrain.efficiency_drive": 1.0,
            "battery.resistance_soc_factor": table,
        }
    )
    v = 120 / 3.6
    probe = simulate(_constant(120.0, 10.0), p, ambient_C=amb, t0_C=amb).timeseries
    power = float(probe["force_N"].iloc[3]) * v

    def rhs(_t, y):
        f = ref.arrhenius(y[0], ea, 25.0) * ref.soc_factor(y[1], table["soc_pct"],
                                                           table["factor"])  # fmt: skip
        r = r_ref * f
        i = (u_oc - math.sqrt(u_oc * u_oc - 4 * r * power)) / (2 * r)
        heat = r_heat_ref * f * i * i - ua * (y[0] - amb)
        return [heat / cap_j, -100 * i / (3600 * ah)]

    ode = solve_ivp(rhs, (0.0, duration), [amb, 97.0], method="LSODA", rtol=1e-12, atol=1e-12,
                    max_step=2.0)  # fmt: skip
    t_ref, soc_ref = ode.y[0, -1], ode.y[1, -1]
    assert soc_ref < 80.0  # the run crosses the 85 % point
    errors = []
    for dt in (40.0, 20.0, 10.0, 5.0):
        ts = simulate(_constant(120.0, duration, dt), p, ambient_C=amb, t0_C=amb,
                      soc0_pct=97.0).timeseries  # fmt: skip
        errors.append((abs(ts["temperature_C"].iloc[-1] - t_ref),
                       abs(ts["soc_pct"].iloc[-1] - soc_ref)))  # fmt: skip
    for k in range(len(errors) - 1):
        for q in range(2):
            ratio = errors[k][q] / errors[k + 1][q]
            assert 1.7 < ratio < 2.3, (k, q, errors)


def test_batch_summary_agrees_with_simulate_with_every_term_on():
    from evtherm import simulate_batch
    from test_batch_lanes import RESPONSES

    p = base_params().with_values(RESPONSES)
    t = np.arange(0.0, 4000.0)
    v = 20.0 + 8.0 * np.sin(t / 60.0)
    cyc = Cycle(t, v, name="rolling", grade=0.06 * np.sin(t / 300.0),
                elevation_m=500.0 + 200.0 * np.sin(t / 900.0))  # fmt: skip
    ref = simulate(cyc, p, ambient_C=-8.0, t0_C=-8.0, soc0_pct=99.0)
    for layout in ("lanes", "runs"):
        from evtherm.batch import _run, pack_drives, pack_params

        batch = _run(pack_params([p]).take(np.zeros(3, dtype=np.int64)), pack_drives([cyc]),
                     ambient_C=-8.0, t0_C=-8.0, soc0_pct=99.0, layout=layout)  # fmt: skip
        row = batch.summary.iloc[0]
        for key in ("range_km", "distance_km", "energy_kWh", "trace_miss_s", "regen_limited_s",
                    "soc_final_pct", "temperature_final_C"):  # fmt: skip
            assert row[key] == pytest.approx(ref.summary[key], rel=1e-12, abs=1e-12), key
        assert row["range_basis"] == ref.summary["range_basis"]
    assert ref.summary["regen_limited_s"] > 0 and ref.summary["trace_miss_s"] >= 0
    full = simulate_batch([cyc], [p], outputs="full", ambient_C=-8.0, t0_C=-8.0, soc0_pct=99.0)
    np.testing.assert_allclose(full.histories["air_density_kg_m3"][0],
                               ref.timeseries["air_density_kg_m3"], rtol=1e-14)  # fmt: skip

"""Issue 11's responses against the plain-Python reference (tests/reference_responses.py).

Each step function (plain and compiled, as the kernels inline it) and each NumPy twin is held
to the reference over the whole range of its inputs, the boundaries of every piecewise
definition included (T at the warm and cold limits, SOC at 100 %, at the taper and at the floor,
zero spans, both signs of the wheel power, charging below the cut-off). Then whole runs with
each response switched on alone, and all together: every row's current, voltage, resistance,
air density and flags from the run's own state (T_j, SOC_j) by the reference, and every
temperature step by the reference's exact step (Eq. 16 in 50-digit arithmetic).
"""

from __future__ import annotations

import math

import numpy as np
import pytest

import reference_model as refm
import reference_responses as ref
from evtherm import bms, simulate
from evtherm.battery import (
    arrhenius_factor,
    open_circuit_voltage_at_temperature_V,
    soc_resistance_factor,
)
from evtherm.cycles import Cycle
from evtherm.engine import compile as engine_compile
from evtherm.engine import step
from evtherm.engine.layout import (
    LIMIT_NONE,
    LIMIT_REGEN,
    LIMIT_TRACE_MISS,
    N_CONSTANTS,
    pack_scalars,
    pack_vehicle,
)
from evtherm.params import load_params
from evtherm.powertrain import battery_power_W
from evtherm.vehicle import air_density_kg_m3, drive_air_density_kg_m3, pressure_at_elevation_Pa
from modelsets import base_params

RNG = np.random.default_rng(1711)
T_EDGES = [-40.0, -5.0, 0.0, 5.0, 15.0, 25.0, 60.0]


@pytest.fixture(params=["plain", "numba"], scope="module")
def term(request):
    if request.param == "plain":
        return lambda name: getattr(step, name)
    return engine_compile.compiled_step


def _close(a, b, rel=1e-13, abs_=1e-9):
    if math.isinf(b):
        return math.isinf(a) and (a > 0) == (b > 0)
    return a == pytest.approx(b, rel=rel, abs=abs_)


# -- functions of the step and their NumPy twins --------------------------------------------
def test_arrhenius_factor_step_and_twin(term):
    f = term("resistance_factor")
    for t in [*T_EDGES, *RNG.uniform(-40, 80, 60)]:
        for ea in (0.0, 20000.0, 45000.0, 100000.0):
            for t_ref in (25.0, 5.0, -10.0):
                want = ref.arrhenius(t, ea, t_ref)
                got = f(t, ea / 8.314, 1.0 / (t_ref + 273.0))
                assert got == pytest.approx(want, rel=4e-15), (t, ea, t_ref)
                twin = float(arrhenius_factor(t, ea, t_ref))
                assert twin == pytest.approx(want, rel=4e-15)
    # cold raises the resistance, and E_a = 0 is exactly 1
    assert f(0.0, 30000.0 / 8.314, 1.0 / 298.0) > 3.0
    assert f(-30.0, 0.0, 1.0 / 298.0) == 1.0


SOC_TABLES = [
    ([0.0, 100.0], [1.0, 1.0]),  # on, at 1 everywhere
    ([0.0, 100.0], [1.6, 0.9]),
    ([20.0, 60.0], [1.25, 1.0]),  # flat below 20 and above 60 %
    ([0.0, 9.0, 20.0, 35.0, 50.0, 65.0, 80.0, 90.0, 95.0, 97.0, 99.0, 100.0],
     [1.5, 1.2, 1.05, 1.0, 0.98, 0.97, 0.99, 1.04, 1.1, 1.2, 1.3, 1.45]),  # 12 points
    ([5.0, 5.5, 70.0], [3.0, 1.1, 0.8]),  # a steep first segment
]  # fmt: skip


def _constants(p):
    c = np.empty(N_CONSTANTS)
    step.run_constants(pack_scalars(p), pack_vehicle(p), c, 1, 0)
    return c


def test_soc_factor_step_and_twin(term):
    f = term("soc_factor")
    base = base_params()
    for soc_pts, fac_pts in SOC_TABLES:
        table = {"soc_pct": soc_pts, "factor": fac_pts}
        c = _constants(base.with_values({"battery.resistance_soc_factor": table}))
        socs = [*soc_pts, *(x - 1e-9 for x in soc_pts), *(x + 1e-9 for x in soc_pts),
                -5.0, 0.0, 100.0, 103.0, *RNG.uniform(-5, 105, 60)]  # fmt: skip
        for soc in socs:
            want = ref.soc_factor(soc, soc_pts, fac_pts)
            assert f(c, 1, 0, soc) == pytest.approx(want, rel=1e-14), (soc_pts, soc)
            twin = float(soc_resistance_factor(soc, soc_pts, fac_pts))
            assert twin == pytest.approx(want, rel=1e-14), (soc_pts, soc)
    # off (no table, or an empty one): exactly 1 at any SOC, in the step and the twin
    for off in (
        base,
        base.with_values({"battery.resistance_soc_factor": {"soc_pct": [], "factor": []}}),
    ):
        c = _constants(off)
        for soc in (-3.0, 0.0, 42.0, 100.0, 120.0):
            assert f(c, 1, 0, soc) == 1.0
            assert float(soc_resistance_factor(soc, *off.battery.resistance_soc())) == 1.0


def test_exp_small_against_math_exp(term):
    f = term("exp_small")
    for x in [*np.linspace(-40, 40, 321), *RNG.uniform(-1, 1, 100), 0.0, 1e-300]:
        assert f(x) == pytest.approx(math.exp(x), rel=3e-15), x


def test_ocv_shift_step_and_twin(term):
    f = term("ocv_at_temperature")
    for t in [*T_EDGES, *RNG.uniform(-40, 60, 30)]:
        for ce in (-0.05, 0.0, 0.0096):
            want = ref.ocv_at(360.0, t, ce, 25.0)
            assert f(360.0, t, -ce, 25.0) == pytest.approx(want, rel=1e-15, abs=1e-12)
            twin = float(open_circuit_voltage_at_temperature_V(360.0, t, ce, 25.0))
            assert twin == pytest.approx(want, rel=1e-15, abs=1e-12)
    # a positive C_entrop (reversible heat while discharging) lowers U_oc when warmer
    assert f(360.0, 35.0, -0.01, 25.0) < 360.0


def test_pressure_and_air_density_step_and_twin(term):
    fp, fr = term("pressure_at_elevation"), term("air_density")
    for h in (-400.0, 0.0, 800.0, 1609.0, 4000.0):
        assert fp(h) == pytest.approx(ref.pressure_Pa(h), rel=1e-14)
        assert float(pressure_at_elevation_Pa(h)) == pytest.approx(ref.pressure_Pa(h), rel=1e-14)
        for amb in (-30.0, -5.0, 0.0, 25.0, 45.0):
            want = ref.density(amb, h)
            assert fr(amb, ref.pressure_Pa(h)) == pytest.approx(want, rel=1e-14)
            assert float(air_density_kg_m3(amb, h)) == pytest.approx(want, rel=1e-14)
    # the twin of a drive: its elevation channel when given, else the vehicle's
    vehicle = (
        base_params()
        .with_values({"vehicle.air_density_from_ambient": 1.0, "vehicle.elevation_m": 1200.0})
        .vehicle
    )
    assert float(drive_air_density_kg_m3(vehicle, 10.0)) == pytest.approx(
        ref.density(10.0, 1200.0), rel=1e-14
    )
    channel = drive_air_density_kg_m3(vehicle, np.array([10.0, 10.0]), np.array([0.0, 3000.0]))
    assert channel[0] == pytest.approx(ref.density(10.0, 0.0), rel=1e-14)
    assert channel[1] == pytest.approx(ref.density(10.0, 3000.0), rel=1e-14)


def test_drive_power_both_signs_step_and_twin(term):
    f = term("drive_power")
    for force in (-3000.0, -10.0, 0.0, 10.0, 3000.0):
        for speed in (0.0, 5.0, 30.0):
            for c0, c1, c2 in ((0.0, 0.0, 0.0), (300.0, 0.0, 0.0), (0.0, 0.05, 0.0),
                               (0.0, 0.0, 2e-6), (250.0, 0.02, 1e-6)):  # fmt: skip
                want = ref.battery_power(force, speed, 0.9, 1.05, c0, c1, c2)
                got = f(force, speed, 1.0 / 0.9, 1.0 / 1.05, c0, c1, c2)
                assert got == pytest.approx(want, rel=1e-14, abs=1e-9)
                twin = float(battery_power_W(force, speed, 0.9, 1.05, c0, c1, c2))
                assert twin == pytest.approx(want, rel=1e-14, abs=1e-9)
    # the losses cut what braking returns, and add to what driving takes
    assert f(-1000.0, 20.0, 1.0, 1.0, 0.0, 0.05, 1e-6) > -20000.0
    assert f(1000.0, 20.0, 1.0, 1.0, 0.0, 0.05, 1e-6) > 20000.0


DERATINGS = [(-5.0, 15.0, 0.3), (0.0, 10.0, 0.0), (5.0, 5.0, 0.4), (10.0, 0.0, 0.2)]


def test_derating_step_and_twin(term):
    f = term("derating")
    for cold, warm, frac in DERATINGS:
        for t in [*T_EDGES, cold, warm, cold - 1e-9, warm - 1e-9, *RNG.uniform(-20, 30, 20)]:
            want = ref.derating(t, cold, warm, frac)
            assert f(t, cold, warm, frac) == pytest.approx(want, rel=1e-14, abs=1e-15), (t, cold)
            twin = float(bms.temperature_derating(t, cold, warm, frac))
            assert twin == pytest.approx(want, rel=1e-14, abs=1e-15)


SOC_EDGES = [-5.0, 0.0, 3.0, 5.0, 10.0, 20.0, 50.0, 80.0, 95.0, 99.999, 100.0, 101.0]


def test_charge_limit_step_and_twin(term):
    f = term("charge_limit")
    base = load_params("paper-table2")
    for limit in (0.0, 40000.0):
        for taper in (80.0, 100.0):
            for cold, warm, frac in DERATINGS:
                b = base.with_values({
                    "battery.charge_power_limit_W": limit,
                    "battery.charge_taper_soc_pct": taper, "battery.limit_cold_C": min(cold, warm),
                    "battery.limit_warm_C": max(cold, warm),
                    "battery.charge_limit_cold_fraction": frac,
                    "battery.discharge_limit_cold_fraction": 0.9,
                }).battery  # fmt: skip
                for soc in SOC_EDGES:
                    for t in (-20.0, b.limit_cold_C, 8.0, b.limit_warm_C, 30.0):
                        want = ref.charge_limit_W(limit, soc, t, taper, b.limit_cold_C,
                                                  b.limit_warm_C, frac)  # fmt: skip
                        got = f(soc, t, limit, taper, b.limit_cold_C, b.limit_warm_C, frac)
                        assert _close(got, want), (limit, taper, soc, t)
                        assert _close(float(bms.charge_power_limit_W(b, soc, t)), want)
    # a full pack takes no charge; 0 means no limit
    assert f(100.0, 25.0, 40000.0, 80.0, 0.0, 10.0, 0.5) == 0.0
    assert f(100.0, 25.0, 40000.0, 100.0, 0.0, 10.0, 0.5) == 0.0
    assert math.isinf(f(100.0, 25.0, 0.0, 80.0, 0.0, 10.0, 0.5))


def test_discharge_limit_step_and_twin(term):
    f = term("discharge_limit")
    base = load_params("paper-table2")
    for limit in (0.0, 90000.0):
        for taper, floor in ((20.0, 5.0), (5.0, 5.0), (3.0, 5.0), (20.0, 0.0)):
            for cold, warm, frac in DERATINGS[:2]:
                b = base.with_values({
                    "battery.discharge_power_limit_W": limit,
                    "battery.discharge_taper_soc_pct": taper, "battery.soc_floor_pct": floor,
                    "battery.discharge_limit_floor_fraction": 0.25,
                    "battery.limit_cold_C": cold, "battery.limit_warm_C": warm,
                    "battery.discharge_limit_cold_fraction": frac,
                    "battery.charge_limit_cold_fraction": 0.9,
                }).battery  # fmt: skip
                for soc in SOC_EDGES:
                    for t in (-20.0, cold, 3.0, warm, 30.0):
                        want = ref.discharge_limit_W(limit, soc, t, taper, floor, 0.25, cold,
                                                     warm, frac)  # fmt: skip
                        got = f(soc, t, limit, taper, floor, 0.25, cold, warm, frac)
                        assert _close(got, want), (limit, taper, floor, soc, t)
                        assert _close(float(bms.discharge_power_limit_W(b, soc, t)), want)
    # at and below the floor: the floor fraction of the limit, never 0
    assert f(5.0, 25.0, 90000.0, 20.0, 5.0, 0.25, 0.0, 10.0, 0.5) == pytest.approx(22500.0)


def test_current_at_power_and_limits_step_and_twin(term):
    fi, fl, fc = term("current_at_power"), term("limit_current"), term("below_cutoff")
    for u in (300.0, 400.0):
        for r in (0.0, 0.05, 0.3):
            p_max = u * u / (4.0 * r) if r else math.inf
            for power in (-2e5, -3e4, 0.0, 3e4, 1.2e5, 0.999 * p_max, 1.5 * p_max):
                if not math.isfinite(power):
                    continue
                want = ref.current_at_power(power, u, r)
                assert fi(power, u, r) == pytest.approx(want, rel=1e-11, abs=1e-9), (u, r, power)
            for current in (-600.0, -100.0, 0.0, 100.0, 400.0, 900.0):
                for chg, dis in ((math.inf, math.inf), (20000.0, math.inf), (math.inf, 50000.0),
                                 (0.0, 0.0), (20000.0, 50000.0), (20000.0, 1e9)):  # fmt: skip
                    want_i, regen, miss = ref.limited_current(current, u, r, chg, dis)
                    got_i, flag = fl(current, u, r, chg, dis)
                    assert got_i == pytest.approx(want_i, rel=1e-11, abs=1e-9)
                    assert flag == (LIMIT_REGEN if regen else LIMIT_TRACE_MISS if miss
                                    else LIMIT_NONE)  # fmt: skip
                    twin_i, twin_regen, twin_miss = bms.limit_current(current, u, r, chg, dis)
                    assert float(twin_i) == pytest.approx(want_i, rel=1e-11, abs=1e-9)
                    assert (bool(twin_regen), bool(twin_miss)) == (regen, miss)
    for v, i, cut in ((300.0, 10.0, 320.0), (300.0, -10.0, 320.0), (330.0, 10.0, 320.0),
                      (300.0, 10.0, 0.0), (300.0, 0.0, 320.0)):  # fmt: skip
        assert bool(fc(v, i, cut)) == ref.below_cutoff(v, i, cut)
        assert bool(bms.below_cutoff(v, i, cut)) == ref.below_cutoff(v, i, cut)


# -- whole runs: each response alone, then all together --------------------------------------
def _hills(duration_s=400.0):
    t = np.arange(0.0, duration_s + 1e-9)
    v = 14.0 + 8.0 * np.sin(t / 23.0) + 3.0 * np.sin(t / 7.0)
    grade = 0.06 * np.sin(t / 41.0)
    return Cycle(t, v, name="hills", grade=grade, elevation_m=600.0 + 900.0 * (t / duration_s))


CONTROLLED = {"battery.resistance_ohm": 0.09, "thermal.resistance_ohm": 0.12,
              "thermal.heat_capacity_J_K": 60000.0, "thermal.conductance_W_K": 15.0}  # fmt: skip
ALONE = {
    "arrhenius": {"battery.activation_energy_J_mol": 40000.0,
                  "battery.reference_temperature_C": 20.0},
    "ocv_shift": {"battery.ocv_temperature_shift": 1.0, "thermal.entropic_V_K": 0.05},
    "air_density": {"vehicle.air_density_from_ambient": 1.0, "vehicle.elevation_m": 300.0},
    "rolling_cold": {"vehicle.rolling_resistance": 0.012, "vehicle.rolling_resistance_per_K": 0.03,
                     "vehicle.rolling_reference_temperature_C": 22.0},
    "accessory": {"powertrain.accessory_power_W": 700.0},
    "losses": {"powertrain.loss_noload_W": 350.0, "powertrain.loss_linear": 0.03,
               "powertrain.loss_quadratic_per_W": 1.5e-6},
    "charge_limit": {"battery.charge_power_limit_W": 9000.0, "battery.limit_cold_C": 0.0,
                     "battery.limit_warm_C": 30.0, "battery.charge_limit_cold_fraction": 0.2,
                     "battery.charge_taper_soc_pct": 60.0},
    "discharge_limit": {"battery.discharge_power_limit_W": 25000.0,
                        "battery.discharge_taper_soc_pct": 70.0, "battery.soc_floor_pct": 5.0,
                        "battery.discharge_limit_floor_fraction": 0.4,
                        "battery.limit_cold_C": 0.0, "battery.limit_warm_C": 30.0,
                        "battery.discharge_limit_cold_fraction": 0.6},
    "soc_table": {"battery.resistance_soc_factor": {
        "soc_pct": [10.0, 40.0, 80.0, 86.0, 95.0], "factor": [1.6, 1.1, 0.95, 1.2, 1.4]}},
}  # fmt: skip
ALONE["all"] = {k: v for values in ALONE.values() for k, v in values.items()}
# the road-load form: its C term scales with the density of the ambient (C_ref*rho/rho_ref)
ALONE["air_density_road_load"] = {
    **ALONE["air_density"], "vehicle.road_load_A_N": 130.0,
    "vehicle.road_load_B_N_per_mps": 1.5, "vehicle.road_load_C_N_per_mps2": 0.45,
}  # fmt: skip
# the road-load form: its A term rises in the cold by the same factor
ALONE["rolling_cold_road_load"] = {
    **ALONE["rolling_cold"], "vehicle.road_load_A_N": 130.0,
    "vehicle.road_load_B_N_per_mps": 1.5, "vehicle.road_load_C_N_per_mps2": 0.45,
}  # fmt: skip


def _force_params(p, rho, ambient):
    v = p.vehicle
    cold = ref.rolling_factor(ambient, v.rolling_resistance_per_K,
                              v.rolling_reference_temperature_C)  # fmt: skip
    flat = {
        "vehicle.mass_kg": v.mass_kg, "vehicle.gravity_m_s2": v.gravity_m_s2,
        "vehicle.rotating_mass_factor": v.rotating_mass_factor,
        "vehicle.rolling_resistance": v.rolling_resistance * cold,
        "vehicle.drag_coefficient": v.drag_coefficient,
        "vehicle.frontal_area_m2": v.frontal_area_m2,
        "vehicle.air_density_kg_m3": rho,
    }  # fmt: skip
    if v.uses_road_load:
        flat |= {"vehicle.road_load_A_N": v.road_load_A_N * cold,
                 "vehicle.road_load_B_N_per_mps": v.road_load_B_N_per_mps,
                 "vehicle.road_load_C_N_per_mps2": v.road_load_C_N_per_mps2 * rho
                 / v.air_density_kg_m3}  # fmt: skip
    return flat


@pytest.mark.parametrize("case", list(ALONE))
def test_each_response_in_a_whole_run_row_by_row(case):
    curve = {"type": "table", "soc_pct": [0.0, 100.0], "voltage_V": [330.0, 400.0]}
    p = base_params().with_values({**CONTROLLED, "battery.voltage_curve": curve, **ALONE[case]})
    cyc = _hills()
    ambient = 4.0
    res = simulate(cyc, p, ambient_C=ambient, t0_C=-2.0, soc0_pct=88.0)
    assert res.status == "complete"
    ts = {name: column.to_numpy() for name, column in res.timeseries.items()}
    b, th, pt, veh = p.battery, p.thermal, p.powertrain, p.vehicle
    t = cyc.time_s
    accel = np.concatenate([[0.0], np.diff(cyc.speed_mps) / np.diff(t)])  # Eq. 15
    hits = {"regen": 0, "miss": 0}
    rows = len(ts["time_s"])
    for j in range(rows):
        temp, soc = float(ts["temperature_C"][j]), float(ts["soc_pct"][j])
        factor = ref.arrhenius(temp, b.activation_energy_J_mol, b.reference_temperature_C)
        table = b.resistance_soc_factor or {"soc_pct": [], "factor": []}
        factor *= ref.soc_factor(soc, list(table["soc_pct"]), list(table["factor"]))
        r, r_heat = b.resistance_ohm * factor, th.resistance_ohm * factor
        u_oc = 330.0 + 0.7 * soc
        if b.ocv_temperature_shift:
            u_oc = ref.ocv_at(u_oc, temp, th.entropic_V_K, b.reference_temperature_C)
        if veh.air_density_from_ambient:
            rho = ref.density(ambient, float(cyc.elevation_m[j]))
        else:
            rho = veh.air_density_kg_m3
        speed = float(cyc.speed_mps[j])
        force = refm.force_N(
            _force_params(p, rho, ambient), speed, float(accel[j]), float(cyc.grade[j])
        )
        demand = ref.battery_power(
            force, speed, pt.efficiency_drive, pt.efficiency_regen, pt.loss_noload_W,
            pt.loss_linear, pt.loss_quadratic_per_W,
        ) + pt.accessory_power_W  # fmt: skip
        i, feasible = refm.current_for_demand(u_oc, r, pt.aux_current_A, demand)
        assert feasible
        chg = ref.charge_limit_W(
            b.charge_power_limit_W,
            soc,
            temp,
            b.charge_taper_soc_pct,
            b.limit_cold_C,
            b.limit_warm_C,
            b.charge_limit_cold_fraction,
        )
        dis = ref.discharge_limit_W(
            b.discharge_power_limit_W, soc, temp, b.discharge_taper_soc_pct, b.soc_floor_pct,
            b.discharge_limit_floor_fraction, b.limit_cold_C, b.limit_warm_C,
            b.discharge_limit_cold_fraction,
        )  # fmt: skip
        i, regen, miss = ref.limited_current(i, u_oc, r, chg, dis)
        hits["regen"] += regen
        hits["miss"] += miss
        row = {name: column[j] for name, column in ts.items()}
        where = f"{case}, row {j}"
        assert row["force_N"] == pytest.approx(force, rel=1e-11, abs=1e-8), where
        assert row["air_density_kg_m3"] == pytest.approx(rho, rel=1e-13), where
        assert row["resistance_ohm"] == pytest.approx(r, rel=1e-13), where
        assert row["current_A"] == pytest.approx(i, rel=1e-10, abs=1e-9), where
        assert row["voltage_V"] == pytest.approx(u_oc - r * i, rel=1e-12), where
        assert (row["regen_limited"], row["trace_miss"]) == (int(regen), int(miss)), where
        if j + 1 < rows:
            # the heat balance of Eq. 1-6 with the Arrhenius factor on the ohmic heat, by the
            # reference's exact step over [t_j, t_j+1]
            c_th = th.heat_capacity_J_K
            ua, ce, q0 = th.conductance_W_K, th.entropic_V_K, th.heat_offset_W
            tau = (r_heat * i * i + ce * i * refm.KELVIN + ua * ambient - q0) / c_th
            eta = (ua - ce * i) / c_th
            dt = float(t[j + 1] - t[j])
            want = refm.exact_step(temp, tau, eta, dt)
            assert ts["temperature_C"][j + 1] == pytest.approx(want, rel=0, abs=1e-9), where
    if case in ("charge_limit", "all"):
        assert hits["regen"] > 5, hits  # the limit acts in this run
    if case == "soc_table":  # the run crosses the 86 % point: the factor changes slope there
        soc = ts["soc_pct"]
        assert soc.max() > 86.5 and soc.min() < 85.5, (soc.min(), soc.max())
    if case in ("discharge_limit", "all"):
        assert hits["miss"] > 5, hits


def test_charging_below_the_cutoff_voltage_does_not_stop_the_run():
    # U_oc = 300 + SOC V, 10 % SOC (310 V) under a 320 V cut-off: a downhill charges the pack;
    # only a discharge is cut off
    curve = {"type": "table", "soc_pct": [0.0, 100.0], "voltage_V": [300.0, 400.0]}
    p = base_params().with_values({
        "battery.voltage_curve": curve, "battery.resistance_ohm": 0.05,
        "battery.cutoff_voltage_V": 320.0, "powertrain.aux_current_A": 0.0,
    })  # fmt: skip
    t = np.arange(0.0, 120.0)
    down = Cycle(t, np.full(t.size, 15.0), name="down", grade=np.full(t.size, -0.08))
    res = simulate(down, p, soc0_pct=10.0)
    ts = res.timeseries
    assert (ts["current_A"] < 0).all() and (ts["voltage_V"] < 320.0).any()
    assert res.status == "complete" and len(ts) == t.size
    # the same pack asked to drive on the flat is cut off at once
    flat = simulate(Cycle(t, np.full(t.size, 15.0), name="flat"), p, soc0_pct=10.0)
    assert flat.status == "voltage-cutoff" and len(flat.timeseries) < 3


def test_a_demand_beyond_the_pack_but_capped_by_the_discharge_limit_is_served():
    # R = 2.5 ohm at 360 V: the pack gives at most 360^2/(4*2.5) = 12.96 kW; a launch to
    # 130 km/h asks far more. A 8 kW discharge limit caps the demand below that maximum, so the
    # pack serves the limit (trace miss) instead of stopping at an infeasible demand.
    p = base_params().with_values({"battery.resistance_ohm": 2.5, "powertrain.aux_current_A": 0.0})
    t = np.arange(0.0, 60.0)
    launch = Cycle(t, np.minimum(t / 8.0, 1.0) * 130.0 / 3.6, name="launch")
    assert simulate(launch, p).status == "infeasible"  # the premise: without the limit it stops
    limited = p.with_values({"battery.discharge_power_limit_W": 8000.0})
    res = simulate(launch, limited)
    assert res.status == "complete"
    ts = res.timeseries
    miss = ts["trace_miss"].to_numpy() == 1
    assert miss.sum() > 10
    want = ref.current_at_power(8000.0, 360.0, 2.5)
    np.testing.assert_allclose(ts["current_A"].to_numpy()[miss], want, rtol=1e-12)


def test_check_tables_take_the_resistance_at_50_pct_soc():
    """evtherm check's steady tables (constant voltage at 50 % SOC) heat with
    R f_T(T_amb) f_SOC(50 %): the ohmic part of tau against the reference's factors."""
    from evtherm.check import thermal_table

    table = {"soc_pct": [20.0, 60.0, 90.0], "factor": [1.6, 1.2, 1.4]}
    p = base_params().with_values({"thermal.resistance_ohm": 0.1, "thermal.ambient_C": 5.0,
                                   "battery.activation_energy_J_mol": 30000.0,
                                   "battery.resistance_soc_factor": table})  # fmt: skip
    off = p.with_values({"battery.resistance_soc_factor": None})
    i = np.array([0.0, 100.0])
    tau = thermal_table(p, i)["tau_K_per_s"]
    tau_off = thermal_table(off, i)["tau_K_per_s"]
    c = p.thermal.heat_capacity_J_K
    f_t = ref.arrhenius(5.0, 30000.0, 25.0)
    want = ref.soc_factor(50.0, table["soc_pct"], table["factor"])  # 1.3
    assert (tau[1] - tau[0]) * c == pytest.approx(
        0.1 * f_t * want * 100.0**2 + p.thermal.entropic_V_K * 273.0 * 100.0, rel=1e-12
    )
    assert (tau[1] - tau[0]) - (tau_off[1] - tau_off[0]) == pytest.approx(
        0.1 * f_t * (want - 1.0) * 1e4 / c, rel=1e-10
    )

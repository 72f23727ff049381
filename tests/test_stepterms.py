"""The step's issue 11 terms (evtherm.engine.step) equal their NumPy twins on random states.

The twins are checked against independent references in tests/test_response_terms.py; here the
step's scalar copies are held to them, compiled (numba, inline as in the kernels) and plain.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from evtherm import bms
from evtherm.battery import (
    arrhenius_factor,
    open_circuit_voltage_at_temperature_V,
    soc_resistance_factor,
)
from evtherm.constants import GAS_CONSTANT_J_MOL_K, KELVIN_OFFSET
from evtherm.engine import compile as engine_compile
from evtherm.engine import step
from evtherm.engine.layout import LIMIT_REGEN, LIMIT_TRACE_MISS
from evtherm.params import load_params
from evtherm.powertrain import battery_power_W
from evtherm.vehicle import air_density_kg_m3, pressure_at_elevation_Pa

RNG = np.random.default_rng(11)
N = 400


@pytest.fixture(params=["plain", "numba"])
def term(request):
    if request.param == "plain":
        return lambda name: getattr(step, name)
    return engine_compile.compiled_step


def test_exp_small_against_numpy_exp(term):
    f = term("exp_small")
    x = np.concatenate([RNG.uniform(-40, 40, N), RNG.uniform(-1, 1, N), [0.0, -0.0, 1e-300]])
    got = np.array([f(v) for v in x])
    np.testing.assert_allclose(got, np.exp(x), rtol=4e-16 * 8, atol=0)


def test_resistance_factor(term):
    f = term("resistance_factor")
    t = RNG.uniform(-30, 60, N)
    ea = RNG.uniform(0, 100000, N)
    t_ref = RNG.uniform(-10, 40, N)
    for k in range(N):
        got = f(t[k], ea[k] / GAS_CONSTANT_J_MOL_K, 1.0 / (t_ref[k] + KELVIN_OFFSET))
        assert got == pytest.approx(float(arrhenius_factor(t[k], ea[k], t_ref[k])), rel=1e-13)
    assert f(-20.0, 0.0, 1.0 / 298.0) == 1.0


def _random_soc_table():
    n = int(RNG.integers(2, 13))
    soc = np.sort(RNG.choice(np.arange(0.0, 100.5, 0.5), n, replace=False))
    return {"soc_pct": soc.tolist(), "factor": RNG.uniform(0.5, 2.5, n).tolist()}


def test_soc_factor(term):
    from evtherm.battery import RESISTANCE_SOC_MAX_POINTS
    from evtherm.engine.layout import N_CONSTANTS, RSOC_POINTS, pack_scalars, pack_vehicle

    # step.soc_factor writes its points out, one line each: 12 of them, the most a table has
    assert RSOC_POINTS == 12 == RESISTANCE_SOC_MAX_POINTS

    f = term("soc_factor")
    base = load_params("paper-table2")
    for _ in range(60):
        table = _random_soc_table()
        p = base.with_values({"battery.resistance_soc_factor": table})
        c = np.empty(N_CONSTANTS)
        step.run_constants(pack_scalars(p), pack_vehicle(p), c, 1, 0)
        for soc in RNG.uniform(-10, 110, 20):
            want = float(soc_resistance_factor(soc, table["soc_pct"], table["factor"]))
            assert f(c, 1, 0, soc) == pytest.approx(want, rel=1e-13)


def test_ocv_and_air_density(term):
    ocv, rho = term("ocv_at_temperature"), term("air_density")
    for _ in range(N):
        u, t, e, tr = RNG.uniform(250, 420), RNG.uniform(-30, 60), RNG.normal(0, 0.1), 25.0
        want = float(open_circuit_voltage_at_temperature_V(u, t, e, tr))
        assert ocv(u, t, -e, tr) == pytest.approx(want, rel=1e-15, abs=1e-12)
        amb, h = RNG.uniform(-40, 50), RNG.uniform(-100, 4000)
        want = float(air_density_kg_m3(amb, h))
        assert rho(amb, float(pressure_at_elevation_Pa(h))) == pytest.approx(want, rel=1e-15)
        pressure = term("pressure_at_elevation")(h)
        assert pressure == pytest.approx(float(pressure_at_elevation_Pa(h)), rel=1e-14)


def test_drive_power(term):
    f = term("drive_power")
    for _ in range(N):
        force, speed = RNG.normal(0, 2000), RNG.uniform(0, 40)
        ed, er = RNG.uniform(0.6, 1.0), RNG.uniform(1.0, 1.5)
        c0, c1, c2 = RNG.uniform(0, 800), RNG.uniform(0, 0.1), RNG.uniform(0, 1e-5)
        want = float(battery_power_W(force, speed, ed, er, c0, c1, c2))
        got = f(force, speed, 1.0 / ed, 1.0 / er, c0, c1, c2)
        assert got == pytest.approx(want, rel=1e-13, abs=1e-9)


def test_limits(term):
    chg, dis, lim = term("charge_limit"), term("discharge_limit"), term("limit_current")
    base = load_params("paper-table2")
    for _ in range(N):
        values = {
            "battery.charge_power_limit_W": RNG.choice([0.0, RNG.uniform(1e3, 8e4)]),
            "battery.discharge_power_limit_W": RNG.choice([0.0, RNG.uniform(1e4, 2e5)]),
            "battery.charge_taper_soc_pct": RNG.choice([100.0, RNG.uniform(50, 99.9)]),
            "battery.discharge_taper_soc_pct": RNG.uniform(0, 40),
            "battery.soc_floor_pct": RNG.uniform(0, 10),
            "battery.limit_cold_C": -5.0,
            "battery.limit_warm_C": RNG.choice([-5.0, RNG.uniform(0, 25)]),
            "battery.charge_limit_cold_fraction": RNG.uniform(0, 1),
            "battery.discharge_limit_cold_fraction": RNG.uniform(0, 1),
            "battery.discharge_limit_floor_fraction": RNG.uniform(0.05, 1),
        }
        b = base.with_values(values).battery
        soc, t = RNG.uniform(-5, 105), RNG.uniform(-30, 50)
        pc = chg(soc, t, b.charge_power_limit_W, b.charge_taper_soc_pct, b.limit_cold_C,
                 b.limit_warm_C, b.charge_limit_cold_fraction)  # fmt: skip
        pd_ = dis(soc, t, b.discharge_power_limit_W, b.discharge_taper_soc_pct, b.soc_floor_pct,
                  b.discharge_limit_floor_fraction, b.limit_cold_C, b.limit_warm_C,
                  b.discharge_limit_cold_fraction)  # fmt: skip
        want_c = float(bms.charge_power_limit_W(b, soc, t))
        want_d = float(bms.discharge_power_limit_W(b, soc, t))
        assert pc == pytest.approx(want_c, rel=1e-13, abs=1e-9) or (
            math.isinf(pc) and math.isinf(want_c)
        )
        assert pd_ == pytest.approx(want_d, rel=1e-13, abs=1e-9) or (
            math.isinf(pd_) and math.isinf(want_d)
        )
        current, u, r = RNG.normal(0, 300), RNG.uniform(250, 420), RNG.choice([0.0, 0.08])
        got_i, flag = lim(current, u, r, pc, pd_)
        want_i, regen, miss = bms.limit_current(current, u, r, want_c, want_d)
        assert got_i == pytest.approx(float(want_i), rel=1e-13, abs=1e-12)
        assert (flag == LIMIT_REGEN) == bool(regen)
        assert (flag == LIMIT_TRACE_MISS) == bool(miss)


def test_row_with_every_term_on_equals_the_numpy_chain(term):
    """The whole row of the step (all issue 11 terms on) against the NumPy model written out."""
    from evtherm.battery import current_for_power_A
    from evtherm.engine.layout import N_CONSTANTS, pack_scalars, pack_vehicle
    from evtherm.thermal import heat_coefficients
    from evtherm.vehicle import vehicle_force

    row = term("row")
    base = load_params("paper-table2")
    for k in range(60):
        road = k % 2 == 1
        values = {
            "battery.resistance_ohm": RNG.uniform(0.02, 0.2),
            "thermal.resistance_ohm": RNG.uniform(0.0, 0.3),
            "thermal.entropic_V_K": RNG.normal(0, 0.05),
            "thermal.heat_offset_W": 0.0,
            "battery.activation_energy_J_mol": RNG.uniform(0, 60000),
            "battery.ocv_temperature_shift": 1.0,
            "battery.cutoff_voltage_V": 250.0,
            "battery.charge_power_limit_W": RNG.uniform(5e3, 6e4),
            "battery.discharge_power_limit_W": RNG.uniform(3e4, 1.2e5),
            "vehicle.air_density_from_ambient": 1.0,
            "vehicle.elevation_m": RNG.uniform(0, 2500),
            "vehicle.rolling_resistance": RNG.uniform(0.005, 0.02),
            "vehicle.rolling_resistance_per_K": RNG.uniform(0, 0.04),
            "vehicle.rolling_reference_temperature_C": RNG.uniform(15, 30),
            "powertrain.loss_noload_W": RNG.uniform(0, 600),
            "powertrain.loss_linear": RNG.uniform(0, 0.08),
            "powertrain.loss_quadratic_per_W": RNG.uniform(0, 3e-6),
            "powertrain.accessory_power_W": RNG.uniform(0, 600),
            "battery.resistance_soc_factor": _random_soc_table() if k % 4 else None,
        }
        if road:
            values |= {"vehicle.road_load_A_N": 130.0, "vehicle.road_load_B_N_per_mps": 1.5,
                       "vehicle.road_load_C_N_per_mps2": 0.45}  # fmt: skip
        p = base.with_values(values)
        c = np.empty(N_CONSTANTS)
        step.run_constants(pack_scalars(p), pack_vehicle(p), c, 1, 0)
        temperature, soc, ambient = RNG.uniform(-25, 45), RNG.uniform(1, 100), RNG.uniform(-25, 40)
        speed, accel = RNG.uniform(0, 35), RNG.normal(0, 1.5)
        grade = RNG.normal(0, 0.05)
        sin_g, cos_g = math.sin(math.atan(grade)), math.cos(math.atan(grade))
        u_curve, extra = RNG.uniform(330, 400), RNG.uniform(0, 2000)
        own = k % 3 == 0  # the drive's own elevation channel, or NaN: the run's
        h = RNG.uniform(0, 3000)
        pressure = float(pressure_at_elevation_Pa(h)) if own else math.nan
        got = row(c, 1, 0, 0, temperature, soc, u_curve, 0.0, speed, accel, sin_g, cos_g, 0.0,
                  extra, ambient, pressure, 1.0, 0.0, False, True, True, True, 0.0)  # fmt: skip
        (_, _, _, force, current, _, _, voltage, tau, eta, u_oc, factor, rho, limit) = got
        # the NumPy chain
        b = p.battery
        want_rho = float(air_density_kg_m3(ambient, h if own else p.vehicle.elevation_m))
        want_force = float(vehicle_force(p.vehicle, speed, accel, grade, 0.0, want_rho, ambient))
        want_factor = float(arrhenius_factor(temperature, b.activation_energy_J_mol, 25.0))
        want_factor *= float(soc_resistance_factor(soc, *b.resistance_soc()))
        want_u = float(open_circuit_voltage_at_temperature_V(
            u_curve, temperature, p.thermal.entropic_V_K, 25.0))  # fmt: skip
        r = b.resistance_ohm * want_factor
        demand = float(battery_power_W(
            want_force, speed, p.powertrain.efficiency_drive, p.powertrain.efficiency_regen,
            p.powertrain.loss_noload_W, p.powertrain.loss_linear,
            p.powertrain.loss_quadratic_per_W,
        )) + extra + p.powertrain.accessory_power_W  # fmt: skip
        i = float(current_for_power_A(demand, want_u, r))
        i = want_u / (2 * r) if math.isnan(i) else i
        want_i, regen, miss = bms.limit_current(
            i, want_u, r, bms.charge_power_limit_W(b, soc, temperature),
            bms.discharge_power_limit_W(b, soc, temperature),
        )  # fmt: skip
        want_tau, want_eta = heat_coefficients(
            float(want_i), p.thermal.resistance_ohm * want_factor, p.thermal.entropic_V_K,
            p.thermal.conductance_W_K, ambient, 0.0, p.thermal.heat_capacity_J_K,
        )  # fmt: skip
        assert rho == pytest.approx(want_rho, rel=1e-13)
        assert force == pytest.approx(want_force, rel=1e-12, abs=1e-9)
        assert factor == pytest.approx(want_factor, rel=1e-13)
        assert u_oc == pytest.approx(want_u, rel=1e-14)
        assert current == pytest.approx(float(want_i), rel=1e-10, abs=1e-9)
        assert voltage == pytest.approx(want_u - r * float(want_i), rel=1e-12)
        assert tau == pytest.approx(float(want_tau), rel=1e-9, abs=1e-12)
        assert eta == pytest.approx(float(want_eta), rel=1e-10, abs=1e-15)
        assert (limit == LIMIT_REGEN) == bool(regen) and (limit == LIMIT_TRACE_MISS) == bool(miss)

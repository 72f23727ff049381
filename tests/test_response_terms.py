"""Issue 11's responses to temperature and load: each NumPy function against an independent
reference (closed forms, published tables, hand calculations), and the parameter checks."""

from __future__ import annotations

import math

import numpy as np
import pytest

from evtherm import bms
from evtherm.battery import (
    arrhenius_factor,
    current_for_power_A,
    open_circuit_voltage_at_temperature_V,
)
from evtherm.errors import ParameterError
from evtherm.params import load_params
from evtherm.powertrain import battery_power_W
from evtherm.thermal import heat_coefficients
from evtherm.vehicle import air_density_kg_m3, pressure_at_elevation_Pa, vehicle_force


# -- resistance ----------------------------------------------------------------------------
def test_arrhenius_by_hand():
    # E_a = 30 kJ/mol, 0 C against 25 C: exp(30000/8.314 * (1/273 - 1/298)), kelvin offset 273
    hand = math.exp(30000.0 / 8.314 * (1.0 / 273.0 - 1.0 / 298.0))
    assert arrhenius_factor(0.0, 30000.0, 25.0) == pytest.approx(hand, rel=1e-14)
    assert 2.9 < hand < 3.1
    assert arrhenius_factor(25.0, 30000.0, 25.0) == 1.0
    assert arrhenius_factor(-10.0, 0.0, 25.0) == 1.0  # off


def test_arrhenius_doubling_energy_doubles_resistance():
    # the activation energy that doubles R from 25 C to 0 C, solved by hand
    ea = math.log(2.0) * 8.314 / (1.0 / 273.0 - 1.0 / 298.0)
    assert 18000 < ea < 19000  # about 18.8 kJ/mol: the low end of the model notes' 20-50
    assert arrhenius_factor(0.0, ea, 25.0) == pytest.approx(2.0, rel=1e-13)
    # composition: f(T1 vs T2) * f(T2 vs T1) = 1, and warmer is lower
    assert arrhenius_factor(40.0, 40000.0, 10.0) * arrhenius_factor(10.0, 40000.0, 40.0) == (
        pytest.approx(1.0, rel=1e-14)
    )
    assert arrhenius_factor(40.0, 40000.0, 25.0) < 1.0


# -- open-circuit voltage against temperature --------------------------------------------
def test_ocv_shift_by_hand_and_consistent_with_the_entropic_heat():
    entropic = -0.05  # V/K (pack): dU/dT = +0.05 V/K
    assert open_circuit_voltage_at_temperature_V(360.0, 35.0, entropic, 25.0) == pytest.approx(
        360.5, rel=1e-15
    )
    assert open_circuit_voltage_at_temperature_V(360.0, 25.0, entropic, 25.0) == 360.0
    # thermodynamics: the reversible heat is -i*T*dU_oc/dT (discharge positive). The slope by a
    # central difference of the function must give the heat balance's entropic term.
    i, t_c = 80.0, 30.0
    h = 0.5
    slope = (
        open_circuit_voltage_at_temperature_V(360.0, t_c + h, entropic, 25.0)
        - open_circuit_voltage_at_temperature_V(360.0, t_c - h, entropic, 25.0)
    ) / (2 * h)
    reversible_W = -i * (t_c + 273.0) * slope
    # the heat balance with only that term: tau*C - eta*C*T = C_entrop*i*(T + 273)
    tau, eta = heat_coefficients(i, 0.0, entropic, 0.0, 0.0, 0.0, 1.0)
    assert float(tau - eta * t_c) == pytest.approx(reversible_W, rel=1e-12)


# -- air density -------------------------------------------------------------------------
@pytest.mark.parametrize(
    ("h_m", "p_published_Pa"),
    [(0.0, 101325.0), (1000.0, 89874.6), (2000.0, 79495.2), (3000.0, 70108.5)],
)
def test_pressure_against_the_standard_atmosphere_table(h_m, p_published_Pa):
    # ISO 2533 / U.S. Standard Atmosphere 1976 geopotential-altitude table values
    assert pressure_at_elevation_Pa(h_m) == pytest.approx(p_published_Pa, rel=2e-4)


def test_air_density_against_published_values():
    # ISA sea level, 15 C: 1.2250 kg/m^3 (the 273 offset of the project costs 5e-4)
    assert air_density_kg_m3(15.0, 0.0) == pytest.approx(1.2250, rel=1e-3)
    # 11 % denser at -5 C than at 25 C (model notes)
    ratio = air_density_kg_m3(-5.0) / air_density_kg_m3(25.0)
    assert ratio == pytest.approx(298.0 / 268.0, rel=1e-14)
    assert 1.10 < ratio < 1.12
    # hand: p/(R T)
    assert air_density_kg_m3(0.0, 0.0) == pytest.approx(101325.0 / (287.05 * 273.0), rel=1e-15)


def test_vehicle_force_uses_density_from_ambient():
    p = load_params("paper-table2")
    v = 25.0
    rho = 1.3
    f = vehicle_force(p.vehicle, v, 0.0, air_density_kg_m3=rho)
    assert f == pytest.approx(0.5 * 0.2475 * 2.27 * rho * v * v, rel=1e-14)
    road = p.with_values(
        {"vehicle.road_load_A_N": 100.0, "vehicle.road_load_B_N_per_mps": 1.0,
         "vehicle.road_load_C_N_per_mps2": 0.4}
    )  # fmt: skip
    f = vehicle_force(road.vehicle, v, 0.0, air_density_kg_m3=rho)
    assert f == pytest.approx(100.0 + 1.0 * v + 0.4 * rho / 1.2 * v * v, rel=1e-14)


# -- powertrain losses -------------------------------------------------------------------
def test_losses_by_hand():
    # wheel 20 kW: 20000/0.9 + 300 + 0.02*20000 + 1e-5*20000^2
    hand = 20000.0 / 0.9 + 300.0 + 400.0 + 4000.0
    assert battery_power_W(1000.0, 20.0, 0.9, 1.05, 300.0, 0.02, 1e-5) == pytest.approx(
        hand, rel=1e-14
    )
    # braking 10 kW: -10000/1.05 + 300 + 200 + 1000: the losses reduce what regen returns
    hand = -10000.0 / 1.05 + 300.0 + 200.0 + 1000.0
    assert battery_power_W(-500.0, 20.0, 0.9, 1.05, 300.0, 0.02, 1e-5) == pytest.approx(
        hand, rel=1e-14
    )
    # standstill: the no-load loss alone; all zero: the paper's V*F/eps
    assert battery_power_W(0.0, 0.0, 0.9, 1.05, 300.0, 0.02, 1e-5) == 300.0
    assert battery_power_W(1000.0, 20.0, 0.8314, 1.048) == 20000.0 / 0.8314


# -- BMS limits ----------------------------------------------------------------------------
def test_derating_and_tapers_by_hand():
    assert bms.temperature_derating(5.0, 0.0, 15.0, 0.2) == pytest.approx(0.2 + 0.8 / 3.0)
    assert bms.temperature_derating(-30.0, 0.0, 15.0, 0.2) == pytest.approx(0.2)
    assert bms.temperature_derating(30.0, 0.0, 15.0, 0.2) == 1.0
    assert bms.charge_soc_taper(95.0, 90.0) == pytest.approx(0.5)
    assert bms.charge_soc_taper(100.0, 90.0) == 0.0
    assert bms.charge_soc_taper(120.0, 90.0) == 0.0
    assert bms.charge_soc_taper(50.0, 90.0) == 1.0
    assert bms.discharge_soc_taper(7.5, 10.0, 5.0, 0.0) == pytest.approx(0.5)
    assert bms.discharge_soc_taper(4.0, 10.0, 5.0, 0.0) == 0.0
    assert bms.discharge_soc_taper(7.5, 10.0, 5.0, 0.3) == pytest.approx(0.3 + 0.7 * 0.5)
    assert bms.discharge_soc_taper(4.0, 10.0, 5.0, 0.3) == pytest.approx(0.3)
    b = load_params("paper-table2").battery
    assert np.isinf(bms.charge_power_limit_W(b, 50.0, 25.0))  # off by default
    b = (
        load_params("paper-table2")
        .with_values(
            {"battery.charge_power_limit_W": 40000.0, "battery.discharge_power_limit_W": 80000.0}
        )
        .battery
    )
    # 95 % and 5 C: 40 kW * 0.5 * (0.2 + 0.8/3)
    assert bms.charge_power_limit_W(b, 95.0, 5.0) == pytest.approx(40000 * 0.5 * (0.2 + 0.8 / 3))
    # 5 % SOC (floor 0, taper 10, 0.3 at the floor) and -10 C: 80 kW * (0.3 + 0.7*0.5) * 0.6
    assert bms.discharge_power_limit_W(b, 5.0, -10.0) == pytest.approx(80000 * 0.65 * 0.6)


def test_limit_current_meets_the_power_exactly():
    u, r = 360.0, 0.1
    # braking would push 150 A in; a 20 kW charge limit holds the terminal power at -20 kW
    i, regen, miss = bms.limit_current(-150.0, u, r, 20000.0, np.inf)
    assert bool(regen) and not bool(miss)
    assert (u - r * i) * i == pytest.approx(-20000.0, rel=1e-12)
    # hand root of 0.1 i^2 - 360 i - 20000 = 0 (the negative one)
    assert i == pytest.approx((360.0 - math.sqrt(360.0**2 + 4 * 0.1 * 20000.0)) / 0.2, rel=1e-12)
    # traction would draw 400 A; a 50 kW discharge limit
    i, regen, miss = bms.limit_current(400.0, u, r, np.inf, 50000.0)
    assert bool(miss) and not bool(regen)
    assert (u - r * i) * i == pytest.approx(50000.0, rel=1e-12)
    # within the limits nothing changes
    i, regen, miss = bms.limit_current(100.0, u, r, 20000.0, 50000.0)
    assert i == 100.0 and not bool(regen) and not bool(miss)
    assert float(current_for_power_A(36000.0, 360.0, 0.0)) == 100.0


# -- parameter checks: exit 2 naming the key -----------------------------------------------
@pytest.mark.parametrize(
    ("values", "fragment"),
    [
        ({"battery.activation_energy_J_mol": 150000.0}, "battery.activation_energy_J_mol"),
        ({"battery.activation_energy_J_mol": -1.0}, "battery.activation_energy_J_mol"),
        ({"battery.cutoff_voltage_V": 400.0}, "battery.cutoff_voltage_V"),
        ({"powertrain.loss_noload_W": -50.0}, "powertrain.loss_noload_W"),
        ({"powertrain.loss_quadratic_per_W": -1e-6}, "powertrain.loss_quadratic_per_W"),
        ({"powertrain.loss_linear": -1.3}, "powertrain.loss_linear"),
        ({"vehicle.air_density_from_ambient": 2.0}, "vehicle.air_density_from_ambient"),
        ({"vehicle.rolling_resistance_per_K": -0.01}, "vehicle.rolling_resistance_per_K"),
        ({"vehicle.rolling_resistance_per_K": 0.5}, "vehicle.rolling_resistance_per_K"),
        (
            {"vehicle.rolling_reference_temperature_C": 99.0},
            "vehicle.rolling_reference_temperature_C",
        ),
        ({"battery.ocv_temperature_shift": 0.5}, "battery.ocv_temperature_shift"),
        ({"battery.charge_power_limit_W": -1.0}, "battery.charge_power_limit_W"),
        ({"battery.limit_cold_C": 20.0}, "battery.limit_warm_C"),
    ],
)
def test_bad_values_name_the_key(values, fragment):
    with pytest.raises(ParameterError) as info:
        load_params("paper-table2").with_values(values)
    assert fragment in str(info.value)


def test_loss_model_check_is_exact_at_its_boundary():
    base = load_params("paper-table2")  # efficiency_drive 0.8314
    # 1/0.8314 + c1 < 0 is allowed only with a quadratic term that keeps P_batt > 0
    ok = base.with_values(
        {"powertrain.loss_linear": -1.3, "powertrain.loss_quadratic_per_W": 1e-4,
         "powertrain.loss_noload_W": 100.0}
    )  # fmt: skip
    slope = 1 / 0.8314 - 1.3
    p = np.linspace(0.0, 5000.0, 200001)[1:]
    assert np.all(100.0 + slope * p + 1e-4 * p * p > 0)  # brute force agrees
    assert ok.powertrain.loss_linear == -1.3
    with pytest.raises(ParameterError, match="powertrain.loss_linear"):
        base.with_values(
            {"powertrain.loss_linear": -1.3, "powertrain.loss_quadratic_per_W": 1e-5,
             "powertrain.loss_noload_W": 100.0}
        )  # fmt: skip
    assert np.any(100.0 + slope * p + 1e-5 * p * p < 0)  # and here brute force finds it

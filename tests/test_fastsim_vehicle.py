"""FASTSim 3 vehicle files as parameter sets, and evtherm side by side with FASTSim 3.1."""

from __future__ import annotations

import warnings

import numpy as np
import pytest
import yaml

from datapaths import CYCLES_DIR, SHARED_DATA, require
from evtherm import Cycle, ParameterError, load_params, simulate
from evtherm.cycles import read_cycle_file, standard_cycle
from evtherm.fastsim_vehicle import fastsim_document, fit_motor_losses

VEHICLES = SHARED_DATA / "fastsim-vehicles"
LEAF = VEHICLES / "2016 Nissan Leaf 30 kWh thrml.yaml"
FILES = [
    "2016 Nissan Leaf 30 kWh thrml.yaml",
    "2020 Chevrolet Bolt EV thrml.yaml",
    "2022 Tesla Model 3 RWD thrml.yaml",
    "2022_Renault_Zoe_ZE50_R135.yaml",
]
#: The issue's published number: FASTSim 3.1, its 2016 Leaf on UDDS, battery output per km.
FASTSIM_LEAF_UDDS_WH_KM = 99.6


def _leaf_doc() -> dict:
    return yaml.safe_load(require(LEAF).read_text())


def test_leaf_values_come_from_the_file_and_say_so():
    doc = _leaf_doc()
    params = load_params(str(LEAF))
    chassis = doc["chassis"]
    res = doc["pt_type"]["BatteryElectricVehicle"]["res"]
    assert params.vehicle.mass_kg == doc["mass_kilograms"]
    assert params.vehicle.drag_coefficient == chassis["drag_coef"]
    assert params.vehicle.frontal_area_m2 == chassis["frontal_area_square_meters"]
    assert params.vehicle.rolling_resistance == chassis["wheel_rr_coef"]
    wheel_mass = 4 * 0.815 / 0.336**2  # n*I/r^2 from the file's chassis block
    assert params.vehicle.rotating_mass_factor == pytest.approx(1 + wheel_mass / 1636.03)
    assert params.powertrain.accessory_power_W == doc["pwr_aux_base_watts"]
    assert params.powertrain.efficiency_drive == 0.98
    pt = params.powertrain
    em = doc["pt_type"]["BatteryElectricVehicle"]["em"]
    # the Leaf's motor table, written out: LeftNearest against the fraction of 80 kW
    assert em["pwr_out_max_watts"] == 80e3
    grid = [0.0, 0.02, 0.04, 0.06, 0.08, 0.1, 0.2, 0.4, 0.6, 0.8, 1.0]
    eff = [0.84, 0.86, 0.88, 0.9, 0.91, 0.92, 0.94, 0.95, 0.95, 0.94, 0.93]
    assert em["eff_interp_achieved"]["data"]["values"]["data"] == pytest.approx(eff)
    # loss the table implies at wheel power P (40 kW: motor output 40.8 kW, 51 % of the rating)
    wheel = [40e3 * k / 400 for k in range(1, 401)]
    loss = []
    for p in wheel:
        x = p / 0.98 / 80e3
        e = eff[max(i for i, g in enumerate(grid) if g <= x)]
        loss.append(p / 0.98 * (1 / e - 1))
    # the fit is of the loss per watt, c1 + c2*P against L/P; the efficiency rises with power
    # up to 40 kW, L/P falls: with c2 >= 0 the best fit is the constant, c1 = mean(L/P); no
    # no-load loss (FASTSim's motor loss is zero at zero power)
    c1 = sum(q / p for p, q in zip(wheel, loss, strict=True)) / len(wheel)
    assert pt.loss_noload_W == 0.0
    assert pt.loss_quadratic_per_W == pytest.approx(0.0, abs=1e-15)
    assert pt.loss_linear == pytest.approx(c1, rel=1e-9)
    # between the table's best and worst loss fraction over the range
    assert (1 / 0.95 - 1) / 0.98 < pt.loss_linear < (1 / 0.84 - 1) / 0.98
    source = params.sources["powertrain.loss_linear"]
    assert source.startswith("FASTSim file: pt_type.BatteryElectricVehicle.em.eff_interp_achieved")
    assert "0 to 40 kW" in source
    # 108 MJ at the named 360 V default
    assert params.battery.capacity_Ah * params.battery.voltage_V * 3600 == pytest.approx(108e6)
    assert params.battery.soc_floor_pct == pytest.approx(100 * res["min_soc"])
    thermal = res["thrml"]["RESLumpedThermal"]
    assert params.thermal.heat_capacity_J_K == thermal["heat_capacitance_joules_per_kelvin"]
    assert params.thermal.conductance_W_K == thermal["conductance_to_amb_watts_per_kelvin"]
    for key in params.flat():
        if key.startswith(("vehicle.road_load", "btms.")) or key in {
            "battery.voltage_curve",
            "battery.resistance_soc_factor",
            "thermal.initial_C",
            "hvac.cabin_initial_C",
            "hvac.loop_initial_C",
            "hvac.interior_initial_C",
        }:
            continue
        source = params.sources[key]
        assert source.startswith(("FASTSim file:", "default:")), (key, source)
    assert params.sources["battery.voltage_V"].startswith("default:")
    assert "LumpedCabin" in params.sources["fastsim.cabin"]
    assert "mapped to [hvac]" in params.sources["fastsim.cabin"]


def test_leaf_cabin_and_hvac_are_the_files_in_closed_form():
    """The lumped cabin and its HVAC of FASTSim's 2016 Leaf, each value from the file's own
    numbers: the standstill conductance of a flat plate of L x W behind two films in series,
    the proportional gain as C/tau, FASTSim's Carnot fraction at 35 C for the A/C."""
    doc = _leaf_doc()
    cab = doc["cabin"]["LumpedCabin"]
    hv = doc["hvac"]["LumpedCabin"]
    h = load_params(str(LEAF)).hvac
    assert h.enabled == 1.0
    assert h.cabin_heat_capacity_J_K == cab["heat_capacitance_joules_per_kelvin"]
    area = cab["length_meters"] * cab["width_meters"]
    films = (1 / cab["cab_htc_to_amb_stop_watts_per_square_meter_kelvin"]
             + 1 / cab["cab_shell_htc_to_amb_watts_per_square_meter_kelvin"])  # fmt: skip
    assert h.cabin_conductance_W_K == pytest.approx(area / films, rel=1e-12)
    assert h.setpoint_C == pytest.approx(hv["te_set_kelvin"] - 273.15, abs=1e-12)
    assert h.control_time_constant_s == pytest.approx(
        cab["heat_capacitance_joules_per_kelvin"] / hv["p_watts_per_kelvin"], rel=1e-12
    )
    assert hv["heat_source"] == "ResistanceHeater"
    assert (h.heater_cop_at_0C, h.heater_cop_per_K) == (1.0, 0.0)
    assert h.heater_max_W == min(hv["pwr_thrml_max_watts"], hv["pwr_aux_for_hvac_max_watts"])
    cop_35 = hv["frac_of_ideal_cop"] * (hv["te_set_kelvin"]) / (308.15 - hv["te_set_kelvin"])
    assert h.ac_cop_at_25C == pytest.approx(cop_35, rel=1e-12)
    assert h.ac_cop_per_K == 0.0
    assert h.ac_max_W == min(hv["pwr_thrml_max_watts"], hv["pwr_aux_for_hvac_max_watts"] * cop_35)


def test_a_heat_pump_cabin_gets_a_cop_line_that_stays_positive():
    """The Model 3 file's heat pump: the COP line through FASTSim's Carnot fraction at -20 and
    0 C, positive over evtherm's whole clamped ambient range."""
    path = require(VEHICLES / "2022 Tesla Model 3 RWD thrml.yaml")
    doc = yaml.safe_load(path.read_text())
    hv = doc["hvac"]["LumpedCabinAndRES"]
    assert hv["cabin_heat_source"] == "HeatPump"
    h = load_params(str(path)).hvac
    frac, cabin_K = hv["frac_of_ideal_cop"], hv["te_set_cab_kelvin"]
    for ambient in (-20.0, 0.0):
        carnot = frac * cabin_K / (cabin_K - 273.15 - ambient)
        assert h.heater_cop_at_0C + h.heater_cop_per_K * ambient == pytest.approx(carnot, rel=1e-12)
    assert h.heater_cop_at_0C - 40.0 * h.heater_cop_per_K > 0.0


def test_constant_motor_efficiency_gives_the_closed_form_loss():
    # battery power P/(eta_tr*eta) = P/eta_tr + c1*P: c1 = (1/eta - 1)/eta_tr, c2 = 0;
    # braking returns |P|*eta_tr*eta; the polynomial takes c1*|P| back, so -P/eff_regen must
    # bring eta_tr*eta*|P| + c1*|P|: 1/eff_regen = eta_tr*eta + c1
    eta, eta_tr = 0.9, 0.95
    grid = np.array([0.0, 0.5, 1.0])
    c1, c2, inverse_regen = fit_motor_losses(grid, np.full(3, eta), "Linear", 80e3, eta_tr)
    assert c1 == pytest.approx((1 / eta - 1) / eta_tr, rel=1e-9)
    assert c2 == pytest.approx(0.0, abs=1e-15)
    assert inverse_regen == pytest.approx(eta_tr * eta + c1, rel=1e-9)


def test_constant_battery_efficiency_is_matched_at_one_c():
    params = load_params(str(LEAF))
    eff = 0.9848857801796105
    current = params.battery.capacity_Ah  # 1C
    power = params.battery.voltage_V * current
    assert params.battery.resistance_ohm * current**2 == pytest.approx(power * (1 / eff - 1))
    assert params.thermal.resistance_ohm == params.battery.resistance_ohm


def test_file_without_thermal_block_uses_the_named_scaled_default():
    params = load_params(str(require(VEHICLES / "2022_Renault_Zoe_ZE50_R135.yaml")))
    assert params.sources["thermal.heat_capacity_J_K"].startswith("default: scaled")
    # 196.776 MJ = 54.66 kWh, at the Bolt file's 193522 J/K per 66 kWh
    assert params.thermal.heat_capacity_J_K == pytest.approx(193522.10 / 66 * 54.66, rel=1e-3)
    assert "fastsim.cabin" not in params.sources


def test_loss_polynomial_and_accessory_at_constant_speed():
    # flat road, constant 20 m/s: P_wheel = (M g mu + rho Cd A v^2/2) v, efficiencies 1
    values = {
        "vehicle.mass_kg": 1500.0, "vehicle.rolling_resistance": 0.01,
        "vehicle.drag_coefficient": 0.3, "vehicle.frontal_area_m2": 2.0,
        "vehicle.air_density_kg_m3": 1.2, "vehicle.gravity_m_s2": 9.81,
        "powertrain.efficiency_drive": 1.0, "powertrain.efficiency_regen": 1.0,
        "powertrain.aux_current_A": 0.0, "powertrain.loss_noload_W": 100.0,
        "powertrain.loss_linear": 0.05, "powertrain.loss_quadratic_per_W": 2e-6,
        "powertrain.accessory_power_W": 300.0, "battery.voltage_curve": None,
        "battery.resistance_ohm": 0.0, "vehicle.air_density_from_ambient": 0.0,
        "vehicle.road_load_A_N": None, "vehicle.road_load_B_N_per_mps": None,
        "vehicle.road_load_C_N_per_mps2": None, "vehicle.rotating_mass_factor": 1.0,
        "battery.activation_energy_J_mol": 0.0, "battery.cutoff_voltage_V": 0.0,
        "battery.discharge_power_limit_W": 0.0, "battery.charge_power_limit_W": 0.0,
    }  # fmt: skip
    params = load_params("nissan-leaf-2013").with_values(values)
    v = 20.0
    wheel = (1500 * 9.81 * 0.01 + 0.5 * 1.2 * 0.3 * 2.0 * v**2) * v
    expected = wheel + 100 + 0.05 * wheel + 2e-6 * wheel**2 + 300
    t = np.arange(0.0, 101.0)
    result = simulate(Cycle(t, np.full(t.size, v), name="c20"), params)
    power = result.timeseries["power_W"].to_numpy()
    np.testing.assert_allclose(power[1:], expected, rtol=1e-12)


def test_bad_vehicle_files_name_the_field(tmp_path):
    doc = _leaf_doc()
    del doc["chassis"]["drag_coef"]
    with pytest.raises(ParameterError, match=r"chassis\.drag_coef"):
        fastsim_document(doc, origin="leaf.yaml")
    doc = _leaf_doc()
    doc["pt_type"] = {"Conventional": {}}
    with pytest.raises(ParameterError, match="battery-electric"):
        fastsim_document(doc, origin="car.yaml")
    bad = tmp_path / "bad.yaml"
    bad.write_text("name: [unclosed\n")
    with pytest.raises(ParameterError, match="bad.yaml: not valid YAML"):
        load_params(str(bad))
    with pytest.raises(ParameterError, match="not found"):
        load_params(str(tmp_path / "absent.yaml"))


def test_fastsim_cycle_fallback_without_a_cycles_dir(monkeypatch):
    pytest.importorskip("fastsim", reason="the fastsim extra is not installed")
    monkeypatch.delenv("EVTHERM_CYCLES_DIR", raising=False)
    for key in ("udds", "hwfet"):
        cycle = standard_cycle(key)
        reference = read_cycle_file(require(CYCLES_DIR / f"{key}.csv"))
        np.testing.assert_array_equal(cycle.time_s, reference.time_s)
        np.testing.assert_array_equal(cycle.speed_mps, reference.speed_mps)


def _fastsim_wh_per_km(fsim, vehicle_path, cycle_path) -> float:
    vehicle = fsim.Vehicle.from_file(str(vehicle_path))
    sd = fsim.SimDrive(vehicle, fsim.Cycle.from_file(str(cycle_path)))
    sd.run()
    frame = sd.to_dataframe()
    energy = [c for c in frame.columns if c.endswith("res.history.energy_out_electrical_joules")]
    joules = float(np.asarray(frame[energy[0]])[-1])
    metres = float(np.asarray(frame["veh.history.dist_meters"])[-1])
    return joules / 3600 / (metres / 1000)


def _evtherm_wh_per_km(vehicle_path, cycle_path, rate_hz: float) -> float:
    cycle = read_cycle_file(cycle_path)
    t = np.arange(cycle.time_s[0], cycle.time_s[-1] + 1e-9, 1.0 / rate_hz)
    fine = Cycle(t, np.interp(t, cycle.time_s, cycle.speed_mps), name=cycle_path.stem)
    return simulate(fine, load_params(str(vehicle_path))).summary["consumption_Wh_per_km"]


@pytest.mark.parametrize("name", FILES)
def test_side_by_side_with_fastsim_within_five_percent(name):
    fsim = pytest.importorskip("fastsim", reason="the fastsim extra is not installed")
    vehicle = require(VEHICLES / name)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        for cycle in ("udds", "hwfet"):
            path = require(CYCLES_DIR / f"{cycle}.csv")
            reference = _fastsim_wh_per_km(fsim, vehicle, path)
            if name.startswith("2016 Nissan Leaf") and cycle == "udds":
                assert reference == pytest.approx(FASTSIM_LEAF_UDDS_WH_KM, abs=0.05)
            # the plain 1 Hz cycle, as a user runs it
            ours = _evtherm_wh_per_km(vehicle, path, rate_hz=1.0)
            assert ours == pytest.approx(reference, rel=0.05), (name, cycle, ours, reference)


def test_motor_loss_fit_stays_non_negative_up_to_the_rating():
    # efficiency rising steeply with power: an unconstrained quadratic would go negative
    grid = np.array([0.0, 0.1, 0.3, 1.0])
    eff = np.array([0.70, 0.90, 0.97, 0.99])
    p_max, eta_tr = 100e3, 0.95
    c1, c2, _ = fit_motor_losses(grid, eff, "Linear", p_max, eta_tr)
    p = np.linspace(0, p_max * eta_tr, 1001)
    assert np.all(c1 * p + c2 * p**2 >= -1e-6)
    assert c1 > 0


def test_a_big_motor_is_fitted_where_the_cycles_run():
    # same table as a fraction of the rating, a motor three times bigger: at the same wheel
    # power it runs at a third of the fraction, less efficiently; the fit over the same
    # absolute wheel powers (0-40 kW) must see that and give a larger loss
    grid = np.array([0.0, 0.1, 0.2, 1.0])
    eff = np.array([0.80, 0.90, 0.95, 0.95])
    small, _, _ = fit_motor_losses(grid, eff, "Linear", 80e3, 1.0)
    big, c2, _ = fit_motor_losses(grid, eff, "Linear", 240e3, 1.0)
    assert c2 == 0.0
    # by hand, big motor: 0-40 kW is fraction 0-1/6, eta = 0.8 + x (x <= 0.1), 0.9 + (x-0.1)/2
    p = np.linspace(0, 40e3, 401)[1:]
    x = p / 240e3
    eta = np.where(x <= 0.1, 0.8 + x, 0.9 + 0.5 * (x - 0.1))
    # the loss per watt 1/eta - 1 falls with power (c2 = 0): c1 is its mean over the grid
    assert big == pytest.approx(np.mean(1 / eta - 1), rel=1e-9)
    assert big > small


def test_the_fitted_sets_pass_the_parameter_check():
    # c0, c2 >= 0 for every file: load_params runs the check that refuses a loss polynomial
    # giving negative battery power at positive wheel power
    for name in FILES:
        params = load_params(str(require(VEHICLES / name)))
        pt = params.powertrain
        assert pt.loss_noload_W == 0.0 and pt.loss_quadratic_per_W >= 0.0, name
        assert pt.loss_linear > 0.0, name

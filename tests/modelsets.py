"""Parameter sets shared by the engine tests, fixed here so that they do not depend on the
preset's current numbers (the presets are refined as data come in)."""

from __future__ import annotations

from evtherm import load_params

LEAF = "nissan-leaf-2013"
#: The paper's vehicle and current model (Table 2 rows; the Leaf preset before issue 11) with
#: every response to temperature and load switched off, for tests whose reference is the
#: paper's equations.
PAPER_TERMS = {
    "vehicle.mass_kg": 1285.0,
    "vehicle.rotating_mass_factor": 1.15,
    "vehicle.rolling_resistance": 0.0,
    "vehicle.drag_coefficient": 0.2475,
    "vehicle.frontal_area_m2": 2.27,
    "vehicle.air_density_kg_m3": 1.2,
    "vehicle.gravity_m_s2": 10.0,
    "vehicle.road_load_A_N": None,
    "vehicle.road_load_B_N_per_mps": None,
    "vehicle.road_load_C_N_per_mps2": None,
    "vehicle.air_density_from_ambient": 0.0,
    "vehicle.interval_speed": 0.0,
    "vehicle.rolling_resistance_per_K": 0.0,
    "powertrain.aux_current_A": 8.685,
    "powertrain.efficiency_drive": 0.8314,
    "powertrain.efficiency_regen": 1.048,
    "powertrain.loss_noload_W": 0.0,
    "powertrain.loss_linear": 0.0,
    "powertrain.loss_quadratic_per_W": 0.0,
    "powertrain.accessory_power_W": 0.0,
    "battery.activation_energy_J_mol": 0.0,
    "battery.ocv_temperature_shift": 0.0,
    "battery.resistance_soc_factor": None,
    "battery.cutoff_voltage_V": 0.0,
    "battery.charge_power_limit_W": 0.0,
    "battery.discharge_power_limit_W": 0.0,
}
#: The paper's terms with a constant-voltage pack and no resistance (the cabin tests' base: the
#: pack's current is then the power over the voltage, with no ohmic heat).
PAPER_CONSTANT_V = {**PAPER_TERMS, "battery.resistance_ohm": 0.0, "battery.voltage_curve": None}
#: The Leaf preset's vehicle with a constant-voltage battery and fixed thermal values.
BASE_VALUES = {
    **PAPER_TERMS,
    "battery.voltage_curve": None,
    "battery.voltage_V": 360.0,
    "battery.resistance_ohm": 0.0,
    "battery.capacity_Ah": 56.0,
    "thermal.heat_capacity_J_K": 200000.0,
    "thermal.conductance_W_K": 10.0,
    "thermal.resistance_ohm": 0.08,
    "thermal.entropic_V_K": 0.0096,
    "thermal.heat_offset_W": 0.0,
    "thermal.ambient_C": 22.0,
}
#: A monotone pack voltage table for the coupled-voltage cases.
TABLE = {
    "type": "table",
    "soc_pct": [0, 10, 50, 90, 100],
    "voltage_V": [300.0, 335.0, 360.0, 385.0, 398.0],
}


def base_params():
    """The Leaf preset's vehicle with a constant-voltage battery and fixed thermal values."""
    return load_params(LEAF).with_values(BASE_VALUES)


def paper_leaf():
    """The Leaf preset with every response to temperature and load switched off: the paper's
    model, for tests whose reference is the paper's equations."""
    return load_params(LEAF).with_values(PAPER_TERMS)

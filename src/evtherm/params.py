"""Parameter groups, validation, presets and TOML files.

A parameter set (:class:`Params`) has one group per model part: ``vehicle``, ``powertrain``,
``battery``, ``thermal``, ``btms`` and ``hvac`` (the cabin and its climate control). Keys are
the contract of ``../shared/docs/architecture.md`` (``vehicle.mass_kg``,
``thermal.conductance_W_K``, ...); every key carries its unit in its name.

In a TOML file a value is either a plain number or an inline table that also says where it comes
from, ``mass_kg = { value = 1285, source = "paper, Table 2" }``. Presets use the second form so
that every number has a source.
"""

from __future__ import annotations

import dataclasses
import difflib
import math
import numbers
import tomllib
from dataclasses import dataclass, field, fields
from importlib import resources
from pathlib import Path
from typing import Any

import numpy as np

from . import guards
from .errors import InputError, ParameterError

PRESETS_PACKAGE = "evtherm.presets"
DEFAULT_PRESET = "nissan-leaf-2013"


def _show(value) -> str:
    """A value for a message: short, never a numpy repr or 17 digits."""
    return guards.number_text(value)


def _finite(where: str, value: float) -> None:
    if isinstance(value, bool) or not isinstance(value, int | float):
        # None from a dict, "none" from --set: a required value that is not a number
        raise ParameterError(f"{where} = {value!r}: expected a number")
    if not math.isfinite(value):
        raise ParameterError(f"{where} = {_show(value)}: expected a finite number")


def _positive(where: str, value: float) -> None:
    _finite(where, value)
    if value <= 0:
        raise ParameterError(f"{where} = {_show(value)}: expected a value > 0")


def _non_negative(where: str, value: float) -> None:
    _finite(where, value)
    if value < 0:
        raise ParameterError(f"{where} = {_show(value)}: expected a value >= 0")


def _within(where: str, value: float, low: float, high: float, *, open_low: bool = False) -> None:
    _finite(where, value)
    below = value <= low if open_low else value < low
    if below or value > high:
        bracket = "(" if open_low else "["
        raise ParameterError(
            f"{where} = {_show(value)}: expected a value in {bracket}{low}, {high}]"
        )


@dataclass(frozen=True)
class VehicleParams:
    """Longitudinal vehicle model (seed paper Eq. 9, 10; road-load form as an alternative).

    When ``road_load_A_N`` is set, the force uses the coast-down form
    ``F = A + B*V + C*V*|V| + k*M*a + M*g*sin(alpha)`` with ``mass_kg`` the test mass, and the
    rolling resistance, drag coefficient and frontal area are not used.

    ``air_density_from_ambient = 1`` computes the air density at every step from the ambient
    temperature and the pressure at the elevation (the drive's ``elevation_m`` channel, else
    ``elevation_m``): ``rho = p(h)/(287.05*T_amb)`` (:func:`evtherm.vehicle.air_density_kg_m3`).
    With 0 (the default, the paper) the constant ``air_density_kg_m3`` is used. In the road-load
    form the drag coefficient ``C`` is taken as measured at ``air_density_kg_m3`` and scales with
    ``rho/air_density_kg_m3``.

    ``rolling_resistance_per_K`` (0 = off) makes the rolling resistance rise in the cold:
    ``mu(T_amb) = mu * max(0, 1 + rolling_resistance_per_K*(rolling_reference_temperature_C -
    T_amb))`` (:func:`evtherm.vehicle.rolling_temperature_factor`); in the road-load form the
    constant term ``A`` takes the same factor. ISO 28580 corrects tyre rolling-resistance
    measurements by 0.008 per K around 25 C; the i3 trips give 0.028 per K for tyres and
    drivetrain together (docs/validation.md).

    ``interval_speed = 1`` computes each step's force and power from the mean speed and the
    acceleration of the interval the step is held over, so that the inertia power integrates
    to the kinetic-energy change at any step; 0 (the default, the paper) uses the sample speed
    and the backward difference of Eq. 15 (:func:`evtherm.vehicle.step_motion`).
    """

    mass_kg: float = 1285.0
    rotating_mass_factor: float = 1.15
    rolling_resistance: float = 0.0
    drag_coefficient: float = 0.2475
    frontal_area_m2: float = 2.27
    air_density_kg_m3: float = 1.2
    gravity_m_s2: float = 10.0
    road_load_A_N: float | None = None
    road_load_B_N_per_mps: float | None = None
    road_load_C_N_per_mps2: float | None = None
    air_density_from_ambient: float = 0.0
    elevation_m: float = 0.0
    interval_speed: float = 0.0
    rolling_resistance_per_K: float = 0.0
    rolling_reference_temperature_C: float = 25.0

    def validate(self) -> None:
        _positive("vehicle.mass_kg", self.mass_kg)
        _within("vehicle.rotating_mass_factor", self.rotating_mass_factor, 1.0, 3.0)
        _within("vehicle.rolling_resistance", self.rolling_resistance, 0.0, 0.5)
        _within("vehicle.drag_coefficient", self.drag_coefficient, 0.0, 3.0)
        _positive("vehicle.frontal_area_m2", self.frontal_area_m2)
        _positive("vehicle.air_density_kg_m3", self.air_density_kg_m3)
        _positive("vehicle.gravity_m_s2", self.gravity_m_s2)
        road_load = (self.road_load_A_N, self.road_load_B_N_per_mps, self.road_load_C_N_per_mps2)
        given = [v is not None for v in road_load]
        if any(given) and not all(given):
            raise ParameterError(
                "vehicle.road_load_A_N, vehicle.road_load_B_N_per_mps and "
                "vehicle.road_load_C_N_per_mps2 must be given together (coast-down coefficients)"
            )
        if all(given):
            _non_negative("vehicle.road_load_A_N", self.road_load_A_N)
            _finite("vehicle.road_load_B_N_per_mps", self.road_load_B_N_per_mps)
            _non_negative("vehicle.road_load_C_N_per_mps2", self.road_load_C_N_per_mps2)
        _flag("vehicle.air_density_from_ambient", self.air_density_from_ambient)
        _within("vehicle.elevation_m", self.elevation_m, -500.0, 9000.0)
        _flag("vehicle.interval_speed", self.interval_speed)
        _within("vehicle.rolling_resistance_per_K", self.rolling_resistance_per_K, 0.0, 0.1)
        _within(
            "vehicle.rolling_reference_temperature_C",
            self.rolling_reference_temperature_C,
            -40.0,
            60.0,
        )

    @property
    def uses_road_load(self) -> bool:
        return self.road_load_A_N is not None


@dataclass(frozen=True)
class PowertrainParams:
    """Power balance between battery and wheels (seed paper Eq. 11 to 13, plus losses).

    Battery-side electrical power of the drive (:func:`evtherm.powertrain.battery_power_W`):
    ``P_batt = P_wheel/eps + loss_noload_W + loss_linear*|P_wheel| +
    loss_quadratic_per_W*P_wheel**2`` with ``eps = efficiency_drive`` while driving and
    ``efficiency_regen`` while braking; all three loss terms 0 is the paper.
    ``accessory_power_W`` is a 12 V load drawn as power from the pack (``aux_current_A`` stays:
    the paper's constant current of the other loads).
    """

    aux_current_A: float = 8.685
    efficiency_drive: float = 0.8314
    efficiency_regen: float = 1.048
    loss_noload_W: float = 0.0
    loss_linear: float = 0.0
    loss_quadratic_per_W: float = 0.0
    accessory_power_W: float = 0.0

    def validate(self) -> None:
        _finite("powertrain.aux_current_A", self.aux_current_A)
        _finite("powertrain.accessory_power_W", self.accessory_power_W)
        _within("powertrain.efficiency_drive", self.efficiency_drive, 0.0, 1.0, open_low=True)
        _finite("powertrain.efficiency_regen", self.efficiency_regen)
        if self.efficiency_regen < 1.0:
            raise ParameterError(
                f"powertrain.efficiency_regen = {_show(self.efficiency_regen)}: expected a value "
                ">= 1 (Eq. 13 divides by it: 1/efficiency_regen of the braking power reaches the "
                "battery)"
            )
        _check_losses(self)


@dataclass(frozen=True)
class BatteryParams:
    """Pack capacity, voltage and state of charge (seed paper Eq. 7, 21 and Section 5).

    ``voltage_V`` is the constant pack voltage used when no ``voltage_curve`` is given;
    ``voltage_curve`` is a table as read from TOML (see :mod:`evtherm.battery`).
    ``resistance_ohm`` is the pack resistance of the terminal-voltage drop ``U = U_oc - R*i``
    at ``reference_temperature_C``.

    Responses to temperature and load (each off by default; off is the paper):

    - ``activation_energy_J_mol`` > 0: Arrhenius factor
      ``f(T) = exp(E_a/8.314*(1/T - 1/T_ref))`` on ``resistance_ohm`` and on
      ``thermal.resistance_ohm`` (one factor for the voltage drop and the ohmic heat).
    - ``resistance_soc_factor = {soc_pct = [...], factor = [...]}``: a relative resistance
      ``f_SOC`` against SOC (linear between the points, flat beyond), multiplying the same one
      factor: ``R(T, SOC) = R_ref f_T(T) f_SOC(SOC)``
      (:func:`evtherm.battery.resistance_soc_table`).
    - ``ocv_temperature_shift = 1``: ``U_oc(SOC, T) = U_oc(SOC) + dU/dT*(T - T_ref)`` with
      ``dU/dT = -thermal.entropic_V_K`` (the coefficient of the entropic heat).
    - ``cutoff_voltage_V`` > 0: a discharge ends when the terminal voltage falls below it.
    - ``charge_power_limit_W``, ``discharge_power_limit_W`` > 0: BMS limits on the terminal
      power, derated against SOC and temperature (:mod:`evtherm.bms`).
    """

    capacity_Ah: float = 56.0
    voltage_V: float = 360.0
    resistance_ohm: float = 0.0
    soc_initial_pct: float = 97.0
    soc_floor_pct: float = 0.0
    voltage_curve: dict | None = None
    activation_energy_J_mol: float = 0.0
    resistance_soc_factor: dict | None = None
    reference_temperature_C: float = 25.0
    ocv_temperature_shift: float = 0.0
    cutoff_voltage_V: float = 0.0
    charge_power_limit_W: float = 0.0
    discharge_power_limit_W: float = 0.0
    charge_taper_soc_pct: float = 90.0
    discharge_taper_soc_pct: float = 10.0
    limit_cold_C: float = 0.0
    limit_warm_C: float = 15.0
    charge_limit_cold_fraction: float = 0.2
    discharge_limit_cold_fraction: float = 0.6
    discharge_limit_floor_fraction: float = 0.3

    def validate(self) -> None:
        _positive("battery.capacity_Ah", self.capacity_Ah)
        _positive("battery.voltage_V", self.voltage_V)
        _non_negative("battery.resistance_ohm", self.resistance_ohm)
        _within("battery.soc_initial_pct", self.soc_initial_pct, 0.0, 100.0)
        _within("battery.soc_floor_pct", self.soc_floor_pct, 0.0, 100.0)
        if self.voltage_curve is not None:
            guards.check_voltage_curve(self.curve(), "battery.voltage_curve")
        _within(
            "battery.activation_energy_J_mol", self.activation_energy_J_mol, 0.0,
            MAX_ACTIVATION_ENERGY_J_MOL,
        )  # fmt: skip
        _within("battery.reference_temperature_C", self.reference_temperature_C, -40.0, 80.0)
        self.resistance_soc()
        _flag("battery.ocv_temperature_shift", self.ocv_temperature_shift)
        _non_negative("battery.cutoff_voltage_V", self.cutoff_voltage_V)
        if self.cutoff_voltage_V > 0:
            full_V = float(self.curve().open_circuit_V(100.0))
            if self.cutoff_voltage_V >= full_V:
                raise ParameterError(
                    f"battery.cutoff_voltage_V = {self.cutoff_voltage_V!r}: expected a value below "
                    f"the open-circuit voltage at full charge ({full_V:.4g} V at "
                    f"{self.reference_temperature_C:g} C); no discharge could start"
                )
        _non_negative("battery.charge_power_limit_W", self.charge_power_limit_W)
        _non_negative("battery.discharge_power_limit_W", self.discharge_power_limit_W)
        _within("battery.charge_taper_soc_pct", self.charge_taper_soc_pct, 0.0, 100.0)
        _within("battery.discharge_taper_soc_pct", self.discharge_taper_soc_pct, 0.0, 100.0)
        _within("battery.limit_cold_C", self.limit_cold_C, -60.0, 80.0)
        _within("battery.limit_warm_C", self.limit_warm_C, -60.0, 80.0)
        if self.limit_warm_C < self.limit_cold_C:
            raise ParameterError(
                f"battery.limit_warm_C = {self.limit_warm_C!r}: expected a value >= "
                f"battery.limit_cold_C = {self.limit_cold_C!r}"
            )
        _within("battery.charge_limit_cold_fraction", self.charge_limit_cold_fraction, 0.0, 1.0)
        _within(
            "battery.discharge_limit_cold_fraction", self.discharge_limit_cold_fraction, 0.0, 1.0
        )
        _within(
            "battery.discharge_limit_floor_fraction", self.discharge_limit_floor_fraction,
            0.0, 1.0, open_low=True,
        )  # fmt: skip

    def resistance_soc(self) -> tuple[np.ndarray, np.ndarray]:
        """``(soc_pct, factor)`` of ``resistance_soc_factor``, checked (empty arrays: off)."""
        from . import battery

        cached = self.__dict__.get("_resistance_soc")
        if cached is None:
            cached = battery.resistance_soc_table(
                self.resistance_soc_factor, where="battery.resistance_soc_factor"
            )
            object.__setattr__(self, "_resistance_soc", cached)
        return cached

    def curve(self):
        """The pack open-circuit voltage curve (a constant one when none is set)."""
        from . import battery

        if self.voltage_curve is None:
            return battery.ConstantVoltage(self.voltage_V)
        return battery.curve_from_dict(self.voltage_curve, where="battery.voltage_curve")


@dataclass(frozen=True)
class ThermalParams:
    """Lumped heat balance of the pack (seed paper Eq. 1 to 6)."""

    heat_capacity_J_K: float = 200000.0
    conductance_W_K: float = 70.0
    resistance_ohm: float = 0.0
    entropic_V_K: float = -73.0
    heat_offset_W: float = 8923.0
    ambient_C: float = 22.0
    initial_C: float | None = None

    def validate(self) -> None:
        _positive("thermal.heat_capacity_J_K", self.heat_capacity_J_K)
        _non_negative("thermal.conductance_W_K", self.conductance_W_K)
        _non_negative("thermal.resistance_ohm", self.resistance_ohm)
        _finite("thermal.entropic_V_K", self.entropic_V_K)
        _finite("thermal.heat_offset_W", self.heat_offset_W)
        _within("thermal.ambient_C", self.ambient_C, -80.0, 80.0)
        if self.initial_C is not None:
            _within("thermal.initial_C", self.initial_C, -80.0, 150.0)


@dataclass(frozen=True)
class BtmsParams:
    """Battery thermal management: a thermostat with hysteresis (off unless set).

    Heating switches on below ``heating_setpoint_C - hysteresis_K/2`` and off above
    ``heating_setpoint_C + hysteresis_K/2``; cooling switches on above
    ``cooling_setpoint_C + hysteresis_K/2`` and off below ``cooling_setpoint_C - hysteresis_K/2``.
    ``heating_power_W`` and ``cooling_power_W`` are thermal powers into and out of the pack; the
    electrical power drawn from the pack is the thermal power divided by the coefficient of
    performance. While cooling, ``cooling_conductance_W_K`` is added to the pack conductance
    (a cooling plate) and the coolant is at ``coolant_C``.
    """

    heating_setpoint_C: float | None = None
    cooling_setpoint_C: float | None = None
    hysteresis_K: float = 2.0
    heating_power_W: float = 0.0
    cooling_power_W: float = 0.0
    cop_heating: float = 1.0
    cop_cooling: float = 2.5
    cooling_conductance_W_K: float = 0.0
    coolant_C: float = 20.0

    def validate(self) -> None:
        if self.heating_setpoint_C is not None:
            _within("btms.heating_setpoint_C", self.heating_setpoint_C, -60.0, 80.0)
        if self.cooling_setpoint_C is not None:
            _within("btms.cooling_setpoint_C", self.cooling_setpoint_C, -60.0, 80.0)
        if (
            self.heating_setpoint_C is not None
            and self.cooling_setpoint_C is not None
            and self.heating_setpoint_C + self.hysteresis_K / 2
            >= self.cooling_setpoint_C - self.hysteresis_K / 2
        ):
            raise ParameterError(
                f"btms.heating_setpoint_C = {self.heating_setpoint_C!r} and "
                f"btms.cooling_setpoint_C = {self.cooling_setpoint_C!r}: the heating band must lie "
                f"below the cooling band (hysteresis_K = {self.hysteresis_K!r})"
            )
        _non_negative("btms.hysteresis_K", self.hysteresis_K)
        _non_negative("btms.heating_power_W", self.heating_power_W)
        _non_negative("btms.cooling_power_W", self.cooling_power_W)
        _positive("btms.cop_heating", self.cop_heating)
        _positive("btms.cop_cooling", self.cop_cooling)
        _non_negative("btms.cooling_conductance_W_K", self.cooling_conductance_W_K)
        _within("btms.coolant_C", self.coolant_C, -60.0, 80.0)


#: Ambient range over which a COP line must stay positive (and where it is evaluated) [C].
HVAC_COP_AMBIENT_RANGE_C = (-40.0, 60.0)


@dataclass(frozen=True)
class HvacParams:
    """The cabin and its climate control, and the heater's path into the pack (issue 12).

    Off unless ``enabled = 1``: the cabin is one lumped mass,
    ``C_cab dT_cab/dt = UA_cab (T_amb - T_cab) + Q_solar + Q_internal + Q_cabin``, integrated
    exactly over each step with the heat held from its start (as the pack). The controller asks
    for ``Q = UA_cab (T_cab - T_amb) - Q_solar - Q_internal + C_cab/tau (T_set - T_cab)`` (hold
    the cabin against its losses and close the gap with time constant ``tau``), which the heater
    (``Q > 0``, up to ``heater_max_W`` of heat) or the A/C (``Q < 0``, up to ``ac_max_W``)
    delivers. The heater's heat goes a share ``heater_to_pack_fraction`` into the pack and the
    rest into the cabin (the BMW i3's coolant loop); its electrical power is the heat over
    ``COP_h(T_amb) = heater_cop_at_0C + heater_cop_per_K T_amb`` (a PTC heater: 1 and 0; a heat
    pump: above 1, rising with the ambient), the A/C's over
    ``COP_c(T_amb) = ac_cop_at_25C + ac_cop_per_K (T_amb - 25)``; both COPs are evaluated at the
    ambient clamped to -40..60 C and must be positive there. The electrical power is drawn from
    the pack (added to the demand, ``hvac_power_W``).

    ``heater_to_pack_fraction`` also applies with the cabin off, to a drive's measured heater
    power (``evtherm validate --hvac logged``: the heat input of ``--heating-gain``).

    ``heater_loop = 1`` (off by default) puts the heater's coolant loop between the heater and
    the cabin (the BMW i3's PTC heater warms a water loop and its heater core warms the cabin
    air): a second node of heat capacity ``loop_heat_capacity_J_K`` at ``T_loop``, coupled to
    the cabin through the heater core's ``heater_core_conductance_W_K`` ``k``::

        C_cab dT_cab/dt = UA_cab (T_amb - T_cab) + Q_solar + Q_internal + k (T_loop - T_cab) - Q_c
        C_loop dT_loop/dt = (1 - f) Q_h - k (T_loop - T_cab)

    The controller then asks the loop for the supply temperature that delivers the cabin's
    demand ``Q`` (above), ``T_sup = min(T_cab + Q/k, loop_supply_max_C)``, and the heater
    tracks it: ``Q_h = min(max(k (T_loop - T_cab) + C_loop/loop_time_constant_s (T_sup -
    T_loop), 0)/(1 - f), heater_max_W)`` while ``Q > 0``, 0 otherwise. ``loop_initial_C``
    (None: the ambient of the first row, a soaked car) is the loop's start.

    ``blower_conductance_W_K`` ``dk`` (0, the default, is off; the loop only) is the heater
    core's extra conductance of an automatic blower that moves more air at a higher demand:
    ``k_eff = k + dk min(max(Q, 0)/heater_max_W, 1)`` in the core's heat ``k_eff (T_loop -
    T_cab)`` and in the supply ``T_cab + Q/k_eff``; the exact step of the two nodes keeps the
    constant ``k`` in its matrix and holds the blower's extra heat over the step with the heater.

    ``interior_heat_capacity_J_K`` and ``interior_conductance_W_K`` (both > 0 to switch it on;
    0, the default, is off) split the cabin into its air and its interior mass (seats, trim,
    glass): the cabin node above becomes the air the sensor reads, of capacity
    ``cabin_heat_capacity_J_K``, and a third node at ``T_int`` of capacity ``C_int`` exchanges
    ``g (T_cab - T_int)`` with it (``g`` the interior conductance); the interior has no other
    path::

        C_cab dT_cab/dt = UA_cab (T_amb - T_cab) + g (T_int - T_cab) + Q_solar + Q_internal
                          + Q_in - Q_c
        C_int dT_int/dt = g (T_cab - T_int)

    (``Q_in`` the heater's share, or ``k (T_loop - T_cab)`` with the loop). The controller's
    demand then holds the air against both its losses,
    ``Q = UA_cab (T_cab - T_amb) + g (T_cab - T_int) - gains + C_cab/tau (T_set - T_cab)``.
    ``interior_initial_C`` (None: the cabin's start) is the interior's start. ``g -> 0`` or
    ``C_int -> 0`` is the model without it.
    """

    enabled: float = 0.0
    setpoint_C: float = 22.0
    cabin_heat_capacity_J_K: float = 100000.0
    cabin_conductance_W_K: float = 75.0
    cabin_initial_C: float | None = None
    solar_gain_W: float = 0.0
    internal_gain_W: float = 0.0
    control_time_constant_s: float = 180.0
    heater_max_W: float = 5500.0
    ac_max_W: float = 4000.0
    heater_cop_at_0C: float = 1.0
    heater_cop_per_K: float = 0.0
    ac_cop_at_25C: float = 2.5
    ac_cop_per_K: float = 0.0
    heater_to_pack_fraction: float = 0.0
    heater_loop: float = 0.0
    loop_heat_capacity_J_K: float = 20000.0
    heater_core_conductance_W_K: float = 50.0
    loop_supply_max_C: float = 70.0
    loop_time_constant_s: float = 60.0
    loop_initial_C: float | None = None
    blower_conductance_W_K: float = 0.0
    interior_heat_capacity_J_K: float = 0.0
    interior_conductance_W_K: float = 0.0
    interior_initial_C: float | None = None

    def interior(self) -> bool:
        """True when the interior-mass node is on (both its capacity and conductance > 0)."""
        return self.interior_heat_capacity_J_K > 0.0 and self.interior_conductance_W_K > 0.0

    def validate(self) -> None:
        _flag("hvac.enabled", self.enabled)
        _flag("hvac.heater_loop", self.heater_loop)
        _positive("hvac.loop_heat_capacity_J_K", self.loop_heat_capacity_J_K)
        _positive("hvac.heater_core_conductance_W_K", self.heater_core_conductance_W_K)
        _within("hvac.loop_supply_max_C", self.loop_supply_max_C, 0.0, 120.0)
        _positive("hvac.loop_time_constant_s", self.loop_time_constant_s)
        if self.loop_initial_C is not None:
            _within("hvac.loop_initial_C", self.loop_initial_C, -80.0, 120.0)
        _non_negative("hvac.blower_conductance_W_K", self.blower_conductance_W_K)
        _non_negative("hvac.interior_heat_capacity_J_K", self.interior_heat_capacity_J_K)
        _non_negative("hvac.interior_conductance_W_K", self.interior_conductance_W_K)
        if self.interior_initial_C is not None:
            _within("hvac.interior_initial_C", self.interior_initial_C, -80.0, 90.0)
        _within("hvac.setpoint_C", self.setpoint_C, 10.0, 35.0)
        _positive("hvac.cabin_heat_capacity_J_K", self.cabin_heat_capacity_J_K)
        _positive("hvac.cabin_conductance_W_K", self.cabin_conductance_W_K)
        if self.cabin_initial_C is not None:
            _within("hvac.cabin_initial_C", self.cabin_initial_C, -80.0, 90.0)
        _non_negative("hvac.solar_gain_W", self.solar_gain_W)
        _finite("hvac.internal_gain_W", self.internal_gain_W)
        _positive("hvac.control_time_constant_s", self.control_time_constant_s)
        _non_negative("hvac.heater_max_W", self.heater_max_W)
        _non_negative("hvac.ac_max_W", self.ac_max_W)
        low, high = HVAC_COP_AMBIENT_RANGE_C
        for name, at, slope, ref in (
            ("heater_cop", self.heater_cop_at_0C, self.heater_cop_per_K, 0.0),
            ("ac_cop", self.ac_cop_at_25C, self.ac_cop_per_K, 25.0),
        ):
            key = f"hvac.{name}_at_{'0C' if ref == 0.0 else '25C'}"
            _positive(key, at)
            _finite(f"hvac.{name}_per_K", slope)
            worst = min(at + slope * (low - ref), at + slope * (high - ref))
            if worst <= 0:
                raise ParameterError(
                    f"hvac.{name}_per_K = {_show(slope)}: the COP {_show(at)} + {_show(slope)}"
                    f"*(T - {ref:g}) falls to {_show(worst)} within {low:g}..{high:g} C; "
                    "expected a COP > 0 over that range"
                )
        _within("hvac.heater_to_pack_fraction", self.heater_to_pack_fraction, 0.0, 1.0)
        if self.enabled and self.heater_to_pack_fraction >= 1.0 and self.heater_max_W > 0:
            raise ParameterError(
                "hvac.heater_to_pack_fraction = 1: no heater heat would reach the cabin; "
                "expected a value in [0, 1) with hvac.enabled = 1"
            )


#: The heater loop's own keys (inert with ``hvac.heater_loop = 0``).
HVAC_LOOP_KEYS = (
    "loop_heat_capacity_J_K", "heater_core_conductance_W_K", "loop_supply_max_C",
    "loop_time_constant_s", "loop_initial_C", "blower_conductance_W_K",
)  # fmt: skip
#: The interior-mass node's own keys (inert unless its capacity and conductance are > 0).
HVAC_INTERIOR_KEYS = (
    "interior_heat_capacity_J_K", "interior_conductance_W_K", "interior_initial_C",
)  # fmt: skip


def _flag(where: str, value: float) -> None:
    if value not in (0.0, 1.0):
        raise ParameterError(f"{where} = {value!r}: expected 0 (off) or 1 (on)")


#: Upper bound of an Arrhenius activation energy accepted for the pack resistance [J/mol]
#: (Li-ion pack resistance: typically 20-50 kJ/mol).
MAX_ACTIVATION_ENERGY_J_MOL = 100000.0


def _check_losses(pt: PowertrainParams) -> None:
    """Reject a loss polynomial that gives battery power <= 0 at some positive wheel power.

    For ``P > 0``: ``P_batt(P) = c0 + b*P + c2*P^2`` with ``b = 1/eps_drive + c1``. It stays
    positive for every ``P > 0`` iff ``c0 >= 0``, ``c2 >= 0`` and, when ``b < 0``, ``c2 > 0``
    with ``c0 - b^2/(4*c2) > 0`` (the minimum at ``P = -b/(2*c2)``).
    """
    c0, c1, c2 = pt.loss_noload_W, pt.loss_linear, pt.loss_quadratic_per_W
    _finite("powertrain.loss_noload_W", c0)
    _finite("powertrain.loss_linear", c1)
    _finite("powertrain.loss_quadratic_per_W", c2)
    if c0 < 0:
        raise ParameterError(
            f"powertrain.loss_noload_W = {c0:.6g}: expected a value >= 0 (a negative no-load "
            "loss gives negative battery power at small wheel power)"
        )
    if c2 < 0:
        raise ParameterError(
            f"powertrain.loss_quadratic_per_W = {c2:.6g}: expected a value >= 0 (a negative "
            "quadratic loss gives negative battery power at large wheel power)"
        )
    slope = 1.0 / pt.efficiency_drive + c1
    if slope >= 0:
        return
    if c2 == 0 or c0 - slope * slope / (4.0 * c2) <= 0:
        p_bad = 1.0 if c2 == 0 else -slope / (2.0 * c2)
        bound = -1.0 / pt.efficiency_drive
        raise ParameterError(
            f"powertrain.loss_linear = {c1:.6g}: negative battery power at {p_bad:.4g} W of "
            f"wheel power; expected a value > -1/efficiency_drive = {bound:.4g}"
        )


GROUPS: dict[str, type] = {
    "vehicle": VehicleParams,
    "powertrain": PowertrainParams,
    "battery": BatteryParams,
    "thermal": ThermalParams,
    "btms": BtmsParams,
    "hvac": HvacParams,
}

#: Keys whose value is not a scalar number.
_TABLE_KEYS = {"battery.voltage_curve", "battery.resistance_soc_factor"}


@dataclass(frozen=True)
class Params:
    """A complete parameter set: one frozen group per model part, plus provenance."""

    vehicle: VehicleParams = field(default_factory=VehicleParams)
    powertrain: PowertrainParams = field(default_factory=PowertrainParams)
    battery: BatteryParams = field(default_factory=BatteryParams)
    thermal: ThermalParams = field(default_factory=ThermalParams)
    btms: BtmsParams = field(default_factory=BtmsParams)
    hvac: HvacParams = field(default_factory=HvacParams)
    name: str = "custom"
    description: str = ""
    sources: dict[str, str] = field(default_factory=dict)

    def validate(self) -> Params:
        for group in GROUPS:
            getattr(self, group).validate()
        return self

    def inactive_keys(self) -> set[str]:
        """Keys of the responses to temperature and load (issue 11) that have no effect here.

        A term switched off (its switch at 0) makes its own keys and its shape keys inert; a
        preset that does not use a term need neither give nor source them.
        """
        v, pt, b = self.vehicle, self.powertrain, self.battery
        out: set[str] = set()
        if not v.air_density_from_ambient:
            out |= {"vehicle.air_density_from_ambient", "vehicle.elevation_m"}
        if not v.interval_speed:
            out.add("vehicle.interval_speed")
        if v.rolling_resistance_per_K == 0.0:
            out |= {"vehicle.rolling_resistance_per_K", "vehicle.rolling_reference_temperature_C"}
        for key in ("loss_noload_W", "loss_linear", "loss_quadratic_per_W", "accessory_power_W"):
            if getattr(pt, key) == 0.0:
                out.add(f"powertrain.{key}")
        temperature_used = False
        if b.activation_energy_J_mol == 0.0:
            out.add("battery.activation_energy_J_mol")
        else:
            temperature_used = True
        if not b.ocv_temperature_shift:
            out.add("battery.ocv_temperature_shift")
        else:
            temperature_used = True
        if not temperature_used:
            out.add("battery.reference_temperature_C")
        if b.resistance_soc()[0].size == 0:
            out.add("battery.resistance_soc_factor")
        if b.cutoff_voltage_V == 0.0:
            out.add("battery.cutoff_voltage_V")
        charge, discharge = b.charge_power_limit_W > 0, b.discharge_power_limit_W > 0
        if not charge:
            out |= {"battery.charge_power_limit_W", "battery.charge_taper_soc_pct",
                    "battery.charge_limit_cold_fraction"}  # fmt: skip
        if not discharge:
            out |= {"battery.discharge_power_limit_W", "battery.discharge_taper_soc_pct",
                    "battery.discharge_limit_cold_fraction",
                    "battery.discharge_limit_floor_fraction"}  # fmt: skip
        if not (charge or discharge):
            out |= {"battery.limit_cold_C", "battery.limit_warm_C"}
        if not self.hvac.enabled:
            out |= {f"hvac.{f.name}" for f in fields(HvacParams)}
            if self.hvac.heater_to_pack_fraction != 0.0:
                out.discard("hvac.heater_to_pack_fraction")
        if not self.hvac.heater_loop:
            out |= {f"hvac.{k}" for k in HVAC_LOOP_KEYS}
        if not self.hvac.interior():
            out |= {f"hvac.{k}" for k in HVAC_INTERIOR_KEYS}
        return out

    def get(self, key: str) -> Any:
        group, name = split_key(key)
        return getattr(getattr(self, group), name)

    def replace(self, **values: Any) -> Params:
        """A copy with ``{"group.key": value}`` style overrides applied and validated."""
        return self.with_values(values)

    def with_values(self, values: dict[str, Any], source: str | None = None) -> Params:
        changes: dict[str, dict[str, Any]] = {}
        sources = dict(self.sources)
        for key, value in values.items():
            group, name = split_key(key)
            changes.setdefault(group, {})[name] = _coerce(key, value)
            if source is not None:
                sources[key] = source
        groups = {g: dataclasses.replace(getattr(self, g), **c) for g, c in changes.items()}
        return dataclasses.replace(self, sources=sources, **groups).validate()

    def flat(self) -> dict[str, Any]:
        """All keys as ``{"group.key": value}``."""
        out: dict[str, Any] = {}
        for group in GROUPS:
            for f in fields(getattr(self, group)):
                out[f"{group}.{f.name}"] = getattr(getattr(self, group), f.name)
        return out

    def to_toml_dict(self) -> dict:
        doc: dict[str, Any] = {"meta": {"name": self.name}}
        if self.description:
            doc["meta"]["description"] = self.description
        for key, value in self.flat().items():
            if value is None:
                continue
            group, name = split_key(key)
            source = self.sources.get(key)
            if source and key in _TABLE_KEYS:
                doc.setdefault(group, {})[name] = {**value, "source": source}
            elif source:
                doc.setdefault(group, {})[name] = {"value": value, "source": source}
            else:
                doc.setdefault(group, {})[name] = value
        return doc


def all_keys() -> list[str]:
    return [f"{g}.{f.name}" for g, cls in GROUPS.items() for f in fields(cls)]


def split_key(key: str) -> tuple[str, str]:
    """Split ``group.key``, raising a ParameterError that suggests the closest known key."""
    known = all_keys()
    if key in known:
        group, name = key.split(".", 1)
        return group, name
    hint = difflib.get_close_matches(key, known, n=1, cutoff=0.5)
    if not hint and "." not in key:
        hint = difflib.get_close_matches(key, [k.split(".", 1)[1] for k in known], n=1)
        hint = [k for k in known if k.endswith("." + hint[0])] if hint else []
    suggestion = f"; did you mean {hint[0]!r}?" if hint else ""
    raise ParameterError(f"unknown parameter key {key!r}{suggestion} (keys are group.name)")


def _coerce(key: str, value: Any) -> Any:
    if key in _TABLE_KEYS:
        if isinstance(value, str) and value.strip().lower() in {"none", "null", ""}:
            return None  # --set battery.resistance_soc_factor=none: no table
        if value is not None and not isinstance(value, dict):
            raise ParameterError(f"{key}: expected a table, got {_show(value)}")
        return value
    if isinstance(value, np.ndarray) and value.ndim == 0:
        value = value.item()
    if value is None or (isinstance(value, str) and value.strip().lower() in {"none", "null", ""}):
        if key not in _optional_keys():
            raise ParameterError(
                f"{key} = {_show(value)}: an empty value; expected a number (only optional keys "
                "may be left unset)"
            )
        return None
    if isinstance(value, bool | np.bool_):
        raise ParameterError(f"{key} = {_show(value)}: expected a number, got a boolean")
    if isinstance(value, numbers.Real):  # int, float and numpy scalars
        return float(value)
    if isinstance(value, str):
        try:
            return float(value.strip())
        except ValueError:
            pass
    raise ParameterError(f"{key} = {_show(value)}: expected a number")


def _optional_keys() -> set[str]:
    """Keys whose default is None (they may be unset)."""
    return {f"{g}.{f.name}" for g, cls in GROUPS.items() for f in fields(cls) if f.default is None}


def parse_set(assignment: str) -> tuple[str, Any]:
    """Parse a command-line override ``group.key=value``."""
    if "=" not in assignment:
        raise ParameterError(f"--set {assignment!r}: expected GROUP.KEY=VALUE")
    key, value = assignment.split("=", 1)
    key = key.strip()
    split_key(key)
    return key, _coerce(key, value)


def params_from_dict(doc: dict, origin: str = "<dict>") -> Params:
    """Build a validated :class:`Params` from a TOML-like nested dict."""
    if not isinstance(doc, dict):
        raise ParameterError(f"{origin}: expected a table of parameter groups")
    meta = doc.get("meta", {})
    if not isinstance(meta, dict):
        raise ParameterError(f"{origin}: [meta] must be a table")
    values: dict[str, Any] = {}
    sources: dict[str, str] = {}
    for group, table in doc.items():
        if group in {"meta", "notes"}:
            continue
        if group not in GROUPS:
            hint = difflib.get_close_matches(group, list(GROUPS), n=1)
            suggestion = f"; did you mean [{hint[0]}]?" if hint else ""
            raise ParameterError(
                f"{origin}: unknown parameter group [{group}]{suggestion} "
                f"(groups: {', '.join(GROUPS)})"
            )
        if not isinstance(table, dict):
            raise ParameterError(f"{origin}: [{group}] must be a table, got {table!r}")
        for name, raw in table.items():
            key = f"{group}.{name}"
            try:
                split_key(key)
            except ParameterError as exc:
                raise ParameterError(f"{origin}: {exc}") from None
            value = raw
            if isinstance(raw, dict) and key in _TABLE_KEYS and "source" in raw:
                value = {k: v for k, v in raw.items() if k != "source"}
                sources[key] = str(raw["source"])
            elif isinstance(raw, dict) and key not in _TABLE_KEYS:
                if "value" not in raw:
                    raise ParameterError(
                        f"{origin}: {key} is a table without a 'value' entry (expected a number "
                        'or {{ value = ..., source = "..." }})'
                    )
                value = raw["value"]
                if "source" in raw:
                    sources[key] = str(raw["source"])
            try:
                values[key] = _coerce(key, value)
            except ParameterError as exc:
                raise ParameterError(f"{origin}: {exc}") from None
    groups: dict[str, Any] = {}
    for group, cls in GROUPS.items():
        kwargs = {k.split(".", 1)[1]: v for k, v in values.items() if k.startswith(group + ".")}
        groups[group] = cls(**kwargs)
    params = Params(
        **groups,
        name=str(meta.get("name", Path(origin).stem)),
        description=str(meta.get("description", "")),
        sources=sources,
    )
    try:
        return params.validate()
    except ParameterError as exc:
        raise ParameterError(f"{origin}: {exc}") from None


def read_params(path: str | Path) -> Params:
    """Read a parameter file (TOML)."""
    path = Path(path)
    try:
        guards.check_input_file(path, "parameter file")
    except InputError as exc:
        raise ParameterError(str(exc)) from None
    try:
        doc = tomllib.loads(path.read_text(encoding="utf-8"))
    except UnicodeDecodeError as exc:
        raise ParameterError(f"{path}: not a UTF-8 text file ({exc.reason})") from None
    except tomllib.TOMLDecodeError as exc:
        raise ParameterError(f"{path}: not valid TOML: {exc}") from None
    return params_from_dict(doc, origin=str(path))


def write_params(params: Params, path: str | Path, *, header: str | None = None) -> None:
    """Write a parameter file that :func:`read_params` (and ``evtherm simulate``) accepts."""
    import tomli_w

    from .fileio import atomic_write_text

    text = tomli_w.dumps(params.to_toml_dict())
    if header:
        text = "".join(f"# {line}\n" for line in header.splitlines()) + "\n" + text
    atomic_write_text(Path(path), text)


def read_vehicle_file(path: str | Path) -> Params:
    """A FASTSim 3 vehicle file (YAML) as a validated parameter set (:mod:`.fastsim_vehicle`)."""
    from .fastsim_vehicle import read_fastsim_document

    document, notes = read_fastsim_document(path, groups=GROUPS)
    params = params_from_dict(document, origin=str(path))
    return dataclasses.replace(params, sources={**params.sources, **notes})


def preset_names() -> list[str]:
    files = resources.files(PRESETS_PACKAGE).iterdir()
    return sorted(p.name[: -len(".toml")] for p in files if p.name.endswith(".toml"))


def load_preset(name: str) -> Params:
    names = preset_names()
    if name not in names:
        hint = difflib.get_close_matches(name, names, n=1)
        suggestion = f"; did you mean {hint[0]!r}?" if hint else ""
        raise ParameterError(f"unknown preset {name!r}{suggestion} (presets: {', '.join(names)})")
    text = resources.files(PRESETS_PACKAGE).joinpath(f"{name}.toml").read_text(encoding="utf-8")
    return params_from_dict(tomllib.loads(text), origin=f"preset {name}")


def load_params(preset_name_or_path: str | Path | None = None) -> Params:
    """Load a named preset or a TOML parameter file; the default preset when None.

    Parameters
    ----------
    preset_name_or_path : str or path, optional
        A preset name (see ``evtherm presets``), the path of a TOML parameter file, or a FASTSim 3
        vehicle file (``.yaml``; see :mod:`evtherm.fastsim_vehicle`).

    Examples
    --------
    >>> from evtherm import load_params
    >>> load_params("paper-table2").thermal.conductance_W_K
    70.0
    """
    if preset_name_or_path is None:
        return load_preset(DEFAULT_PRESET)
    text = str(preset_name_or_path)
    if text in preset_names():
        return load_preset(text)
    if text.lower().endswith((".yaml", ".yml")):
        return read_vehicle_file(text)
    if text.endswith(".toml") or Path(text).exists():
        return read_params(text)
    return load_preset(text)  # raises with the list of presets

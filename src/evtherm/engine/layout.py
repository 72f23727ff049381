"""Where every number of the compiled engine lives: codes, slots, packers, tables, options.

The kernels take flat float64 vectors. This module names their entries once:

- status, mode, integrator and infeasible-demand codes (``STATUS_*``, ``MODE_*``, ...);
- the per-parameter-set vectors ``scalars`` (``P_*``) and ``vehicle`` (``V_*``), declared as
  ONE table of slots: each slot says which parameter key fills it (or how it is derived), and
  that table generates the packers (:func:`pack_scalars`, :func:`pack_vehicle`) and the keys
  a Monte-Carlo may write straight into packed arrays (:data:`FAST_KEYS`). Adding a parameter
  to the engine is one line here: ``P_NEW = _S.slot("group.key")``;
- the per-run constants the step reads (``K_*``, filled by
  :func:`evtherm.engine.step.run_constants`);
- the output rows (``O_*``), the summary vector (``S_*``), the online state (``X_*``) and
  configuration (``C_*``);
- the open-circuit voltage table handed to the kernels (:func:`ocv_table`);
- the checks of the options every entry point takes (:func:`option_codes`).

Nothing here imports numba: packing a parameter set is plain NumPy.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np

from ..errors import InputError

INTEGRATOR_EXACT = 0
INTEGRATOR_EULER = 1
ON_INFEASIBLE_STOP = 0
ON_INFEASIBLE_CLIP = 1
STATUS_COMPLETE = 0
STATUS_SOC_FLOOR = 1
STATUS_INFEASIBLE = 2
STATUS_TARGET = 3  # a charge reached its target SOC or its cut-off current
STATUS_VOLTAGE_CUTOFF = 4  # the terminal voltage under load fell below battery.cutoff_voltage_V
STATUS_NAMES = {
    STATUS_COMPLETE: "complete",
    STATUS_SOC_FLOOR: "soc-floor",
    STATUS_INFEASIBLE: "infeasible",
    STATUS_TARGET: "target",
    STATUS_VOLTAGE_CUTOFF: "voltage-cutoff",
}
#: What the BMS limits did to a row's current (the ``limit`` output, bits).
LIMIT_NONE = 0
LIMIT_REGEN = 1  # the charge limit cut it: the friction brakes take the rest
LIMIT_TRACE_MISS = 2  # the discharge limit cut it: the car cannot follow the trace
MODE_OFF = 0
MODE_HEAT = 1
MODE_COOL = 2


# --------------------------------------------------------------------------------------------
# The slot table: parameter key -> slot of a packed vector
# --------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class Slot:
    """One entry of a packed vector.

    ``key`` is the parameter key that fills it (None: derived); ``derive(params)`` computes a
    derived value, ``default`` is the value otherwise (a run option such as the charge cap
    sets it later). ``fast``: a Monte-Carlo may overwrite the packed entry directly (the value
    enters nothing else of the packing).
    """

    vector: str
    index: int
    name: str
    key: str | None
    derive: Callable[[Any], float] | None
    default: float
    fast: bool


class _Vector:
    """Declares the slots of one packed vector, in order."""

    def __init__(self, name: str) -> None:
        self.name = name
        self.slots: list[Slot] = []

    def slot(
        self,
        name: str,
        key: str | None = None,
        *,
        derive: Callable[[Any], float] | None = None,
        default: float = 0.0,
        fast: bool | None = None,
    ) -> int:
        index = len(self.slots)
        fast = key is not None and derive is None if fast is None else fast
        self.slots.append(Slot(self.name, index, name, key, derive, default, fast))
        return index

    @property
    def size(self) -> int:
        return len(self.slots)

    def pack(self, params, copy: bool = True) -> np.ndarray:
        """The vector of ``params``, computed once per parameter set (the set is immutable)
        and kept on it; a copy is returned, so callers may set run options in it.

        ``copy=False`` returns the kept vector for a kernel that only reads it (writable to
        NumPy, so that numba types it as every other caller's vector: one compiled version;
        :func:`evtherm.simulate` passes it so, and never writes to it)."""
        attr = f"_packed_{self.name}"
        if not copy:
            shared = params.__dict__.get(attr + "_shared")
            if shared is None:
                shared = self.pack(params)
                object.__setattr__(params, attr + "_shared", shared)
            return shared
        cached = params.__dict__.get(attr)
        if cached is None:
            values = []
            for s in self.slots:
                if s.derive is not None:
                    values.append(s.derive(params))
                elif s.key is not None:
                    values.append(params.get(s.key))
                else:
                    values.append(s.default)
            cached = np.array(values, dtype=float)
            cached.flags.writeable = False
            object.__setattr__(params, attr, cached)
        return cached.copy()


def _heat_on(p) -> float:
    bt = p.btms
    if bt.heating_setpoint_C is not None and bt.heating_power_W > 0:
        return bt.heating_setpoint_C - bt.hysteresis_K / 2
    return -math.inf


def _heat_off(p) -> float:
    bt = p.btms
    if bt.heating_setpoint_C is not None and bt.heating_power_W > 0:
        return bt.heating_setpoint_C + bt.hysteresis_K / 2
    return -math.inf


def _cooling(p) -> bool:
    bt = p.btms
    return bt.cooling_setpoint_C is not None and (
        bt.cooling_power_W > 0 or bt.cooling_conductance_W_K > 0
    )


def _cool_on(p) -> float:
    return p.btms.cooling_setpoint_C + p.btms.hysteresis_K / 2 if _cooling(p) else math.inf


def _cool_off(p) -> float:
    return p.btms.cooling_setpoint_C - p.btms.hysteresis_K / 2 if _cooling(p) else math.inf


def _road_load(name: str) -> Callable[[Any], float]:
    """A coast-down coefficient, 0 when the vehicle uses the physical force form."""

    def derive(p) -> float:
        return float(getattr(p.vehicle, name)) if p.vehicle.uses_road_load else 0.0

    return derive


#: The scalar vector of a parameter set: battery, heat balance, BTMS, charge stops.
_S = _Vector("scalars")
P_CAPACITY_AH = _S.slot("P_CAPACITY_AH", "battery.capacity_Ah")
P_R_BATTERY = _S.slot("P_R_BATTERY", "battery.resistance_ohm")
P_SOC_FLOOR = _S.slot("P_SOC_FLOOR", "battery.soc_floor_pct")
P_R_THERMAL = _S.slot("P_R_THERMAL", "thermal.resistance_ohm")
P_ENTROPIC = _S.slot("P_ENTROPIC", "thermal.entropic_V_K")
P_UA = _S.slot("P_UA", "thermal.conductance_W_K")
P_Q0 = _S.slot("P_Q0", "thermal.heat_offset_W")
P_C_THERM = _S.slot("P_C_THERM", "thermal.heat_capacity_J_K")
#: heating switches on below this temperature [C] (-inf: no heating), off above P_HEAT_OFF
P_HEAT_ON = _S.slot("P_HEAT_ON", derive=_heat_on)
P_HEAT_OFF = _S.slot("P_HEAT_OFF", derive=_heat_off)
#: cooling switches on above this temperature [C] (+inf: no cooling), off below P_COOL_OFF
P_COOL_ON = _S.slot("P_COOL_ON", derive=_cool_on)
P_COOL_OFF = _S.slot("P_COOL_OFF", derive=_cool_off)
P_HEAT_W = _S.slot("P_HEAT_W", "btms.heating_power_W", fast=False)
P_COOL_W = _S.slot("P_COOL_W", "btms.cooling_power_W", fast=False)
P_COP_HEAT = _S.slot("P_COP_HEAT", "btms.cop_heating", fast=False)
P_COP_COOL = _S.slot("P_COP_COOL", "btms.cop_cooling", fast=False)
P_UA_COOL = _S.slot("P_UA_COOL", "btms.cooling_conductance_W_K", fast=False)
P_T_COOLANT = _S.slot("P_T_COOLANT", "btms.coolant_C", fast=False)
#: terminal-voltage cap while charging [V] (constant-voltage phase; +inf: none)
P_V_MAX = _S.slot("P_V_MAX", default=math.inf)
#: stop when the SOC reaches this [%] (+inf: never)
P_SOC_TARGET = _S.slot("P_SOC_TARGET", default=math.inf)
#: stop when the charging current magnitude falls below this in CV [A] (0: never)
P_I_CUTOFF = _S.slot("P_I_CUTOFF", default=0.0)
#: responses to temperature and load (issue 11), each off at its default
P_ACTIVATION_ENERGY = _S.slot("P_ACTIVATION_ENERGY", "battery.activation_energy_J_mol")
P_T_REF = _S.slot("P_T_REF", "battery.reference_temperature_C")
P_OCV_SHIFT = _S.slot("P_OCV_SHIFT", "battery.ocv_temperature_shift")
P_CUTOFF_V = _S.slot("P_CUTOFF_V", "battery.cutoff_voltage_V")
P_CHARGE_LIMIT_W = _S.slot("P_CHARGE_LIMIT_W", "battery.charge_power_limit_W")
P_DISCHARGE_LIMIT_W = _S.slot("P_DISCHARGE_LIMIT_W", "battery.discharge_power_limit_W")
P_CHARGE_TAPER = _S.slot("P_CHARGE_TAPER", "battery.charge_taper_soc_pct")
P_DISCHARGE_TAPER = _S.slot("P_DISCHARGE_TAPER", "battery.discharge_taper_soc_pct")
P_LIMIT_COLD = _S.slot("P_LIMIT_COLD", "battery.limit_cold_C")
P_LIMIT_WARM = _S.slot("P_LIMIT_WARM", "battery.limit_warm_C")
P_CHARGE_COLD_FRACTION = _S.slot("P_CHARGE_COLD_FRACTION", "battery.charge_limit_cold_fraction")
P_DISCHARGE_COLD_FRACTION = _S.slot(
    "P_DISCHARGE_COLD_FRACTION", "battery.discharge_limit_cold_fraction"
)
P_DISCHARGE_FLOOR_FRACTION = _S.slot(
    "P_DISCHARGE_FLOOR_FRACTION", "battery.discharge_limit_floor_fraction"
)
#: the cabin and its climate control (issue 12), off unless hvac.enabled = 1
P_HVAC_ENABLED = _S.slot("P_HVAC_ENABLED", "hvac.enabled", fast=False)
P_CAB_SETPOINT = _S.slot("P_CAB_SETPOINT", "hvac.setpoint_C")
P_CAB_C = _S.slot("P_CAB_C", "hvac.cabin_heat_capacity_J_K", fast=False)
P_CAB_UA = _S.slot("P_CAB_UA", "hvac.cabin_conductance_W_K", fast=False)
#: the cabin's temperature at the start [C] (NaN: the ambient of the first row, a soaked car)
P_CAB_INITIAL = _S.slot(
    "P_CAB_INITIAL", "hvac.cabin_initial_C",
    derive=lambda p: math.nan if p.hvac.cabin_initial_C is None else p.hvac.cabin_initial_C,
)  # fmt: skip
P_CAB_SOLAR = _S.slot("P_CAB_SOLAR", "hvac.solar_gain_W", fast=False)
P_CAB_INTERNAL = _S.slot("P_CAB_INTERNAL", "hvac.internal_gain_W", fast=False)
P_CAB_TAU = _S.slot("P_CAB_TAU", "hvac.control_time_constant_s", fast=False)
P_HEATER_MAX = _S.slot("P_HEATER_MAX", "hvac.heater_max_W")
P_AC_MAX = _S.slot("P_AC_MAX", "hvac.ac_max_W")
P_HEATER_COP = _S.slot("P_HEATER_COP", "hvac.heater_cop_at_0C")
P_HEATER_COP_SLOPE = _S.slot("P_HEATER_COP_SLOPE", "hvac.heater_cop_per_K")
P_AC_COP = _S.slot("P_AC_COP", "hvac.ac_cop_at_25C")
P_AC_COP_SLOPE = _S.slot("P_AC_COP_SLOPE", "hvac.ac_cop_per_K")
P_TO_PACK = _S.slot("P_TO_PACK", "hvac.heater_to_pack_fraction", fast=False)
#: the heater's coolant loop between the heater and the cabin (off unless hvac.heater_loop = 1)
P_LOOP_ON = _S.slot("P_LOOP_ON", "hvac.heater_loop", fast=False)
P_LOOP_C = _S.slot("P_LOOP_C", "hvac.loop_heat_capacity_J_K", fast=False)
P_CORE_UA = _S.slot("P_CORE_UA", "hvac.heater_core_conductance_W_K", fast=False)
P_SUPPLY_MAX = _S.slot("P_SUPPLY_MAX", "hvac.loop_supply_max_C")
P_LOOP_TAU = _S.slot("P_LOOP_TAU", "hvac.loop_time_constant_s", fast=False)
#: the loop's temperature at the start [C] (NaN: the ambient of the first row, a soaked car)
P_LOOP_INITIAL = _S.slot(
    "P_LOOP_INITIAL", "hvac.loop_initial_C",
    derive=lambda p: math.nan if p.hvac.loop_initial_C is None else p.hvac.loop_initial_C,
)  # fmt: skip
#: the resistance against SOC (issue 11, item 1): ``battery.resistance_soc_factor`` as
#: ``RSOC_POINTS`` fixed slots, its points then the last one repeated (no table: SOC 0, factor
#: 1); P_RSOC_ON is 1 when the table is given
RSOC_POINTS = 12  # battery.RESISTANCE_SOC_MAX_POINTS; engine.step.soc_factor writes them out


def _rsoc_point(column: int, k: int) -> Callable[[Any], float]:
    def derive(p) -> float:
        table = p.battery.resistance_soc()[column]
        if table.size == 0:
            return 1.0 if column == 1 else 0.0
        return float(table[min(k, table.size - 1)])

    return derive


P_RSOC_ON = _S.slot(
    "P_RSOC_ON", derive=lambda p: 1.0 if p.battery.resistance_soc()[0].size else 0.0
)
P_RSOC_X0 = _S.size
for _k in range(RSOC_POINTS):
    _S.slot(f"P_RSOC_X{_k}", derive=_rsoc_point(0, _k))
P_RSOC_F0 = _S.size
for _k in range(RSOC_POINTS):
    _S.slot(f"P_RSOC_F{_k}", derive=_rsoc_point(1, _k))
#: the cabin's interior mass, a third node coupled to the cabin air (issue 12; off unless its
#: capacity and conductance are both > 0)
P_INT_C = _S.slot("P_INT_C", "hvac.interior_heat_capacity_J_K", fast=False)
P_INT_UA = _S.slot("P_INT_UA", "hvac.interior_conductance_W_K", fast=False)
#: the interior's temperature at the start [C] (NaN: the cabin's start)
P_INT_INITIAL = _S.slot(
    "P_INT_INITIAL", "hvac.interior_initial_C",
    derive=lambda p: math.nan if p.hvac.interior_initial_C is None else p.hvac.interior_initial_C,
)  # fmt: skip
#: the heater core's extra conductance of the automatic blower at full demand (0: off)
P_BLOWER_UA = _S.slot("P_BLOWER_UA", "hvac.blower_conductance_W_K", fast=False)
N_SCALARS = _S.size

#: The vehicle and powertrain vector (the force is computed inside the loop).
_V = _Vector("vehicle")
V_MASS_KG = _V.slot("V_MASS_KG", "vehicle.mass_kg")
V_ROTATING_MASS_FACTOR = _V.slot("V_ROTATING_MASS_FACTOR", "vehicle.rotating_mass_factor")
V_ROLLING_RESISTANCE = _V.slot("V_ROLLING_RESISTANCE", "vehicle.rolling_resistance")
V_DRAG_COEFFICIENT = _V.slot("V_DRAG_COEFFICIENT", "vehicle.drag_coefficient")
V_FRONTAL_AREA_M2 = _V.slot("V_FRONTAL_AREA_M2", "vehicle.frontal_area_m2")
V_AIR_DENSITY = _V.slot("V_AIR_DENSITY", "vehicle.air_density_kg_m3")
V_GRAVITY = _V.slot("V_GRAVITY", "vehicle.gravity_m_s2")
#: 1.0: coast-down form (A, B, C), 0.0: physical form
V_ROAD_LOAD = _V.slot("V_ROAD_LOAD", derive=lambda p: 1.0 if p.vehicle.uses_road_load else 0.0)
V_ROAD_LOAD_A = _V.slot(
    "V_ROAD_LOAD_A", "vehicle.road_load_A_N", derive=_road_load("road_load_A_N")
)
V_ROAD_LOAD_B = _V.slot(
    "V_ROAD_LOAD_B", "vehicle.road_load_B_N_per_mps", derive=_road_load("road_load_B_N_per_mps")
)
V_ROAD_LOAD_C = _V.slot(
    "V_ROAD_LOAD_C", "vehicle.road_load_C_N_per_mps2", derive=_road_load("road_load_C_N_per_mps2")
)
V_EFFICIENCY_DRIVE = _V.slot("V_EFFICIENCY_DRIVE", "powertrain.efficiency_drive")
V_EFFICIENCY_REGEN = _V.slot("V_EFFICIENCY_REGEN", "powertrain.efficiency_regen")
V_AUX_CURRENT_A = _V.slot("V_AUX_CURRENT_A", "powertrain.aux_current_A")
#: responses to temperature and load (issue 11), each off at its default
V_LOSS_NOLOAD_W = _V.slot("V_LOSS_NOLOAD_W", "powertrain.loss_noload_W")
V_LOSS_LINEAR = _V.slot("V_LOSS_LINEAR", "powertrain.loss_linear")
V_LOSS_QUADRATIC = _V.slot("V_LOSS_QUADRATIC", "powertrain.loss_quadratic_per_W")
V_ACCESSORY_W = _V.slot("V_ACCESSORY_W", "powertrain.accessory_power_W")
V_AIR_FROM_AMBIENT = _V.slot("V_AIR_FROM_AMBIENT", "vehicle.air_density_from_ambient")
V_ELEVATION_M = _V.slot("V_ELEVATION_M", "vehicle.elevation_m")
V_ROLLING_PER_K = _V.slot("V_ROLLING_PER_K", "vehicle.rolling_resistance_per_K")
V_ROLLING_REF_C = _V.slot("V_ROLLING_REF_C", "vehicle.rolling_reference_temperature_C")
N_VEHICLE = _V.size

#: Every slot of the packed vectors, in order: the one table the packers are generated from.
SLOTS: tuple[Slot, ...] = tuple(_S.slots) + tuple(_V.slots)


def pack_scalars(params, copy: bool = True) -> np.ndarray:
    """The ``P_*`` vector of a parameter set (generated from :data:`SLOTS`; ``copy``: see
    ``_Vector.pack``)."""
    return _S.pack(params, copy)


def pack_vehicle(params, copy: bool = True) -> np.ndarray:
    """The ``V_*`` vector of a parameter set (generated from :data:`SLOTS`; ``copy``: see
    ``_Vector.pack``)."""
    return _V.pack(params, copy)


#: Parameter keys a Monte-Carlo writes straight into the packed arrays: key -> (array, column);
#: the packed per-set arrays without a slot (initial SOC, ambient, initial temperature) last.
FAST_KEYS: dict[str, tuple[str, int | None]] = {
    s.key: (s.vector, s.index) for s in SLOTS if s.fast and s.key is not None
} | {
    "battery.soc_initial_pct": ("soc_initial_pct", None),
    "thermal.ambient_C": ("ambient_C", None),
    "thermal.initial_C": ("initial_C", None),
}


# --------------------------------------------------------------------------------------------
# Per-run constants of the step (computed once per run from the two vectors)
# --------------------------------------------------------------------------------------------
(
    K_R_BATT, K_I0, K_INERTIA, K_WEIGHT, K_ROLLING, K_DRAG, K_ROAD, K_LOAD_A, K_LOAD_B,
    K_LOAD_C, K_INV_EFF_DRIVE, K_INV_EFF_REGEN, K_UA, K_HEAT_W, K_HEAT_ELEC, K_COOL_W,
    K_COOL_ELEC, K_UA_COOL, K_UA_COOL_SINK, K_HEAT_ON, K_HEAT_OFF, K_COOL_ON, K_COOL_OFF,
    K_R_HEAT, K_ENTROPIC, K_ENTROPIC_OFFSET, K_Q0, K_INV_C_THERM, K_SOC_PER_AS, K_V_MAX,
    K_SOC_TARGET, K_I_CUTOFF, K_SOC_FLOOR,
    K_RESPONSIVE, K_EA_OVER_RG, K_INV_T_REF, K_T_REF, K_OCV_SLOPE, K_CUTOFF_V, K_CHARGE_W,
    K_DISCHARGE_W, K_CHARGE_TAPER, K_DISCHARGE_TAPER, K_LIMIT_COLD, K_LIMIT_WARM,
    K_CHARGE_COLD, K_DISCHARGE_COLD, K_LOSS_C0, K_LOSS_C1, K_LOSS_C2, K_ACCESSORY_W,
    K_AIR_FROM_AMBIENT, K_HALF_CDA, K_PRESSURE, K_AIR_DENSITY, K_INV_AIR_DENSITY,
    K_DISCHARGE_FLOOR,
    K_CABIN, K_CAB_SETPOINT, K_CAB_UA, K_CAB_GAINS, K_CAB_C_OVER_TAU, K_INV_C_CAB,
    K_HEATER_MAX, K_AC_MAX, K_CAB_SHARE, K_INV_CAB_SHARE, K_TO_PACK, K_HEATER_COP,
    K_HEATER_COP_SLOPE, K_AC_COP, K_AC_COP_SLOPE, K_CAB_INITIAL,
    K_LOOP, K_CORE_UA, K_INV_CORE_UA, K_SUPPLY_MAX, K_LOOP_C_OVER_TAU, K_INV_C_LOOP,
    K_LOOP_INITIAL, K_A11, K_A12, K_A21, K_A22, K_DET_A,
) = range(85)  # fmt: skip
#: the rolling resistance against the ambient: relative rise per K below the reference [1/K]
#: and the reference [C]
K_ROLLING_PER_K = 85
K_ROLLING_REF_C = 86
#: the resistance against SOC: on/off, then ``RSOC_POINTS`` SOC points, factors and slopes of
#: the segment starting at each point (0 for the last and the repeated ones)
K_RSOC_ON = 87
K_RSOC_X0 = K_RSOC_ON + 1
K_RSOC_F0 = K_RSOC_X0 + RSOC_POINTS
K_RSOC_S0 = K_RSOC_F0 + RSOC_POINTS
#: the cabin's interior mass (a third node, :func:`evtherm.engine.step.nodes_terms`): on/off,
#: its conductance to the air, 1/capacity, its start (NaN: the cabin's), and the entries of
#: the nodes' matrix ``A`` (air, interior, loop) that the two-node ``K_A*`` do not hold
(
    K_INTERIOR, K_INT_UA, K_INV_C_INT, K_INT_INITIAL, K_N_AA, K_N_AI, K_N_AL, K_N_IA,
    K_N_LA, K_N_LL,
) = range(K_RSOC_S0 + RSOC_POINTS, K_RSOC_S0 + RSOC_POINTS + 10)  # fmt: skip
#: the automatic blower of the heater loop (:func:`evtherm.engine.step.loop_heater`): the
#: core's extra conductance at full demand ``dk`` [W/K] and ``dk/Q_h,max`` [1/K] (0 without
#: a heater)
K_BLOWER_UA = K_N_LL + 1
K_BLOWER_PER_W = K_N_LL + 2
#: lower bounds of the BMS power limits that need no division (:func:`evtherm.engine.step.
#: within_limit_bounds`): the charge limit below its taper SOC, warm and cold, and above it;
#: the discharge limit above its taper SOC (full) and below it (floor), warm and cold
(
    K_CHARGE_LOW_WARM, K_CHARGE_LOW_COLD, K_CHARGE_LOW_TAPER, K_DISCHARGE_LOW_FULL_WARM,
    K_DISCHARGE_LOW_FULL_COLD, K_DISCHARGE_LOW_FLOOR_WARM, K_DISCHARGE_LOW_FLOOR_COLD,
) = range(K_BLOWER_PER_W + 1, K_BLOWER_PER_W + 8)  # fmt: skip
#: ... and a ladder of ``LIMIT_LADDER`` shares within each taper (share ``(i + 1)/4``): per
#: level the SOC threshold, the bound warm and cold (the charge limit at or below the
#: threshold, the discharge limit at or above it; engine.step.within_limit_bounds writes the
#: three levels out)
LIMIT_LADDER = 3
K_CHARGE_LADDER = K_DISCHARGE_LOW_FLOOR_COLD + 1
K_DISCHARGE_LADDER = K_CHARGE_LADDER + 3 * LIMIT_LADDER
N_CONSTANTS = K_DISCHARGE_LADDER + 3 * LIMIT_LADDER


# --------------------------------------------------------------------------------------------
# Outputs, summaries, online state
# --------------------------------------------------------------------------------------------
#: Rows of the output matrix of one run.
(
    O_CURRENT, O_VOLTAGE, O_OCV, O_TEMPERATURE, O_SOC, O_CHARGE, O_ENERGY, O_DISTANCE,
    O_BTMS_HEAT, O_BTMS_ELEC, O_MODE, O_ETA, O_FORCE, O_R_FACTOR, O_AIR_DENSITY, O_LIMIT,
    O_CABIN, O_HVAC_ELEC, O_HEAT_TO_PACK, O_HVAC_HEAT, O_LOOP, O_INTERIOR,
) = range(22)  # fmt: skip
N_OUTPUTS = 22
#: ``write_rows`` of :func:`evtherm.engine.loop.run` for a batch's histories: only the rows
#: that can vary in this run; those constant for it (:func:`evtherm.engine.loop.run_parts`:
#: the parts of the step it does not use) are the caller's (True writes every row).
ROWS_VARYING = 2
#: ``write_rows``: every row (an int, as the other codes: one compiled typing of the loop).
ROWS_EVERY = 1
#: The rows that are constant without a part of the step, and their value there (air density:
#: the run's own constant, ``None`` here): without the BTMS thermostat (``general``), without
#: the responses to temperature and load, without the cabin (which in a batch, with no heat
#: channel, also leaves the heat into the pack at 0; the heater loop needs the cabin).
CONSTANT_ROWS = {
    "general": ((O_BTMS_HEAT, 0.0), (O_BTMS_ELEC, 0.0), (O_MODE, float(MODE_OFF))),
    "responsive": ((O_R_FACTOR, 1.0), (O_AIR_DENSITY, None), (O_LIMIT, float(LIMIT_NONE))),
    "cabin": ((O_CABIN, math.nan), (O_HVAC_ELEC, 0.0), (O_HVAC_HEAT, 0.0),
              (O_HEAT_TO_PACK, 0.0), (O_LOOP, math.nan), (O_INTERIOR, math.nan)),
}  # fmt: skip

#: Entries of the per-run summary vector accumulated inside the loop (O(1) memory per run).
(
    S_ROWS, S_STATUS, S_INFEASIBLE_ROW, S_FLOOR_ROW, S_TIME_FIRST, S_TIME_LAST, S_DISTANCE_KM,
    S_CHARGE_AH, S_ENERGY_WH, S_SOC_FIRST, S_SOC_LAST, S_TEMP_FIRST, S_TEMP_LAST, S_TEMP_MAX,
    S_TEMP_MIN, S_CURRENT_MAX, S_CURRENT_MIN, S_CURRENT_SQ_SUM, S_BTMS_ENERGY_J,
    S_ETA_NEG_COUNT, S_ETA_NEG_ROW, S_BELOW_ROW, S_BELOW_SOC_PREV, S_BELOW_SOC,
    S_BELOW_DIST_PREV, S_BELOW_DIST, S_BELOW_TIME_PREV, S_BELOW_TIME, S_VOLTAGE_MIN,
    S_VOLTAGE_MAX, S_TRACE_MISS_S, S_REGEN_LIMITED_S, S_CUTOFF_ROW, S_SOC_MAX,
    S_HVAC_ENERGY_J, S_CABIN_LAST,
) = range(36)  # fmt: skip
N_SUMMARY = 36

#: Entries of the online state vector (:func:`evtherm.engine.online.online_step`).
(
    X_TEMPERATURE, X_SOC, X_CHARGE_AH, X_ENERGY_WH, X_DISTANCE_KM, X_MODE, X_CURRENT,
    X_VOLTAGE, X_OCV, X_TAU, X_ETA, X_SPEED, X_STARTED, X_STATUS, X_INFEASIBLE_COUNT,
    X_ETA_NEG_COUNT, X_STEPS, X_BTMS_ELEC, X_TIME_S, X_R_FACTOR, X_LIMIT,
    X_PREV_AMBIENT, X_PREV_GRADE, X_PREV_WIND, X_PREV_POWER, X_PREV_BTMS,
    X_CABIN, X_CAB_TAU, X_CAB_ETA, X_HVAC_ELEC, X_LOOP, X_INTERIOR, X_INT_RATE, X_LOOP_RATE,
) = range(34)  # fmt: skip
N_STATE = 34

#: Layout of the online configuration vector: run constants, then flags.
C_CONSTANTS = 0
C_USE_MEASURED = N_CONSTANTS
C_INTEGRATOR = N_CONSTANTS + 1
#: 1.0: vehicle.interval_speed (rows of the interval, :func:`evtherm.vehicle.step_motion`)
C_INTERVAL = N_CONSTANTS + 2
N_CONFIG = N_CONSTANTS + 3


# --------------------------------------------------------------------------------------------
# Open-circuit voltage table
# --------------------------------------------------------------------------------------------
#: Resolution of the SOC table handed to the compiled loop (uniform grid over 0..100 %).
OCV_TABLE_POINTS = 1001


def ocv_table(params) -> np.ndarray:
    """The pack open-circuit voltage on a uniform SOC grid (one entry when constant).

    Computed once per battery group and kept on it (the group is immutable, and the sets that
    :meth:`evtherm.params.Params.with_values` derives without a battery key share it: a batch
    of them stores one table, :func:`evtherm.batch.pack_params`).
    """
    battery = params.battery
    cached = battery.__dict__.get("_ocv_table")
    if cached is not None:
        return cached
    if params.battery.voltage_curve is None:
        table = np.array([float(params.battery.voltage_V)])
    else:
        curve = params.battery.curve()
        if getattr(curve, "kind", "") == "constant":
            table = np.array([float(curve.open_circuit_V(np.array([50.0]))[0])])
        else:
            _, voltage = curve.table(OCV_TABLE_POINTS)
            table = np.ascontiguousarray(voltage, dtype=float)
    object.__setattr__(battery, "_ocv_table", table)
    return table


# --------------------------------------------------------------------------------------------
# Options of every entry point
# --------------------------------------------------------------------------------------------
INTEGRATORS = {"exact": INTEGRATOR_EXACT, "euler": INTEGRATOR_EULER}
DRIVE_FROM = ("speed", "current")
ON_INFEASIBLE = {"stop": ON_INFEASIBLE_STOP, "clip": ON_INFEASIBLE_CLIP}


def integrator_code(integrator: str) -> int:
    """``INTEGRATOR_*`` of ``"exact"`` / ``"euler"``; InputError naming the option otherwise."""
    code = INTEGRATORS.get(integrator) if isinstance(integrator, str) else None
    if code is None:
        raise InputError(f"integrator (--integrator) {integrator!r}: expected 'exact' or 'euler'")
    return code


def uses_measured_current(drive_from: str) -> bool:
    """True for ``"current"``, False for ``"speed"``; InputError naming the option otherwise."""
    if drive_from not in DRIVE_FROM:
        raise InputError(f"drive_from (--drive-from) {drive_from!r}: expected 'speed' or 'current'")
    return drive_from == "current"


def on_infeasible_code(on_infeasible: str) -> int:
    """``ON_INFEASIBLE_*`` of ``"stop"`` / ``"clip"``; InputError naming the option otherwise."""
    code = ON_INFEASIBLE.get(on_infeasible) if isinstance(on_infeasible, str) else None
    if code is None:
        raise InputError(
            f"on_infeasible (--on-infeasible) {on_infeasible!r}: expected 'stop' or 'clip'"
        )
    return code


def option_codes(
    integrator: str = "exact", drive_from: str = "speed", on_infeasible: str = "stop"
) -> tuple[int, bool, int]:
    """``(integrator code, use measured current, on-infeasible code)``, each option checked."""
    return (
        integrator_code(integrator),
        uses_measured_current(drive_from),
        on_infeasible_code(on_infeasible),
    )

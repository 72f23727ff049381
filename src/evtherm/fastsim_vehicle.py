"""FASTSim 3 vehicle files (YAML) as evtherm parameter sets.

``load_params("vehicle.yaml")`` (and ``evtherm simulate --vehicle FILE.yaml``) reads a FASTSim 3
battery-electric vehicle and maps it key by key; each value's source names the field of the file
it came from, and every value the file does not have comes from a named default
(:data:`DEFAULTS`). What is mapped:

* chassis: mass, drag coefficient, frontal area, wheel rolling resistance; the wheels' inertia as
  an equivalent rotating-mass factor ``1 + n*I/(r^2*M)``;
* powertrain: the transmission efficiency as ``efficiency_drive`` (and ``1/efficiency`` for
  braking), the motor's efficiency table against output power as the loss polynomial
  ``c1*|P| + c2*P^2`` (a least-squares fit, ``c1, c2 >= 0``, of the loss the table implies
  over the wheel powers the standard cycles use), the base accessory
  load as ``powertrain.accessory_power_W``;
* battery: the energy capacity (with a named nominal voltage, as FASTSim's battery has none)
  and its SOC window; its efficiency as an equivalent pack resistance;
* the battery's lumped thermal block (heat capacitance, conductance to ambient);
* the lumped cabin and its HVAC (``LumpedCabin`` with ``LumpedCabin`` or ``LumpedCabinAndRES``
  HVAC) as the ``[hvac]`` group (:func:`map_cabin`): capacity, standstill conductance, set
  point, the proportional gain as the controller's time constant, heater and A/C limits, a
  resistance heater (COP 1) or the heat pump's and the A/C's COP from FASTSim's fraction of the
  Carnot COP; what evtherm's cabin does not have (the speed-dependent film coefficient, the
  integral and derivative gains, the deadband, the pack's own HVAC loop) is named in the
  sources (``fastsim.cabin``, ``fastsim.hvac``).
"""

from __future__ import annotations

import logging
from pathlib import Path
from typing import Any

import numpy as np

from .errors import ParameterError

log = logging.getLogger(__name__)

#: Values a FASTSim file does not give, each with the reason it is what it is.
DEFAULTS: dict[str, tuple[float, str]] = {
    "vehicle.air_density_kg_m3": (1.2, "default: 1.2 kg/m3, the density FASTSim 3.1 uses"),
    "vehicle.gravity_m_s2": (9.81, "default: standard gravity 9.81 m/s2 (FASTSim's value)"),
    "vehicle.interval_speed": (
        1.0,
        "default: on, each step at the mean speed and acceleration of its interval, as FASTSim "
        "integrates (kinetic energy exact at the cycle's 1 s step)",
    ),
    "battery.voltage_V": (
        360.0,
        "default: nominal pack voltage 360 V (a FASTSim battery has no voltage; the capacity "
        "in Ah is its energy divided by this)",
    ),
    "powertrain.aux_current_A": (
        0.0,
        "default: 0 A (the file's accessory load is powertrain.accessory_power_W)",
    ),
    "powertrain.loss_noload_W": (0.0, "default: 0 W (FASTSim's motor has no no-load loss)"),
    "thermal.entropic_V_K": (0.0, "default: 0 V/K (FASTSim has no entropic heat)"),
    "thermal.heat_offset_W": (0.0, "default: 0 W (no heat offset)"),
    "thermal.ambient_C": (22.0, "default: 22 C, FASTSim's cycle ambient (295.15 K)"),
}
#: Thermal values per kWh of pack energy for a file without a battery thermal block: the
#: 2020 Chevrolet Bolt EV file's (193522 J/K, 58.28 W/K for 66 kWh), the scaling FASTSim's own
#: files use for their other vehicles.
HEAT_CAPACITY_J_K_PER_KWH = 193522.1016501104 / 66.0
CONDUCTANCE_W_K_PER_KWH = 58.28484647188246 / 66.0
#: Temperature at which a C-rate/temperature efficiency table is read [C].
REFERENCE_TEMPERATURE_C = 23.0
#: The motor-loss fit runs over wheel powers up to this power [W] (or the motor's rating, if
#: lower): the range the standard cycles use. UDDS and HWFET ask at most 30 to 39 kW at the
#: wheels of the four FASTSim files' 1.6 to 1.75 t cars, whatever their motor's rating (80 to
#: 239 kW); a fit spread over a fraction of the rating would weigh powers they never reach.
FIT_POWER_W = 40e3


def read_fastsim_document(path: str | Path, groups=None) -> tuple[dict, dict[str, str]]:
    """A FASTSim 3 vehicle YAML file as a parameter document (see :func:`fastsim_document`).

    Parameters
    ----------
    path : str or path
        A FASTSim 3 battery-electric vehicle file (``pt_type: BatteryElectricVehicle`` or
        ``BEV``). ``evtherm.load_params(path)`` turns it into a validated ``Params``.
    groups : dict, optional
        :data:`evtherm.params.GROUPS`: every key the file lacks then gets evtherm's default
        with a source saying so.
    """
    import yaml

    path = Path(path)
    if not path.is_file():
        raise ParameterError(f"{path}: vehicle file not found")
    try:
        doc = yaml.safe_load(path.read_text(encoding="utf-8"))
    except UnicodeDecodeError as exc:
        raise ParameterError(f"{path}: not a UTF-8 text file ({exc.reason})") from None
    except yaml.YAMLError as exc:
        first = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
        raise ParameterError(f"{path}: not valid YAML: {first}") from None
    return fastsim_document(doc, origin=str(path), groups=groups)


def fastsim_document(
    doc: Any, origin: str = "<fastsim>", groups=None
) -> tuple[dict, dict[str, str]]:
    """Map a parsed FASTSim 3 vehicle (a dict) to a parameter document (see the module notes).

    Returns
    -------
    document : dict
        ``{"meta": {...}, group: {key: {"value": ..., "source": ...}}}``, the form of a TOML
        parameter file (``evtherm.params.params_from_dict`` reads it). Each source starts with
        ``FASTSim file:`` (and names the field) or ``default:`` (see :data:`DEFAULTS`).
    notes : dict of str to str
        What the file holds that evtherm does not model (``fastsim.cabin``, ``fastsim.hvac``,
        ``fastsim.res_conductance_to_cabin_W_K``), for the parameter set's sources.
    """
    reader = _Reader(doc, origin)
    values: dict[str, Any] = {}
    sources: dict[str, str] = {}

    def put(key: str, value: float, source: str) -> None:
        values[key] = float(value)
        sources[key] = source

    for key, (value, source) in DEFAULTS.items():
        put(key, value, source)

    mass = reader.number("mass_kilograms")
    chassis = reader.table("chassis")
    put("vehicle.mass_kg", mass, _from("mass_kilograms"))
    put("vehicle.drag_coefficient", reader.number("chassis.drag_coef"), _from("chassis.drag_coef"))
    put(
        "vehicle.frontal_area_m2",
        reader.number("chassis.frontal_area_square_meters"),
        _from("chassis.frontal_area_square_meters"),
    )
    put(
        "vehicle.rolling_resistance",
        reader.number("chassis.wheel_rr_coef"),
        _from("chassis.wheel_rr_coef"),
    )
    inertia = chassis.get("wheel_inertia_kilogram_square_meters")
    radius = chassis.get("wheel_radius_meters")
    wheels = chassis.get("num_wheels", 4)
    if _is_number(inertia) and _is_number(radius) and radius > 0:
        factor = 1.0 + float(wheels) * float(inertia) / float(radius) ** 2 / mass
        put(
            "vehicle.rotating_mass_factor",
            factor,
            _from(
                "chassis.num_wheels x wheel_inertia_kilogram_square_meters / "
                "wheel_radius_meters^2, as 1 + n*I/(r^2*M)"
            ),
        )
    else:
        put("vehicle.rotating_mass_factor", 1.0, "default: 1 (the file has no wheel inertia)")

    pt_kind, pt = reader.powertrain()
    base = f"pt_type.{pt_kind}"
    transmission = _table(pt.get("transmission"))
    eta_tr = transmission.get("eff_interp", 1.0)
    if not _is_number(eta_tr) or not 0 < float(eta_tr) <= 1:
        raise ParameterError(
            f"{origin}: {base}.transmission.eff_interp = {eta_tr!r}: expected a constant "
            "efficiency in (0, 1]"
        )
    eta_tr = float(eta_tr)
    em = _table(pt.get("em"))
    p_max = reader.number(f"{base}.em.pwr_out_max_watts")
    fraction, efficiency, strategy = _efficiency_table(
        em.get("eff_interp_achieved"), f"{origin}: {base}.em.eff_interp_achieved"
    )
    c1, c2, inv_regen = fit_motor_losses(fraction, efficiency, strategy, p_max, eta_tr)
    em_source = (
        f"FASTSim file: {base}.em.eff_interp_achieved ({strategy}, against the fraction of "
        f"pwr_out_max_watts = {p_max:g} W), least-squares fit (c1, c2 >= 0) of the motor loss it "
        f"implies over wheel powers 0 to {min(FIT_POWER_W, p_max) / 1e3:g} kW"
    )
    put("powertrain.efficiency_drive", eta_tr, _from(f"{base}.transmission.eff_interp"))
    put(
        "powertrain.efficiency_regen",
        1.0 / inv_regen,
        f"FASTSim file: {base}.transmission.eff_interp x the motor efficiency at the table's "
        "first point (FASTSim 3.1 recovers braking power at it), less the loss polynomial's "
        "linear share",
    )
    put("powertrain.loss_linear", c1, em_source + " (c1)")
    put("powertrain.loss_quadratic_per_W", c2, em_source + " (c2)")
    put(
        "powertrain.accessory_power_W",
        reader.number("pwr_aux_base_watts"),
        _from("pwr_aux_base_watts"),
    )

    res = _table(pt.get("res"))
    energy_J = reader.number(f"{base}.res.energy_capacity_joules")
    voltage = values["battery.voltage_V"]
    capacity_Ah = energy_J / 3600.0 / voltage
    put(
        "battery.capacity_Ah",
        capacity_Ah,
        f"FASTSim file: {base}.res.energy_capacity_joules = {energy_J:g} J, / battery.voltage_V",
    )
    min_soc = res.get("min_soc", 0.0)
    max_soc = res.get("max_soc", 1.0)
    put("battery.soc_floor_pct", 100.0 * float(min_soc), _from(f"{base}.res.min_soc"))
    put("battery.soc_initial_pct", 100.0 * float(max_soc), _from(f"{base}.res.max_soc"))
    resistance, r_source = _pack_resistance(
        res.get("eff_interp"), voltage, capacity_Ah, f"{origin}: {base}.res.eff_interp"
    )
    put("battery.resistance_ohm", resistance, r_source)
    put("thermal.resistance_ohm", resistance, r_source + " (the same pack resistance)")

    thermal = _table(_table(res.get("thrml")).get("RESLumpedThermal"))
    if thermal:
        put(
            "thermal.heat_capacity_J_K",
            reader.number(f"{base}.res.thrml.RESLumpedThermal.heat_capacitance_joules_per_kelvin"),
            _from(f"{base}.res.thrml.RESLumpedThermal.heat_capacitance_joules_per_kelvin"),
        )
        put(
            "thermal.conductance_W_K",
            reader.number(f"{base}.res.thrml.RESLumpedThermal.conductance_to_amb_watts_per_kelvin"),
            _from(f"{base}.res.thrml.RESLumpedThermal.conductance_to_amb_watts_per_kelvin"),
        )
        to_cabin = thermal.get("conductance_to_cab_watts_per_kelvin")
        if _is_number(to_cabin):
            sources["fastsim.res_conductance_to_cabin_W_K"] = (
                f"FASTSim file: {to_cabin:g} W/K from the pack to the cabin (not modelled)"
            )
    else:
        kwh = energy_J / 3.6e6
        scaled = "default: scaled by pack energy from the 2020 Chevrolet Bolt EV FASTSim file"
        put("thermal.heat_capacity_J_K", HEAT_CAPACITY_J_K_PER_KWH * kwh, scaled)
        put("thermal.conductance_W_K", CONDUCTANCE_W_K_PER_KWH * kwh, scaled)

    mapped = map_cabin(doc, put)
    for block in ("cabin", "hvac"):
        content = doc.get(block)
        if isinstance(content, dict) and content:
            what = mapped.get(block, "not modelled")
            sources[f"fastsim.{block}"] = f"FASTSim file: {_describe(content)} ({what})"

    if groups is not None:
        _name_the_other_defaults(put, values, groups)

    name = str(doc.get("name") or Path(origin).stem)
    defaults = sorted(k for k, v in sources.items() if v.startswith("default:"))
    log.info("FASTSim vehicle %s (%s): named defaults for %s", name, origin, ", ".join(defaults))
    document: dict[str, Any] = {
        "meta": {"name": name, "description": f"FASTSim 3 vehicle file {Path(origin).name}"}
    }
    for key, value in values.items():
        group, field_name = key.split(".", 1)
        document.setdefault(group, {})[field_name] = {"value": value, "source": sources[key]}
    notes = {k: v for k, v in sources.items() if k not in values}
    return document, notes


#: Ambient at which FASTSim's A/C COP is read for evtherm's constant A/C COP [C]: the EPA
#: SC03 (hot) test's 35 C.
AC_COP_AMBIENT_C = 35.0
#: Ambients through which a heat pump's COP line is drawn [C]: the cold range, where the heater
#: matters (FASTSim's COP is a Carnot fraction, a hyperbola in the ambient; a line through its
#: values at -20 and 0 C stays positive down to -40 C, where evtherm clamps the ambient).
HEAT_PUMP_AMBIENTS_C = (-20.0, 0.0)
#: FASTSim's least temperature difference in its Carnot COP [K] (its divide-by-zero guard).
FASTSIM_MIN_LIFT_K = 5.0


def fastsim_cop(frac_of_ideal: float, cabin_C: float, ambient_C: float) -> float:
    """FASTSim 3's HVAC COP, ``frac * T_cab/|T_cab - T_amb|`` [-] with the lift at least
    :data:`FASTSIM_MIN_LIFT_K`: the Carnot COP ``T_hot/(T_hot - T_cold)`` of heating and
    ``T_cold/(T_hot - T_cold)`` of cooling both have the cabin's temperature on top."""
    lift = max(abs(cabin_C - ambient_C), FASTSIM_MIN_LIFT_K)
    return frac_of_ideal * (cabin_C + 273.15) / lift


def map_cabin(doc: Any, put) -> dict[str, str]:
    """The FASTSim file's lumped cabin and HVAC as evtherm's ``[hvac]`` values (``put(key,
    value, source)``); returns what was mapped of each block, for its source line.

    - ``hvac.cabin_heat_capacity_J_K``: ``heat_capacitance_joules_per_kelvin``;
    - ``hvac.cabin_conductance_W_K``: FASTSim's standstill conductance
      ``L W / (1/h_stop + 1/h_shell)`` (moving, FASTSim adds a flat-plate film coefficient that
      depends on speed; evtherm's conductance is constant);
    - ``hvac.setpoint_C``: the set point; ``hvac.enabled``: 1 when the file sets one;
    - ``hvac.control_time_constant_s``: ``C_cab / p`` (the proportional gain ``p`` [W/K] as the
      controller's ``C_cab/tau``; the integral and derivative gains and the deadband are not
      modelled);
    - heater and A/C limits: ``pwr_thrml_max_watts`` and the HVAC's electrical maximum times
      the COP;
    - COPs: a resistance heater 1; a heat pump's line through FASTSim's COP at
      :data:`HEAT_PUMP_AMBIENTS_C`; the A/C's FASTSim COP at :data:`AC_COP_AMBIENT_C`, as a
      constant (a line through the hyperbola would turn negative below evtherm's 60 C clamp).
    """
    cabin = _table(_table(doc.get("cabin")).get("LumpedCabin"))
    hvac_block = _table(doc.get("hvac"))
    kind = next(iter(hvac_block), None)
    hvac = _table(hvac_block.get(kind)) if kind in ("LumpedCabin", "LumpedCabinAndRES") else {}
    done: dict[str, str] = {}
    if not cabin:
        return done
    c_cab = cabin.get("heat_capacitance_joules_per_kelvin")
    shell = cabin.get("cab_shell_htc_to_amb_watts_per_square_meter_kelvin")
    stop = cabin.get("cab_htc_to_amb_stop_watts_per_square_meter_kelvin")
    length, width = cabin.get("length_meters"), cabin.get("width_meters")
    if not all(_is_number(x) and x > 0 for x in (c_cab, shell, stop, length, width)):
        return done
    where = "cabin.LumpedCabin"
    put("hvac.cabin_heat_capacity_J_K", c_cab, _from(f"{where}.heat_capacitance_joules_per_kelvin"))
    area = float(length) * float(width)
    put(
        "hvac.cabin_conductance_W_K",
        area / (1.0 / float(stop) + 1.0 / float(shell)),
        _from(
            f"{where}: length x width / (1/cab_htc_to_amb_stop + 1/cab_shell_htc_to_amb), "
            "FASTSim's standstill conductance (moving it adds a speed-dependent film "
            "coefficient, not modelled)"
        ),
    )
    for key, why in (
        ("hvac.solar_gain_W", "FASTSim's lumped cabin has no solar load"),
        ("hvac.internal_gain_W", "FASTSim's lumped cabin has no internal gain"),
        ("hvac.heater_to_pack_fraction", "FASTSim's cabin heater does not heat the pack"),
    ):
        put(key, 0.0, f"default: 0 ({why})")
    done["cabin"] = "mapped to [hvac]: capacity, standstill conductance"
    suffix = "_cab" if kind == "LumpedCabinAndRES" else ""
    te_set = hvac.get(f"te_set{suffix}_kelvin")
    frac = hvac.get("frac_of_ideal_cop")
    gain = hvac.get("p_cabin_watts_per_kelvin" if suffix else "p_watts_per_kelvin")
    thermal_max = hvac.get("pwr_thrml_max_watts")
    elec_max = hvac.get(f"pwr_aux_for_hvac{suffix}_max_watts")
    source = hvac.get("cabin_heat_source" if suffix else "heat_source")
    numbers = (te_set, frac, gain, thermal_max, elec_max)
    if not hvac or not all(_is_number(x) and x > 0 for x in numbers):
        put("hvac.enabled", 0.0, "default: off (the FASTSim file has no cabin HVAC evtherm reads)")
        return done
    if source not in ("ResistanceHeater", "HeatPump"):
        put("hvac.enabled", 0.0, f"default: off (FASTSim heat source {source!r} not modelled)")
        return done
    at = f"hvac.{kind}"
    setpoint = float(te_set) - 273.15
    put("hvac.enabled", 1.0, _from(f"{at}.te_set{suffix}_kelvin (a set point: HVAC on)"))
    put("hvac.setpoint_C", setpoint, _from(f"{at}.te_set{suffix}_kelvin - 273.15"))
    put(
        "hvac.control_time_constant_s",
        float(c_cab) / float(gain),
        _from(
            f"{where}.heat_capacitance / {at}.p{'_cabin' if suffix else ''}_watts_per_kelvin "
            "(the proportional gain; the integral and derivative gains and the deadband are "
            "not modelled)"
        ),
    )
    frac = float(frac)
    if source == "ResistanceHeater":
        heat_cop, heat_slope = 1.0, 0.0
        heat_why = "a resistance heater: COP 1"
    else:
        (t1, t2) = HEAT_PUMP_AMBIENTS_C
        c1, c2 = (fastsim_cop(frac, setpoint, t) for t in (t1, t2))
        heat_slope = (c2 - c1) / (t2 - t1)
        heat_cop = c2 - heat_slope * t2
        heat_why = (
            f"a heat pump: the line through FASTSim's COP frac_of_ideal_cop x T_cab/(T_cab - "
            f"T_amb) at {t1:g} and {t2:g} C ({c1:.3g}, {c2:.3g}; frac {frac:g})"
        )
    put("hvac.heater_cop_at_0C", heat_cop, _from(f"{at}: {heat_why}"))
    put("hvac.heater_cop_per_K", heat_slope, _from(f"{at}: {heat_why}"))
    ac_cop = fastsim_cop(frac, setpoint, AC_COP_AMBIENT_C)
    ac_why = (
        f"FASTSim's COP frac_of_ideal_cop x T_cab/(T_amb - T_cab) at {AC_COP_AMBIENT_C:g} C "
        f"ambient with the cabin at its set point (frac {frac:g}), held constant"
    )
    put("hvac.ac_cop_at_25C", ac_cop, _from(f"{at}: {ac_why}"))
    put("hvac.ac_cop_per_K", 0.0, _from(f"{at}: {ac_why}"))
    heat_cop_max = max(heat_cop + heat_slope * t for t in (-40.0, 60.0))
    put(
        "hvac.heater_max_W",
        min(float(thermal_max), float(elec_max) * (1.0 if heat_slope == 0 else heat_cop_max)),
        _from(f"{at}: min(pwr_thrml_max_watts, pwr_aux_for_hvac{suffix}_max_watts x COP)"),
    )
    put(
        "hvac.ac_max_W",
        min(float(thermal_max), float(elec_max) * ac_cop),
        _from(f"{at}: min(pwr_thrml_max_watts, pwr_aux_for_hvac{suffix}_max_watts x A/C COP)"),
    )
    done["hvac"] = "mapped to [hvac]: set point, proportional gain, limits, COPs" + (
        "; the pack's HVAC loop (te_set_res...) not modelled" if suffix else ""
    )
    return done


def _name_the_other_defaults(put, values: dict[str, Any], groups: dict[str, type]) -> None:
    """Every other parameter key keeps evtherm's default (the physics beyond FASTSim's file, off
    or neutral), with a source saying so; keys whose default is "none" are left out.

    ``groups`` is :data:`evtherm.params.GROUPS` (passed in: this module does not import params).
    """
    import dataclasses

    for group, cls in groups.items():
        for spec in dataclasses.fields(cls):
            key = f"{group}.{spec.name}"
            if key in values or spec.default is dataclasses.MISSING or spec.default is None:
                continue
            if not _is_number(spec.default):
                continue
            put(key, spec.default, "default: evtherm's (a FASTSim 3 file has no such field)")


def fit_motor_losses(
    fraction: np.ndarray,
    efficiency: np.ndarray,
    strategy: str,
    p_max_W: float,
    transmission_efficiency: float,
    points: int = 400,
) -> tuple[float, float, float]:
    """Loss polynomial ``c1*|P| + c2*P^2`` and ``1/efficiency_regen`` from a motor table.

    Parameters
    ----------
    fraction, efficiency : ndarray
        The table: motor efficiency [-] against output power as a fraction of ``p_max_W``.
    strategy : {"LeftNearest", "Linear"}
        FASTSim's interpolation of the table.
    p_max_W : float
        The motor's rated output power [W].
    transmission_efficiency : float
        Constant transmission efficiency [-] (``powertrain.efficiency_drive``).

    Returns
    -------
    c1, c2, inverse_regen : float
        ``powertrain.loss_linear`` [-], ``powertrain.loss_quadratic_per_W`` [1/W] and
        ``1/powertrain.efficiency_regen`` [-].

    Notes
    -----
    Driving, the battery supplies ``P_wheel/(eta_tr*eta_em(x))`` with ``x`` the motor output
    ``P_wheel/eta_tr`` over ``p_max_W``; with ``efficiency_drive = eta_tr`` the polynomial must
    carry the rest, ``P_wheel/eta_tr * (1/eta_em - 1)``, fitted by least squares on ``points``
    wheel powers evenly spread from 0 to :data:`FIT_POWER_W` (or ``p_max_W`` if lower), the
    range the standard cycles use, as a loss per watt (``c1 + c2*P`` against the table's
    ``(1/eta_em - 1)/eta_tr``: the efficiency is what the table holds, and a fit of the loss
    in watts would be ruled by the top of the range), with ``c1, c2 >= 0`` (non-negative least
    squares) so that the battery power stays positive at every positive wheel power; a table
    whose efficiency rises with power would bend an unconstrained fit down (``c2 < 0``), and
    the constrained fit is then linear. There is no no-load term (``c0 = 0``): FASTSim's
    motor loss is zero at zero power, and evtherm would charge ``c0`` at standstill too.
    Braking, FASTSim 3.1 returns ``|P_wheel|*eta_tr*eta_em(0)``; ``1/efficiency_regen`` is then
    chosen so that ``P/efficiency_regen + c1*|P| + c2*P^2`` matches it in the least-squares
    sense on the same grid.
    """
    from scipy.optimize import nnls

    top = min(FIT_POWER_W, p_max_W)
    p = np.linspace(0.0, top, points + 1)[1:]
    eta_em = _interp(p / transmission_efficiency / p_max_W, fraction, efficiency, strategy)
    loss = p / transmission_efficiency * (1.0 / eta_em - 1.0)
    # the residual is the loss per watt of wheel power (the efficiency the table holds), not
    # the loss in watts: an absolute fit is ruled by the top of the range, where the cycles
    # spend little time, and underestimates the losses at the low powers of city driving
    # (by 3-6 % of the UDDS energy for the four shared files against FASTSim 3.1)
    # c1, c2 >= 0: the loss polynomial must keep the battery power positive at every positive
    # wheel power (the parameter check refuses c2 < 0); where the table's efficiency rises with
    # power, the fit with c2 >= 0 is the linear one
    x = p / top  # scaled so that c2's column is of order one
    (a1, a2), _ = nnls(np.column_stack([np.ones_like(x), x]), loss / p)
    c1, c2 = a1, a2 / top
    # braking: P = -p; target battery power -p*eta_tr*eta_em(0); model -p*x + c1*p + c2*p^2
    target = -p * transmission_efficiency * float(efficiency[0])
    rest = target - (c1 * p + c2 * p**2)
    inverse_regen = float(np.dot(-p, rest) / np.dot(p, p))
    return float(c1), float(c2), min(inverse_regen, 1.0)


def _interp(x: np.ndarray, grid: np.ndarray, values: np.ndarray, strategy: str) -> np.ndarray:
    x = np.clip(x, grid[0], grid[-1])
    if strategy == "LeftNearest":
        index = np.clip(np.searchsorted(grid, x, side="right") - 1, 0, len(grid) - 1)
        return values[index]
    return np.interp(x, grid, values)


def _efficiency_table(node: Any, where: str) -> tuple[np.ndarray, np.ndarray, str]:
    if _is_number(node):
        return np.array([0.0, 1.0]), np.full(2, float(node)), "Linear"
    try:
        data = node["data"]
        grid = np.asarray(data["grid"][0]["data"], dtype=float)
        values = np.asarray(data["values"]["data"], dtype=float)
        strategy = str(node.get("strategy", "Linear"))
    except (KeyError, TypeError, IndexError, ValueError):
        raise ParameterError(
            f"{where}: expected a 1-D table (data.grid[0].data, data.values.data)"
        ) from None
    if grid.shape != values.shape or grid.size < 2 or np.any(np.diff(grid) <= 0):
        raise ParameterError(f"{where}: expected increasing grid points, one value each")
    if np.any(values <= 0) or np.any(values > 1):
        raise ParameterError(f"{where}: efficiencies must lie in (0, 1]")
    if strategy not in {"LeftNearest", "Linear"}:
        raise ParameterError(f"{where}: strategy {strategy!r} (expected LeftNearest or Linear)")
    return grid, values, strategy


def _pack_resistance(node: Any, voltage_V: float, capacity_Ah: float, where: str):
    """An equivalent pack resistance from FASTSim's battery efficiency [ohm], and its source.

    FASTSim's loss is ``P*(1/eff - 1)``; evtherm's is ``R*i^2`` with ``i = P/U``. A constant
    efficiency is matched at a 1C discharge; a C-rate/temperature table by least squares over its
    discharge C-rates at :data:`REFERENCE_TEMPERATURE_C`.
    """
    if isinstance(node, dict) and "Constant" in node and _is_number(node["Constant"]):
        eff = float(node["Constant"])
        current = capacity_Ah  # 1C
        resistance = (1.0 / eff - 1.0) * voltage_V / current
        return resistance, (
            f"FASTSim file: {where.split(': ', 1)[-1]} Constant {eff:g}, as the resistance with "
            "the same loss at a 1C discharge, (1/eff - 1)*U/i"
        )
    if isinstance(node, dict) and "CRateTemperature" in node:
        try:
            data = node["CRateTemperature"]["data"]
            c_rate = np.asarray(data["grid"][0]["data"], dtype=float)
            temps = np.asarray(data["grid"][1]["data"], dtype=float)
            values = np.asarray(data["values"]["data"], dtype=float).reshape(
                c_rate.size, temps.size
            )
        except (KeyError, TypeError, IndexError, ValueError):
            raise ParameterError(f"{where}: expected a C-rate x temperature table") from None
        column = int(np.argmin(np.abs(temps - REFERENCE_TEMPERATURE_C)))
        discharge = c_rate > 0
        current = c_rate[discharge] * capacity_Ah
        eff = values[discharge, column]
        # loss P*(1/eff - 1) = R*i^2 with P = U*i, i.e. (1/eff - 1)*U = R*i
        resistance = float(
            np.dot(current, (1.0 / eff - 1.0) * voltage_V) / np.dot(current, current)
        )
        return resistance, (
            f"FASTSim file: {where.split(': ', 1)[-1]} CRateTemperature at "
            f"{temps[column]:g} C, least-squares resistance over its discharge C-rates"
        )
    return 0.0, "default: 0 ohm (the file gives no battery efficiency)"


class _Reader:
    def __init__(self, doc: Any, origin: str) -> None:
        if not isinstance(doc, dict):
            raise ParameterError(f"{origin}: expected a FASTSim 3 vehicle (a YAML mapping)")
        self.doc = doc
        self.origin = origin

    def table(self, dotted: str) -> dict:
        node = self._walk(dotted)
        if not isinstance(node, dict):
            raise ParameterError(f"{self.origin}: {dotted}: expected a table, got {node!r}")
        return node

    def number(self, dotted: str) -> float:
        node = self._walk(dotted)
        if not _is_number(node) or not np.isfinite(float(node)):
            raise ParameterError(
                f"{self.origin}: {dotted} = {node!r}: expected a number (the file must give it)"
            )
        return float(node)

    def powertrain(self) -> tuple[str, dict]:
        pt = self.table("pt_type")
        for kind in ("BatteryElectricVehicle", "BEV"):
            if isinstance(pt.get(kind), dict):
                return kind, pt[kind]
        raise ParameterError(
            f"{self.origin}: pt_type is {', '.join(map(str, pt)) or 'empty'}; evtherm reads "
            "battery-electric vehicles (pt_type: BatteryElectricVehicle or BEV)"
        )

    def _walk(self, dotted: str) -> Any:
        node: Any = self.doc
        parts = dotted.split(".")
        for i, part in enumerate(parts):
            if not isinstance(node, dict) or part not in node:
                raise ParameterError(
                    f"{self.origin}: missing {'.'.join(parts[: i + 1])} (a FASTSim 3 vehicle "
                    "file has it)"
                )
            node = node[part]
        return node


def _from(field_name: str) -> str:
    return f"FASTSim file: {field_name}"


def _table(node: Any) -> dict:
    return node if isinstance(node, dict) else {}


def _is_number(value: Any) -> bool:
    return isinstance(value, int | float) and not isinstance(value, bool)


def _describe(block: dict) -> str:
    kind, content = next(iter(block.items()))
    if not isinstance(content, dict):
        return str(kind)
    numbers = [f"{k} {v:g}" for k, v in content.items() if _is_number(v) and k != "save_interval"]
    return f"{kind}: " + ", ".join(numbers[:6]) + (", ..." if len(numbers) > 6 else "")

"""The studies the model exists for: climate sweep, fast charge, cold start.

Each study is a scenario (a plain dict, or a TOML file a user edits, see ``scenarios/``) run by
one function that returns a :class:`StudyResult`: a table (pandas DataFrame, one row per run),
the runs themselves, and notes. Figures are drawn by :func:`study_figure`. Nothing here prints
or writes files except the figure function; the command line (:mod:`evtherm.cli.studies`) does.

* :func:`climate_study` - the same drive at ambient temperatures from -20 to 45 C, with and
  without the BTMS (range, consumption, peak and minimum temperature, time above and below
  limits, BTMS energy);
* :func:`fast_charge_study` - DC fast charge at C-rates from 1C to 3C with the cooling power as
  a parameter (charge time, peak temperature, time above a limit, energy);
* :func:`cold_start_study` - a pack soaked at -10 C, parked for a pre-conditioning window with
  or without pre-heating (from the grid or from the pack), then driven (energy and temperature
  against time).

A scenario has the keys ``kind, name, description`` and the tables ``params`` (``preset`` or
``file``, and ``set``: parameter overrides ``"group.key" = value``), ``btms`` (the keys of the
``btms`` parameter group, for the runs "with BTMS"), and kind-specific tables documented in
:data:`DEFAULTS`. A scenario file only needs the values it changes: the rest come from the
built-in scenario of its kind.
"""

from __future__ import annotations

import copy
import dataclasses
import difflib
import logging
import math
import tomllib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from . import guards
from .cabin import preconditioned_loop_C
from .charging import charge, time_where_s
from .errors import InputError
from .fileio import format_number
from .params import BtmsParams, HvacParams, Params, load_params
from .progress import bar

log = logging.getLogger(__name__)

KINDS = ("climate", "fast-charge", "cold-start")

#: The built-in scenarios. ``scenarios/<kind>.toml`` at the repository root are copies of these,
#: with comments, for users to edit (a test keeps them equal).
DEFAULTS: dict[str, dict[str, Any]] = {
    "climate": {
        "kind": "climate",
        "name": "climate",
        "description": "paper sinusoid drive until empty, -20 to 45 C, climate control off/on, "
        "BTMS off/on, cabin and pack pre-conditioned from the grid",
        "params": {"preset": "nissan-leaf-2013", "set": {}},
        "btms": {
            "heating_setpoint_C": 10.0,
            "cooling_setpoint_C": 35.0,
            "hysteresis_K": 2.0,
            "heating_power_W": 3000.0,
            "cooling_power_W": 3000.0,
            "cop_heating": 1.0,
            "cop_cooling": 2.5,
        },
        "hvac": {"setpoint_C": 22.0},
        "drive": {
            "cycle": "sinusoid",
            "duration_s": 36000.0,
            "dt_s": 1.0,
            "soc0_pct": 97.0,
            "precondition": 1.0,
        },  # fmt: skip
        "sweep": {
            "ambient_C": [-20.0, -10.0, -7.0, 0.0, 10.0, 20.0, 24.0, 30.0, 35.0, 40.0, 45.0],
            "hvac": ["off", "on"],
        },
        "limits": {"temperature_high_C": 40.0, "temperature_low_C": 0.0},
    },
    "fast-charge": {
        "kind": "fast-charge",
        "name": "fast-charge",
        "description": "DC fast charge 10 -> 80 %, CC-CV, hot day, cooling power as parameter",
        "params": {"preset": "nissan-leaf-2013", "set": {}},
        "btms": {"cooling_setpoint_C": 35.0, "hysteresis_K": 2.0, "cop_cooling": 2.5},
        "charge": {
            "mode": "cccv",
            "soc0_pct": 10.0,
            "soc_target_pct": 80.0,
            "ambient_C": 35.0,
            "t0_C": 40.0,
            "dt_s": 1.0,
            "aux_power_W": 0.0,
        },
        "sweep": {
            "c_rate": [1.0, 1.5, 2.0, 2.5, 3.0],
            "cooling_power_W": [0.0, 500.0, 1000.0, 2000.0, 5000.0],
        },
        "limits": {"temperature_high_C": 45.0},
    },
    "cold-start": {
        "kind": "cold-start",
        "name": "cold-start",
        "description": "pack soaked at -10 C, 30 min parked (pre-heat or not), then 1 h drive",
        "params": {"preset": "nissan-leaf-2013", "set": {}},
        "btms": {
            "heating_setpoint_C": 10.0,
            "hysteresis_K": 2.0,
            "heating_power_W": 3000.0,
            "cop_heating": 1.0,
        },  # fmt: skip
        "ambient": {"spec": -10.0, "start_hour": 6.5},
        "drive": {"cycle": "sinusoid", "duration_s": 3600.0, "dt_s": 1.0, "soc0_pct": 90.0},
        "preheat": {"duration_s": 1800.0, "dt_s": 1.0},
        "cases": ["no BTMS", "heat while driving", "pre-heat from grid", "pre-heat from pack"],
        "limits": {"temperature_low_C": 0.0},
    },
}
COLD_START_CASES = ("no BTMS", "heat while driving", "pre-heat from grid", "pre-heat from pack")
_KIND_TABLES = {
    "climate": {"params", "btms", "hvac", "drive", "sweep", "limits"},
    "fast-charge": {"params", "btms", "charge", "sweep", "limits"},
    "cold-start": {"params", "btms", "ambient", "drive", "preheat", "cases", "limits"},
}
_TOP_KEYS = {"kind", "name", "description"}


@dataclass
class StudyResult:
    """The outcome of a study.

    Attributes
    ----------
    kind : str
        ``"climate"``, ``"fast-charge"`` or ``"cold-start"``.
    scenario : dict
        The complete scenario that was run (defaults filled in).
    table : pandas.DataFrame
        One row per run (columns with units in their names).
    runs : dict
        The runs by label: :class:`~evtherm.simulation.Result` (climate),
        :class:`~evtherm.charging.ChargeResult` (fast charge) or a time-series DataFrame per
        case (cold start).
    notes : list of str
        What a reader must know (modelling choices, warnings of the runs).
    """

    kind: str
    scenario: dict
    table: Any
    runs: dict = field(default_factory=dict)
    notes: list[str] = field(default_factory=list)
    timeseries: Any = None


# ------------------------------------------------------------------------------------------
# Scenarios
# ------------------------------------------------------------------------------------------
def load_scenario(spec: str | Path | dict) -> dict:
    """A complete, checked scenario from a built-in name, a TOML file or a dict.

    Parameters
    ----------
    spec : str, path or dict
        ``"climate"``, ``"fast-charge"``, ``"cold-start"``, the path of a scenario TOML file,
        or a dict with at least ``kind``.

    Returns
    -------
    dict
        The scenario with every value filled in from the built-in scenario of its kind.

    Examples
    --------
    >>> load_scenario("climate")["sweep"]["ambient_C"][0]
    -20.0
    """
    origin = "scenario"
    if isinstance(spec, dict):
        doc = spec
    elif str(spec) in DEFAULTS:
        return copy.deepcopy(DEFAULTS[str(spec)])
    else:
        path = Path(spec)
        origin = str(path)
        if not path.is_file():
            hint = difflib.get_close_matches(str(spec), list(DEFAULTS), n=1)
            suggestion = f"; did you mean {hint[0]!r}?" if hint else ""
            raise InputError(
                f"study {spec!r}: not a built-in study ({', '.join(KINDS)}) nor a scenario file"
                f"{suggestion}"
            )
        try:
            doc = tomllib.loads(path.read_text(encoding="utf-8"))
        except UnicodeDecodeError:
            raise InputError(f"{path}: not a UTF-8 text file") from None
        except tomllib.TOMLDecodeError as exc:
            raise InputError(f"{path}: not valid TOML: {exc}") from None
    kind = doc.get("kind")
    if not isinstance(kind, str) or kind not in DEFAULTS:
        raise InputError(
            f"{origin}: kind = {guards.number_text(kind)}: expected one of {', '.join(KINDS)}"
        )
    allowed = _TOP_KEYS | _KIND_TABLES[kind]
    for key in doc:
        if key not in allowed:
            hint = difflib.get_close_matches(key, sorted(allowed), n=1)
            suggestion = f"; did you mean {hint[0]!r}?" if hint else ""
            raise InputError(
                f"{origin}: unknown key {key!r} for a {kind} scenario{suggestion} "
                f"(keys: {', '.join(sorted(allowed))})"
            )
    scenario = _merge(copy.deepcopy(DEFAULTS[kind]), doc, origin)
    if "name" not in doc and origin != "scenario":
        scenario["name"] = Path(origin).stem
    _check_scenario(scenario, origin)
    return scenario


def _merge(base: dict, override: dict, origin: str, where: str = "") -> dict:
    for key, value in override.items():
        here = f"{where}{key}"
        if key in base and isinstance(base[key], dict) and key != "set":
            if not isinstance(value, dict):
                raise InputError(f"{origin}: [{here}] must be a table, got {value!r}")
            known = set(base[key])
            if key not in {"btms", "params"}:
                for sub in value:
                    if sub not in known:
                        hint = difflib.get_close_matches(sub, sorted(known), n=1)
                        suggestion = f"; did you mean {hint[0]!r}?" if hint else ""
                        raise InputError(
                            f"{origin}: unknown key {here}.{sub}{suggestion} "
                            f"(keys: {', '.join(sorted(known))})"
                        )
            base[key] = _merge(base[key], value, origin, here + ".")
        else:
            base[key] = value
    return base


def _check_scenario(s: dict, origin: str) -> None:
    btms_keys = {f.name for f in dataclasses.fields(BtmsParams)}
    for key in s["btms"]:
        if key not in btms_keys:
            hint = difflib.get_close_matches(key, sorted(btms_keys), n=1)
            suggestion = f"; did you mean {hint[0]!r}?" if hint else ""
            raise InputError(f"{origin}: unknown key btms.{key}{suggestion}")
    params = s["params"]
    unknown = set(params) - {"preset", "file", "set"}
    if unknown:
        raise InputError(
            f"{origin}: unknown key params.{sorted(unknown)[0]} (keys: preset, file, set)"
        )
    if not isinstance(params.get("set", {}), dict):
        raise InputError(f'{origin}: params.set must be a table of "group.key" = value')
    kind = s["kind"]
    guards.check_scenario_numbers(s, DEFAULTS[kind], origin)
    if kind == "climate":
        _numbers(s["sweep"]["ambient_C"], f"{origin}: sweep.ambient_C", -60.0, 60.0)
        hvac_keys = {f.name for f in dataclasses.fields(HvacParams)} - {"enabled"}
        for key in s["hvac"]:
            if key not in hvac_keys:
                hint = difflib.get_close_matches(key, sorted(hvac_keys), n=1)
                suggestion = f"; did you mean {hint[0]!r}?" if hint else ""
                raise InputError(f"{origin}: unknown key hvac.{key}{suggestion}")
        modes = s["sweep"].get("hvac", ["off", "on"])
        if not isinstance(modes, list) or not modes or any(m not in ("off", "on") for m in modes):
            raise InputError(f"{origin}: sweep.hvac = {modes!r}: expected a list of off, on")
        if s["drive"].get("precondition", 1.0) not in (0.0, 1.0):
            raise InputError(
                f"{origin}: drive.precondition = {s['drive']['precondition']!r}: expected 0 or 1"
            )
    elif kind == "fast-charge":
        _numbers(s["sweep"]["c_rate"], f"{origin}: sweep.c_rate", 1e-3, 20.0)
        _numbers(s["sweep"]["cooling_power_W"], f"{origin}: sweep.cooling_power_W", 0.0, 1e6)
        if s["charge"]["mode"] not in ("cc", "cccv"):
            raise InputError(
                f"{origin}: charge.mode = {s['charge']['mode']!r}: expected cc or cccv"
            )
    else:
        cases = s["cases"]
        if not isinstance(cases, list) or not cases:
            raise InputError(f"{origin}: cases must be a list of {', '.join(COLD_START_CASES)}")
        for case in cases:
            if case not in COLD_START_CASES:
                raise InputError(
                    f"{origin}: unknown case {case!r} (cases: {', '.join(COLD_START_CASES)})"
                )


def _numbers(values, where: str, low: float, high: float) -> None:
    ok = (
        isinstance(values, list)
        and values
        and all(
            isinstance(v, int | float) and not isinstance(v, bool) and low <= v <= high
            for v in values
        )
    )
    if not ok:
        raise InputError(f"{where} = {values!r}: expected a list of numbers in [{low:g}, {high:g}]")


def scenario_params(scenario: dict, base: Params | None = None) -> Params:
    """The base parameter set of a scenario (``params.preset`` or ``params.file`` + ``set``).

    When ``base`` is given (e.g. from the command line) it replaces the preset or file; the
    scenario's ``set`` overrides still apply (command-line ``--set`` should be applied after).
    """
    p = scenario["params"]
    if base is None:
        base = load_params(p.get("file") or p.get("preset"))
    overrides = p.get("set") or {}
    return base.with_values(dict(overrides), source="scenario") if overrides else base


def _with_btms(params: Params, btms: dict, extra: dict | None = None) -> Params:
    values = {f"btms.{k}": v for k, v in btms.items()}
    if extra:
        values.update(extra)
    return params.with_values(values, source="scenario btms")


def run_study(scenario: dict | str, params: Params | None = None, jit: bool = True) -> StudyResult:
    """Run a scenario of any kind (see :func:`load_scenario`).

    Parameters
    ----------
    scenario : dict or str
        A scenario dict, a built-in name or a scenario file.
    params : Params, optional
        Base parameter set; default from the scenario's ``params`` table.
    jit : bool
        Compiled time loop (default) or plain Python.
    """
    if not isinstance(scenario, dict) or "params" not in scenario:
        scenario = load_scenario(scenario)
    if params is None:
        params = scenario_params(scenario)
    runner = {
        "climate": climate_study,
        "fast-charge": fast_charge_study,
        "cold-start": cold_start_study,
    }[scenario["kind"]]
    log.info("study %s (%s) with %s", scenario.get("name"), scenario["kind"], params.name)
    return runner(scenario, params, jit=jit)


# ------------------------------------------------------------------------------------------
# Climate sweep
# ------------------------------------------------------------------------------------------
#: The responses to temperature and load a climate sweep splits the range loss into, in the
#: order they are switched on, each with the values that switch it off (issue 11).
CLIMATE_CAUSES: tuple[tuple[str, dict], ...] = (
    ("air_density", {"vehicle.air_density_from_ambient": 0.0}),
    ("rolling_cold", {"vehicle.rolling_resistance_per_K": 0.0}),
    ("resistance", {"battery.activation_energy_J_mol": 0.0}),
    ("ocv", {"battery.ocv_temperature_shift": 0.0}),
    ("cutoff", {"battery.cutoff_voltage_V": 0.0}),
    ("regen_limit", {"battery.charge_power_limit_W": 0.0}),
    ("discharge_limit", {"battery.discharge_power_limit_W": 0.0}),
)


def climate_causes(params: Params) -> list[tuple[str, Params]]:
    """The parameter sets of the cause split: ``[("none", all off), (cause, up to cause), ...]``.

    Level 0 has every response of :data:`CLIMATE_CAUSES` off; level ``k`` switches the first
    ``k`` back on as in ``params``; the last level is ``params`` itself. The range lost from
    one level to the next is that cause's share, and the shares add up to the whole.
    """
    levels = []
    for k in range(len(CLIMATE_CAUSES) + 1):
        off: dict = {}
        for _, values in CLIMATE_CAUSES[k:]:
            off.update(values)
        level = params.with_values(off) if off else params
        levels.append(("none" if k == 0 else CLIMATE_CAUSES[k - 1][0], level))
    return levels


def climate_study(scenario: dict, params: Params, jit: bool = True) -> StudyResult:
    """The same drive at each ambient temperature, climate control off and on, BTMS off and on.

    "hvac off" runs the parameter set with the cabin model off (``hvac.enabled = 0``); "hvac
    on" switches it on with the scenario's ``hvac`` table (the set point...): the climate
    control's electrical power is drawn from the pack (``hvac_energy_kWh``). "btms off" runs
    with the BTMS schedule at zero throughout, "btms on" with the scenario's ``btms`` table.
    With ``drive.precondition = 1`` (default) the car leaves pre-conditioned from the grid:
    the cabin at its set point (climate control on) and the pack brought into its thermostat
    band (BTMS on: to the heating set point when the ambient is below it, to the cooling set
    point when above); otherwise, and for what is off, it starts soaked at the ambient. Each
    run goes until the drive ends, the SOC floor or the voltage cut-off.

    For the runs with both off the range lost to each response to temperature and load is
    split out (:func:`climate_causes`): ``range_terms_off_km`` is the range with all of them
    off (the paper's model, the same at every ambient), and ``range_loss_<cause>_km`` what
    switching that cause on costs, in the order of :data:`CLIMATE_CAUSES`; they add up to
    ``range_terms_off_km - range_km``.

    Returns
    -------
    StudyResult
        ``table`` columns: ``ambient_C, hvac, btms, range_km, range_basis,
        consumption_Wh_per_km, energy_kWh, hvac_energy_kWh, btms_energy_kWh, distance_km,
        soc_final_pct, temperature_min_C, temperature_max_C, temperature_final_C,
        cabin_final_C, time_below_low_s, time_above_high_s, trace_miss_s, regen_limited_s,
        range_terms_off_km, range_loss_<cause>_km``.
    """
    import pandas as pd

    from .cycles import load_cycle
    from .simulation import simulate, soc_at_range_end

    drive = scenario["drive"]
    limits = scenario["limits"]
    high, low = float(limits["temperature_high_C"]), float(limits["temperature_low_C"])
    precondition = float(drive.get("precondition", 1.0)) == 1.0
    base_cycle = load_cycle(drive["cycle"], duration_s=drive.get("duration_s"),
                            dt_s=drive.get("dt_s", 1.0))  # fmt: skip
    hvac_modes = scenario["sweep"].get("hvac", ["off", "on"])
    hvac_on = {f"hvac.{k}": v for k, v in scenario.get("hvac", {}).items()}
    sets = {
        "off": params.with_values({"hvac.enabled": 0.0}) if params.hvac.enabled else params,
        "on": params.with_values({**hvac_on, "hvac.enabled": 1.0}, source="scenario hvac"),
    }
    bt = scenario["btms"]
    levels = climate_causes(sets["off"])
    rows, runs, notes = [], {}, []
    off_schedule = np.zeros(len(base_cycle))
    for ambient in bar(scenario["sweep"]["ambient_C"], desc="climate", unit="ambient"):
        ambient = float(ambient)
        cycle = dataclasses.replace(base_cycle, ambient_C=np.full(len(base_cycle), ambient))
        off_cycle = dataclasses.replace(cycle, btms_enable=off_schedule)
        for hvac_label in hvac_modes:
            p_hvac = sets[hvac_label]
            if hvac_label == "on" and precondition:
                start = {"hvac.cabin_initial_C": p_hvac.hvac.setpoint_C}
                if p_hvac.hvac.heater_loop:
                    # the heater loop at the supply that held the cabin there
                    start["hvac.loop_initial_C"] = preconditioned_loop_C(p_hvac.hvac, ambient)
                p_hvac = p_hvac.with_values(start)
            for label in ("off", "on"):
                p = p_hvac if label == "off" else _with_btms(p_hvac, bt)
                cyc = off_cycle if label == "off" else cycle
                t0 = ambient
                if label == "on" and precondition:
                    t0 = _preconditioned_pack(ambient, bt)
                result = simulate(cyc, p, t0_C=t0, soc0_pct=drive.get("soc0_pct"), jit=jit)
                ts = result.timeseries
                t = ts["time_s"].to_numpy()
                temp = ts["temperature_C"].to_numpy()
                s = result.summary
                row = {
                    "ambient_C": ambient,
                    "hvac": hvac_label,
                    "btms": label,
                    "range_km": s["range_km"],
                    "range_basis": s["range_basis"],
                    "consumption_Wh_per_km": s["consumption_Wh_per_km"],
                    "energy_kWh": s["energy_kWh"],
                    "hvac_energy_kWh": s["hvac_energy_kWh"],
                    "btms_energy_kWh": s["btms_energy_kWh"],
                    "distance_km": s["distance_km"],
                    "soc_final_pct": soc_at_range_end(s),
                    "temperature_min_C": s["temperature_min_C"],
                    "temperature_max_C": s["temperature_max_C"],
                    "temperature_final_C": s["temperature_final_C"],
                    "cabin_final_C": s["cabin_final_C"],
                    "time_below_low_s": time_where_s(t, temp < low),
                    "time_above_high_s": time_where_s(t, temp > high),
                    "trace_miss_s": s.get("trace_miss_s", 0.0),
                    "regen_limited_s": s.get("regen_limited_s", 0.0),
                }  # fmt: skip
                if label == "off" and hvac_label == "off":
                    row.update(_cause_split(off_cycle, levels, ambient, drive, jit))
                rows.append(row)
                suffix = "" if hvac_label == "off" else "-hvac"
                runs[f"{ambient:g}C-{label}{suffix}"] = result
                notes.extend(
                    f"{ambient:g} C, climate control {hvac_label}, BTMS {label}: {w}"
                    for w in result.warnings if "floor" not in w and "cut-off" not in w
                )  # fmt: skip
    on = [name for name, _ in CLIMATE_CAUSES if name not in _inactive_causes(sets["off"])]
    start = (
        "cabin and pack pre-conditioned from the grid (cabin at its set point with the climate "
        "control on, pack in its thermostat band with the BTMS on), otherwise soaked at the "
        "ambient"
        if precondition
        else "cabin and pack soaked at the ambient"
    )
    notes.insert(
        0,
        f"{start}; range to the SOC floor "
        f"({params.battery.soc_floor_pct:g} %) or the voltage cut-off; responses to temperature "
        f"and load on in this parameter set: {', '.join(on) if on else 'none'} (range losses "
        "split in that order, climate control and BTMS off)",
    )
    return StudyResult("climate", scenario, pd.DataFrame(rows), runs, notes)


def _preconditioned_pack(ambient: float, btms: dict) -> float:
    """The pack temperature a grid pre-conditioning leaves: the ambient brought into the
    thermostat band (to the heating set point from below, the cooling set point from above)."""
    heat = btms.get("heating_setpoint_C")
    cool = btms.get("cooling_setpoint_C")
    heats = heat is not None and btms.get("heating_power_W", 0.0) > 0
    cools = cool is not None and btms.get("cooling_power_W", 0.0) > 0
    if heats and ambient < heat:
        return float(heat)
    if cools and ambient > cool:
        return float(cool)
    return ambient


def _inactive_causes(params: Params) -> set[str]:
    levels = climate_causes(params)
    pairs = zip(levels[1:], levels[:-1], strict=True)
    return {name for (name, p), (_, prev) in pairs if p == prev}


def _cause_split(cycle, levels, ambient: float, drive: dict, jit: bool) -> dict:
    """``range_terms_off_km`` and ``range_loss_<cause>_km`` of one ambient (BTMS off)."""
    from .simulation import simulate

    ranges = []
    previous = None
    for _, p in levels:
        if previous is not None and p == previous[0]:
            ranges.append(previous[1])  # the cause is off in this set: no run needed
            continue
        result = simulate(cycle, p, t0_C=ambient, soc0_pct=drive.get("soc0_pct"), jit=jit)
        value = result.summary["range_km"]
        value = math.nan if value is None else float(value)
        ranges.append(value)
        previous = (p, value)
    out = {"range_terms_off_km": ranges[0]}
    for k, (name, _) in enumerate(levels[1:], start=1):
        out[f"range_loss_{name}_km"] = ranges[k - 1] - ranges[k]
    return out


# ------------------------------------------------------------------------------------------
# Fast charge
# ------------------------------------------------------------------------------------------
def fast_charge_study(scenario: dict, params: Params, jit: bool = True) -> StudyResult:
    """DC fast charge at each C-rate and cooling power.

    A cooling power of zero is the pack without active cooling (the BTMS off); otherwise the
    scenario's ``btms`` table with ``cooling_power_W`` set to that value.

    Returns
    -------
    StudyResult
        ``table`` columns: ``c_rate, cooling_power_W, charge_time_min, end, temperature_max_C,
        temperature_final_C, time_above_limit_s, energy_battery_kWh, energy_btms_kWh,
        energy_plug_kWh, loss_resistive_kWh, cv_start_soc_pct``.
    """
    import pandas as pd

    c = scenario["charge"]
    limit = float(scenario["limits"]["temperature_high_C"])
    rows, runs, notes = [], {}, []
    for cooling_W in bar(scenario["sweep"]["cooling_power_W"], desc="fast charge",
                         unit="cooling power"):  # fmt: skip
        if cooling_W > 0:
            p = _with_btms(params, scenario["btms"], {"btms.cooling_power_W": float(cooling_W)})
        else:
            p = params
        for c_rate in scenario["sweep"]["c_rate"]:
            out = charge(
                p, c["mode"], c_rate=float(c_rate), soc0_pct=c["soc0_pct"],
                soc_target_pct=c["soc_target_pct"], t0_C=c.get("t0_C"),
                ambient=c.get("ambient_C"), aux_power_W=c.get("aux_power_W", 0.0),
                temperature_limit_C=limit, dt_s=c.get("dt_s", 1.0), jit=jit,
            )  # fmt: skip
            s = out.summary
            rows.append({
                "c_rate": float(c_rate),
                "cooling_power_W": float(cooling_W),
                "charge_time_min": s["charge_time_s"] / 60.0,
                "end": s["end"],
                "temperature_max_C": s["temperature_max_C"],
                "temperature_final_C": s["temperature_final_C"],
                "time_above_limit_s": s["time_above_limit_s"],
                "energy_battery_kWh": s["energy_battery_kWh"],
                "energy_btms_kWh": s["energy_btms_kWh"],
                "energy_plug_kWh": s["energy_plug_kWh"],
                "loss_resistive_kWh": s["loss_resistive_kWh"],
                "cv_start_soc_pct": s["cv_start_soc_pct"],
            })  # fmt: skip
            runs[f"{c_rate:g}C-{cooling_W:g}W"] = out
            for w in out.warnings:
                if w not in notes:
                    notes.append(w)
    notes.insert(
        0,
        "the charger supplies the BTMS and the parked vehicle's load; the battery current is "
        "the set point, so cooling changes temperatures, not charge time (the pack resistance "
        "does not depend on temperature in this model)",
    )
    return StudyResult("fast-charge", scenario, pd.DataFrame(rows), runs, notes)


# ------------------------------------------------------------------------------------------
# Cold start
# ------------------------------------------------------------------------------------------
def cold_start_study(scenario: dict, params: Params, jit: bool = True) -> StudyResult:
    """Soak, park for a pre-conditioning window (pre-heat or not), then drive.

    Cases (the scenario's ``cases`` list):

    * ``"no BTMS"``: parked without heating, driven without BTMS;
    * ``"heat while driving"``: parked without heating, the BTMS heats from the pack while
      driving;
    * ``"pre-heat from grid"``: plugged in while parked, the heater runs on grid power (battery
      current zero), then driven with the BTMS on;
    * ``"pre-heat from pack"``: parked unplugged, the heater runs from the pack, then driven
      with the BTMS on.

    The parked phase has no auxiliary load (``powertrain.aux_current_A`` = 0 while parked) and
    is a separate run: the drive starts from its final temperature and SOC (the thermostat's
    hysteresis state is not carried over: the drive starts with the BTMS off and switches on at
    once if the pack is below the lower edge of the band).

    Returns
    -------
    StudyResult
        ``table`` columns: ``case, temperature_departure_C, temperature_min_drive_C,
        temperature_final_C, time_below_low_drive_s, soc_departure_pct, soc_final_pct,
        pack_energy_kWh, grid_energy_kWh, btms_energy_kWh, distance_km,
        consumption_Wh_per_km`` (pack energy over the whole window per km driven);
        ``timeseries``: all cases, time from the start of the parked phase, a ``case`` and a
        ``phase`` column, and cumulative ``pack_energy_Wh, grid_energy_Wh, btms_energy_Wh``.
    """
    import pandas as pd

    from .ambient import parse_ambient
    from .cycles import Cycle, load_cycle
    from .simulation import simulate

    drive = scenario["drive"]
    pre = scenario["preheat"]
    low = float(scenario["limits"]["temperature_low_C"])
    amb = scenario["ambient"]
    profile = parse_ambient(amb["spec"], start_hour=float(amb.get("start_hour", 0.0)))
    if profile.kind == "daily":
        profile = profile.starting_at(float(amb.get("start_hour", 0.0)))
    park_s = float(pre["duration_s"])
    if park_s < 0:
        raise InputError(f"preheat.duration_s = {park_s!r}: expected a value >= 0")
    dt_park = float(pre.get("dt_s", 1.0))
    drive_cycle = load_cycle(drive["cycle"], duration_s=drive.get("duration_s"),
                             dt_s=drive.get("dt_s", 1.0))  # fmt: skip
    t_drive = drive_cycle.time_s - drive_cycle.time_s[0]
    drive_cycle = dataclasses.replace(drive_cycle, ambient_C=profile(t_drive + park_s))
    t0_C = float(scenario.get("ambient", {}).get("t0_C", profile(np.array([0.0]))[0]))
    soc0 = drive.get("soc0_pct", params.battery.soc_initial_pct)
    heated = _with_btms(params, scenario["btms"])
    parked = {"powertrain.aux_current_A": 0.0}

    rows, runs, frames, notes = [], {}, [], []
    for case in bar(scenario["cases"], desc="cold start", unit="case"):
        heat_parked = case.startswith("pre-heat")
        heat_driving = case != "no BTMS"
        pieces = []
        temp0, soc_start = t0_C, soc0
        if park_s > 0:
            t_park = np.arange(0.0, park_s + dt_park / 2, dt_park)
            n = t_park.size
            grid = case == "pre-heat from grid"
            park_cycle = Cycle(
                t_park, np.zeros(n), name="parked", ambient_C=profile(t_park),
                btms_enable=np.full(n, 1.0 if heat_parked else 0.0),
                current_A=np.zeros(n) if grid else None,
            )  # fmt: skip
            park_params = (heated if heat_parked else params).with_values(parked, "parked")
            park = simulate(park_cycle, park_params, t0_C=temp0, soc0_pct=soc_start,
                            drive_from="current" if grid else "speed", jit=jit)  # fmt: skip
            pf = park.timeseries.copy()
            pf["phase"] = "parked"
            pf["grid_W"] = pf["btms_power_W"] if grid else 0.0
            pieces.append(pf)
            temp0 = float(pf["temperature_C"].iloc[-1])
            soc_start = float(pf["soc_pct"].iloc[-1])
            notes.extend(f"{case}, parked: {w}" for w in park.warnings)
        cyc = drive_cycle
        if not heat_driving:
            cyc = dataclasses.replace(cyc, btms_enable=np.zeros(len(cyc)))
        run = simulate(cyc, heated if heat_driving else params, t0_C=temp0,
                       soc0_pct=soc_start, jit=jit)  # fmt: skip
        df = run.timeseries.copy()
        df["phase"] = "driving"
        df["grid_W"] = 0.0
        notes.extend(f"{case}, driving: {w}" for w in run.warnings)
        if pieces:
            pf = pieces[0]
            df["time_s"] = df["time_s"] + pf["time_s"].iloc[-1]
            for col in ("energy_Wh", "charge_Ah"):
                df[col] = df[col] + pf[col].iloc[-1]
            # the last parked row and the first driving row are the same instant
            pieces[0] = pf.iloc[:-1]
        full = pd.concat([*pieces, df], ignore_index=True)
        t = full["time_s"].to_numpy()
        full["pack_energy_Wh"] = full["energy_Wh"]
        full["btms_energy_Wh"] = _cumulative_Wh(t, full["btms_power_W"].to_numpy())
        full["grid_energy_Wh"] = _cumulative_Wh(t, full["grid_W"].to_numpy())
        full.insert(0, "case", case)
        frames.append(full)
        runs[case] = full
        drive_part = full[full["phase"] == "driving"]
        td = drive_part["time_s"].to_numpy()
        distance = float(full["distance_km"].iloc[-1])
        pack_kWh = float(full["pack_energy_Wh"].iloc[-1]) / 1000.0
        rows.append({
            "case": case,
            "temperature_departure_C": float(drive_part["temperature_C"].iloc[0]),
            "temperature_min_drive_C": float(drive_part["temperature_C"].min()),
            "temperature_final_C": float(full["temperature_C"].iloc[-1]),
            "time_below_low_drive_s": time_where_s(td, drive_part["temperature_C"] < low),
            "soc_departure_pct": float(drive_part["soc_pct"].iloc[0]),
            "soc_final_pct": float(full["soc_pct"].iloc[-1]),
            "pack_energy_kWh": pack_kWh,
            "grid_energy_kWh": float(full["grid_energy_Wh"].iloc[-1]) / 1000.0,
            "btms_energy_kWh": float(full["btms_energy_Wh"].iloc[-1]) / 1000.0,
            "distance_km": distance,
            "consumption_Wh_per_km": pack_kWh * 1000.0 / distance if distance > 0 else None,
        })  # fmt: skip
    notes.insert(
        0,
        "parked phase without auxiliary load; the drive starts from the parked phase's final "
        "temperature and SOC with the thermostat state reset",
    )
    table = pd.DataFrame(rows)
    return StudyResult("cold-start", scenario, table, runs, notes,
                       pd.concat(frames, ignore_index=True))  # fmt: skip


def _cumulative_Wh(t: np.ndarray, power_W: np.ndarray) -> np.ndarray:
    return np.concatenate([[0.0], np.cumsum(power_W[:-1] * np.diff(t))]) / 3600.0


# ------------------------------------------------------------------------------------------
# Figures and tables
# ------------------------------------------------------------------------------------------
def study_figure(study: StudyResult, path: str | Path) -> Path:
    """Draw the study's figure to ``path`` (PNG)."""
    from .report import figure_maker

    plt = figure_maker()
    draw = {
        "climate": _climate_figure,
        "fast-charge": _fast_charge_figure,
        "cold-start": _cold_start_figure,
    }[study.kind]
    fig = draw(plt, study)
    from .fileio import atomic_write

    atomic_write(Path(path), lambda tmp: fig.savefig(tmp, dpi=110, format="png"))
    plt.close(fig)
    return Path(path)


def _climate_figure(plt, study: StudyResult):
    tab = study.table
    lim = study.scenario["limits"]
    fig = plt.figure(figsize=(14, 11), constrained_layout=True)
    grid = fig.add_gridspec(3, 3)
    axes = np.array([[fig.add_subplot(grid[r, c]) for c in range(3)] for r in range(2)])
    causes_ax = fig.add_subplot(grid[2, :])
    styles = {
        ("off", "off"): dict(color="tab:gray", marker="o", ls="--", label="climate off, BTMS off"),
        ("off", "on"): dict(color="tab:blue", marker="s", label="climate off, BTMS on"),
        ("on", "off"): dict(color="tab:orange", marker="^", ls="--", label="climate on, BTMS off"),
        ("on", "on"): dict(color="tab:red", marker="D", label="climate on, BTMS on"),
    }
    hvac = tab["hvac"] if "hvac" in tab else pd_like_off(tab)
    for (hvac_label, label), style in styles.items():
        part = tab[(hvac == hvac_label) & (tab["btms"] == label)]
        if part.empty:
            continue
        x = part["ambient_C"]
        axes[0, 0].plot(x, part["range_km"], **style)
        axes[0, 1].plot(x, part["consumption_Wh_per_km"], **style)
        axes[0, 2].plot(x, part["btms_energy_kWh"] + part.get("hvac_energy_kWh", 0.0), **style)
        axes[1, 0].fill_between(x, part["temperature_min_C"], part["temperature_max_C"],
                                color=style["color"], alpha=0.25)  # fmt: skip
        axes[1, 0].plot(x, part["temperature_max_C"], **style)
        axes[1, 0].plot(x, part["temperature_min_C"], **{**style, "label": None})
        axes[1, 1].plot(x, part["time_above_high_s"] / 3600.0, **style)
        axes[1, 2].plot(x, part["time_below_low_s"] / 3600.0, **style)
    off = tab[(tab["btms"] == "off") & (hvac == "off")]
    if "range_terms_off_km" in off:
        axes[0, 0].plot(off["ambient_C"], off["range_terms_off_km"], color="k", lw=0.8, ls=":",
                        label="BTMS off, responses off (paper)")  # fmt: skip
        x = np.arange(len(off))
        above = np.zeros(len(off))  # losses stack up, gains (negative losses) stack down
        below = np.zeros(len(off))
        for name, _ in CLIMATE_CAUSES:
            column = f"range_loss_{name}_km"
            values = np.nan_to_num(off[column].to_numpy(dtype=float))
            if not np.any(np.abs(values) > 1e-9):
                continue
            base = np.where(values >= 0, above, below)
            causes_ax.bar(x, values, bottom=base, label=name.replace("_", " "))
            above = above + np.maximum(values, 0.0)
            below = below + np.minimum(values, 0.0)
        causes_ax.plot(x, off["range_terms_off_km"] - off["range_km"], "k_", ms=18,
                       label="net range lost")  # fmt: skip
        causes_ax.set_xticks(x, [f"{a:g}" for a in off["ambient_C"]])
        causes_ax.set_xlabel("ambient [C]")
        causes_ax.set_ylabel("range lost to each response, BTMS off [km]")
        causes_ax.axhline(0.0, color="k", lw=0.6)
        causes_ax.grid(alpha=0.3, axis="y")
        causes_ax.legend(fontsize=8, loc="best")
    axes[0, 0].set_ylabel("range [km]")
    axes[0, 1].set_ylabel("consumption [Wh/km]")
    axes[0, 2].set_ylabel("climate control + BTMS electrical energy [kWh]")
    axes[1, 0].set_ylabel("pack temperature, min to max [C]")
    axes[1, 0].axhline(lim["temperature_high_C"], color="tab:red", lw=0.8, ls=":")
    axes[1, 0].axhline(lim["temperature_low_C"], color="tab:cyan", lw=0.8, ls=":")
    axes[1, 1].set_ylabel(f"time above {lim['temperature_high_C']:g} C [h]")
    axes[1, 2].set_ylabel(f"time below {lim['temperature_low_C']:g} C [h]")
    for ax in axes.flat:
        ax.set_xlabel("ambient [C]")
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8, loc="best")
    fig.suptitle(f"Climate sweep: {study.scenario['description']}")
    return fig


def pd_like_off(tab):
    """A table without an ``hvac`` column (a study of before issue 12): every row "off"."""
    return np.full(len(tab), "off", dtype=object)


def _fast_charge_figure(plt, study: StudyResult):
    tab = study.table
    limit = study.scenario["limits"]["temperature_high_C"]
    fig, axes = plt.subplots(1, 3, figsize=(14, 4.6), constrained_layout=True)
    colors = plt.cm.viridis(np.linspace(0.0, 0.85, tab["cooling_power_W"].nunique()))
    for color, (cooling, part) in zip(colors, tab.groupby("cooling_power_W"), strict=True):
        label = "no cooling" if cooling == 0 else f"cooling {cooling / 1000:g} kW"
        axes[0].plot(part["c_rate"], part["temperature_max_C"], marker="o", color=color,
                     label=label)  # fmt: skip
        axes[1].plot(part["c_rate"], part["charge_time_min"], marker="o", color=color, label=label)
        key = f"{part['c_rate'].max():g}C-{cooling:g}W"
        ts = study.runs[key].timeseries
        axes[2].plot(ts["time_s"] / 60, ts["temperature_C"], color=color, label=label)
    axes[0].axhline(limit, color="tab:red", lw=0.8, ls=":", label=f"limit {limit:g} C")
    axes[2].axhline(limit, color="tab:red", lw=0.8, ls=":")
    axes[0].set_xlabel("C-rate [1/h]")
    axes[0].set_ylabel("peak pack temperature [C]")
    axes[1].set_xlabel("C-rate [1/h]")
    axes[1].set_ylabel("charge time [min]")
    axes[2].set_xlabel("time [min]")
    axes[2].set_ylabel(f"pack temperature at {tab['c_rate'].max():g}C [C]")
    for ax in axes:
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8)
    c = study.scenario["charge"]
    fig.suptitle(
        f"Fast charge {c['mode'].upper()} {c['soc0_pct']:g} -> {c['soc_target_pct']:g} % "
        f"at {c['ambient_C']:g} C ambient, pack from {c.get('t0_C', c['ambient_C']):g} C"
    )
    return fig


def _cold_start_figure(plt, study: StudyResult):
    ts = study.timeseries
    fig, axes = plt.subplots(3, 1, figsize=(9, 9.5), sharex=True, constrained_layout=True)
    park_min = study.scenario["preheat"]["duration_s"] / 60.0
    for case, part in ts.groupby("case", sort=False):
        t = part["time_s"] / 60.0
        (line,) = axes[0].plot(t, part["temperature_C"], label=case)
        axes[1].plot(t, part["pack_energy_Wh"] / 1000, color=line.get_color(), label=f"{case}")
        if part["grid_energy_Wh"].iloc[-1] > 0:
            axes[1].plot(t, part["grid_energy_Wh"] / 1000, color=line.get_color(), ls="--",
                         label=f"{case}: grid")  # fmt: skip
        axes[2].plot(t, part["soc_pct"], color=line.get_color(), label=case)
    axes[0].plot(ts[ts["case"] == ts["case"].iloc[0]]["time_s"] / 60,
                 ts[ts["case"] == ts["case"].iloc[0]]["ambient_C"], color="0.5", lw=0.8,
                 ls=":", label="ambient")  # fmt: skip
    for ax in axes:
        ax.axvline(park_min, color="0.3", lw=0.8, ls="--")
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8, loc="best")
    axes[0].set_ylabel("pack temperature [C]")
    axes[1].set_ylabel("energy [kWh] (pack; grid dashed)")
    axes[2].set_ylabel("SOC [%]")
    axes[2].set_xlabel("time from the start of the parked phase [min] (departure: dashed line)")
    fig.suptitle(f"Cold start: {study.scenario['description']}")
    return fig


def charge_figure(out, path: str | Path, title: str | None = None) -> Path:
    """Current and voltage, temperature, SOC and BTMS power of a charge against time (PNG).

    Parameters
    ----------
    out : evtherm.charging.ChargeResult
        The charge.
    path : str or path
        Where to write the PNG.
    """
    from .fileio import atomic_write
    from .report import figure_maker

    plt = figure_maker()
    ts = out.timeseries
    s = out.summary
    t_min = ts["time_s"].to_numpy() / 60.0
    fig, axes = plt.subplots(4, 1, figsize=(9, 9), sharex=True, constrained_layout=True)
    axes[0].plot(t_min, -ts["current_A"], color="tab:red", lw=1.2, label="charge current")
    axes[0].set_ylabel("charge current [A]")
    ax_v = axes[0].twinx()
    ax_v.plot(t_min, ts["voltage_V"], color="tab:purple", lw=1.0, label="terminal voltage")
    ax_v.set_ylabel("terminal voltage [V]", color="tab:purple")
    axes[1].plot(t_min, ts["temperature_C"], color="tab:orange", lw=1.2, label="pack")
    axes[1].plot(t_min, ts["ambient_C"], color="0.5", lw=0.8, ls="--", label="ambient")
    axes[1].axhline(s["temperature_limit_C"], color="tab:red", lw=0.8, ls=":", label="limit")
    axes[1].set_ylabel("temperature [C]")
    axes[2].plot(t_min, ts["soc_pct"], color="tab:green", lw=1.2)
    axes[2].set_ylabel("SOC [%]")
    axes[3].plot(t_min, ts["btms_power_W"] / 1000.0, color="tab:blue", lw=1.0)
    axes[3].set_ylabel("BTMS electrical [kW]")
    axes[3].set_xlabel("time [min]")
    for ax in axes:
        ax.grid(alpha=0.3)
    axes[1].legend(fontsize=8, loc="best")
    fig.suptitle(
        title
        or f"{s['mode'].upper()} charge {s['soc_initial_pct']:.0f} -> {s['soc_final_pct']:.1f} % "
        f"in {s['charge_time_s'] / 60:.1f} min, peak {s['temperature_max_C']:.1f} C"
    )
    atomic_write(Path(path), lambda tmp: fig.savefig(tmp, dpi=110, format="png"))
    plt.close(fig)
    return Path(path)


def markdown_table(frame, digits: int = 2) -> str:
    """A GitHub-flavoured markdown table of a DataFrame (numbers rounded to ``digits``)."""

    def cell(v):
        if v is None or (isinstance(v, float) and not np.isfinite(v)):
            return "n/a"
        if isinstance(v, float | np.floating):
            return format_number(float(v), f".{digits}f")
        return str(v)

    header = "| " + " | ".join(str(c) for c in frame.columns) + " |"
    rule = "| " + " | ".join("---" for _ in frame.columns) + " |"
    body = ["| " + " | ".join(cell(v) for v in row) + " |" for row in frame.itertuples(False)]
    return "\n".join([header, rule, *body]) + "\n"

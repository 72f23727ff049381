"""Validation of a parameter set on measured drives: predict each drive, compare with the data.

Two modes (``drive_from``):

* ``"current"`` - temperature and SOC from the measured current (the thermal and charge
  models alone);
* ``"speed"`` - the full chain from the measured speed, grade, ambient and auxiliary power
  (vehicle, current, thermal and charge models together).

Two climate-control modes (``hvac``, issue 12):

* ``"logged"`` - the measured heater and A/C power enter as an auxiliary load (the default);
  a share ``hvac.heater_to_pack_fraction`` (or ``heating_gain``) of the measured heater power
  heats the pack through the drive's ``heat_W`` channel of the one engine;
* ``"model"`` - the modelled cabin and climate control of the ``hvac`` group (switched on),
  which needs only speed, grade and ambient and the set point: the logged heater and A/C
  power are not used (they are the prediction's yardstick: ``cabin_rmse_C``,
  ``heater_rmse_pct_of_mean``, ``hvac_energy_error_pct``).

Every run starts from the drive's first measured temperature and SOC (and cabin temperature):
nothing measured later in the drive enters the prediction. The metrics of the contract
(``../shared/docs/architecture.md``) are ``temperature_rmse_C``, ``temperature_max_abs_C``,
``soc_final_error_pct``, ``current_rmse_A`` and ``energy_error_pct`` (model minus measured).
"""

from __future__ import annotations

import logging
import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from .constants import KELVIN_OFFSET
from .cycles import drive_cycle
from .engine.layout import uses_measured_current
from .errors import InputError
from .io.arrays import DriveArrays, drive_arrays
from .params import Params
from .progress import bar
from .simulation import simulate

log = logging.getLogger(__name__)

METRIC_KEYS = (
    "temperature_rmse_C",
    "temperature_max_abs_C",
    "soc_final_error_pct",
    "current_rmse_A",
    "energy_error_pct",
)
#: The BTMS cooling's COP in ``hvac="logged"`` mode on data with an A/C channel: its electrical
#: power is in that channel (the i3's chiller runs on the A/C compressor), so it draws ~0 more.
LOGGED_CHILLER_COP = 1e12
#: Climate-control modes of :func:`validate_drive` (issue 12).
HVAC_MODES = ("logged", "model")
#: Metrics of the modelled climate control (``hvac="model"``).
HVAC_METRIC_KEYS = (
    "cabin_rmse_C", "heater_rmse_pct_of_mean", "hvac_energy_error_pct", "heater_core_rmse_C",
)  # fmt: skip


#: Grid steps [C] tried, coarsest first, for a temperature channel that reads in steps.
RESOLUTIONS_C = (1.0, 0.5, 0.25, 0.2, 0.1)
#: Share of the readings on a step's grid for the channel to count as reading in that step
#: (the i3 logs ramp between whole degrees over a few samples: about 95 % sit on the grid).
ON_GRID_SHARE = 0.9
#: A sensed rise this many times what the pack's own heat can give is reported.
FAST_RISE_FACTOR = 2.0
#: Two steps of the reading at most this far apart make a sensed rise [s].
FAST_RISE_WINDOW_S = 300.0


@dataclass
class DriveValidation:
    """One drive's prediction and its metrics."""

    name: str
    metrics: dict
    time_s: np.ndarray
    measured: dict
    model: dict
    warnings: list[str] = field(default_factory=list)


def _rmse(a: np.ndarray, b: np.ndarray) -> float:
    return float(np.sqrt(np.mean((a - b) ** 2)))


def validate_drive(
    drive,
    params: Params,
    drive_from: str = "current",
    *,
    use_aux: bool = True,
    t0_C: float | None = None,
    heating_gain: float | None = None,
    hvac: str = "logged",
) -> DriveValidation:
    """Predict one measured drive and compare with its measurements.

    Parameters
    ----------
    drive : MeasuredDrive or DriveArrays
        The drive.
    params : Params
        The parameter set to validate.
    drive_from : {"current", "speed"}
        Drive the model from the measured current or from the speed (full chain).
    use_aux : bool, optional
        Use the measured auxiliary power in ``"speed"`` mode.
    t0_C : float, optional
        Initial temperature [C]; the first measured temperature when None.
    heating_gain : float, optional
        Fraction of the measured heater power that heats the pack [-] (as fitted by
        ``evtherm fit --heating-input``): sets ``hvac.heater_to_pack_fraction``, whose heat
        enters the run's own heat balance (the drive's ``heat_W`` channel in ``"logged"``
        mode, the modelled heater's share in ``"model"`` mode).
    hvac : {"logged", "model"}
        The measured heater and A/C power as a load, or the modelled climate control.

    Returns
    -------
    DriveValidation
        Metrics: ``temperature_rmse_C``, ``temperature_max_abs_C`` [C],
        ``soc_final_error_pct`` [percentage points], ``current_rmse_A`` [A], ``energy_error_pct``
        [%] (model minus measured, None when the data lack the channel; ``current_rmse_A``
        is None when the measured current is the model's input, ``drive_from="current"``), plus
        ``current_rmse_pct_of_peak``, ``temperature_bias_C``, ``energy_measured_Wh``,
        ``energy_model_Wh``, ``duration_s``, ``distance_km``.
    """
    uses_measured_current(drive_from)
    if hvac not in HVAC_MODES:
        raise InputError(f"hvac (--hvac) {hvac!r}: expected one of {', '.join(HVAC_MODES)}")
    modelled = hvac == "model"
    d = drive if isinstance(drive, DriveArrays) else drive_arrays(drive, use_aux=use_aux)
    if drive_from == "current" and d.current_A is None:
        raise InputError(
            f"{d.source or d.name}: --drive-from current needs a current_A column, which drive "
            f"{d.name!r} does not have"
        )
    if t0_C is None and d.temperature_C is not None:
        t0_C = float(d.temperature_C[0])
    soc0 = float(d.soc_pct[0]) if d.soc_pct is not None else None
    if heating_gain is not None:
        if not modelled and d.heater_power_W is None:
            raise InputError(
                f"{d.source or d.name}: a heating gain needs a heater_power_W column, which "
                f"drive {d.name!r} does not have"
            )
        params = params.with_values(
            {"hvac.heater_to_pack_fraction": heating_gain}, source="validate --heating-gain"
        )
    fraction = params.hvac.heater_to_pack_fraction
    if modelled:
        values: dict = {"hvac.enabled": 1.0}
        if d.cabin_C is not None:
            low, _high = d.meta.get("cabin_sensor_range_C", (-np.inf, np.inf))
            first = float(d.cabin_C[0])
            if first <= low:
                first = parked_cabin_C(d, first)
            values["hvac.cabin_initial_C"] = first
        if params.hvac.heater_loop and d.heater_core_C is not None:
            # the heater loop starts at the logged heater-core coolant temperature (a loop
            # still warm from an earlier trip); a soaked car otherwise (the first ambient)
            core0 = float(d.heater_core_C[0])
            if math.isfinite(core0):
                values["hvac.loop_initial_C"] = core0
        params = params.with_values(values)
        cycle = drive_cycle(d, use_aux=False)
    else:
        cycle = drive_cycle(d, use_aux=use_aux)
        if params.hvac.enabled:
            params = params.with_values({"hvac.enabled": 0.0})  # the logged power instead
        if use_aux and d.ac_power_W is not None and params.btms.cooling_power_W > 0:
            # the chiller's compressor power is in the logged A/C channel already: the BTMS
            # keeps its heat, not a second electrical draw
            params = params.with_values({"btms.cop_cooling": LOGGED_CHILLER_COP})
        if fraction > 0.0 and d.heater_power_W is not None:
            logged_heat = fraction * np.clip(d.heater_power_W, 0.0, None)
            cycle.heat_W = logged_heat if cycle.heat_W is None else cycle.heat_W + logged_heat
    result = simulate(
        cycle, params, t0_C=t0_C, soc0_pct=soc0, drive_from=drive_from, stop_at_floor=False
    )
    ts = result.timeseries
    model = {c: ts[c].to_numpy() for c in ("current_A", "temperature_C", "soc_pct", "energy_Wh")}
    model["speed_mps"] = ts["speed_mps"].to_numpy()
    measured: dict = {"speed_mps": d.speed_mps}
    metrics: dict = {k: None for k in METRIC_KEYS}
    metrics["drive_from"] = drive_from
    metrics["duration_s"] = float(d.time_s[-1] - d.time_s[0])
    metrics["distance_km"] = float(np.sum(d.speed_mps[:-1] * np.diff(d.time_s)) / 1000.0)
    metrics["initial_temperature_C"] = t0_C
    metrics["heating_gain"] = heating_gain
    metrics["hvac"] = hvac
    metrics["heater_to_pack_fraction"] = fraction
    if modelled:
        # where the modelled cabin started (the reading, or a floor reading's soak)
        metrics["cabin_initial_C"] = float(ts["cabin_C"].iloc[0])
        _hvac_metrics(d, ts, model, measured, metrics)
    notes: list[str] = []
    if d.temperature_C is not None:
        err = model["temperature_C"] - d.temperature_C
        measured["temperature_C"] = d.temperature_C
        metrics["temperature_rmse_C"] = float(np.sqrt(np.mean(err**2)))
        metrics["temperature_max_abs_C"] = float(np.max(np.abs(err)))
        metrics["temperature_bias_C"] = float(np.mean(err))
        metrics["temperature_final_error_C"] = float(err[-1])
        _sensor_metrics(d, params, ts, err, metrics, notes)
    if d.soc_pct is not None:
        measured["soc_pct"] = d.soc_pct
        metrics["soc_final_error_pct"] = float(model["soc_pct"][-1] - d.soc_pct[-1])
        metrics["soc_used_measured_pct"] = float(d.soc_pct[0] - d.soc_pct[-1])
    if d.current_A is not None:
        measured["current_A"] = d.current_A
        peak = float(np.max(np.abs(d.current_A)))
        metrics["current_peak_A"] = peak
        if drive_from == "current":
            # the measured current is the model's input, not a prediction: no error to report
            metrics["current_is_input"] = True
        else:
            metrics["current_rmse_A"] = _rmse(model["current_A"], d.current_A)
            metrics["current_rmse_pct_of_peak"] = (
                100.0 * metrics["current_rmse_A"] / peak if peak > 0 else None
            )
    e_meas = d.measured_energy_Wh()
    if e_meas is not None:
        measured["energy_Wh"] = (
            np.concatenate([[0.0], np.cumsum((d.voltage_V * d.current_A)[:-1] * np.diff(d.time_s))])
            / 3600.0
        )
        e_model = float(model["energy_Wh"][-1])
        metrics["energy_measured_Wh"] = e_meas
        metrics["energy_model_Wh"] = e_model
        metrics["energy_error_pct"] = (
            100.0 * (e_model - e_meas) / abs(e_meas) if e_meas != 0 else None
        )
    log.info(
        "validated %s from %s: temperature RMSE %s C, final SOC error %s pts", d.name,
        drive_from, metrics["temperature_rmse_C"], metrics["soc_final_error_pct"],
    )  # fmt: skip
    return DriveValidation(d.name, metrics, d.time_s, measured, model, [*result.warnings, *notes])


def _sensor_metrics(d: DriveArrays, params: Params, ts, err, metrics: dict, notes: list) -> None:
    """What the temperature channel itself limits: its step (``temperature_resolution_C``;
    a uniform rounding error alone gives an RMSE of step/sqrt(12)) and its rises faster than
    the lumped pack can warm (``temperature_fast_rises``, the fastest in
    ``temperature_fastest_rise`` with the model's error at its end), with a warning."""
    step = temperature_resolution_C(d.temperature_C)
    metrics["temperature_resolution_C"] = step
    if step is None or d.current_A is None:
        return
    # the heat the run itself put into the pack from outside: the heater's share (or the
    # drive's heat channel), the BTMS heating and the coolant's conduction, where positive
    outside = ("heat_to_pack_W", "heat_btms_W", "heat_coolant_W")
    heat = sum(np.clip(ts[c].to_numpy(), 0.0, None) for c in outside)
    rises = fast_sensed_rises(
        d.time_s, d.temperature_C, d.current_A, params, step, d.ambient_C, heat
    )
    metrics["temperature_fast_rises"] = len(rises)
    if not rises:
        return
    fastest = dict(rises[0])
    j = int(np.searchsorted(d.time_s, fastest["end_s"]))
    fastest["model_error_C"] = float(err[min(j, err.size - 1)])
    metrics["temperature_fastest_rise"] = fastest
    notes.append(
        f"the measured temperature rises {fastest['rise_C']:g} C in "
        f"{fastest['end_s'] - fastest['start_s']:.0f} s at {fastest['start_s']:.0f} s, "
        f"{fastest['factor']:.1f}x the most the pack's own heat can give "
        f"({fastest['bound_C']:.2f} C; {len(rises)} such rise(s)): the sensor reads a place "
        "that warms faster than the pack's mean, which a lumped pack cannot follow (the "
        f"model's error there: {fastest['model_error_C']:+.2f} C)"
    )


def _on_grid(x: np.ndarray, step_C: float) -> np.ndarray:
    """The readings that lie on the grid of ``step_C`` (to 1e-6 of a step)."""
    return np.abs(x / step_C - np.round(x / step_C)) < 1e-6


def temperature_resolution_C(reading_C: np.ndarray) -> float | None:
    """The step a temperature channel reads in [C] (the i3's: 1.0), or None when it is not
    one of :data:`RESOLUTIONS_C`: the coarsest step with :data:`ON_GRID_SHARE` of the finite
    readings on its grid, when the channel moves at all."""
    x = np.asarray(reading_C, dtype=float)
    x = x[np.isfinite(x)]
    if x.size < 2 or np.ptp(x) == 0.0:
        return None
    for step in RESOLUTIONS_C:
        if np.mean(_on_grid(x, step)) >= ON_GRID_SHARE:
            return step
    return None


def fast_sensed_rises(
    time_s: np.ndarray,
    reading_C: np.ndarray,
    current_A: np.ndarray,
    params: Params,
    step_C: float,
    ambient_C: np.ndarray | float | None = None,
    heat_W: np.ndarray | None = None,
) -> list[dict]:
    """Rises of a stepped temperature reading faster than the lumped pack can warm.

    Two upward steps of the reading, into level ``L`` at ``t_a`` and later into ``L + m``
    (``m > 0``, at most :data:`FAST_RISE_WINDOW_S` apart), mean the sensed temperature rose by
    ``m`` between them. The most the pack of ``params`` can warm from ``t_a`` to ``t_b`` is
    every heat its balance can receive, with no loss: the ohmic heat at the largest
    resistance the pack has there (``thermal.resistance_ohm`` times the Arrhenius factor at
    ``L - step_C``, the colder end, times the largest resistance-SOC factor), the entropic
    heat's magnitude, a negative ``thermal.heat_offset_W``, the ambient's heat when the air
    is warmer than ``L - step_C``, and ``heat_W`` (heat into the pack from outside it: the
    heater's share, a BTMS heater, a drive's heat channel), over the heat capacity. Each
    rise above :data:`FAST_RISE_FACTOR` times that bound, the fastest first: ``{"start_s",
    "end_s", "rise_C", "bound_C", "factor"}``, for each level reached (the fastest way up to
    it)."""
    from .battery import arrhenius_factor

    t = np.asarray(time_s, dtype=float)
    x = np.asarray(reading_C, dtype=float)
    i = np.nan_to_num(np.asarray(current_A, dtype=float))
    grid = np.isfinite(x) & _on_grid(x, step_C)
    idx = np.flatnonzero(grid)
    if idx.size < 2:
        return []
    level = np.round(x[idx] / step_C)
    up = idx[1:][np.diff(level) > 0]  # the first sample on each higher level
    if up.size < 2:
        return []
    th, bat = params.thermal, params.battery
    soc_factor = bat.resistance_soc()[1]
    r_max = th.resistance_ohm * (float(np.max(soc_factor)) if soc_factor.size else 1.0)
    dt = np.diff(t)
    i2 = np.concatenate([[0.0], np.cumsum((i * i)[:-1] * dt)])
    ia = np.concatenate([[0.0], np.cumsum(np.abs(i)[:-1] * dt)])
    q = np.zeros_like(t) if heat_W is None else np.clip(np.nan_to_num(heat_W), 0.0, None)
    qi = np.concatenate([[0.0], np.cumsum(q[:-1] * dt)])
    if ambient_C is None:
        amb = np.full_like(t, -np.inf)
    else:
        amb = np.nan_to_num(np.broadcast_to(np.asarray(ambient_C, dtype=float), t.shape),
                            nan=-np.inf)  # fmt: skip
    gain_W = max(-th.heat_offset_W, 0.0)
    found: dict[float, dict] = {}
    for a in range(up.size):
        ja = up[a]
        cold = x[ja] - step_C
        factor_t = float(
            arrhenius_factor(cold, bat.activation_energy_J_mol, bat.reference_temperature_C)
        )
        for b in range(a + 1, up.size):
            jb = up[b]
            span = t[jb] - t[ja]
            if span > FAST_RISE_WINDOW_S:
                break
            rise = x[jb] - x[ja]
            if rise <= 0.0:  # the reading fell back in between
                continue
            warm_air = max(float(np.max(amb[ja : jb + 1])) - cold, 0.0)
            heat_J = (
                r_max * factor_t * (i2[jb] - i2[ja])
                + abs(th.entropic_V_K) * (x[jb] + step_C + KELVIN_OFFSET) * (ia[jb] - ia[ja])
                + (gain_W + th.conductance_W_K * warm_air) * span
                + (qi[jb] - qi[ja])
            )
            bound = heat_J / th.heat_capacity_J_K
            ratio = rise / bound if bound > 0.0 else math.inf
            if ratio > FAST_RISE_FACTOR:
                best = found.get(x[jb])
                if best is None or ratio > best["factor"]:
                    found[x[jb]] = {"start_s": float(t[ja]), "end_s": float(t[jb]),
                                    "rise_C": float(rise), "bound_C": float(bound),
                                    "factor": float(ratio)}  # fmt: skip
    return sorted(found.values(), key=lambda r: -r["factor"])


def parked_cabin_C(d: DriveArrays, floor_C: float) -> float:
    """The cabin's start when its sensor reads its floor ``floor_C`` at the first sample.

    The reading is a bound: the parked cabin is at most there. Below it the best evidence is
    the heater-core coolant (in the dashboard's HVAC box, inside the cabin: a car soaked in a
    garage, or still warm from an earlier trip, has it above the outside air) when that is
    logged, finite and warmer than the ambient; else the ambient (a car soaked outside).
    Capped at the floor either way (a core still hot from an earlier trip says the loop is
    warm, not the cabin)."""
    evidence = [float(x[0]) for x in (d.ambient_C, d.heater_core_C) if x is not None]
    evidence = [x for x in evidence if math.isfinite(x)]
    return min(floor_C, max(evidence)) if evidence else floor_C


def _hvac_metrics(d: DriveArrays, ts, model: dict, measured: dict, metrics: dict) -> None:
    """Modelled climate control against the logged one: cabin, heater and HVAC energy."""
    model["cabin_C"] = ts["cabin_C"].to_numpy()
    model["hvac_power_W"] = ts["hvac_power_W"].to_numpy()
    heat = ts["hvac_heat_W"].to_numpy()
    model["heater_W"] = np.clip(heat, 0.0, None)
    if "heater_loop_C" in ts.columns:
        model["heater_loop_C"] = ts["heater_loop_C"].to_numpy()
        if d.heater_core_C is not None and np.all(np.isfinite(d.heater_core_C)):
            measured["heater_loop_C"] = d.heater_core_C
            metrics["heater_core_rmse_C"] = _rmse(model["heater_loop_C"], d.heater_core_C)
    if d.cabin_C is not None:
        measured["cabin_C"] = d.cabin_C
        # only readings inside the sensor's range (its ends are bounds, not readings)
        low, high = d.meta.get("cabin_sensor_range_C", (-np.inf, np.inf))
        inside = (d.cabin_C > low) & (d.cabin_C < high)
        if inside.any():
            err = model["cabin_C"][inside] - d.cabin_C[inside]
            metrics["cabin_rmse_C"] = float(np.sqrt(np.mean(err**2)))
            metrics["cabin_bias_C"] = float(np.mean(err))
            metrics["cabin_samples_used"] = int(inside.sum())
    dt = np.diff(d.time_s)
    if d.heater_power_W is not None:
        logged = np.clip(d.heater_power_W, 0.0, None)
        measured["heater_W"] = logged
        mean = float(np.mean(logged))
        rmse = _rmse(model["heater_W"], logged)
        metrics["heater_rmse_W"] = rmse
        metrics["heater_rmse_pct_of_mean"] = 100.0 * rmse / mean if mean > 0 else None
    parts = [x for x in (d.heater_power_W, d.ac_power_W) if x is not None]
    if parts:
        logged_hvac = np.clip(sum(parts), 0.0, None)
        e_log = float(np.sum(logged_hvac[:-1] * dt))
        e_mod = float(np.sum(model["hvac_power_W"][:-1] * dt))
        metrics["hvac_energy_logged_Wh"] = e_log / 3600.0
        metrics["hvac_energy_model_Wh"] = e_mod / 3600.0
        metrics["hvac_energy_error_pct"] = 100.0 * (e_mod - e_log) / e_log if e_log > 0 else None


def summarise(results: Sequence[DriveValidation]) -> dict:
    """Median, mean and worst of each metric over drives (None-valued drives left out)."""
    out: dict = {"n_drives": len(results)}
    for key in (*METRIC_KEYS, "current_rmse_pct_of_peak", *HVAC_METRIC_KEYS):
        vals = np.array([r.metrics[key] for r in results if r.metrics.get(key) is not None])
        if vals.size == 0:
            continue
        worst = float(vals[np.argmax(np.abs(vals))])
        out[key] = {
            "median": float(np.median(vals)),
            "mean": float(np.mean(vals)),
            "worst": worst,  # signed: the value of the drive farthest from zero
            "worst_abs": abs(worst),
            "median_abs": float(np.median(np.abs(vals))),
        }
    return out


def validate(
    drives: Sequence,
    params: Params,
    drive_from: str = "current",
    *,
    use_aux: bool = True,
    heating_gain: float | None = None,
    hvac: str = "logged",
) -> tuple[list[DriveValidation], dict]:
    """Validate a parameter set on several drives; returns per-drive results and a summary."""
    results = [
        validate_drive(d, params, drive_from, use_aux=use_aux, heating_gain=heating_gain, hvac=hvac)
        for d in bar(drives, desc="validate", unit="drive")
    ]
    return results, summarise(results)


def metrics_document(
    results: Sequence[DriveValidation], summary: dict, params: Params, sources: Sequence[str]
) -> dict:
    """The ``metrics.json`` document: per drive metrics, the summary and provenance."""
    return {
        "params": params.name,
        "drive_from": results[0].metrics["drive_from"] if results else None,
        "drives": {r.name: r.metrics for r in results},
        "summary": summary,
        "files": list(sources),
        "warnings": {r.name: r.warnings for r in results if r.warnings},
    }


def validation_figure(result: DriveValidation, path: Path, title: str | None = None) -> None:
    """:func:`draw_validation` saved as PNG to ``path``."""
    draw_validation(result, title).savefig(path, dpi=110)


def draw_validation(result: DriveValidation, title: str | None = None):
    """Measured against model over time: speed, current, temperature and SOC (a Figure)."""
    from .report import figure_maker

    plt = figure_maker()
    t = result.time_s / 60.0
    panels = [("speed_mps", "speed [km/h]", 3.6)]
    for key, label in (("current_A", "current [A]"), ("temperature_C", "temperature [C]"),
                       ("soc_pct", "SOC [%]"), ("cabin_C", "cabin [C]"),
                       ("heater_W", "heater [W]")):  # fmt: skip
        if key in result.measured:
            panels.append((key, label, 1.0))
    fig, axes = plt.subplots(len(panels), 1, figsize=(9, 2.2 * len(panels) + 0.6), sharex=True,
                             constrained_layout=True)  # fmt: skip
    axes = np.atleast_1d(axes)
    for ax, (key, label, scale) in zip(axes, panels, strict=True):
        if key in result.measured:
            ax.plot(t, result.measured[key] * scale, color="0.2", lw=0.9, label="measured")
        if key in result.model and key != "speed_mps":
            ax.plot(t, result.model[key] * scale, color="tab:red", lw=0.9, label="model")
        ax.set_ylabel(label)
        ax.grid(alpha=0.3)
        ax.legend(loc="upper right", fontsize=8)  # every panel says which line is which
    axes[-1].set_xlabel("time [min]")
    m = result.metrics
    text = f"{result.name}, from {m['drive_from']}"
    if m.get("temperature_rmse_C") is not None:
        text += f": T RMSE {m['temperature_rmse_C']:.2f} C, max {m['temperature_max_abs_C']:.2f} C"
    if m.get("soc_final_error_pct") is not None:
        text += f", SOC end {m['soc_final_error_pct']:+.2f} pts"
    if m.get("energy_error_pct") is not None:
        text += f", energy {m['energy_error_pct']:+.1f} %"
    fig.suptitle(title or text, fontsize=10)
    return fig


def summary_figure(results: Sequence[DriveValidation], path: Path, title: str = "") -> None:
    """Temperature error over time of every drive, and the per-drive RMSE bars (PNG)."""
    from .report import figure_maker

    plt = figure_maker()
    fig, (ax1, ax2) = plt.subplots(1, 2, figsize=(11, 4), constrained_layout=True)
    names, rmse = [], []
    for r in results:
        if "temperature_C" not in r.measured:
            continue
        err = r.model["temperature_C"] - r.measured["temperature_C"]
        ax1.plot(r.time_s / 60.0, err, lw=0.7, label=r.name)
        names.append(r.name)
        rmse.append(r.metrics["temperature_rmse_C"])
    ax1.axhline(0, color="0.5", lw=0.6)
    for y in (-1, 1):
        ax1.axhline(y, color="0.6", lw=0.6, ls="--")
    ax1.set_xlabel("time [min]")
    ax1.set_ylabel("model - measured temperature [C]")
    ax1.grid(alpha=0.3)
    if len(names) <= 12:
        ax1.legend(fontsize=7, ncol=2)
    ax2.bar(range(len(rmse)), rmse, color="tab:orange")
    ax2.set_xticks(range(len(rmse)), names, rotation=60, fontsize=7)
    ax2.set_ylabel("temperature RMSE [C]")
    ax2.grid(alpha=0.3, axis="y")
    fig.suptitle(title, fontsize=10)
    fig.savefig(path, dpi=110)
    plt.close(fig)

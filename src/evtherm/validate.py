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
    if d.temperature_C is not None:
        err = model["temperature_C"] - d.temperature_C
        measured["temperature_C"] = d.temperature_C
        metrics["temperature_rmse_C"] = float(np.sqrt(np.mean(err**2)))
        metrics["temperature_max_abs_C"] = float(np.max(np.abs(err)))
        metrics["temperature_bias_C"] = float(np.mean(err))
        metrics["temperature_final_error_C"] = float(err[-1])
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
    return DriveValidation(d.name, metrics, d.time_s, measured, model, list(result.warnings))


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

"""The fit report: values with intervals, fit metrics per channel and drive, and figures.

Figures follow the seed paper's Figures 4 to 6: for each stage the measured and fitted channel
against time (left) and fitted against measured (right, with the 1:1 line).
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np

from .estimates import StageResult
from .pipeline import Identification

#: Length of the time window shown for fast channels (force, current) [s], as in Fig. 4a/5a.
WINDOW_S = 300.0
#: Most points drawn in a scatter panel.
MAX_SCATTER_POINTS = 20000
#: Points per drive of a slow channel's line in the time plot (drawn every k-th sample).
MAX_LINE_POINTS = 3000

_UNITS = {
    "vehicle.mass_kg": "kg",
    "vehicle.drag_coefficient": "-",
    "vehicle.rolling_resistance": "-",
    "powertrain.aux_current_A": "A",
    "powertrain.efficiency_drive": "-",
    "powertrain.efficiency_regen": "-",
    "thermal.conductance_W_K": "W/K",
    "thermal.entropic_V_K": "V/K",
    "thermal.heat_offset_W": "W",
    "thermal.resistance_ohm": "ohm",
    "thermal.heat_capacity_J_K": "J/K",
    "battery.capacity_Ah": "Ah",
    "battery.activation_energy_J_mol": "J/mol",
    "battery.resistance_ohm": "ohm",
    "vehicle.road_load_A_N": "N",
    "vehicle.road_load_B_N_per_mps": "N/(m/s)",
    "vehicle.road_load_C_N_per_mps2": "N/(m/s)^2",
    "powertrain.loss_noload_W": "W",
    "powertrain.loss_linear": "-",
    "powertrain.loss_quadratic_per_W": "1/W",
    "powertrain.accessory_power_W": "W",
    "battery.voltage_V": "V",
    "heating_gain": "-",
}


def _fmt(x) -> str:
    if x is None:
        return "n/a"
    x = float(x)
    if not math.isfinite(x):
        return "n/a"
    return f"{x:.5g}"


def figure_names(ident: Identification, stem: str) -> list[str]:
    """File names of the figures :func:`write_figures` writes for ``ident``."""
    return [f"{stem}-fit-{s.stage}.png" for s in ident.stages if s.series is not None]


def report_markdown(ident: Identification, toml_name: str, figures: list[str]) -> str:
    """The fit report as Markdown."""
    lines = [f"# Fit report: {toml_name}", ""]
    lines.append(f"Drives ({len(ident.drives)}): {', '.join(ident.drives)}")
    lines.append("")
    for stage in ident.stages:
        lines += _stage_markdown(stage)
    if ident.skipped:
        lines += ["## Stages not run", ""]
        lines += [f"- {k}: {v}" for k, v in ident.skipped.items()]
        lines.append("")
    if ident.fixed_by_data:
        lines += ["## Fixed by the identifiability analysis", ""]
        lines += [f"- `{k}`: {why}" for k, why in ident.fixed_by_data.items()] + [""]
    if ident.masked:
        lines += ["## Masked in the thermal stage", ""] + [f"- {m}" for m in ident.masked]
        lines.append("")
    if ident.left_out:
        lines += ["## Drives a stage could not use", ""]
        for stage, drives in ident.left_out.items():
            lines += [f"- {stage}: {name}: {why}" for name, why in drives.items()]
        lines.append("")
    if ident.notes:
        lines += ["## Notes", ""] + [f"- {n}" for n in ident.notes] + [""]
    if ident.check is not None:
        verdict = "consistent" if ident.physical else "**NOT PHYSICAL**"
        lines += ["## Consistency check", "", f"Verdict: {verdict} (`evtherm check`).", ""]
        lines += [f"- problem: {p}" for p in ident.check["problems"]]
        lines += [f"- note: {n}" for n in ident.check["notes"]] + [""]
    if ident.cv is not None:
        from .crossval import cv_markdown

        lines += cv_markdown(ident.cv)
    warns = ident.warnings
    lines += ["## Warnings", ""]
    lines += [f"- {w}" for w in warns] if warns else ["- none"]
    lines.append("")
    if figures:
        lines += ["## Figures", ""] + [f"![{f}]({f})" for f in figures] + [""]
    return "\n".join(lines)


def _stage_markdown(stage: StageResult) -> list[str]:
    lines = [f"## Stage {stage.stage}", ""]
    lines += ["| parameter | value | std. error | 95 % interval | unit |", "|---|---|---|---|---|"]
    for k in stage.names:
        lo, hi = stage.interval95.get(k, (None, None))
        lines.append(
            f"| `{k}` | {_fmt(stage.values[k])} | {_fmt(stage.stderr.get(k))} | "
            f"[{_fmt(lo)}, {_fmt(hi)}] | {_UNITS.get(k, '')} |"
        )
    lines.append("")
    if stage.fixed:
        lines.append("Imposed: " + ", ".join(f"`{k}` = {_fmt(v)}" for k, v in stage.fixed.items()))
        lines.append("")
    if len(stage.names) > 1:
        lines.append("Correlation matrix:")
        lines.append("")
        short = [k.split(".")[-1] for k in stage.names]
        lines.append("| | " + " | ".join(short) + " |")
        lines.append("|---" * (len(short) + 1) + "|")
        for name, row in zip(short, np.asarray(stage.correlation), strict=True):
            lines.append(f"| {name} | " + " | ".join(_fmt(x) for x in row) + " |")
        lines.append("")
    m = stage.metrics
    if "rmse" in m:
        unit = m.get("unit", "")
        lines.append(
            f"Fit of {m.get('channel', '')}: RMSE {_fmt(m['rmse'])} {unit}, MAE "
            f"{_fmt(m['mae'])} {unit}, max |error| {_fmt(m['max_abs'])} {unit}, R^2 "
            f"{_fmt(m.get('r2'))}, {m.get('n_samples')} samples; residual autocorrelation "
            f"factor {_fmt(m.get('autocorrelation_factor'))} (standard errors use n/factor)."
        )
        lines.append("")
    if "iterations" in stage.info:
        state = "converged" if stage.info.get("converged") else "did NOT converge"
        lines.append(
            f"Nonlinear fit: {state} after {stage.info['iterations']} iterations "
            f"({stage.info.get('message', '')})."
        )
        lines.append("")
    per = m.get("per_drive")
    if per:
        unit = m.get("unit", "")
        lines += [f"| drive | RMSE [{unit}] | max abs [{unit}] | bias [{unit}] | samples |",
                  "|---|---|---|---|---|"]  # fmt: skip
        for name, dm in per.items():
            lines.append(
                f"| {name} | {_fmt(dm['rmse'])} | {_fmt(dm['max_abs'])} | {_fmt(dm['bias'])} | "
                f"{dm['n_samples']} |"
            )
        lines.append("")
    if stage.warnings:
        lines += [f"- warning: {w}" for w in stage.warnings] + [""]
    return lines


def report_json(ident: Identification) -> str:
    from ..fileio import json_safe

    return json.dumps(json_safe(plain_python(ident.to_dict())), indent=2) + "\n"


def plain_python(x):
    """``x`` with NumPy arrays, scalars and tuples turned into plain Python (for JSON)."""
    if isinstance(x, dict):
        return {str(k): plain_python(v) for k, v in x.items()}
    if isinstance(x, list | tuple):
        return [plain_python(v) for v in x]
    if isinstance(x, np.ndarray):
        return plain_python(x.tolist())
    if isinstance(x, np.floating | np.integer):
        return x.item()
    if isinstance(x, np.bool_):
        return bool(x)
    return x


def stage_figure(stage: StageResult, path: Path) -> None:
    """Measured and fitted channel over time, and fitted against measured (PNG)."""
    from ..report import figure_maker

    plt = figure_maker()
    s = stage.series
    unit = stage.metrics.get("unit", "")
    channel = stage.metrics.get("channel", "")
    fig, (ax1, ax2) = plt.subplots(1, 2, figsize=(12, 4.2), constrained_layout=True,
                                   gridspec_kw={"width_ratios": [2.2, 1]})  # fmt: skip
    measured, model = s["measured"], s["model"]
    slow = channel in ("temperature_C", "soc_pct", "cabin_C")
    if slow:
        offset = 0.0
        for name, seg in zip(s["drives"], s["segments"], strict=True):
            t = s["time_s"][seg]
            t = t - t[0] + offset
            # a slow channel: every k-th sample of a long drive draws the same line
            k = max(1, t.size // MAX_LINE_POINTS)
            ax1.plot(t[::k] / 60.0, measured[seg][::k], color="0.25", lw=0.9)
            ax1.plot(t[::k] / 60.0, model[seg][::k], color="tab:red", lw=1.0)
            ax1.axvline(offset / 60.0, color="0.8", lw=0.5)
            if len(s["drives"]) <= 16:
                ax1.text(offset / 60.0, ax1.get_ylim()[1], name, fontsize=6, va="top")
            offset = t[-1] + 60.0
        ax1.set_xlabel("time, drives end to end [min]")
    else:
        seg = max(s["segments"], key=lambda g: g.stop - g.start)
        t = s["time_s"][seg]
        # the 300 s window with the largest spread of the measured channel
        centre = t[0] + (t[-1] - t[0]) / 2
        window = (t >= centre - WINDOW_S / 2) & (t <= centre + WINDOW_S / 2)
        ax1.plot(t[window], measured[seg][window], color="0.25", lw=0.9)
        ax1.plot(t[window], model[seg][window], color="tab:red", lw=0.9)
        name = s["drives"][s["segments"].index(seg)]
        ax1.set_xlabel(f"time in {name} [s]")
    ax1.set_ylabel(f"{channel} [{unit}]")
    # a fixed corner: loc="best" searched every drawn point (3 of the fit's 9 s on 24 trips)
    ax1.legend(["measured", "model"], fontsize=8, loc="upper right")
    ax1.grid(alpha=0.3)
    step = max(1, measured.size // MAX_SCATTER_POINTS)
    ax2.scatter(measured[::step], model[::step], s=2, alpha=0.3, color="tab:blue")
    lo = float(min(measured.min(), model.min()))
    hi = float(max(measured.max(), model.max()))
    ax2.plot([lo, hi], [lo, hi], color="0.3", lw=0.8)
    ax2.set_xlabel(f"measured [{unit}]")
    ax2.set_ylabel(f"model [{unit}]")
    ax2.grid(alpha=0.3)
    m = stage.metrics
    fig.suptitle(
        f"stage {stage.stage}: {channel}, RMSE {m['rmse']:.3g} {unit}, R^2 {m['r2']:.4f}",
        fontsize=10,
    )
    fig.savefig(path, dpi=110)
    plt.close(fig)


def report_writers(ident: Identification, toml_path: Path) -> dict:
    """``{file name: writer(path)}`` of the report files that go beside ``toml_path``."""
    stem = toml_path.stem
    figures = figure_names(ident, stem)
    writers = {
        f"{stem}-report.md": lambda p: p.write_text(
            report_markdown(ident, toml_path.name, figures), encoding="utf-8"
        ),
        f"{stem}-report.json": lambda p: p.write_text(report_json(ident), encoding="utf-8"),
    }
    for stage in ident.stages:
        if stage.series is not None:
            writers[f"{stem}-fit-{stage.stage}.png"] = lambda p, stage=stage: stage_figure(stage, p)
    return writers

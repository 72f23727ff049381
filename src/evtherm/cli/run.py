"""``evtherm simulate``, ``check``, ``presets`` and ``cycles``."""

from __future__ import annotations

import json
from collections.abc import Callable
from pathlib import Path

from ..engine.layout import DRIVE_FROM, INTEGRATORS, ON_INFEASIBLE
from ..fileio import format_number, require_parquet
from ..html_report import REPORT_NAME
from ..params import DEFAULT_PRESET
from .common import (
    DEFAULT_OUT,
    EXIT_CHECK_FAILED,
    EXIT_OK,
    add_params_options,
    add_report_option,
    json_safe,
    load_params_from_args,
    marker,
    prepare_out,
    run_exit,
    write_outputs,
    write_timeseries,
)  # fmt: skip

#: The default preset's ambient (its thermal.ambient_C), named in ``simulate --help``.
DEFAULT_AMBIENT_C = 22.0


def register(sub) -> dict:
    sim = sub.add_parser(
        "simulate", help="run a drive and write time series, summary, figures",
        description=f"Run a drive with a parameter set (default: the preset {DEFAULT_PRESET}, "
        f"ambient from its thermal.ambient_C, {DEFAULT_AMBIENT_C:g} C) and write the time "
        "series, the summary and figures.",
    )  # fmt: skip
    add_params_options(sim)
    sim.add_argument(
        "--vehicle", metavar="FILE.yaml",
        help="a FASTSim 3 vehicle file as the parameter set (instead of --preset/--params)",
    )  # fmt: skip
    sim.add_argument(
        "--cycle", default="sinusoid",
        help="drive: udds, hwfet, us06, wltc_3b, sinusoid, constant:KMH, segments:..., "
        "paper-sequence, or a CSV file (default: the paper's sinusoid, one hour)",
    )  # fmt: skip
    sim.add_argument("--duration", type=float, help="length of the drive [s]")
    sim.add_argument("--dt", type=float, default=1.0, help="step of synthetic drives [s]")
    sim.add_argument("--cycles-dir", help="folder of standard cycle CSVs (or $EVTHERM_CYCLES_DIR)")
    sim.add_argument("--t0", type=float, help="initial pack temperature [C] (default: ambient)")
    sim.add_argument("--soc0", type=float, help="initial SOC [%%] (default: the preset's)")
    sim.add_argument(
        "--ambient", type=float,
        help="constant ambient temperature [C] (default: the drive's own ambient, else the "
        f"parameter set's thermal.ambient_C, {DEFAULT_AMBIENT_C:g} C for {DEFAULT_PRESET})",
    )  # fmt: skip
    sim.add_argument(
        "--integrator", choices=list(INTEGRATORS), default="exact",
        help="thermal step: exact (Eq. 16, default) or explicit Euler (Eq. 17, first order)",
    )  # fmt: skip
    sim.add_argument(
        "--drive-from", choices=list(DRIVE_FROM), default="speed",
        help="for measured data: compute the current from speed (default here; validate "
        "defaults to current) or use the file's measured current",
    )  # fmt: skip
    sim.add_argument("--soc-floor", type=float, help="SOC at which the pack counts as empty [%%]")
    sim.add_argument(
        "--at-floor", choices=["stop", "flag"], default="stop",
        help="at the SOC floor: stop the run (default) or run on and flag it",
    )  # fmt: skip
    sim.add_argument(
        "--on-infeasible", choices=list(ON_INFEASIBLE), default="stop",
        help="when the demand exceeds U_oc^2/(4R): stop (default) or clip the current",
    )  # fmt: skip
    sim.add_argument("--out", help=f"output folder (default: ./{DEFAULT_OUT}, numbered if taken)")
    sim.add_argument("--force", action="store_true", help="overwrite files in an existing --out")
    sim.add_argument("--no-figures", action="store_true", help="skip the PNG figures")
    sim.add_argument(
        "--format", choices=["csv", "parquet"], default="csv",
        help="time-series file: timeseries.csv (default) or timeseries.parquet (needs pyarrow)",
    )  # fmt: skip
    add_report_option(sim)

    chk = sub.add_parser("check", help="consistency check of a parameter set (exit 1 if not)")
    add_params_options(chk)

    sub.add_parser("presets", help="list the built-in parameter sets")
    sub.add_parser("cycles", help="list the built-in drives")
    return {
        "simulate": cmd_simulate,
        "check": cmd_check,
        "presets": cmd_presets,
        "cycles": cmd_cycles,
    }


def cmd_simulate(args) -> int:
    from ..cycles import load_cycle
    from ..simulation import simulate

    params = load_params_from_args(args)
    if args.format == "parquet":
        require_parquet()
    if args.soc_floor is not None:
        params = params.with_values({"battery.soc_floor_pct": args.soc_floor}, "--soc-floor")
    cycle = load_cycle(
        args.cycle, duration_s=args.duration, dt_s=args.dt, cycles_dir=args.cycles_dir
    )
    series = f"timeseries.{args.format}"
    names = [series, "summary.json"]
    if not args.no_figures:
        names.append("run.png")
    if args.report:
        names.append(REPORT_NAME)
    # --force without --out: overwrite the default folder instead of numbering a new one
    default = DEFAULT_OUT if args.force else None  # --force without --out: the default folder
    out = prepare_out(args.out if args.out is not None else default, args.force, names)
    marker("computing")
    result = simulate(
        cycle, params, t0_C=args.t0, soc0_pct=args.soc0, ambient_C=args.ambient,
        integrator=args.integrator, stop_at_floor=args.at_floor == "stop",
        drive_from=args.drive_from,
        on_infeasible=args.on_infeasible, jit="auto",
    )  # fmt: skip
    summary = json_safe(result.summary)
    writers: dict[str, Callable[[Path], None]] = {
        series: lambda p: write_timeseries(result, p, args.format),
        "summary.json": lambda p: p.write_text(json.dumps(summary, indent=2) + "\n"),
    }
    if not args.no_figures:
        from ..report import run_figure

        writers["run.png"] = lambda p: run_figure(result, p)
    if args.report:
        from ..html_report import run_report

        page = run_report(result, subtitle=f"evtherm simulate --cycle {args.cycle}")
        writers[REPORT_NAME] = lambda p: p.write_text(page, encoding="utf-8")
    write_outputs(out, writers)
    if not args.quiet:
        print(format_summary(result.summary))
        print(f"wrote {', '.join(names)} to {out}/")
    return run_exit("simulate", result.warnings)


def format_summary(s: dict) -> str:
    def num(key, fmt, unit=""):
        value = s.get(key)
        return "n/a" if value is None else f"{format_number(value, fmt)}{unit}"

    from ..simulation import soc_at_range_end

    soc_end = num("soc_final_pct", ".2f", " %")
    if s.get("soc_final_pct") is not None and soc_at_range_end(s) != s["soc_final_pct"]:
        # the last step crosses the floor; the range and time to empty are interpolated to it
        soc_end = f"{format_number(soc_at_range_end(s), '.2f')} % (the floor, reached)"

    lines = [
        f"drive        {s.get('cycle', '')} with preset {s.get('preset', '')} ({s.get('status')})",
        f"duration     {num('duration_s', '.0f', ' s')}   "
        f"distance {num('distance_km', '.2f', ' km')}",
        f"energy       {num('energy_kWh', '.3f', ' kWh')}   charge {num('charge_Ah', '.2f', ' Ah')}"
        f"   consumption {num('consumption_Wh_per_km', '.1f', ' Wh/km')}",
        f"SOC          {num('soc_initial_pct', '.2f')} -> {soc_end}",
        f"temperature  {num('temperature_initial_C', '.2f')} -> "
        f"{num('temperature_final_C', '.2f', ' C')}   (min {num('temperature_min_C', '.2f')}, "
        f"max {num('temperature_max_C', '.2f')})",
        f"range        {num('range_km', '.1f', ' km')}   time to empty "
        f"{num('time_to_empty_s', '.0f', ' s')}   ({s.get('range_basis', '')})",
    ]
    if s.get("cabin_final_C") is not None:
        lines.append(
            f"climate      {num('hvac_energy_kWh', '.3f', ' kWh')} from the pack   cabin at the "
            f"end {num('cabin_final_C', '.2f', ' C')}"
        )
    for w in s.get("warnings", []):
        lines.append(f"warning: {w}")
    return "\n".join(lines)


def cmd_check(args) -> int:
    from ..check import check_params

    report = check_params(load_params_from_args(args))
    print(report.format())
    return EXIT_OK if report.consistent else EXIT_CHECK_FAILED


def cmd_presets(args) -> int:
    from ..params import DEFAULT_PRESET, load_preset, preset_names

    for name in preset_names():
        mark = " (default)" if name == DEFAULT_PRESET else ""
        print(f"{name}{mark}: {load_preset(name).description}")
    return EXIT_OK


def cmd_cycles(args) -> int:
    from ..cycles import builtin_cycles

    for name, text in builtin_cycles().items():
        print(f"{name:28} {text}")
    return EXIT_OK

"""``evtherm fit`` and ``evtherm validate``: the commands over :mod:`evtherm.identify`."""

from __future__ import annotations

import dataclasses
import json
import sys
from pathlib import Path

from ..engine.layout import DRIVE_FROM
from ..errors import InputError
from ..fileio import format_number
from .common import (
    EXIT_CHECK_FAILED,
    EXIT_OK,
    add_loader_options,
    add_params_options,
    add_report_option,
    json_safe,
    load_params_from_args,
    prepare_out,
    write_outputs,
)  # fmt: skip


def _bound(text: str) -> tuple[str, tuple[float, float]]:
    from ..params import split_key

    if "=" not in text or ":" not in text.split("=", 1)[1]:
        raise InputError(f"--bound {text!r}: expected GROUP.KEY=LOWER:UPPER (e.g. 0:inf)")
    key, rng = text.split("=", 1)
    key = key.strip()
    split_key(key)
    lo_text, hi_text = rng.split(":", 1)
    try:
        lo = float(lo_text) if lo_text.strip() else -float("inf")
        hi = float(hi_text) if hi_text.strip() else float("inf")
    except ValueError:
        raise InputError(f"--bound {text!r}: bounds must be numbers") from None
    if not lo < hi:
        raise InputError(f"--bound {text!r}: the lower bound must be below the upper")
    return key, (lo, hi)


def _check_fit_options(args, free, bounds, base=None) -> None:
    """--bound only on a free parameter; --thermal-below a finite temperature."""
    from ..guards import check_real
    from ..identify.pipeline import default_free
    from ..identify.stages import PAPER_FREE

    if free is None:
        chosen = default_free(base) if base is not None else list(PAPER_FREE)
    else:
        chosen = list(free)
    for key in bounds:
        if key not in chosen:
            raise InputError(
                f"--bound {key}: not a free parameter of this fit (see --free); add it to "
                "--free or drop the bound"
            )
    if args.thermal_below is not None:
        check_real("--thermal-below", args.thermal_below, -80.0, 150.0)


def _data_options(p) -> None:
    add_loader_options(p)
    p.add_argument(
        "--interpolate-gaps", type=float, metavar="S",
        help="fill runs of empty cells up to S seconds long by linear interpolation",
    )  # fmt: skip
    p.add_argument(
        "--no-aux", action="store_true",
        help="ignore a measured auxiliary (heater + A/C) power channel",
    )  # fmt: skip
    p.add_argument("--force", action="store_true", help="overwrite existing output files")
    p.add_argument("--no-figures", action="store_true", help="skip the PNG figures")
    add_report_option(p)


def register(subparsers) -> dict:
    """Add ``fit`` and ``validate`` to the CLI; return ``{command: function}``."""
    fit = subparsers.add_parser(
        "fit", help="identify parameters from measured data (staged least squares, Section 3)"
    )
    add_params_options(fit)
    _data_options(fit)
    fit.add_argument(
        "--free", metavar="KEY,...",
        help="parameters to identify (default: the paper's nine, rolling resistance, capacity "
        "and voltage; for a set with the loss polynomial the vehicle, c1, c2 and the accessory "
        "load instead of the efficiencies; as the data's channels allow and the "
        "identifiability analysis keeps)",
    )  # fmt: skip
    fit.add_argument(
        "--bound", action="append", default=[], metavar="KEY=LO:HI",
        help="bounds of a free parameter (repeatable), e.g. thermal.resistance_ohm=0:1",
    )  # fmt: skip
    fit.add_argument(
        "--thermal", choices=["output-error", "integral", "derivative"], default="output-error",
        help="thermal stage: output-error fit (default), integral or the paper's derivative form",
    )  # fmt: skip
    fit.add_argument(
        "--fixed-initial", action="store_true",
        help="start each drive at its first temperature reading instead of fitting it",
    )  # fmt: skip
    fit.add_argument(
        "--heating-input", action="store_true",
        help="fit the fraction of the heater power that heats the pack (heating_gain)",
    )  # fmt: skip
    fit.add_argument(
        "--robust", action="store_true",
        help="robust (soft-L1, 1 C scale) loss in the output-error thermal fit",
    )  # fmt: skip
    fit.add_argument(
        "--thermal-below", type=float, metavar="C",
        help="leave drives whose temperature reaches C out of the thermal stage (active cooling)",
    )  # fmt: skip
    fit.add_argument(
        "--cv", type=int, metavar="K",
        help="K-fold cross-validation by drive: held-out metrics in the report and metrics.json",
    )  # fmt: skip
    fit.add_argument(
        "--allow-unphysical", action="store_true",
        help="write the set even when the consistency check finds it not physical (warned)",
    )  # fmt: skip
    fit.add_argument(
        "--keep-free", action="store_true",
        help="keep every default free parameter free (no pruning by the identifiability analysis)",
    )  # fmt: skip
    fit.add_argument("--name", help="name of the parameter set written (default: file stem)")
    fit.add_argument("--description", help="description of the parameter set written")
    fit.add_argument("--out", required=True, metavar="PARAMS.toml", help="parameter file to write")

    val = subparsers.add_parser("validate", help="predict measured drives and report the errors")
    add_params_options(val)
    _data_options(val)
    val.add_argument(
        "--drive-from", choices=list(DRIVE_FROM), default="current",
        help="model from the measured current (default here; simulate defaults to speed) or "
        "from speed (full chain)",
    )  # fmt: skip
    val.add_argument(
        "--heating-gain", type=float, metavar="G",
        help="fraction of the heater power that heats the pack (sets "
        "hvac.heater_to_pack_fraction; from fit --heating-input)",
    )  # fmt: skip
    val.add_argument(
        "--hvac", choices=["logged", "model"], default="logged",
        help="climate control: the logged heater and A/C power as a load (default) or the "
        "modelled cabin of the hvac parameters (needs only speed, grade, ambient, set point)",
    )  # fmt: skip
    val.add_argument("--out", required=True, metavar="DIR", help="output folder")
    return {"fit": cmd_fit, "validate": cmd_validate}


def _say(args):
    if args.quiet:
        return lambda _text: None
    return lambda text: print(text, file=sys.stderr, flush=True)


def _load(args, say):
    """Load the drives; data warnings are printed (unless --quiet) and kept for the report."""
    import warnings

    from ..identify.data import load_measured

    if sys.stderr.isatty():  # progress on a terminal only: a failed load stays one line
        say(f"loading {len(args.data)} file(s)")
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        drives = load_measured(args.data, args.format, args.column_map, args.resample,
                               args.interpolate_gaps)  # fmt: skip
    messages = list(dict.fromkeys(str(w.message) for w in caught))
    for text in messages:
        say(f"warning: {text}")
    for d in drives:
        say(f"  {d.name}: {len(d.data)} samples, {d.format}, columns {', '.join(d.data.columns)}")
    args.data_warnings = messages
    return drives


def cmd_fit(args) -> int:
    """``evtherm fit``: identify and write the parameter file and its report."""
    from ..identify.pipeline import identify, parse_free
    from ..identify.report import report_writers
    from ..params import write_params

    say = _say(args)
    out_path = Path(args.out)
    if out_path.suffix != ".toml":
        raise InputError(f"--out {args.out}: expected a .toml file name")
    base = load_params_from_args(args)
    free = parse_free(args.free)
    bounds = dict(_bound(b) for b in args.bound)
    if args.cv is not None and args.cv < 2:
        raise InputError(f"--cv {args.cv}: expected a number of folds >= 2")
    _check_fit_options(args, free, bounds, base)
    drives = _load(args, say)
    if args.cv is not None:  # bad input before any fit runs
        from ..identify.crossval import folds_by_drive

        folds_by_drive(len(drives), args.cv)
    options = dict(
        free=free, bounds=bounds, thermal_method=args.thermal,
        fit_initial=not args.fixed_initial, use_aux=not args.no_aux,
        loss="soft_l1" if args.robust else "linear", heating_input=args.heating_input,
        thermal_below_C=args.thermal_below, prune=False if args.keep_free else None,
    )  # fmt: skip
    ident = identify(drives, base, progress=say, **options)
    if not ident.physical:
        problems = "; ".join(ident.check["problems"])
        if not args.allow_unphysical:
            print(
                f"evtherm: the identified set is not physical (evtherm check): {problems}; "
                "nothing written (--allow-unphysical writes it anyway, with this warning in "
                "the report)",
                file=sys.stderr,
            )
            return EXIT_CHECK_FAILED
        ident.notes.append(
            f"WARNING: written with --allow-unphysical although the consistency check finds "
            f"the set not physical: {problems}"
        )
    if args.cv is not None:
        from ..identify.crossval import cross_validate

        ident.cv = cross_validate(
            drives, base, args.cv, identify_options=options, use_aux=not args.no_aux,
            progress=say,
        )  # fmt: skip
    params = dataclasses.replace(
        ident.params,
        name=args.name or out_path.stem,
        description=args.description
        or f"identified by evtherm fit from {len(drives)} drive(s), base {base.name}",
    )
    ident.params = params
    ident.notes += [f"data: {w}" for w in args.data_warnings]
    writers = report_writers(ident, out_path)
    if ident.cv is not None:
        from ..identify.report import plain_python

        cv_doc = plain_python({"params": params.name, "files": list(args.data), **ident.cv})
        writers["metrics.json"] = lambda p: p.write_text(
            json.dumps(json_safe(cv_doc), indent=2) + "\n"
        )
    if args.no_figures:
        writers = {k: v for k, v in writers.items() if not k.endswith(".png")}
    if args.report:
        from ..html_report import fit_report

        page = fit_report(ident)
        writers[f"{out_path.stem}-report.html"] = lambda p: p.write_text(page, encoding="utf-8")
    header = (
        f"Identified by: evtherm fit {' '.join(Path(p).name for p in args.data)}\n"
        f"Base parameter set: {base.name}; free: {', '.join(free or ['default'])}\n"
        f"Report: {out_path.stem}-report.md"
    )
    writers = {out_path.name: lambda p: write_params(params, p, header=header), **writers}
    out_dir = prepare_out(str(out_path.parent), args.force, list(writers), lock_name=out_path.name)
    write_outputs(out_dir, writers)
    if not args.quiet:
        for stage in ident.stages:
            print(f"stage {stage.stage}:")
            for k in stage.names:
                lo, hi = stage.interval95[k]
                print(f"  {k:32} {stage.values[k]:12.6g}  +- {stage.stderr[k]:.3g}  "
                      f"(95 %: {lo:.4g} .. {hi:.4g})")  # fmt: skip
            m = stage.metrics
            if "rmse" in m:
                print(f"  fit of {m['channel']}: RMSE {m['rmse']:.4g} {m['unit']}, "
                      f"R^2 {m['r2']:.4f}")  # fmt: skip
            if "iterations" in stage.info:
                state = "converged" if stage.info["converged"] else "did NOT converge"
                print(f"  {state} after {stage.info['iterations']} iterations")
        for k, v in ident.skipped.items():
            print(f"skipped {k}: {v}")
        for n in ident.notes:
            print(f"note: {n}")
        for m in ident.masked:
            print(f"masked: {m}")
        for w in ident.warnings:
            print(f"warning: {w}")
        if ident.check is not None:
            verdict = "consistent" if ident.physical else "NOT PHYSICAL"
            print(f"consistency check: {verdict}")
        if ident.cv is not None:
            for mode in ("current", "speed"):
                summ = ident.cv["overall"][mode]["summary"]
                if "temperature_rmse_C" in summ:
                    print(f"cross-validation, from {mode}: held-out median T RMSE "
                          f"{summ['temperature_rmse_C']['median']:.3f} C, worst T max "
                          f"{abs(summ['temperature_max_abs_C']['worst_abs']):.3f} C")  # fmt: skip
                if "energy_error_pct" in summ and mode == "speed":
                    print(f"cross-validation, from speed: held-out worst |energy| "
                          f"{abs(summ['energy_error_pct']['worst_abs']):.2f} %")  # fmt: skip
        print(f"wrote {', '.join(writers)} to {out_dir}/")
    return EXIT_OK


def cmd_validate(args) -> int:
    """``evtherm validate``: predict each drive and write metrics.json and figures."""
    from ..identify.report import plain_python
    from ..validate import metrics_document, summary_figure, validate, validation_figure

    say = _say(args)
    params = load_params_from_args(args)
    drives = _load(args, say)
    say(f"predicting {len(drives)} drive(s) from the measured {args.drive_from}")
    results, summary = validate(
        drives, params, args.drive_from, use_aux=not args.no_aux, heating_gain=args.heating_gain,
        hvac=args.hvac,
    )  # fmt: skip
    doc = plain_python(metrics_document(results, summary, params, args.data))
    writers = {"metrics.json": lambda p: p.write_text(json.dumps(json_safe(doc), indent=2) + "\n")}
    if not args.no_figures:
        for r in results:
            writers[f"validate-{r.name}.png"] = lambda p, r=r: validation_figure(r, p)
        if any("temperature_C" in r.measured for r in results):
            writers["validate-summary.png"] = lambda p: summary_figure(
                results, p, f"{params.name}: temperature error, from {args.drive_from}"
            )
    if args.report:
        from ..html_report import REPORT_NAME, validation_report

        page = validation_report(results, summary, params, drive_from=args.drive_from)
        writers[REPORT_NAME] = lambda p: p.write_text(page, encoding="utf-8")
    out = prepare_out(args.out, args.force, list(writers))
    write_outputs(out, writers)
    if not args.quiet:
        print(format_metrics(results, summary))
        for r in results:
            for w in r.warnings:
                print(f"warning: {r.name}: {w}")
        print(f"wrote {len(writers)} file(s) to {out}/")
    return EXIT_OK


def format_metrics(results, summary) -> str:
    """A table of the contract's metrics per drive, and the medians and worst values."""

    def num(x, fmt):
        return "n/a" if x is None else format_number(x, fmt)

    lines = [f"{'drive':16} {'T rmse C':>9} {'T max C':>8} {'SOC end':>8} {'I rmse A':>9} "
             f"{'I %peak':>8} {'energy %':>9}"]  # fmt: skip
    for r in results:
        m = r.metrics
        lines.append(
            f"{r.name[:16]:16} {num(m['temperature_rmse_C'], '9.3f')} "
            f"{num(m['temperature_max_abs_C'], '8.3f')} {num(m['soc_final_error_pct'], '+8.2f')} "
            f"{num(m['current_rmse_A'], '9.2f')} {num(m.get('current_rmse_pct_of_peak'), '8.2f')} "
            f"{num(m['energy_error_pct'], '+9.2f')}"
        )
    for key, label in (("temperature_rmse_C", "median T rmse [C]"),
                       ("temperature_max_abs_C", "worst T max [C]"),
                       ("soc_final_error_pct", "worst |SOC end| [pts]"),
                       ("current_rmse_pct_of_peak", "worst I rmse [% of peak]"),
                       ("energy_error_pct", "worst |energy| [%]")):  # fmt: skip
        if key in summary:
            value = (
                summary[key]["median"]
                if key == "temperature_rmse_C"
                else abs(summary[key]["worst_abs"])
            )
            lines.append(f"{label:28} {value:.3f}")
    hvac_rows = [r for r in results if r.metrics.get("hvac") == "model"]
    if hvac_rows:
        lines.append(
            f"{'drive':16} {'cabin rmse C':>13} {'heater rmse %':>14} {'hvac energy %':>14}"
        )
        for r in hvac_rows:
            m = r.metrics
            lines.append(
                f"{r.name[:16]:16} {num(m.get('cabin_rmse_C'), '13.3f')} "
                f"{num(m.get('heater_rmse_pct_of_mean'), '14.1f')} "
                f"{num(m.get('hvac_energy_error_pct'), '+14.1f')}"
            )
    return "\n".join(lines)

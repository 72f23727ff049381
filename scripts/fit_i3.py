"""Identify the bmw-i3-60ah preset and validate it; fit and validate the dyno current model.

Run from the project root (needs ../shared/data):

    python3 scripts/fit_i3.py

Every number of docs/validation.md comes from this script, through the command line only
(``evtherm fit`` and ``evtherm validate``). The splits are by trip and fixed in advance:

* i3 summer trips: fit on TripA01, A03, ..., A23 (odd numbers), validate on A02, ..., A24;
* i3 winter trips (with battery heating): the heating gain is fitted on every other winter trip
  (B02, B05, B11, B16, B18, B20, B22, B24) and validated on the others (B03, B06, B13, B17,
  B19, B21, B23); without a heating input the summer preset is validated on the same seven;
* every fit is the plain ``evtherm fit`` (no ``--free``, no ``--thermal-below``): the free set
  follows from the identifiability analysis, TripA07's active-cooling spans are masked by the
  default rule, and the set passes the consistency check (docs/identification.md);
* dyno: the current model is fitted on UDDS x4 and HWY x2 and validated on US06 x2 and NYCC x2.

Fit reports, metrics.json files and all figures go to $EVTHERM_IDENTIFY_DIR (default: the
system temporary folder, ``evtherm-identify``), outside the project; the preset is copied to
src/evtherm/presets/bmw-i3-60ah.toml and the figures docs/ shows to docs/figures/.

Since issue 11 this script gives the preset its thermal row only: run
``scripts/fit_i3_terms.py --write-preset`` after it, which re-identifies the vehicle, losses,
R(T) and voltage curve and keeps this thermal row.
"""

from __future__ import annotations

import argparse
import json
import os
import shlex
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
DATA = ROOT.parent / "shared" / "data"
I3 = DATA / "bmw-i3-tum"
DYNO = DATA / "bev-dyno" / "UDDS_HWY_US06_NYCC_CSS"
BUILD = Path(
    os.environ.get("EVTHERM_IDENTIFY_DIR", Path(tempfile.gettempdir()) / "evtherm-identify")
)
FIGURES = ROOT / "docs" / "figures"
EVTHERM = [sys.executable, "-m", "evtherm"]

#: The dyno current fit of this script keeps the paper's vehicle form and current model of the
#: Leaf preset before issue 11 (physical drag and rolling terms, constant efficiencies, terms of
#: issue 11 off); scripts/fit_dyno_losses.py fits the issue 11 loss polynomial instead.
DYNO_BASE = {
    "vehicle.road_load_A_N": "none", "vehicle.road_load_B_N_per_mps": "none",
    "vehicle.road_load_C_N_per_mps2": "none", "vehicle.mass_kg": 1285.0,
    "vehicle.rotating_mass_factor": 1.15, "vehicle.air_density_kg_m3": 1.2,
    "vehicle.air_density_from_ambient": 0.0, "vehicle.gravity_m_s2": 10.0,
    "powertrain.aux_current_A": 8.685, "powertrain.efficiency_drive": 0.8314,
    "powertrain.efficiency_regen": 1.048, "powertrain.loss_noload_W": 0.0,
    "powertrain.loss_linear": 0.0, "powertrain.accessory_power_W": 0.0,
    "battery.activation_energy_J_mol": 0.0, "battery.ocv_temperature_shift": 0.0,
    "battery.cutoff_voltage_V": 0.0, "battery.charge_power_limit_W": 0.0,
    "battery.discharge_power_limit_W": 0.0, "battery.resistance_soc_factor": "none",
}  # fmt: skip
DYNO_BASE_SETS = [a for k, v in DYNO_BASE.items() for a in ("--set", f"{k}={v}")]
DESCRIPTION = (
    "BMW i3 (60 Ah): vehicle, current and thermal model identified by evtherm fit on the TU "
    "Munich summer trips TripA01, A03, ..., A23"
)


def run(*args: str) -> None:
    cmd = [*EVTHERM, *args]
    shown = " ".join(shlex.quote(str(a).replace(str(ROOT.parent) + "/", "../")) for a in args)
    print(f"$ evtherm {shown}", flush=True)
    subprocess.run(cmd, check=True, cwd=ROOT)


def trips(prefix: str, numbers) -> list[str]:
    return [str(I3 / f"{prefix}{n:02d}.csv.gz") for n in numbers]


def parse_args(argv: list[str] | None = None) -> argparse.Namespace:
    """``--help`` describes the script and exits before any fit runs or any file is written."""
    parser = argparse.ArgumentParser(
        prog="scripts/fit_i3.py",
        description=__doc__.split("\n\n", 1)[0],
        epilog="Writes: the fit reports and metrics.json files to $EVTHERM_IDENTIFY_DIR "
        f"(now {BUILD}), src/evtherm/presets/bmw-i3-60ah.toml and docs/figures/*.png. "
        "Takes about a minute.",
    )
    return parser.parse_args(argv)


def main(argv: list[str] | None = None) -> int:
    parse_args(argv)
    if not I3.exists() or not DYNO.exists():
        print(f"needs the shared data in {DATA}", file=sys.stderr)
        return 2
    BUILD.mkdir(parents=True, exist_ok=True)
    fit_trips = trips("TripA", range(1, 25, 2))
    val_trips = trips("TripA", range(2, 25, 2))
    winter = ["02", "03", "05", "06", "11", "13", "16", "17", "18", "19", "20", "21", "22",
              "23", "24"]  # fmt: skip
    winter_fit = [str(I3 / f"TripB{n}.csv.gz") for n in winter[0::2]]
    winter_val = [str(I3 / f"TripB{n}.csv.gz") for n in winter[1::2]]
    preset = BUILD / "i3" / "bmw-i3-60ah.toml"

    # the plain command: defaults decide the free set, the masks and the check
    run("fit", "--params", "scripts/identify_i3_base.toml", *fit_trips, "--resample", "1",
        "--name", "bmw-i3-60ah", "--description", DESCRIPTION,
        "--out", str(preset), "--force")  # fmt: skip
    for mode in ("current", "speed"):
        run("validate", "--params", str(preset), *val_trips, "--resample", "1",
            "--drive-from", mode, "--out", str(BUILD / f"i3-summer-{mode}"), "--force",
            "--quiet")  # fmt: skip
        run("validate", "--params", str(preset), *winter_val, "--resample", "1",
            "--drive-from", mode, "--out", str(BUILD / f"i3-winter-{mode}"), "--force",
            "--quiet")  # fmt: skip
    # winter with a heating input: only the heating gain is fitted (on the winter fit trips)
    heated = BUILD / "i3-winter-fit" / "bmw-i3-60ah-winter.toml"
    run("fit", "--params", str(preset), *winter_fit, "--resample", "1", "--heating-input",
        "--free", "battery.voltage_V", "--out", str(heated), "--force", "--quiet")  # fmt: skip
    report = json.loads((heated.parent / "bmw-i3-60ah-winter-report.json").read_text())
    thermal = next(s for s in report["stages"] if s["stage"] == "thermal")
    gain = thermal["parameters"]["heating_gain"]["value"]
    for mode in ("current", "speed"):
        run("validate", "--params", str(preset), *winter_val, "--resample", "1",
            "--drive-from", mode, "--heating-gain", f"{gain:.6g}",
            "--out", str(BUILD / f"i3-winter-heated-{mode}"), "--force", "--quiet")  # fmt: skip

    dyno_fit = [str(p) for p in sorted(DYNO.glob("*.xlsx")) if "UDDS" in p.name or "HWY" in p.name]
    dyno_val = [str(p) for p in sorted(DYNO.glob("*.xlsx")) if "US06" in p.name or "NYCC" in p.name]
    dyno = BUILD / "dyno" / "dyno-current.toml"
    run("fit", "--preset", "nissan-leaf-2013", *DYNO_BASE_SETS, *dyno_fit, "--resample", "1",
        "--out", str(dyno), "--force")  # fmt: skip
    run("validate", "--params", str(dyno), *dyno_val, "--resample", "1", "--drive-from",
        "speed", "--out", str(BUILD / "dyno-validate"), "--force")  # fmt: skip

    # the preset, with a header saying where it comes from
    text = preset.read_text(encoding="utf-8")
    header = (
        "# BMW i3 (60 Ah cells, 96s1p, about 22 kWh gross), identified by `evtherm fit` from the\n"
        '# TU Munich real-driving data: Steinstraeter, Buberger, Trifonov, "Battery and Heating\n'
        '# Data in Real Driving Cycles", IEEE DataPort, doi 10.21227/6jr9-5235 (summer trips\n'
        "# TripA01, A03, ..., A23; validated on A02, ..., A24: docs/validation.md).\n"
        "# Produced by scripts/fit_i3.py; fit report and figures: docs/identification.md.\n"
    )
    target = ROOT / "src" / "evtherm" / "presets" / "bmw-i3-60ah.toml"
    target.write_text(header + text, encoding="utf-8")
    FIGURES.mkdir(parents=True, exist_ok=True)
    copies = {
        preset.parent / "bmw-i3-60ah-fit-vehicle+current.png": "fit-i3-current.png",
        preset.parent / "bmw-i3-60ah-fit-thermal.png": "fit-i3-thermal.png",
        preset.parent / "bmw-i3-60ah-fit-battery.png": "fit-i3-soc.png",
        dyno.parent / "dyno-current-fit-vehicle+current.png": "fit-dyno-current.png",
        BUILD / "i3-summer-current" / "validate-summary.png": "validate-i3-summer-current.png",
        BUILD / "i3-summer-speed" / "validate-summary.png": "validate-i3-summer-speed.png",
        BUILD / "i3-winter-current" / "validate-summary.png": "validate-i3-winter-current.png",
        BUILD / "i3-winter-heated-current" / "validate-summary.png":
            "validate-i3-winter-heated-current.png",
        BUILD / "i3-summer-speed" / "validate-TripA06.png": "validate-i3-TripA06-speed.png",
        BUILD / "i3-summer-current" / "validate-TripA12.png": "validate-i3-TripA12-current.png",
        BUILD / "dyno-validate" / "validate-06_US06 1.png": "validate-dyno-us06.png",
        BUILD / "dyno-validate" / "validate-10_NYCC 1.png": "validate-dyno-nycc.png",
    }  # fmt: skip
    for src, name in copies.items():
        if src.exists():
            shutil.copyfile(src, FIGURES / name)
    print(f"heating gain (winter fit trips): {gain:.4g}")
    print(f"preset written to {target.relative_to(ROOT)}")
    print(table())
    for name in ("i3-summer-current", "i3-summer-speed", "i3-winter-current",
                 "i3-winter-heated-current", "dyno-validate"):  # fmt: skip
        print(f"\n{name}\n{per_drive(name)}")
    return 0


def table() -> str:
    """The accuracy table of docs/validation.md from the metrics.json files."""
    import numpy as np

    rows = []

    def load(name):
        return json.loads((BUILD / name / "metrics.json").read_text())

    def stats(doc, key):
        vals = [m[key] for m in doc["drives"].values() if m.get(key) is not None]
        return np.array(vals, dtype=float)

    for label, name in [
        ("summer, from current", "i3-summer-current"),
        ("summer, from speed", "i3-summer-speed"),
        ("winter, from current, no heating input", "i3-winter-current"),
        ("winter, from current, heating input", "i3-winter-heated-current"),
        ("winter, from speed, no heating input", "i3-winter-speed"),
        ("winter, from speed, heating input", "i3-winter-heated-speed"),
    ]:
        doc = load(name)
        rmse = stats(doc, "temperature_rmse_C")
        mx = stats(doc, "temperature_max_abs_C")
        soc = stats(doc, "soc_final_error_pct")
        en = stats(doc, "energy_error_pct")
        rows.append(
            f"| i3 {label} ({len(rmse)} trips) | {np.median(rmse):.3f} | {rmse.max():.3f} | "
            f"{mx.max():.3f} | {np.median(np.abs(soc)):.2f} / {np.abs(soc).max():.2f} | "
            f"{np.median(np.abs(en)):.2f} / {np.abs(en).max():.2f} |"
        )
    doc = load("dyno-validate")
    pct = stats(doc, "current_rmse_pct_of_peak")
    en = stats(doc, "energy_error_pct")
    rows.append(
        f"| dyno US06+NYCC from speed ({len(pct)} tests) | current RMSE {np.median(pct):.2f} % "
        f"of peak (median), {pct.max():.2f} % (worst) | | | | {np.median(np.abs(en)):.2f} / "
        f"{np.abs(en).max():.2f} |"
    )
    head = (
        "| case | median T RMSE [C] | worst T RMSE [C] | worst max abs T error [C] | "
        "abs final SOC error, median / worst [pts] | abs energy error, median / worst [%] |\n"
        "|---|---|---|---|---|---|\n"
    )
    return head + "\n".join(rows)


def per_drive(name: str) -> str:
    from evtherm.fileio import format_number  # no "-0.00" in the tables

    doc = json.loads((BUILD / name / "metrics.json").read_text())
    lines = ["| trip | T RMSE [C] | max abs T [C] | final SOC error [pts] | current RMSE [A] | "
             "energy error [%] |", "|---|---|---|---|---|---|"]  # fmt: skip
    for trip, m in doc["drives"].items():

        def f(k, fmt, m=m):
            return "n/a" if m.get(k) is None else format_number(m[k], fmt)

        lines.append(
            f"| {trip} | {f('temperature_rmse_C', '.3f')} | {f('temperature_max_abs_C', '.3f')} "
            f"| {f('soc_final_error_pct', '+.2f')} | {f('current_rmse_A', '.2f')} | "
            f"{f('energy_error_pct', '+.2f')} |"
        )
    return "\n".join(lines)


if __name__ == "__main__":
    sys.exit(main())

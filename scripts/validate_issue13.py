"""Issue 13's targets, measured with the plain commands a user runs (defaults, no curation).

Run from the project root (needs ../shared/data):

    python3 scripts/validate_issue13.py

Runs, through the command line only, and prints the tables of docs/validation.md
("Leave-one-out with the plain command"):

1. ``evtherm fit ../shared/data/bmw-i3-tum/TripA*.csv.gz --preset bmw-i3-60ah --cv 24``:
   leave-one-trip-out over the 24 summer trips (each trip predicted, from its measured current
   and from speed, by a set fitted on the other 23 with the defaults);
2. ``evtherm validate`` of the set fitted on all 24 on the winter trips ``TripB*`` (no heating
   input; they have battery heating the passive model lacks);
3. ``evtherm fit ../shared/data/bev-dyno/UDDS_HWY_US06_NYCC_CSS/*.xlsx --cv 17``: leave one
   dyno test out (energy of the held-out test from speed);
4. the README's fit example, then ``evtherm check`` on the set it writes;
5. for comparison, the curated free set of ``scripts/fit_dyno_losses.py`` left one dyno test
   out in turn (its own NumPy model, not the package);
6. a diagnostic, not a prediction: the set fitted on all 24 summer trips simulated over each
   trip from its first reading and from the initial temperature its own fit estimated (which
   uses the whole trip), to show how much of the error is the 1 C initial reading.

Outputs go to $EVTHERM_IDENTIFY_DIR (default: the system temporary folder,
``evtherm-identify``), outside the project. Takes about 5 minutes.
"""

from __future__ import annotations

import argparse
import json
import os
import shlex
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
DATA = ROOT.parent / "shared" / "data"
I3 = DATA / "bmw-i3-tum"
DYNO = DATA / "bev-dyno" / "UDDS_HWY_US06_NYCC_CSS"
BUILD = Path(
    os.environ.get("EVTHERM_IDENTIFY_DIR", Path(tempfile.gettempdir()) / "evtherm-identify")
)
EVTHERM = [sys.executable, "-m", "evtherm"]
#: Targets of issue 13 ("Done when").
SUMMER_MEDIAN_C, SUMMER_MAX_C, SPEED_MEDIAN_C, DYNO_ENERGY_PCT = 0.35, 1.5, 0.5, 5.0


def run(*args: str, check: bool = True) -> tuple[int, float]:
    shown = " ".join(shlex.quote(str(a).replace(str(ROOT.parent) + "/", "../")) for a in args)
    print(f"$ evtherm {shown}", flush=True)
    env = dict(os.environ, PYTHONPATH=str(ROOT / "src"))
    start = time.perf_counter()
    rc = subprocess.run([*EVTHERM, *args], cwd=ROOT, env=env).returncode
    wall = time.perf_counter() - start
    print(f"  (exit {rc}, {wall:.1f} s wall)", flush=True)
    if check and rc != 0:
        raise SystemExit(f"command failed with exit {rc}")
    return rc, wall


def met(ok: bool) -> str:
    return "yes" if ok else "no"


def report_lines(report: Path) -> list[str]:
    doc = json.loads(report.read_text())
    lines = [f"- masked: {m}" for m in doc.get("masked", [])]
    lines += [f"- fixed by the data: `{k}`: {v}" for k, v in doc.get("fixed_by_data", {}).items()]
    lines += [f"- left out of {s}: {d}" for s, d in doc.get("left_out", {}).items()]
    return lines


def i3_tables(metrics: Path) -> str:
    doc = json.loads(metrics.read_text())
    cur = doc["overall"]["current"]["drives"]
    spd = doc["overall"]["speed"]["drives"]
    rows = [
        "| trip | from current: T RMSE / max [C] | from speed: T RMSE / max [C] | "
        "from speed: energy error [%] | final SOC error [pts] |",
        "|---|---|---|---|---|",
    ]
    for name, m in cur.items():
        s = spd[name]
        rows.append(
            f"| {name} | {m['temperature_rmse_C']:.3f} / {m['temperature_max_abs_C']:.2f} | "
            f"{s['temperature_rmse_C']:.3f} / {s['temperature_max_abs_C']:.2f} | "
            f"{s['energy_error_pct']:+.2f} | {s['soc_final_error_pct']:+.2f} |"
        )
    rmse = np.array([m["temperature_rmse_C"] for m in cur.values()])
    mx = np.array([m["temperature_max_abs_C"] for m in cur.values()])
    srmse = np.array([m["temperature_rmse_C"] for m in spd.values()])
    energy = np.abs([m["energy_error_pct"] for m in spd.values()])
    names = list(cur)
    worst = names[int(np.argmax(mx))]
    keep = [j for j, n in enumerate(names) if n != "TripA07"]
    summary = [
        "| target (issue 13) | result | met |", "|---|---|---|",
        f"| from current: median trip T RMSE <= {SUMMER_MEDIAN_C} C | **{np.median(rmse):.3f} C**"
        f" ({np.median(rmse[keep]):.3f} C without TripA07) | "
        f"{met(np.median(rmse) <= SUMMER_MEDIAN_C)} |",
        f"| from current: worst max abs error <= {SUMMER_MAX_C} C | **{mx.max():.2f} C** ({worst});"
        f" {mx[keep].max():.2f} C without TripA07 | {met(mx.max() <= SUMMER_MAX_C)} |",
        f"| from speed: median trip T RMSE <= {SPEED_MEDIAN_C} C | **{np.median(srmse):.3f} C** |"
        f" {met(np.median(srmse) <= SPEED_MEDIAN_C)} |",
        f"| (no target) from speed: energy error, median / worst abs | {np.median(energy):.2f} / "
        f"{energy.max():.2f} % | |",
    ]  # fmt: skip
    return "\n".join(summary) + "\n\n" + "\n".join(rows)


def winter_table(metrics: Path, label: str) -> str:
    doc = json.loads(metrics.read_text())
    d = doc["drives"]
    rmse = np.array([m["temperature_rmse_C"] for m in d.values()])
    mx = np.array([m["temperature_max_abs_C"] for m in d.values()])
    return (f"winter ({label}, {len(d)} trips): median T RMSE {np.median(rmse):.3f} C, worst "
            f"max {mx.max():.2f} C")  # fmt: skip


def dyno_table(metrics: Path) -> str:
    doc = json.loads(metrics.read_text())
    d = doc["overall"]["speed"]["drives"]
    energy = {n: m["energy_error_pct"] for n, m in d.items()}
    within = sum(abs(e) <= DYNO_ENERGY_PCT for e in energy.values())
    worst = max(energy, key=lambda n: abs(energy[n]))
    rows = ["| test | held-out energy error from speed [%] | current RMSE [% of peak] |",
            "|---|---|---|"]  # fmt: skip
    for n, m in d.items():
        rows.append(f"| {n} | {m['energy_error_pct']:+.2f} | {m['current_rmse_pct_of_peak']:.2f} |")
    head = (
        f"| target | result | met |\n|---|---|---|\n| every held-out test within "
        f"{DYNO_ENERGY_PCT:g} % energy | **{within} of {len(energy)}**, worst "
        f"{energy[worst]:+.2f} % ({worst}) | {met(within == len(energy))} |"
    )
    return head + "\n\n" + "\n".join(rows)


def initial_state_diagnostic(params_path: Path, report: Path, trips: list[str]) -> str:
    """Median RMSE over the trips from the first reading and from the fitted T_0 (in-sample)."""
    sys.path.insert(0, str(ROOT / "src"))
    from evtherm.identify import load_measured
    from evtherm.identify.data import drive_arrays
    from evtherm.identify.thermal import simulate_temperature
    from evtherm.params import read_params

    params = read_params(params_path)
    doc = json.loads(report.read_text())
    fitted = next(s for s in doc["stages"] if s["stage"] == "thermal")["info"]["initial_C"]
    first, own, worst = [], [], []
    for d in (drive_arrays(m) for m in load_measured(trips)):
        t0 = fitted.get(d.name, fitted.get(f"{d.name}#1"))
        a = simulate_temperature([d], params)[0] - d.temperature_C
        b = simulate_temperature([d], params, initial_C=[t0])[0] - d.temperature_C
        first.append(float(np.sqrt(np.mean(a * a))))
        own.append(float(np.sqrt(np.mean(b * b))))
        worst.append((float(np.max(np.abs(b))), d.name))
    return (
        f"initial-state diagnostic (set fitted on all {len(trips)}, in-sample): median T RMSE "
        f"{np.median(first):.3f} C from the first reading, {np.median(own):.3f} C from the "
        f"fitted initial temperature (worst max {max(worst)[0]:.2f} C, {max(worst)[1]})"
    )


def first_minutes_check(params_path: Path, trip: str = "TripA04", seconds: float = 92.6) -> str:
    """How far the pack can warm at the start of ``trip`` by its own ohmic heat (the measured
    current, the fitted heat resistance at its reference 25 C, here the first reading, the
    heat capacity, no loss to ambient: an upper bound) against how far its reading moves."""
    sys.path.insert(0, str(ROOT / "src"))
    from evtherm.identify import load_measured
    from evtherm.identify.data import drive_arrays
    from evtherm.params import read_params

    params = read_params(params_path)
    d = drive_arrays(load_measured([str(I3 / f"{trip}.csv.gz")])[0])
    window = d.time_s - d.time_s[0] <= seconds
    t, i = d.time_s[window], d.current_A[window]
    heat_J = float(np.sum((params.thermal.resistance_ohm * i * i)[:-1] * np.diff(t)))
    bound = heat_J / params.thermal.heat_capacity_J_K
    reading = d.temperature_C[window]
    return (
        f"{trip}, first {seconds:.0f} s: the reading rises {reading.max() - reading[0]:.1f} C "
        f"({reading[0]:.0f} -> {reading.max():.0f} C); the pack's own ohmic heat "
        f"({heat_J / 1e3:.0f} kJ at R = {params.thermal.resistance_ohm:.3f} ohm, "
        f"C = {params.thermal.heat_capacity_J_K / 1e3:.0f} kJ/K, no loss) can raise it "
        f"{bound:.2f} C at most"
    )


def curated_dyno_loo() -> str:
    """For comparison, not a package result: leave one dyno test out with the curated free
    set of ``scripts/fit_dyno_losses.py`` (its own NumPy model of the loss polynomial and road
    load, fitted on the other 16 tests, energy of the held-out one)."""
    sys.path.insert(0, str(ROOT / "scripts"))
    import fit_dyno_losses as curated

    tests = curated.load_tests(DYNO)
    lines = ["| test | held-out energy error, curated free set [%] |", "|---|---|"]
    errors = []
    for name in tests:
        p, _ = curated.fit(tests, [m for m in tests if m != name])
        err = curated.metrics(p, {name: tests[name]})[0]["energy_error_pct"]
        errors.append(err)
        lines.append(f"| {name} | {err:+.2f} |")
    within = sum(abs(e) <= DYNO_ENERGY_PCT for e in errors)
    worst = max(errors, key=abs)
    lines.append(f"\ncurated free set, leave one out: {within} of {len(errors)} within "
                 f"{DYNO_ENERGY_PCT:g} %, worst {worst:+.2f} %")  # fmt: skip
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    argparse.ArgumentParser(
        prog="scripts/validate_issue13.py", description=__doc__.split("\n\n", 1)[0]
    ).parse_args(argv)
    if not I3.exists() or not DYNO.exists():
        print(f"needs the shared data in {DATA}", file=sys.stderr)
        return 2
    BUILD.mkdir(parents=True, exist_ok=True)
    summer = sorted(str(p) for p in I3.glob("TripA*.csv.gz"))
    winter = sorted(str(p) for p in I3.glob("TripB*.csv.gz"))
    dyno = sorted(str(p) for p in DYNO.glob("*.xlsx"))
    i3 = BUILD / "issue13-i3" / "i3.toml"
    _, i3_wall = run("fit", *summer, "--preset", "bmw-i3-60ah", "--cv", "24", "--out", str(i3),
                     "--force", "--no-figures")  # fmt: skip
    for mode in ("current", "speed"):
        run("validate", "--params", str(i3), *winter, "--drive-from", mode,
            "--out", str(BUILD / f"issue13-winter-{mode}"), "--force", "--no-figures",
            "--quiet")  # fmt: skip
    dyno_set = BUILD / "issue13-dyno" / "dyno.toml"
    _, dyno_wall = run("fit", *dyno, "--cv", "17", "--out", str(dyno_set), "--force",
                       "--no-figures")  # fmt: skip
    readme = BUILD / "issue13-readme" / "i3.toml"
    run("fit", str(I3 / "TripA01.csv.gz"), str(I3 / "TripA03.csv.gz"), "--params",
        "scripts/identify_i3_base.toml", "--resample", "1", "--out", str(readme), "--force",
        "--no-figures", "--quiet")  # fmt: skip
    rc_check, _ = run("check", "--params", str(readme), check=False)

    print("\n## i3 summer, leave one trip out (24 folds)\n")
    print(i3_tables(i3.parent / "metrics.json"))
    print("\nWhat the defaults decided on the fit of all 24:")
    print("\n".join(report_lines(i3.parent / "i3-report.json")))
    print()
    print(initial_state_diagnostic(i3, i3.parent / "i3-report.json", summer))
    print(first_minutes_check(i3))
    for mode in ("current", "speed"):
        print(winter_table(BUILD / f"issue13-winter-{mode}" / "metrics.json", f"from {mode}"))
    print("\n## dyno, leave one test out (17 folds)\n")
    print(dyno_table(dyno_set.parent / "metrics.json"))
    print("\nWhat the defaults decided on the fit of all 17:")
    print("\n".join(report_lines(dyno_set.parent / "dyno-report.json")))
    print("\n## dyno, the curated free set left one out (for comparison)\n")
    print(curated_dyno_loo())
    print(f"\nREADME fit example: evtherm check exit {rc_check} "
          f"({'passes' if rc_check == 0 else 'FAILS'})")  # fmt: skip
    print(f"wall times (with --cv, one run each): i3 {i3_wall:.0f} s, dyno {dyno_wall:.0f} s")
    return 0


if __name__ == "__main__":
    sys.exit(main())

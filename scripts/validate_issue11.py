"""The targets of issue 11 through the package itself (``evtherm validate`` and ``simulate``).

Usage (from the project root, with ``../shared/data``)::

    python3 scripts/validate_issue11.py [--out DIR]

Runs, through the command line only:

- the dyno: ``evtherm validate --params scripts/dyno-losses.toml`` on all 17 tests from speed
  (``scripts/fit_dyno_losses.py`` identified the file);
- the BMW i3: ``evtherm validate --preset bmw-i3-60ah`` from speed on the summer and winter
  validation trips (``scripts/fit_i3_terms.py`` identified the preset on the other trips), with
  the logged heater and A/C power;

and the default Leaf on UDDS and HWFET through ``evtherm.simulate``
(``scripts/leaf_epa.py``), and prints the tables of docs/validation.md with met or missed.
Outputs (metrics.json per case) go to ``--out`` (default ``$TMPDIR/evtherm-issue11``).
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
DATA = ROOT.parent / "shared" / "data"
DYNO = DATA / "bev-dyno" / "UDDS_HWY_US06_NYCC_CSS"
I3 = DATA / "bmw-i3-tum"
SUMMER_VAL = [f"TripA{n:02d}" for n in range(2, 25, 2)]
WINTER_VAL = [f"TripB{n}" for n in ("03", "06", "13", "17", "19", "21", "23")]


def evtherm(*args: str) -> None:
    env = dict(os.environ)
    env["PYTHONPATH"] = str(ROOT / "src") + os.pathsep + env.get("PYTHONPATH", "")
    cmd = [sys.executable, "-m", "evtherm", *args]
    print("$ evtherm " + " ".join(a.replace(str(ROOT.parent) + "/", "../") for a in args))
    subprocess.run(cmd, check=True, cwd=ROOT, env=env)


def metrics(folder: Path) -> dict[str, dict]:
    return json.loads((folder / "metrics.json").read_text())["drives"]


def dyno(out: Path) -> None:
    files = [str(p) for p in sorted(DYNO.glob("*.xlsx"))]
    folder = out / "dyno"
    evtherm("validate", "--params", "scripts/dyno-losses.toml", *files, "--drive-from",
            "speed", "--quiet", "--no-figures", "--force", "--out",
            str(folder))  # fmt: skip
    m = metrics(folder)
    print("| test | energy error [%] | current RMSE [% of peak] |")
    print("|---|---|---|")
    for name, d in m.items():
        print(f"| {name} | {d['energy_error_pct']:+.2f} | {d['current_rmse_pct_of_peak']:.2f} |")
    e = np.abs([d["energy_error_pct"] for d in m.values()])
    i = np.array([d["current_rmse_pct_of_peak"] for d in m.values()])
    print(
        f"energy within 5 %: {int(np.sum(e <= 5))} of {e.size} (worst {e.max():.2f} %); current "
        f"RMSE <= 6 % of peak: {int(np.sum(i <= 6))} of {i.size} (worst {i.max():.2f} %)"
    )


def i3(out: Path) -> None:
    for label, names, limit in (("summer", SUMMER_VAL, 3.0), ("winter", WINTER_VAL, 5.0)):
        folder = out / f"i3-{label}"
        files = [str(I3 / f"{n}.csv.gz") for n in names]
        evtherm("validate", "--preset", "bmw-i3-60ah", *files, "--drive-from", "speed",
                "--quiet", "--no-figures", "--force", "--out",
                str(folder))  # fmt: skip
        m = metrics(folder)
        print(f"| {label} trip | energy error [%] | final SOC error [pts] | T RMSE [C] |")
        print("|---|---|---|---|")
        for name, d in m.items():
            print(
                f"| {name} | {d['energy_error_pct']:+.2f} | {d['soc_final_error_pct']:+.2f} | "
                f"{d['temperature_rmse_C']:.3f} |"
            )
        e = np.abs([d["energy_error_pct"] for d in m.values()])
        s = np.abs([d["soc_final_error_pct"] for d in m.values()])
        print(
            f"{label}: abs energy error median {np.median(e):.2f} % (target <= {limit:g}), worst "
            f"{e.max():.2f} %; abs final SOC error worst {s.max():.2f} pts"
        )


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=Path(tempfile.gettempdir()) / "evtherm-issue11")
    args = parser.parse_args(argv)
    if not DYNO.is_dir() or not I3.is_dir():
        print(f"error: needs the shared data in {DATA}", file=sys.stderr)
        return 2
    args.out.mkdir(parents=True, exist_ok=True)
    print("== default Leaf against the EPA tests (scripts/leaf_epa.py)")
    subprocess.run([sys.executable, str(ROOT / "scripts" / "leaf_epa.py"), "--data", str(DATA)],
                   check=True, cwd=ROOT)  # fmt: skip
    print("== dyno, all 17 tests from speed")
    dyno(args.out)
    print("== BMW i3 validation trips from speed")
    i3(args.out)
    return 0


if __name__ == "__main__":
    sys.exit(main())

"""Batch throughput with the cabin and the pack's heat paths on (issue 12), against off.

N parameter sets of the Leaf preset on UDDS, summaries only, 2 threads: the climate control off
(the lock-step lanes) and on (``hvac.enabled = 1``, the i3's chiller thermostat and the heater's
pack share; each run then goes through ``engine.loop.run``, the lanes' fallback). Prints
medians, vehicle-steps per second and the ratio on/off measured in the same run. The issue's
target is >= 80 M vehicle-steps/s with the cabin on.

Run: ``PYTHONPATH=src python benchmarks/bench_cabin.py [--smoke] [--runs N]``.
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _common import CYCLES_DIR, fmt_time, machine_line, median_time, smoke_flag  # noqa: E402


def main() -> int:
    from evtherm import load_params
    from evtherm.batch import _run, pack_drives, pack_params
    from evtherm.cycles import read_cycle_file
    from evtherm.engine import layout as core

    smoke = smoke_flag()
    runs = 20 if smoke else 4000
    if "--runs" in sys.argv:
        runs = int(sys.argv[sys.argv.index("--runs") + 1])
    repeats = 1 if smoke else 7
    print(machine_line())
    udds = read_cycle_file(CYCLES_DIR / "udds.csv")
    base = load_params("nissan-leaf-2013")
    variants = {
        "climate control off": base,
        "climate control on": base.with_values(
            {
                "hvac.enabled": 1.0,
                "hvac.heater_to_pack_fraction": 0.1,
                "btms.cooling_setpoint_C": 29.0,
                "btms.cooling_power_W": 450.0,
            }
        ),
    }
    drives = pack_drives([udds])
    n_steps = runs * len(udds)
    print(f"{runs} runs x UDDS ({len(udds)} steps) = {n_steps:,} vehicle-steps, 2 threads")
    rng = np.random.default_rng(1)
    rates = {}
    for label, params in variants.items():
        packed = pack_params([params]).take(np.zeros(runs, dtype=np.int64))
        packed.vehicle[:, core.V_MASS_KG] = rng.normal(1644.0, 40.0, runs)

        def run(pk=packed):
            return _run(pk, drives, outputs="summary", threads=2, ambient_C=-5.0)

        run()  # compile outside the timer
        seconds = median_time(run, repeats)
        rates[label] = n_steps / seconds
        print(f"  {label:20s}: {fmt_time(seconds)}, {rates[label] / 1e6:.1f} M vehicle-steps/s")
    ratio = rates["climate control on"] / rates["climate control off"]
    print(f"  on/off = {ratio:.2f}; target >= 80 M/s with it on: "
          f"{'met' if rates['climate control on'] >= 80e6 else 'missed'}")  # fmt: skip
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

"""Batch throughput with the cabin and the pack's heat paths on (issue 12), against off.

N parameter sets of the Leaf preset (every issue-11 term on) on UDDS at -5 C, summaries only, 2
threads: the climate control off and on (``hvac.enabled = 1``, a chiller thermostat and the
heater's pack share), both in the lock-step lanes (``layout="lanes"``, the cabin version of the
step), and, as the baseline of the same run, the cabin on through the per-run kernel
(``layout="runs"``: one ``engine.loop.run`` per run, the path cabin runs took before they ran in
lanes); the same with the heater's coolant loop (``hvac.heater_loop = 1``) in the lanes and the
per-run kernel, and with the cabin's interior mass too (``hvac.interior_*``, the three
nodes). Prints medians, vehicle-steps per second, the ratios, and the first call's CPU
time of each (the lock-step versions compile on first use). The issue's target is >= 80 M
vehicle-steps/s with the cabin on.

``--cpu`` also prints the lock-step kernel's CPU time per lane-step on one thread (minimum of
9 calls of 2048 runs, ``time.thread_time`` of the calling thread, which runs a one-thread
kernel; the process time would count the other idle workers spinning), which a loaded machine
disturbs less than the
two-thread wall time.

Run: ``PYTHONPATH=src python benchmarks/bench_cabin.py [--smoke] [--cpu] [--runs N]``.
"""

from __future__ import annotations

import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _common import CABIN_ON, CYCLES_DIR, fmt_time, machine_line, median_time, smoke_flag  # noqa: E402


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
        "climate control on": base.with_values(CABIN_ON),
    }
    # the heater's coolant loop between the heater and the cabin (hvac.heater_loop)
    variants["climate control and loop on"] = variants["climate control on"].with_values(
        {"hvac.heater_loop": 1.0}
    )
    # ... and the cabin's interior mass (hvac.interior_*: the three nodes, CABIN_NODES)
    variants["loop and interior on"] = variants["climate control and loop on"].with_values(
        {"hvac.interior_heat_capacity_J_K": 150000.0, "hvac.interior_conductance_W_K": 150.0}
    )
    drives = pack_drives([udds])
    n_steps = runs * len(udds)
    print(f"{runs} runs x UDDS ({len(udds)} steps) = {n_steps:,} vehicle-steps, 2 threads")
    rng = np.random.default_rng(1)
    rates = {}
    cases = [(label, params, "lanes") for label, params in variants.items()]
    cases.append(("climate control on", variants["climate control on"], "runs"))
    cases.append(("climate control and loop on", variants["climate control and loop on"], "runs"))
    cases.append(("loop and interior on", variants["loop and interior on"], "runs"))
    for label, params, layout in cases:
        packed = pack_params([params]).take(np.zeros(runs, dtype=np.int64))
        packed.vehicle[:, core.V_MASS_KG] = rng.normal(1644.0, 40.0, runs)

        def run(pk=packed, la=layout):
            return _run(pk, drives, outputs="summary", threads=2, ambient_C=-5.0, layout=la)

        cpu = time.process_time()
        run()  # compile outside the timer
        cpu = time.process_time() - cpu
        seconds = median_time(run, repeats)
        rates[label, layout] = n_steps / seconds
        rate = rates[label, layout]
        print(f"  {label:27s} ({layout}): {fmt_time(seconds)}, {rate / 1e6:.1f} M "
              f"vehicle-steps/s (first call {cpu:.1f} s CPU)")  # fmt: skip
    on = rates["climate control on", "lanes"]
    print(f"  on/off (lanes) = {on / rates['climate control off', 'lanes']:.2f}; "
          f"on, lanes/per-run kernel = {on / rates['climate control on', 'runs']:.2f}")  # fmt: skip
    loop = rates["climate control and loop on", "lanes"]
    print(f"  loop on/cabin on (lanes) = {loop / on:.2f}; loop on, lanes/per-run kernel = "
          f"{loop / rates['climate control and loop on', 'runs']:.2f}")  # fmt: skip
    nodes = rates["loop and interior on", "lanes"]
    print(f"  interior on/loop on (lanes) = {nodes / loop:.2f}; interior on, lanes/per-run "
          f"kernel = {nodes / rates['loop and interior on', 'runs']:.2f}")  # fmt: skip
    print(f"  target >= 80 M/s with it on: {'met' if on >= 80e6 else 'missed'}")
    if "--cpu" in sys.argv and not smoke:
        cpu_runs = 2048
        print(f"CPU per lane-step, 1 thread, {cpu_runs} runs, minimum of 9 (thread_time)")
        for label, params in variants.items():
            packed = pack_params([params]).take(np.zeros(cpu_runs, dtype=np.int64))
            packed.vehicle[:, core.V_MASS_KG] = rng.normal(1644.0, 40.0, cpu_runs)

            def one(pk=packed):
                return _run(pk, drives, outputs="summary", threads=1, ambient_C=-5.0,
                            layout="lanes")  # fmt: skip

            one()
            times = []
            for _ in range(9):
                start = time.thread_time()
                one()
                times.append(time.thread_time() - start)
            ns = min(times) * 1e9 / (cpu_runs * len(udds))
            print(f"  {label:27s}: {ns:.2f} ns per lane-step")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

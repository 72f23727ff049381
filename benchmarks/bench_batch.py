"""Batch throughput in vehicle-steps per second, against numpy.exp over an array of that size.

N parameter sets (a Monte-Carlo over the thermal conductance and the mass) on UDDS, summaries
only (computed in the loop, O(N) memory) and full histories; the machine's own limit is the
throughput of ``numpy.exp`` over an array of N x steps float64 values, measured in the same run.
Each configuration runs with the lock-step kernel (``layout="lanes"``, the default: blocks of
runs in SIMD lanes) and, for comparison, the per-run kernel (``layout="runs"``, one
``engine.loop.run`` per run). Prints medians and the ratios.

``--summaries`` runs only the targets' configuration (summaries, all threads, lock-step) for
each variant, including the default preset with the cabin and the pack's heat paths on (issue
12, target >= 80 M/s) and with every issue-11 term on (target >= 100 M/s).

Run: ``.bench-venv/bin/python benchmarks/bench_batch.py [--smoke] [--summaries] [--runs N]``.
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _common import (  # noqa: E402
    CABIN_ON,
    CYCLES_DIR,
    fmt_time,
    machine_line,
    median_time,
    paper_terms,
    smoke_flag,
)


def main() -> int:
    import numba

    from evtherm import load_params
    from evtherm.batch import _run, pack_drives, pack_params
    from evtherm.cycles import read_cycle_file
    from evtherm.engine import layout as core

    smoke = smoke_flag()
    runs = 20 if smoke else 4000
    if "--runs" in sys.argv:
        runs = int(sys.argv[sys.argv.index("--runs") + 1])
    repeats = 1 if smoke else 9
    only_targets = "--summaries" in sys.argv
    if "--repeats" in sys.argv:
        repeats = int(sys.argv[sys.argv.index("--repeats") + 1])
    print(machine_line())
    udds = read_cycle_file(CYCLES_DIR / "udds.csv")
    base = load_params("nissan-leaf-2013")
    # targets (issues 10, 11; 2 threads, summaries): >= 150 M/s at constant voltage and >= 100
    # M/s with the preset's curve (the paper's model: responses off, physical force form), and
    # >= 100 M/s for the default preset with every issue-11 response on
    variants = {
        "constant voltage": paper_terms(
            base, battery__voltage_curve=None, battery__resistance_ohm=0.0
        ),
        "preset curve and R": paper_terms(base),
        "default preset, every term on": base,
        # the cabin and the pack's heat paths (issue 12): climate control, heater share into
        # the pack, a chiller thermostat (target >= 80 M/s, summaries, 2 threads)
        "default preset, cabin and paths on": base.with_values(CABIN_ON),
    }
    if smoke:
        # one variant, summaries, lock-step only: the smoke run checks that the script runs;
        # each further version of the lock-step kernel would compile for 10-20 s
        variants = dict(list(variants.items())[:1])
    drives = pack_drives([udds])
    n_steps = runs * len(udds)
    x = np.random.default_rng(0).random(n_steps)
    t_exp = median_time(lambda: np.exp(x), repeats)
    exp_rate = n_steps / t_exp
    print(f"\n{runs} runs x UDDS ({len(udds)} steps) = {n_steps:,} vehicle-steps")
    print(f"  numpy.exp over {n_steps:,} float64: {fmt_time(t_exp)}, {exp_rate / 1e6:.0f} M/s")
    rng = np.random.default_rng(1)
    for label, params in variants.items():
        packed = pack_params([params]).take(np.zeros(runs, dtype=np.int64))
        packed.scalars[:, core.P_UA] = rng.uniform(5.0, 40.0, runs)
        packed.vehicle[:, core.V_MASS_KG] = rng.normal(1285.0, 40.0, runs)
        print(f"  [{label}]")
        quick = smoke or only_targets
        for threads in (numba.config.NUMBA_NUM_THREADS,) if quick else (
            numba.config.NUMBA_NUM_THREADS, 1):  # fmt: skip
            for outputs in ("summary",) if quick else ("summary", "full"):
                if outputs == "full" and threads == 1:
                    continue
                for layout in ("lanes",) if quick else ("lanes", "runs"):

                    def run(o=outputs, th=threads, pk=packed, la=layout):
                        return _run(pk, drives, outputs=o, threads=th, layout=la)

                    seconds = median_time(run, repeats)
                    rate = n_steps / seconds
                    print(
                        f"    {outputs:7s} {threads} thread(s) {layout:5s}: {fmt_time(seconds)}, "
                        f"{rate / 1e6:.1f} M vehicle-steps/s, "
                        f"numpy.exp/batch = {exp_rate / rate:.1f}x"
                    )
    numba.set_num_threads(numba.config.NUMBA_NUM_THREADS)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

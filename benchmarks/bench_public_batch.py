"""The batch targets through the public call: ``simulate_batch(drives, sets)`` as a user makes it.

Issues 10, 11 and 12 set their batch targets in vehicle-steps per second (summaries, 2
threads): >= 150 M/s at constant voltage and >= 100 M/s with the preset's curve (issue 10),
>= 100 M/s with every issue-11 term on (issue 11), >= 80 M/s with the cabin and the pack's
heat paths on (issue 12), and full histories >= 40 M/s (issue 10). ``bench_batch.py``,
``bench_responses.py`` and ``bench_cabin.py`` time the kernels through the internal ``_run`` on
pre-packed arrays; this benchmark times what a user runs: N distinct parameter sets (made with
``Params.with_values``, masses and conductances spread as those benchmarks spread them) handed
to ``evtherm.simulate_batch``, packing and the summary DataFrame included. Next to it, in the
same rounds, the internal ``_run`` on the same sets packed once: the ratio is the public
call's work around the kernel. Medians of interleaved rounds.

Run: ``PYTHONPATH=src python benchmarks/bench_public_batch.py [--smoke] [--runs N] [--only TEXT]``
(``--only``: the cases whose label contains TEXT, e.g. ``full``).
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
from bench_responses import ALL_ON  # noqa: E402


def distinct_sets(base, n: int, seed: int = 1) -> list:
    """``n`` parameter sets around ``base``, each its own ``Params`` (mass and conductance
    drawn as bench_batch.py draws them)."""
    rng = np.random.default_rng(seed)
    masses = rng.normal(1285.0, 40.0, n)
    conductances = rng.uniform(5.0, 40.0, n)
    return [
        base.with_values({"vehicle.mass_kg": float(m), "thermal.conductance_W_K": float(u)})
        for m, u in zip(masses, conductances, strict=True)
    ]


def main() -> int:
    from evtherm import load_params, simulate_batch
    from evtherm.batch import _run, pack_drives, pack_params
    from evtherm.cycles import read_cycle_file

    smoke = smoke_flag()
    runs = 64 if smoke else 4096
    if "--runs" in sys.argv:
        runs = int(sys.argv[sys.argv.index("--runs") + 1])
    rounds, repeats = (1, 1) if smoke else (3, 5)
    print(machine_line())
    udds = read_cycle_file(CYCLES_DIR / "udds.csv")
    base = load_params("nissan-leaf-2013")
    # (label, parameter set, ambient override, outputs, target in M vehicle-steps/s)
    cases = [
        ("constant voltage", paper_terms(base, battery__voltage_curve=None,
                                         battery__resistance_ohm=0.0), None, "summary", 150),
        ("preset curve and R", paper_terms(base), None, "summary", 100),
        ("every term on, -5 C", base.with_values(ALL_ON), -5.0, "summary", 100),
        ("cabin and paths on, -5 C", base.with_values(CABIN_ON), -5.0, "summary", 80),
        ("full histories, constant voltage", paper_terms(
            base, battery__voltage_curve=None, battery__resistance_ohm=0.0), None, "full", 40),
        ("full histories, preset curve and R", paper_terms(base), None, "full", 40),
    ]  # fmt: skip
    if smoke:
        cases = cases[:1]
    if "--only" in sys.argv:  # the cases whose label contains this text
        text = sys.argv[sys.argv.index("--only") + 1]
        cases = [case for case in cases if text in case[0]]
    n_steps = runs * len(udds)
    print(f"{runs} distinct sets x UDDS ({len(udds)} steps) = {n_steps:,} vehicle-steps, 2 threads")
    drives = [udds]
    for label, params, ambient, outputs, target in cases:
        sets = distinct_sets(params, runs)
        packed, packed_drives = pack_params(sets), pack_drives(drives)

        def public(s=sets, a=ambient, o=outputs):
            return simulate_batch(drives, s, ambient_C=a, outputs=o, threads=2)

        def internal(p=packed, d=packed_drives, a=ambient, o=outputs):
            return _run(p, d, ambient_C=a, outputs=o, threads=2)

        public()  # compile or load the kernels
        internal()
        times = {"public": [], "internal": [], "pack": []}
        for _ in range(rounds):
            times["public"].append(median_time(public, repeats))
            times["internal"].append(median_time(internal, repeats))
            times["pack"].append(median_time(lambda s=sets: pack_params(s), repeats))
        t_public, t_internal, t_pack = (float(np.median(v)) for v in times.values())
        rate = n_steps / t_public / 1e6
        print(
            f"  {label:35s}: simulate_batch {fmt_time(t_public)} = {rate:6.1f} M/s "
            f"(rounds {', '.join(f'{n_steps / t / 1e6:.1f}' for t in times['public'])}); "
            f"_run {n_steps / t_internal / 1e6:6.1f} M/s; public/_run time "
            f"{t_public / t_internal:.2f}; pack_params {fmt_time(t_pack)}; "
            f"target >= {target}: {'met' if rate >= target else 'MISSED'}"
        )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

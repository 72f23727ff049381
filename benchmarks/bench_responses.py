"""The cost of the responses to temperature and load (issue 11), every term on against off.

Targets (issue 11): with every term on, the batch (summaries, 2 threads) >= 100 M
vehicle-steps/s and ``simulate()`` on UDDS <= 60 us median. Both are measured here next to the
same runs with every term off (the paper's model) in the same process, and the batch also
against ``numpy.exp`` over an array of the same size (the machine's own yardstick).

"Every term on": Arrhenius resistance (30 kJ/mol), U_oc(T) from the entropic coefficient,
cut-off voltage, charge and discharge power limits, powertrain losses, a 12 V accessory load,
the air density from the ambient temperature and the preset's resistance-SOC table (also
timed without it: the cost of the table's 12 fixed points); the drives are UDDS at -5 C, so
the limits and the temperature factors are active, not just present.

The one-run kernel (the version `simulate()` takes) is also timed alone, per step, for the
same variants: the step's own cost without `simulate()`'s work around it.

Run: ``PYTHONPATH=src python benchmarks/bench_responses.py [--smoke] [--runs N]``.
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _common import (  # noqa: E402
    CYCLES_DIR,
    RESPONSES_OFF,
    fmt_time,
    kernel_call,
    machine_line,
    median_time,
    smoke_flag,
)

ALL_ON = {
    "battery.activation_energy_J_mol": 30000.0,
    "battery.ocv_temperature_shift": 1.0,
    "battery.cutoff_voltage_V": 280.0,
    "battery.charge_power_limit_W": 40000.0,
    "battery.discharge_power_limit_W": 80000.0,
    "powertrain.loss_noload_W": 300.0,
    "powertrain.loss_linear": 0.03,
    "powertrain.loss_quadratic_per_W": 1e-6,
    "powertrain.accessory_power_W": 350.0,
    "vehicle.air_density_from_ambient": 1.0,
    "vehicle.rolling_resistance_per_K": 0.01,
}


def main() -> int:
    import numba

    from evtherm import load_params, simulate
    from evtherm.batch import _run, pack_drives, pack_params
    from evtherm.cycles import read_cycle_file
    from evtherm.engine import layout

    smoke = smoke_flag()
    runs = 128 if smoke else 4096
    if "--runs" in sys.argv:
        runs = int(sys.argv[sys.argv.index("--runs") + 1])
    repeats = 1 if smoke else 9
    threads = min(2, numba.config.NUMBA_NUM_THREADS)
    print(machine_line())
    udds = read_cycle_file(CYCLES_DIR / "udds.csv")
    base = load_params("nissan-leaf-2013")
    # the default preset has the responses on: "off" switches each of them off explicitly
    variants = {
        "every term off": base.with_values(RESPONSES_OFF),
        "on, no R(SOC)": base.with_values({**ALL_ON, "battery.resistance_soc_factor": None}),
        "every term on": base.with_values(ALL_ON),  # with the preset's resistance-SOC table
    }
    drives = pack_drives([udds])
    n_steps = runs * len(udds)
    x = np.random.default_rng(0).random(n_steps)
    t_exp = median_time(lambda: np.exp(x), repeats)
    exp_rate = n_steps / t_exp
    print(f"\nbatch: {runs} runs x UDDS ({len(udds)} steps) at -5 C, summaries, {threads} threads")
    print(f"  numpy.exp over {n_steps:,} float64: {fmt_time(t_exp)}, {exp_rate / 1e6:.0f} M/s")
    rng = np.random.default_rng(1)
    rates = {}
    for label, params in variants.items():
        packed = pack_params([params]).take(np.zeros(runs, dtype=np.int64))
        packed.scalars[:, layout.P_UA] = rng.uniform(5.0, 40.0, runs)
        packed.vehicle[:, layout.V_MASS_KG] = rng.normal(1285.0, 40.0, runs)

        def run(pk=packed):
            return _run(pk, drives, outputs="summary", threads=threads, ambient_C=-5.0)

        seconds = median_time(run, repeats)
        rates[label] = n_steps / seconds
        print(
            f"  {label:15s}: {fmt_time(seconds)}, {rates[label] / 1e6:.1f} M vehicle-steps/s, "
            f"numpy.exp/batch = {exp_rate / rates[label]:.2f}x"
        )
    print(
        f"  R(SOC) table on/off throughput: {rates['every term on'] / rates['on, no R(SOC)']:.2f}"
    )
    on_rate = rates["every term on"]
    print(
        f"  on/off throughput: {on_rate / rates['every term off']:.2f}; target >= 100 M/s: "
        f"{'met' if on_rate >= 100e6 else 'MISSED'} ({on_rate / 1e6:.1f} M/s)"
    )
    print("\none-run kernel (engine.loop.run, the version simulate() takes) on UDDS at -5 C")
    kernel_s = {}
    for label, params in variants.items():
        kernel, args = kernel_call(udds, params, -5.0, -5.0, True)
        kernel_s[label] = median_time(lambda k=kernel, a=args: k(*a), max(repeats, 5) * 20)
        print(f"  {label:15s}: {kernel_s[label] * 1e6:.1f} us, "
              f"{kernel_s[label] / len(udds) * 1e9:.1f} ns per step")  # fmt: skip
    print(f"  on/off time: {kernel_s['every term on'] / kernel_s['every term off']:.2f}")
    print(f"\nsimulate() on UDDS ({len(udds)} steps) at -5 C, median of {max(repeats, 5) * 20}")
    times = {}
    for label, params in variants.items():
        simulate(udds, params, ambient_C=-5.0)  # compile / load
        times[label] = median_time(
            lambda p=params: simulate(udds, p, ambient_C=-5.0).summary, max(repeats, 5) * 20
        )
        print(f"  {label:15s}: {times[label] * 1e6:.1f} us")
    print(f"  R(SOC) table on/off time: {times['every term on'] / times['on, no R(SOC)']:.2f}")
    on = times["every term on"]
    print(
        f"  on/off time: {on / times['every term off']:.2f}; target <= 60 us: "
        f"{'met' if on <= 60e-6 else 'MISSED'} ({on * 1e6:.1f} us)"
    )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

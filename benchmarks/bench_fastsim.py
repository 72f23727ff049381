"""evtherm against FastSim 3.1: the 2016 Nissan Leaf on UDDS, and a 3-hour drive at 10 Hz.

FastSim's ``SimDrive.run()`` (a fresh SimDrive per repeat, built outside the timer) against
evtherm on the same drive with an equivalent vehicle (mass, drag, frontal area, rolling
resistance, auxiliary load and capacity of the FastSim file): ``simulate().summary`` (the full
pipeline; the DataFrame is built only on first access), ``batch.run_arrays()`` (the same
compiled loop, NumPy arrays out) and the bare kernel. Prints medians and the ratio
FastSim / evtherm, per run and per step.

Run: ``.bench-venv/bin/python benchmarks/bench_fastsim.py`` (``--smoke``: one tiny
iteration, for CI; without fastsim installed only the evtherm side runs).
"""

from __future__ import annotations

import statistics
import sys
import tempfile
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _common import (  # noqa: E402
    CYCLES_DIR,
    LEAF_YAML,
    PHYSICAL_FORM,
    RESPONSES_OFF,
    fmt_time,
    kernel_call,
    machine_line,
    median_time,
    smoke_flag,
)

#: Values of the FastSim file used when it cannot be parsed (2016 Leaf 30 kWh).
LEAF_2016 = {
    "mass_kg": 1636.03,
    "drag_coef": 0.315,
    "frontal_area_m2": 2.755,
    "wheel_rr_coef": 0.008,
    "wheel_inertia_kg_m2": 0.815,
    "pwr_aux_base_W": 250.0,
    "energy_capacity_J": 108e6,
}
WHEEL_RADIUS_M = 0.3  # not in the file's chassis block read here; a typical 16 in wheel
PACK_VOLTAGE_V = 360.0


def fastsim_leaf_values() -> dict:
    try:
        import yaml

        doc = yaml.safe_load(LEAF_YAML.read_text())
        res = doc["pt_type"]["BatteryElectricVehicle"]["res"]
        return {
            "mass_kg": float(doc["mass_kilograms"]),
            "drag_coef": float(doc["chassis"]["drag_coef"]),
            "frontal_area_m2": float(doc["chassis"]["frontal_area_square_meters"]),
            "wheel_rr_coef": float(doc["chassis"]["wheel_rr_coef"]),
            "wheel_inertia_kg_m2": float(doc["chassis"]["wheel_inertia_kilogram_square_meters"]),
            "pwr_aux_base_W": float(doc["pwr_aux_base_watts"]),
            "energy_capacity_J": float(res["energy_capacity_joules"]),
        }
    except Exception:  # noqa: BLE001 - any layout change: fall back to the numbers above
        return dict(LEAF_2016)


def equivalent_params(values: dict):
    """An evtherm parameter set with the FastSim Leaf's vehicle, constant-voltage battery."""
    from evtherm import load_params

    mass = values["mass_kg"]
    wheel_mass_kg = 4 * values["wheel_inertia_kg_m2"] / WHEEL_RADIUS_M**2
    # the paper's model (every issue-11 response off, the physical force form) on the FastSim
    # vehicle; the default preset's responses have their own line (preset_timing)
    return load_params("nissan-leaf-2013").with_values(
        {
            **RESPONSES_OFF,
            **PHYSICAL_FORM,
            "vehicle.mass_kg": mass,
            "vehicle.rotating_mass_factor": 1.0 + wheel_mass_kg / mass,
            "vehicle.rolling_resistance": values["wheel_rr_coef"],
            "vehicle.drag_coefficient": values["drag_coef"],
            "vehicle.frontal_area_m2": values["frontal_area_m2"],
            "vehicle.gravity_m_s2": 9.81,
            "powertrain.aux_current_A": values["pwr_aux_base_W"] / PACK_VOLTAGE_V,
            "powertrain.efficiency_drive": 0.9,
            "powertrain.efficiency_regen": 1.0 / 0.9,
            "battery.voltage_curve": None,
            "battery.voltage_V": PACK_VOLTAGE_V,
            "battery.resistance_ohm": 0.0,
            "battery.capacity_Ah": values["energy_capacity_J"] / 3600 / PACK_VOLTAGE_V,
        },
        source="FastSim 2016 Nissan Leaf 30 kWh",
    )


def long_drive(duration_s: float, rate_hz: float):
    """UDDS repeated to ``duration_s`` and resampled at ``rate_hz`` (linear interpolation)."""
    from evtherm.cycles import Cycle, read_cycle_file

    udds = read_cycle_file(CYCLES_DIR / "udds.csv")
    period = udds.time_s[-1] + 1.0
    reps = int(np.ceil(duration_s / period))
    t_src = np.concatenate([udds.time_s + k * period for k in range(reps)])
    v_src = np.tile(udds.speed_mps, reps)
    t = np.arange(0.0, duration_s, 1.0 / rate_hz)
    return Cycle(t, np.interp(t, t_src, v_src), name=f"udds-{duration_s / 3600:g}h-{rate_hz:g}Hz")


def fastsim_drive(cycle_path: Path):
    """``(time it, version)``: ``time it(repeats, warmup)`` is the median of FastSim's
    ``SimDrive.run()`` on the Leaf and ``cycle_path`` (a fresh SimDrive per run, built outside
    the timer); ``(None, reason)`` without fastsim."""
    try:
        import fastsim as fsim
    except ImportError as exc:
        return None, f"fastsim not importable ({exc}); baseline skipped"
    veh = fsim.Vehicle.from_file(str(LEAF_YAML))
    cyc = fsim.Cycle.from_file(str(cycle_path))
    box = {}

    def setup():
        box["sd"] = fsim.SimDrive(veh, cyc)

    def time_it(repeats: int, warmup: int) -> float:
        return median_time(lambda: box["sd"].run(), repeats, setup=setup, warmup=warmup)

    return time_it, f"fastsim {fsim.__version__}"


def fastsim_timing(cycle_path: Path, repeats: int):
    time_it, note = fastsim_drive(cycle_path)
    return (None if time_it is None else time_it(repeats, 1)), note


def interleaved_ratio(cycle_path: Path, cycle, params, rounds: int, calls: int):
    """The ratio measured in ``rounds`` pairs taken a few milliseconds apart: in each round,
    FastSim's median of 5 runs (after 3 untimed) and ``simulate().summary``'s median of
    ``calls`` calls (after as many warm-up calls). The host's load drifts over seconds on this
    shared virtual machine (the same line moves 1.5x between runs a minute apart), so the two
    medians of :func:`fastsim_timing` and :func:`evtherm_timings`, taken a second apart, move
    apart with it; a pair's ratio does not. Returns ``(median ratio, min, max, median
    FastSim, median evtherm)`` over the rounds, or None without fastsim."""
    time_it, _ = fastsim_drive(cycle_path)
    if time_it is None:
        return None
    from evtherm import simulate

    ratios, theirs, ours = [], [], []
    for _ in range(rounds):
        baseline = time_it(5, 3)
        mine = median_time(lambda: simulate(cycle, params).summary, calls, warmup=calls)
        ratios.append(baseline / mine)
        theirs.append(baseline)
        ours.append(mine)
    med = statistics.median
    return med(ratios), min(ratios), max(ratios), med(theirs), med(ours)


def evtherm_timings(cycle, params, repeats: int) -> dict:
    from evtherm import simulate
    from evtherm.batch import run_arrays
    from evtherm.engine import layout

    # the bare kernel (engine.loop.run), with the inputs simulate hands it, in its version
    kernel, args = kernel_call(cycle, params, 22.0, 22.0, layout.ROWS_VARYING)
    # each line after its own warm-up of as many calls as it times: right after FastSim's runs
    # the first ~100 calls of a microsecond-long function run 5-10 % slow on this virtual
    # machine (docs/performance.md, session 7), which a median of 31 calls after one warm-up
    # call still sat in
    return {
        "simulate()": median_time(lambda: simulate(cycle, params).summary, repeats, warmup=repeats),
        "run_arrays()": median_time(lambda: run_arrays(cycle, params), repeats, warmup=repeats),
        "kernel only": median_time(lambda: kernel(*args), repeats, warmup=repeats),
    }


def preset_timing(cycle, repeats: int) -> float:
    """``simulate(cycle, "nissan-leaf-2013").summary``: the default preset, every issue-11
    response on (target <= 60 us on UDDS)."""
    from evtherm import load_params, simulate

    preset = load_params("nissan-leaf-2013")
    simulate(cycle, preset)
    return median_time(lambda: simulate(cycle, preset).summary, repeats)


def report(title: str, n_steps: int, baseline: float | None, timings: dict) -> None:
    print(f"\n{title} ({n_steps} steps)")
    if baseline is not None:
        print(f"  FastSim SimDrive.run(): {fmt_time(baseline)} per run, "
              f"{baseline / n_steps * 1e6:.2f} us per step")  # fmt: skip
    for name, seconds in timings.items():
        line = (
            f"  evtherm {name:13s}: {fmt_time(seconds)} per run, "
            f"{seconds / n_steps * 1e9:.1f} ns per step"
        )
        if baseline is not None:
            line += f", ratio FastSim/evtherm = {baseline / seconds:.0f}x"
        print(line)


def main() -> int:
    smoke = smoke_flag()
    print(machine_line())
    params = equivalent_params(fastsim_leaf_values())
    from evtherm.cycles import read_cycle_file

    udds = read_cycle_file(CYCLES_DIR / "udds.csv")
    repeats = 1 if smoke else 301
    baseline, note = fastsim_timing(CYCLES_DIR / "udds.csv", 1 if smoke else 15)
    print(note)
    timings = evtherm_timings(udds, params, repeats)
    report("UDDS, FastSim 2016 Leaf vs equivalent evtherm vehicle", len(udds), baseline,
           timings)  # fmt: skip
    sim = timings["simulate()"]
    line = f"  target simulate() <= 40 us: {'met' if sim <= 40e-6 else 'MISSED'}"
    if baseline is not None:
        line += f"; >= 750x SimDrive.run(): {'met' if baseline / sim >= 750 else 'MISSED'}"
    print(line)
    pairs = None if smoke else interleaved_ratio(CYCLES_DIR / "udds.csv", udds, params, 11, 201)
    if pairs is not None:
        ratio, low, high, theirs, ours = pairs
        print(
            f"  interleaved, 11 rounds (FastSim median of 5 runs, then simulate() median of 201 "
            f"calls): FastSim {fmt_time(theirs)}, simulate() {fmt_time(ours)}, ratio median "
            f"{ratio:.0f}x (rounds {low:.0f}-{high:.0f}x); >= 750x: "
            f"{'met' if ratio >= 750 else 'MISSED'}; simulate() <= 40 us: "
            f"{'met' if ours <= 40e-6 else 'MISSED'}"
        )
    preset = preset_timing(udds, repeats * 3)
    print(
        f"  evtherm simulate(), default preset nissan-leaf-2013 (every issue-11 term on): "
        f"{fmt_time(preset)}; target <= 60 us: {'met' if preset <= 60e-6 else 'MISSED'}"
    )
    if smoke:
        return 0
    long = long_drive(3 * 3600.0, 10.0)
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "long.csv"
        np.savetxt(path, np.column_stack([long.time_s, long.speed_mps, np.zeros(len(long))]),
                   delimiter=",", header="time_seconds,speed_meters_per_second,grade",
                   comments="")  # fmt: skip
        baseline_long, _ = fastsim_timing(path, 3)
    timings = evtherm_timings(long, params, 11)
    report("3 h at 10 Hz (UDDS repeated, resampled)", len(long), baseline_long,
           timings)  # fmt: skip
    sim = timings["simulate()"]
    print(f"  target simulate() <= 3 ms: {'met' if sim <= 3e-3 else 'MISSED'} ({fmt_time(sim)})")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

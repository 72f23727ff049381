"""The latency floor of one step with the pack's temperature response on (issue 11's 60 us).

With the resistance a function of the pack temperature (``R(T)``, Arrhenius) the step is a
chain: the temperature at ``t_j`` gives ``R``, ``R`` and the power demand give the current (the
root of ``(U_oc - R i) i = P``), the current gives the ohmic heat, and the heat the temperature
at ``t_j+1``. No step can start before the previous one has finished, so a run costs at least
the chain's latency per step, however few other instructions the step has.

This benchmark times that chain alone in three compiled loops (numba, IEEE arithmetic as the
engine's), each over UDDS's power demand of the default preset (1370 steps):

- ``bare chain, library exp``: the irreducible operations only, written here and sharing no
  code with evtherm: ``1/(T + 273.15)``, ``exp`` (the C library's), ``R = R_0 f``, the root
  (a square root and a division), the ohmic heat and the temperature update;
- ``the same, independent steps``: the same operations with the temperature *not* carried from
  one step to the next (every step starts from T_0): the cost of the instructions when the
  processor can overlap steps, i.e. what the chain costs beyond its instruction count;
- ``bare chain, the exact step``: the same chain with the heat balance advanced by the exact
  step the issue keeps (``T + (tau - eta*T)*dt*phi(-eta*dt)``, ``eta`` from the current through
  the entropic term, ``phi`` by its Taylor series to the fifth term, written here): the floor
  of the step the issue asks for;
- ``evtherm's chain functions``: the chain through the engine's own step functions
  (``resistance_factor``, ``current_at_power``, ``heat_coefficients``, ``phi``,
  ``temperature_step``), nothing else of the step.

It then adds to the exact chain what ``simulate()`` costs around its kernel (the default
preset on UDDS: the public call minus the kernel alone, measured in the same run) and compares
the sum with the issue's 60 us.
Run: ``PYTHONPATH=src python benchmarks/bench_chain_floor.py [--smoke]``.
"""

from __future__ import annotations

import math
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _common import CYCLES_DIR, kernel_call, machine_line, median_time, smoke_flag  # noqa: E402


def build_kernels():
    import numba

    from evtherm.engine import compile as engine_compile

    @numba.njit(nogil=True, error_model="numpy")
    def bare(power, t0, r0, ea_over_rg, inv_ref, u_oc, ua, ambient, dt_over_c, carry):
        temperature = t0
        total = 0.0
        for j in range(power.shape[0]):
            start = temperature if carry else t0
            factor = math.exp(ea_over_rg * (1.0 / (start + 273.15) - inv_ref))
            r = r0 * factor
            p = power[j]
            current = 2.0 * p / (u_oc + math.sqrt(u_oc * u_oc - 4.0 * r * p))
            heat = r * current * current - ua * (start - ambient)
            temperature = start + heat * dt_over_c
            total += current
        return temperature + total * 0.0

    @numba.njit(nogil=True, error_model="numpy")
    def bare_exact(power, t0, r0, ea_over_rg, inv_ref, u_oc, ua, ambient, inv_c, dt, entropic):
        # the chain with the exact step the issue keeps (T + (tau - eta*T)*dt*phi(-eta*dt)),
        # phi = expm1(x)/x by its Taylor series to x^4/5! (|x| = |eta*dt| ~ 1e-4 here, the
        # truncation ~1e-22), written here: the heat's coefficients from the current
        temperature = t0
        for j in range(power.shape[0]):
            factor = math.exp(ea_over_rg * (1.0 / (temperature + 273.15) - inv_ref))
            r = r0 * factor
            p = power[j]
            current = 2.0 * p / (u_oc + math.sqrt(u_oc * u_oc - 4.0 * r * p))
            tau = (r * current * current + entropic * 273.15 * current + ua * ambient) * inv_c
            eta = (ua - entropic * current) * inv_c
            x = -eta * dt
            phi = 1.0 + x * (0.5 + x * (1.0 / 6.0 + x * (1.0 / 24.0 + x * (1.0 / 120.0))))
            temperature = temperature + (tau - eta * temperature) * dt * phi
        return temperature

    resistance_factor = engine_compile.compiled_step("resistance_factor")
    current_at_power = engine_compile.compiled_step("current_at_power")
    heat_coefficients = engine_compile.compiled_step("heat_coefficients")
    phi = engine_compile.compiled_step("phi")
    temperature_step = engine_compile.compiled_step("temperature_step")

    @numba.njit(nogil=True, error_model="numpy")
    def engine_chain(power, t0, r0, ea_over_rg, inv_ref, u_oc, ua, ambient, inv_c, dt, entropic):
        temperature = t0
        for j in range(power.shape[0]):
            r = r0 * resistance_factor(temperature, ea_over_rg, inv_ref)
            current = current_at_power(power[j], u_oc, r)
            tau, eta = heat_coefficients(
                current, ua, ua * ambient, 0.0, r, entropic, entropic * 273.15, 0.0, inv_c
            )
            temperature = temperature_step(temperature, tau, eta, dt, phi(-eta * dt))
        return temperature

    return bare, bare_exact, engine_chain


def main() -> int:
    from evtherm import load_params, simulate
    from evtherm.cycles import read_cycle_file
    from evtherm.engine import layout

    smoke = smoke_flag()
    repeats = 21 if smoke else 401
    print(machine_line())
    udds = read_cycle_file(CYCLES_DIR / "udds.csv")
    params = load_params("nissan-leaf-2013")
    n = len(udds)
    # the power the pack delivers on UDDS with the default preset (from its own run)
    run = simulate(udds, params)
    frame = run.timeseries
    power = np.ascontiguousarray(frame["current_A"] * frame["voltage_V"], dtype=float)
    r0 = params.battery.resistance_ohm
    ea_over_rg = params.battery.activation_energy_J_mol / 8.314462618
    inv_ref = 1.0 / (params.battery.reference_temperature_C + 273.15)
    u_oc = float(np.median(frame["ocv_V"]))
    ua = params.thermal.conductance_W_K
    inv_c = 1.0 / params.thermal.heat_capacity_J_K
    bare, bare_exact, engine_chain = build_kernels()
    consts = (25.0, r0, ea_over_rg, inv_ref, u_oc, ua, 22.0)
    bare(power, *consts, inv_c, True)
    bare(power, *consts, inv_c, False)
    engine_chain(power, *consts, inv_c, 1.0, params.thermal.entropic_V_K)
    bare_exact(power, *consts, inv_c, 1.0, params.thermal.entropic_V_K)
    t_exact = median_time(
        lambda: bare_exact(power, *consts, inv_c, 1.0, params.thermal.entropic_V_K), repeats
    )
    t_chain = median_time(lambda: bare(power, *consts, inv_c, True), repeats)
    t_free = median_time(lambda: bare(power, *consts, inv_c, False), repeats)
    t_engine = median_time(
        lambda: engine_chain(power, *consts, inv_c, 1.0, params.thermal.entropic_V_K), repeats
    )

    # the kernel simulate() runs for the default preset, alone, and simulate() itself
    kernel, args = kernel_call(udds, params, 22.0, 25.0, layout.ROWS_VARYING)
    t_kernel = median_time(lambda: kernel(*args), repeats)
    t_simulate = median_time(lambda: simulate(udds, params).summary, repeats)
    overhead = t_simulate - t_kernel

    def line(label, seconds):
        print(f"  {label:44s} {seconds / n * 1e9:6.1f} ns/step  {seconds * 1e6:7.1f} us on UDDS")

    print(f"\nthe chain T -> R(T) -> current -> heat -> T, UDDS ({n} steps), median of {repeats}")
    line("bare chain, library exp", t_chain)
    line("the same, independent steps", t_free)
    line("bare chain, the exact step (series phi)", t_exact)
    line("evtherm's chain functions", t_engine)
    print(f"  chain / independent: {t_chain / t_free:.2f}x (the latency, not the instructions)")
    print("\nsimulate(udds, 'nissan-leaf-2013'), the default preset (every issue-11 term on)")
    line("kernel alone (engine.loop.run)", t_kernel)
    line("simulate() (public call)", t_simulate)
    print(f"  simulate() beyond its kernel: {overhead * 1e6:.1f} us")
    floor = t_exact + overhead
    print(
        f"\nfloor = bare chain with the exact step + simulate()'s work beyond the kernel = "
        f"{floor * 1e6:.1f} us against the target 60 us: {'below' if floor <= 60e-6 else 'ABOVE'} "
        f"(that chain alone is {t_exact * 1e6:.1f} us, with Euler {t_chain * 1e6:.1f} us; the "
        f"kernel {t_kernel / t_exact:.2f}x it)"
    )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

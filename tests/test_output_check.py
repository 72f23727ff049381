"""simulate()'s cheap output path: the loop writes only the rows that vary in a run, the
constant ones are filled in afterwards, and one compiled pass (engine.arrays.magnitude) stands
for the guard's reductions. Each is held to what it replaces: the rows the loop writes when
asked for every row, an independent sum of magnitudes, and the guard's own verdict."""

from __future__ import annotations

import functools
import math

import numpy as np
import pytest

from datapaths import CYCLES_DIR, require
from evtherm import Cycle, load_params, simulate, simulation
from evtherm.cycles import read_cycle_file
from evtherm.engine import arrays
from evtherm.engine import compile as engine_compile
from evtherm.engine import layout as L


@functools.cache
def _cases():
    leaf = load_params("nissan-leaf-2013")
    i3 = load_params("bmw-i3-60ah")
    udds = read_cycle_file(require(CYCLES_DIR / "udds.csv"))
    t = np.arange(0.0, 900.0)
    v = np.clip(12.0 + 8.0 * np.sin(t / 40.0), 0.0, None)
    heated = Cycle(t, v, name="heat channel", heat_W=200.0 + 150.0 * np.cos(t / 60.0))
    return {
        "paper (lean version)": (udds, load_params("paper-table2"), {}),
        "default Leaf, cold (responses, limits)": (udds, leaf, {"ambient_C": -5.0}),
        "Leaf with a BTMS heater (thermostat)": (
            udds,
            leaf.with_values({"btms.heating_setpoint_C": 15.0, "btms.heating_power_W": 2000.0}),
            {"ambient_C": -10.0, "t0_C": 0.0},
        ),
        "i3, cabin and heater loop": (
            udds,
            i3.with_values({"hvac.enabled": 1.0}),
            {"ambient_C": 0.0},
        ),
        "i3, cabin, loop and interior mass": (
            udds,
            i3.with_values(
                {
                    "hvac.enabled": 1.0,
                    "hvac.interior_heat_capacity_J_K": 150_000.0,
                    "hvac.interior_conductance_W_K": 120.0,
                }
            ),
            {"ambient_C": -3.0},
        ),
        "i3, lumped cabin (loop NaN)": (
            udds,
            i3.with_values({"hvac.enabled": 1.0, "hvac.heater_loop": 0.0}),
            {"ambient_C": 2.0},
        ),
        "a drive's heat channel, no cabin": (
            heated,
            load_params("paper-table2").with_values({"vehicle.air_density_kg_m3": 1.1}),
            {},
        ),
    }


CASE_NAMES = [
    "paper (lean version)",
    "default Leaf, cold (responses, limits)",
    "Leaf with a BTMS heater (thermostat)",
    "i3, cabin and heater loop",
    "i3, cabin, loop and interior mass",
    "i3, lumped cabin (loop NaN)",
    "a drive's heat channel, no cabin",
]


@pytest.mark.parametrize("case", CASE_NAMES)
def test_filled_rows_equal_the_rows_the_loop_writes(case, monkeypatch):
    """Every column of the time series, the derived ones included, is the same whether the
    loop writes every row or only the varying ones and the rest is filled in."""
    cases = _cases()
    assert sorted(cases) == sorted(CASE_NAMES)
    cycle, params, options = cases[case]
    varying = simulate(cycle, params, jit=True, **options)
    a = varying.timeseries  # built (and filled in) now, before the patch below
    monkeypatch.setattr(simulation, "_WRITE_ROWS", L.ROWS_EVERY)
    # the loop's own rows, nothing filled in
    monkeypatch.setattr(simulation._ColumnBuilder, "fill_constants", lambda self: None)
    every = simulate(cycle, params, jit=True, **options)
    # the rows the check leaves out hold one value through the run (a constant, or the NaN of
    # a cabin or loop the run does not have): nothing that varies escapes the check
    out = every._build[0]  # the loop's output rows (simulate's _ColumnBuilder arguments)
    heat = cycle.heat_W is not None
    written = simulation._written_rows(params, simulation.params_parts(params), heat)
    for k in sorted(set(range(L.N_OUTPUTS)) - set(written.tolist())):
        assert np.unique(out[k]).size == 1 or np.isnan(out[k]).all(), k
    b = every.timeseries
    assert list(a.columns) == list(b.columns)
    for column in a.columns:
        np.testing.assert_array_equal(a[column].to_numpy(), b[column].to_numpy(), err_msg=column)
    assert varying.summary == every.summary


def _fsum_of_magnitudes(out, rows, n):
    return math.fsum(abs(float(x)) for k in rows for x in out[k, :n])


@pytest.mark.parametrize("jit", [True, False])
def test_magnitude_is_a_sum_of_magnitudes(jit):
    rng = np.random.default_rng(5)
    out = rng.normal(0.0, 1e3, (L.N_OUTPUTS, 257))
    rows = np.array([0, 3, 4, 11, 20], dtype=np.int64)
    got = engine_compile.kernel("magnitude", jit)(out, rows, 200)
    assert got == pytest.approx(_fsum_of_magnitudes(out, rows, 200), rel=1e-12)
    # a row not asked for does not count; a NaN or inf in one that is gives NaN or inf
    out[5, 7] = math.nan
    assert math.isfinite(engine_compile.kernel("magnitude", jit)(out, rows, 200))
    out[3, 199] = -math.inf
    assert engine_compile.kernel("magnitude", jit)(out, rows, 200) == math.inf
    out[3, 199] = math.nan
    assert math.isnan(engine_compile.kernel("magnitude", jit)(out, rows, 200))
    # entries past n are not read
    out[3, 199] = 1.0
    out[4, 250] = math.nan
    assert math.isfinite(engine_compile.kernel("magnitude", jit)(out, rows, 200))
    assert arrays.magnitude_numpy(out, rows[:0], 200) == 0.0


def test_sound_sees_a_bad_value_in_every_written_row_and_only_there():
    """``_sound`` is False for a NaN, an inf or a magnitude the derived columns would overflow
    on, in any row the loop wrote; a NaN in a row it did not write (the cabin of a run without
    one) is not an output."""
    params = load_params("nissan-leaf-2013")
    parts = simulation.params_parts(params)
    written = simulation._written_rows(params, parts, heat=False)
    assert L.O_CABIN not in written and L.O_CURRENT in written and L.O_R_FACTOR in written
    n = 50
    out = np.ones((L.N_OUTPUTS, n))
    sv = [0.0] * L.N_SUMMARY
    sv[L.S_TEMP_MIN], sv[L.S_TEMP_MAX] = 20.0, 30.0
    ambient = np.array([20.0])
    assert simulation._sound(out, written, ambient, sv, params, True)
    for k in written:
        for bad in (math.nan, math.inf, 1e150):
            spoiled = out.copy()
            spoiled[k, n // 2] = bad
            assert not simulation._sound(spoiled, written, ambient, sv, params, True), (k, bad)
    spoiled = out.copy()
    spoiled[L.O_CABIN] = math.nan
    assert simulation._sound(spoiled, written, ambient, sv, params, True)


def test_a_runaway_run_still_goes_through_the_guard():
    """A pack of 1 J/K with Euler steps: the loop's outputs blow up, the check sends the run
    through the guard, which ends it as a numerical failure before the first bad row."""
    off = ("battery.activation_energy_J_mol", "battery.cutoff_voltage_V",
           "battery.charge_power_limit_W", "battery.discharge_power_limit_W")  # fmt: skip
    p = load_params().with_values({**dict.fromkeys(off, 0.0), "thermal.heat_capacity_J_K": 1.0})
    with np.errstate(all="ignore"):
        result = simulate("sinusoid", p, integrator="euler", jit=True)
    assert result.status == "numerical_failure"
    assert np.isfinite(
        result.timeseries.drop(columns=["cabin_C"], errors="ignore").to_numpy()
    ).all()


@pytest.mark.parametrize("interval", [False, True])
@pytest.mark.parametrize("jit", [True, False])
def test_motion_rows_equal_step_motion(interval, jit):
    """The compiled motion rows are vehicle.step_motion's (the documented NumPy function) to
    the bit, on uneven steps, and on a drive of one and two samples."""
    from evtherm.vehicle import step_motion

    rng = np.random.default_rng(11)
    for n in (1, 2, 3, 500):
        t = np.cumsum(rng.uniform(0.05, 3.0, n))
        v = rng.uniform(0.0, 40.0, n)
        speed, accel = np.empty(n), np.empty(n)
        engine_compile.kernel("motion", jit)(t, v, interval, speed, accel)
        want_speed, want_accel = step_motion(t, v, interval)
        np.testing.assert_array_equal(speed, want_speed)
        np.testing.assert_array_equal(accel, want_accel)
    # and both against the conventions written out here
    t, v = np.array([0.0, 1.0, 3.0]), np.array([0.0, 2.0, 2.0])
    speed, accel = np.empty(3), np.empty(3)
    engine_compile.kernel("motion", jit)(t, v, interval, speed, accel)
    if interval:
        assert speed.tolist() == [1.0, 2.0, 2.0] and accel.tolist() == [2.0, 0.0, 0.0]
    else:
        assert speed.tolist() == [0.0, 2.0, 2.0] and accel.tolist() == [0.0, 2.0, 0.0]


@pytest.mark.parametrize("jit", [True, False])
def test_flag_spans_are_the_runs_of_a_code(jit):
    """The spans of consecutive flagged rows against itertools.groupby on random codes."""
    from itertools import groupby

    rng = np.random.default_rng(21)
    for n in (0, 1, 2, 7, 300):
        for p in (0.0, 0.2, 0.7, 1.0):
            codes = np.where(rng.random(n) < p, 2.0, rng.choice([0.0, 1.0], n))
            want, j = [], 0
            for value, group in groupby(codes.tolist()):
                size = len(list(group))
                if value == 2.0:
                    want.append((j, j + size - 1))
                j += size
            starts = np.full(3, -1, dtype=np.int64)
            ends = np.full(3, -1, dtype=np.int64)
            count = engine_compile.kernel("flag_spans", jit)(codes, 2.0, 3, starts, ends)
            assert count == len(want)
            shown = min(3, count)
            got = list(zip(starts[:shown].tolist(), ends[:shown].tolist(), strict=True))
            assert got == want[:3]


@pytest.mark.parametrize("jit", [True, False])
def test_limit_warnings_from_the_loops_sums_equal_those_from_the_rows(jit):
    """The warnings simulate() builds from the loop's sums (S_TRACE_MISS_S, S_REGEN_LIMITED_S)
    are those built from the limit rows alone, a code flagged only on the last row included."""
    rng = np.random.default_rng(8)
    for n in (1, 2, 5, 400):
        for last in (None, L.LIMIT_TRACE_MISS, L.LIMIT_REGEN):
            t = np.cumsum(rng.uniform(0.5, 2.0, n))
            codes = rng.choice(
                [L.LIMIT_NONE, L.LIMIT_TRACE_MISS, L.LIMIT_REGEN], n, p=[0.8, 0.1, 0.1]
            )
            codes = codes.astype(float)
            if last is not None:
                codes[:-1] = L.LIMIT_NONE
                codes[-1] = last
            sv = [0.0] * L.N_SUMMARY
            held = np.diff(t)  # row j acts until row j + 1
            sv[L.S_TRACE_MISS_S] = float(held[codes[:-1] == L.LIMIT_TRACE_MISS].sum())
            sv[L.S_REGEN_LIMITED_S] = float(held[codes[:-1] == L.LIMIT_REGEN].sum())
            soc = np.full(n, 50.0)
            a, b = [], []
            simulation._limit_warnings(t, codes, soc, sv, a, from_summary=True, compiled=jit)
            simulation._limit_warnings(t, codes.astype(np.int64), soc, sv, b, compiled=jit)
            assert a == b, (n, last)
            if last is not None:
                assert len(a) == 1


def test_run_options_do_not_leak_into_the_parameter_sets_vectors():
    """simulate() hands the loop the parameter set's kept vectors without a copy; the charge
    options that the loop reads among them copy them first, so a later run is unchanged."""
    params = load_params("nissan-leaf-2013")
    t = np.arange(0.0, 600.0)
    drive = Cycle(t, np.clip(14.0 + 10.0 * np.sin(t / 30.0), 0.0, None), name="wave")
    before = simulate(drive, params, jit=True).summary
    kept = L.pack_scalars(params)
    simulate(drive, params, jit=True, soc_target_pct=30.0, charge_voltage_max_V=390.0,
             charge_cutoff_current_A=2.0)  # fmt: skip
    np.testing.assert_array_equal(L.pack_scalars(params, copy=False), kept)
    assert simulate(drive, params, jit=True).summary == before

"""simulate()'s one-run path (session 7): the rows' motion computed inside the loop, the
loop's lean entry for a drive without channels, the channels read as ``x[j & mask]``, the
thread's scratch vectors, the vectorised zero test of a grade channel, and the warnings that
the summary shows need no pass over the rows. Each is held to what it replaces or to an
independent computation: vehicle.step_motion (the documented NumPy function), the loop with
every channel given, NumPy's count_nonzero, the summary recomputed from the kept time series
with NumPy, runs one after the other."""

from __future__ import annotations

import math
from concurrent.futures import ThreadPoolExecutor

import numpy as np
import pytest

from evtherm import Cycle, load_params, simulate, simulation
from evtherm.engine import compile as engine_compile
from evtherm.engine import layout as L
from evtherm.engine import loop
from evtherm.vehicle import step_motion


def _drive(n: int, seed: int = 3) -> tuple[np.ndarray, np.ndarray]:
    rng = np.random.default_rng(seed)
    t = np.cumsum(rng.uniform(0.2, 2.5, n))
    v = np.clip(rng.normal(12.0, 7.0, n), 0.0, None)
    return t, v


def _core_args(params, t, v, accel, *, ambient=None, aux=None):
    """engine.loop.run's arguments up to the outputs for a drive without channels (the
    parameter set's vectors)."""
    zero, one = np.zeros(1), np.ones(1)
    ambient = np.array([params.thermal.ambient_C]) if ambient is None else ambient
    aux = np.array([params.powertrain.aux_current_A]) if aux is None else aux
    return (
        t, v, accel, zero, one, zero, 0, zero, 0, zero, 0, aux, 0, ambient, 0,
        np.full(1, math.nan), 0, zero, False, one, 0, L.ocv_table(params),
        L.pack_scalars(params), L.pack_vehicle(params), 21.0, 90.0, L.INTEGRATOR_EXACT,
        L.ON_INFEASIBLE_STOP, True,
    )  # fmt: skip


def _outputs(n):
    """The outputs (rows, every row written, summary vector, run constants)."""
    return (
        np.full((L.N_OUTPUTS, n), np.nan),
        L.ROWS_EVERY,
        np.empty(L.N_SUMMARY),
        np.empty(L.N_CONSTANTS),
    )


def _same(a, b):
    """Bit for bit, NaN where NaN."""
    a, b = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
    return a.shape == b.shape and np.array_equal(a.view(np.int64), b.view(np.int64))


PARAMS = {
    "paper": lambda: load_params("paper-table2"),
    "default Leaf (responses)": lambda: load_params("nissan-leaf-2013"),
    "i3, cabin and heater loop": lambda: load_params("bmw-i3-60ah").with_values(
        {"hvac.enabled": 1.0}
    ),
}


@pytest.mark.parametrize("interval", [False, True])
@pytest.mark.parametrize("name", sorted(PARAMS))
@pytest.mark.parametrize("jit", [True, False])
def test_the_loops_own_motion_rows_are_step_motions(name, interval, jit):
    """The loop computing the rows' speed and acceleration itself (MOTION_PAPER/INTERVAL) gives
    every output row and the summary of the loop handed vehicle.step_motion's rows (motion
    left out: MOTION_ROWS, as the batch calls it)."""
    params = PARAMS[name]().with_values({"vehicle.interval_speed": float(interval)})
    version = loop.params_version(params) if jit else None
    kernel = engine_compile.kernel("run", jit, version=version)
    for n in (2, 3, 400):
        t, v = _drive(n)
        speed_row, accel = step_motion(t, v, interval)
        given = _outputs(n)
        kernel(*_core_args(params, t, speed_row, accel), *given)
        own = _outputs(n)
        motion = loop.MOTION_INTERVAL if interval else loop.MOTION_PAPER
        kernel(*_core_args(params, t, v, np.zeros(1)), *own, motion)
        assert _same(given[0], own[0]), (name, n)
        assert _same(given[2], own[2]), (name, n)


@pytest.mark.parametrize("name", sorted(PARAMS))
def test_the_lean_entry_is_the_loop_with_constant_channels(name):
    """run_plain (a drive without channels, 17 arguments) is the loop (engine.loop.run) with
    the constant channels written out, to the bit, in the version simulate() takes and the
    full one."""
    params = PARAMS[name]()
    t, v = _drive(600, seed=9)
    ambient, aux = np.array([3.5]), np.array([1.25])
    written = simulation._written_rows(params, simulation.params_parts(params), False)
    for version in {loop.params_version(params), (True, True, True)}:
        core = _outputs(t.size)
        engine_compile.kernel("run", True, version=version)(
            *_core_args(params, t, v, np.zeros(1), ambient=ambient, aux=aux), *core,
            loop.MOTION_PAPER,
        )  # fmt: skip
        plain = _outputs(t.size)
        got = engine_compile.kernel("run_plain", True, version=version)(
            t, v, loop.MOTION_PAPER, aux, ambient, L.ocv_table(params), L.pack_scalars(params),
            L.pack_vehicle(params), 21.0, 90.0, L.INTEGRATOR_EXACT, L.ON_INFEASIBLE_STOP, True,
            *plain, written,
        )  # fmt: skip
        assert _same(core[0], plain[0]) and _same(core[2], plain[2]), version
        # and the magnitude of the rows written, in the same call: the sum of their entries'
        # magnitudes (math.fsum; the compiled sum in any order, to 1e-12)
        rows, *_, total = got
        want = math.fsum(abs(float(x)) for k in written for x in plain[0][k, :rows])
        assert total == pytest.approx(want, rel=1e-12)
    # a NaN ambient spoils the temperature from the second row on: the total is NaN (the check
    # fails); no rows asked for: 0.0
    kernel = engine_compile.kernel("run_plain", True, version=loop.params_version(params))
    head = (t, v, loop.MOTION_PAPER, aux)
    tail = (L.ocv_table(params), L.pack_scalars(params), L.pack_vehicle(params), 21.0, 90.0,
            L.INTEGRATOR_EXACT, L.ON_INFEASIBLE_STOP, True)  # fmt: skip
    spoiled = _outputs(t.size)
    *_, total = kernel(*head, np.array([math.nan]), *tail, *spoiled, written)
    assert np.isnan(spoiled[0][L.O_TEMPERATURE][1:]).all() and math.isnan(total)
    assert kernel(*head, ambient, *tail, *_outputs(t.size), np.zeros(0, dtype=np.int64))[-1] == 0


@pytest.mark.parametrize("jit", [True, False])
def test_a_stride_other_than_0_or_1_is_refused(jit):
    """The channels are read as x[j & mask]: a stride of 2 would read the wrong rows, so the
    loop refuses it instead."""
    params = load_params("paper-table2")
    t, v = _drive(10)
    args = list(_core_args(params, t, v, np.zeros(1)))
    args[12] = 2  # aux_stride
    args[11] = np.full(2 * t.size, 1.0)
    with pytest.raises(ValueError, match="stride"):
        engine_compile.kernel("run", jit)(*args, *_outputs(t.size), loop.MOTION_PAPER)


@pytest.mark.parametrize("jit", [True, False])
def test_all_zero_is_count_nonzero(jit):
    all_zero = engine_compile.kernel("all_zero", jit)
    rng = np.random.default_rng(4)
    tiny = np.nextafter(0.0, 1.0)  # the smallest subnormal: not 0
    for n in (0, 1, 2, 7, 1370):
        base = np.zeros(n)
        assert all_zero(base) is (not np.count_nonzero(base)) or bool(all_zero(base)) is True
        assert bool(all_zero(base)) is True
        if n == 0:
            continue
        for bad in (-0.0, tiny, -tiny, 1e-300, 1.0, -2.5, 1e308, math.inf, -math.inf, math.nan):
            x = base.copy()
            x[rng.integers(n)] = bad
            assert bool(all_zero(x)) is (not np.count_nonzero(x)), (n, bad)
        # magnitudes that overflow their sum are not zero either
        x = np.full(n, 1e308)
        assert bool(all_zero(x)) is False


def _kept_summary(ts) -> dict:
    """The summary entries of a run recomputed with NumPy from its time series."""
    t = ts["time_s"].to_numpy()
    i = ts["current_A"].to_numpy()
    temp = ts["temperature_C"].to_numpy()
    return {
        "duration_s": t[-1] - t[0],
        "distance_km": ts["distance_km"].to_numpy()[-1],
        "charge_Ah": ts["charge_Ah"].to_numpy()[-1],
        "energy_kWh": ts["energy_Wh"].to_numpy()[-1] / 1000.0,
        "soc_final_pct": ts["soc_pct"].to_numpy()[-1],
        "temperature_final_C": temp[-1],
        "temperature_max_C": temp.max(),
        "temperature_min_C": temp.min(),
        "current_max_A": i.max(),
        "current_min_A": i.min(),
        "current_rms_A": math.sqrt(float(np.mean(i * i))),
    }


@pytest.mark.parametrize("interval", [False, True])
def test_a_guard_cut_summarises_the_rows_it_keeps(interval):
    """A runaway pack (4.5 J/K, Euler): the guard cuts the run before its first bad row and the
    summary is that of the rows kept, in either speed convention (the interval's takes the
    last kept row's acceleration from the sample after it)."""
    off = ("battery.activation_energy_J_mol", "battery.cutoff_voltage_V",
           "battery.charge_power_limit_W", "battery.discharge_power_limit_W")  # fmt: skip
    p = load_params().with_values(
        {**dict.fromkeys(off, 0.0), "thermal.heat_capacity_J_K": 4.5,
         "vehicle.interval_speed": float(interval)}
    )  # fmt: skip
    t = np.arange(0.0, 60.0)
    drive = Cycle(t, 10.0 + 8.0 * np.sin(t / 3.0), name="wave")
    with np.errstate(all="ignore"):
        # compiled: plain Python raises on the overflow (jit="auto" reruns it compiled)
        result = simulate(drive, p, integrator="euler", jit=True)
    assert result.status == "numerical_failure"
    ts = result.timeseries
    assert 3 < len(ts) < len(t)
    want = _kept_summary(ts)
    for key, value in want.items():
        assert result.summary[key] == pytest.approx(value, rel=1e-12, abs=1e-12), key
    # the acceleration column is the convention's on the whole drive, cut to the rows kept
    _, accel = step_motion(t, drive.speed_mps, interval)
    np.testing.assert_array_equal(ts["accel_mps2"].to_numpy(), accel[: len(ts)])


#: Every response to temperature and load of issue 11 off (the paper's model on the Leaf).
RESPONSES_OFF = {
    "battery.activation_energy_J_mol": 0.0, "battery.ocv_temperature_shift": 0.0,
    "battery.resistance_soc_factor": None, "battery.cutoff_voltage_V": 0.0,
    "battery.charge_power_limit_W": 0.0, "battery.discharge_power_limit_W": 0.0,
    "powertrain.loss_noload_W": 0.0, "powertrain.loss_linear": 0.0,
    "powertrain.loss_quadratic_per_W": 0.0, "powertrain.accessory_power_W": 0.0,
    "vehicle.air_density_from_ambient": 0.0,
}  # fmt: skip


def test_soc_above_100_is_named_without_the_responses():
    """Without the responses (no BMS limit rows) regeneration into a full pack still gives
    the 'SOC rises above 100 %' warning, found from the summary's maximum alone."""
    p = load_params("nissan-leaf-2013").with_values({**RESPONSES_OFF, "battery.capacity_Ah": 2.0})
    assert not simulation.params_parts(p)["responsive"]
    t = np.arange(0.0, 120.0)
    downhill = Cycle(t, np.full(t.size, 20.0), name="downhill", grade=np.full(t.size, -0.06))
    result = simulate(downhill, p, soc0_pct=99.0)
    assert result.status == "complete"
    assert result.summary["soc_final_pct"] > 100.0
    assert any(w.startswith("SOC rises above 100 %") for w in result.warnings)
    flat = simulate(Cycle(t, np.full(t.size, 20.0), name="flat"), p, soc0_pct=99.0)
    assert not any("above 100" in w for w in flat.warnings)


def test_runs_in_threads_equal_runs_one_after_the_other():
    """The loop runs without the GIL and simulate() keeps its summary and constants vectors
    per thread: runs in two threads at once give the summaries of runs made in turn."""
    sets = [load_params("nissan-leaf-2013"), load_params("paper-table2"),
            load_params("bmw-i3-60ah")]  # fmt: skip
    t = np.arange(0.0, 4000.0)
    drives = [Cycle(t, 12.0 + 9.0 * np.sin(t / k), name=f"w{k}") for k in (17.0, 41.0, 90.0)]
    pairs = [(d, p) for d in drives for p in sets] * 4
    alone = [simulate(d, p, jit=True).summary for d, p in pairs]
    with ThreadPoolExecutor(2) as pool:
        together = list(pool.map(lambda dp: simulate(dp[0], dp[1], jit=True).summary, pairs))
    assert together == alone


def test_a_drive_from_read_only_arrays_runs_the_loop_already_compiled():
    """pandas' copy-on-write hands out read-only arrays (``df["t"].to_numpy()``), which numba
    types apart from writeable ones: a Cycle keeps writeable copies of such time and speed
    arrays (the caller's left as they are), so that a measured drive runs the loop compiled for
    the others instead of compiling it again (10-20 s), with the same results."""
    pd = pytest.importorskip("pandas")
    params = load_params("nissan-leaf-2013")
    t = np.arange(0.0, 400.0)
    frame = pd.DataFrame({"t": t, "v": np.clip(14.0 * np.sin(t / 40.0), 0.0, None)})
    ro_t, ro_v = frame["t"].to_numpy(), frame["v"].to_numpy()
    ro_t.flags.writeable = False  # as copy-on-write hands them out (pandas >= 3 does already)
    ro_v.flags.writeable = False
    want = simulate(Cycle(ro_t.copy(), ro_v.copy(), name="w"), params, jit=True).summary
    kernel = engine_compile.kernel("run_plain", True, version=loop.params_version(params))
    compiled = len(kernel.overloads)
    cyc = Cycle(ro_t, ro_v, name="w")
    assert cyc.time_s.flags.writeable and cyc.speed_mps.flags.writeable
    assert not (ro_t.flags.writeable or ro_v.flags.writeable)
    got = simulate(cyc, params, jit=True).summary
    assert len(kernel.overloads) == compiled
    assert got["energy_kWh"] == want["energy_kWh"]
    assert got["temperature_final_C"] == want["temperature_final_C"]


def test_drives_with_a_grade_or_a_wind_share_one_compiled_loop():
    """The grade's and the wind's channels are handed to the loop as new writeable arrays (a
    broadcast of a full channel is a read-only view, which numba types apart): a drive with a
    grade and one with a wind run the same compiled loop."""
    params = load_params("nissan-leaf-2013")
    t = np.arange(0.0, 300.0)
    v = np.clip(12.0 * np.sin(t / 30.0), 0.0, None)
    simulate(Cycle(t, v, grade=np.full(t.size, 0.01)), params, jit=True)
    kernel = engine_compile.kernel("run", True, version=loop.params_version(params))
    compiled = len(kernel.overloads)
    simulate(Cycle(t, v, wind_mps=np.full(t.size, 3.0)), params, jit=True)
    simulate(Cycle(t, v, grade=np.full(t.size, -0.02), wind_mps=np.ones(t.size)), params, jit=True)
    assert len(kernel.overloads) == compiled

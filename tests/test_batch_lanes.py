"""The lock-step batch kernel (runs in SIMD lanes) against the per-run kernel, to the last bit.

``layout="lanes"`` (the default of :func:`evtherm.batch.simulate_batch`) advances blocks of
``core.LANES`` runs of one drive together with branch-free selects; ``layout="runs"`` runs
:func:`evtherm.core._loop` once per run. Both must give identical numbers (the lanes kernel
repeats the loop's arithmetic operation for operation), including the rare paths: runs that
stop early, infeasible demands (stopped, or clipped), BTMS switching, voltage tables, and a
step with ``|eta*dt|`` beyond the series of the exact step.

The per-run kernel is compiled for these tests alone (about 45 s of CPU on a cold cache), so
the to-the-bit comparisons run in the deep profile (``EVTHERM_DEEP=1``); the default run holds
the lanes to :func:`evtherm.simulate` (the one-run kernel, compiled for the rest of the suite
anyway) on the same rare paths, to 1e-12.
"""

from __future__ import annotations

import numpy as np
import pytest

from evtherm import engine as core
from evtherm import simulate, simulate_batch
from evtherm.batch import _run, pack_drives, pack_params
from evtherm.cycles import Cycle, constant_speed, segments, sinusoid
from test_batch import TABLE, base_params, hilly

RESPONSES = {
    "battery.voltage_curve": TABLE,
    "battery.resistance_ohm": 0.12,
    "battery.activation_energy_J_mol": 35000.0,
    "battery.ocv_temperature_shift": 1.0,
    "battery.cutoff_voltage_V": 318.0,
    "battery.resistance_soc_factor": {
        "soc_pct": [5.0, 30.0, 70.0, 90.0, 100.0],
        "factor": [1.5, 1.1, 0.95, 1.05, 1.3],
    },
    "battery.charge_power_limit_W": 20000.0,
    "battery.discharge_power_limit_W": 45000.0,
    "powertrain.loss_noload_W": 250.0,
    "powertrain.loss_linear": 0.02,
    "powertrain.loss_quadratic_per_W": 1e-6,
    "powertrain.accessory_power_W": 400.0,
    "vehicle.air_density_from_ambient": 1.0,
    "vehicle.elevation_m": 800.0,
}


def mixed_sets():
    leaf = base_params()
    return [
        leaf,
        leaf.replace(**{"battery.voltage_curve": TABLE, "battery.resistance_ohm": 0.1}),
        leaf.replace(**{"battery.resistance_ohm": 2.5}),  # infeasible at high speed
        leaf.replace(
            **{
                "btms.heating_setpoint_C": 10.0,
                "btms.heating_power_W": 5000.0,
                "thermal.conductance_W_K": 120.0,
                "thermal.ambient_C": -5.0,
            }
        ),
        leaf.replace(
            **{
                "vehicle.road_load_A_N": 130.0,
                "vehicle.road_load_B_N_per_mps": 1.5,
                "vehicle.road_load_C_N_per_mps2": 0.4,
            }
        ),
        # the responses to temperature and load (issue 11), all on, with a voltage table and a
        # cut-off some runs reach, power limits that act on the hills and the fast launch
        leaf.replace(**RESPONSES),
        leaf.replace(
            **RESPONSES,
            **{
                "vehicle.road_load_A_N": 130.0,
                "vehicle.road_load_B_N_per_mps": 1.5,
                "vehicle.road_load_C_N_per_mps2": 0.4,
                "btms.heating_setpoint_C": 10.0,
                "btms.heating_power_W": 3000.0,
                "thermal.ambient_C": -5.0,
            },
        ),  # fmt: skip
    ]


def mixed_params():
    sets = mixed_sets()
    packed = pack_params(sets).take(np.arange(150) % len(sets))  # more runs than LANES
    rng = np.random.default_rng(3)
    packed.scalars[:, core.P_UA] *= rng.uniform(0.5, 2.0, len(packed))
    packed.vehicle[:, core.V_MASS_KG] += rng.normal(0.0, 40.0, len(packed))
    return packed


def mixed_drives():
    fast = segments([(0, 130, 25), (130, 130, 600)], name="fast")
    return pack_drives([sinusoid(duration_s=900.0), hilly(), fast, constant_speed(100.0, 20000.0)])


def assert_identical(a, b):
    np.testing.assert_array_equal(a.raw_summary, b.raw_summary)
    if a.histories is not None:
        for name in a.histories:
            np.testing.assert_array_equal(a.histories[name], b.histories[name], err_msg=name)


@pytest.mark.deep
@pytest.mark.parametrize("integrator", ["exact", "euler"])
@pytest.mark.parametrize("on_infeasible", ["stop", "clip"])
def test_lanes_equal_runs_to_the_bit(integrator, on_infeasible):
    packed, drives = mixed_params(), mixed_drives()
    soc0 = np.where(np.arange(len(packed)) % 3 == 0, 9.0, 90.0)  # some reach the floor
    options = dict(integrator=integrator, on_infeasible=on_infeasible, soc0_pct=soc0)
    lanes = _run(packed, drives, layout="lanes", **options)
    runs = _run(packed, drives, layout="runs", **options)
    assert_identical(lanes, runs)
    status = set(lanes.summary["status"])
    assert "soc-floor" in status
    assert ("infeasible" in status) == (on_infeasible == "stop")
    assert "voltage-cutoff" in status
    assert (lanes.summary["trace_miss_s"] > 0).any()
    assert (lanes.summary["regen_limited_s"] > 0).any()


@pytest.mark.deep
def test_lanes_full_histories_and_floor_without_stop():
    # one full block and a partial one (not 150 runs on a 20000 s drive: the two full
    # histories of that took 2.3 GB); every run still passes the floor on the long drive
    packed = mixed_params().take(np.arange(core.LANES + 6))
    fast = segments([(0, 130, 25), (130, 130, 600)], name="fast")
    drives = pack_drives([sinusoid(duration_s=900.0), hilly(), fast, constant_speed(100.0, 3000.0)])
    options = dict(outputs="full", soc0_pct=12.0, stop_at_floor=False)
    lanes = _run(packed, drives, layout="lanes", **options)
    assert_identical(lanes, _run(packed, drives, layout="runs", **options))
    drive_names = lanes.summary.index.get_level_values("drive")
    long_runs = np.flatnonzero(drive_names == "constant-100kmh")
    assert long_runs.size == len(packed)
    for r in long_runs[:: max(1, long_runs.size // 8)]:
        soc = lanes.timeseries(int(r))["soc_pct"].to_numpy()
        assert soc[-1] < 0.0 < soc[0]  # ran on past the floor


@pytest.mark.deep
def test_lanes_large_eta_dt_takes_expm1():
    """Ten-minute samples and a strong conductance: |eta*dt| > 0.05, the expm1 branch."""
    t = np.arange(0.0, 6 * 3600.0, 600.0)
    cyc = Cycle(t, 10.0 + 5.0 * np.sin(t / 3000.0), name="sparse")
    params = base_params().replace(
        **{"thermal.conductance_W_K": 400.0, "thermal.heat_capacity_J_K": 400000.0}
    )
    eta_dt = 400.0 / 400000.0 * 600.0
    assert eta_dt > core.PHI_SERIES_LIMIT
    packed = pack_params([params]).take(np.zeros(70, dtype=np.int64))
    packed.scalars[:, core.P_UA] = np.linspace(50.0, 400.0, 70)
    lanes = _run(packed, pack_drives([cyc]), layout="lanes", outputs="full", t0_C=35.0)
    runs = _run(packed, pack_drives([cyc]), layout="runs", outputs="full", t0_C=35.0)
    assert_identical(lanes, runs)
    expected = simulate(cyc, params, t0_C=35.0).timeseries["temperature_C"]
    np.testing.assert_allclose(lanes.timeseries(69)["temperature_C"], expected, rtol=1e-12)


@pytest.mark.deep
def test_lanes_drive_from_current():
    t = np.arange(0.0, 900.0)
    cyc = Cycle(
        t,
        np.full(t.size, 15.0),
        name="measured",
        current_A=40.0 + 30.0 * np.sin(t / 50.0),
        ambient_C=18.0 + 0.01 * t,
    )
    packed = pack_params([base_params()]).take(np.zeros(65, dtype=np.int64))
    packed.scalars[:, core.P_C_THERM] = np.linspace(1e5, 3e5, 65)
    drives = pack_drives([cyc])
    assert_identical(
        _run(packed, drives, layout="lanes", drive_from="current", outputs="full"),
        _run(packed, drives, layout="runs", drive_from="current", outputs="full"),
    )


# -- the default run: the lanes against simulate on the same rare paths -----------------------
def _simulate_summaries_agree(result, sets, drives, soc0, **options):
    seen = {}
    for r, (k, d) in enumerate(zip(result.run_param, result.run_drive, strict=True)):
        key = (k % len(sets), soc0[k], d)
        if key in seen:
            continue
        seen[key] = True
        run = simulate(drives[d], sets[key[0]], soc0_pct=soc0[k], **options)
        expected = run.summary
        row = result.summary.iloc[r]
        assert row["rows"] == len(run.timeseries), key
        for name in ("status", "soc_final_pct", "temperature_final_C", "energy_kWh",
                     "charge_Ah", "trace_miss_s", "regen_limited_s", "current_max_A"):  # fmt: skip
            got, want = row[name], expected[name]
            if isinstance(want, str):
                assert got == want, (key, name)
            else:
                assert float(got) == pytest.approx(want, rel=1e-12, abs=1e-12), (key, name)
    return len(seen)


@pytest.mark.parametrize(("integrator", "on_infeasible"), [("exact", "stop"), ("euler", "clip")])
def test_lanes_equal_simulate_on_stops_limits_and_floors(integrator, on_infeasible):
    sets = mixed_sets()
    fast = segments([(0, 130, 25), (130, 130, 600)], name="fast")
    drives = [sinusoid(duration_s=900.0), hilly(), fast, constant_speed(100.0, 20000.0)]
    plist = [sets[r % len(sets)] for r in range(70)]  # more runs than LANES
    soc0 = [9.0 if r % 3 == 0 else 90.0 for r in range(70)]  # some reach the floor
    options = dict(integrator=integrator, on_infeasible=on_infeasible)
    result = simulate_batch(drives, plist, soc0_pct=soc0, **options)
    status = set(result.summary["status"])
    assert "soc-floor" in status and "voltage-cutoff" in status
    assert ("infeasible" in status) == (on_infeasible == "stop")
    assert (result.summary["trace_miss_s"] > 0).any()
    assert (result.summary["regen_limited_s"] > 0).any()
    assert _simulate_summaries_agree(result, sets, drives, soc0, **options) == 2 * 7 * 4


def test_lanes_histories_equal_simulate_past_the_floor_with_expm1_and_measured_current():
    # a floor passed without stopping (long drive), |eta*dt| beyond the series (ten-minute
    # samples), a measured current: histories of the lanes against simulate
    sets = mixed_sets()
    t = np.arange(0.0, 6 * 3600.0, 600.0)
    sparse = Cycle(t, 10.0 + 5.0 * np.sin(t / 3000.0), name="sparse")
    strong = base_params().replace(
        **{"thermal.conductance_W_K": 400.0, "thermal.heat_capacity_J_K": 400000.0}
    )
    assert 400.0 / 400000.0 * 600.0 > core.PHI_SERIES_LIMIT
    plist = [*(sets[r % len(sets)] for r in range(66)), strong]
    drives = [hilly(), constant_speed(100.0, 3000.0), sparse]
    result = simulate_batch(drives, plist, outputs="full", soc0_pct=12.0, stop_at_floor=False)
    for r, (k, d) in enumerate(zip(result.run_param, result.run_drive, strict=True)):
        if k not in (0, 2, 3, 5, 6, 66):
            continue
        ts = simulate(drives[d], plist[k], soc0_pct=12.0, stop_at_floor=False).timeseries
        got = result.timeseries(r)
        for column in ("current_A", "voltage_V", "temperature_C", "soc_pct", "energy_Wh"):
            np.testing.assert_allclose(got[column], ts[column], rtol=1e-12, atol=1e-12,
                                       err_msg=f"{column} run {r}")  # fmt: skip
    long_runs = np.flatnonzero(result.summary.index.get_level_values("drive") == "constant-100kmh")
    soc = result.timeseries(int(long_runs[0]))["soc_pct"].to_numpy()
    assert soc[-1] < 0.0 < soc[0]  # ran on past the floor
    t = np.arange(0.0, 900.0)
    measured = Cycle(
        t,
        np.full(t.size, 15.0),
        name="measured",
        current_A=40.0 + 30.0 * np.sin(t / 50.0),
        ambient_C=18.0 + 0.01 * t,
    )
    plist = [base_params().replace(**{"thermal.heat_capacity_J_K": c})
             for c in np.linspace(1e5, 3e5, 65)]  # fmt: skip
    result = simulate_batch([measured], plist, drive_from="current", outputs="full")
    for k in (0, 32, 64):
        want = simulate(measured, plist[k], drive_from="current").timeseries["temperature_C"]
        np.testing.assert_allclose(result.timeseries(k)["temperature_C"], want, rtol=1e-12)


# -- the cabin and the pack's heat paths in the lanes (issue 12) ------------------------------
CABIN = {
    "hvac.enabled": 1.0,
    "hvac.setpoint_C": 21.0,
    "hvac.cabin_heat_capacity_J_K": 110000.0,
    "hvac.cabin_conductance_W_K": 90.0,
    "hvac.solar_gain_W": 120.0,
    "hvac.internal_gain_W": 100.0,
    "hvac.control_time_constant_s": 240.0,
    "hvac.heater_max_W": 5500.0,
    "hvac.ac_max_W": 4000.0,
    "hvac.ac_cop_at_25C": 2.6,
    "hvac.ac_cop_per_K": -0.04,
    "hvac.heater_to_pack_fraction": 0.15,
}


def cabin_sets():
    """Cabins on and off, in the cold and the heat, with the BTMS thermostat driving the pack's
    paths (heating from the heater loop, the chiller), every issue-11 response, the road-load
    form, a preconditioned cabin, and a small cabin whose ``|eta dt|`` needs ``expm1``."""
    leaf = base_params()
    cold = {"thermal.ambient_C": -12.0, "thermal.conductance_W_K": 60.0}
    hot = {"thermal.ambient_C": 36.0, "thermal.conductance_W_K": 60.0}
    chiller = {"btms.cooling_setpoint_C": 30.0, "btms.cooling_power_W": 1500.0}
    heating = {"btms.heating_setpoint_C": 5.0, "btms.heating_power_W": 3000.0}
    small = {"hvac.cabin_heat_capacity_J_K": 2500.0, "hvac.cabin_conductance_W_K": 200.0,
             "hvac.control_time_constant_s": 30.0}  # fmt: skip
    road = {"vehicle.road_load_A_N": 130.0, "vehicle.road_load_B_N_per_mps": 1.5,
            "vehicle.road_load_C_N_per_mps2": 0.4}  # fmt: skip
    heat_pump = {"hvac.heater_cop_at_0C": 2.2, "hvac.heater_cop_per_K": 0.05}
    sets = [
        {},  # cabin off, in the same blocks
        {**CABIN, **cold},
        {**CABIN, **cold, **heating, **heat_pump},
        {**CABIN, **hot, **chiller, "hvac.cabin_initial_C": 22.0},
        {**RESPONSES, **CABIN, **hot, **chiller},
        {**RESPONSES, **cold, **heating},  # cabin off, every response
        {**RESPONSES, **CABIN, **cold, **heating, **road},
        {**CABIN, **cold, **small},
    ]
    return [leaf.with_values(values) for values in sets]


def cabin_drives():
    t = np.arange(0.0, 1200.0)
    warming = Cycle(
        t,
        np.clip(14.0 + 10.0 * np.sin(t / 70.0), 0.0, None),
        name="warming",
        ambient_C=-4.0 + 0.02 * t,  # a channel: the cabin soaks at its first value
    )
    fast = segments([(0, 130, 25), (130, 130, 600)], name="fast")
    return [hilly(), warming, fast, constant_speed(100.0, 20000.0)]


def test_cabin_sets_fill_their_paths():
    """The sets above do what they are for (in simulate): heater, A/C, chiller, expm1."""
    sets, drives = cabin_sets(), cabin_drives()
    cold = simulate(drives[0], sets[2]).timeseries
    assert (cold["hvac_heat_W"] > 0).all() and (cold["heat_to_pack_W"] > 0).all()
    assert (cold["heat_btms_W"] > 0).any()  # the pack's heating thermostat switches on
    hot = simulate(drives[2], sets[4], t0_C=33.0).timeseries
    assert (hot["hvac_heat_W"] < 0).any() and (hot["heat_btms_W"] < 0).any()  # A/C, chiller
    eta_dt = 200.0 / 2500.0 * 1.0
    assert eta_dt > core.PHI_SERIES_LIMIT


@pytest.mark.parametrize(("integrator", "on_infeasible"), [("exact", "stop"), ("euler", "clip")])
def test_lanes_with_cabins_equal_simulate(integrator, on_infeasible):
    sets, drives = cabin_sets(), cabin_drives()
    plist = [sets[r % len(sets)] for r in range(72)]  # more runs than LANES, mixed blocks
    soc0 = [9.0 if r % 3 == 0 else 90.0 for r in range(72)]  # some reach the floor
    t0 = [33.0 if r % 2 else 5.0 for r in range(72)]
    options = dict(integrator=integrator, on_infeasible=on_infeasible)
    result = simulate_batch(drives, plist, soc0_pct=soc0, t0_C=t0, **options)  # in lanes
    summary = result.summary
    status = set(summary["status"])
    assert "soc-floor" in status and "voltage-cutoff" in status
    cabin_on = np.array([bool(plist[k].get("hvac.enabled")) for k in result.run_param])
    assert (summary["hvac_energy_kWh"].to_numpy()[~cabin_on] == 0.0).all()
    assert (summary["hvac_energy_kWh"].to_numpy()[cabin_on & (summary["rows"] > 1)] > 0).all()
    assert np.isnan(summary["cabin_final_C"].to_numpy(dtype=float)[~cabin_on]).all()
    seen = set()
    for r, (k, d) in enumerate(zip(result.run_param, result.run_drive, strict=True)):
        key = (k % len(sets), soc0[k], t0[k], d)
        if key in seen:
            continue
        seen.add(key)
        run = simulate(drives[d], plist[k], soc0_pct=soc0[k], t0_C=t0[k], **options)
        want, got = run.summary, summary.iloc[r]
        assert got["rows"] == len(run.timeseries), key
        for name in ("status", "soc_final_pct", "temperature_final_C", "energy_kWh", "charge_Ah",
                     "hvac_energy_kWh", "btms_energy_kWh", "cabin_final_C", "trace_miss_s",
                     "current_max_A"):  # fmt: skip
            if want[name] is None:
                assert np.isnan(float(got[name])), (key, name)
            elif isinstance(want[name], str):
                assert got[name] == want[name], (key, name)
            else:
                assert float(got[name]) == pytest.approx(want[name], rel=1e-12, abs=1e-12), (
                    key, name)  # fmt: skip
    assert len(seen) == 16 * len(drives)  # (set, soc0 9 or 90 %); t0 follows the set


@pytest.mark.deep
def test_lanes_cabin_histories_equal_simulate():
    # deep: the lock-step cabin version with histories is one more compile (about 40 s of
    # CPU); test_lanes_histories_through_their_buffer_equal_runs_to_the_bit holds a cabin
    # version with histories to the per-run kernel in the default run
    sets, drives = cabin_sets(), cabin_drives()[:3]
    plist = [sets[r % len(sets)] for r in range(66)]
    result = _run(pack_params(plist), pack_drives(drives), outputs="full", layout="lanes",
                  t0_C=20.0)  # fmt: skip
    for r, (k, d) in enumerate(zip(result.run_param, result.run_drive, strict=True)):
        if k not in (0, 2, 3, 4, 7):
            continue
        ts = simulate(drives[d], plist[k], t0_C=20.0).timeseries
        got = result.timeseries(r)
        for column in ("current_A", "temperature_C", "soc_pct", "energy_Wh", "cabin_C",
                       "hvac_power_W", "hvac_heat_W", "heat_to_pack_W", "heat_btms_W"):  # fmt: skip
            if column not in ts:  # no cabin_C column with the cabin off
                assert not plist[k].get("hvac.enabled") and column == "cabin_C"
                assert np.isnan(got[column]).all()
                continue
            np.testing.assert_allclose(got[column], ts[column], rtol=1e-12, atol=1e-9,
                                       err_msg=f"{column} run {r}")  # fmt: skip


@pytest.mark.deep
@pytest.mark.parametrize("integrator", ["exact", "euler"])
def test_lanes_with_cabins_equal_runs_to_the_bit(integrator):
    sets = cabin_sets()
    packed = pack_params(sets).take(np.arange(150) % len(sets))
    drives = pack_drives(cabin_drives())
    soc0 = np.where(np.arange(len(packed)) % 3 == 0, 9.0, 90.0)
    options = dict(integrator=integrator, soc0_pct=soc0)
    assert_identical(_run(packed, drives, layout="lanes", **options),
                     _run(packed, drives, layout="runs", **options))  # fmt: skip
    short = pack_params(sets).take(np.arange(core.LANES + 6) % len(sets))
    drives = pack_drives(cabin_drives()[:3])
    options = dict(integrator=integrator, soc0_pct=soc0[: len(short)], outputs="full")
    assert_identical(_run(short, drives, layout="lanes", **options),
                     _run(short, drives, layout="runs", **options))  # fmt: skip


def test_lanes_histories_through_their_buffer_equal_runs_to_the_bit():
    """A history-writing block buffers its rows for ``HISTORY_CHUNK`` steps and copies them to
    the runs' rows (``engine.lanes.flush_rows``): on a drive of more than two buffers, runs that
    stop at the SOC floor in the first, the second and the third buffer and one that finishes,
    in a full block and a part-filled one, the histories equal the per-run kernel's to the bit
    (the NaN after each run's end included). The i3 preset with its cabin and heater loop: the
    lock-step version the cabin tests compile anyway."""
    from evtherm import load_params
    from evtherm.engine import lanes

    chunk = lanes.HISTORY_CHUNK
    t = np.arange(0.0, 2.6 * chunk)
    cyc = Cycle(t, 18.0 + 8.0 * np.sin(t / 90.0), name="long")
    i3 = load_params("bmw-i3-60ah").with_values({"hvac.enabled": 1.0})
    n = core.LANES + 5
    packed, drives = pack_params([i3]).take(np.zeros(n, dtype=np.int64)), pack_drives([cyc])
    options = dict(outputs="full", soc0_pct=np.linspace(1.0, 40.0, n), t0_C=5.0, ambient_C=-5.0)
    result = _run(packed, drives, layout="lanes", **options)
    assert_identical(result, _run(packed, drives, layout="runs", **options))
    rows = result.rows
    assert (rows < chunk).any() and ((rows > chunk) & (rows < 2 * chunk)).any()
    assert ((rows > 2 * chunk) & (rows < t.size)).any() and (rows == t.size).any()
    assert np.isnan(result.histories["cabin_C"][0, rows[0] :]).all()
    assert np.isfinite(result.histories["heater_loop_C"][-1]).all()


def test_lanes_histories_take_each_drive_s_distance_row():
    """The lanes leave the distance row, the same for every run of a drive, to the batch
    (``engine.arrays.distance_rows``): with sets in both motion conventions (the drives laid out
    twice) on two drives, and for one drive that every run finishes (a read-only broadcast),
    the histories equal the per-run kernel's to the bit."""
    from evtherm import load_params

    i3 = load_params("bmw-i3-60ah").with_values({"hvac.enabled": 1.0})
    conventions = [i3.with_values({"vehicle.interval_speed": float(k % 2)}) for k in range(20)]
    drives = pack_drives([hilly(), sinusoid(duration_s=900.0)])
    options = dict(outputs="full", t0_C=5.0, ambient_C=-5.0)
    packed = pack_params(conventions)
    lanes = _run(packed, drives, layout="lanes", **options)
    assert_identical(lanes, _run(packed, drives, layout="runs", **options))
    first, second = lanes.histories["distance_km"][0], lanes.histories["distance_km"][1]
    assert first[-1] != second[-1]  # the two conventions' rows differ
    drive = sinusoid(duration_s=900.0)
    one = pack_drives([drive])
    masses = pack_params([i3.with_values({"vehicle.mass_kg": 1300.0 + 10 * k}) for k in range(20)])
    lanes = _run(masses, one, layout="lanes", **options)
    assert (lanes.rows == len(drive)).all()
    assert lanes.histories["distance_km"].strides[0] == 0  # one row for every run
    assert_identical(lanes, _run(masses, one, layout="runs", **options))


@pytest.mark.parametrize("jit", [False, True])
def test_lanes_take_the_limits_for_a_block_when_one_lane_needs_them(jit):
    """A block skips the BMS limits' roots at a step only when every active lane is within
    them (``step.within_limits``), in plain Python and compiled: one lane with a binding
    charge limit among lanes without limits must still be cut, in any lane of its block (a
    middle lane, the last lane, lane 0 of a part-filled block), while its neighbours and the
    standing-still rows take the skip."""
    leaf = base_params()
    limited = leaf.replace(**{**RESPONSES, "battery.charge_power_limit_W": 6000.0})
    free = leaf.replace(
        **{**RESPONSES, "battery.charge_power_limit_W": 0.0, "battery.discharge_power_limit_W": 0.0}
    )
    sets = [free, limited]
    # hard braking from 100 km/h (regen well above 6 kW), standing still in between
    drive = segments(
        [(0, 100, 15), (100, 0, 8), (0, 0, 20), (0, 70, 10), (70, 0, 5), (0, 0, 10)], name="stops"
    )
    lanes = core.LANES
    n_runs = 2 * lanes + lanes // 4  # two full blocks and a part-filled one
    which = np.zeros(n_runs, dtype=np.int64)
    # a middle lane of block 0, the last lane of block 1, lane 0 of block 2
    which[[lanes // 2 + 5, 2 * lanes - 1, 2 * lanes]] = 1
    packed = pack_params(sets).take(which)
    result = _run(
        packed, pack_drives([drive]), layout="lanes", outputs="summary", soc0_pct=80.0, jit=jit
    )
    summary = result.summary
    regen = summary["regen_limited_s"].to_numpy()
    assert (regen[which == 1] > 0).all() and (regen[which == 0] == 0).all()
    for k, params in enumerate(sets):
        expected = simulate(drive, params, soc0_pct=80.0).summary
        for name in ("soc_final_pct", "temperature_final_C", "energy_kWh", "charge_Ah",
                     "regen_limited_s", "current_min_A", "current_max_A"):  # fmt: skip
            got = summary[name].to_numpy()[which == k]
            np.testing.assert_allclose(got, expected[name], rtol=1e-12, atol=1e-12, err_msg=name)


@pytest.mark.parametrize("jit", [False, True])
def test_lanes_follow_a_changing_ambient_and_elevation(jit):
    """The lanes compute the ambient's terms of the row (air density, drag, rolling in the
    cold: ``step.ambient_terms``) when the drive's ambient or elevation changes, not every
    step: a drive whose ambient steps and whose elevation climbs must give simulate()'s
    summaries, for runs on the drive's ambient and runs with their own."""
    leaf = base_params()
    sets = [
        leaf.replace(**{**RESPONSES, "vehicle.rolling_resistance_per_K": 0.01}),
        leaf.replace(**{**RESPONSES, "vehicle.road_load_A_N": 130.0,
                        "vehicle.road_load_B_N_per_mps": 1.5,
                        "vehicle.road_load_C_N_per_mps2": 0.4}),
    ]  # fmt: skip
    base = segments([(0, 90, 20), (90, 90, 60), (90, 0, 10), (0, 0, 5)] * 2, name="steps")
    n = len(base)
    t = base.time_s
    drive = Cycle(
        t, base.speed_mps, name="steps", ambient_C=np.where(t < 80.0, -10.0, 25.0),
        elevation_m=np.where(t < 120.0, 0.0, 1500.0) + 2.0 * t,
    )  # fmt: skip
    assert n > 100
    runs = core.LANES + 3
    which = np.arange(runs) % 2
    packed = pack_params(sets).take(which)
    for ambient in (None, 5.0):  # the drive's ambient, the runs' own
        result = _run(
            packed, pack_drives([drive]), layout="lanes", outputs="summary", ambient_C=ambient,
            jit=jit,
        )  # fmt: skip
        summary = result.summary
        for k, params in enumerate(sets):
            expected = simulate(drive, params, ambient_C=ambient).summary
            for name in ("soc_final_pct", "temperature_final_C", "energy_kWh", "current_max_A"):
                got = summary[name].to_numpy()[which == k]
                np.testing.assert_allclose(
                    got, expected[name], rtol=1e-12, atol=1e-12, err_msg=f"{ambient} {name}"
                )


@pytest.mark.parametrize("jit", [False, pytest.param(True, marks=pytest.mark.deep)])
def test_lanes_without_a_btms_leave_out_the_thermostat_to_the_bit(jit):
    """A block whose every lane has both BTMS thresholds at infinity (not lean: every response
    on) takes the general step without its thermostat (``step.GENERAL_NO_BTMS``); a block with
    a lane whose BTMS heats, and a block mixing both, keep it. Each equals the per-run kernel
    to the bit, the heating lanes heat, the others never do."""
    from evtherm.batch import lane_blocks
    from evtherm.engine.lanes import block_variants

    leaf = base_params()
    free = leaf.replace(**RESPONSES, **{"thermal.ambient_C": -5.0})
    heated = leaf.replace(
        **RESPONSES,
        **{"btms.heating_setpoint_C": 10.0, "btms.heating_power_W": 3000.0,
           "thermal.ambient_C": -5.0},
    )  # fmt: skip
    lanes = core.LANES
    which = np.r_[np.zeros(lanes, dtype=np.int64), np.ones(lanes, dtype=np.int64),
                  np.arange(lanes // 2) % 2]  # fmt: skip
    packed = pack_params([free, heated]).take(which)
    drive = segments([(0, 80, 15), (80, 80, 120), (80, 0, 10), (0, 0, 5)], name="run")
    drives = pack_drives([drive])
    options = dict(outputs="summary", t0_C=-5.0, jit=jit)
    got = _run(packed, drives, layout="lanes", **options)
    assert_identical(got, _run(packed, drives, layout="runs", **options))
    btms = got.summary["btms_energy_kWh"].to_numpy()
    assert (btms[which == 1] > 0).all() and (btms[which == 0] == 0).all()
    blocks, _ = lane_blocks(np.zeros(which.size, dtype=np.int64), 1)
    lean, _, _, _, no_btms = block_variants(
        blocks, np.arange(which.size), np.full(which.size, np.nan), packed.scalars,
        packed.vehicle, packed.ocv_bounds, False,
    )  # fmt: skip
    assert not lean.any() and list(no_btms) == [True, False, False]


def test_plain_lanes_with_the_heater_loop_warn_nothing():
    """The lanes refresh the cabin's exact-step matrices when the step changes, not on a
    drive's last row (dt = 0, where the heater loop's eigenvalues are 0 and its phi 0/0: plain
    Python warned "invalid value encountered in scalar divide" once a lane); the results equal
    the per-run kernel's to the bit."""
    import warnings

    from evtherm import load_params

    i3 = load_params("bmw-i3-60ah").with_values({"hvac.enabled": 1.0})
    t = np.arange(0.0, 40.0)
    drives = pack_drives([Cycle(t, 12.0 + 4.0 * np.sin(t / 9.0), name="short")])
    packed = pack_params([i3]).take(np.zeros(core.LANES + 2, dtype=np.int64))
    options = dict(outputs="full", t0_C=5.0, ambient_C=-5.0, jit=False)
    with warnings.catch_warnings():
        warnings.simplefilter("error", RuntimeWarning)
        got = _run(packed, drives, layout="lanes", **options)
    assert_identical(got, _run(packed, drives, layout="runs", **options))


def test_lanes_histories_of_lean_and_cabin_blocks_equal_runs_in_plain_python():
    """Histories in lock-step (plain Python, no compile: the compiled versions are the deep
    profile's) against the per-run kernel to the bit: a lean block (no BTMS, no response, no
    cabin: its kernel leaves the BTMS, response and cabin rows to ``batch._histories``), a
    block without the cabin but with every response, and a cabin block with runs of every
    kind, on a drive that stops and starts, part-filled blocks and runs that end early."""
    from evtherm.batch import lane_blocks
    from evtherm.engine.lanes import block_variants

    leaf = base_params()
    lean_set = leaf.with_values({"battery.voltage_curve": TABLE, "battery.resistance_ohm": 0.1})
    responsive = leaf.with_values(RESPONSES)
    cabin = leaf.with_values({**CABIN, "thermal.ambient_C": -12.0})
    lanes = core.LANES
    which = np.r_[np.zeros(lanes + 3, dtype=np.int64), np.ones(lanes, dtype=np.int64),
                  np.arange(lanes + 5) % 3]  # fmt: skip
    packed = pack_params([lean_set, responsive, cabin]).take(which)
    drive = segments([(0, 60, 12), (60, 60, 20), (60, 0, 9), (0, 0, 6), (0, 45, 10)], name="stops")
    drives = pack_drives([drive])
    soc0 = np.where(np.arange(which.size) % 4 == 1, 10.2, 85.0)  # some stop at the floor
    options = dict(outputs="full", soc0_pct=soc0, t0_C=18.0, jit=False)
    got = _run(packed, drives, layout="lanes", **options)
    want = _run(packed, drives, layout="runs", **options)
    assert_identical(got, want)
    assert (got.rows < len(drive)).any() and (got.rows == len(drive)).any()
    # the blocks are lean, responsive without the cabin, and with the cabin
    blocks, _ = lane_blocks(np.zeros(which.size, dtype=np.int64), 1)
    lean, _, _, with_cabin, _ = block_variants(
        blocks, np.arange(which.size), np.full(which.size, np.nan), packed.scalars,
        packed.vehicle, packed.ocv_bounds, True,
    )  # fmt: skip
    assert lean[0] and not lean[2] and with_cabin[-1] and not with_cabin[0]
    r = 0  # a lean run: the rows its block did not write hold their constants
    assert (got.histories["btms_mode"][r, : got.rows[r]] == 0).all()
    assert (got.histories["resistance_factor"][r, : got.rows[r]] == 1.0).all()
    assert np.isnan(got.histories["cabin_C"][r]).all()

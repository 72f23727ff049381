"""simulate_batch, its helpers and run_arrays against per-run simulate."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from evtherm import simulate
from evtherm.batch import (
    _run,
    ambient_sweep,
    monte_carlo,
    pack_drives,
    pack_params,
    run_arrays,
    simulate_batch,
)
from evtherm.cycles import Cycle, constant_speed, segments, sinusoid
from evtherm.errors import InputError, ParameterError
from modelsets import LEAF, TABLE, base_params

NUMERIC_KEYS = [
    "duration_s",
    "distance_km",
    "charge_Ah",
    "energy_kWh",
    "consumption_Wh_per_km",
    "soc_initial_pct",
    "soc_final_pct",
    "temperature_initial_C",
    "temperature_final_C",
    "temperature_max_C",
    "temperature_min_C",
    "range_km",
    "time_to_empty_s",
    "soc_floor_pct",
    "average_speed_kmh",
    "current_max_A",
    "current_min_A",
    "current_rms_A",
    "btms_energy_kWh",
]
TEXT_KEYS = ["range_basis", "status", "preset", "cycle"]


def hilly() -> Cycle:
    base = segments([(0, 60, 20), (60, 60, 300), (60, 0, 15), (0, 0, 10)], name="hilly")
    n = len(base)
    t = base.time_s
    return Cycle(
        t,
        base.speed_mps,
        name="hilly",
        grade=0.04 * np.sin(t / 60.0),
        wind_mps=3.0 * np.cos(t / 100.0),
        aux_power_W=np.full(n, 600.0),
    )


def param_sets():
    leaf = base_params()
    return [
        leaf,
        leaf.replace(
            **{
                "battery.voltage_curve": TABLE,
                "battery.resistance_ohm": 0.1,
                "vehicle.rolling_resistance": 0.01,
            }
        ),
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
    ]


def drives(cycles_dir=None):
    out = [sinusoid(duration_s=1800.0), hilly(), constant_speed(100.0, 1200.0)]
    if cycles_dir is not None and (cycles_dir / "udds.csv").exists():
        from evtherm.cycles import read_cycle_file

        udds = read_cycle_file(cycles_dir / "udds.csv")
        udds.name = "udds"
        out.append(udds)
    return out


def assert_summary_equal(row, summary, rtol=1e-12):
    for key in NUMERIC_KEYS:
        expected = summary[key]
        expected = math.nan if expected is None else expected
        actual = float(row[key])
        if math.isnan(expected):
            assert math.isnan(actual), key
        else:
            assert actual == pytest.approx(expected, rel=rtol, abs=1e-300), key
    for key in TEXT_KEYS:
        assert row[key] == summary[key], key


def test_summaries_equal_per_run_simulate(cycles_dir):
    plist, dlist = param_sets(), drives(cycles_dir)
    result = simulate_batch(dlist, plist)
    assert result.histories is None
    assert result.summary.shape[0] == len(plist) * len(dlist)
    assert result.summary.index.names == ["param", "drive"]
    for i, params in enumerate(plist):
        for cyc in dlist:
            expected = simulate(cyc, params).summary
            assert_summary_equal(result.summary.loc[(i, cyc.name)], expected)


@pytest.mark.parametrize("integrator", ["exact", "euler"])
def test_full_histories_equal_simulate(integrator):
    plist, dlist = param_sets()[:3], drives()[:2]
    result = simulate_batch(
        dlist, plist, outputs="full", integrator=integrator, t0_C=[20.0, 25.0, 0.0], soc0_pct=90.0
    )
    for run, (i, d) in enumerate(zip(result.run_param, result.run_drive, strict=True)):
        t0 = [20.0, 25.0, 0.0][i]
        ts = simulate(dlist[d], plist[i], integrator=integrator, t0_C=t0, soc0_pct=90.0)
        ts = ts.timeseries
        got = result.timeseries(run)
        for column in (
            "current_A",
            "voltage_V",
            "temperature_C",
            "soc_pct",
            "charge_Ah",
            "energy_Wh",
            "distance_km",
            "power_W",
            "accel_mps2",
        ):
            np.testing.assert_allclose(
                got[column], ts[column], rtol=1e-12, atol=1e-12, err_msg=column
            )


def test_stops_floor_and_infeasible_like_simulate():
    leaf = base_params()
    weak = leaf.replace(**{"battery.resistance_ohm": 2.5})  # 100 km/h cannot be delivered
    cyc = segments([(0, 130, 25), (130, 130, 600)], name="fast")
    floor = constant_speed(100.0, 20000.0)
    result = simulate_batch([cyc, floor], [leaf, weak], soc0_pct=8.0)
    for i, params in enumerate([leaf, weak]):
        for c in (cyc, floor):
            expected = simulate(c, params, soc0_pct=8.0)
            row = result.summary.loc[(i, c.name)]
            assert row["rows"] == len(expected.timeseries)
            assert_summary_equal(row, expected.summary)
    assert result.summary.loc[(1, "fast"), "status"] == "infeasible"
    assert math.isfinite(result.summary.loc[(1, "fast"), "infeasible_time_s"])
    assert result.summary.loc[(0, "constant-100kmh"), "status"] == "soc-floor"
    clipped = simulate_batch([cyc], [weak], on_infeasible="clip")
    assert clipped.summary.iloc[0]["status"] == "complete"
    assert_summary_equal(clipped.summary.iloc[0], simulate(cyc, weak, on_infeasible="clip").summary)


def test_drive_from_current():
    t = np.arange(0.0, 900.0)
    current = 40.0 + 30.0 * np.sin(t / 50.0)
    cyc = Cycle(
        t, np.full(t.size, 15.0), name="measured", current_A=current, ambient_C=18.0 + 0.01 * t
    )
    leaf = base_params()
    params = leaf
    result = simulate_batch([cyc], [leaf], drive_from="current", outputs="full")
    expected = simulate(cyc, leaf, drive_from="current")
    assert_summary_equal(result.summary.iloc[0], expected.summary)
    np.testing.assert_allclose(
        result.timeseries(0)["temperature_C"], expected.timeseries["temperature_C"], rtol=1e-12
    )
    arrays = run_arrays(cyc, params, drive_from="current")
    np.testing.assert_allclose(
        arrays["temperature_C"], expected.timeseries["temperature_C"], rtol=1e-12
    )
    with pytest.raises(InputError, match="measured current"):
        simulate_batch([sinusoid()], [leaf], drive_from="current")


def test_ambient_sweep_matches_simulate():
    leaf = base_params()
    ambients = [-20.0, 0.0, 22.0, 40.0]
    cyc = sinusoid(duration_s=1200.0)
    result = ambient_sweep(cyc, leaf, ambients)
    assert result.summary.index.names == ["ambient_C", "drive"]
    for amb in ambients:
        expected = simulate(cyc, leaf, ambient_C=amb).summary
        assert_summary_equal(result.summary.loc[(amb, "sinusoid")], expected)


def test_monte_carlo_fast_path_matches_simulate():
    leaf = base_params()
    cyc = sinusoid(duration_s=1200.0)
    dist = {
        "thermal.conductance_W_K": ("uniform", 5.0, 40.0),
        "vehicle.mass_kg": ("normal", 1285.0, 40.0),
        "battery.capacity_Ah": ("triangular", 50.0, 56.0, 60.0),
        "thermal.ambient_C": np.linspace(-10.0, 35.0, 64),
    }
    result = monte_carlo(cyc, leaf, dist, 64, seed=1)
    assert result.summary.index.names == ["sample", "drive"]
    assert result.summary["temperature_final_C"].std() > 0.01
    for k in (0, 17, 63):
        row = result.summary.loc[(k, "sinusoid")]
        params = leaf.with_values({key: float(row[key]) for key in dist})
        assert_summary_equal(row, simulate(cyc, params).summary, rtol=1e-12)


def test_monte_carlo_slow_path_and_validation():
    leaf = base_params()
    cyc = sinusoid(duration_s=600.0)
    result = monte_carlo(
        cyc,
        leaf,
        {
            "btms.heating_power_W": ("uniform", 0.0, 3000.0),
            "thermal.ambient_C": ("uniform", -10.0, 0.0),
        },
        5,
        seed=2,
        t0_C=-5.0,
    )
    row = result.summary.iloc[3]
    params = leaf.with_values(
        {
            "btms.heating_power_W": row["btms.heating_power_W"],
            "thermal.ambient_C": row["thermal.ambient_C"],
        }
    )
    assert_summary_equal(row, simulate(cyc, params, t0_C=-5.0).summary)
    with pytest.raises(ParameterError):
        monte_carlo(cyc, leaf, {"powertrain.efficiency_drive": ("uniform", 0.5, 1.5)}, 10)
    with pytest.raises(InputError, match="unknown distribution"):
        monte_carlo(cyc, leaf, {"vehicle.mass_kg": ("cauchy", 1.0)}, 10)


def test_run_arrays_equals_simulate():
    for params in param_sets():
        for cyc in drives()[:2]:
            ts = simulate(cyc, params).timeseries
            arrays = run_arrays(cyc, params)
            assert arrays["rows"] == len(ts) and arrays["status"] == "complete"
            for column in ("current_A", "temperature_C", "soc_pct", "energy_Wh", "ocv_V"):
                np.testing.assert_allclose(
                    arrays[column], ts[column], rtol=1e-12, atol=0, err_msg=column
                )


def test_bad_options():
    with pytest.raises(InputError, match="outputs"):
        simulate_batch(sinusoid(), LEAF, outputs="everything")
    with pytest.raises(InputError, match="one value per parameter set"):
        simulate_batch(sinusoid(), [LEAF, LEAF], t0_C=[1.0, 2.0, 3.0])
    with pytest.raises(InputError, match="soc0_pct"):
        simulate_batch(sinusoid(), LEAF, soc0_pct=120.0)
    with pytest.raises(InputError, match="summaries only"):
        simulate_batch(sinusoid(), LEAF).timeseries(0)


def _assert_every_column_equal(result, plist, dlist, **options):
    for run, (i, d) in enumerate(zip(result.run_param, result.run_drive, strict=True)):
        want = simulate(dlist[d], plist[i], **options).timeseries
        got = result.timeseries(run)
        assert len(got) == len(want)
        shared = [c for c in want.columns if c in got.columns]
        assert {"heat_btms_W", "btms_mode", "air_density_kg_m3"} <= set(shared)
        # the batch keeps the resistance factor and the limit code (simulate: the resistance
        # and one flag per limit)
        got = got.assign(
            resistance_ohm=got["resistance_factor"] * plist[i].battery.resistance_ohm,
            regen_limited=(got["limit"] == 1).astype(float),
            trace_miss=(got["limit"] == 2).astype(float),
        )
        for column in [*shared, "resistance_ohm", "regen_limited", "trace_miss"]:
            np.testing.assert_allclose(
                np.asarray(got[column], dtype=float), np.asarray(want[column], dtype=float),
                rtol=1e-12, atol=1e-12, err_msg=f"run {run}: {column}",
            )  # fmt: skip


@pytest.mark.parametrize("layout", ["runs", "loop"])
def test_every_history_column_equals_simulate_in_a_mixed_batch(layout):
    """The per-run kernel leaves the rows a run keeps constant (the parts of the step it does
    not use: BTMS, responses, cabin) to the batch, which fills them; in a batch mixing runs
    with and without each part, runs that stop early (SOC floor) included, every column of
    every run equals simulate()'s. (The lock-step lanes write every row; their histories in the
    new output layout are held to the per-run kernel's by tests/test_cabin_loop.py and, in the
    deep profile, tests/test_batch_lanes.py: compiling their history versions here would cost
    about 50 s of the suite.)"""
    from evtherm import load_params

    leaf = base_params()
    plist = [
        leaf,  # the paper's terms: no BTMS, no response, no cabin
        param_sets()[2],  # a heating BTMS
        load_params("nissan-leaf-2013"),  # every response on (road-load form)
        load_params("nissan-leaf-2013").with_values({"hvac.enabled": 1}),  # and the cabin
    ]
    dlist = [sinusoid(duration_s=900.0), constant_speed(110.0, 9000.0)]
    result = _run(pack_params(plist), pack_drives(dlist), outputs="full", soc0_pct=30.0,
                  layout=layout, jit=True)  # fmt: skip
    assert (result.summary["status"] == "soc-floor").any()  # some runs stop early
    _assert_every_column_equal(result, plist, dlist, soc0_pct=30.0)


def test_histories_of_a_batch_without_a_part_are_its_constants():
    """No run of the batch uses the BTMS, a response or the cabin and every run ends with its
    drive: those histories are read-only broadcasts of their constants, equal to simulate()'s
    columns."""
    leaf = base_params()
    plist = [leaf, leaf.replace(**{"vehicle.air_density_kg_m3": 1.1})]
    dlist = [sinusoid(duration_s=600.0)]
    result = _run(pack_params(plist), pack_drives(dlist), outputs="full", layout="runs",
                  jit=True)  # fmt: skip
    assert (result.summary["status"] == "complete").all()
    density = result.histories["air_density_kg_m3"]
    assert not density.flags.writeable
    np.testing.assert_array_equal(density[:, 0], [leaf.vehicle.air_density_kg_m3, 1.1])
    assert np.isnan(result.histories["cabin_C"]).all()
    _assert_every_column_equal(result, plist, dlist)


def test_histories_after_an_early_end_are_nan_in_every_column():
    """A run that stops at the SOC floor has NaN after its last row in every history, the rows
    a run keeps constant (filled by the batch) included."""
    leaf = base_params()
    dlist = [sinusoid(duration_s=600.0), constant_speed(110.0, 9000.0)]
    result = _run(pack_params([leaf]), pack_drives(dlist), outputs="full", soc0_pct=30.0,
                  layout="runs", jit=True)  # fmt: skip
    rows = result.rows
    stopped = int(np.flatnonzero(rows < rows.max())[0])
    for name, hist in result.histories.items():
        assert np.isnan(hist[stopped, rows[stopped] :]).all(), name
        if name not in ("cabin_C", "heater_loop_C", "interior_C"):  # NaN without them
            assert np.isfinite(hist[stopped, : rows[stopped]]).all(), name


def test_the_batch_fills_the_rows_a_run_keeps_constant():
    """The per-run kernel leaves a run's constant rows unwritten; the batch gives them their
    values whatever the memory held (here NaN): no BTMS, so BTMS heat and power 0 and mode
    off; no response, so a resistance factor of 1, the set's own air density and no limit; no
    cabin, so no HVAC power or heat and no cabin or loop temperature. A run that has a part
    keeps what the kernel wrote (NaN here)."""
    from evtherm import load_params
    from evtherm.batch import CABIN_HISTORY_NAMES as CABIN_NAMES
    from evtherm.batch import HISTORY_NAMES, _histories
    from evtherm.engine import layout as core

    paper = base_params().replace(**{"vehicle.air_density_kg_m3": 1.1})
    default = load_params("nissan-leaf-2013")  # road-load form and responses, no cabin
    packed = pack_params([paper, default])
    steps = 7
    out = np.full((core.N_OUTPUTS, 3, steps), np.nan)
    hist = _histories(out, np.array([steps] * 3), steps, packed, np.array([0, 1, 0]))
    names = {**HISTORY_NAMES, **CABIN_NAMES}
    expected_paper = {"heat_btms_W": 0.0, "btms_power_W": 0.0, "btms_mode": 0.0,
                      "resistance_factor": 1.0, "air_density_kg_m3": 1.1, "limit": 0.0,
                      "hvac_power_W": 0.0, "hvac_heat_W": 0.0, "heat_to_pack_W": 0.0}  # fmt: skip
    for name in names:
        for r in (0, 2):
            if name in expected_paper:
                assert (hist[name][r] == expected_paper[name]).all(), (name, r)
            else:  # a varying row, or a temperature that does not exist without the cabin
                assert np.isnan(hist[name][r]).all(), (name, r)
        written = name not in ("hvac_power_W", "hvac_heat_W", "heat_to_pack_W")
        assert np.isnan(hist[name][1]).all() == written, name


def test_sets_sharing_their_battery_store_one_voltage_table():
    """Sets derived without a battery key share their battery group and so its OCV table: the
    packed batch stores it once, and every set's bounds point at it; a set with another
    battery gets its own."""
    from evtherm import load_params
    from evtherm.engine import layout as L

    base = load_params("nissan-leaf-2013")
    sets = [base.with_values({"thermal.conductance_W_K": 10.0 + k}) for k in range(5)]
    other = base.with_values({"battery.resistance_ohm": 0.2})
    packed = pack_params([*sets, other, sets[0]])
    table = L.ocv_table(base)
    assert table.size > 1
    assert packed.ocv_all.size == 2 * table.size
    for i in (0, 1, 2, 3, 4, 6):
        a, b = packed.ocv_bounds[i]
        np.testing.assert_array_equal(packed.ocv_all[a:b], table)
        assert (a, b) == (0, table.size)
    a, b = packed.ocv_bounds[5]
    np.testing.assert_array_equal(packed.ocv_all[a:b], L.ocv_table(other))


def test_summary_index_and_name_columns_are_the_product_of_sets_and_drives():
    """The summary's index is ``pd.MultiIndex.from_product`` of the set positions and the
    drive labels (pandas' own construction: levels sorted as it sorts them, codes and names),
    for drives given out of name order, for repeated drive names (positions instead) and for
    a drive without a name next to a named one;
    the ``preset`` and ``cycle`` columns are each run's set name and drive name, with several
    distinct names and with a name given as text and as a loaded set."""
    import pandas as pd

    from evtherm import load_params

    leaf, table = load_params("nissan-leaf-2013"), load_params("paper-table2")
    heavy = leaf.with_values({"vehicle.mass_kg": 1700.0})
    sets = [leaf, table, "paper-table2", heavy]
    names = ["nissan-leaf-2013", "paper-table2", "paper-table2", heavy.name]
    zeta = dataclasses.replace(constant_speed(10.0, 30.0), name="zeta")
    alpha = dataclasses.replace(constant_speed(12.0, 20.0), name="alpha")
    middle = dataclasses.replace(sinusoid(60.0, 40.0, 60.0, 120.0), name="middle")
    unnamed = dataclasses.replace(constant_speed(8.0, 25.0), name=None)
    for drives, labels in (
        ([zeta, alpha, middle], ["zeta", "alpha", "middle"]),
        ([zeta, zeta], [0, 1]),
        ([alpha], ["alpha"]),
        ([unnamed, alpha], [None, "alpha"]),  # a drive without a name
    ):
        summary = simulate_batch(drives, sets).summary
        expected = pd.MultiIndex.from_product(
            [pd.RangeIndex(len(sets)), labels], names=["param", "drive"]
        )
        pd.testing.assert_index_equal(summary.index, expected, exact=True)
        for got, want in zip(summary.index.levels, expected.levels, strict=True):
            pd.testing.assert_index_equal(got, want, exact=True)
        assert list(summary["preset"]) == [n for n in names for _ in drives]
        cycles = [None if pd.isna(name) else name for name in summary["cycle"]]
        assert cycles == [c.name for _ in sets for c in drives]
        assert summary["preset"].dtype == summary["cycle"].dtype == summary["status"].dtype


def test_a_preset_name_given_for_many_sets_is_loaded_once():
    """Sets given by name load each name once: the runs of one name share one parameter set,
    and its voltage table is stored once."""
    from evtherm import load_params
    from evtherm.engine import layout as L

    packed = pack_params(["nissan-leaf-2013", "paper-table2", "nissan-leaf-2013"] * 2)
    first = packed.params[0]
    assert all(packed.params[k] is first for k in (2, 3, 5))
    assert packed.params[1] is packed.params[4] and packed.params[1] is not first
    leaf, table = L.ocv_table(load_params("nissan-leaf-2013")), L.ocv_table(first)
    np.testing.assert_array_equal(table, leaf)
    assert packed.ocv_all.size == leaf.size + L.ocv_table(packed.params[1]).size

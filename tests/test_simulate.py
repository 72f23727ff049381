"""The pipeline against independent derivations: conservation, closed forms, published numbers."""

from __future__ import annotations

import numpy as np
import pytest

import reference_model
from evtherm.check import check_params
from evtherm.cycles import Cycle, constant_speed, load_cycle, paper_sequence, sinusoid
from evtherm.params import load_params
from evtherm.simulation import SUMMARY_KEYS, TIMESERIES_COLUMNS, simulate
from evtherm.thermal import heat_coefficients, temperature_constant_current
from modelsets import PAPER_TERMS


@pytest.fixture(scope="module")
def leaf():
    """The default vehicle at a constant pack voltage (the paper's Sections 2-4 model)."""
    return load_params("nissan-leaf-2013").with_values(
        {**PAPER_TERMS, "battery.voltage_curve": None, "battery.resistance_ohm": 0.0}
    )


def test_contract_columns_and_keys(leaf):
    result = simulate(sinusoid(duration_s=600), leaf)
    assert list(result.timeseries.columns[: len(TIMESERIES_COLUMNS)]) == TIMESERIES_COLUMNS
    assert set(SUMMARY_KEYS) <= set(result.summary)
    assert isinstance(result.summary["warnings"], list)


def test_constant_speed_temperature_equals_eq14(leaf):
    """At constant speed the current is constant, so the whole trajectory is Eq. 14."""
    result = simulate(constant_speed(80, duration_s=3000, dt_s=7.0), leaf, t0_C=15.0)
    ts = result.timeseries
    i = ts["current_A"].to_numpy()
    # row 0 has a = 0 like every other row of a constant drive: one current throughout
    np.testing.assert_allclose(i, i[0], rtol=0, atol=0)
    th = leaf.thermal
    tau, eta = heat_coefficients(
        i[0], th.resistance_ohm, th.entropic_V_K, th.conductance_W_K, th.ambient_C,
        th.heat_offset_W, th.heat_capacity_J_K,
    )  # fmt: skip
    expected = tau / eta + (15.0 - tau / eta) * np.exp(-eta * ts["time_s"].to_numpy())
    np.testing.assert_allclose(ts["temperature_C"], expected, rtol=1e-9)
    np.testing.assert_allclose(
        ts["temperature_C"], temperature_constant_current(ts["time_s"], 15.0, tau, eta), rtol=1e-9
    )


def test_energy_is_integral_of_power_and_soc_falls_by_charge(leaf):
    result = simulate(load_cycle("segments:0/60/30,60/60/300,60/0/25,0/0/40,0/90/40"), leaf)
    ts = result.timeseries
    t = ts["time_s"].to_numpy()
    dt = np.diff(t)
    power = (ts["voltage_V"] * ts["current_A"]).to_numpy()
    np.testing.assert_allclose(ts["power_W"], power, rtol=1e-15)
    # zero-order hold from the left sample: E_j = sum_{k<j} U_k i_k dt_k
    energy_Wh = np.concatenate([[0.0], np.cumsum(power[:-1] * dt)]) / 3600
    np.testing.assert_allclose(ts["energy_Wh"], energy_Wh, rtol=1e-12, atol=1e-12)
    assert result.summary["energy_kWh"] == pytest.approx(energy_Wh[-1] / 1000, rel=1e-12)
    charge = np.concatenate([[0.0], np.cumsum(ts["current_A"].to_numpy()[:-1] * dt)]) / 3600
    np.testing.assert_allclose(ts["charge_Ah"], charge, rtol=1e-12, atol=1e-12)
    soc0 = leaf.battery.soc_initial_pct
    np.testing.assert_allclose(
        ts["soc_pct"], soc0 - 100 * charge / leaf.battery.capacity_Ah, rtol=1e-12
    )
    distance = np.concatenate([[0.0], np.cumsum(ts["speed_mps"].to_numpy()[:-1] * dt)]) / 1000
    np.testing.assert_allclose(ts["distance_km"], distance, rtol=1e-12, atol=1e-15)


def test_regen_gives_negative_current_and_standstill_the_aux_current(leaf):
    cyc = load_cycle("segments:80/80/60,80/0/10,0/0/60")
    ts = simulate(cyc, leaf).timeseries
    braking = ts["force_N"] < 0
    assert braking.any()
    pt = leaf.powertrain
    # Eq. 11 and 13 with the force of the plain-Python reference (from the speed alone)
    t, v = ts["time_s"].to_numpy(), ts["speed_mps"].to_numpy()
    accel = np.concatenate([[0.0], np.diff(v) / np.diff(t)])
    force = np.array([reference_model.force_N(leaf.flat(), *x) for x in zip(v, accel, strict=True)])
    assert np.array_equal(braking.to_numpy(), force < 0)
    expected = pt.aux_current_A + v * force / (leaf.battery.voltage_V * pt.efficiency_regen)
    np.testing.assert_allclose(ts["current_A"][braking], expected[braking], rtol=1e-12)
    assert (ts["current_A"][braking & (ts["speed_mps"] > 10)] < 0).all()
    standstill = (ts["speed_mps"] == 0) & (ts["accel_mps2"] == 0)
    assert standstill.sum() > 30
    np.testing.assert_array_equal(ts["current_A"][standstill], pt.aux_current_A)


def test_range_on_constant_speed_equals_capacity_arithmetic(leaf):
    """Range = usable charge / current * speed; time to empty = usable charge / current."""
    result = simulate("constant:100", leaf)  # runs until the SOC floor
    s = result.summary
    assert s["status"] == "soc-floor" and s["range_basis"] == "reached"
    current = result.timeseries["current_A"].iloc[0]
    usable_Ah = leaf.battery.capacity_Ah * (leaf.battery.soc_initial_pct - 0.0) / 100
    hours = usable_Ah / current
    assert s["time_to_empty_s"] == pytest.approx(hours * 3600, rel=1e-9)
    assert s["range_km"] == pytest.approx(hours * 100.0, rel=1e-9)
    # and a shorter drive extrapolates to the same numbers
    short = simulate(constant_speed(100, duration_s=1800), leaf).summary
    assert short["range_basis"].startswith("extrapolated")
    assert short["range_km"] == pytest.approx(hours * 100.0, rel=1e-9)


def test_exact_and_euler_agree_as_dt_shrinks(leaf):
    cyc = sinusoid(duration_s=2000, dt_s=1.0)
    exact = simulate(cyc, leaf, t0_C=10.0).timeseries["temperature_C"].to_numpy()
    euler = simulate(cyc, leaf, t0_C=10.0, integrator="euler").timeseries
    assert np.max(np.abs(euler["temperature_C"].to_numpy() - exact)) < 1e-3


def test_paper_table2_reproduces_printed_equations_and_warns():
    p = load_params("paper-table2")
    result = simulate(constant_speed(80, duration_s=600), p)
    ts = result.timeseries
    v = 80 / 3.6
    force = 0.2475 * 2.27 * 1.2 * v**2 / 2
    current = 8.685 + v * force / (360 * 0.8314)
    np.testing.assert_allclose(ts["current_A"], current, rtol=1e-13)
    tau = (0.0 + -73 * 273 * current + 70 * 22 - 8923) / 200000
    eta = (70 - -73 * current) / 200000
    t = ts["time_s"].to_numpy()
    np.testing.assert_allclose(
        ts["temperature_C"], tau / eta + (22 - tau / eta) * np.exp(-eta * t), rtol=1e-9
    )
    assert any("physical range" in w for w in result.warnings)


def test_negative_eta_is_reported():
    p = load_params("paper-table2")
    charge = Cycle(np.arange(0, 601.0), np.zeros(601), current_A=np.full(601, -50.0), name="chg")
    result = simulate(charge, p, drive_from="current")
    assert any("eta < 0" in w for w in result.warnings)


def test_check_flags_table2_and_passes_default():
    table2 = check_params(load_params("paper-table2"))
    assert not table2.consistent
    sixty = next(r for r in table2.rows if r["label"] == "60 km/h")
    assert sixty["equilibrium_C"] == pytest.approx(-262, abs=1.5)  # model-notes: about -262 C
    assert check_params(load_params("nissan-leaf-2013")).consistent


def test_paper_sequence_duration_and_distance(cycles_dir):
    seq = paper_sequence(cycles_dir)
    assert seq.duration_s == pytest.approx(9950, rel=0.02)
    assert seq.distance_km == pytest.approx(144.5, rel=0.02)


def test_standard_cycles_load(cycles_dir):
    udds = load_cycle("udds", cycles_dir=cycles_dir)
    assert len(udds) == 1370
    # UDDS: 7.45 mi = 11.99 km (EPA)
    assert udds.distance_km == pytest.approx(11.99, abs=0.02)
    us06 = load_cycle("us06", cycles_dir=cycles_dir)  # FASTSim 2 headers
    assert us06.distance_km == pytest.approx(12.89, abs=0.02)  # 8.01 mi
    wltc = load_cycle("wltc_3b", cycles_dir=cycles_dir)  # with a UTF-8 byte-order mark
    assert wltc.distance_km == pytest.approx(23.27, abs=0.03)


def test_unit_tagged_csv(tmp_path):
    path = tmp_path / "drive.csv"
    path.write_text("time_s,speed_kmh,grade\n0,0,0\n1,36,0\n2,72,0.01\n")
    cyc = load_cycle(path)
    np.testing.assert_allclose(cyc.speed_mps, [0, 10, 20])
    np.testing.assert_allclose(cyc.grade, [0, 0, 0.01])


def test_aux_current_channel_replaces_the_constant(leaf):
    aux = np.linspace(5.0, 25.0, 50)
    cyc = Cycle(np.arange(50.0), np.zeros(50), aux_current_A=aux)
    ts = simulate(cyc, leaf).timeseries
    np.testing.assert_array_equal(ts["current_A"], aux)


def test_measured_file_as_a_drive_keeps_its_current_and_initial_state(tmp_path, leaf):
    n = 120
    t = np.arange(n, dtype=float)
    frame = {
        "time_s": t,
        "speed_mps": np.full(n, 15.0),
        "current_A": np.linspace(10, 40, n),
        "voltage_V": np.full(n, 360.0),
        "temperature_C": np.full(n, 31.0),
        "soc_pct": np.linspace(80, 79, n),
        "ambient_C": np.full(n, 12.0),
    }
    path = tmp_path / "log.csv"
    import pandas as pd

    pd.DataFrame(frame).to_csv(path, index=False)
    cyc = load_cycle(path)
    ts = simulate(cyc, leaf, drive_from="current").timeseries
    np.testing.assert_allclose(ts["current_A"], frame["current_A"])
    assert ts["temperature_C"].iloc[0] == 31.0 and ts["soc_pct"].iloc[0] == 80.0
    np.testing.assert_allclose(ts["ambient_C"], 12.0)


def test_gzipped_speed_trace_loads(tmp_path):
    import gzip

    path = tmp_path / "cycle.csv.gz"
    path.write_bytes(gzip.compress(b"time_s,speed_mps\n0,1\n1,2\n2,4\n"))
    np.testing.assert_allclose(load_cycle(path).speed_mps, [1, 2, 4])


def test_public_simulate_is_the_function_whatever_was_imported_first():
    import importlib

    import evtherm

    importlib.import_module("evtherm.simulation")
    from evtherm import simulate as public

    assert callable(public) and public is evtherm.simulation.simulate


def test_a_stop_at_the_floor_is_no_soc_below_0_warning_but_running_past_empty_is():
    """The stop row lies a fraction of a step below a 0 % floor: that is the stop, not a
    pack run past empty; with stop_at_floor=False the SOC goes on down and the run says so."""
    from evtherm import load_params

    params = load_params("nissan-leaf-2013")
    stopped = simulate("constant:80", params, soc0_pct=5.0)
    assert stopped.status == "soc-floor"
    assert stopped.timeseries["soc_pct"].iloc[-1] <= 0.0
    assert not any(w.startswith("soc_below_0") for w in stopped.warnings), stopped.warnings
    cycle = Cycle(time_s=np.arange(0.0, 2000.0), speed_mps=np.full(2000, 22.0))
    past = simulate(cycle, params, soc0_pct=5.0, stop_at_floor=False)
    below = [w for w in past.warnings if w.startswith("soc_below_0")]
    assert len(below) == 1 and "rows in all" in below[0]


def test_a_run_cut_by_the_guard_summarises_the_rows_it_kept():
    """One step of 1e308 s makes the energy infinite at row 1: the guard cuts the run to row
    0, and the summary is that of row 0 (nothing drawn yet), not of the run past its failure."""
    from evtherm import load_params

    result = simulate(
        Cycle(time_s=np.array([0.0, 1e308]), speed_mps=np.zeros(2)),
        load_params("nissan-leaf-2013"),
        soc0_pct=97.0,
    )
    assert result.status == "numerical_failure"
    assert len(result.timeseries) == 1
    s = result.summary
    assert s["duration_s"] == 0.0 and s["energy_kWh"] == 0.0 and s["charge_Ah"] == 0.0
    assert s["soc_final_pct"] == 97.0

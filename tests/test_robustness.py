"""Searching for failures: property-based tests over parameters and drives, fuzzed inputs.

Example counts are moderate by default; ``EVTHERM_DEEP=1 pytest tests/test_robustness.py`` runs
the deep profile (see conftest.py).
"""

from __future__ import annotations

import math
import tomllib

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import fuzzgen
from evtherm.cycles import Cycle, constant_speed, load_cycle, read_cycle_file
from evtherm.errors import EvthermError, InputError
from evtherm.params import load_params, params_from_dict, read_params
from evtherm.simulation import simulate
from evtherm.thermal import heat_coefficients
from modelsets import PAPER_TERMS

#: The Leaf preset in the paper's model (issue 11 terms off): the references are its equations.
BASE = load_params("nissan-leaf-2013").with_values(PAPER_TERMS)
#: The same vehicle at a constant pack voltage: constant speed then means constant current, so
#: the closed form (Eq. 14) applies.
CONSTANT_U = BASE.with_values({"battery.voltage_curve": None, "battery.resistance_ohm": 0.0})

thermal_sets = st.fixed_dictionaries(
    {
        "thermal.heat_capacity_J_K": st.floats(1e4, 1e6),
        "thermal.conductance_W_K": st.floats(0.0, 500.0),
        "thermal.resistance_ohm": st.floats(0.0, 0.5),
        "thermal.entropic_V_K": st.floats(-0.05, 0.05),
        "thermal.heat_offset_W": st.floats(-200.0, 200.0),
        "thermal.ambient_C": st.floats(-30.0, 45.0),
        "vehicle.mass_kg": st.floats(800.0, 3000.0),
        "powertrain.efficiency_drive": st.floats(0.5, 1.0),
        "powertrain.efficiency_regen": st.floats(1.0, 3.0),
    }
)
speed_traces = st.lists(st.floats(0.0, 45.0), min_size=2, max_size=300)
time_steps = st.floats(1e-3, 60.0)


def _cycle(speeds, dt):
    t = np.arange(len(speeds)) * dt
    return Cycle(t, np.array(speeds), name="generated")


@given(values=thermal_sets, speeds=speed_traces, dt=time_steps, t0=st.floats(-20.0, 50.0))
def test_outputs_finite_and_soc_monotone_under_discharge(values, speeds, dt, t0):
    params = BASE.with_values(values)
    result = simulate(
        _cycle(speeds, dt), params, t0_C=t0, stop_at_floor=False, on_infeasible="clip"
    )
    ts = result.timeseries
    numeric = ts.select_dtypes("number").to_numpy()
    assert np.isfinite(numeric).all()
    discharging = ts["current_A"].to_numpy()[:-1] >= 0
    dsoc = np.diff(ts["soc_pct"].to_numpy())
    assert (dsoc[discharging] <= 1e-12).all()
    assert (dsoc[~discharging] >= -1e-12).all()


@given(values=thermal_sets, speeds=speed_traces, dt=time_steps, t0=st.floats(-20.0, 50.0))
def test_temperature_stays_within_the_physical_bounds(values, speeds, dt, t0):
    """Every exact step moves T toward its equilibrium E = tau/eta when eta > 0 and away from
    it when eta < 0, without crossing it (Eq. 16: T - E is multiplied by exp(-eta*dt)); so when
    eta > 0 throughout, T stays between min(T0, equilibria) and max(T0, equilibria)."""
    params = BASE.with_values(values)
    ts = simulate(
        _cycle(speeds, dt), params, t0_C=t0, stop_at_floor=False, on_infeasible="clip"
    ).timeseries
    th = params.thermal
    i = ts["current_A"].to_numpy()
    heat_W = th.resistance_ohm * i**2 + th.entropic_V_K * 273.0 * i - th.heat_offset_W
    tau = (heat_W + th.conductance_W_K * th.ambient_C) / th.heat_capacity_J_K
    eta = (th.conductance_W_K - th.entropic_V_K * i) / th.heat_capacity_J_K
    np.testing.assert_allclose(ts["eta_per_s"], eta, rtol=1e-12, atol=1e-18)
    temp = ts["temperature_C"].to_numpy()
    # per step, for any sign of eta (steps where eta is ~0 move by tau*dt, no equilibrium)
    with np.errstate(divide="ignore", invalid="ignore"):
        equilibria = tau[:-1] / eta[:-1]
    before, after = temp[:-1] - equilibria, temp[1:] - equilibria
    clear = np.abs(eta[:-1] * dt) > 1e-9
    tol = 1e-9 * np.maximum(1.0, np.abs(equilibria))
    assert (before * after >= -(tol**2))[clear].all()  # never crosses its equilibrium
    towards = eta[:-1] > 0
    assert (np.abs(after) <= np.abs(before) + tol)[clear & towards].all()
    assert (np.abs(after) >= np.abs(before) - tol)[clear & ~towards].all()
    # over the whole run, when eta > 0 throughout
    if (eta > 0).all():
        low = min(t0, equilibria.min())
        high = max(t0, equilibria.max())
        span = 1e-9 * max(1.0, abs(low), abs(high))
        assert temp.min() >= low - span and temp.max() <= high + span


def _with_conductance(values):  # UA >= 1 W/K: eta = 0 (Euler exact) only by coincidence
    return values | {"thermal.conductance_W_K": 1.0 + values["thermal.conductance_W_K"]}


@given(values=thermal_sets.map(_with_conductance), speed=st.floats(0.0, 40.0))
def test_euler_converges_to_exact_as_dt_shrinks(values, speed):
    """Explicit Euler's error falls about 4x for a 4x smaller step (first order)."""
    params = CONSTANT_U.with_values(values)
    errors = []
    for dt in (4.0, 2.0, 1.0):
        cyc = constant_speed(speed * 3.6, duration_s=400.0, dt_s=dt)
        exact = simulate(cyc, params, t0_C=0.0).timeseries["temperature_C"].to_numpy()
        euler = simulate(cyc, params, t0_C=0.0, integrator="euler").timeseries
        every = int(round(4.0 / dt))  # compare on the common 4 s grid, worst error over time
        errors.append(np.max(np.abs(euler["temperature_C"].to_numpy() - exact)[::every]))
    # the error of Euler on dT/dt = tau - eta*T is ~ eta*|tau - eta*T0|*t*dt/2 (from the
    # Taylor series): below rounding only when the solution is (nearly) linear or steady
    ts = simulate(constant_speed(speed * 3.6, duration_s=400.0, dt_s=4.0), params,
                  t0_C=0.0).timeseries  # fmt: skip
    eta = ts["eta_per_s"].iloc[0]
    rate = abs(ts["temperature_C"].iloc[1] - ts["temperature_C"].iloc[0]) / 4.0
    predicted = abs(eta) * rate * 400.0 * 4.0 / 2.0
    if predicted < 1e-9:
        assert errors[0] < 1e-7
    else:
        assert errors[2] <= errors[0] / 3.0  # first order: about 4x smaller for 4x smaller dt


@pytest.mark.parametrize("dt", [1e-3, 1.0, 60.0, 3600.0])
def test_exact_integrator_from_1_ms_to_1_h_steps(dt):
    cyc = constant_speed(80, duration_s=max(20 * dt, 1.0), dt_s=dt)
    result = simulate(cyc, CONSTANT_U, t0_C=10.0)
    temp = result.timeseries["temperature_C"].to_numpy()
    assert np.isfinite(temp).all()
    th = BASE.thermal
    tau, eta = heat_coefficients(
        result.timeseries["current_A"].iloc[0], th.resistance_ohm, th.entropic_V_K,
        th.conductance_W_K, th.ambient_C, th.heat_offset_W, th.heat_capacity_J_K,
    )  # fmt: skip
    t = result.timeseries["time_s"].to_numpy()
    np.testing.assert_allclose(temp, tau / eta + (10 - tau / eta) * np.exp(-eta * t), rtol=1e-9)


def test_eta_exactly_zero_and_tiny():
    """UA = 0 and no entropic term: eta = 0, the temperature rises linearly, R i^2 t / C."""
    params = CONSTANT_U.with_values(
        {"thermal.conductance_W_K": 0.0, "thermal.entropic_V_K": 0.0, "thermal.heat_offset_W": 0}
    )
    result = simulate(constant_speed(100, duration_s=1000), params, t0_C=20.0)
    ts = result.timeseries
    i = ts["current_A"].iloc[0]
    expected = 20 + params.thermal.resistance_ohm * i**2 * ts["time_s"] / 2e5
    np.testing.assert_allclose(ts["temperature_C"], expected, rtol=1e-13)
    tiny = params.with_values({"thermal.conductance_W_K": 1e-12})
    ts2 = simulate(constant_speed(100, duration_s=1000), tiny, t0_C=20.0).timeseries
    np.testing.assert_allclose(ts2["temperature_C"], expected, rtol=1e-12)


def test_zero_speed_throughout_and_regen_only():
    still = simulate(Cycle(np.arange(100.0), np.zeros(100)), BASE)
    np.testing.assert_array_equal(still.timeseries["current_A"], BASE.powertrain.aux_current_A)
    down = Cycle(np.arange(200.0), np.full(200, 20.0), grade=np.full(200, -0.08))
    ts = simulate(down, BASE).timeseries
    assert (ts["current_A"] < 0).all()
    assert ts["soc_pct"].is_monotonic_increasing


def test_soc_at_the_floor_from_the_start():
    result = simulate(constant_speed(50, duration_s=100), BASE, soc0_pct=0.0)
    assert result.status == "soc-floor"
    assert any("starts at or below the floor" in w for w in result.warnings)
    assert result.summary["range_km"] == 0.0 and result.summary["time_to_empty_s"] == 0.0
    # a floor above the initial SOC: no range left, not a negative one
    high = BASE.with_values({"battery.soc_floor_pct": 99.0})
    s = simulate(constant_speed(50, duration_s=100), high).summary
    assert s["range_km"] == 0.0 and s["range_basis"] == "starts at the floor"


def test_million_step_drive():
    t = np.arange(1_000_000) * 0.01
    speed = 20 + 5 * np.sin(t / 50)
    result = simulate(Cycle(t, speed), BASE, stop_at_floor=False)
    assert len(result.timeseries) == 1_000_000
    assert np.isfinite(result.timeseries["temperature_C"]).all()


@pytest.mark.parametrize(
    ("time", "speed", "fragment"),
    [
        ([0, 1, 1, 2], [0, 1, 2, 3], "row 2"),
        ([0, 2, 1, 3], [0, 1, 2, 3], "strictly increasing"),
        ([0, 1, 2, 3], [0, float("nan"), 2, 3], "row 1"),
        ([0, 1, 2, 3], [0, -1, 2, 3], "speed must be >= 0"),
        ([0], [0], "at least 2 samples"),
    ],
)
def test_api_arrays_are_validated(time, speed, fragment):
    with pytest.raises(InputError, match=fragment):
        Cycle(np.array(time, float), np.array(speed, float))


def test_speed_column_that_looks_like_kmh_warns(tmp_path):
    path = tmp_path / "drive.csv"
    rows = "\n".join(f"{k},{v}" for k, v in enumerate([0, 50, 100, 120, 90, 0]))
    path.write_text("time_s,speed_mps\n" + rows + "\n")
    warnings = simulate(read_cycle_file(path), BASE, stop_at_floor=False).warnings
    assert any("speed_kmh" in w for w in warnings)


# --- fuzzing the file readers: any input gives a result or the package's own error ---------

#: The fuzzers are cheap (ms an example): enough examples for every named defect to come up.
FUZZ = settings(max_examples=max(200, settings().max_examples))


def _unwrap(value):
    return value["value"] if isinstance(value, dict) else value


def assert_loaded_as_generated(params, doc):
    for group, table in doc.items():
        for key, value in table.items():
            assert params.get(f"{group}.{key}") == pytest.approx(_unwrap(value)), (group, key)


@FUZZ
@given(case=fuzzgen.toml_files())
def test_fuzz_toml_reader(tmp_path_factory, case):
    """Valid parameter files load with their values; each broken one fails naming the defect."""
    data, doc, defect = case
    path = tmp_path_factory.mktemp("toml") / "p.toml"
    path.write_bytes(data)
    if defect is None:
        assert_loaded_as_generated(read_params(path), doc)
    else:
        with pytest.raises(EvthermError) as info:
            read_params(path)
        assert defect.fragment in str(info.value), (defect, str(info.value))
        assert "p.toml" in str(info.value)


@FUZZ
@given(case=fuzzgen.parameter_documents())
def test_fuzz_parameter_tables(case):
    doc, defect = case
    if defect is None:
        assert_loaded_as_generated(params_from_dict(doc, origin="fuzz"), doc)
    else:
        with pytest.raises(EvthermError) as info:
            params_from_dict(doc, origin="fuzz")
        assert defect.fragment in str(info.value), (defect, str(info.value))


@FUZZ
@given(case=fuzzgen.drive_csvs())
def test_fuzz_cycle_reader(tmp_path_factory, case):
    """Valid drive files load sample for sample; each broken one fails with the package's
    error naming the column (and the file)."""
    data, expected, defect = case
    path = tmp_path_factory.mktemp("cyc") / "drive.csv"
    path.write_bytes(data)
    if defect is None:
        cyc = load_cycle(path)
        np.testing.assert_allclose(cyc.time_s - cyc.time_s[0], expected[0], rtol=1e-12)
        np.testing.assert_allclose(cyc.speed_mps, expected[1], rtol=1e-12)
    else:
        with pytest.raises(EvthermError) as info:
            load_cycle(path)
        message = str(info.value)
        assert defect.fragment in message, (defect, message)
        assert "drive.csv" in message, message


def test_toml_module_is_stdlib():
    assert math.isfinite(tomllib.loads("a = 1.0")["a"])


def test_a_grade_column_of_zeros_reads_as_no_grade_and_a_hill_is_kept(tmp_path):
    """FASTSim's cycle files carry a grade column of zeros: it reads as no grade (as the FASTSim
    resources do), with the results of the same file without the column; one non-zero grade,
    or a constant one, keeps the whole channel, and it changes the energy."""
    t = np.arange(0.0, 200.0)
    v = np.clip(np.sin(t / 30.0) * 15.0, 0.0, None)

    def write(name, grade=None):
        path = tmp_path / f"{name}.csv"
        rows = zip(t, v, np.zeros_like(t) if grade is None else grade, strict=True)
        body = [f"{a:.1f},{b:.6f}" + ("" if grade is None else f",{c:g}") for a, b, c in rows]
        header = "time_seconds,speed_meters_per_second" + ("" if grade is None else ",grade")
        path.write_text(header + "\n" + "\n".join(body) + "\n")
        return path

    hill_grade = np.zeros_like(t)
    hill_grade[50] = 0.02
    flat, hill, bare = write("flat", np.zeros_like(t)), write("hill", hill_grade), write("bare")
    assert read_cycle_file(flat).grade is None
    kept = read_cycle_file(hill).grade
    assert kept is not None and kept[50] == 0.02 and np.count_nonzero(kept) == 1
    e_flat = simulate(read_cycle_file(flat), BASE).summary["energy_kWh"]
    assert e_flat == simulate(read_cycle_file(bare), BASE).summary["energy_kWh"]
    assert simulate(read_cycle_file(hill), BASE).summary["energy_kWh"] > e_flat
    # a constant non-zero grade is a hill throughout, not a flat road
    uphill = write("uphill", np.full_like(t, 0.03))
    assert (read_cycle_file(uphill).grade == 0.03).all()
    assert simulate(read_cycle_file(uphill), BASE).summary["energy_kWh"] > e_flat

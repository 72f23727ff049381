"""Identification out of the box (issue 13): recovery and interval coverage on synthetic drives,
the screening rules, the physical-by-construction intervals, the consistency gate of ``fit``,
cross-validation and actuator masking.

The synthetic drives are generated here, independently of evtherm: the current from the
paper's Eq. 9-13 written out below, the temperature by the closed-form solution of the heat
balance ``C dT/dt = R i^2 + C_e i (T + 273.15) - UA (T - T_amb) - Q_0`` over each step with the
current held (a linear ODE with constant coefficients).
"""

from __future__ import annotations

import json

import numpy as np
import pandas as pd
import pytest

from evtherm.cli import main
from evtherm.errors import DataError
from evtherm.identify import identify
from evtherm.identify.data import DriveArrays
from evtherm.io import load_drives
from evtherm.params import load_params, read_params
from modelsets import PAPER_TERMS

TRUE_VEHICLE = {
    "vehicle.drag_coefficient": 0.28,
    "vehicle.rolling_resistance": 0.009,
    "powertrain.aux_current_A": 3.0,
    "powertrain.efficiency_drive": 0.85,
    "powertrain.efficiency_regen": 1.15,
}
TRUE_THERMAL = {
    "thermal.conductance_W_K": 15.0,
    "thermal.resistance_ohm": 0.12,
    "thermal.heat_offset_W": 5.0,
}
MASS, AREA, RHO, G, K_ROT = 1300.0, 2.38, 1.2, 9.81, 1.05
C_THERM, VOLTAGE = 2.2e5, 360.0


def _base():
    values = {
        "vehicle.mass_kg": MASS, "vehicle.frontal_area_m2": AREA,
        "vehicle.air_density_kg_m3": RHO, "vehicle.gravity_m_s2": G,
        "vehicle.rotating_mass_factor": K_ROT, "thermal.heat_capacity_J_K": C_THERM,
        "thermal.entropic_V_K": 0.0, "battery.voltage_V": VOLTAGE,
        # start values away from the truth
        "vehicle.drag_coefficient": 0.35, "vehicle.rolling_resistance": 0.012,
        "powertrain.aux_current_A": 1.0, "powertrain.efficiency_drive": 0.9,
        "powertrain.efficiency_regen": 1.3, "thermal.conductance_W_K": 8.0,
        "thermal.resistance_ohm": 0.05, "thermal.heat_offset_W": 0.0,
    }  # fmt: skip
    # the truth of these drives is the paper's model at a constant voltage: every term of issue
    # 11 off and no voltage curve (the preset has them since its re-identification)
    paper = {**PAPER_TERMS, "battery.voltage_curve": None}
    return load_params("bmw-i3-60ah").with_values({**paper, **values})


def _speed(n: int, seed: int) -> np.ndarray:
    rng = np.random.default_rng(seed)
    t = np.arange(n, dtype=float)
    wobble = np.convolve(rng.normal(0, 1.5, n), np.ones(15) / 15, mode="same")
    v = 12 + 9 * np.sin(2 * np.pi * t / (300 + 40 * seed)) + 6 * np.sin(2 * np.pi * t / 47)
    phase = t % 600
    stops = np.clip((phase - 40) / 15, 0, 1) * np.clip((600 - phase) / 15, 0, 1)
    v = np.clip(v + wobble, 0.0, None) * stops  # a stop every 10 min, ramps of 15 s
    return v


def _true_current(t, v, grade=None):
    """Eq. 9 (force) and Eq. 12-13 (current), written out; backward-difference acceleration."""
    a = np.zeros_like(v)
    a[1:] = np.diff(v) / np.diff(t)
    alpha = np.zeros_like(v) if grade is None else np.arctan(grade)
    p = TRUE_VEHICLE
    force = (MASS * (K_ROT * a + G * np.sin(alpha))
             + MASS * p["vehicle.rolling_resistance"] * G * np.cos(alpha) * (v > 0)
             + p["vehicle.drag_coefficient"] * AREA * RHO * v * np.abs(v) / 2)  # fmt: skip
    eff = np.where(force > 0, p["powertrain.efficiency_drive"], p["powertrain.efficiency_regen"])
    return p["powertrain.aux_current_A"] + force * v / (VOLTAGE * eff)


def _true_temperature(t, i, ambient, t0):
    """Closed form of the heat balance over each step (current and ambient held)."""
    ua, r, q0 = (TRUE_THERMAL[k] for k in ("thermal.conductance_W_K", "thermal.resistance_ohm",
                                            "thermal.heat_offset_W"))  # fmt: skip
    temp = np.empty_like(t)
    temp[0] = t0
    for j in range(1, t.size):
        dt = t[j] - t[j - 1]
        t_eq = ambient + (r * i[j - 1] ** 2 - q0) / ua  # C_e = 0
        temp[j] = t_eq + (temp[j - 1] - t_eq) * np.exp(-ua * dt / C_THERM)
    return temp


def _clean_drives(n_drives=3, n=5400):
    """Time, speed, model current and ambient of each synthetic drive."""
    out = []
    for k in range(n_drives):
        t = np.arange(n, dtype=float)
        v = _speed(n, k + 1)
        out.append((t, v, _true_current(t, v), 15.0 + 8 * k))
    return out


def _arrays(clean, rng, i_noise=2.0, t_noise=0.05):
    """Drives of one noise draw. The current deviates from the model current by a white
    process (what the vehicle model does not explain, e.g. the driver): it is the true current
    and heats the pack; the temperature is measured with white noise."""
    drives = []
    for k, (t, v, i_model, amb) in enumerate(clean):
        a = np.zeros_like(v)
        a[1:] = np.diff(v) / np.diff(t)
        i = i_model + rng.normal(0, i_noise, t.size)
        temp = _true_temperature(t, i, amb, amb + 2.0) + rng.normal(0, t_noise, t.size)
        drives.append(DriveArrays(
            name=f"d{k}", time_s=t, speed_mps=v, accel_mps2=a, grade=np.zeros_like(t),
            current_A=i, voltage_V=np.full(t.size, VOLTAGE), temperature_C=temp,
            ambient_C=np.full(t.size, amb),
        ))  # fmt: skip
    return drives


FREE = [*TRUE_VEHICLE, *TRUE_THERMAL]


def test_recovered_within_intervals_and_coverage_over_50_noise_draws():
    """95 % intervals cover the truth in 88-99 % of 50 seeded draws x 8 parameters; none
    reaches zero for a positive parameter."""
    clean = _clean_drives()
    base = _base()
    truth = {**TRUE_VEHICLE, **TRUE_THERMAL}
    hits, total = 0, 0
    for seed in range(50):
        ident = identify(_arrays(clean, np.random.default_rng(100 + seed)), base, free=FREE,
                         check=False)  # fmt: skip
        for stage in ident.stages:
            for key in stage.names:
                if key not in truth:
                    continue
                lo, hi = stage.interval95[key]
                hits += lo <= truth[key] <= hi
                total += 1
                if key != "thermal.heat_offset_W":
                    assert lo > 0, (key, lo)
    assert total == 50 * len(truth)
    coverage = hits / total
    assert 0.88 <= coverage <= 0.99, coverage


def test_one_draw_recovers_each_parameter_within_its_errors():
    """Within 3.5 standard errors each (8 parameters: a false alarm about once in 500)."""
    ident = identify(_arrays(_clean_drives(), np.random.default_rng(7)), _base(), free=FREE)
    truth = {**TRUE_VEHICLE, **TRUE_THERMAL}
    seen = set()
    for stage in ident.stages:
        for key in stage.names:
            if key in truth:
                seen.add(key)
                err = abs(stage.values[key] - truth[key])
                assert err < 3.5 * stage.stderr[key], (key, stage.values[key], truth[key])
    assert seen == set(truth)
    assert ident.physical


def test_positive_parameter_interval_stays_above_zero_when_unresolved():
    """A resistance the data barely see (tiny current): log coordinates keep the interval
    positive (a linear interval would be value +- a large error, through zero)."""
    rng = np.random.default_rng(3)
    drives = _arrays(_clean_drives(1, 1800), rng)
    for d in drives:
        d.current_A = d.current_A * 0.05
    ident = identify(drives, _base(), free=["thermal.conductance_W_K", "thermal.resistance_ohm"],
                     check=False)  # fmt: skip
    lo, hi = ident.stage("thermal").interval95["thermal.resistance_ohm"]
    assert 0 < lo < hi


def test_default_free_set_fixes_what_the_data_cannot_resolve():
    """With the default free set, a parameter the data do not resolve is fixed at its base
    value and the reason recorded; an explicit free set is left as given."""
    rng = np.random.default_rng(5)
    drives = _arrays(_clean_drives(1, 1800), rng)
    for d in drives:
        d.current_A = 2.0 + d.current_A * 0.02  # hardly any ohmic heat: R not resolved
        d.temperature_C = d.temperature_C + rng.normal(0, 0.5, len(d))
        d.speed_mps = np.zeros_like(d.speed_mps)  # parked: only the thermal stage can run
    ident = identify(drives, _base())
    assert "speed_mps" in ident.left_out["vehicle+current"]["d0"]
    assert ident.fixed_by_data
    for key, why in ident.fixed_by_data.items():
        assert ident.params.get(key) == _base().get(key)
        assert any(f"{key} fixed at its base value" in n for n in ident.notes)
        assert "separable" in why or "standard error" in why or "bound" in why
    assert ident.stage("thermal").names  # what stays free is identified
    explicit = identify(drives, _base(), free=["thermal.conductance_W_K",
                                               "thermal.resistance_ohm"])  # fmt: skip
    assert explicit.fixed_by_data == {}


# ---------------------------------------------------------------------------------------------
# Screening rules: each test fails without its rule.


def _csv(path, frame):
    frame.to_csv(path, index=False)
    return str(path)


def _frame(seed=1, n=1800):
    rng = np.random.default_rng(seed)
    (d,) = _arrays([_clean_drives(seed, n)[seed - 1]], rng, i_noise=1.0)
    return pd.DataFrame({
        "time_s": d.time_s, "speed_mps": d.speed_mps, "current_A": d.current_A,
        "voltage_V": VOLTAGE + rng.normal(0, 0.5, len(d)),
        "temperature_C": np.round(d.temperature_C, 1), "ambient_C": d.ambient_C,
        "soc_pct": 90 - np.cumsum(d.current_A) / 3600 / 60 * 100,
    })  # fmt: skip


@pytest.mark.parametrize(
    ("column", "value", "expected"),
    [("temperature_C", -500.0, "between -60 and 100 C"),
     ("ambient_C", 150.0, "between -60 and 100 C"),
     ("soc_pct", 120.0, "between 0 and 100 %")],
)  # fmt: skip
def test_out_of_range_channel_is_refused_at_load(tmp_path, column, value, expected):
    frame = _frame()
    frame.loc[100, column] = value
    path = _csv(tmp_path / "drive.csv", frame)
    with pytest.raises(DataError, match=expected) as err:
        load_drives([path])
    assert "drive.csv" in str(err.value) and f"'{column}'" in str(err.value)
    assert "line 102" in str(err.value)  # header is line 1, row 100 is line 102


def test_fit_on_a_minus_500_C_trip_exits_2_and_writes_nothing(tmp_path, capsys):
    frame = _frame()
    frame.loc[10:20, "temperature_C"] = -500.0
    path = _csv(tmp_path / "drive.csv", frame)
    out = tmp_path / "fit" / "x.toml"
    assert main(["fit", path, "--out", str(out), "--quiet"]) == 2
    assert "temperature_C" in capsys.readouterr().err
    assert not out.parent.exists()


def test_zero_current_identifies_nothing_and_writes_nothing(tmp_path, capsys):
    """The issue's case: a constant-zero current used to write aux_current_A = -11.5 and
    efficiency_regen = 20 with exit 0."""
    frame = _frame().drop(columns=["temperature_C", "soc_pct"])
    frame["current_A"] = 0.0
    path = _csv(tmp_path / "zero.csv", frame)
    out = tmp_path / "fit" / "zero.toml"
    assert main(["fit", path, "--out", str(out), "--quiet"]) == 2
    err = capsys.readouterr().err
    assert "nothing to identify" in err and "current_A" in err
    assert not out.exists()


@pytest.mark.parametrize(
    ("column", "stage"),
    [("speed_mps", "vehicle+current"), ("voltage_V", "battery (battery.voltage_V)"),
     ("soc_pct", "battery (battery.capacity_Ah)"), ("temperature_C", "thermal")],
)  # fmt: skip
def test_stuck_channel_leaves_the_drive_out_of_the_stage_that_needs_it(tmp_path, column, stage):
    good = _frame(1)
    stuck = _frame(2)
    stuck[column] = float(stuck[column].iloc[0]) if column != "speed_mps" else 10.0
    if column == "temperature_C":
        stuck["current_A"] *= 3.0  # ohmic heat would warm the pack by several kelvin
    paths = [_csv(tmp_path / "good.csv", good), _csv(tmp_path / "stuck.csv", stuck)]
    ident = identify(load_drives(paths), _base().with_values({"battery.capacity_Ah": 60.0}))
    assert "stuck" in ident.left_out[stage]
    assert column in ident.left_out[stage]["stuck"]
    assert "good" not in ident.left_out.get(stage, {})


def test_active_cooling_span_is_masked_in_the_thermal_stage(tmp_path):
    """A/C >= 1 kW while the pack is at or above 30 C: cut out, reported, the drive split."""
    frame = _frame()
    frame["temperature_C"] = frame["temperature_C"] + 20.0  # a hot pack (~37 C)
    frame["ac_power_W"] = 300.0
    frame.loc[600:900, "ac_power_W"] = 2500.0
    path = _csv(tmp_path / "hot.csv", frame)
    ident = identify(load_drives([path]), _base(), free=["thermal.conductance_W_K"])
    assert len(ident.masked) == 1 and "active cooling" in ident.masked[0]
    assert "hot: 540-960 s" in ident.masked[0]  # 60 s margin either side
    assert set(ident.stage("thermal").metrics["per_drive"]) == {"hot#1", "hot#2"}


def test_a_modelled_actuator_is_not_masked(tmp_path):
    """The hook for the cabin/HVAC model (issue 12): an actuator the thermal model has is
    fitted, not masked."""
    frame = _frame()
    frame["temperature_C"] = frame["temperature_C"] + 20.0
    frame["ac_power_W"] = 300.0
    frame.loc[600:900, "ac_power_W"] = 2500.0
    path = _csv(tmp_path / "hot.csv", frame)
    ident = identify(load_drives([path]), _base(), free=["thermal.conductance_W_K"],
                     modelled_actuators=("cooling",))  # fmt: skip
    assert ident.masked == []
    assert set(ident.stage("thermal").metrics["per_drive"]) == {"hot"}


# ---------------------------------------------------------------------------------------------
# The consistency gate, cross-validation, folders


def _hot_frame():
    """A pack heated at rest by 400 W from nowhere (Q_0 = -400 W): an unphysical set."""
    t = np.arange(3600.0)
    temp = 20.0 + (400.0 / 15.0) * (1 - np.exp(-15.0 * t / C_THERM))
    return pd.DataFrame({
        "time_s": t, "speed_mps": 0.0, "current_A": 3.0 + 0.5 * np.sin(t / 50),
        "voltage_V": VOLTAGE, "temperature_C": temp, "ambient_C": 20.0,
    })  # fmt: skip


def test_fit_exits_1_on_an_unphysical_set_unless_allowed(tmp_path, capsys):
    path = _csv(tmp_path / "hot.csv", _hot_frame())
    out = tmp_path / "fit" / "hot.toml"
    args = ["fit", path, "--free", "thermal.heat_offset_W", "--set",
            "thermal.conductance_W_K=15", "--set", "thermal.heat_capacity_J_K=220000",
            "--set", "thermal.entropic_V_K=0", "--set", "thermal.ambient_C=20",
            "--quiet", "--no-figures", "--out", str(out)]  # fmt: skip
    assert main(args) == 1
    err = capsys.readouterr().err
    assert "not physical" in err and "--allow-unphysical" in err
    assert not out.exists()
    assert main([*args, "--allow-unphysical"]) == 0
    assert read_params(out).thermal.heat_offset_W == pytest.approx(-400.0, rel=0.02)
    report = (out.parent / "hot-report.md").read_text()
    assert "NOT PHYSICAL" in report and "--allow-unphysical" in report


def _base_file(tmp_path) -> str:
    """The model the drives were made with as a parameter file (the fit's base): the default
    preset has terms (R(T), losses) these drives do not."""
    from evtherm.params import write_params

    path = tmp_path / "base.toml"
    write_params(_base().with_values({"battery.capacity_Ah": 60.0}), path)
    return str(path)


def test_fit_cv_writes_held_out_metrics_per_fold_and_overall(tmp_path):
    paths = [_csv(tmp_path / f"d{k}.csv", _frame(1 + (k % 2))) for k in range(4)]
    out = tmp_path / "cv" / "set.toml"
    assert main(["fit", *paths, "--cv", "2", "--quiet", "--no-figures", "--out", str(out),
                 "--params", _base_file(tmp_path)]) == 0  # fmt: skip
    doc = json.loads((out.parent / "metrics.json").read_text())
    assert doc["k"] == 2 and len(doc["folds"]) == 2
    assert doc["folds"][0]["held_out"] == ["d0", "d2"]
    assert doc["folds"][1]["fit_drives"] == ["d0", "d2"]
    for mode in ("current", "speed"):
        assert set(doc["overall"][mode]["drives"]) == {"d0", "d1", "d2", "d3"}
        assert doc["overall"][mode]["summary"]["temperature_rmse_C"]["median"] < 0.5
    assert "Cross-validation (2 folds by drive)" in (out.parent / "set-report.md").read_text()
    assert main(["fit", *paths, "--cv", "9", "--quiet", "--out", str(tmp_path / "b.toml")]) == 2


def test_fit_reads_every_file_of_a_folder(tmp_path):
    data = tmp_path / "data"
    data.mkdir()
    for k in range(2):
        _csv(data / f"d{k}.csv", _frame(1 + k))
    out = tmp_path / "fit" / "set.toml"
    assert main(["fit", str(data), "--quiet", "--no-figures", "--out", str(out),
                 "--params", _base_file(tmp_path)]) == 0  # fmt: skip
    report = json.loads((out.parent / "set-report.json").read_text())
    assert report["drives"] == ["d0", "d1"]


def test_readme_fit_example_gives_a_set_that_passes_check(tmp_path):
    """The README's fit example (real data; skipped without ../shared/data)."""
    from datapaths import REPO, SHARED_DATA, require
    from evtherm.check import check_params

    trips = require(SHARED_DATA / "bmw-i3-tum")
    out = tmp_path / "fit" / "i3.toml"
    args = ["fit", str(trips / "TripA01.csv.gz"), str(trips / "TripA03.csv.gz"),
            "--params", str(REPO / "scripts" / "identify_i3_base.toml"), "--resample", "1",
            "--out", str(out), "--quiet", "--no-figures"]  # fmt: skip
    assert main(args) == 0
    params = read_params(out)
    assert check_params(params).consistent
    assert main(["check", "--params", str(out)]) == 0
    assert params.thermal.resistance_ohm > 0

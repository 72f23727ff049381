"""The presets' issue 11 values against the data they come from (read here independently)."""

from __future__ import annotations

import csv
import math
from pathlib import Path

import numpy as np
import pytest

from datapaths import SHARED_DATA, require
from evtherm import load_params
from evtherm.cycles import load_cycle

LBF_N = 4.4482216152605
MPH_MPS = 0.44704
LB_KG = 0.45359237


def _epa_leaf_rows() -> list[dict]:
    path = require(SHARED_DATA / "epa-test-car-list" / "13tstcar.csv")
    with path.open(encoding="latin-1", newline="") as fh:
        rows = [
            r
            for r in csv.DictReader(fh)
            if "LEAF" in r["Represented Test Veh Model"].upper()
            and r["Test Procedure Description"].startswith("Charge Depleting")
        ]
    assert rows, "no 2013 Leaf rows in the EPA list"
    return rows


def test_leaf_road_load_and_mass_are_the_epa_test_car_list():
    rows = _epa_leaf_rows()
    configs = {(r["Test Vehicle ID"], r["Test Veh Configuration #"]): r for r in rows}
    mean = {
        key: float(np.mean([float(r[col]) for r in configs.values()]))
        for key, col in (
            ("A", "Target Coef A (lbf)"),
            ("B", "Target Coef B (lbf/mph)"),
            ("C", "Target Coef C (lbf/mph**2)"),
            ("etw", "Equivalent Test Weight (lbs.)"),
        )
    }
    v = load_params("nissan-leaf-2013").vehicle
    assert v.uses_road_load
    assert v.road_load_A_N == pytest.approx(mean["A"] * LBF_N, rel=1e-4)
    assert v.road_load_B_N_per_mps == pytest.approx(mean["B"] * LBF_N / MPH_MPS, rel=1e-3)
    assert v.road_load_C_N_per_mps2 == pytest.approx(mean["C"] * LBF_N / MPH_MPS**2, rel=1e-3)
    assert v.mass_kg == pytest.approx(mean["etw"] * LB_KG, rel=1e-4)


def test_leaf_epa_highway_uses_more_energy_per_km_than_the_city():
    """The premise of the rebuilt preset: EPA's own numbers put highway above city."""
    rows = _epa_leaf_rows()
    wall = {}
    for test in ("UDDS", "Highway"):
        mpge = [
            float(r["RND_ADJ_FE"]) for r in rows if r["Test Procedure Description"].endswith(test)
        ]
        wall[test] = float(np.mean([33705.0 / m for m in mpge]))
    assert 1.2 < wall["Highway"] / wall["UDDS"] < 1.3


def _step_resistance(name: str) -> tuple[float, float]:
    """Mean pack temperature and ``-dV/dI`` over 1 s steps of more than 30 A, from the raw log.

    Reads the TU Munich CSV with the csv module and averages the 10 Hz samples to 1 s bins here
    (no evtherm loader involved).
    """
    import gzip

    path = require(SHARED_DATA / "bmw-i3-tum" / f"{name}.csv.gz")
    with gzip.open(path, "rt", encoding="latin-1") as fh:
        reader = csv.reader(fh, delimiter=";")
        header = next(reader)
        col = {h.split("[")[0].strip(): k for k, h in enumerate(header)}
        t_k, i_k, u_k, temp_k = (
            col["Time"],
            col["Battery Current"],
            col["Battery Voltage"],
            col["Battery Temperature"],
        )
        data = np.array(
            [[float(r[t_k]), float(r[i_k]), float(r[u_k]), float(r[temp_k])] for r in reader]
        )
    t, cur, volt, temp = data.T
    cur = -cur  # the log: positive = charging
    bins = np.floor(t - t[0]).astype(int)
    n = np.bincount(bins)
    keep = n > 0
    i1 = (np.bincount(bins, cur) / np.maximum(n, 1))[keep]
    u1 = (np.bincount(bins, volt) / np.maximum(n, 1))[keep]
    d_i, d_u = np.diff(i1), np.diff(u1)
    sel = np.abs(d_i) > 30.0
    assert sel.sum() >= 20, f"{name}: too few current steps to read a resistance"
    return float(np.mean(temp)), float(-np.sum(d_u[sel] * d_i[sel]) / np.sum(d_i[sel] ** 2))


@pytest.mark.parametrize("trip", ["TripA10", "TripB19", "TripB23"])
def test_i3_arrhenius_resistance_holds_on_trips_it_was_not_fitted_on(trip):
    temp_C, r_measured = _step_resistance(trip)
    b = load_params("bmw-i3-60ah").battery
    factor = math.exp(
        b.activation_energy_J_mol
        / 8.314
        * (1 / (temp_C + 273.0) - 1 / (b.reference_temperature_C + 273.0))
    )
    assert b.resistance_ohm * factor == pytest.approx(r_measured, rel=0.10)


def _fine_cycle(name: str, step_s: float = 0.1):
    from evtherm.cycles import Cycle

    path = require(SHARED_DATA / "cycles" / f"{name}.csv")
    with path.open(newline="") as fh:
        rows = list(csv.reader(fh))[1:]
    t = np.array([float(r[0]) for r in rows])
    v = np.array([float(r[1]) for r in rows])
    tf = np.arange(t[0], t[-1] + 0.5 * step_s, step_s)
    return Cycle(time_s=tf, speed_mps=np.interp(tf, t, v), name=name)


@pytest.mark.parametrize("fine", [False, True], ids=["named-cycle-1s", "cycle-at-0.1s"])
def test_default_leaf_reproduces_its_epa_tests_within_5_percent(fine):
    """Battery energy per km on UDDS and HWFET (the named 1 s cycles a user runs, and the same
    cycles at 0.1 s; 25 C) against the EPA's wall energy of the same car times the charger
    efficiency 0.86 (FASTSim's chg_eff for the Leaf); highway above city as in the EPA's
    numbers."""
    from evtherm import simulate

    rows = _epa_leaf_rows()
    params = load_params("nissan-leaf-2013")
    model = {}
    for cycle, test in (("udds", "UDDS"), ("hwfet", "Highway")):
        mpge = [
            float(r["RND_ADJ_FE"]) for r in rows if r["Test Procedure Description"].endswith(test)
        ]
        battery_wh_per_km = 0.86 * float(np.mean([33705.0 / m for m in mpge])) / 1.609344
        # the named cycle a user runs (`--cycle udds` with the cycles directory)
        named = load_cycle(cycle, cycles_dir=require(SHARED_DATA / "cycles"))
        drive = _fine_cycle(cycle) if fine else named
        res = simulate(drive, params, t0_C=25.0, soc0_pct=90.0, ambient_C=25.0)
        model[cycle] = res.summary["consumption_Wh_per_km"]
        assert model[cycle] == pytest.approx(battery_wh_per_km, rel=0.05), cycle
    assert model["hwfet"] > model["udds"]


def test_dyno_loss_file_predicts_every_dyno_test_within_5_percent_at_the_files_own_rate():
    """``scripts/dyno-losses.toml`` (identified by ``scripts/fit_dyno_losses.py``) against all
    17 dyno tests from speed, at the workbooks' own 20 Hz as ``evtherm validate`` runs them
    without ``--resample`` (issue 11's target), and averaged to 1 Hz: the measured battery
    energy is integrated here from the logged voltage and current, not taken from the
    validation's metrics. Before the file selected the interval rows, losses fitted at 1 s
    came out 5-18 % low on the stop-and-go tests at 20 Hz."""
    from evtherm.io import load_bev_dyno, resample
    from evtherm.validate import validate_drive

    folder = require(SHARED_DATA / "bev-dyno" / "UDDS_HWY_US06_NYCC_CSS")
    params = load_params(Path(__file__).resolve().parents[1] / "scripts" / "dyno-losses.toml")
    paths = sorted(folder.glob("*.xlsx"))
    assert len(paths) == 17
    errors = {}
    for path in paths:
        native = load_bev_dyno(path)[0]
        for rate, drive in (("20 Hz", native), ("1 Hz", resample(native, 1.0))):
            data = drive.data
            t = data["time_s"].to_numpy(float)
            p = (data["voltage_V"] * data["current_A"]).to_numpy(float)
            measured_Wh = float(np.sum(p[:-1] * np.diff(t))) / 3600.0
            model_Wh = float(validate_drive(drive, params, "speed").model["energy_Wh"][-1])
            errors[path.stem, rate] = 100.0 * (model_Wh / measured_Wh - 1.0)
    worst = max(errors, key=lambda k: abs(errors[k]))
    assert all(abs(e) <= 5.0 for e in errors.values()), (worst, errors[worst], errors)
    # the same set at both rates: the kinetic energy does not depend on the step
    for path in paths:
        assert abs(errors[path.stem, "20 Hz"] - errors[path.stem, "1 Hz"]) < 1.0, path.stem

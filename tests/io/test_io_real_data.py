"""Every BMW i3 trip and every dynamometer workbook in ../shared/data loads and makes sense.

Skipped when the shared data are absent. The workbooks take about 15 s to read (about 45 s on
a cold CI machine), so each data set is loaded once per module, and the default run reads one
workbook of each kind (:data:`DYNO_DEFAULT`); ``EVTHERM_DEEP=1`` reads all 17 and checks the
campaign as a whole.
"""

from __future__ import annotations

import time
import warnings
from pathlib import Path

import numpy as np
import pytest

from datapaths import SHARED_DATA
from deep import DEEP
from evtherm.io import detect_format, load_drives, resample

DATA = SHARED_DATA
I3_DIR = DATA / "bmw-i3-tum"
DYNO_DIR = DATA / "bev-dyno" / "UDDS_HWY_US06_NYCC_CSS"

#: The workbooks the default run reads: the two UDDS runs with duplicated channels, and one
#: each of the constant-speed, US06, highway and NYCC tests.
DYNO_DEFAULT = ["01_UDDS 01", "02_UDDS 02", "03_CS_50 01", "06_US06 1", "07_HWYFET 1", "10_NYCC 1"]

#: Distance of each schedule [km] (FASTSim cycles in ../shared/data/cycles; NYCC published).
CYCLE_KM = {"UDDS": 11.99, "HWY": 16.51, "US06": 12.89, "NYCC": 1.90}


def _load_dir(directory: Path, names: list[str] | None = None):
    if not directory.is_dir():
        pytest.skip(f"shared data not found at {directory} (expected ../shared/data)")
    start = time.perf_counter()
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        drives = load_drives(directory if names is None else _dyno_files(names))
    return drives, [str(w.message) for w in caught], time.perf_counter() - start


@pytest.fixture(scope="module")
def i3():
    return _load_dir(I3_DIR)


def _dyno_files(names=None):
    files = sorted(DYNO_DIR.glob("*.xlsx"))
    return files if names is None else [f for f in files if f.stem in names]


@pytest.fixture(scope="module")
def dyno():
    return _load_dir(DYNO_DIR, None if DEEP else DYNO_DEFAULT)


def test_i3_every_trip(i3):
    drives, caught, _ = i3
    files = sorted(I3_DIR.glob("Trip*.csv.gz"))
    assert len(drives) == len(files) > 0
    assert [d.name for d in drives] == [f.name.removesuffix(".csv.gz") for f in files]
    # the data set's index is read as each trip's metadata, not warned about (issue 13)
    assert not any("overview.csv" in w for w in caught)
    assert all("target_cabin_temperature_C" in d.meta for d in drives)
    expected = {
        "time_s",
        "speed_mps",
        "accel_mps2",
        "grade",
        "elevation_m",
        "current_A",
        "voltage_V",
        "power_W",
        "temperature_C",
        "ambient_C",
        "soc_pct",
        "heater_power_W",
        "ac_power_W",
        "aux_power_W",
        "cabin_C",
    }
    # the heater-core coolant temperature (the heater loop, issue 12): the winter trips and
    # TripA01, A02, A23, A24 log it
    with_core = {f"TripA{n:02d}" for n in (1, 2, 23, 24)} | {
        d.name for d in drives if d.name.startswith("TripB")
    }
    for d in drives:
        assert d.format == "bmw-i3-tum"
        core = {"heater_core_C"} if d.name in with_core else set()
        assert set(d.data.columns) == expected | core, d.name
        assert d.meta["sample_rate_hz"] == pytest.approx(10.0, rel=1e-6)
        assert np.isfinite(d.data.to_numpy()).all(), d.name
        # Discharge positive: a drive draws charge on balance, and current follows traction.
        assert d.data["current_A"].mean() > 0, d.name
        assert d.meta["current_vs_traction_power_corr"] > 0.5, d.name
        assert d.data["soc_pct"].iloc[-1] < d.data["soc_pct"].iloc[0], d.name
        assert 300 < d.data["voltage_V"].min() and d.data["voltage_V"].max() < 420, d.name
        assert -10 < d.data["temperature_C"].min() and d.data["temperature_C"].max() < 50
        assert np.abs(d.data["grade"]).max() <= 0.3
        # Agrees with overview.csv: distance, battery temperature and SOC at the start.
        assert d.meta["distance_km"] == pytest.approx(d.meta["overview_distance_km"], rel=0.01)
        start = d.meta["initial_state"]
        assert start["temperature_C"] == pytest.approx(
            d.meta["overview_battery_temperature_start_C"], abs=1.0
        )
        assert start["soc_pct"] == pytest.approx(d.meta["overview_soc_start_pct"], abs=1.5)
        assert start["ambient_C"] == pytest.approx(d.meta["overview_ambient_start_C"], abs=1.0)


def test_i3_winter_trips_heat(i3):
    drives, _, _ = i3
    winter = [d for d in drives if d.meta["season"] == "winter"]
    assert winter and all(d.data["heater_power_W"].mean() > 500 for d in winter)
    assert all(d.data["ambient_C"].median() < 15 for d in winter)


def test_i3_known_oddities_are_noted(i3):
    drives, _, _ = i3
    by_name = {d.name: d for d in drives}
    if "TripB02" in by_name:
        (a, b), *_ = by_name["TripB02"].meta["interpolated_segments_s"]
        assert a == pytest.approx(39.3, abs=0.5) and b == pytest.approx(199.1, abs=0.5)
    if "TripA06" in by_name:
        assert "heater_power_W" in by_name["TripA06"].meta.get("suspect_channels", {})


def test_i3_resample_to_1hz(i3):
    drives, _, _ = i3
    d = drives[0]
    r = resample(d, 1.0)
    assert len(r.data) == pytest.approx(d.duration_s, abs=2)
    # Charge is conserved by block averaging (whole bins of 10 samples).
    n = (len(d.data) // 10) * 10
    assert r.data["current_A"].iloc[: n // 10].sum() == pytest.approx(
        d.data["current_A"].iloc[:n].sum() / 10, rel=1e-9
    )


def test_dyno_every_workbook(dyno):
    drives, caught, _ = dyno
    files = _dyno_files(None if DEEP else DYNO_DEFAULT)
    assert len(drives) == len(files) == (17 if DEEP else len(DYNO_DEFAULT))
    assert {d.meta["test"] for d in drives} == {"UDDS", "HWY", "US06", "NYCC", "constant speed"}
    for d in drives:
        assert d.format == "bev-dyno"
        assert d.has(
            "time_s",
            "speed_mps",
            "speed_target_mps",
            "current_A",
            "voltage_V",
            "power_W",
            "current2_A",
            "voltage2_V",
        )
        assert d.meta["sample_rate_hz"] == pytest.approx(20.0, rel=1e-6)
        assert np.isfinite(d.data.to_numpy()).all(), d.name
        assert d.data["current_A"].mean() > 0, d.name
        assert d.meta["current_vs_traction_power_corr"] > 0.8, d.name
        assert d.meta["test"] in ("UDDS", "HWY", "US06", "NYCC", "constant speed"), d.name
        distance_km = np.sum(d.data["speed_mps"]) * 0.05 / 1000.0
        if d.meta["test"] in CYCLE_KM:
            assert distance_km == pytest.approx(CYCLE_KM[d.meta["test"]], rel=0.03), d.name
        else:
            assert d.meta["actual_plateau_kmh"] == pytest.approx(
                d.meta["nominal_speed_kmh"], abs=3.0
            ), d.name


@pytest.mark.deep
def test_dyno_campaign_matches_paper_test(dyno):
    drives, _, _ = dyno
    tests = [d.meta["test"] for d in drives]
    assert tests.count("UDDS") == 4 and tests.count("HWY") == 2 and tests.count("US06") == 2
    # The pack voltage falls over the campaign as the battery is drained.
    ordered = sorted(drives, key=lambda d: d.meta["start_time"])
    assert ordered[-1].data["voltage_V"].mean() < ordered[0].data["voltage_V"].mean() - 20


def test_dyno_duplicated_channels_flagged(dyno):
    drives, caught, _ = dyno
    by_name = {d.name: d for d in drives}
    if {"01_UDDS 01", "02_UDDS 02"} <= set(by_name):
        dup = by_name["02_UDDS 02"].meta.get("duplicated_channels", [])
        assert any("speed_mps" in x["columns"] for x in dup)
        assert any("same start time" in w for w in caught)


def test_detect_real_files():
    if not DATA.is_dir():
        pytest.skip(f"shared data not found at {DATA}")
    assert detect_format(next(I3_DIR.glob("Trip*.csv.gz"))) == "bmw-i3-tum"
    assert detect_format(next(DYNO_DIR.glob("*.xlsx"))) == "bev-dyno"

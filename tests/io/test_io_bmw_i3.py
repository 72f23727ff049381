"""BMW i3 (TU Munich) loader on generated i3-like files."""

from __future__ import annotations

import gzip

import numpy as np
import pytest

from evtherm.errors import DataError
from evtherm.io import load_bmw_i3_tum


def test_current_sign_and_units(tmp_path, fx):
    ch = fx.i3_channels()
    path = fx.write_i3(tmp_path / "TripA99.csv.gz", ch)
    d = load_bmw_i3_tum(path)
    assert d.name == "TripA99" and d.format == "bmw-i3-tum"
    # The file is charge-positive: the loader gives the negative of it.
    np.testing.assert_allclose(d.data["current_A"], -ch["Battery Current [A]"], rtol=1e-6)
    assert d.data["current_A"].mean() > 0
    np.testing.assert_allclose(d.data["speed_mps"], ch["Velocity [km/h]"] / 3.6, rtol=1e-6)
    np.testing.assert_allclose(
        d.data["power_W"], d.data["voltage_V"] * d.data["current_A"], rtol=1e-12
    )
    # LIN [W] preferred over CAN [kW]; A/C kW -> W; aux = heater + A/C.
    np.testing.assert_allclose(d.data["heater_power_W"], 1500.0)
    np.testing.assert_allclose(d.data["ac_power_W"], 400.0)
    np.testing.assert_allclose(d.data["aux_power_W"], 1900.0)
    np.testing.assert_allclose(d.data["ambient_C"], 6.5)
    assert d.data["time_s"].iloc[0] == 0.0 and np.all(np.diff(d.data["time_s"]) > 0)
    assert d.meta["sample_rate_hz"] == pytest.approx(10.0)
    assert any("current_A = -1" in c for c in d.meta["conversions"])
    assert d.meta["columns"]["current_A"] == "Battery Current [A]"
    assert d.meta["current_vs_traction_power_corr"] > 0.5
    assert d.meta["initial_state"] == {"temperature_C": 20.0, "soc_pct": 80.0, "ambient_C": 6.5}


def test_heater_from_can_kw_when_no_lin(tmp_path, fx):
    header = [h for h in fx.I3_HEADER if h != "Heating Power LIN [W]"]
    d = load_bmw_i3_tum(fx.write_i3(tmp_path / "TripA98.csv.gz", header=header))
    np.testing.assert_allclose(d.data["heater_power_W"], 1500.0)
    assert any("1000 x 'Heating Power CAN [kW]'" in c for c in d.meta["conversions"])


def test_grade_from_elevation(tmp_path, fx):
    d = load_bmw_i3_tum(fx.write_i3(tmp_path / "TripA97.csv.gz"))
    g = d.data["grade"].to_numpy()
    moving = d.data["speed_mps"].to_numpy() > 5
    # The generated elevation climbs 5 m per 100 m of distance.
    np.testing.assert_allclose(g[moving], 0.05, atol=2e-3)
    # Standstill at the start: no division by ~0 distance, finite everywhere.
    assert np.all(np.isfinite(g)) and np.all(np.abs(g) <= 0.3)


def test_grade_guard_and_clip(tmp_path, fx):
    ch = fx.i3_channels()
    n = len(ch["Time [s]"])
    # Elevation noise at standstill and a 10 m jump: must be neither inf nor beyond the clip.
    ch["Elevation [m]"] = ch["Elevation [m]"] + np.where(np.arange(n) % 2, 0.5, -0.5)
    ch["Elevation [m]"][n // 2 :] += 10.0
    d = load_bmw_i3_tum(fx.write_i3(tmp_path / "TripA96.csv.gz", ch), max_abs_grade=0.1)
    g = d.data["grade"].to_numpy()
    assert np.all(np.isfinite(g)) and np.abs(g).max() <= 0.1
    assert d.meta["grade"]["n_clipped"] > 0


def test_soc_edge_cells_filled_interior_rejected(tmp_path, fx):
    path = fx.write_i3(
        tmp_path / "TripB99.csv.gz", cells={(0, "SoC [%]"): "", (599, "SoC [%]"): ""}
    )
    d = load_bmw_i3_tum(path)
    assert np.all(np.isfinite(d.data["soc_pct"]))
    assert any("1 leading and 1 trailing" in n for n in d.meta["notes"])
    bad = fx.write_i3(tmp_path / "TripB98.csv.gz", cells={(100, "SoC [%]"): ""})
    with pytest.raises(DataError, match=r"'SoC \[%\]' \(soc_pct\).*line 102"):
        load_bmw_i3_tum(bad)


def test_missing_column_named_with_suggestion(tmp_path, fx):
    header = [h if h != "Battery Current [A]" else "Battery Curent [A]" for h in fx.I3_HEADER]
    path = fx.write_i3(tmp_path / "TripA95.csv.gz", header=header)
    with pytest.raises(DataError) as err:
        load_bmw_i3_tum(path)
    msg = str(err.value)
    assert "TripA95.csv.gz" in msg and "'Battery Current [A]'" in msg
    assert "did you mean 'Battery Curent [A]'" in msg


def test_time_not_increasing_names_row(tmp_path, fx):
    path = fx.write_i3(tmp_path / "TripA94.csv.gz", cells={(50, "Time [s]"): "4.8"})
    with pytest.raises(DataError, match=r"'Time \[s\]'.*not strictly increasing.*line 52"):
        load_bmw_i3_tum(path)


def test_text_in_cell_names_row(tmp_path, fx):
    path = fx.write_i3(tmp_path / "TripA93.csv.gz", cells={(7, "Battery Voltage [V]"): "n/a"})
    # 'n/a' (like 'nan', 'NA', 'null') is a missing value, not text; still an error, row named
    with pytest.raises(DataError, match=r"'Battery Voltage \[V\]' \(voltage_V\) holds a missing"):
        load_bmw_i3_tum(path)


def test_not_gzip_with_gz_name(tmp_path, fx):
    path = fx.write_i3(tmp_path / "TripA92.csv.gz", compress=False)
    with pytest.raises(DataError, match="not gzip-compressed"):
        load_bmw_i3_tum(path)
    # Without the .gz name, an uncompressed trip loads.
    plain = fx.write_i3(tmp_path / "TripA92.csv", compress=False)
    assert load_bmw_i3_tum(plain).name == "TripA92"


def test_wrong_delimiter_hint(tmp_path, fx):
    path = fx.write_i3(tmp_path / "TripA91.csv.gz", delimiter=",")
    with pytest.raises(DataError, match=r"semicolon.*comma \(','\)-separated"):
        load_bmw_i3_tum(path)


def test_empty_and_header_only(tmp_path, fx):
    empty = tmp_path / "TripA90.csv.gz"
    empty.write_bytes(gzip.compress(b""))
    with pytest.raises(DataError, match="empty"):
        load_bmw_i3_tum(empty)
    header_only = tmp_path / "TripA89.csv.gz"
    header_only.write_bytes(gzip.compress(";".join(fx.I3_HEADER).encode("latin-1") + b"\r\n"))
    with pytest.raises(DataError, match="header but no data rows"):
        load_bmw_i3_tum(header_only)


def test_interpolated_gap_and_overview(tmp_path, fx):
    ch = fx.i3_channels(n=1200)
    sl = slice(300, 500)
    for key in ("Battery Current [A]", "Velocity [km/h]"):
        x = ch[key]
        x[sl] = np.linspace(x[sl.start], x[sl.stop] + 7.0, sl.stop - sl.start)
    path = fx.write_i3(tmp_path / "TripB50.csv.gz", ch)
    (tmp_path / "overview.csv").write_text(
        "Trip,Date,Route/Area,Weather,Battery State of Charge (Start),Distance [km],Note\n"
        "TripB50,2019_12_08_09-38-26,FTMRoute,sunny,0.674,19.3977,Sunday\n",
        encoding="utf-8",
    )
    d = load_bmw_i3_tum(path)
    assert d.meta["interpolated_segments_s"] and d.meta["interpolated_segments_s"][0][0] == 30.0
    assert d.meta["start_time"] == "2019-12-08T09:38:26"
    assert d.meta["overview_soc_start_pct"] == pytest.approx(67.4)
    assert d.meta["route"] == "FTMRoute" and d.meta["season"] == "winter"


def _can_only_header(fx):
    return [h for h in fx.I3_HEADER if h != "Heating Power LIN [W]"]


def test_heater_glitches_replaced_and_counted(tmp_path, fx):
    # 400 s at 10 Hz, heater off; seven 1 s bursts of 5.52 kW from zero (the summer trips' CAN
    # glitch) and a real heater that ramps to 3 kW at 100 W per sample and stays on.
    n = 4000
    ch = fx.i3_channels(n)
    t = ch["Time [s]"]
    heater_kw = np.zeros(n)
    starts = [100, 420, 900, 1500, 1800, 2100, 2400]
    for s in starts:
        heater_kw[s : s + 10] = 5.52
    ramp = np.clip((t - 300.0) * 1.0, 0.0, 3.0)  # 0.1 kW per 0.1 s from t = 300 s
    heater_kw = heater_kw + ramp
    ch["Heating Power CAN [kW]"] = heater_kw
    ch["AirCon Power [kW]"] = np.zeros(n)
    path = fx.write_i3(tmp_path / "TripA95.csv.gz", ch, header=_can_only_header(fx))
    d = load_bmw_i3_tum(path)
    h = d.data["heater_power_W"].to_numpy()
    # every glitch gone, the ramp and the heater on kept exactly
    np.testing.assert_allclose(h, 1000.0 * ramp, atol=1e-6)
    glitches = d.meta["heater_glitches"]
    assert glitches["count"] == len(starts)
    # energy removed: 7 bursts x 5520 W x 1 s
    assert glitches["energy_Wh"] == pytest.approx(len(starts) * 5520.0 * 1.0 / 3600.0)
    assert any("7 glitches" in c for c in d.meta["conversions"])
    assert "heater_power_W" not in d.meta.get("suspect_channels", {})
    # off on request: the channel as logged
    raw = load_bmw_i3_tum(path, heater_glitch_step_W=None)
    np.testing.assert_allclose(raw.data["heater_power_W"], 1000.0 * heater_kw, atol=1e-6)
    assert "heater_glitches" not in raw.meta


def test_heater_rise_that_stays_is_not_a_glitch(tmp_path, fx):
    # a 5 kW step that lasts 4 s (longer than the 3 s of a glitch) and one from 1 kW that stays
    n = 1200
    ch = fx.i3_channels(n)
    heater_kw = np.zeros(n)
    heater_kw[200:240] = 5.0
    heater_kw[600:] = 1.0
    heater_kw[800:] = 4.0
    ch["Heating Power CAN [kW]"] = heater_kw
    d = load_bmw_i3_tum(fx.write_i3(tmp_path / "TripA94.csv.gz", ch, header=_can_only_header(fx)))
    np.testing.assert_allclose(d.data["heater_power_W"], 1000.0 * heater_kw, atol=1e-6)
    assert d.meta["heater_glitches"]["count"] == 0


def test_heater_stale_over_a_long_trip_flagged(tmp_path, fx):
    # 600 s with the heater channel stuck at 440 W (TripA18) but for glitches: stale, and the
    # A/C alone is taken as the auxiliary load by drive_arrays
    from evtherm.io.arrays import drive_arrays

    n = 6000
    ch = fx.i3_channels(n)
    heater_kw = np.full(n, 0.44)
    heater_kw[1000:1010] = 5.52
    ch["Heating Power CAN [kW]"] = heater_kw
    d = load_bmw_i3_tum(fx.write_i3(tmp_path / "TripA93.csv.gz", ch, header=_can_only_header(fx)))
    suspect = d.meta.get("suspect_channels", {})
    assert "heater_power_W" in suspect and "440 W at 100.0 %" in suspect["heater_power_W"]
    arrays = drive_arrays(d)
    np.testing.assert_allclose(arrays.aux_power_W, d.data["ac_power_W"])
    # a heater that varies is not stale; a short trip is not judged
    ch["Heating Power CAN [kW]"] = 0.44 + 0.01 * np.floor(np.arange(n) / 50.0)
    d2 = load_bmw_i3_tum(fx.write_i3(tmp_path / "TripA92.csv.gz", ch, header=_can_only_header(fx)))
    assert "heater_power_W" not in d2.meta.get("suspect_channels", {})
    d3 = load_bmw_i3_tum(fx.write_i3(tmp_path / "TripA91.csv.gz"))  # 60 s at a constant 1.5 kW
    assert "heater_power_W" not in d3.meta.get("suspect_channels", {})

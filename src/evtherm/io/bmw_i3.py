"""Loader of the BMW i3 real-driving trips of TU Munich (format ``bmw-i3-tum``).

Source: "Battery and Heating Data in Real Driving Cycles", M. Steinstraeter, T. Buberger,
D. Trifonov, Technical University of Munich, IEEE DataPort, doi:10.21227/6jr9-5235.

Each trip is one ``;``-separated, latin-1, gzip-compressed CSV sampled at 10 Hz, with a
header such as ``Time [s];Velocity [km/h];Elevation [m];...;Battery Current [A];...``. The
files come in four layouts (22, 23, 28 or 48 columns); channels are found by name. Battery
current is positive while *charging* in the files and is negated here.
"""

from __future__ import annotations

import csv
import re
from pathlib import Path

import numpy as np

from evtherm.errors import DataError
from evtherm.io.base import (
    MeasuredDrive,
    drive_name,
    fill_short_nan_runs,
    finalize_drive,
    missing_column_error,
    to_float,
)
from evtherm.io.derive import (
    DEFAULT_GRADE_WINDOW_M,
    DEFAULT_MAX_ABS_GRADE,
    distance_from_speed,
    find_interpolated_segments,
    grade_from_elevation,
)
from evtherm.io.textfile import read_text_table
from evtherm.io.units import MPS_PER_KMH

FORMAT = "bmw-i3-tum"

#: The file's column for each channel read (matched ignoring case, spaces and symbols).
I3_COLUMNS: dict[str, str] = {
    "time": "Time [s]",
    "speed": "Velocity [km/h]",
    "elevation": "Elevation [m]",
    "accel": "Longitudinal Acceleration [m/s^2]",
    "voltage": "Battery Voltage [V]",
    "current": "Battery Current [A]",
    "temperature": "Battery Temperature [°C]",
    "soc": "SoC [%]",
    "heater_lin": "Heating Power LIN [W]",
    "heater_can": "Heating Power CAN [kW]",
    "ac": "AirCon Power [kW]",
    "ambient": "Ambient Temperature [°C]",
    "cabin": "Cabin Temperature Sensor [°C]",
    "heater_core": "Coolant Temperature Heatercore [°C]",
}

_REQUIRED = ("time", "speed", "voltage", "current")

#: The cabin sensor reads no lower than 10.0 C and no higher than 39.8 C (clipped: winter trips
#: start at 10.0, sun-soaked summer trips at 39.8); readings at either end are bounds only.
CABIN_SENSOR_RANGE_C = (10.0, 39.8)

#: A trip whose heater + A/C power exceeds the battery power at standstill by more than this
#: gets its heater channel flagged as suspect [W].
HEATER_PLAUSIBILITY_MARGIN_W = 200.0

#: A heater reading that rises by more than this within one sample and falls back within
#: :data:`HEATER_GLITCH_MAX_S` is a glitch of the logger [W]. The summer trips' CAN channel
#: carries hundreds of 1 s bursts of 5.52 kW from zero that the battery never sees (its power
#: moves by 0 % of the step, median over the bursts; the LIN channel of TripA01/A02 reads 0 W
#: throughout them); a real heater ramps by at most 240 W per 0.1 s sample (every winter trip,
#: LIN channel), so the two are 17 times apart (docs/validation.md, "Issue 11").
HEATER_GLITCH_STEP_W = 2000.0
#: Longest burst taken as a glitch [s] (the bursts last 0.1-2.0 s).
HEATER_GLITCH_MAX_S = 3.0
#: A heater channel that holds one non-zero value at this share of the samples of a trip at
#: least :data:`HEATER_STALE_MIN_S` long is stale (a controlled PTC heater varies: the most
#: frequent value of a winter trip covers at most 23 % of it; the stale summer channels sit
#: at 1240, 1520, 5320, 1480 and 440 W for 98-100 % of TripA03, A05, A06, A13 and A18).
HEATER_STALE_SHARE = 0.9
HEATER_STALE_MIN_S = 300.0


def normalise_name(name: str) -> str:
    """Header key that survives encoding mix-ups of the degree sign and stray spaces."""
    return re.sub(r"[^a-z0-9%]", "", name.lower())


def trip_name(path: str | Path) -> str:
    """Trip name from a file name: ``TripA01.csv.gz`` -> ``TripA01``."""
    return drive_name(path)


def _parse_date(text: str) -> str | None:
    match = re.match(r"(\d{4})[-_](\d{2})[-_](\d{2})[_ T](\d{2})[-:](\d{2})[-:](\d{2})", text)
    if not match:
        return None
    y, mo, d, h, mi, s = match.groups()
    return f"{y}-{mo}-{d}T{h}:{mi}:{s}"


def read_overview(path: str | Path) -> dict[str, dict[str, str]]:
    """Read the data set's ``overview.csv`` (one row per trip).

    Parameters
    ----------
    path : str or pathlib.Path
        The overview file (comma-separated, UTF-8).

    Returns
    -------
    dict
        Trip name -> the row as a dict of the original column names to strings.

    Raises
    ------
    DataError
        When the file has no ``Trip`` column.
    """
    path = Path(path)
    with open(path, encoding="utf-8-sig", errors="replace", newline="") as fh:
        rows = list(csv.DictReader(fh))
    if rows and "Trip" not in rows[0]:
        raise DataError(f"{path}: overview file has no 'Trip' column")
    return {row["Trip"].strip(): {k: (v or "").strip() for k, v in row.items()} for row in rows}


def _overview_meta(row: dict[str, str]) -> dict:
    """Typed entries from an overview row (the raw row is kept too)."""

    def number(key: str) -> float | None:
        for k, v in row.items():
            if k.startswith(key):
                try:
                    return float(v)
                except ValueError:
                    return None
        return None

    soc_start = number("Battery State of Charge (Start)")
    soc_end = number("Battery State of Charge (End)")
    out = {
        "overview": dict(row),
        "start_time": _parse_date(row.get("Date", "")),
        "route": row.get("Route/Area") or None,
        "weather": row.get("Weather") or None,
        "overview_distance_km": number("Distance"),
        "overview_duration_min": number("Duration"),
        "overview_ambient_start_C": number("Ambient Temperature (Start)"),
        "overview_battery_temperature_start_C": number("Battery Temperature (Start)"),
        "overview_battery_temperature_end_C": number("Battery Temperature (End)"),
        # overview.csv gives SOC as a fraction (0.863); stored here in percent.
        "overview_soc_start_pct": None if soc_start is None else 100.0 * soc_start,
        "overview_soc_end_pct": None if soc_end is None else 100.0 * soc_end,
        "target_cabin_temperature_C": number("Target Cabin Temperature"),
        "overview_note": row.get("Note") or None,
    }
    return out


def remove_heater_glitches(
    heater_W: np.ndarray,
    time_s: np.ndarray,
    *,
    step_W: float = HEATER_GLITCH_STEP_W,
    max_s: float = HEATER_GLITCH_MAX_S,
) -> tuple[np.ndarray, int]:
    """Replace the heater channel's glitches by the value before each.

    A glitch starts where the reading rises by more than ``step_W`` within one sample and
    ends at the first sample back within ``step_W / 2`` of the value before the rise, when
    that comes within ``max_s`` seconds. A rise that does not come back in time is kept (a
    heater switching on). Non-finite readings end a glitch search and are left alone.

    Parameters
    ----------
    heater_W : numpy.ndarray
        Heater power [W], one value per sample.
    time_s : numpy.ndarray
        Sample times [s], increasing.
    step_W, max_s : float, optional
        Rise that starts a glitch [W] and longest glitch [s].

    Returns
    -------
    tuple
        The cleaned copy and the number of glitches replaced.

    Examples
    --------
    >>> t = np.arange(8) * 0.1
    >>> h = np.array([0.0, 0.0, 5520.0, 5520.0, 0.0, 0.0, 300.0, 310.0])
    >>> remove_heater_glitches(h, t)
    (array([  0.,   0.,   0.,   0.,   0.,   0., 300., 310.]), 1)
    """
    h = np.asarray(heater_W, dtype=float)
    t = np.asarray(time_s, dtype=float)
    out = h.copy()
    n = len(h)
    count = 0
    i = 1
    while i < n:
        base = h[i - 1]
        if not (h[i] - base > step_W):  # also False for NaN
            i += 1
            continue
        j = i
        while j < n and t[j] - t[i] <= max_s and h[j] > base + 0.5 * step_W:
            j += 1
        if j < n and t[j] - t[i] <= max_s and abs(h[j] - base) <= 0.5 * step_W:
            out[i:j] = base
            count += 1
            i = j
        else:
            i += 1
    return out, count


def heater_is_stale(
    heater_W: np.ndarray,
    time_s: np.ndarray,
    *,
    share: float = HEATER_STALE_SHARE,
    min_s: float = HEATER_STALE_MIN_S,
) -> tuple[bool, float, float]:
    """Whether a heater channel holds one non-zero value at ``share`` of a long trip.

    Returns ``(stale, value, share of the samples at it)``.

    Examples
    --------
    >>> t = np.arange(4000) * 0.1
    >>> heater_is_stale(np.full(4000, 440.0), t)
    (True, 440.0, 1.0)
    >>> heater_is_stale(np.linspace(0.0, 3000.0, 4000), t)[0]
    False
    """
    h = np.asarray(heater_W, dtype=float)
    t = np.asarray(time_s, dtype=float)
    finite = h[np.isfinite(h)]
    if len(finite) == 0 or len(t) < 2 or t[-1] - t[0] < min_s:
        return False, float("nan"), 0.0
    values, counts = np.unique(finite, return_counts=True)
    k = int(np.argmax(counts))
    frac = float(counts[k] / len(h))
    return bool(values[k] != 0.0 and frac >= share), float(values[k]), frac


def _fill_edges(values: np.ndarray) -> tuple[np.ndarray, int, int]:
    """Fill leading and trailing NaN runs with the nearest finite value."""
    finite = np.flatnonzero(np.isfinite(values))
    if len(finite) == 0:
        return values, 0, 0
    first, last = int(finite[0]), int(finite[-1])
    out = values.copy()
    out[:first] = values[first]
    out[last + 1 :] = values[last]
    return out, first, len(values) - 1 - last


def load_bmw_i3_tum(
    path: str | Path,
    *,
    overview: str | Path | None = "auto",
    grade_window_m: float = DEFAULT_GRADE_WINDOW_M,
    max_abs_grade: float = DEFAULT_MAX_ABS_GRADE,
    fill_soc_edges: bool = True,
    encoding: str = "latin-1",
    max_gap_s: float | str | None = "auto",
    interpolate_gaps_s: float | None = None,
    heater_glitch_step_W: float | None = HEATER_GLITCH_STEP_W,
) -> MeasuredDrive:
    """Load one BMW i3 trip of the TU Munich data set.

    Parameters
    ----------
    path : str or pathlib.Path
        A trip file, e.g. ``TripA01.csv.gz`` (gzip recognised by content; an uncompressed
        ``.csv`` works too).
    overview : str, pathlib.Path or None, optional
        The data set's ``overview.csv``. ``"auto"`` (default) uses the one next to the trip
        file when it exists; None skips it. Its row for the trip goes into ``meta``.
    grade_window_m : float, optional
        Distance window over which the elevation is differentiated into a grade [m].
    max_abs_grade : float, optional
        Bound on the derived grade magnitude [-].
    fill_soc_edges : bool, optional
        The winter trips have empty ``SoC [%]`` cells in their first or last rows (up to 13);
        fill those edge runs with the nearest recorded value (noted in ``meta['notes']``).
        Empty cells inside a trip are always an error.
    encoding : str, optional
        Text encoding of the file.
    max_gap_s : float, "auto" or None, optional
        Longest time step accepted [s]; a longer one is a gap in the record and an error
        naming its rows. ``"auto"`` (default): 5 s, or 10 median steps when that is longer;
        None accepts gaps.
    interpolate_gaps_s : float, optional
        Fill runs of empty cells lasting at most this long [s] by linear interpolation in
        time (noted in ``meta``). Off by default: any empty cell in a used column is an error.
    heater_glitch_step_W : float or None, optional
        Rise of the heater reading within one sample that starts a logger glitch [W]
        (:func:`remove_heater_glitches`; the glitches are replaced by the reading before them
        and counted in ``meta['heater_glitches']``). None keeps the channel as logged.

    Returns
    -------
    MeasuredDrive
        Columns ``time_s, speed_mps, accel_mps2, grade, elevation_m, current_A, voltage_V,
        power_W, temperature_C, ambient_C, soc_pct, heater_power_W, ac_power_W, aux_power_W``
        (those the file has).

    Raises
    ------
    DataError
        Missing required column (time, velocity, battery voltage, battery current), bad
        delimiter, empty file, non-gzip ``.gz``, non-numeric or empty cells in a used channel,
        time not strictly increasing.

    Notes
    -----
    Conversions (all recorded in ``meta['conversions']``):

    - ``current_A = -Battery Current [A]`` (the file is positive while charging);
    - ``speed_mps = Velocity [km/h] / 3.6``;
    - ``heater_power_W = Heating Power LIN [W]`` when the file has it, else
      ``1000 * Heating Power CAN [kW]``; ``ac_power_W = 1000 * AirCon Power [kW]``;
      bursts of the heater reading that the battery does not see (a rise of more than
      ``heater_glitch_step_W`` in one sample, back within 3 s) replaced by the reading
      before them; a heater channel that holds one non-zero value over 90 % of a trip of
      5 minutes or more is flagged stale (``meta['suspect_channels']``);
    - ``grade`` from the elevation over the distance driven (see
      :func:`evtherm.io.derive.grade_from_elevation`);
    - ``accel_mps2`` is the car's longitudinal acceleration signal (it follows dV/dt closely
      and reads a few tenths of m/s^2 at standstill on a slope: it includes part of the
      gravity component).

    Examples
    --------
    >>> d = load_bmw_i3_tum("../shared/data/bmw-i3-tum/TripA01.csv.gz")  # doctest: +SKIP
    >>> d.data["current_A"].mean()  # doctest: +SKIP
    12.0...
    """
    path = Path(path)
    source = str(path)
    table = read_text_table(path, delimiter=";", encoding=encoding, expected=FORMAT)
    frame = table.frame
    locate = table.locate
    by_norm: dict[str, str] = {}
    for col in frame.columns:
        by_norm.setdefault(normalise_name(str(col)), str(col))
    found: dict[str, str] = {}
    for key, wanted in I3_COLUMNS.items():
        col = by_norm.get(normalise_name(wanted))
        if col is not None:
            found[key] = col
        elif key in _REQUIRED:
            raise missing_column_error(source, wanted, frame.columns, role=key)

    def channel(key: str) -> np.ndarray:
        return to_float(
            frame[found[key]].to_numpy(), source=source, column=found[key], locate=locate
        )

    conversions: list[str] = []
    notes: list[str] = []
    origin: dict[str, str] = {}
    cols: dict[str, np.ndarray] = {}
    meta: dict = {"delimiter": ";", "encoding": table.encoding, "compressed": table.compressed}
    if table.duplicate_columns:
        notes.append(
            "duplicate header names (only the first of each kept): "
            + ", ".join(repr(c) for c in table.duplicate_columns)
        )

    cols["time_s"] = channel("time")
    origin["time_s"] = found["time"]
    cols["speed_mps"] = channel("speed") * MPS_PER_KMH
    origin["speed_mps"] = found["speed"]
    conversions.append(f"speed_mps = '{found['speed']}' / 3.6 (km/h -> m/s)")
    if "accel" in found:
        cols["accel_mps2"] = channel("accel")
        origin["accel_mps2"] = found["accel"]
    cols["current_A"] = -channel("current")
    origin["current_A"] = found["current"]
    conversions.append(
        f"current_A = -1 x '{found['current']}' (file: positive = charging; here positive = "
        "discharge)"
    )
    cols["voltage_V"] = channel("voltage")
    origin["voltage_V"] = found["voltage"]
    if "temperature" in found:
        cols["temperature_C"] = channel("temperature")
        origin["temperature_C"] = found["temperature"]
        meta["temperature_resolution_C"] = 1.0
    if "ambient" in found:
        cols["ambient_C"] = channel("ambient")
        origin["ambient_C"] = found["ambient"]
    if "soc" in found:
        soc = channel("soc")
        if fill_soc_edges:
            soc, n_lead, n_trail = _fill_edges(soc)
            if n_lead or n_trail:
                notes.append(
                    f"soc_pct: {n_lead} leading and {n_trail} trailing empty cells of "
                    f"'{found['soc']}' filled with the nearest recorded value"
                )
                meta["soc_edge_cells_filled"] = n_lead + n_trail
        cols["soc_pct"] = soc
        origin["soc_pct"] = found["soc"]
    if "heater_lin" in found:
        cols["heater_power_W"] = channel("heater_lin")
        origin["heater_power_W"] = found["heater_lin"]
        conversions.append(f"heater_power_W = '{found['heater_lin']}' (W)")
    elif "heater_can" in found:
        cols["heater_power_W"] = 1000.0 * channel("heater_can")
        origin["heater_power_W"] = found["heater_can"]
        conversions.append(f"heater_power_W = 1000 x '{found['heater_can']}' (kW -> W)")
    if "heater_power_W" in cols and heater_glitch_step_W is not None:
        cleaned, n_glitches = remove_heater_glitches(
            cols["heater_power_W"], cols["time_s"], step_W=float(heater_glitch_step_W)
        )
        dt = np.diff(cols["time_s"], append=cols["time_s"][-1])
        removed_Wh = float(np.nansum((cols["heater_power_W"] - cleaned) * dt) / 3600.0)
        meta["heater_glitches"] = {"count": n_glitches, "energy_Wh": removed_Wh}
        if n_glitches:
            cols["heater_power_W"] = cleaned
            text = (
                f"heater_power_W: {n_glitches} glitches of '{origin['heater_power_W']}' (a rise "
                f"of more than {heater_glitch_step_W:g} W in one sample, back within "
                f"{HEATER_GLITCH_MAX_S:g} s; {removed_Wh:.1f} Wh) replaced by the reading "
                "before each"
            )
            conversions.append(text)
            notes.append(text)
    if "ac" in found:
        cols["ac_power_W"] = 1000.0 * channel("ac")
        origin["ac_power_W"] = found["ac"]
        conversions.append(f"ac_power_W = 1000 x '{found['ac']}' (kW -> W)")

    if "cabin" in found:
        cols["cabin_C"] = channel("cabin")
        origin["cabin_C"] = found["cabin"]
        meta["cabin_sensor_range_C"] = list(CABIN_SENSOR_RANGE_C)
    if "heater_core" in found:
        cols["heater_core_C"] = channel("heater_core")
        origin["heater_core_C"] = found["heater_core"]
    if "elevation" in found:
        cols["elevation_m"] = channel("elevation")
        origin["elevation_m"] = found["elevation"]
    filled = fill_short_nan_runs(
        cols, limit_s=interpolate_gaps_s or None, origin=origin, locate=locate
    )
    notes.extend(filled)
    conversions.extend(filled)
    if "elevation" in found:
        elevation = cols["elevation_m"]
        t, v = cols["time_s"], cols["speed_mps"]
        if np.all(np.isfinite(t)) and np.all(np.isfinite(v)) and np.all(np.isfinite(elevation)):
            distance = distance_from_speed(t, v)
            grade, info = grade_from_elevation(
                distance, elevation, window_m=grade_window_m, max_abs_grade=max_abs_grade
            )
            cols["grade"] = grade
            origin["grade"] = f"(derived from '{found['elevation']}')"
            conversions.append(
                f"grade = d(elevation)/d(distance), distance from speed, centred window "
                f"{grade_window_m:g} m, clipped to +/-{max_abs_grade:g} "
                f"({info['n_clipped']} samples clipped)"
            )
            meta["grade"] = info
            meta["distance_km"] = float(distance[-1] / 1000.0)
            if np.ptp(elevation) == 0 and distance[-1] > 1000.0:
                notes.append(
                    f"elevation is constant ({elevation[0]:g} m) over {distance[-1] / 1000:.1f} "
                    "km: the file carries no elevation information, grade is 0 throughout"
                )
                meta.setdefault("suspect_channels", {})["grade"] = notes[-1]

    quality = _quality_checks(cols, found, notes)
    suspects = quality.pop("suspect_channels", {})
    meta.update(quality)
    if suspects:
        meta.setdefault("suspect_channels", {}).update(suspects)
    name = trip_name(path)
    meta["season"] = {"A": "summer", "B": "winter"}.get(name[4:5]) if name[:4] == "Trip" else None
    overview_path = None
    if overview == "auto":
        candidate = path.parent / "overview.csv"
        overview_path = candidate if candidate.exists() else None
    elif overview is not None:
        overview_path = Path(overview)
    if overview_path is not None:
        rows = read_overview(overview_path)
        meta["overview_file"] = str(overview_path)
        if name in rows:
            meta.update(_overview_meta(rows[name]))
        else:
            notes.append(f"trip {name!r} not listed in {overview_path}")

    return finalize_drive(
        name=name,
        source=source,
        format=FORMAT,
        columns=cols,
        origin=origin,
        locate=locate,
        meta=meta,
        conversions=conversions,
        notes=notes,
        max_gap_s=max_gap_s,
        interpolate_gaps_s=interpolate_gaps_s,
    )


def _quality_checks(cols: dict[str, np.ndarray], found: dict[str, str], notes: list[str]) -> dict:
    """Look for logger gaps and an implausible heater channel; return meta entries."""
    out: dict = {}
    t = cols["time_s"]
    i, v = cols["current_A"], cols["speed_mps"]
    if not (np.all(np.isfinite(t)) and np.all(np.isfinite(i)) and np.all(np.isfinite(v))):
        return out
    # Values are logged with 0.01 resolution: allow two rounding steps in a second difference.
    segments = find_interpolated_segments(
        t, [i, v], [0.021, 0.021 * MPS_PER_KMH], min_duration_s=5.0
    )
    out["interpolated_segments_s"] = segments
    for a, b in segments:
        notes.append(
            f"from {a:.1f} s to {b:.1f} s every channel is a straight line in time: a logger "
            "gap filled by linear interpolation (channels may jump at its end)"
        )
    if "heater_power_W" in cols:
        stale, value, share = heater_is_stale(cols["heater_power_W"], t)
        if stale:
            text = (
                f"heater_power_W ('{found.get('heater_lin', found.get('heater_can'))}') is "
                f"stale: it reads {value:g} W at {100 * share:.1f} % of the samples; the heater "
                "signal looks stale in this trip"
            )
            notes.append(text)
            out["suspect_channels"] = {"heater_power_W": text, "aux_power_W": text}
        standstill = v == 0.0
        if standstill.sum() >= 100:  # at least 10 s at 10 Hz
            battery_w = float(np.mean((cols["voltage_V"] * i)[standstill]))
            loads_w = float(np.mean(cols["heater_power_W"][standstill]))
            if "ac_power_W" in cols:
                loads_w += float(np.mean(cols["ac_power_W"][standstill]))
            out["standstill_check_W"] = {
                "battery_power": battery_w,
                "heater_plus_ac": loads_w,
                "residual": battery_w - loads_w,
            }
            if battery_w - loads_w < -HEATER_PLAUSIBILITY_MARGIN_W:
                text = (
                    f"heater_power_W ('{found.get('heater_lin', found.get('heater_can'))}') "
                    f"is implausible: at standstill heater + A/C read {loads_w:.0f} W but the "
                    f"battery delivers only {battery_w:.0f} W; the heater signal looks stale "
                    "in this trip"
                )
                notes.append(text)
                out.setdefault("suspect_channels", {"heater_power_W": text, "aux_power_W": text})
    return out

"""The common structure every measured-data loader returns, and the checks it must pass.

A loader reads one file in its own format, converts every channel it understands to a
standard column (SI units, discharge-positive current) and hands the columns to
:func:`finalize_drive`, which validates them and fills the derived columns and the metadata in
one place, so that every format obeys the same rules.
"""

from __future__ import annotations

import copy
import difflib
import warnings
from collections.abc import Callable, Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from evtherm.errors import DataError, InputError

#: The format names the loaders know, in the order :func:`evtherm.io.detect_format` tries them.
FORMATS: tuple[str, ...] = ("bmw-i3-tum", "bev-dyno", "anl-d3", "evtherm-csv", "csv-map")


@dataclass(frozen=True)
class ColumnSpec:
    """Definition of one standard column.

    Attributes
    ----------
    name : str
        Column name in :attr:`MeasuredDrive.data`.
    dimension : str
        Physical dimension (a key of the unit table in :mod:`evtherm.io.units`).
    unit : str
        The unit the column is stored in.
    description : str
        One line for the documentation.
    """

    name: str
    dimension: str
    unit: str
    description: str


_SPECS = [
    ColumnSpec("time_s", "time", "s", "time since the first sample, strictly increasing"),
    ColumnSpec("speed_mps", "speed", "m/s", "measured vehicle speed"),
    ColumnSpec("speed_target_mps", "speed", "m/s", "scheduled (target) speed"),
    ColumnSpec("accel_mps2", "acceleration", "m/s^2", "measured longitudinal acceleration"),
    ColumnSpec("force_N", "force", "N", "tractive force at the wheels"),
    ColumnSpec("grade", "grade", "-", "road grade, rise over run (0.05 = 5 %)"),
    ColumnSpec("elevation_m", "length", "m", "elevation above sea level"),
    ColumnSpec("current_A", "current", "A", "battery current, positive = discharge"),
    ColumnSpec("voltage_V", "voltage", "V", "battery terminal voltage"),
    ColumnSpec("power_W", "power", "W", "battery terminal power U*i, positive = discharge"),
    ColumnSpec("temperature_C", "temperature", "C", "battery temperature"),
    ColumnSpec("ambient_C", "temperature", "C", "ambient temperature"),
    ColumnSpec("soc_pct", "soc", "%", "battery state of charge, 0..100"),
    ColumnSpec("heater_power_W", "power", "W", "electric heater power"),
    ColumnSpec("ac_power_W", "power", "W", "air-conditioning compressor power"),
    ColumnSpec("aux_power_W", "power", "W", "heater + A/C power (sum of those present)"),
    ColumnSpec("cabin_C", "temperature", "C", "cabin air temperature (the cabin sensor)"),
    ColumnSpec(
        "heater_core_C",
        "temperature",
        "C",
        "coolant temperature at the heater core (the heater loop)",
    ),
    ColumnSpec("heat_W", "power", "W", "heat into the pack from outside its own balance"),
]

_EXTRA_SPECS = [
    ColumnSpec("current2_A", "current", "A", "second current channel, positive = discharge"),
    ColumnSpec("voltage2_V", "voltage", "V", "second voltage channel"),
    ColumnSpec("charge_Ah", "charge", "Ah", "charge drawn since the start, positive = discharge"),
    ColumnSpec("energy_Wh", "energy", "Wh", "energy drawn since the start, positive = discharge"),
    ColumnSpec("distance_km", "length", "km", "distance driven since the start"),
]

#: The standard columns, in the order they appear in :attr:`MeasuredDrive.data`.
STANDARD_COLUMNS: dict[str, ColumnSpec] = {spec.name: spec for spec in _SPECS}

#: Further columns a loader may provide (second sensors, evtherm's cumulative outputs).
EXTRA_COLUMNS: dict[str, ColumnSpec] = {spec.name: spec for spec in _EXTRA_SPECS}

#: Every column name a :class:`MeasuredDrive` may carry.
KNOWN_COLUMNS: dict[str, ColumnSpec] = {**STANDARD_COLUMNS, **EXTRA_COLUMNS}


class DataWarning(UserWarning):
    """A measured-data file that loads but looks suspicious (e.g. a current of the wrong sign)."""


class FormatNotRecognised(DataError):
    """A file in none of the known formats (no recognised header, binary, empty).

    :func:`evtherm.io.load_drives` skips such files in a directory; every other
    :class:`~evtherm.errors.DataError` (a corrupt gzip, an ``.xlsx`` that is not a workbook, a
    bad row) stops the load, so that a damaged data file is never dropped silently.
    """


#: Default limit on one time step of a measured record [s]: a longer step is a gap in the
#: log. With ``max_gap_s="auto"`` the limit is the larger of this and
#: :data:`GAP_MEDIAN_FACTOR` times the median step, so that uniformly coarse records (a 1 Hz
#: or 0.1 Hz log, a simulated ``timeseries.csv`` with a 10 s step) still load.
DEFAULT_MAX_GAP_S = 5.0

#: With ``max_gap_s="auto"``, a step counts as a gap only when it is also longer than this
#: many median steps [-].
GAP_MEDIAN_FACTOR = 10.0

#: With ``max_gap_s="auto"``, the limit never exceeds this [s]: a step of more than an hour is
#: never part of one continuous drive record.
MAX_AUTO_GAP_S = 3600.0

#: Negative speeds down to this magnitude are sensor noise at standstill and are set to 0
#: (noted); anything more negative is an error [m/s].
NEGATIVE_SPEED_NOISE_MPS = 0.5

#: Highest plausible vehicle speed [m/s] (252 km/h); a speed column peaking above it is
#: probably in another unit (km/h written as m/s).
MAX_PLAUSIBLE_SPEED_MPS = 70.0

#: Cell texts read as a missing value (NaN), compared case-insensitively after stripping.
MISSING_VALUE_TEXTS = frozenset({"nan", "-nan", "na", "n/a", "#n/a", "null", "none"})

#: Speed columns the plausibility checks apply to.
SPEED_COLUMNS = ("speed_mps", "speed_target_mps")


@dataclass(eq=False)
class MeasuredDrive:
    """One measured drive (a road trip or a dynamometer test) in standard form.

    Attributes
    ----------
    name : str
        Short name, e.g. ``"TripA01"``, ``"01_UDDS 01"`` or the file stem.
    source : str
        Path of the file it was read from.
    format : str
        One of :data:`FORMATS`.
    data : pandas.DataFrame
        Standard columns (see :data:`STANDARD_COLUMNS`), SI units, ``time_s`` from 0 and
        strictly increasing, current positive while discharging.
    meta : dict
        Everything else: ``sample_rate_hz``, ``columns`` (standard name -> original column),
        ``conversions`` (list of str, every unit and sign change applied), ``notes`` (list of
        str, anything odd found in the file), ``initial_state`` and format-specific entries.

    Examples
    --------
    >>> import pandas as pd
    >>> d = MeasuredDrive("x", "x.csv", "evtherm-csv",
    ...                   pd.DataFrame({"time_s": [0.0, 1.0], "speed_mps": [0.0, 1.0]}), {})
    >>> d.has("speed_mps"), d.has("speed_mps", "current_A")
    (True, False)
    """

    name: str
    source: str
    format: str
    data: pd.DataFrame
    meta: dict = field(default_factory=dict)

    def has(self, *cols: str) -> bool:
        """Return True when every column in ``cols`` is present in :attr:`data`.

        Parameters
        ----------
        *cols : str
            Column names.

        Returns
        -------
        bool
        """
        return all(c in self.data.columns for c in cols)

    @property
    def duration_s(self) -> float:
        """Time from the first to the last sample [s]."""
        t = self.data["time_s"].to_numpy()
        return float(t[-1] - t[0]) if len(t) else 0.0

    @property
    def sample_rate_hz(self) -> float:
        """Median sampling rate [Hz] (``1 / median(dt)``; NaN for fewer than two samples)."""
        t = self.data["time_s"].to_numpy()
        if len(t) < 2:
            return float("nan")
        return float(1.0 / np.median(np.diff(t)))

    def copy(self) -> MeasuredDrive:
        """Return a deep copy (data and meta)."""
        return MeasuredDrive(
            self.name, self.source, self.format, self.data.copy(), copy.deepcopy(self.meta)
        )

    def __repr__(self) -> str:
        cols = ", ".join(self.data.columns)
        return (
            f"MeasuredDrive(name={self.name!r}, format={self.format!r}, "
            f"n={len(self.data)}, duration_s={self.duration_s:.1f}, columns=[{cols}])"
        )


def drive_name(path: str | Path) -> str:
    """Default drive name of a file: its name without ``.gz`` and the last extension.

    Examples
    --------
    >>> drive_name("data/TripA01.csv.gz"), drive_name("run.2.csv")
    ('TripA01', 'run.2')
    """
    name = Path(path).name
    if name.lower().endswith(".gz"):
        name = name[:-3]
    return Path(name).stem or name


# --------------------------------------------------------------------------------------------
# Row locators: turn a 0-based data-row index into the words a user finds in the file.


RowLocator = Callable[[int], str]


def text_row_locator(first_data_line: int | Sequence[int] = 2) -> RowLocator:
    """Locator for a text file whose first data row is on line ``first_data_line`` (1-based).

    Parameters
    ----------
    first_data_line : int or sequence of int, optional
        File line of data row 0 (2 when there is one header line); or, when blank lines
        were skipped, the file line of every data row.

    Returns
    -------
    callable
        ``f(i) -> "line N"``.
    """
    if isinstance(first_data_line, int | np.integer):
        first = int(first_data_line)
        return lambda i: f"line {int(i) + first}"
    lines = np.asarray(first_data_line, dtype=np.int64)

    def locate(i: int) -> str:
        i = int(i)
        return f"line {int(lines[i]) if 0 <= i < len(lines) else i + 2}"

    return locate


def sheet_row_locator(sheet: str, first_data_row: int = 2) -> RowLocator:
    """Locator for a worksheet whose first data row is spreadsheet row ``first_data_row``.

    Parameters
    ----------
    sheet : str
        Worksheet name.
    first_data_row : int, optional
        Spreadsheet row number (1-based) of data row 0.

    Returns
    -------
    callable
        ``f(i) -> "sheet 'NAME' row N"``.
    """
    return lambda i: f"sheet '{sheet}' row {int(i) + first_data_row}"


# --------------------------------------------------------------------------------------------
# Checks shared by the loaders.


def closest_names(name: str, candidates: Iterable[str], n: int = 3) -> list[str]:
    """Return up to ``n`` candidates that resemble ``name`` (difflib, case-insensitive).

    Parameters
    ----------
    name : str
        The name that was not found.
    candidates : iterable of str
        Names that exist.
    n : int, optional
        Maximum number of suggestions.

    Returns
    -------
    list of str
    """
    candidates = list(candidates)
    lower = {c.lower(): c for c in candidates}
    hits = difflib.get_close_matches(name.lower(), list(lower), n=n, cutoff=0.5)
    return [lower[h] for h in hits]


def missing_column_error(
    source: str, column: str, available: Iterable[str], *, role: str | None = None
) -> DataError:
    """Build the error for a required column that the file lacks.

    Parameters
    ----------
    source : str
        File path.
    column : str
        The column name looked for.
    available : iterable of str
        The file's columns.
    role : str, optional
        The standard column it would have filled (e.g. ``"current_A"``).

    Returns
    -------
    DataError
        With the closest names (difflib) and the list of the file's columns.
    """
    available = [str(a) for a in available]
    what = f"column '{column}'" + (f" (for {role})" if role and role != column else "")
    hint = closest_names(column, available)
    did_you_mean = f"; did you mean {' or '.join(repr(h) for h in hint)}?" if hint else "."
    shown = ", ".join(repr(a) for a in available[:40])
    more = f", ... ({len(available)} in all)" if len(available) > 40 else ""
    return DataError(
        f"{source}: required {what} not found{did_you_mean} The file's columns are: {shown}{more}"
    )


def _fmt_s(value: float) -> str:
    """A time or duration for a message: up to 10 significant digits, no trailing zeros."""
    return f"{float(value):.10g}"


def _decimal_comma_hint(text: str) -> str:
    """A hint when a cell looks like a number written with a decimal comma."""
    stripped = text.strip()
    if stripped.count(",") == 1 and stripped.replace(",", "", 1).lstrip("+-").isdigit():
        return (
            " (a decimal comma? evtherm reads '.' as the decimal mark: re-export the file "
            "with '.' decimals)"
        )
    return ""


def to_float(values: Any, *, source: str, column: str, locate: RowLocator) -> np.ndarray:
    """Convert a column to float64, naming the first cell that is not a number.

    Parameters
    ----------
    values : array-like
        Raw column values.
    source : str
        File path (for the message).
    column : str
        Original column name (for the message).
    locate : callable
        Row locator.

    Returns
    -------
    numpy.ndarray
        Float values. Empty cells and the texts of :data:`MISSING_VALUE_TEXTS` (``nan``,
        ``NA``, ``N/A``, ``null``, ...) become NaN; the finiteness check comes later.

    Raises
    ------
    DataError
        When a cell holds text that is not a number (a decimal comma is pointed out).
    """
    series = pd.Series(values)
    if pd.api.types.is_numeric_dtype(series.dtype) and not pd.api.types.is_bool_dtype(series.dtype):
        return series.to_numpy(dtype=float, na_value=np.nan)
    if series.dtype == object or pd.api.types.is_string_dtype(series.dtype):
        text = series.astype(str).str.strip()
        missing = series.notna() & (text.str.lower().isin(MISSING_VALUE_TEXTS) | (text == ""))
        series = series.mask(missing)
    try:
        numeric = pd.to_numeric(series, errors="coerce")
    except (TypeError, ValueError):  # exotic cell types (e.g. a date-time mixed in)
        numeric = pd.Series([_cell_to_float(v) for v in series], dtype=float)
    bad = numeric.isna() & series.notna()
    if bad.any():
        i = int(np.flatnonzero(bad.to_numpy())[0])
        cell = series.iloc[i]
        hint = _decimal_comma_hint(cell) if isinstance(cell, str) else ""
        raise DataError(
            f"{source}: column '{column}' holds {cell!r} at {locate(i)}; expected a number{hint}"
        )
    return numeric.to_numpy(dtype=float, na_value=np.nan)


def _cell_to_float(value: Any) -> float:
    try:
        return float(value)
    except (TypeError, ValueError, OverflowError):
        return float("nan")


def check_finite(
    values: np.ndarray,
    *,
    source: str,
    column: str,
    role: str | None,
    locate: RowLocator,
    hint: str = "",
) -> None:
    """Raise when a used channel holds NaN or infinity, naming the first bad row.

    Parameters
    ----------
    values : numpy.ndarray
        The channel (float).
    source, column : str
        File path and original column name.
    role : str or None
        Standard column the channel fills.
    locate : callable
        Row locator.
    hint : str, optional
        Appended to the message (e.g. how to interpolate short runs of empty cells).

    Raises
    ------
    DataError
    """
    bad = ~np.isfinite(values)
    if bad.any():
        i = int(np.flatnonzero(bad)[0])
        if np.isnan(values[i]):
            what = "a missing time stamp" if role == "time_s" else "a missing value"
            what += " (an empty or NaN cell)"
        else:
            what = f"{values[i]}"
        n_bad = int(bad.sum())
        role_txt = f" ({role})" if role and role != column else ""
        raise DataError(
            f"{source}: column '{column}'{role_txt} holds {what} at {locate(i)} "
            f"({n_bad} non-finite value{'s' if n_bad > 1 else ''} in all); expected finite "
            f"numbers in every row{hint}"
        )


def gap_limit_s(max_gap_s: float | str | None, t: np.ndarray) -> float | None:
    """The longest time step accepted in a record [s], or None for no limit.

    Parameters
    ----------
    max_gap_s : float, "auto" or None
        A number: that limit. ``"auto"``: the larger of :data:`DEFAULT_MAX_GAP_S` and
        :data:`GAP_MEDIAN_FACTOR` times the median step of ``t``, at most
        :data:`MAX_AUTO_GAP_S`. None: no limit.
    t : numpy.ndarray
        Time stamps [s], strictly increasing.

    Returns
    -------
    float or None

    Raises
    ------
    InputError
        ``max_gap_s`` neither None, ``"auto"`` nor a positive number.
    """
    if max_gap_s is None:
        return None
    if isinstance(max_gap_s, str):
        if max_gap_s != "auto":
            raise InputError(
                f"max_gap_s = {max_gap_s!r}: expected a number of seconds > 0, 'auto' or None"
            )
        if len(t) < 2:
            return DEFAULT_MAX_GAP_S
        relative = GAP_MEDIAN_FACTOR * float(np.median(np.diff(t)))
        return min(max(DEFAULT_MAX_GAP_S, relative), MAX_AUTO_GAP_S)
    try:
        limit = float(max_gap_s)
    except (TypeError, ValueError):
        raise InputError(
            f"max_gap_s = {max_gap_s!r}: expected a number of seconds > 0, 'auto' or None"
        ) from None
    if not np.isfinite(limit) or limit <= 0 or isinstance(max_gap_s, bool):
        raise InputError(
            f"max_gap_s = {max_gap_s!r}: expected a number of seconds > 0, 'auto' or None"
        )
    return limit


def check_time(
    t: np.ndarray,
    *,
    source: str,
    column: str,
    locate: RowLocator,
    max_gap_s: float | str | None = None,
) -> None:
    """Raise unless the time stamps are finite, strictly increasing and without long gaps.

    Parameters
    ----------
    t : numpy.ndarray
        Time stamps [s].
    source, column : str
        File path and original column name.
    locate : callable
        Row locator.
    max_gap_s : float, "auto" or None, optional
        Longest step accepted (see :func:`gap_limit_s`); None (default here) accepts any.

    Raises
    ------
    DataError
        Naming the first row whose time is missing, not after the previous one, or after a
        gap longer than the limit.
    """
    check_finite(t, source=source, column=column, role="time_s", locate=locate)
    dt = np.diff(t)
    bad = np.flatnonzero(dt <= 0)
    if len(bad):
        i = int(bad[0]) + 1
        kind = "repeats" if dt[i - 1] == 0 else "goes back"
        raise DataError(
            f"{source}: column '{column}' (time_s) is not strictly increasing: time "
            f"{kind} at {locate(i)} ({_fmt_s(t[i])} s after {_fmt_s(t[i - 1])} s at "
            f"{locate(i - 1)}; {len(bad)} such step{'s' if len(bad) > 1 else ''} in all); "
            "expected strictly increasing time stamps"
        )
    limit = gap_limit_s(max_gap_s, t)
    if limit is None or not len(dt):
        return
    gaps = np.flatnonzero(dt > limit)
    if len(gaps):
        i = int(gaps[0]) + 1
        n = len(gaps)
        raise DataError(
            f"{source}: column '{column}' (time_s) jumps from {_fmt_s(t[i - 1])} s at "
            f"{locate(i - 1)} to {_fmt_s(t[i])} s at {locate(i)}: a gap of "
            f"{_fmt_s(dt[i - 1])} s in the record, longer than the {_fmt_s(limit)} s allowed "
            f"(median step {_fmt_s(np.median(dt))} s; {n} such gap{'s' if n > 1 else ''} in "
            "all); expected a continuous record: split the file at the gap, or pass a larger "
            "max_gap_s (None accepts gaps)"
        )


def fill_short_nan_runs(
    columns: dict[str, np.ndarray],
    *,
    limit_s: float | None,
    origin: Mapping[str, str],
    locate: RowLocator,
) -> list[str]:
    """Linearly interpolate, in time, runs of NaN no longer than ``limit_s``.

    Parameters
    ----------
    columns : dict of str to numpy.ndarray
        Standard columns; must hold a finite, increasing ``time_s``. Modified in place
        (arrays replaced). ``time_s`` itself is never filled.
    limit_s : float or None
        Longest run filled [s], measured between the valid samples on either side of the
        run; None or 0 fills nothing.
    origin : mapping of str to str
        Standard column -> file column, for the notes.
    locate : callable
        Row locator, for the notes.

    Returns
    -------
    list of str
        One note per column filled (rows, count, longest run).

    Notes
    -----
    Only interior runs are filled (a run at the start or end of the record has no sample on
    one side); infinities are never filled. Runs that are too long stay NaN, so the
    finiteness check reports them.
    """
    limit_s = check_interpolate_option(limit_s)
    if not limit_s:
        return []
    t = np.asarray(columns["time_s"], dtype=float)
    if len(t) < 2 or not np.all(np.isfinite(t)) or np.any(np.diff(t) <= 0):
        return []
    notes: list[str] = []
    for key, values in list(columns.items()):
        if key == "time_s":
            continue
        x = np.asarray(values, dtype=float)
        nan = np.isnan(x)
        if not nan.any() or nan.all():
            continue
        edges = np.diff(np.concatenate([[0], nan.astype(np.int8), [0]]))
        starts, ends = np.flatnonzero(edges == 1), np.flatnonzero(edges == -1)
        filled = x.copy()
        n_filled, longest, first_row = 0, 0.0, None
        for a, b in zip(starts, ends, strict=True):  # NaN at rows a .. b-1
            if a == 0 or b == len(x):
                continue
            span = t[b] - t[a - 1]
            if span > limit_s or not (np.isfinite(x[a - 1]) and np.isfinite(x[b])):
                continue
            filled[a:b] = np.interp(t[a:b], [t[a - 1], t[b]], [x[a - 1], x[b]])
            n_filled += b - a
            longest = max(longest, span)
            first_row = a if first_row is None else first_row
        if n_filled:
            columns[key] = filled
            notes.append(
                f"{key}: {n_filled} empty cell(s) of '{origin.get(key, key)}' filled by linear "
                f"interpolation in time (first at {locate(first_row)}; longest run "
                f"{_fmt_s(longest)} s, limit interpolate_gaps_s = {_fmt_s(limit_s)} s)"
            )
    return notes


def _nan_run_hint(values: np.ndarray, t: np.ndarray, limit_s: float | None) -> str:
    """Why a NaN run was not interpolated, or how to interpolate it."""
    nan = np.isnan(values)
    if not nan.any():
        return ""
    if not limit_s:
        return (
            "; to fill short runs of empty cells by linear interpolation pass "
            "interpolate_gaps_s (seconds; evtherm fit/validate --interpolate-gaps S)"
        )
    first = int(np.flatnonzero(nan)[0])
    if first == 0 or np.all(nan[first:]):
        where = "start" if first == 0 else "end"
        return f" (a run of empty cells at the {where} of the record cannot be interpolated)"
    end = first + int(np.argmin(nan[first:]))
    span = t[end] - t[first - 1]
    return (
        f" (this run of empty cells spans {_fmt_s(span)} s, longer than interpolate_gaps_s = "
        f"{_fmt_s(limit_s)} s)"
    )


def check_speeds(
    columns: dict[str, np.ndarray],
    *,
    source: str,
    format: str,
    origin: Mapping[str, str],
    locate: RowLocator,
    notes: list[str],
    conversions: list[str],
) -> None:
    """Reject negative speeds, zero sensor noise below 0 and warn about implausible units.

    Parameters
    ----------
    columns : dict of str to numpy.ndarray
        Standard columns (finite). The speed columns are replaced when noise is set to 0.
    source, format : str
        File path and format name (for the messages and the suggested fix).
    origin : mapping of str to str
        Standard column -> file column.
    locate : callable
        Row locator.
    notes, conversions : list of str
        Appended to.

    Raises
    ------
    DataError
        A speed below ``-NEGATIVE_SPEED_NOISE_MPS``.

    Warns
    -----
    DataWarning
        A speed column peaking above :data:`MAX_PLAUSIBLE_SPEED_MPS`: the values look like
        km/h (or another unit), with the likely fix.
    """
    for key in SPEED_COLUMNS:
        if key not in columns:
            continue
        v = np.asarray(columns[key], dtype=float)
        col = origin.get(key, key)
        role_txt = f" ({key})" if col != key else ""
        very = np.flatnonzero(v < -NEGATIVE_SPEED_NOISE_MPS)
        if len(very):
            i = int(very[0])
            raise DataError(
                f"{source}: column '{col}'{role_txt} holds {v[i]:.6g} m/s at {locate(i)} "
                f"({len(very)} value{'s' if len(very) > 1 else ''} below "
                f"-{NEGATIVE_SPEED_NOISE_MPS:g} m/s in all); expected speeds >= 0 (a reversing "
                "car, or a speed logged with the wrong sign: give it a sign of -1 in a column "
                "map)"
            )
        small = v < 0
        if small.any():
            columns[key] = np.where(small, 0.0, v)
            text = (
                f"{key}: {int(small.sum())} slightly negative value(s) of '{col}' (down to "
                f"{v.min():.3g} m/s, sensor noise) set to 0"
            )
            notes.append(text)
            conversions.append(text)
        peak = float(v.max())
        if peak > MAX_PLAUSIBLE_SPEED_MPS:
            if format == "evtherm-csv" and col == key:
                fix = f"rename the column to {key.removesuffix('_mps')}_kmh"
            elif format in ("csv-map", "anl-d3"):
                fix = f'give its unit in the column map ([units] {key} = "km/h")'
            else:
                fix = "check the file's unit"
            if peak / 3.6 <= MAX_PLAUSIBLE_SPEED_MPS:
                likely = f"the values look like km/h: {fix}"
            else:
                likely = f"the values are too high even for km/h: {fix}"
            text = (
                f"{source}: column '{col}'{role_txt} peaks at {peak:.1f} m/s "
                f"({peak * 3.6:.0f} km/h), implausible for a car; {likely}"
            )
            notes.append(text)
            warnings.warn(text, DataWarning, stacklevel=4)


# --------------------------------------------------------------------------------------------
# Sign sanity check: battery current should rise with the traction power demand.


#: Physical ranges of the channels a model state is read from: a value outside is a sensor
#: fault or a unit error, refused at load (column -> (lowest, highest, unit, what)).
PLAUSIBLE_RANGES: dict[str, tuple[float, float, str, str]] = {
    "temperature_C": (-60.0, 100.0, "C", "a battery temperature"),
    "ambient_C": (-60.0, 100.0, "C", "an ambient temperature"),
    "soc_pct": (0.0, 100.0, "%", "a state of charge"),
}


def check_ranges(
    columns: Mapping[str, np.ndarray],
    *,
    source: str,
    origin: Mapping[str, str],
    locate: RowLocator,
) -> None:
    """Raise when a temperature is outside -60..100 C or an SOC outside 0..100 %.

    Parameters
    ----------
    columns : mapping of str to numpy.ndarray
        Converted channels (standard names, standard units).
    source : str
        File path (for the message).
    origin : mapping of str to str
        Standard column name -> the file's column name.
    locate : callable
        Row locator.

    Raises
    ------
    DataError
        Naming the file, the column, the first row outside the range, its value, the count
        and the range expected (:data:`PLAUSIBLE_RANGES`).
    """
    for key, (lo, hi, unit, what) in PLAUSIBLE_RANGES.items():
        values = columns.get(key)
        if values is None:
            continue
        bad = (values < lo) | (values > hi)
        if bad.any():
            i = int(np.flatnonzero(bad)[0])
            column = origin.get(key, key)
            role = f" ({key})" if column != key else ""
            raise DataError(
                f"{source}: column '{column}'{role} holds {values[i]:g} {unit} at {locate(i)} "
                f"({int(bad.sum())} value{'s' if bad.sum() > 1 else ''} outside the range in "
                f"all); expected {what} between {lo:g} and {hi:g} {unit} (a sensor fault or a "
                "unit error)"
            )


def traction_power_correlation(data: pd.DataFrame) -> float | None:
    """Correlation between ``current_A`` and an estimate of the traction power.

    The power estimate is ``force_N * speed_mps`` when a force is measured, else
    ``speed_mps * dV/dt`` (the inertial part). Only samples with the vehicle moving
    (``speed > 1 m/s``) count.

    Parameters
    ----------
    data : pandas.DataFrame
        Standard columns.

    Returns
    -------
    float or None
        Pearson correlation coefficient; None when it cannot be computed. A clearly negative
        value means the current is probably charge-positive.
    """
    if "current_A" not in data or "speed_mps" not in data or len(data) < 10:
        return None
    v = data["speed_mps"].to_numpy()
    if "force_N" in data:
        power = data["force_N"].to_numpy() * v
    else:
        t = data["time_s"].to_numpy()
        power = v * np.gradient(v, t)
    moving = v > 1.0
    if moving.sum() < 10:
        return None
    i = data["current_A"].to_numpy()[moving]
    p = power[moving]
    if np.std(i) == 0 or np.std(p) == 0:
        return None
    return float(np.corrcoef(i, p)[0, 1])


# --------------------------------------------------------------------------------------------
# The one place every loader goes through.


def check_interpolate_option(value: float | None) -> float | None:
    if value is None:
        return None
    try:
        limit = float(value)
    except (TypeError, ValueError):
        limit = float("nan")
    if isinstance(value, bool | str) or not np.isfinite(limit) or limit < 0:
        raise InputError(
            f"interpolate_gaps_s = {value!r}: expected a number of seconds >= 0 or None (off)"
        )
    return limit or None


def finalize_drive(
    *,
    name: str,
    source: str,
    format: str,
    columns: Mapping[str, np.ndarray],
    origin: Mapping[str, str],
    locate: RowLocator,
    meta: dict | None = None,
    conversions: list[str] | None = None,
    notes: list[str] | None = None,
    row_index: np.ndarray | None = None,
    check_sign: bool = True,
    max_gap_s: float | str | None = "auto",
    interpolate_gaps_s: float | None = None,
) -> MeasuredDrive:
    """Validate converted channels and assemble a :class:`MeasuredDrive`.

    Parameters
    ----------
    name, source, format : str
        As in :class:`MeasuredDrive`.
    columns : mapping of str to numpy.ndarray
        Standard column name -> values already converted to the standard unit and sign.
        Must contain ``time_s``; may hold NaN only where the loader has decided to (none
        survive: every column is checked for finiteness).
    origin : mapping of str to str
        Standard column name -> the file's column name (for messages and ``meta['columns']``).
    locate : callable
        Row locator of the file.
    meta : dict, optional
        Format-specific metadata to merge.
    conversions, notes : list of str, optional
        Texts describing the conversions applied and anything odd found.
    row_index : numpy.ndarray, optional
        Data-row index in the file of each sample (when the loader dropped rows).
    check_sign : bool, optional
        Compute the current-versus-traction-power correlation and warn when it is negative.
    max_gap_s : float, "auto" or None, optional
        Longest time step accepted [s]; a longer one is a gap in the record and an error.
        ``"auto"`` (default): :data:`DEFAULT_MAX_GAP_S` (5 s), or :data:`GAP_MEDIAN_FACTOR`
        (10) median steps when that is longer, at most :data:`MAX_AUTO_GAP_S` (1 h). None
        accepts any gap.
    interpolate_gaps_s : float, optional
        Fill runs of empty cells (NaN) lasting at most this long [s] by linear interpolation
        in time (noted in ``meta['notes']`` and ``meta['conversions']``). Off by default:
        every empty cell is an error.

    Returns
    -------
    MeasuredDrive

    Raises
    ------
    DataError
        Time missing, not finite, not strictly increasing or with a gap longer than
        ``max_gap_s``; a used channel not finite; a speed below
        ``-NEGATIVE_SPEED_NOISE_MPS``; fewer than two samples.
    InputError
        ``max_gap_s`` or ``interpolate_gaps_s`` not a valid number.

    Warns
    -----
    DataWarning
        A speed that looks like km/h in a m/s column; a current that looks charge-positive.
    """
    interpolate_gaps_s = check_interpolate_option(interpolate_gaps_s)
    gap_limit_s(max_gap_s, np.zeros(0))  # validate the option before reading anything
    conversions = list(conversions or [])
    notes = list(notes or [])
    meta = dict(meta or {})
    if "time_s" not in columns:
        raise DataError(f"{source}: no time column; a time_s channel is required")
    n = len(columns["time_s"])
    if row_index is None:
        row_index = np.arange(n)

    def where(i: int) -> str:
        return locate(int(row_index[i]))

    if n == 0:
        raise DataError(f"{source}: the file has a header but no data rows")
    if n < 2:
        raise DataError(f"{source}: only one data row; at least two samples are needed")
    for key, values in columns.items():
        if len(values) != n:
            raise DataError(
                f"{source}: column '{origin.get(key, key)}' ({key}) has {len(values)} values, "
                f"expected {n}"
            )
    t = np.asarray(columns["time_s"], dtype=float)
    check_time(
        t, source=source, column=origin.get("time_s", "time_s"), locate=where, max_gap_s=max_gap_s
    )
    columns = {k: np.asarray(v, dtype=float) for k, v in columns.items()}
    filled = fill_short_nan_runs(columns, limit_s=interpolate_gaps_s, origin=origin, locate=where)
    notes.extend(filled)
    conversions.extend(filled)
    for key, values in columns.items():
        if key == "time_s":
            continue
        check_finite(
            values,
            source=source,
            column=origin.get(key, key),
            role=key,
            locate=where,
            hint=_nan_run_hint(values, t, interpolate_gaps_s),
        )
    check_speeds(
        columns,
        source=source,
        format=format,
        origin=origin,
        locate=where,
        notes=notes,
        conversions=conversions,
    )
    check_ranges(columns, source=source, origin=origin, locate=where)

    data = dict(columns)
    t0 = float(t[0])
    data["time_s"] = t - t0
    if np.any(np.diff(data["time_s"]) <= 0):
        raise DataError(
            f"{source}: column '{origin.get('time_s', 'time_s')}' (time_s): the time stamps "
            f"(from {_fmt_s(t[0])} s) are too large to resolve their steps in double "
            "precision; expected times of a record (seconds since its start, or a clock)"
        )
    if t0 != 0.0:
        meta.setdefault("time_offset_s", t0)
        conversions.append(f"time_s = file time - {t0:g} s (starts at 0)")

    if "power_W" not in data and "voltage_V" in data and "current_A" in data:
        with np.errstate(over="ignore", invalid="ignore"):  # overflow is reported below
            data["power_W"] = data["voltage_V"] * data["current_A"]
        conversions.append("power_W = voltage_V * current_A (computed, positive = discharge)")
    if "aux_power_W" not in data:
        parts = [k for k in ("heater_power_W", "ac_power_W") if k in data]
        if parts:
            with np.errstate(over="ignore", invalid="ignore"):
                data["aux_power_W"] = np.sum([data[k] for k in parts], axis=0)
            conversions.append(f"aux_power_W = {' + '.join(parts)} (computed)")

    for key, values in data.items():
        if not np.all(np.isfinite(values)):  # a computed column overflowed
            i = int(np.flatnonzero(~np.isfinite(values))[0])
            raise DataError(
                f"{source}: {key} ({origin.get(key, 'computed')}) is not finite at {where(i)}: "
                "the values it is computed from are too large; expected physical magnitudes"
            )
    ordered = [k for k in KNOWN_COLUMNS if k in data]
    ordered += [k for k in data if k not in KNOWN_COLUMNS]
    frame = pd.DataFrame({k: data[k] for k in ordered})

    dt = np.diff(frame["time_s"].to_numpy())
    meta.setdefault("sample_rate_hz", float(1.0 / np.median(dt)))
    meta["n_samples"] = n
    meta["duration_s"] = float(frame["time_s"].iloc[-1])
    meta["columns"] = {k: origin.get(k, "(computed)") for k in ordered}
    meta["conversions"] = conversions
    meta["notes"] = notes
    meta["initial_state"] = {
        k: float(frame[k].iloc[0]) for k in ("temperature_C", "soc_pct", "ambient_C") if k in frame
    }
    if "ambient_C" in frame:
        meta.setdefault("ambient_C", float(frame["ambient_C"].median()))

    if check_sign:
        r = traction_power_correlation(frame)
        meta["current_vs_traction_power_corr"] = r
        if r is not None and r < -0.3:
            text = (
                f"{source}: current_A (from '{origin.get('current_A', 'current_A')}') falls "
                f"when the traction power rises (correlation {r:.2f}); the file's current is "
                "probably charge-positive: give the column a sign of -1"
            )
            notes.append(text)
            warnings.warn(text, DataWarning, stacklevel=3)

    return MeasuredDrive(name=name, source=source, format=format, data=frame, meta=meta)

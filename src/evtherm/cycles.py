"""Drives: synthetic speed traces, standard cycle files and the paper's test sequence.

A :class:`Cycle` is a speed trace on a (possibly uneven) time grid, with optional grade,
ambient temperature, wind and auxiliary-power channels. ``load_cycle(spec)`` turns a spec string
into one:

* ``constant:80`` - 80 km/h (``duration_s`` long; until empty, at most a day, when not given);
* ``sinusoid`` or ``sinusoid:100:60:1000`` - the paper's Figure 9 drive, between 100 and 60 km/h,
  period 1000 s, starting at 100 km/h;
* ``segments:0/0/30,50/50/600,50/0/20`` - segments ``from_kmh/to_kmh/seconds`` joined end to end;
* ``udds``, ``hwfet``, ``us06``, ``wltc_3b`` - standard cycles read from a cycles directory
  (``cycles_dir=`` or the ``EVTHERM_CYCLES_DIR`` environment variable; with the optional
  ``fastsim`` package installed, UDDS and HWFET may come from it);
* ``paper-sequence`` - the paper's identification test: UDDS x4, HWFET x2, US06 x2, 55 mph x2;
* a file path - a FASTSim 3 (``time_seconds,speed_meters_per_second,grade``), FASTSim 2
  (``cycSecs,cycMps,cycGrade,...``) or unit-tagged CSV (``time_s`` plus one of ``speed_mps``,
  ``speed_kmh``, ``speed_mph``, optional ``grade``, ``ambient_C``, ``wind_mps``,
  ``elevation_m``).
"""

from __future__ import annotations

import csv
import difflib
import io
import math
import os
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np

from . import guards
from .constants import KMH_PER_MPS, MPS_PER_MPH
from .errors import DataError, InputError

CYCLES_ENV = "EVTHERM_CYCLES_DIR"
STANDARD_CYCLES = {
    "udds": "udds.csv",
    "hwfet": "hwfet.csv",
    "us06": "us06.csv",
    "wltc_3b": "wltc_3b.csv",
}
#: Longest synthetic drive generated when no duration is given (it stops at the SOC floor).
UNTIL_EMPTY_MAX_S = 86400.0
SINUSOID_DEFAULT_DURATION_S = 3600.0
#: Most samples a synthetic drive may have (10 million: a day at 10 ms; about 1.2 GB of
#: results). More would exhaust memory instead of running.
MAX_SYNTHETIC_STEPS = 10_000_000
#: The paper's sequence (Section 3, Figure 2): pause between schedules and 55 mph segment length.
PAPER_SEQUENCE_PAUSE_S = 15.0
PAPER_SEQUENCE_55MPH_S = 770.0
PAPER_SEQUENCE_RAMP_S = 20.0


_CHANNELS = (
    "grade", "ambient_C", "wind_mps", "current_A", "aux_power_W", "aux_current_A", "btms_enable",
    "elevation_m", "heat_W",
)  # fmt: skip


@dataclass
class Cycle:
    """A drive: time [s], speed [m/s] and optional channels, all arrays of the same length.

    Attributes
    ----------
    time_s : numpy.ndarray
        Sample times [s], strictly increasing.
    speed_mps : numpy.ndarray
        Vehicle speed [m/s], >= 0.
    grade : numpy.ndarray or None
        Road grade, rise over run [-].
    ambient_C : numpy.ndarray or None
        Ambient temperature [C]; when None the parameter set's ``thermal.ambient_C`` is used.
    wind_mps : numpy.ndarray or None
        Headwind [m/s].
    current_A : numpy.ndarray or None
        Measured battery current [A] (discharge positive) for current-driven runs.
    aux_power_W : numpy.ndarray or None
        Auxiliary electrical power (heater, A/C) [W], added to the traction demand.
    aux_current_A : numpy.ndarray or None
        Current of the other loads i_0 [A] per sample, replacing ``powertrain.aux_current_A``.
    btms_enable : numpy.ndarray or None
        1 where the thermal-management system may run, 0 where it is off (a schedule).
    elevation_m : numpy.ndarray or None
        Elevation above sea level [m]: the air pressure of the air density when
        ``vehicle.air_density_from_ambient = 1`` (else ``vehicle.elevation_m``). The grade is
        its own channel.
    heat_W : numpy.ndarray or None
        Heat into the pack from outside its own balance [W] (measured, e.g. the share of a
        heater loop), added to the pack's heat balance.
    until_empty : bool
        A synthetic drive that should run until the SOC floor (its length is only a cap).
    """

    time_s: np.ndarray
    speed_mps: np.ndarray
    name: str = "drive"
    description: str = ""
    grade: np.ndarray | None = None
    ambient_C: np.ndarray | None = None
    wind_mps: np.ndarray | None = None
    current_A: np.ndarray | None = None
    aux_power_W: np.ndarray | None = None
    aux_current_A: np.ndarray | None = None
    btms_enable: np.ndarray | None = None
    elevation_m: np.ndarray | None = None
    heat_W: np.ndarray | None = None
    until_empty: bool = False
    meta: dict = field(default_factory=dict)

    def __post_init__(self) -> None:
        self.time_s = _writeable(np.asarray(self.time_s, dtype=float))
        self.speed_mps = _writeable(np.asarray(self.speed_mps, dtype=float))
        validate_trace(self.time_s, self.speed_mps, where=self.name)
        guards.check_cycle_channels(self, _CHANNELS)

    @property
    def duration_s(self) -> float:
        return float(self.time_s[-1] - self.time_s[0])

    @property
    def distance_km(self) -> float:
        """Distance with the zero-order hold of the time loop [km]."""
        return float(np.sum(self.speed_mps[:-1] * np.diff(self.time_s)) / 1000.0)

    def __len__(self) -> int:
        return int(self.time_s.size)


def _writeable(x: np.ndarray) -> np.ndarray:
    """``x``, or a copy of it when it is read-only (a column pandas' copy-on-write hands out by
    ``to_numpy()``, a buffer): the compiled loop takes a read-only array as another type,
    compiled again (10-20 s on first use) for the same run. The channels are copied anyway
    (:func:`evtherm.guards.check_cycle_channels`)."""
    return x if x.flags.writeable else x.copy()


def _road_grade(grade: np.ndarray) -> np.ndarray | None:
    """A loaded grade column, or None for a flat road throughout (FASTSim's files and
    resources carry a column of zeros): the runs then skip the grade channel's pass."""
    return grade if np.count_nonzero(grade) else None


def validate_trace(time_s: np.ndarray, speed_mps: np.ndarray, where: str = "drive") -> None:
    """Check a time/speed pair, raising an :class:`InputError` that names the row."""
    if time_s.ndim != 1 or speed_mps.shape != time_s.shape:
        raise InputError(
            f"{where}: time and speed must be 1-D arrays of the same length, "
            f"got {time_s.shape} and {speed_mps.shape}"
        )
    if time_s.size < 2:
        raise InputError(f"{where}: a drive needs at least 2 samples, got {time_s.size}")
    for name, values in (("time", time_s), ("speed", speed_mps)):
        bad = np.flatnonzero(~np.isfinite(values))
        if bad.size:
            raise InputError(
                f"{where}: {name} is not finite at row {bad[0]} (value {float(values[bad[0]])!r}); "
                f"{bad.size} such rows in all"
            )
    steps = np.diff(time_s)
    bad = np.flatnonzero(steps <= 0)
    if bad.size:
        j = bad[0] + 1
        raise InputError(
            f"{where}: time must be strictly increasing; row {j} has t = {float(time_s[j])!r} s "
            f"after t = {float(time_s[j - 1])!r} s"
        )
    bad = np.flatnonzero(speed_mps < 0)
    if bad.size:
        raise InputError(
            f"{where}: speed must be >= 0; row {bad[0]} has {float(speed_mps[bad[0]])!r} m/s"
        )


def constant_speed(speed_kmh: float, duration_s: float | None = None, dt_s: float = 1.0) -> Cycle:
    """A constant-speed drive (the paper's Figure 8b cases: 60, 80, 100 km/h).

    Parameters
    ----------
    speed_kmh : float
        Speed [km/h].
    duration_s : float, optional
        Length [s]. When None the drive runs until the SOC floor, at most one day.
    dt_s : float
        Sample interval [s].
    """
    if not np.isfinite(speed_kmh) or speed_kmh < 0:
        raise InputError(f"constant:{speed_kmh}: expected a speed >= 0 km/h")
    until_empty = duration_s is None
    duration = UNTIL_EMPTY_MAX_S if until_empty else float(duration_s)
    _check_duration(duration, dt_s, f"constant:{speed_kmh:g}")
    t = np.arange(0.0, duration + dt_s / 2, dt_s)
    v = np.full_like(t, speed_kmh / KMH_PER_MPS)
    return Cycle(
        t, v, name=f"constant-{speed_kmh:g}kmh", until_empty=until_empty,
        description=f"constant {speed_kmh:g} km/h" + (" until empty" if until_empty else ""),
    )  # fmt: skip


def sinusoid(
    high_kmh: float = 100.0,
    low_kmh: float = 60.0,
    period_s: float = 1000.0,
    duration_s: float | None = None,
    dt_s: float = 1.0,
) -> Cycle:
    """The paper's sinusoidal drive (Figure 9): between ``high`` and ``low``, starting high.

    ``V(t) = (high + low)/2 + (high - low)/2 * cos(2*pi*t/period)`` [km/h]; one hour by default.
    """
    if not (np.isfinite(high_kmh) and np.isfinite(low_kmh)) or min(high_kmh, low_kmh) < 0:
        raise InputError(f"sinusoid:{high_kmh}:{low_kmh}: expected speeds >= 0 km/h")
    if not np.isfinite(period_s) or period_s <= 0:
        raise InputError(f"sinusoid period {period_s!r} s: expected a value > 0")
    duration = SINUSOID_DEFAULT_DURATION_S if duration_s is None else float(duration_s)
    _check_duration(duration, dt_s, "sinusoid")
    t = np.arange(0.0, duration + dt_s / 2, dt_s)
    mean_kmh = (high_kmh + low_kmh) / 2
    amplitude_kmh = (high_kmh - low_kmh) / 2
    v_kmh = mean_kmh + amplitude_kmh * np.cos(2 * np.pi * t / period_s)
    return Cycle(
        t, v_kmh / KMH_PER_MPS, name="sinusoid",
        description=f"sinusoid {high_kmh:g} to {low_kmh:g} km/h, period {period_s:g} s",
    )  # fmt: skip


def segments(parts: list[tuple[float, float, float]], dt_s: float = 1.0, name: str = "segments"):
    """A drive built from segments ``(from_kmh, to_kmh, seconds)`` with linear speed ramps."""
    if not parts:
        raise InputError("segments: expected at least one segment from_kmh/to_kmh/seconds")
    times = [0.0]
    speeds = [parts[0][0] / KMH_PER_MPS]
    for k, (v_from, v_to, seconds) in enumerate(parts):
        if seconds <= 0 or v_from < 0 or v_to < 0:
            raise InputError(
                f"segments: segment {k + 1} ({v_from:g}/{v_to:g}/{seconds:g}) needs speeds >= 0 "
                "km/h and a length > 0 s"
            )
        if not (np.isfinite(dt_s) and dt_s > 0) or seconds / dt_s > MAX_SYNTHETIC_STEPS:
            raise InputError(
                f"segments: segment {k + 1} ({seconds:g} s) in steps of {dt_s!r} s: expected a "
                f"step > 0 and at most {MAX_SYNTHETIC_STEPS:,} steps"
            )
        n = max(1, int(round(seconds / dt_s)))
        local = np.linspace(0.0, seconds, n + 1)[1:]
        start = times[-1]
        if abs(speeds[-1] * KMH_PER_MPS - v_from) > 1e-9:
            # a jump in speed: take it over one sample
            speeds[-1] = v_from / KMH_PER_MPS
        times.extend(start + local)
        speeds.extend((v_from + (v_to - v_from) * local / seconds) / KMH_PER_MPS)
    return Cycle(np.array(times), np.array(speeds), name=name, description="segment drive")


def _check_duration(duration: float, dt_s: float, where: str) -> None:
    if not np.isfinite(dt_s) or dt_s <= 0:
        raise InputError(f"{where}: time step {dt_s!r} s: expected a value > 0")
    if not np.isfinite(duration) or duration < dt_s:
        raise InputError(f"{where}: duration {duration!r} s: expected at least one step ({dt_s} s)")
    if duration / dt_s > MAX_SYNTHETIC_STEPS:
        raise InputError(
            f"{where}: {duration:g} s in steps of {dt_s:g} s is {duration / dt_s:.3g} steps, more "
            f"than the {MAX_SYNTHETIC_STEPS:,} a run can hold; use a larger --dt or a shorter "
            "--duration"
        )


def concatenate(cycles: list[Cycle], pause_s: float = 0.0, name: str = "sequence") -> Cycle:
    """Join drives end to end, each shifted to start where the previous ended (+ a pause)."""
    times: list[np.ndarray] = []
    speeds: list[np.ndarray] = []
    grades: list[np.ndarray] = []
    offset = 0.0
    for k, cyc in enumerate(cycles):
        t = cyc.time_s - cyc.time_s[0]
        if k > 0:
            gap = max(pause_s, 1.0)
            t = t + offset + gap
            if cyc.speed_mps[0] != 0.0 or speeds[-1][-1] != 0.0:
                pass  # joined as they are: a jump becomes one acceleration sample
        times.append(t)
        speeds.append(cyc.speed_mps)
        grades.append(cyc.grade if cyc.grade is not None else np.zeros_like(t))
        offset = t[-1]
    return Cycle(
        np.concatenate(times), np.concatenate(speeds), name=name,
        grade=np.concatenate(grades), description=" + ".join(c.name for c in cycles),
    )  # fmt: skip


def cycles_dir(explicit: str | Path | None = None) -> Path | None:
    if explicit is not None:
        return Path(explicit)
    env = os.environ.get(CYCLES_ENV)
    return Path(env) if env else None


def standard_cycle(name: str, directory: str | Path | None = None) -> Cycle:
    """A named standard cycle from the cycles directory (or from ``fastsim`` when installed)."""
    key = name.lower()
    if key not in STANDARD_CYCLES:
        raise InputError(f"unknown standard cycle {name!r} (known: {', '.join(STANDARD_CYCLES)})")
    folder = cycles_dir(directory)
    if folder is not None:
        path = folder / STANDARD_CYCLES[key]
        if path.is_file():
            cyc = read_cycle_file(path)
            cyc.name = key
            return cyc
        raise InputError(
            f"cycle {name!r}: {path} not found (cycles directory from "
            f"{'--cycles-dir' if directory else CYCLES_ENV})"
        )
    from_fastsim = _fastsim_cycle(key)
    if from_fastsim is not None:
        return from_fastsim
    raise InputError(
        f"cycle {name!r} needs a cycles directory: pass --cycles-dir DIR or set {CYCLES_ENV} "
        "(e.g. ../shared/data/cycles); evtherm does not ship the cycle files"
    )


def _fastsim_cycle(key: str) -> Cycle | None:
    """UDDS or HWFET from the ``fastsim`` package (its cycles live inside its compiled module,
    not as files, so they are read with ``fastsim.Cycle.from_resource``)."""
    if key not in {"udds", "hwfet"}:
        return None
    try:
        import fastsim
    except ImportError:
        return None
    try:
        data = fastsim.Cycle.from_resource(f"{key}.csv").to_dict()
        time_s = np.asarray(data["time_seconds"], dtype=float)
        speed = np.asarray(data["speed_meters_per_second"], dtype=float)
        grade = np.asarray(data.get("grade", np.zeros_like(time_s)), dtype=float)
    except Exception as exc:  # noqa: BLE001 - a fastsim without this resource: say so
        raise InputError(
            f"cycle {key!r}: fastsim {getattr(fastsim, '__version__', '?')} is installed but "
            f"its {key}.csv resource could not be read ({exc}); pass --cycles-dir DIR"
        ) from None
    return Cycle(
        time_s,
        speed,
        name=key,
        description=f"{key.upper()} from fastsim {getattr(fastsim, '__version__', '')}",
        grade=_road_grade(grade),
    )


_TIME_NAMES = {"time_s", "time_seconds", "cycsecs"}
_SPEED_UNITS = {
    "speed_mps": 1.0,
    "speed_meters_per_second": 1.0,
    "cycmps": 1.0,
    "speed_kmh": 1.0 / KMH_PER_MPS,
    "speed_mph": MPS_PER_MPH,
}
_GRADE_NAMES = {"grade", "cycgrade"}
#: Highest plausible speed in a speed column [m/s] (about 250 km/h).
PLAUSIBLE_MAX_SPEED_MPS = 70.0


def read_cycle_file(path: str | Path) -> Cycle:
    """Read a speed trace from CSV (FASTSim 3, FASTSim 2 or unit-tagged headers).

    Read with the standard library's :mod:`csv` (a schedule is a few thousand rows of two or
    three numbers; pandas would cost more to import than the whole run).
    """
    path = Path(path)
    guards.check_input_file(path, "cycle file")
    raw = path.read_bytes()
    if raw[:2] == b"\x1f\x8b":  # a gzipped schedule reads like the plain one
        import gzip
        import zlib

        try:
            raw = gzip.decompress(raw)
        except (OSError, EOFError, zlib.error) as exc:
            raise DataError(f"{path}: corrupt or truncated gzip file ({exc})") from None
    try:
        text = raw.decode("utf-8-sig")
    except UnicodeDecodeError as exc:
        raise DataError(
            f"{path}: not a UTF-8 text file (byte {exc.start}); expected a CSV speed trace"
        ) from None
    if not text.strip():
        raise DataError(f"{path}: the file is empty (expected a header and at least 2 rows)")
    header_line = text.lstrip().splitlines()[0]
    sep = max([",", ";", "\t"], key=header_line.count)
    try:
        rows = [
            r for r in csv.reader(io.StringIO(text), delimiter=sep) if any(c.strip() for c in r)
        ]
    except csv.Error as exc:
        raise DataError(f"{path}: cannot read as CSV ({str(exc).splitlines()[0]})") from None
    header, data = rows[0], rows[1:]
    if not data:
        raise DataError(f"{path}: no data rows (expected a header and at least 2 rows)")
    columns = {c.strip().lower(): i for i, c in enumerate(header)}
    names = {c.strip().lower(): c for c in header}
    time_key = next((c for c in columns if c in _TIME_NAMES), None)
    speed_keys = [c for c in columns if c in _SPEED_UNITS]
    if len(speed_keys) > 1:
        raise DataError(
            f"{path}: {len(speed_keys)} speed columns ({', '.join(names[c] for c in speed_keys)})"
            ": expected one; remove the others"
        )
    speed_key = speed_keys[0] if speed_keys else None
    if time_key is None or speed_key is None:
        missing = "time column (time_s)" if time_key is None else "speed column"
        known = sorted(_TIME_NAMES | set(_SPEED_UNITS))
        hints = {h for c in columns for h in difflib.get_close_matches(c, known, n=1, cutoff=0.6)}
        hint = f"; did you mean {', '.join(sorted(hints))}?" if hints else ""
        raise DataError(
            f"{path}: no {missing} found among {header}{hint} (expected time_s plus "
            "one of speed_mps, speed_kmh, speed_mph, or FASTSim headers)"
        )
    # the header names the columns first; then every data row must fit under it
    for k, row in enumerate(data, start=1):
        if len(row) > len(header):
            raise DataError(
                f"{path}: cannot read as CSV (data row {k} has {len(row)} fields, the header "
                f"{len(header)})"
            )

    def column(key: str, label: str | None = None) -> np.ndarray | None:
        if key not in columns:
            return None
        return _numeric(data, columns[key], path, label or names[key])

    time_s = column(time_key)
    speed = column(speed_key) * _SPEED_UNITS[speed_key]
    grade_key = next((c for c in columns if c in _GRADE_NAMES), None)
    grade = _road_grade(column(grade_key)) if grade_key else None
    validate_trace(time_s, speed, where=str(path))  # the error names the file, not its stem
    try:
        cyc = Cycle(
            time_s - time_s[0], speed, name=path.stem, grade=grade,
            ambient_C=column("ambient_c", "ambient_C"), wind_mps=column("wind_mps", "wind_mps"),
            elevation_m=column("elevation_m", "elevation_m"), heat_W=column("heat_w", "heat_W"),
            description=f"from {path.name}",
        )  # fmt: skip
    except InputError as exc:  # name the file, not only the drive
        raise DataError(str(exc).replace(f"{path.stem}: ", f"{path}: ", 1)) from None
    cyc.meta["warnings"] = _speed_unit_warnings(speed, speed_key, path)
    return cyc


def _numeric(rows: list[list[str]], index: int, path: Path, column: str) -> np.ndarray:
    """Column ``index`` of the data rows as finite floats (an empty or missing cell is NaN)."""
    values = np.empty(len(rows))
    for k, row in enumerate(rows):
        cell = row[index].strip() if index < len(row) else ""
        try:
            value = float(cell) if cell else math.nan
            shown = repr(value)
        except ValueError:
            value, shown = math.nan, repr(cell)
        if not math.isfinite(value):
            raise DataError(
                f"{path}: column {column!r}, data row {k + 1}: expected a finite number, got "
                f"{shown}"
            )
        values[k] = value
    return values


def _speed_unit_warnings(speed_mps: np.ndarray, key: str, path: Path) -> list[str]:
    peak = float(np.max(speed_mps)) if speed_mps.size else 0.0
    if peak > PLAUSIBLE_MAX_SPEED_MPS:
        return [
            f"{path}: column {key!r} peaks at {peak:.1f} m/s ({peak * KMH_PER_MPS:.0f} km/h), "
            "implausible for a car: are the values in km/h or mph? Rename the column to "
            "speed_kmh or speed_mph"
        ]
    return []


def paper_sequence(directory: str | Path | None = None) -> Cycle:
    """The paper's identification test: UDDS x4, HWFET x2, US06 x2, 55 mph x2 (Section 3).

    Notes
    -----
    The paper's sequence (ANL D3, 2013 Nissan Leaf, Figure 2) lasts about 9,950 s and covers
    144.5 km. Built from the standard cycles, the four UDDS, two HWFET and two US06 take
    about 8,170 s; the two 55 mph segments are chosen here as ``PAPER_SEQUENCE_55MPH_S`` =
    770 s each at 24.59 m/s, each entered and left through a ``PAPER_SEQUENCE_RAMP_S`` ramp, and
    every schedule is separated by a ``PAPER_SEQUENCE_PAUSE_S`` pause at standstill. The
    result is within 1 % of the published duration and distance (see the tests).
    """
    udds = standard_cycle("udds", directory)
    hwfet = standard_cycle("hwfet", directory)
    us06 = standard_cycle("us06", directory)
    kmh_55 = 55 * MPS_PER_MPH * KMH_PER_MPS
    cruise = segments(
        [(0, kmh_55, PAPER_SEQUENCE_RAMP_S), (kmh_55, kmh_55, PAPER_SEQUENCE_55MPH_S),
         (kmh_55, 0, PAPER_SEQUENCE_RAMP_S)], name="55mph",
    )  # fmt: skip
    parts = [udds] * 4 + [hwfet] * 2 + [us06] * 2 + [cruise] * 2
    seq = concatenate(parts, pause_s=PAPER_SEQUENCE_PAUSE_S, name="paper-sequence")
    seq.description = "paper test sequence: UDDS x4, HWFET x2, US06 x2, 55 mph x2"
    return seq


def builtin_cycles() -> dict[str, str]:
    """Names accepted by :func:`load_cycle`, with a description."""
    return {
        "sinusoid[:HIGH:LOW:PERIOD]": "the paper's Figure 9 drive, 100 to 60 km/h, period 1000 s",
        "constant:KMH": "constant speed (until empty unless --duration is given)",
        "segments:A/B/S,...": "segments from A to B km/h over S seconds",
        "udds, hwfet, us06, wltc_3b": f"standard cycles from --cycles-dir or ${CYCLES_ENV}",
        "paper-sequence": "the paper's test: UDDS x4, HWFET x2, US06 x2, 55 mph x2",
        "PATH.csv": "a speed trace file (FASTSim 2/3 or time_s + speed_mps/kmh/mph)",
    }


def load_cycle(
    spec: str | Path | Cycle = "sinusoid",
    duration_s: float | None = None,
    dt_s: float = 1.0,
    cycles_dir: str | Path | None = None,
) -> Cycle:
    """Resolve a drive spec (see the module docstring) to a :class:`Cycle`.

    Examples
    --------
    >>> cyc = load_cycle("constant:80", duration_s=600)
    >>> len(cyc), round(cyc.distance_km, 3)
    (601, 13.333)
    """
    if isinstance(spec, Cycle):
        return spec
    text = str(spec).strip()
    lower = text.lower()
    try:
        if lower.startswith("constant:"):
            return constant_speed(float(text.split(":", 1)[1]), duration_s, dt_s)
        if lower == "sinusoid" or lower.startswith("sinusoid:"):
            numbers = [float(x) for x in text.split(":")[1:]]
            if len(numbers) not in (0, 2, 3):
                raise InputError(f"{text!r}: expected sinusoid or sinusoid:HIGH:LOW[:PERIOD]")
            return sinusoid(*numbers, duration_s=duration_s, dt_s=dt_s)
        if lower.startswith("segments:"):
            parts = []
            for item in text.split(":", 1)[1].split(","):
                a, b, s = (float(x) for x in item.split("/"))
                parts.append((a, b, s))
            return segments(parts, dt_s=dt_s)
    except InputError:  # an InputError is a ValueError: keep its own, precise message
        raise
    except ValueError:
        raise InputError(
            f"cycle spec {text!r}: could not read its numbers (examples: constant:80, "
            "sinusoid:100:60:1000, segments:0/50/20,50/50/600)"
        ) from None
    if lower in STANDARD_CYCLES:
        return _trim(standard_cycle(lower, cycles_dir), duration_s)
    if lower in {"paper-sequence", "paper_sequence", "paper"}:
        return _trim(paper_sequence(cycles_dir), duration_s)
    path = Path(text)
    if path.suffix or path.exists():
        guards.check_input_file(path, "cycle file")
        if _is_measured_file(path):
            return _trim(measured_cycle(path), duration_s)
        return _trim(read_cycle_file(path), duration_s)
    names = ["constant:KMH", "sinusoid", "segments:...", *STANDARD_CYCLES, "paper-sequence"]
    hint = difflib.get_close_matches(lower, names, n=1)
    suggestion = f"; did you mean {hint[0]!r}?" if hint else ""
    raise InputError(
        f"unknown cycle {text!r}{suggestion} (built in: {', '.join(names)}, or a file)"
    )


_CYCLE_HEADERS = _TIME_NAMES | set(_SPEED_UNITS)
_CYCLE_HEADERS_LOWER = {name.lower() for name in _CYCLE_HEADERS}


def _is_measured_file(path: Path) -> bool:
    """A measured-data file (logger, dyno, evtherm time series) rather than a speed schedule."""
    if path.suffix.lower() in {".xlsx", ".xls", ".txt", ".tsv"}:
        return True
    if not path.is_file():
        return False
    with path.open("rb") as handle:
        raw = handle.read(4096)
    if raw[:2] == b"\x1f\x8b":  # gzip: a logger's trip, or a gzipped schedule
        import gzip
        import zlib

        try:
            with gzip.open(path, "rb") as handle:
                raw = handle.read(4096)
        except (OSError, EOFError, zlib.error):
            return True  # the measured-data loaders say what is wrong with it
        head = raw.decode("utf-8-sig", errors="replace").lower()
        first = head.splitlines()[0] if head.strip() else ""
        return not any(name in first for name in _CYCLE_HEADERS_LOWER) or any(
            name in first for name in ("current", "voltage", "temperature_c", "soc")
        )
    if path.suffix.lower() == ".gz":
        return True  # not gzip although named so: the loaders refuse it by name
    head = raw.decode("utf-8-sig", errors="replace").lower()
    first = head.splitlines()[0] if head.strip() else ""
    # a plain schedule has only time, speed and grade-like columns; anything with battery
    # channels (current_A, voltage, temperature) is measured data
    return any(name in first for name in ("current", "voltage", "temperature_c", "soc"))


def measured_cycle(path: str | Path, index: int = 0) -> Cycle:
    """The drive of a measured-data file (see :mod:`evtherm.io`) as a :class:`Cycle`.

    Speed, grade, ambient, measured current and auxiliary power come from the file; its first
    temperature and SOC are kept in ``meta`` as the initial state.
    """
    from .io import load_drive_file
    from .io.arrays import drive_arrays

    drives = load_drive_file(path)
    drive = drives[index]
    arrays = drive_arrays(drive)
    cyc = drive_cycle(arrays)
    if drive.has("elevation_m"):
        elevation = np.asarray(drive.data["elevation_m"].to_numpy(), dtype=float)
        if elevation.size == len(cyc) and np.isfinite(elevation).all():
            cyc.elevation_m = elevation
    state = (drive.meta or {}).get("initial_state", {}) or {}
    if arrays.temperature_C is not None:
        cyc.meta["initial_temperature_C"] = float(arrays.temperature_C[0])
    if arrays.soc_pct is not None:
        cyc.meta["initial_soc_pct"] = float(arrays.soc_pct[0])
    cyc.meta["initial_state"] = state
    cyc.meta["warnings"] = (
        [f"{Path(path).name}: the file holds {len(drives)} drives; the first is used"]
        if len(drives) > 1
        else []
    )
    cyc.description = f"measured drive {drive.name} ({drive.format})"
    return cyc


def drive_cycle(drive, use_aux: bool = True) -> Cycle:
    """The :class:`Cycle` of a measured drive (speed, grade, ambient, current, aux).

    Parameters
    ----------
    drive : evtherm.io.arrays.DriveArrays
        A measured drive.
    use_aux : bool, optional
        Pass the measured auxiliary power (heater + A/C) [W] to the model (default True).

    Returns
    -------
    Cycle
    """
    return Cycle(
        drive.time_s,
        drive.speed_mps,
        name=drive.name,
        grade=drive.grade,
        ambient_C=drive.ambient_C,
        current_A=drive.current_A,
        aux_power_W=drive.aux_power_W if use_aux else None,
        heat_W=getattr(drive, "heat_W", None),
    )


def _trim(cyc: Cycle, duration_s: float | None) -> Cycle:
    if duration_s is None:
        return cyc
    keep = cyc.time_s - cyc.time_s[0] <= duration_s + 1e-9
    if keep.sum() < 2:
        raise InputError(f"--duration {duration_s} s leaves fewer than 2 samples of {cyc.name}")

    def cut(x):
        return None if x is None else x[keep]

    return replace(
        cyc, time_s=cyc.time_s[keep], speed_mps=cyc.speed_mps[keep], grade=cut(cyc.grade),
        ambient_C=cut(cyc.ambient_C), wind_mps=cut(cyc.wind_mps), current_A=cut(cyc.current_A),
        aux_power_W=cut(cyc.aux_power_W), aux_current_A=cut(cyc.aux_current_A),
        btms_enable=cut(cyc.btms_enable), elevation_m=cut(cyc.elevation_m),
        heat_W=cut(cyc.heat_W),
    )  # fmt: skip

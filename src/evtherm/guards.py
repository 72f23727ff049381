"""Guards at the edges of a run: inputs checked at the API boundary, outputs checked at the end.

Two kinds of functions live here, so that every front (:func:`evtherm.simulation.simulate`,
:mod:`evtherm.batch`, :mod:`evtherm.online`, :mod:`evtherm.charging`, :mod:`evtherm.studies`)
calls the same one-liners instead of repeating checks:

* **input validators** raise an :class:`~evtherm.errors.InputError` whose message names the
  argument, the channel, the row and what was expected (``Cycle`` channels, the inputs of
  :meth:`OnlineStepper.step` and :meth:`OnlineStepper.reset`, the initial states and ``threads``
  of :func:`evtherm.batch.simulate_batch`);
* **the finite-and-physical guard** looks at what a run produced. A value that is not finite, a
  temperature below absolute zero (-273.15 C) or above :data:`MAX_TEMPERATURE_C` means the
  numbers no longer describe a pack: the run ends there with status ``numerical_failure`` (the
  rows before the first bad one are kept, a warning names the column, row and time). An SOC
  outside [0, 100] % is physical nonsense but not a numerical failure: the run goes on with a
  named warning (``soc_above_100`` / ``soc_below_0``).
"""

from __future__ import annotations

import math
import numbers
from collections.abc import Mapping, MutableMapping

import numpy as np

from .errors import InputError, NumericalError

#: Lowest temperature a state may take [C] (absolute zero).
ABSOLUTE_ZERO_C = -273.15
#: Highest pack temperature the guard accepts [C]: far above any cell's thermal runaway
#: (about 150-250 C), so a value above it can only come from numbers that have blown up.
MAX_TEMPERATURE_C = 1000.0
#: Range of an ambient temperature channel or argument [C] (as simulate's ``ambient_C``).
AMBIENT_RANGE_C = (-80.0, 150.0)
#: Largest road grade accepted, rise over run [-] (1 = 45 degrees; the steepest public roads
#: are about 0.35).
MAX_GRADE = 1.0
#: Status of a run stopped by the guard.
NUMERICAL_FAILURE = "numerical_failure"
#: Warning names (the start of the warning text).
WARN_NUMERICAL = "numerical_failure"
WARN_SOC_HIGH = "soc_above_100"
WARN_SOC_LOW = "soc_below_0"
#: Columns of a time series the guard checks first (then every other float column).
GUARDED_COLUMNS = (
    "temperature_C", "soc_pct", "current_A", "voltage_V", "power_W", "charge_Ah", "energy_Wh",
    "distance_km", "ocv_V", "heat_btms_W", "btms_power_W",
)  # fmt: skip


def _guarded(columns: Mapping[str, np.ndarray]) -> list[str]:
    """The guarded columns present, then every other float array of the run."""
    first = [c for c in GUARDED_COLUMNS if c in columns]
    rest = [
        c for c, v in columns.items()
        if c not in first and isinstance(v, np.ndarray) and v.dtype.kind == "f" and v.ndim == 1
    ]  # fmt: skip
    return first + rest


def number_text(value) -> str:
    """A value for a message: short (``%.6g``), never a numpy repr or 300 digits."""
    if isinstance(value, bool | np.bool_):
        return str(bool(value))
    if isinstance(value, numbers.Real):
        short = repr(float(value))
        return short if len(short) <= 12 else f"{float(value):.6g}"
    text = repr(value)
    return text if len(text) <= 40 else text[:37] + "..."


# --------------------------------------------------------------------------------------------
# Input validators
# --------------------------------------------------------------------------------------------
def check_real(name: str, value, low: float = -math.inf, high: float = math.inf) -> float:
    """``value`` as a float: a finite real number (numpy scalars too) in [low, high]."""
    ok = isinstance(value, numbers.Real) and not isinstance(value, bool | np.bool_)
    number = float(value) if ok else math.nan
    if not (ok and math.isfinite(number) and low <= number <= high):
        where = "" if (low, high) == (-math.inf, math.inf) else f" in [{low:g}, {high:g}]"
        raise InputError(f"{name} = {number_text(value)}: expected a finite number{where}")
    return number


def check_cycle_channels(cycle, channels) -> None:
    """The optional ``channels`` (attribute names) of a :class:`~evtherm.cycles.Cycle`: one per
    sample, finite, and the ambient temperature and grade in range. Raises an InputError naming
    channel and row."""
    n = cycle.time_s.size
    for name in channels:
        value = getattr(cycle, name)
        if value is None:
            continue
        arr = np.asarray(value, dtype=float) if _numeric(value) else None
        if arr is None:
            raise InputError(f"{cycle.name}: {name}: expected numbers, got {number_text(value)}")
        if arr.ndim > 1 or (arr.ndim == 1 and arr.size != n):
            raise InputError(
                f"{cycle.name}: {name} has {arr.size} values for {n} samples: expected one "
                "value or one per sample"
            )
        arr = np.broadcast_to(arr, (n,))
        _finite_rows(cycle.name, name, arr)
        if name == "ambient_C":
            _range_rows(cycle.name, name, arr, *AMBIENT_RANGE_C, "C")
        elif name == "grade":
            _range_rows(cycle.name, name, arr, -MAX_GRADE, MAX_GRADE, "(rise over run)")
        setattr(cycle, name, arr.copy())


def _numeric(value) -> bool:
    try:
        np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        return False
    return True


def _finite_rows(where: str, name: str, arr: np.ndarray) -> None:
    bad = np.flatnonzero(~np.isfinite(arr))
    if bad.size:
        raise InputError(
            f"{where}: {name} is not finite at row {bad[0]} (value "
            f"{number_text(arr[bad[0]])}); {bad.size} such rows in all"
        )


def _range_rows(where: str, name: str, arr, low: float, high: float, unit: str) -> None:
    bad = np.flatnonzero((arr < low) | (arr > high))
    if bad.size:
        raise InputError(
            f"{where}: {name} = {number_text(arr[bad[0]])} at row {bad[0]}: expected a value in "
            f"[{low:g}, {high:g}] {unit}; {bad.size} such rows in all"
        )


def check_online_step(value, ambient_C, dt_s, grade, wind_mps, aux_power_W, drive_from) -> None:
    """The inputs of one :meth:`OnlineStepper.step`: finite numbers, ambient and grade in range,
    a speed >= 0. The common case costs one addition and one comparison."""
    try:
        total = value + ambient_C + dt_s + grade + wind_mps + aux_power_W
        fast = (
            math.isfinite(total)
            and AMBIENT_RANGE_C[0] <= ambient_C <= AMBIENT_RANGE_C[1]
            and -MAX_GRADE <= grade <= MAX_GRADE
            and (drive_from != "speed" or value >= 0.0)
        )
    except TypeError:
        fast = False
    if fast:
        return
    what = "speed_mps" if drive_from == "speed" else "current_A"
    check_real(f"OnlineStepper.step: {what}", value, 0.0 if drive_from == "speed" else -math.inf)
    check_real("OnlineStepper.step: ambient_C", ambient_C, *AMBIENT_RANGE_C)
    check_real("OnlineStepper.step: dt_s", dt_s)
    check_real("OnlineStepper.step: grade", grade, -MAX_GRADE, MAX_GRADE)
    check_real("OnlineStepper.step: wind_mps", wind_mps)
    check_real("OnlineStepper.step: aux_power_W", aux_power_W)
    raise InputError(  # pragma: no cover - the sum overflowed although each value is finite
        "OnlineStepper.step: the inputs are too large to add up; expected physical values"
    )


def check_initial_state(where: str, t0_C, soc0_pct) -> tuple[float, float]:
    """Initial temperature in [-80, 150] C and SOC in [0, 100] %, as floats."""
    return (
        check_real(f"{where}: t0_C", t0_C, -80.0, 150.0),
        check_real(f"{where}: soc0_pct", soc0_pct, 0.0, 100.0),
    )


def check_online_outputs(values: tuple[float, float, float], sample: int) -> None:
    """After a step: a state that is no longer finite is a numerical failure (raised)."""
    t, soc, i = values
    if math.isfinite(t + soc + i) and ABSOLUTE_ZERO_C <= t <= MAX_TEMPERATURE_C:
        return
    raise NumericalError(
        f"{WARN_NUMERICAL}: OnlineStepper sample {sample}: temperature "
        f"{number_text(t)} C, SOC {number_text(soc)} %, current {number_text(i)} A are not "
        "finite or not physical; check the parameter set (evtherm check); reset() to go on"
    )


def check_batch_option(name: str, value, n: int, low: float, high: float) -> None:
    """A per-parameter-set option of simulate_batch: None, or numbers (one or n) in range.

    None means "the default"; a NaN given explicitly is refused, as :func:`simulate` does.
    """
    if value is None:
        return
    try:
        arr = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        raise InputError(f"{name} = {number_text(value)}: expected numbers") from None
    flat = arr.ravel()
    bad = np.flatnonzero(~np.isfinite(flat) | (flat < low) | (flat > high))
    if bad.size:
        at = f" (parameter set {bad[0]})" if arr.ndim else ""
        raise InputError(
            f"{name} = {number_text(flat[bad[0]])}{at}: expected a finite value in "
            f"[{low:g}, {high:g}] (None for the default)"
        )


def check_threads(threads) -> int | None:
    """``threads``: None or an integer from 1 to the cores numba may use."""
    if threads is None:
        return None
    ok = isinstance(threads, numbers.Integral) and not isinstance(threads, bool | np.bool_)
    limit = _max_threads()
    if not ok or not 1 <= int(threads) <= limit:
        raise InputError(
            f"threads = {number_text(threads)}: expected an integer from 1 to {limit} "
            "(the threads numba may use) or None"
        )
    return int(threads)


def _max_threads() -> int:
    try:
        import numba

        return int(numba.config.NUMBA_NUM_THREADS)
    except ImportError:  # pragma: no cover
        import os

        return os.cpu_count() or 1


# --------------------------------------------------------------------------------------------
# The finite-and-physical guard
# --------------------------------------------------------------------------------------------
def _sound(columns: Mapping[str, np.ndarray]) -> bool:
    """Fast path: one reduction per column, no temporary arrays (a NaN or inf makes the
    total non-finite; an overflow of finite values only sends it to the slow path)."""
    total = 0.0
    with np.errstate(over="ignore", invalid="ignore"):
        for name in _guarded(columns):
            total += float(np.sum(columns[name]))
        temperature = np.asarray(columns.get("temperature_C", [0.0]))
        if temperature.size == 0:
            return math.isfinite(total)
        low, high = float(temperature.min()), float(temperature.max())
    return math.isfinite(total) and ABSOLUTE_ZERO_C <= low and high <= MAX_TEMPERATURE_C


def first_failure(columns: Mapping[str, np.ndarray]) -> tuple[int, str, float] | None:
    """The first row where a guarded column is not finite or a temperature not physical:
    ``(row, column, value)``, or None when every row is sound."""
    first: tuple[int, str, float] | None = None
    for name in _guarded(columns):
        arr = np.asarray(columns[name], dtype=float)
        bad = ~np.isfinite(arr)
        if name == "temperature_C":
            with np.errstate(invalid="ignore"):
                bad |= (arr < ABSOLUTE_ZERO_C) | (arr > MAX_TEMPERATURE_C)
        rows = np.flatnonzero(bad)
        if rows.size and (first is None or rows[0] < first[0]):
            first = (int(rows[0]), name, float(arr[rows[0]]))
    return first


def finish_run(
    columns: MutableMapping[str, np.ndarray], status: str, warnings: list[str], where: str
) -> str:
    """The guard at the end of a run of :func:`evtherm.simulation.simulate`.

    Cuts ``columns`` (a dict of equal-length arrays) before the first row that is not finite
    or whose temperature is below -273.15 C or above :data:`MAX_TEMPERATURE_C`, appends a
    ``numerical_failure`` warning naming column, row and time, and returns the status
    (``numerical_failure`` then, else ``status`` unchanged). An SOC above 100 % or below 0 %
    adds a named warning. Raises :class:`~evtherm.errors.NumericalError` when the very first
    row already fails (nothing sound to return).
    """
    failure = None if _sound(columns) else first_failure(columns)
    t = np.asarray(columns["time_s"])
    if failure is not None:
        row, name, value = failure
        text = (
            f"{WARN_NUMERICAL}: {name} = {number_text(value)} at row {row} "
            f"(t = {t[row]:.6g} s) is not finite or not physical"
        )
        hint = " (see evtherm check)"
        if row == 0:
            raise NumericalError(f"{where}: {text}, from the first sample{hint}")
        for key in list(columns):
            columns[key] = columns[key][:row]
        warnings.append(f"{text}; the run stops before it{hint}")
        status = NUMERICAL_FAILURE
        t = t[:row]
    soc_warnings(
        np.asarray(columns["soc_pct"]), t, warnings, stopped_at_floor=status == "soc-floor"
    )
    return status


def soc_warnings(
    soc: np.ndarray, t: np.ndarray, warnings: list[str], stopped_at_floor: bool = False
) -> None:
    """Named warnings for an SOC above 100 % or below 0 % (first time, how many rows).

    A run stopped at an SOC floor of 0 % ends on the first row at or below it, which lies a
    fraction of one step's charge below 0 %: that last row alone is the stop, not a pack run
    on past empty, and gives no warning.
    """
    if stopped_at_floor and soc.size and soc[-1] < -1e-9 and np.all(soc[:-1] >= -1e-9):
        soc = soc[:-1]
        t = t[:-1]
    for name, mask, text in (
        (WARN_SOC_HIGH, soc > 100.0 + 1e-9, "above 100 % (regenerative braking into a full pack"
         " is not limited in this model)"),
        (WARN_SOC_LOW, soc < -1e-9, "below 0 % (the pack ran on past empty)"),
    ):  # fmt: skip
        rows = np.flatnonzero(mask)
        if rows.size:
            warnings.append(
                f"{name}: SOC {text}, first at t = {t[rows[0]]:.6g} s (row {rows[0]}, "
                f"{number_text(soc[rows[0]])} %), {rows.size} rows in all"
            )


#: Summary columns of a batch that must be finite in a sound run.
BATCH_FINITE = (
    "duration_s", "distance_km", "charge_Ah", "energy_kWh", "soc_initial_pct", "soc_final_pct",
    "temperature_initial_C", "temperature_final_C", "temperature_max_C", "temperature_min_C",
    "current_max_A", "current_min_A", "current_rms_A", "voltage_min_V", "voltage_max_V",
)  # fmt: skip


def finish_batch(columns: dict) -> None:
    """The guard on a batch summary, its columns by name (NumPy arrays, changed in place
    before the DataFrame is built): a run with a value that is not finite or a temperature
    outside [-273.15, MAX_TEMPERATURE_C] gets the status ``numerical_failure``;
    ``soc_out_of_range`` (added last) marks an initial or final SOC outside [0, 100]."""
    bad = np.zeros(len(columns["status"]), dtype=bool)
    with np.errstate(invalid="ignore"):
        for col in BATCH_FINITE:
            if col in columns:
                bad |= ~np.isfinite(columns[col])
        for col in ("temperature_max_C", "temperature_min_C"):
            if col in columns:
                t = columns[col]
                bad |= (t < ABSOLUTE_ZERO_C) | (t > MAX_TEMPERATURE_C)
        out_of_range = np.zeros_like(bad)
        for col in ("soc_initial_pct", "soc_final_pct"):
            soc = columns[col]
            out_of_range |= (soc < -1e-9) | (soc > 100.0 + 1e-9)
    columns["soc_out_of_range"] = out_of_range
    if bad.any():
        status = np.array(columns["status"], dtype=object)
        status[bad] = NUMERICAL_FAILURE
        columns["status"] = status


def finish_arrays(result: dict) -> None:
    """The guard on :func:`evtherm.batch.run_arrays` output (changed in place): cut before the
    first unsound row and set ``status`` to ``numerical_failure``; raise when row 0 fails."""
    failure = first_failure(result)
    if failure is None:
        return
    row, name, value = failure
    if row == 0:
        raise NumericalError(
            f"run_arrays: {WARN_NUMERICAL}: {name} = {number_text(value)} at the first sample; "
            "check the parameter set (evtherm check)"
        )
    for key, arr in list(result.items()):
        if isinstance(arr, np.ndarray) and arr.ndim == 1 and arr.size >= row:
            result[key] = arr[:row]
    result.update(status=NUMERICAL_FAILURE, rows=row)


def check_batch_options(t0_C, soc0_pct, ambient_C, threads, n_sets: int) -> None:
    """The per-run options of :func:`evtherm.batch.simulate_batch` and its helpers."""
    check_batch_option("t0_C", t0_C, n_sets, -80.0, 150.0)
    check_batch_option("soc0_pct", soc0_pct, n_sets, 0.0, 100.0)
    check_batch_option("ambient_C", ambient_C, n_sets, *AMBIENT_RANGE_C)
    check_threads(threads)


#: SOC points on which a voltage curve is checked (the grid of the compiled loop's table).
CURVE_CHECK_POINTS = 1001


def curve_values(curve) -> tuple[np.ndarray, np.ndarray]:
    """A voltage curve on the 0..100 % grid, numpy's overflow warnings silenced."""
    soc = np.linspace(0.0, 100.0, CURVE_CHECK_POINTS)
    with np.errstate(all="ignore"):
        voltage = np.asarray(curve.open_circuit_V(soc), dtype=float)
    return soc, np.broadcast_to(voltage, soc.shape)


def check_voltage_curve(curve, where: str) -> None:
    """A voltage curve must be finite and positive from 0 to 100 % SOC (ParameterError)."""
    from .errors import ParameterError

    soc, voltage = curve_values(curve)
    with np.errstate(invalid="ignore"):
        bad = np.flatnonzero(~np.isfinite(voltage) | (voltage <= 0))
    if bad.size:
        k = bad[0]
        raise ParameterError(
            f"{where}: the open-circuit voltage is {number_text(voltage[k])} V at SOC "
            f"{soc[k]:g} % ({bad.size} of {soc.size} points): expected > 0 V from 0 to 100 %"
        )


#: Ranges of scenario values by the end of their key (the unit in the name).
SCENARIO_RANGES = (
    ("dt_s", 1e-3, 3600.0),
    ("duration_s", 0.0, 1e7),
    ("_C", -80.0, 150.0),
    ("_pct", 0.0, 100.0),
    ("_W", 0.0, 1e7),
    ("_K", 0.0, 50.0),
    ("start_hour", 0.0, 24.0),
    ("cop_heating", 1e-3, 100.0),
    ("cop_cooling", 1e-3, 100.0),
)


def check_scenario_numbers(scenario: dict, defaults: dict, origin: str, where: str = "") -> None:
    """Every value of a study scenario whose built-in default is a number must be a finite
    number in the range of its unit (:data:`SCENARIO_RANGES`); raises an InputError naming the
    file and the key."""
    for key, default in defaults.items():
        here = f"{where}{key}"
        value = scenario.get(key)
        if isinstance(default, dict) and isinstance(value, dict) and key != "set":
            check_scenario_numbers(value, default, origin, here + ".")
            continue
        numeric_default = isinstance(default, int | float) and not isinstance(default, bool)
        if not numeric_default or key == "spec" or key not in scenario:
            continue
        low, high = next(((lo, hi) for end, lo, hi in SCENARIO_RANGES if key.endswith(end)),
                         (-math.inf, math.inf))  # fmt: skip
        check_real(f"{origin}: {here}", value, low, high)


def check_input_file(path, what: str = "file") -> None:
    """``path`` must be an existing regular file: a folder, a FIFO, a socket or a device is
    refused by name (a FIFO would block the read forever). Raises a DataError."""
    import os
    import stat
    from pathlib import Path

    from .errors import DataError

    path = Path(path)
    try:
        mode = os.stat(path).st_mode
    except FileNotFoundError:
        raise DataError(f"{path}: {what} not found (no such file)") from None
    except OSError as exc:
        raise DataError(f"{path}: cannot read the {what} ({exc.strerror})") from None
    if stat.S_ISDIR(mode):
        raise DataError(f"{path}: a folder, not a {what}")
    if not stat.S_ISREG(mode):
        kind = "a FIFO (named pipe)" if stat.S_ISFIFO(mode) else "not a regular file"
        raise DataError(f"{path}: {kind}; expected a {what} (a regular file)")

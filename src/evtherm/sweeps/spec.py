"""A sweep spec (``[sweep]`` in a TOML file) read, checked and expanded into a plan of runs.

Everything a user can get wrong is found here, before any run starts, and raised as an
:class:`~evtherm.errors.InputError` that names the key: an unknown key, an empty axis, a value
of the wrong type, a distribution with impossible parameters, a drawn or swept value outside a
parameter's range, a sweep larger than the stated limit.

The runs are the product of the axes, in the order they appear in ``[sweep]`` (``presets`` and
``params`` together form one vehicle axis), times the draws (innermost). Run ``i`` of the
product has ``run_index = i``; its axis positions are ``numpy.unravel_index(i, plan.shape)``.
"""

from __future__ import annotations

import difflib
import hashlib
import itertools
import json
import math
import tomllib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from ..errors import InputError, ParameterError
from .draws import Draws, fit_group, parse_distribution

#: A sweep with more runs than this needs ``yes=True`` (``--yes``) or a larger ``max_runs``.
DEFAULT_MAX_RUNS = 10_000_000
#: Most runs per chunk by default (one Parquet file, one task, one batch call per group).
DEFAULT_CHUNK_SIZE = 10_000
#: By default a sweep has at least this many chunks (for parallelism), of at least
#: :data:`MIN_CHUNK_SIZE` runs.
MIN_CHUNKS = 32
MIN_CHUNK_SIZE = 100


def default_chunk_size(n_runs: int) -> int:
    """``ceil(n_runs / 32)`` within [100, 10,000]: a function of the sweep only, not of the
    cluster, so that a sweep resumed on other workers has the same chunks."""
    return max(MIN_CHUNK_SIZE, min(DEFAULT_CHUNK_SIZE, -(-n_runs // MIN_CHUNKS)))


#: Scalar options of ``[sweep]`` and what they accept.
OPTIONS = {
    "cycles_dir": "a folder of standard cycle CSVs",
    "duration_s": "a length [s] for synthetic drives (and a cap for the others)",
    "dt_s": "the step of synthetic drives [s]",
    "integrator": "exact or euler",
    "drive_from": "speed or current",
    "on_infeasible": "stop or clip",
    "stop_at_floor": "true or false",
    "chunk_size": "runs per chunk",
    "max_runs": "the largest sweep run without yes/--yes",
}
#: Axes with a name of their own -> column name in the dataset.
NAMED_AXES = {
    "presets": "preset",
    "params": "params",
    "cycles": "cycle",
    "ambient_C": "ambient_C",
    "t0_C": "t0_C",
    "soc0_pct": "soc0_pct",
}
#: Allowed range of the per-run temperatures and SOC (as simulate_batch checks them).
_RANGES = {"ambient_C": (-80.0, 150.0), "t0_C": (-80.0, 150.0), "soc0_pct": (0.0, 100.0)}
_CHOICES = {
    "integrator": ("exact", "euler"),
    "drive_from": ("speed", "current"),
    "on_infeasible": ("stop", "clip"),
}
#: Summary columns of a run (the batch summary less the labels the sweep records itself).
SUMMARY_COLUMNS = [
    "duration_s", "distance_km", "charge_Ah", "energy_kWh", "consumption_Wh_per_km",
    "soc_initial_pct", "soc_final_pct", "temperature_initial_C", "temperature_final_C",
    "temperature_max_C", "temperature_min_C", "range_km", "time_to_empty_s", "range_basis",
    "status", "soc_floor_pct", "average_speed_kmh", "current_max_A", "current_min_A",
    "current_rms_A", "btms_energy_kWh", "rows", "infeasible_time_s", "eta_negative_steps",
    "voltage_min_V", "voltage_max_V", "temperature_out_of_range",
]  # fmt: skip
#: Spec keys that do not change any row (left out of the fingerprint that --resume checks).
_NOT_INPUTS = {"max_runs", "cycles_dir", "chunk_size"}
#: Batch summary columns not written (the sweep's own input columns say the same).
DROPPED_COLUMNS = {"preset", "cycle", "t0_C", "ambient_C"}


def _digest(obj: Any) -> str:
    return hashlib.sha256(json.dumps(obj, sort_keys=True, default=repr).encode()).hexdigest()


def params_hash(params) -> str:
    """SHA-256 of a parameter set's values (not its name or sources)."""
    return _digest(params.flat())


def cycle_hash(cycle) -> str:
    """SHA-256 of a drive's name and every channel's samples."""
    h = hashlib.sha256(cycle.name.encode())
    for name in ("time_s", "speed_mps", "grade", "ambient_C", "wind_mps", "current_A",
                 "aux_power_W", "aux_current_A", "btms_enable"):  # fmt: skip
        value = getattr(cycle, name, None)
        h.update(name.encode())
        if value is not None:
            h.update(np.ascontiguousarray(value, dtype=float).tobytes())
    h.update(json.dumps(cycle.meta, sort_keys=True, default=repr).encode())
    return h.hexdigest()


@dataclass
class Vehicle:
    """One entry of the vehicle axis: its column (``preset`` or ``params``), label and set."""

    column: str
    label: str
    params: Any
    hash: str


@dataclass
class Drive:
    """One entry of the cycle axis: the spec as written and the loaded drive."""

    label: str
    cycle: Any
    hash: str


@dataclass
class Axis:
    """An axis of the product: its spec key, dataset column and values."""

    key: str
    column: str
    values: list
    kind: str  # "vehicle", "cycle", "run" (ambient, t0, soc0) or "param"


@dataclass
class SweepPlan:
    """A checked sweep: the axes, the draws, the outputs and the options (picklable)."""

    spec: dict
    spec_text: str | None
    source: str
    axes: list[Axis]
    vehicles: list[Vehicle]
    drives: list[Drive]
    draws: Draws | None
    summary_columns: list[str] | None
    history: list[str]
    history_every_s: float
    options: dict
    chunk_size: int
    max_runs: int
    evtherm_version: str
    fit_report_hash: str | None = None
    chunk_size_explicit: bool = False
    cache: dict = field(default_factory=dict, repr=False, compare=False)

    def __getstate__(self):
        state = self.__dict__.copy()
        state["cache"] = {}
        return state

    @property
    def shape(self) -> tuple[int, ...]:
        dims = [len(a.values) for a in self.axes]
        return tuple(dims + ([self.draws.n] if self.draws else []))

    @property
    def n_runs(self) -> int:
        return math.prod(self.shape)

    @property
    def n_chunks(self) -> int:
        return -(-self.n_runs // self.chunk_size)

    def chunk_range(self, chunk: int) -> tuple[int, int]:
        start = chunk * self.chunk_size
        return start, min(start + self.chunk_size, self.n_runs)

    def axis(self, kind_or_key: str) -> int | None:
        """Position of the axis with that kind (vehicle, cycle) or key, None when absent."""
        for i, a in enumerate(self.axes):
            if a.kind == kind_or_key or a.key == kind_or_key:
                return i
        return None

    def params_hashes(self) -> dict[str, str]:
        return {v.label: v.hash for v in self.vehicles}

    def cycle_hashes(self) -> dict[str, str]:
        return {d.label: d.hash for d in self.drives}

    @property
    def fingerprint(self) -> str:
        """What a dataset must match to be resumed: spec, inputs' hashes, version, chunking."""
        table = {k: v for k, v in self.spec.get("sweep", {}).items() if k not in _NOT_INPUTS}
        return _digest(
            {
                "spec": table,
                "params": self.params_hashes(),
                "cycles": self.cycle_hashes(),
                "fit_report": self.fit_report_hash,
                "evtherm": self.evtherm_version,
                "chunk_size": self.chunk_size,
                "n_runs": self.n_runs,
            }
        )

    def metadata(self) -> dict:
        """The dataset's metadata (each Parquet file's ``evtherm.sweep`` entry, the manifest)."""
        return {
            "format": "evtherm-sweep/1",
            "evtherm_version": self.evtherm_version,
            "fingerprint": self.fingerprint,
            "spec": self.spec,
            "spec_toml": self.spec_text,
            "source": self.source,
            "params_hashes": self.params_hashes(),
            "cycle_hashes": self.cycle_hashes(),
            "fit_report_hash": self.fit_report_hash,
            "axes": [a.column for a in self.axes] + (["draw"] if self.draws else []),
            "shape": list(self.shape),
            "n_runs": self.n_runs,
            "chunk_size": self.chunk_size,
            "n_chunks": self.n_chunks,
        }


# --------------------------------------------------------------------------------------------
# Reading
# --------------------------------------------------------------------------------------------
def load_sweep(
    spec: str | Path | dict | SweepPlan,
    *,
    cycles_dir: str | Path | None = None,
    chunk_size: int | None = None,
    max_runs: int | None = None,
    yes: bool = False,
) -> SweepPlan:
    """Read and check a sweep spec: a TOML file, its text parsed as a dict, or a plan.

    Parameters
    ----------
    spec : path, dict or SweepPlan
        A TOML file with a ``[sweep]`` table, or the parsed document (``{"sweep": {...}}``).
        Relative file names in it (``params``, cycle files, ``fit_report``) are relative to the
        file's folder (to the working folder for a dict).
    cycles_dir : path, optional
        Folder of the standard cycles (overrides ``sweep.cycles_dir``; else
        ``$EVTHERM_CYCLES_DIR``).
    chunk_size, max_runs : int, optional
        Override ``sweep.chunk_size`` (default :func:`default_chunk_size`: at least 32 chunks,
        100 to 10,000 runs each) and ``sweep.max_runs`` (default 10,000,000).
    yes : bool
        Run a sweep larger than ``max_runs`` anyway.

    Returns
    -------
    SweepPlan
    """
    if isinstance(spec, SweepPlan):
        plan = spec
        if chunk_size is not None:
            plan.chunk_size = _positive_int("chunk_size", chunk_size)
            plan.chunk_size_explicit = True
        if max_runs is not None:
            plan.max_runs = _positive_int("max_runs", max_runs)
        _check_size(plan, yes)
        return plan
    text = None
    if isinstance(spec, dict):
        doc, base_dir, source = spec, Path.cwd(), "<dict>"
    else:
        path = Path(spec)
        if not path.is_file():
            raise InputError(f"{path}: sweep spec not found")
        try:
            text = path.read_text(encoding="utf-8")
            doc = tomllib.loads(text)
        except UnicodeDecodeError as exc:
            raise InputError(f"{path}: not a UTF-8 text file ({exc.reason})") from None
        except tomllib.TOMLDecodeError as exc:
            raise InputError(f"{path}: not valid TOML: {exc}") from None
        base_dir, source = path.resolve().parent, str(path)
    try:
        plan = _plan(doc, base_dir, source, text, cycles_dir, chunk_size, max_runs)
    except InputError as exc:
        raise type(exc)(f"{source}: {exc}") from None
    _check_size(plan, yes)
    return plan


def _check_size(plan: SweepPlan, yes: bool) -> None:
    if plan.n_runs > plan.max_runs and not yes:
        raise InputError(
            f"{plan.source}: sweep: {plan.n_runs:,} runs "
            f"({' x '.join(str(n) for n in plan.shape)}) exceed the limit of {plan.max_runs:,} "
            "(sweep.max_runs); pass --yes (yes=True) to run it, or raise max_runs"
        )


def _positive_int(where: str, value) -> int:
    if isinstance(value, bool) or not isinstance(value, int) or value < 1:
        raise InputError(f"sweep.{where} = {value!r}: expected an integer >= 1")
    return int(value)


def _number(where: str, value) -> float:
    if isinstance(value, bool) or not isinstance(value, int | float) or not math.isfinite(value):
        raise InputError(f"{where} = {value!r}: expected a finite number")
    return float(value)


def _list(where: str, value, item) -> list:
    """A non-empty list (a scalar is a list of one), each item checked by ``item``."""
    values = value if isinstance(value, list) else [value]
    if not values:
        raise InputError(f"{where}: empty axis (give at least one value, or leave the key out)")
    return [item(f"{where}[{i}]", v) for i, v in enumerate(values)]


def _string(where: str, value) -> str:
    if not isinstance(value, str) or not value.strip():
        raise InputError(f"{where} = {value!r}: expected a non-empty string")
    return value.strip()


def _unknown(where: str, key: str, known: list[str]) -> InputError:
    hint = difflib.get_close_matches(key, known, n=1, cutoff=0.6)
    suggestion = f"; did you mean {hint[0]!r}?" if hint else ""
    return InputError(f"{where}.{key}: unknown key{suggestion}")


def _is_param_key(key: str) -> bool:
    from ..params import split_key

    try:
        split_key(key)
    except ParameterError:
        return False
    return True


def _resolve(base_dir: Path, text: str) -> str:
    path = Path(text)
    if not path.is_absolute() and (base_dir / path).exists():
        return str(base_dir / path)
    return text


def _plan(doc, base_dir, source, text, cycles_dir, chunk_size, max_runs) -> SweepPlan:
    from .. import __version__
    from ..cycles import load_cycle
    from ..params import all_keys, load_params

    if not isinstance(doc, dict) or "sweep" not in doc:
        raise InputError("no [sweep] table (see docs/sweeps.md)")
    for key in doc:
        if key != "sweep":
            raise InputError(
                f"[{key}]: unknown table (a sweep spec has [sweep], [sweep.draws], [sweep.outputs])"
            )
    table = doc["sweep"]
    if not isinstance(table, dict):
        raise InputError("sweep: expected a table")
    known = [*OPTIONS, *NAMED_AXES, "draws", "outputs", *all_keys()]
    for key in table:
        if key not in OPTIONS and key not in NAMED_AXES and key not in {"draws", "outputs"}:
            if not _is_param_key(key):
                raise _unknown("sweep", key, known)
            if key in ("battery.voltage_curve", "battery.resistance_soc_factor"):
                raise InputError(f"sweep.{key}: a table, not a number; it cannot be an axis")

    options = _options(table)
    folder = cycles_dir if cycles_dir is not None else options.pop("cycles_dir", None)
    options.pop("cycles_dir", None)
    if folder is not None:
        folder = _resolve(base_dir, str(folder))

    # the vehicle axis (presets and params files together, at the first of the two)
    vehicles: list[Vehicle] = []
    for key, column in (("presets", "preset"), ("params", "params")):
        if key not in table:
            continue
        for i, name in enumerate(_list(f"sweep.{key}", table[key], _string)):
            where = f"sweep.{key}[{i}]"
            target = name if key == "presets" else _resolve(base_dir, name)
            try:
                params = load_params(target)
            except InputError as exc:
                raise type(exc)(f"{where}: {exc}") from None
            vehicles.append(Vehicle(column, name, params, params_hash(params)))
    if not vehicles:
        params = load_params(None)
        vehicles.append(Vehicle("preset", params.name, params, params_hash(params)))
    labels = [v.label for v in vehicles]
    if len(set(labels)) != len(labels):
        raise InputError(f"sweep.presets/params: a vehicle is listed twice ({labels})")

    if "cycles" not in table:
        raise InputError("sweep.cycles: missing (name at least one drive: udds, constant:80, ...)")
    drives: list[Drive] = []
    for i, name in enumerate(_list("sweep.cycles", table["cycles"], _string)):
        try:
            cyc = load_cycle(
                _resolve(base_dir, name),
                duration_s=options.get("duration_s"),
                dt_s=options.get("dt_s", 1.0),
                cycles_dir=folder,
            )
        except InputError as exc:
            raise type(exc)(f"sweep.cycles[{i}] = {name!r}: {exc}") from None
        if options.get("drive_from") == "current" and cyc.current_A is None:
            raise InputError(
                f"sweep.cycles[{i}] = {name!r}: drive_from = 'current' needs a measured current"
            )
        drives.append(Drive(name, cyc, cycle_hash(cyc)))
    if len({d.label for d in drives}) != len(drives):
        raise InputError("sweep.cycles: a drive is listed twice")

    axes: list[Axis] = []
    for key, value in table.items():
        if key in ("presets", "params"):
            if not any(a.kind == "vehicle" for a in axes):
                columns = {v.column for v in vehicles}
                column = "preset" if columns == {"preset"} else "params"
                if columns == {"preset", "params"}:
                    column = "preset+params"
                axes.append(Axis("vehicle", column, list(range(len(vehicles))), "vehicle"))
        elif key == "cycles":
            axes.append(Axis("cycles", "cycle", list(range(len(drives))), "cycle"))
        elif key in _RANGES:
            lo, hi = _RANGES[key]
            values = _list(f"sweep.{key}", value, _number)
            for i, v in enumerate(values):
                if not lo <= v <= hi:
                    raise InputError(f"sweep.{key}[{i}] = {v!r}: expected a value in [{lo}, {hi}]")
            axes.append(Axis(key, key, values, "run"))
        elif key not in OPTIONS and key not in {"draws", "outputs"}:
            axes.append(Axis(key, key, _list(f"sweep.{key}", value, _number), "param"))
    if not any(a.kind == "vehicle" for a in axes):
        axes.insert(0, Axis("vehicle", "preset", [0], "vehicle"))

    draws, fit_hash = _draws(table.get("draws"), base_dir)
    if draws is not None:
        for k in draws.keys:
            if any(a.key == k for a in axes):
                raise InputError(f"sweep.draws.{k}: also an axis of [sweep]; keep one of the two")
    summary_columns, history, every = _outputs(table.get("outputs"))

    plan = SweepPlan(
        spec=json.loads(json.dumps(doc, default=str)),
        spec_text=text,
        source=source,
        axes=axes,
        vehicles=vehicles,
        drives=drives,
        draws=draws,
        summary_columns=summary_columns,
        history=history,
        history_every_s=every,
        options=options,
        chunk_size=1,  # set below, once the size of the sweep is known
        max_runs=_positive_int(
            "max_runs",
            max_runs if max_runs is not None else table.get("max_runs", DEFAULT_MAX_RUNS),
        ),
        evtherm_version=__version__,
        fit_report_hash=fit_hash,
    )
    if chunk_size is None:
        chunk_size = table.get("chunk_size")
    plan.chunk_size_explicit = chunk_size is not None
    plan.chunk_size = (
        default_chunk_size(plan.n_runs)
        if chunk_size is None
        else _positive_int("chunk_size", chunk_size)
    )
    _check_values(plan)
    return plan


def _options(table: dict) -> dict:
    options: dict[str, Any] = {}
    for key in OPTIONS:
        if key not in table:
            continue
        value = table[key]
        where = f"sweep.{key}"
        if key in _CHOICES:
            if value not in _CHOICES[key]:
                raise InputError(f"{where} = {value!r}: expected {' or '.join(_CHOICES[key])}")
        elif key == "stop_at_floor":
            if not isinstance(value, bool):
                raise InputError(f"{where} = {value!r}: expected true or false")
        elif key in ("duration_s", "dt_s"):
            value = _number(where, value)
            if value <= 0:
                raise InputError(f"{where} = {value!r}: expected a positive number")
        elif key == "cycles_dir":
            value = _string(where, value)
        elif key in ("chunk_size", "max_runs"):
            continue  # read with their overrides
        options[key] = value
    return options


def _draws(table, base_dir: Path) -> tuple[Draws | None, str | None]:
    if table is None:
        return None, None
    where = "sweep.draws"
    if not isinstance(table, dict):
        raise InputError(f"{where}: expected a table")
    if "n" not in table:
        raise InputError(f"{where}.n: missing (the number of draws)")
    n = table["n"]
    if isinstance(n, bool) or not isinstance(n, int) or n < 1:
        raise InputError(f"{where}.n = {n!r}: expected an integer >= 1")
    seed = table.get("seed", 0)
    if isinstance(seed, bool) or not isinstance(seed, int) or seed < 0:
        raise InputError(f"{where}.seed = {seed!r}: expected an integer >= 0")
    independent = {}
    fit = None
    fit_hash = None
    for key, value in table.items():
        if key in ("n", "seed", "fit_report", "fit_keys"):
            continue
        if not _is_param_key(key):
            from ..params import all_keys

            raise _unknown(where, key, ["n", "seed", "fit_report", "fit_keys", *all_keys()])
        independent[key] = parse_distribution(f"{where}.{key}", key, value)
    if "fit_keys" in table and "fit_report" not in table:
        raise InputError(f"{where}.fit_keys: needs fit_report")
    if "fit_report" in table:
        report = Path(_resolve(base_dir, _string(f"{where}.fit_report", table["fit_report"])))
        keys = None
        if "fit_keys" in table:
            keys = _list(f"{where}.fit_keys", table["fit_keys"], _string)
        fit = fit_group(f"{where}.fit_report", report, keys)
        fit_hash = hashlib.sha256(Path(fit.source).read_bytes()).hexdigest()
        both = sorted(set(fit.keys) & set(independent))
        if both:
            raise InputError(
                f"{where}.{both[0]}: drawn both from its own distribution and from fit_report"
            )
    if not independent and fit is None:
        raise InputError(
            f'{where}: no key to draw (add e.g. "thermal.conductance_W_K" = '
            '{ dist = "uniform", low = 5.0, high = 40.0 }, or fit_report)'
        )
    return Draws(int(n), int(seed), independent, fit), fit_hash


def _outputs(table) -> tuple[list[str] | None, list[str], float]:
    from ..batch import HISTORY_NAMES

    if table is None:
        return None, [], 60.0
    where = "sweep.outputs"
    if not isinstance(table, dict):
        raise InputError(f"{where}: expected a table")
    for key in table:
        if key not in ("summary", "history", "history_every_s"):
            raise _unknown(where, key, ["summary", "history", "history_every_s"])
    summary = None
    if "summary" in table:
        summary = _list(f"{where}.summary", table["summary"], _string)
        for i, name in enumerate(summary):
            if name not in SUMMARY_COLUMNS:
                hint = difflib.get_close_matches(name, SUMMARY_COLUMNS, n=1)
                suggestion = f"; did you mean {hint[0]!r}?" if hint else ""
                raise InputError(f"{where}.summary[{i}] = {name!r}: not a summary key{suggestion}")
    history: list[str] = []
    allowed = ["speed_mps", *HISTORY_NAMES, "power_W"]
    if "history" in table:
        history = _list(f"{where}.history", table["history"], _string)
        for i, name in enumerate(history):
            if name not in allowed:
                raise InputError(
                    f"{where}.history[{i}] = {name!r}: expected one of {', '.join(allowed)}"
                )
    every = _number(f"{where}.history_every_s", table.get("history_every_s", 60.0))
    if every <= 0:
        raise InputError(f"{where}.history_every_s = {every!r}: expected a positive number")
    return summary, history, every


# --------------------------------------------------------------------------------------------
# Checking swept and drawn values against every vehicle, before any run
# --------------------------------------------------------------------------------------------
#: Up to this many varying keys every corner of their box is checked (2**k parameter sets).
_MAX_CORNER_KEYS = 8


def _check_values(plan: SweepPlan) -> None:
    """Every swept and drawn parameter value is valid with every vehicle.

    Each key's valid range is an interval and the cross-checks of a parameter set are monotone
    in each key (e.g. the heating band below the cooling band), so checking each key's extremes
    and the corners of the box of extremes covers every run.
    """
    ranges: dict[str, tuple[float, float, str, str]] = {}
    for a in plan.axes:
        if a.kind == "param":
            i, j = int(np.argmin(a.values)), int(np.argmax(a.values))
            ranges[a.key] = (a.values[i], a.values[j], f"sweep.{a.key}[{i}]", f"sweep.{a.key}[{j}]")
    if plan.draws is not None:
        for k, (lo, hi, i, j) in plan.draws.extremes().items():
            ranges[k] = (lo, hi, f"sweep.draws.{k} (draw {i})", f"sweep.draws.{k} (draw {j})")
    for v in plan.vehicles:
        for key, (lo, hi, wlo, whi) in ranges.items():
            for value, where in ((lo, wlo), (hi, whi)):
                try:
                    v.params.with_values({key: value})
                except ParameterError as exc:
                    raise ParameterError(
                        f"{where} = {value!r} with {v.column} {v.label!r}: {exc}"
                    ) from None
        keys = list(ranges)
        if 1 < len(keys) <= _MAX_CORNER_KEYS:
            for corner in itertools.product(*[(ranges[k][0], ranges[k][1]) for k in keys]):
                try:
                    v.params.with_values(dict(zip(keys, corner, strict=True)))
                except ParameterError as exc:
                    combo = ", ".join(f"{k} = {c!r}" for k, c in zip(keys, corner, strict=True))
                    raise ParameterError(
                        f"sweep: the runs with {combo} ({v.column} {v.label!r}) are not a valid "
                        f"parameter set: {exc}"
                    ) from None

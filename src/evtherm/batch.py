"""Many runs at once: N parameter sets x M drives in one compiled, parallel loop.

:func:`simulate_batch` packs the parameter sets and drives into flat arrays and runs
:func:`evtherm.engine.lanes.lanes_kernel`: runs of one drive in blocks of ``LANES``, blocks in
parallel (``numba.prange``), the runs of a block advanced in lock-step by a branch-free loop
that LLVM vectorises across runs. It repeats the step of :func:`evtherm.simulation` (the one loop
of :mod:`evtherm.engine.loop`) operation for operation and gives the same numbers to the last bit as
:func:`evtherm.engine.loop.runs_kernel` (one loop per run, ``layout="runs"`` in :func:`_run`). There
is no Python code per step or per run, except while the batch kernel is not compiled yet and the
process has run little (``layout="loop"``, :data:`AUTO_LOOP_MAX_STEPS`): the runs then go one
after the other through the one-run kernel from Python, on every core, rather than compiling a
batch kernel for them. Summaries are accumulated inside the loop, so a summary-only batch needs
O(N x M) memory beyond the drives; full histories (O(N x M x steps)) are kept only with
``outputs="full"``.

Helpers on top: :func:`monte_carlo` (uncertain parameters drawn from distributions),
:func:`ambient_sweep` (one parameter set at many ambient temperatures) and :func:`run_arrays`
(one run, NumPy arrays out, no pandas: the lean path for tight loops and benchmarks).

Examples
--------
>>> from evtherm import load_params
>>> from evtherm.batch import simulate_batch
>>> from evtherm.cycles import sinusoid, constant_speed
>>> leaf = load_params("nissan-leaf-2013")
>>> res = simulate_batch([sinusoid(), constant_speed(80, 1800)], [leaf, leaf.replace(
...     **{"thermal.conductance_W_K": 30.0})])
>>> res.summary.shape[0]
4
>>> float(res.summary.loc[(0, "sinusoid"), "soc_final_pct"]) < 97.0
True
"""

from __future__ import annotations

import html
import itertools
import math
import operator
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from . import guards
from .cycles import Cycle, load_cycle
from .engine import compile as engine_compile
from .engine import layout as core
from .engine.arrays import distance_rows
from .engine.lanes import LANES, block_variants
from .engine.layout import FAST_KEYS, STATUS_NAMES, ocv_table, option_codes, pack_scalars
from .engine.layout import pack_vehicle as vehicle_vector
from .engine.loop import params_version, run_parts, run_version
from .errors import InputError, ParameterError
from .params import Params, load_params
from .vehicle import acceleration_backward, pressure_at_elevation_Pa, slope, step_motion

__all__ = [
    "BatchResult",
    "ambient_sweep",
    "monte_carlo",
    "pack_drives",
    "pack_params",
    "run_arrays",
    "simulate_batch",
]

#: Names of the kernel output rows in a full history (and in :func:`run_arrays`).
HISTORY_NAMES = {
    "current_A": core.O_CURRENT,
    "voltage_V": core.O_VOLTAGE,
    "ocv_V": core.O_OCV,
    "temperature_C": core.O_TEMPERATURE,
    "soc_pct": core.O_SOC,
    "charge_Ah": core.O_CHARGE,
    "energy_Wh": core.O_ENERGY,
    "distance_km": core.O_DISTANCE,
    "heat_btms_W": core.O_BTMS_HEAT,
    "btms_power_W": core.O_BTMS_ELEC,
    "btms_mode": core.O_MODE,
    "eta_per_s": core.O_ETA,
    "force_N": core.O_FORCE,
    "resistance_factor": core.O_R_FACTOR,
    "air_density_kg_m3": core.O_AIR_DENSITY,
    "limit": core.O_LIMIT,
}
#: The cabin's outputs (issue 12) in a batch's histories: ``cabin_C`` is NaN with the cabin
#: off, ``heater_loop_C`` (the heater's coolant loop) without the loop, ``interior_C`` (the
#: cabin's interior mass) without it.
CABIN_HISTORY_NAMES = {
    "cabin_C": core.O_CABIN,
    "hvac_power_W": core.O_HVAC_ELEC,
    "hvac_heat_W": core.O_HVAC_HEAT,
    "heat_to_pack_W": core.O_HEAT_TO_PACK,
    "heater_loop_C": core.O_LOOP,
    "interior_C": core.O_INTERIOR,
}
#: The output rows of :data:`HISTORY_NAMES` (every one written by :func:`run_arrays`'s loop).
_HISTORY_ROWS = np.array(sorted(HISTORY_NAMES.values()), dtype=np.int64)
#: Temperatures outside this band make :func:`evtherm.simulation` warn [C].
PHYSICAL_TEMPERATURE_C = (-60.0, 100.0)


# --------------------------------------------------------------------------------------------
# Packing
# --------------------------------------------------------------------------------------------
@dataclass
class PackedParams:
    """N parameter sets as arrays: one row per set (see :func:`pack_params`)."""

    params: list[Params]
    scalars: np.ndarray  # (N, core.N_SCALARS)
    vehicle: np.ndarray  # (N, core.N_VEHICLE)
    ocv_bounds: np.ndarray  # (N, 2) int64: set i's table is ocv_all[bounds[i, 0]:bounds[i, 1]]
    ocv_all: np.ndarray  # the open-circuit voltage tables [V], each stored once
    ambient_C: np.ndarray  # (N,) thermal.ambient_C
    initial_C: np.ndarray  # (N,) thermal.initial_C, NaN when None
    soc_initial_pct: np.ndarray  # (N,)
    interval_speed: np.ndarray  # (N,) bool: vehicle.interval_speed (vehicle.step_motion)

    def __len__(self) -> int:
        return self.scalars.shape[0]

    def take(self, index: np.ndarray) -> PackedParams:
        """Rows ``index`` (repeats allowed) as a new packed set; the tables are shared, not
        copied (4,000 copies of one 1001-point table would be 32 MB, read from memory)."""
        index = np.asarray(index, dtype=np.int64)
        return PackedParams(
            [self.params[i] for i in index],
            self.scalars[index].copy(),
            self.vehicle[index].copy(),
            self.ocv_bounds[index].copy(),
            self.ocv_all,
            self.ambient_C[index].copy(),
            self.initial_C[index].copy(),
            self.soc_initial_pct[index].copy(),
            self.interval_speed[index].copy(),
        )


def pack_params(params_list: Sequence[Params | str]) -> PackedParams:
    """Pack parameter sets (or preset names / TOML paths) into the kernel's arrays.

    Parameters
    ----------
    params_list : sequence of Params or str
        The N parameter sets.

    Returns
    -------
    PackedParams
    """
    # a name given many times (a preset for every run) is loaded once: one immutable set,
    # whose packed vectors and tables are then computed once too
    plist = list(params_list)
    if not all(map(isinstance, plist, itertools.repeat(Params))):
        loaded: dict[str, Params] = {}
        for k, p in enumerate(plist):
            if not isinstance(p, Params):
                key = str(p)
                if key not in loaded:
                    loaded[key] = load_params(p)
                plist[k] = loaded[key]
    if not plist:
        raise InputError("simulate_batch: expected at least one parameter set")
    # one kept row per set (_batch_row): its vectors and per-set values side by side, so that
    # the N sets become the packed arrays in one np.array and a few column slices (the loops
    # over the N sets are comprehensions and maps, not Python statements per set)
    entries = [p.__dict__.get("_batch_row") or _batch_row(p) for p in plist]
    rows, table_of = zip(*entries, strict=True)
    matrix = np.array(rows)
    # each table once: sets that share their battery group share its table (ocv_table)
    first = table_of[0]
    if all(map(operator.is_, table_of, itertools.repeat(first))):
        tables = [first]
        bounds = np.empty((len(plist), 2), dtype=np.int64)
        bounds[:, 0], bounds[:, 1] = 0, first.size
    else:
        tables, first_of = [], {}
        bounds = np.empty((len(plist), 2), dtype=np.int64)
        end = 0
        for i, table in enumerate(table_of):
            start = first_of.get(id(table))
            if start is None:
                start = first_of[id(table)] = end
                tables.append(table)
                end += table.size
            bounds[i] = start, start + table.size
    s, v = core.N_SCALARS, core.N_VEHICLE
    return PackedParams(
        plist,
        np.ascontiguousarray(matrix[:, :s]),
        np.ascontiguousarray(matrix[:, s : s + v]),
        bounds,
        np.ascontiguousarray(np.concatenate(tables), dtype=float),
        matrix[:, s + v + _ROW_AMBIENT].copy(),
        matrix[:, s + v + _ROW_INITIAL].copy(),
        matrix[:, s + v + _ROW_SOC].copy(),
        matrix[:, s + v + _ROW_INTERVAL] != 0.0,
    )


#: The per-set values after the two vectors in a set's :func:`_batch_row`.
_ROW_AMBIENT, _ROW_INITIAL, _ROW_SOC, _ROW_INTERVAL = range(4)


def _batch_row(p: Params) -> tuple[np.ndarray, np.ndarray]:
    """``(row, table)`` of a parameter set for :func:`pack_params`, computed once and kept on
    it (a set is immutable): its ``P_*`` and ``V_*`` vectors, then ``thermal.ambient_C``,
    ``thermal.initial_C`` (NaN when None), ``battery.soc_initial_pct`` and
    ``vehicle.interval_speed`` (0/1); ``table`` is its :func:`ocv_table`."""
    initial = p.thermal.initial_C
    row = np.concatenate(
        [
            pack_scalars(p, copy=False),
            vehicle_vector(p, copy=False),
            [
                float(p.thermal.ambient_C),
                math.nan if initial is None else float(initial),
                float(p.battery.soc_initial_pct),
                1.0 if p.vehicle.interval_speed else 0.0,
            ],
        ]
    )
    entry = (row, ocv_table(p))
    object.__setattr__(p, "_batch_row", entry)
    return entry


@dataclass
class PackedDrives:
    """M drives concatenated end to end (see :func:`pack_drives`)."""

    cycles: list[Cycle]
    offsets: np.ndarray  # (M + 1,) int64
    time_s: np.ndarray
    speed_mps: np.ndarray
    accel_mps2: np.ndarray
    sin_grade: np.ndarray
    cos_grade: np.ndarray
    wind_mps: np.ndarray
    power_W: np.ndarray  # the drives' auxiliary power channel (0 where absent)
    ambient_C: np.ndarray  # the drives' ambient channel (NaN where absent)
    pressure_Pa: np.ndarray  # air pressure of the drives' elevation channel (NaN where absent)
    current_A: np.ndarray  # measured current (0 where absent)
    btms_enable: np.ndarray
    has_ambient: np.ndarray  # (M,) bool
    has_current: np.ndarray  # (M,) bool
    #: row speed and acceleration of the interval convention (vehicle.step_motion)
    speed_interval: np.ndarray
    accel_interval: np.ndarray

    def __len__(self) -> int:
        return len(self.cycles)


def pack_drives(drives: Sequence[Cycle | str]) -> PackedDrives:
    """Concatenate drives (Cycles or :func:`evtherm.load_cycle` specs) for the batch kernel.

    The acceleration is the backward difference of Eq. 15 (``speed_interval`` and
    ``accel_interval`` hold the rows of ``vehicle.interval_speed = 1``,
    :func:`evtherm.vehicle.step_motion`) and the grade enters through the sine and cosine of
    ``arctan(grade)``, exactly as :func:`evtherm.vehicle.vehicle_force`.
    """
    cycles = [c if isinstance(c, Cycle) else load_cycle(c) for c in drives]
    if not cycles:
        raise InputError("simulate_batch: expected at least one drive")
    parts: dict[str, list[np.ndarray]] = {
        k: [] for k in ("t", "v", "a", "s", "c", "w", "p", "amb", "pres", "cur", "btms", "vi", "ai")
    }
    for cyc in cycles:
        if cyc.heat_W is not None:
            raise InputError(
                f"{cyc.name}: heat_W: a drive's heat input into the pack is taken by simulate "
                "and validate, not by simulate_batch (drop the channel or run simulate)"
            )
        n = len(cyc)
        t = np.ascontiguousarray(cyc.time_s, dtype=float)
        v = np.ascontiguousarray(cyc.speed_mps, dtype=float)
        sin_g, cos_g = slope(cyc.grade if cyc.grade is not None else np.zeros(n))
        parts["t"].append(t)
        parts["v"].append(v)
        parts["a"].append(acceleration_backward(t, v))
        v_interval, a_interval = step_motion(t, v, interval=True)
        parts["vi"].append(v_interval)
        parts["ai"].append(a_interval)
        parts["s"].append(sin_g)
        parts["c"].append(cos_g)
        parts["w"].append(cyc.wind_mps if cyc.wind_mps is not None else np.zeros(n))
        parts["p"].append(cyc.aux_power_W if cyc.aux_power_W is not None else np.zeros(n))
        parts["amb"].append(cyc.ambient_C if cyc.ambient_C is not None else np.full(n, np.nan))
        parts["pres"].append(
            pressure_at_elevation_Pa(cyc.elevation_m)
            if cyc.elevation_m is not None
            else np.full(n, np.nan)
        )
        parts["cur"].append(cyc.current_A if cyc.current_A is not None else np.zeros(n))
        parts["btms"].append(cyc.btms_enable if cyc.btms_enable is not None else np.ones(n))
    lengths = [len(c) for c in cycles]
    cat = {k: np.ascontiguousarray(np.concatenate(v), dtype=float) for k, v in parts.items()}
    return PackedDrives(
        cycles,
        np.concatenate([[0], np.cumsum(lengths)]).astype(np.int64),
        cat["t"],
        cat["v"],
        cat["a"],
        cat["s"],
        cat["c"],
        cat["w"],
        cat["p"],
        cat["amb"],
        cat["pres"],
        cat["cur"],
        cat["btms"],
        np.array([c.ambient_C is not None for c in cycles]),
        np.array([c.current_A is not None for c in cycles]),
        cat["vi"],
        cat["ai"],
    )


# --------------------------------------------------------------------------------------------
# Result
# --------------------------------------------------------------------------------------------
@dataclass
class BatchResult:
    """The outcome of a batch.

    Attributes
    ----------
    summary : pandas.DataFrame
        One row per run, indexed by a MultiIndex (``param``, ``drive``) or the levels the
        helper names (``sample``, ``ambient_C``); columns are the keys of
        :func:`evtherm.simulation`'s summary (numbers; ``None`` there is NaN here) plus
        ``rows``, ``infeasible_time_s``, ``eta_negative_steps``, ``voltage_min_V``,
        ``voltage_max_V``, ``temperature_out_of_range``, ``preset``, ``cycle``, ``t0_C``,
        ``ambient_C``.
    histories : dict of str to numpy.ndarray or None
        With ``outputs="full"``: ``name -> array (n_runs, max_steps)`` (NaN past a run's last
        row), names as in :data:`HISTORY_NAMES`; None for a summary-only batch.
    rows : numpy.ndarray
        Rows written per run (int).
    drives : PackedDrives
        The packed drives (time and speed of every run's drive).
    run_param, run_drive : numpy.ndarray
        Parameter-set and drive index of each run.
    """

    summary: Any
    histories: dict[str, np.ndarray] | None
    rows: np.ndarray
    drives: PackedDrives
    run_param: np.ndarray
    run_drive: np.ndarray
    raw_summary: np.ndarray = field(repr=False, default=None)
    #: per run: the parameter set's vehicle.interval_speed (the row speed convention)
    run_interval: np.ndarray = field(repr=False, default=None)

    def __repr__(self) -> str:
        n_params = int(np.unique(self.run_param).size) if len(self.run_param) else 0
        n_drives = int(np.unique(self.run_drive).size) if len(self.run_drive) else 0
        kept = "full histories" if self.histories is not None else "summaries only"
        return (
            f"BatchResult({len(self.rows)} runs: {n_params} parameter set(s) x {n_drives} "
            f"drive(s), {kept}, {int(np.sum(self.rows))} rows; .summary is a DataFrame)"
        )

    def _repr_html_(self) -> str:
        return f"<p>{html.escape(repr(self))}</p>" + self.summary.head(20).to_html()

    def timeseries(self, run: int):
        """The history of run ``run`` (position in ``summary``) as a DataFrame (full only)."""
        import pandas as pd

        if self.histories is None:
            raise InputError(
                "this batch kept summaries only; run simulate_batch(..., outputs='full') for "
                "time series"
            )
        d = int(self.run_drive[run])
        a = self.drives.offsets[d]
        n = int(self.rows[run])
        interval = self.run_interval is not None and bool(self.run_interval[run])
        accel = self.drives.accel_interval if interval else self.drives.accel_mps2
        columns = {
            "time_s": self.drives.time_s[a : a + n],
            "speed_mps": self.drives.speed_mps[a : a + n],
            "accel_mps2": accel[a : a + n],
        }
        for name, hist in self.histories.items():
            columns[name] = hist[run, :n]
        columns["power_W"] = columns["voltage_V"] * columns["current_A"]
        return pd.DataFrame(columns)


def _summary_frame(
    raw: np.ndarray,
    packed: PackedParams,
    drives: PackedDrives,
    run_param,
    run_drive,
    run_t0,
    run_ambient,
    index,
):
    """Vectorised translation of the in-kernel summary vectors into simulate's summary keys."""
    import pandas as pd

    s = raw
    rows = s[:, core.S_ROWS].astype(np.int64)
    floor = packed.scalars[run_param, core.P_SOC_FLOOR]
    t_first = s[:, core.S_TIME_FIRST]
    duration = s[:, core.S_TIME_LAST] - t_first
    distance = s[:, core.S_DISTANCE_KM]
    energy_kWh = s[:, core.S_ENERGY_WH] / 1000.0
    soc0 = s[:, core.S_SOC_FIRST]
    socf = s[:, core.S_SOC_LAST]
    with np.errstate(divide="ignore", invalid="ignore"):
        consumption = np.where(distance > 0, energy_kWh * 1000.0 / distance, np.nan)
        # range: reached in the drive (interpolated in the step) or extrapolated
        below = s[:, core.S_BELOW_ROW]
        reached = below > 0
        soc_prev, soc_b = s[:, core.S_BELOW_SOC_PREV], s[:, core.S_BELOW_SOC]
        frac = (soc_prev - floor) / (soc_prev - soc_b)
        d_prev, d_b = s[:, core.S_BELOW_DIST_PREV], s[:, core.S_BELOW_DIST]
        t_prev, t_b = s[:, core.S_BELOW_TIME_PREV], s[:, core.S_BELOW_TIME]
        used = soc0 - socf
        scale = 1.0 + (socf - floor) / used
        net = used > 0
        range_km = np.where(
            reached,
            d_prev + frac * (d_b - d_prev),
            np.where(net & (distance > 0), distance * scale, np.nan),
        )
        tte = np.where(
            reached,
            t_prev + frac * (t_b - t_prev) - t_first,
            np.where(net, duration * scale, np.nan),
        )
        # the labels as codes into _BASIS_NAMES (strings made once per name: _labels)
        basis = np.where(reached, 0, np.where(net, 1, 2))
        # the BMS cut-off ended the drive before the SOC floor (see simulation._range)
        cut = (s[:, core.S_STATUS] == core.STATUS_VOLTAGE_CUTOFF) & (soc0 > floor)
        range_km = np.where(cut, distance, range_km)
        tte = np.where(cut, duration, tte)
        basis = np.where(cut, 3, basis)
        average_speed = np.where(duration > 0, distance / duration * 3600.0, 0.0)
        rms = np.sqrt(s[:, core.S_CURRENT_SQ_SUM] / rows)
    infeasible_row = s[:, core.S_INFEASIBLE_ROW].astype(np.int64)
    infeasible_time = np.full(rows.size, np.nan)
    hit = infeasible_row >= 0
    starts = drives.offsets[run_drive]
    infeasible_time[hit] = drives.time_s[starts[hit] + infeasible_row[hit]]
    t_max, t_min = s[:, core.S_TEMP_MAX], s[:, core.S_TEMP_MIN]
    status = s[:, core.S_STATUS].astype(np.int64)
    columns = {
        "duration_s": duration,
        "distance_km": distance,
        "charge_Ah": s[:, core.S_CHARGE_AH],
        "energy_kWh": energy_kWh,
        "consumption_Wh_per_km": consumption,
        "soc_initial_pct": soc0,
        "soc_final_pct": socf,
        "temperature_initial_C": s[:, core.S_TEMP_FIRST],
        "temperature_final_C": s[:, core.S_TEMP_LAST],
        "temperature_max_C": t_max,
        "temperature_min_C": t_min,
        "range_km": range_km,
        "time_to_empty_s": tte,
        "range_basis": _labels(_BASIS_NAMES, basis),
        "status": _labels([STATUS_NAMES[k] for k in range(len(STATUS_NAMES))], status),
        "soc_floor_pct": floor,
        "average_speed_kmh": average_speed,
        "current_max_A": s[:, core.S_CURRENT_MAX],
        "current_min_A": s[:, core.S_CURRENT_MIN],
        "current_rms_A": rms,
        "btms_energy_kWh": s[:, core.S_BTMS_ENERGY_J] / 3.6e6,
        "hvac_energy_kWh": s[:, core.S_HVAC_ENERGY_J] / 3.6e6,
        "cabin_final_C": s[:, core.S_CABIN_LAST],  # NaN with the cabin off
        "trace_miss_s": s[:, core.S_TRACE_MISS_S],
        "regen_limited_s": s[:, core.S_REGEN_LIMITED_S],
        "soc_max_pct": s[:, core.S_SOC_MAX],
        "rows": rows,
        "infeasible_time_s": infeasible_time,
        "eta_negative_steps": s[:, core.S_ETA_NEG_COUNT].astype(np.int64),
        "voltage_min_V": s[:, core.S_VOLTAGE_MIN],
        "voltage_max_V": s[:, core.S_VOLTAGE_MAX],
        "temperature_out_of_range": (t_min < PHYSICAL_TEMPERATURE_C[0])
        | (t_max > PHYSICAL_TEMPERATURE_C[1]),
        "preset": _labels(*_name_codes([p.name for p in packed.params]), run_param),
        "cycle": _labels(*_name_codes([c.name for c in drives.cycles]), run_drive),
        "t0_C": run_t0,
        "ambient_C": run_ambient,
    }
    guards.finish_batch(columns)
    return pd.DataFrame(columns, index=index)


#: ``range_basis`` of a batch run, by the code ``_summary_frame`` computes (the values of
#: :func:`evtherm.simulation` summary's ``range_basis``).
_BASIS_NAMES = (
    "reached", "extrapolated from the drive's consumption", "no net discharge", "voltage_cutoff"
)  # fmt: skip


def _labels(names, codes: np.ndarray, take: np.ndarray | None = None):
    """``names[codes]`` (``names[codes[take]]`` with ``take``) as a column of strings: each
    name made into pandas' string type once, then taken by code (the column pandas makes of an
    object array of the strings, without converting one Python string per run)."""
    import pandas as pd

    return pd.Index(list(names))[codes if take is None else codes[take]].array


def _name_codes(names: list[str]) -> tuple[list[str], np.ndarray]:
    """``(unique, codes)``: the distinct names in their first order and each name's position
    in them (4096 sets of one preset: one name, not 4096 strings for pandas to convert)."""
    unique = dict.fromkeys(names)
    if len(unique) == 1:
        return list(unique), np.zeros(len(names), dtype=np.int64)
    position = {name: k for k, name in enumerate(unique)}
    return list(unique), np.fromiter((position[n] for n in names), np.int64, len(names))


# --------------------------------------------------------------------------------------------
# Running
# --------------------------------------------------------------------------------------------
def _kernel_drives(drives: PackedDrives, packed: PackedParams, run_param, run_drive):
    """The drive arrays the kernel runs on: each drive in the row speed and acceleration of
    the convention of the runs' parameter sets (``vehicle.interval_speed``). When both occur,
    the drives are laid out twice and run ``r`` reads copy ``interval[r]``.

    Returns ``(offsets, kernel_drive, arrays)``, ``arrays`` in the kernel's order from the
    time to the BTMS enable.
    """
    interval = packed.interval_speed[run_param]
    rest = (
        drives.sin_grade,
        drives.cos_grade,
        drives.wind_mps,
        drives.power_W,
        drives.ambient_C,
        drives.pressure_Pa,
        drives.current_A,
        drives.btms_enable,
    )
    if not interval.any():
        return (
            drives.offsets,
            run_drive,
            (drives.time_s, drives.speed_mps, drives.accel_mps2, *rest),
        )
    if interval.all():
        return (
            drives.offsets,
            run_drive,
            (drives.time_s, drives.speed_interval, drives.accel_interval, *rest),
        )
    total = drives.offsets[-1]
    offsets = np.concatenate([drives.offsets[:-1], drives.offsets + total]).astype(np.int64)
    twice = tuple(np.concatenate([x, x]) for x in rest)
    arrays = (
        np.concatenate([drives.time_s, drives.time_s]),
        np.concatenate([drives.speed_mps, drives.speed_interval]),
        np.concatenate([drives.accel_mps2, drives.accel_interval]),
        *twice,
    )
    kernel_drive = run_drive + np.where(interval, len(drives), 0).astype(np.int64)
    return offsets, kernel_drive, arrays


def _per_param(name: str, value, n: int) -> np.ndarray:
    """A scalar or per-parameter-set sequence as an array of length n (NaN for None)."""
    if value is None:
        return np.full(n, np.nan)
    arr = np.asarray(value, dtype=float)
    if arr.ndim == 0:
        return np.full(n, float(arr))
    if arr.shape != (n,):
        raise InputError(
            f"{name}: expected a number or one value per parameter set ({n}), got shape {arr.shape}"
        )
    return arr.copy()


#: ``layout="auto"`` runs the batch in lock-step only when its drives have this many runs each
#: on average: a block computes all :data:`LANES` lanes whatever its runs, so a block of a few
#: runs costs more than running them one loop each (and a small batch then does not compile the
#: lock-step kernel). Full histories go to the lanes as well since the lanes buffer their rows
#: and copy them out in whole cache lines (engine.lanes.HISTORY_CHUNK): faster than the per-run
#: kernel with the curve, every term or the cabin (4096 UDDS runs: 164 against 185-237 ms
#: with the curve), slower for the paper's lean step at constant voltage, which keeps the
#: per-run kernel (docs/performance.md, "Session 9").
AUTO_LANES_MIN_RUNS = 16
#: ``layout="auto"``: while a process has run at most this many vehicle-steps in all run after
#: run (this batch's included), a batch whose batch kernel is neither compiled nor in the disk
#: cache runs run after run through the one-run kernel (``"loop"``, on every core: the kernel
#: releases the GIL), whose compile costs a few seconds of CPU against 26-40 s for the
#: lock-step kernel. Run after run goes at about a quarter of the lock-step rate (1024 UDDS
#: runs of the default preset, same process: 6 against 21 M vehicle-steps/s on a loaded
#: machine), so a compile pays for itself within one batch past about 250 M vehicle-steps:
#: a first batch (a new user's, a sweep's first chunks) takes seconds instead of half a minute,
#: and a process that keeps running batches (a sweep's worker) compiles the lock-step kernel
#: once its run-after-run work reaches this bound, which the disk cache then keeps for every
#: later process.
AUTO_LOOP_MAX_STEPS = 50_000_000
#: Vehicle-steps this process has run run after run under ``layout="auto"``.
_auto_loop = {"steps": 0}


def _loop_threads(threads: int | None, n_runs: int) -> int:
    """Threads for the run-after-run layout: ``threads``, else numba's (the cores), at most one
    a run."""
    if threads is None:
        import numba

        threads = numba.get_num_threads()
    return max(1, min(int(threads), n_runs))


def _run_after_run(one_run, n_runs: int, arrays: tuple, threads: int) -> None:
    """Runs ``0 .. n_runs-1`` through ``one_run(r, *arrays)`` (the one-run kernel of a batch),
    on ``threads`` threads: the compiled kernel releases the GIL, and each run writes only its
    own summary row and history block, so threads take every ``threads``-th run."""
    if threads <= 1:
        for r in range(n_runs):
            one_run(r, *arrays)
        return
    from concurrent.futures import ThreadPoolExecutor

    def share(first: int) -> None:
        for r in range(first, n_runs, threads):
            one_run(r, *arrays)

    with ThreadPoolExecutor(max_workers=threads) as pool:
        for done in [pool.submit(share, k) for k in range(threads)]:
            done.result()  # a kernel's exception raised here


def lane_blocks(run_drive: np.ndarray, n_drives: int) -> tuple[np.ndarray, np.ndarray]:
    """Runs grouped by drive into blocks of :data:`evtherm.engine.lanes.LANES` (lock-step kernel).

    Returns ``(block_runs, block_drive)``: ``block_runs[b]`` lists the runs of block ``b`` (-1
    pads the last block of a drive) and ``block_drive[b]`` is their drive.
    """
    lanes = LANES
    runs_list, drive_list = [], []
    for d in range(n_drives):
        runs = np.flatnonzero(run_drive == d)
        n_blocks = -(-runs.size // lanes)
        padded = np.full(n_blocks * lanes, -1, dtype=np.int64)
        padded[: runs.size] = runs
        runs_list.append(padded.reshape(n_blocks, lanes))
        drive_list.append(np.full(n_blocks, d, dtype=np.int64))
    return np.concatenate(runs_list), np.concatenate(drive_list)


def _run(
    packed: PackedParams,
    drives: PackedDrives,
    *,
    outputs: str = "summary",
    t0_C=None,
    soc0_pct=None,
    ambient_C=None,
    integrator: str = "exact",
    drive_from: str = "speed",
    stop_at_floor: bool | None = None,
    on_infeasible: str = "stop",
    threads: int | None = None,
    jit: bool | str = "auto",
    param_labels: Sequence | None = None,
    param_level: str = "param",
    layout: str = "auto",
) -> BatchResult:
    if outputs not in {"summary", "full"}:
        raise InputError(f"outputs {outputs!r}: expected 'summary' or 'full'")
    integrator_code, use_measured, on_infeasible_code = option_codes(
        integrator, drive_from, on_infeasible
    )
    if use_measured and not drives.has_current.all():
        bad = [c.name for c, h in zip(drives.cycles, drives.has_current, strict=True) if not h]
        raise InputError(f"drive_from='current' needs a measured current channel: {bad}")
    n_p, n_d = len(packed), len(drives)
    guards.check_batch_options(t0_C, soc0_pct, ambient_C, threads, n_p)
    run_param = np.repeat(np.arange(n_p, dtype=np.int64), n_d)
    run_drive = np.tile(np.arange(n_d, dtype=np.int64), n_p)
    # ambient: the override, else the drive's channel (NaN tells the kernel), else the set's
    amb_override = _per_param("ambient_C", ambient_C, n_p)[run_param]
    if np.any(np.isfinite(amb_override) & ((amb_override < -80) | (amb_override > 150))):
        raise InputError("ambient_C: expected temperatures in [-80, 150] C")
    drive_has_amb = drives.has_ambient[run_drive]
    run_ambient = np.where(
        np.isfinite(amb_override),
        amb_override,
        np.where(drive_has_amb, np.nan, packed.ambient_C[run_param]),
    )
    first_ambient = np.where(
        np.isfinite(run_ambient), run_ambient, drives.ambient_C[drives.offsets[run_drive]]
    )
    t0 = _per_param("t0_C", t0_C, n_p)[run_param]
    t0 = np.where(np.isfinite(t0), t0, packed.initial_C[run_param])
    t0 = np.where(np.isfinite(t0), t0, first_ambient)
    if np.any(~np.isfinite(t0) | (t0 < -80) | (t0 > 150)):
        raise InputError("t0_C: expected temperatures in [-80, 150] C")
    soc0 = _per_param("soc0_pct", soc0_pct, n_p)[run_param]
    soc0 = np.where(np.isfinite(soc0), soc0, packed.soc_initial_pct[run_param])
    if np.any(~np.isfinite(soc0) | (soc0 < 0) | (soc0 > 100)):
        raise InputError("soc0_pct: expected values in [0, 100] %")

    n_runs = run_param.size
    max_steps = int(np.max(np.diff(drives.offsets)))
    full = outputs == "full"
    # histories: the kernels write rows [0, rows) of each run; the rest is set to NaN after
    # them (only for the runs that stop early or have a shorter drive), not prefilled
    # out[k, r]: row k of run r, one block per output (a run's constant rows are not written,
    # their blocks not touched: _histories)
    out = np.empty((core.N_OUTPUTS, n_runs, max_steps) if full else (core.N_OUTPUTS, 1, 1))
    raw = np.zeros((n_runs, core.N_SUMMARY))
    # "auto": a small batch in a process without numba runs as plain Python, one loop per run
    plain_auto = jit == "auto"
    jit = engine_compile.resolve_jit(jit, n_runs * max_steps)
    plain_auto = plain_auto and not jit
    if plain_auto and layout == "auto":
        layout = "runs"
    if threads is not None and jit:
        import numba

        numba.set_num_threads(int(threads))
    offsets, kernel_drive, drive_arrays = _kernel_drives(drives, packed, run_param, run_drive)
    arrays = (
        offsets,
        *drive_arrays,
        run_param,
        kernel_drive,
        run_ambient,
        t0,
        soc0,
        packed.scalars,
        packed.vehicle,
        packed.ocv_bounds,
        packed.ocv_all,
        use_measured,
        integrator_code,
        on_infeasible_code,
        True if stop_at_floor is None else bool(stop_at_floor),
        out,
        full,
        raw,
    )

    def loop_version() -> tuple[bool, bool, bool]:
        """The version of the one-run loop the per-run layouts compile: the parts any run
        needs (computed only for those layouts: 0.4 ms for 4096 sets)."""
        return run_version(packed.scalars.T, packed.vehicle.T)

    auto = layout == "auto"
    if auto:
        many = n_runs >= AUTO_LANES_MIN_RUNS * (offsets.size - 1)
        layout = "lanes" if many else "runs"
    calls = []
    if layout == "lanes":
        block_runs, block_drive = lane_blocks(kernel_drive, offsets.size - 1)
        variant = (block_runs, run_param, run_ambient, packed.scalars, packed.vehicle,
                   packed.ocv_bounds)  # fmt: skip
        lean, resistive, table, cabin, no_btms = block_variants(*variant, full)
        if auto and full:
            # histories of the paper's lean step at constant voltage (the summary's version:
            # lean, no resistance, hence no table and no cabin) keep the per-run kernel, which
            # hides its stores behind its arithmetic; the lanes' is too short to
            # (AUTO_LANES_MIN_RUNS)
            lean_only, resistive_any = block_variants(*variant, False)[:2]
            if lean_only.all() and not resistive_any.any():
                layout = "runs"
    if layout == "runs":
        calls.append((engine_compile.kernel("runs", jit, version=loop_version()), arrays))
    elif layout == "lanes":
        # one call per version of the step the blocks need: numba compiles only those
        codes = no_btms * 32 + cabin * 8 + lean * 4 + resistive * 2 + table
        for code in np.unique(codes):
            chosen = codes == code
            version = (bool(code & 4), bool(code & 2), bool(code & 1), full,
                       int((code >> 3) & 3), bool(code & 32))  # fmt: skip
            kernel = engine_compile.lanes_kernel(version, jit)
            calls.append((kernel, (block_runs[chosen], block_drive[chosen], *arrays)))
    steps = n_runs * max_steps
    if (
        auto and jit and _auto_loop["steps"] + steps <= AUTO_LOOP_MAX_STEPS
        and not all(engine_compile.available(k, a) for k, a in calls)
    ):  # fmt: skip
        layout = "loop"
        _auto_loop["steps"] += steps
    if layout == "lanes":
        for kernel, args in calls:
            kernel(*args)
    elif layout == "loop":
        one_run = engine_compile.kernel("batch_run", jit, version=loop_version())
        _run_after_run(one_run, n_runs, arrays, _loop_threads(threads, n_runs) if jit else 1)
    elif layout == "runs":
        runs = engine_compile.kernel("runs", jit, version=loop_version())
        if plain_auto:
            runs = engine_compile.with_fallback("runs", runs)
        runs(*arrays)
    else:
        raise InputError(f"layout {layout!r}: expected 'auto', 'lanes', 'runs' or 'loop'")
    names = [c.name for c in drives.cycles]
    drive_labels = names if len(set(names)) == len(names) else list(range(n_d))
    index = _run_index(param_labels, n_p, drive_labels, param_level, run_param, run_drive)
    frame = _summary_frame(
        raw,
        packed,
        drives,
        run_param,
        run_drive,
        t0,
        np.where(np.isfinite(run_ambient), run_ambient, np.nan),
        index,
    )
    rows = raw[:, core.S_ROWS].astype(np.int64)
    histories = None
    if full:
        # the lanes leave the distance row, the same for every run of a drive, to the drive
        distance = None
        if layout == "lanes":
            time_all, speed_all = drive_arrays[0], drive_arrays[1]
            distance = (
                kernel_drive,
                [
                    distance_rows(time_all[a:b], speed_all[a:b])
                    for a, b in zip(offsets[:-1], offsets[1:], strict=True)
                ],
            )
        histories = _histories(out, rows, max_steps, packed, run_param, distance)
    return BatchResult(
        frame, histories, rows, drives, run_param, run_drive, raw, packed.interval_speed[run_param]
    )


def _run_index(param_labels, n_p, drive_labels, param_level, run_param, run_drive):
    """The summary's index: ``pd.MultiIndex.from_product([param_labels, drive_labels])``
    (levels sorted as it sorts them), built from the runs' codes when the parameter labels are
    the default positions (a ``RangeIndex``): no factorising of N labels, 0.2-0.5 against 1.8
    ms for 4096 sets right after a batch."""
    import pandas as pd

    names = [param_level, "drive"]
    kinds = {type(label) for label in drive_labels}
    if param_labels is not None or not (kinds <= {str} or kinds <= {int}):
        # custom labels, or drive names that Python cannot sort as pandas does (a drive
        # without a name): pandas' own construction
        return pd.MultiIndex.from_product(
            [pd.RangeIndex(n_p) if param_labels is None else list(param_labels), drive_labels],
            names=names,
        )
    # the drive labels are distinct (names, else positions): sorted, as from_product's level
    level = sorted(drive_labels)
    position = {label: k for k, label in enumerate(level)}
    drive_codes = np.array([position[label] for label in drive_labels], dtype=np.int64)
    return pd.MultiIndex(
        levels=[pd.RangeIndex(n_p), pd.Index(level)],
        codes=[run_param, drive_codes[run_drive]],
        names=names,
        verify_integrity=False,
    )


def _histories(
    out, rows, max_steps, packed: PackedParams, run_param, distance=None
) -> dict[str, np.ndarray]:
    """The histories ``{name: (runs, steps)}`` from the kernels' output blocks ``out[k]``.

    The per-run kernel leaves the rows that are constant in a run (the parts of the step it
    does not use: :data:`evtherm.engine.layout.CONSTANT_ROWS`) to this function: when no run
    of the batch writes such a row and every run went to the end of its drive, the history is
    a read-only broadcast of the constant (no memory); else the block is filled for the runs
    that did not write it. Rows after a run's end are NaN. ``distance``: ``(kernel_drive,
    rows)`` when the kernel left the distance row (the lanes): each run's is its drive's
    (:func:`evtherm.engine.arrays.distance_rows`), a read-only broadcast of it when the batch
    has one drive and every run went to its end."""
    parts = run_parts(packed.scalars.T, packed.vehicle.T)
    complete = bool(np.all(rows >= max_steps))
    shape = (rows.size, max_steps)
    views: dict[int, np.ndarray] = {}
    if distance is not None:
        kernel_drive, per_drive = distance
        if complete and len(per_drive) == 1:
            views[core.O_DISTANCE] = np.broadcast_to(per_drive[0][None, :], shape)
        else:
            block = out[core.O_DISTANCE]
            for d, row in enumerate(per_drive):
                block[kernel_drive == d, : row.size] = row
    for part, outputs in core.CONSTANT_ROWS.items():
        lacking = ~np.asarray(parts[part], dtype=bool)[run_param]
        if not lacking.any():
            continue
        for k, value in outputs:
            per_run = (
                packed.vehicle[run_param, core.V_AIR_DENSITY]
                if value is None
                else np.full(rows.size, value)
            )
            if lacking.all() and complete:
                views[k] = np.broadcast_to(per_run[:, None], shape)
            else:
                out[k][lacking] = per_run[lacking, None]
    for r in np.flatnonzero(rows < max_steps):
        out[:, r, rows[r] :] = np.nan
    names = {**HISTORY_NAMES, **CABIN_HISTORY_NAMES}
    return {name: views[k] if k in views else out[k] for name, k in names.items()}


def simulate_batch(
    drives: Sequence[Cycle | str] | Cycle | str,
    params_list: Sequence[Params | str] | Params | str,
    *,
    outputs: str = "summary",
    t0_C: float | Sequence[float] | None = None,
    soc0_pct: float | Sequence[float] | None = None,
    ambient_C: float | Sequence[float] | None = None,
    integrator: str = "exact",
    drive_from: str = "speed",
    stop_at_floor: bool | None = None,
    on_infeasible: str = "stop",
    threads: int | None = None,
    jit: bool | str = "auto",
) -> BatchResult:
    """Run every parameter set on every drive (N x M runs) in one parallel compiled loop.

    Parameters
    ----------
    drives : Cycle, str or sequence of them
        The M drives (Cycles or :func:`evtherm.load_cycle` specs).
    params_list : Params, str or sequence of them
        The N parameter sets (or preset names / TOML paths).
    outputs : {"summary", "full"}
        ``"summary"``: one summary row per run, O(N x M) memory. ``"full"``: also every run's
        history, O(N x M x steps) memory.
    t0_C : float or sequence of float, optional
        Initial pack temperature [C], one value or one per parameter set; when None as in
        :func:`evtherm.simulation` (``thermal.initial_C``, else the initial ambient).
    soc0_pct : float or sequence of float, optional
        Initial SOC [%], one value or one per parameter set (``battery.soc_initial_pct``).
    ambient_C : float or sequence of float, optional
        Constant ambient [C], one value or one per parameter set, overriding the drive's and
        the set's.
    integrator, drive_from, stop_at_floor, on_infeasible
        As in :func:`evtherm.simulation`.
    threads : int, optional
        Number of worker threads (numba); all cores when None.
    jit : bool or "auto"
        ``True``: the compiled kernels; ``False``: the same loops as plain Python (slow; tests).
        ``"auto"`` (default): as in :func:`evtherm.simulate`, a small first batch in a process
        without numba runs plain (one loop per run), anything more compiled.

    Returns
    -------
    BatchResult
        ``summary`` (DataFrame indexed by ``(param, drive)``: the parameter set's position in
        ``params_list`` and the drive's name, or position when names repeat) and, with
        ``outputs="full"``, ``histories``.

    Notes
    -----
    Each run is the same loop as :func:`evtherm.simulation` (:func:`evtherm.engine.loop.run`), with
    the traction force computed inside the loop in the operation order of
    :func:`evtherm.vehicle.vehicle_force`; the summaries agree with per-run ``simulate``
    summaries to rounding (the tests check 1e-12 relative). Warnings are not built as text per
    run; the columns ``infeasible_time_s``, ``eta_negative_steps``,
    ``temperature_out_of_range`` and ``status`` carry the same information.
    """
    if isinstance(drives, Cycle | str):
        drives = [drives]
    if isinstance(params_list, Params | str):
        params_list = [params_list]
    return _run(
        pack_params(params_list),
        pack_drives(drives),
        outputs=outputs,
        t0_C=t0_C,
        soc0_pct=soc0_pct,
        ambient_C=ambient_C,
        integrator=integrator,
        drive_from=drive_from,
        stop_at_floor=stop_at_floor,
        on_infeasible=on_infeasible,
        threads=threads,
        jit=jit,
    )


# --------------------------------------------------------------------------------------------
# Helpers: ambient sweep, Monte-Carlo
# --------------------------------------------------------------------------------------------
def ambient_sweep(
    drives: Sequence[Cycle | str] | Cycle | str,
    params: Params | str,
    ambients_C: Sequence[float],
    *,
    t0_C: float | None = None,
    **options: Any,
) -> BatchResult:
    """One parameter set at many constant ambient temperatures.

    Parameters
    ----------
    drives : Cycle, str or sequence of them
        The drives.
    params : Params or str
        The parameter set.
    ambients_C : sequence of float
        Ambient temperatures [C].
    t0_C : float, optional
        Initial pack temperature [C]; when None each run starts at its ambient (unless
        ``thermal.initial_C`` is set), a vehicle soaked at that ambient.
    **options
        Passed to :func:`simulate_batch` (``outputs``, ``integrator``, ...).

    Returns
    -------
    BatchResult
        ``summary`` indexed by ``(ambient_C, drive)``.
    """
    if isinstance(drives, Cycle | str):
        drives = [drives]
    params = params if isinstance(params, Params) else load_params(params)
    amb = np.asarray(ambients_C, dtype=float).ravel()
    if amb.size == 0:
        raise InputError("ambient_sweep: expected at least one ambient temperature")
    packed = pack_params([params]).take(np.zeros(amb.size, dtype=np.int64))
    return _run(
        packed,
        pack_drives(drives),
        ambient_C=amb,
        t0_C=t0_C,
        param_labels=amb.tolist(),
        param_level="ambient_C",
        **options,
    )


Distribution = tuple | Callable[[np.random.Generator, int], np.ndarray] | Sequence[float]


def _draw(key: str, spec: Distribution, rng: np.random.Generator, n: int) -> np.ndarray:
    if callable(spec):
        values = np.asarray(spec(rng, n), dtype=float)
    elif isinstance(spec, tuple) and spec and isinstance(spec[0], str):
        kind, *args = spec
        draw = {
            "normal": rng.normal,
            "uniform": rng.uniform,
            "lognormal": rng.lognormal,
            "triangular": rng.triangular,
        }.get(kind)
        if draw is None:
            raise InputError(
                f"monte_carlo: {key}: unknown distribution {kind!r} (expected normal, uniform, "
                "lognormal, triangular, a callable(rng, n) or an array of n values)"
            )
        values = draw(*args, size=n)
    else:
        values = np.asarray(spec, dtype=float)
    if values.shape != (n,) or not np.all(np.isfinite(values)):
        raise InputError(f"monte_carlo: {key}: expected {n} finite values, got {values.shape}")
    return values


def monte_carlo(
    drives: Sequence[Cycle | str] | Cycle | str,
    base: Params | str,
    distributions: Mapping[str, Distribution],
    n_samples: int,
    *,
    seed: int | None = None,
    **options: Any,
) -> BatchResult:
    """A Monte-Carlo over uncertain parameters: ``n_samples`` sets drawn around ``base``.

    Parameters
    ----------
    drives : Cycle, str or sequence of them
        The drives; every sample runs every drive.
    base : Params or str
        The parameter set the samples start from.
    distributions : mapping of str to distribution
        ``{"thermal.conductance_W_K": ("normal", 10.0, 2.0), ...}``: a parameter key and
        ``("normal", mean, sd)``, ``("uniform", low, high)``, ``("lognormal", mu, sigma)``,
        ``("triangular", left, mode, right)``, a callable ``(rng, n) -> values`` or an array of
        ``n_samples`` values, in the key's unit.
    n_samples : int
        Number of parameter sets.
    seed : int, optional
        Seed of :func:`numpy.random.default_rng`.
    **options
        Passed to :func:`simulate_batch` (``outputs``, ``integrator``, ``t0_C``, ...).

    Returns
    -------
    BatchResult
        ``summary`` indexed by ``(sample, drive)``, with one column per sampled key.

    Notes
    -----
    Keys in :data:`FAST_KEYS` are written straight into the packed arrays (no per-sample
    Python); each key's smallest and largest sample are validated as parameter sets, which
    covers every sample since each key's valid range is an interval. Other keys (BTMS, voltage
    curve) build one validated :class:`Params` per sample: correct, slower.
    """
    if isinstance(drives, Cycle | str):
        drives = [drives]
    base = base if isinstance(base, Params) else load_params(base)
    n = int(n_samples)
    if n < 1:
        raise InputError(f"monte_carlo: n_samples = {n_samples!r}: expected an integer >= 1")
    rng = np.random.default_rng(seed)
    samples = {key: _draw(key, spec, rng, n) for key, spec in distributions.items()}
    slow = [k for k in samples if k not in FAST_KEYS]
    if slow:
        plist = [base.with_values({k: float(v[i]) for k, v in samples.items()}) for i in range(n)]
        packed = pack_params(plist)
    else:
        for key, values in samples.items():  # validate the extremes; raises ParameterError
            for value in (values.min(), values.max()):
                try:
                    base.with_values({key: float(value)})
                except ParameterError as exc:
                    raise ParameterError(f"monte_carlo: a sample is out of range: {exc}") from None
        packed = pack_params([base]).take(np.zeros(n, dtype=np.int64))
        for key, values in samples.items():
            target, column = FAST_KEYS[key]
            if column is None:
                setattr(packed, target, values.copy())
            else:
                getattr(packed, target)[:, column] = values
    result = _run(
        packed, pack_drives(drives), param_labels=range(n), param_level="sample", **options
    )
    n_d = len(result.drives)
    for key, values in samples.items():
        result.summary[key] = np.repeat(values, n_d)
    return result


# --------------------------------------------------------------------------------------------
# The lean single-run path
# --------------------------------------------------------------------------------------------
def run_arrays(
    cycle: Cycle | str,
    params: Params | str,
    *,
    t0_C: float | None = None,
    soc0_pct: float | None = None,
    ambient_C: float | None = None,
    integrator: str = "exact",
    drive_from: str = "speed",
    stop_at_floor: bool = True,
    on_infeasible: str = "stop",
) -> dict[str, Any]:
    """One run through the same compiled loop, NumPy arrays out (no pandas, no summary text).

    Parameters
    ----------
    cycle : Cycle or str
        The drive.
    params : Params or str
        The parameter set.
    t0_C, soc0_pct, ambient_C, integrator, drive_from, stop_at_floor, on_infeasible
        As in :func:`evtherm.simulation`.

    Returns
    -------
    dict
        ``time_s``, ``speed_mps`` and the kernel outputs of :data:`HISTORY_NAMES` (arrays of
        the rows written), plus ``status`` (str), ``rows``, ``infeasible_row``, ``floor_row``
        (int, -1 for none).
    """
    cycle = cycle if isinstance(cycle, Cycle) else load_cycle(cycle)
    params = params if isinstance(params, Params) else load_params(params)
    integrator_code, use_measured, on_infeasible_code = option_codes(
        integrator, drive_from, on_infeasible
    )
    if use_measured and cycle.current_A is None:
        raise InputError(f"{cycle.name}: drive_from='current' needs a measured current channel")
    measured = cycle.current_A if use_measured else _ZERO
    packed = _single_cache(params)
    n = len(cycle)
    time_s = np.ascontiguousarray(cycle.time_s, dtype=float)
    speed = np.ascontiguousarray(cycle.speed_mps, dtype=float)
    # the motion rows in one compiled pass (the loop below is the compiled one)
    speed_row, accel = np.empty(n), np.empty(n)
    engine_compile.kernel("motion")(
        time_s, speed, bool(params.vehicle.interval_speed), speed_row, accel
    )
    if cycle.grade is not None:
        sin_g, cos_g = slope(cycle.grade)
        g_stride = 1
    else:
        sin_g, cos_g, g_stride = _ZERO, _ONE, 0
    wind = cycle.wind_mps if cycle.wind_mps is not None else None
    if wind is not None and g_stride == 0:
        sin_g, cos_g, g_stride = np.zeros(n), np.ones(n), 1
    wind = wind if wind is not None else (_ZERO if g_stride == 0 else np.zeros(n))
    power, p_stride = (cycle.aux_power_W, 1) if cycle.aux_power_W is not None else (_ZERO, 0)
    if ambient_C is not None:
        ambient, a_stride = np.array([float(ambient_C)]), 0
    elif cycle.ambient_C is not None:
        ambient, a_stride = cycle.ambient_C, 1
    else:
        ambient, a_stride = np.array([params.thermal.ambient_C]), 0
    if t0_C is None:
        t0_C = params.thermal.initial_C if params.thermal.initial_C is not None else ambient[0]
    soc0 = params.battery.soc_initial_pct if soc0_pct is None else float(soc0_pct)
    t0_C, soc0 = guards.check_initial_state("run_arrays", t0_C, soc0)
    btms, b_stride = (cycle.btms_enable, 1) if cycle.btms_enable is not None else (_ONE, 0)
    out = np.empty((core.N_OUTPUTS, n))
    summary = np.empty(core.N_SUMMARY)
    version = params_version(params)
    rows, status, infeasible_row, floor_row = engine_compile.kernel("run", version=version)(
        time_s,
        speed_row,
        accel,
        sin_g,
        cos_g,
        wind,
        g_stride,
        power,
        p_stride,
        *((cycle.heat_W, 1) if cycle.heat_W is not None else (_ZERO, 0)),
        packed.vehicle[0, core.V_AUX_CURRENT_A :],
        0,
        ambient,
        a_stride,
        *_pressure(cycle),
        measured,
        use_measured,
        btms,
        b_stride,
        packed.ocv_all,
        packed.scalars[0],
        packed.vehicle[0],
        float(t0_C),
        soc0,
        integrator_code,
        on_infeasible_code,
        bool(stop_at_floor),
        out,
        core.ROWS_EVERY,
        summary,
        np.empty(core.N_CONSTANTS),
    )
    result: dict[str, Any] = {"time_s": time_s[:rows], "speed_mps": speed[:rows]}
    for name, k in HISTORY_NAMES.items():
        result[name] = out[k, :rows]
    result.update(
        status=STATUS_NAMES[status], rows=rows, infeasible_row=infeasible_row, floor_row=floor_row
    )
    # the guard's scan only when the one compiled bound does not clear the rows (it is finite
    # and below the bound exactly when every entry is; engine.arrays.magnitude)
    bound = engine_compile.kernel("magnitude")(out, _HISTORY_ROWS, rows) if rows else 0.0
    if not (
        bound < 1e100
        and guards.ABSOLUTE_ZERO_C <= summary[core.S_TEMP_MIN]
        and summary[core.S_TEMP_MAX] <= guards.MAX_TEMPERATURE_C
    ):
        guards.finish_arrays(result)
    return result


def _pressure(cycle: Cycle):
    from .simulation import pressure_channel

    return pressure_channel(cycle)


_ZERO = np.zeros(1)
_ONE = np.ones(1)
_PACK_CACHE: dict[int, tuple[Params, PackedParams]] = {}


def _single_cache(params: Params) -> PackedParams:
    """Packed arrays of a parameter set, remembered by identity (Params are frozen)."""
    hit = _PACK_CACHE.get(id(params))
    if hit is not None and hit[0] is params:
        return hit[1]
    packed = pack_params([params])
    if len(_PACK_CACHE) > 64:
        _PACK_CACHE.clear()
    _PACK_CACHE[id(params)] = (params, packed)
    return packed

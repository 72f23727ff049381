"""The pipeline: drive -> force -> current -> temperature -> charge, energy, SOC; and its Result.

:func:`simulate` checks and packs one drive and one parameter set, runs the one time loop of
the engine (:func:`evtherm.engine.loop.run`, compiled by :mod:`evtherm.engine.compile`) and
builds the time series and summary of the contract.
"""

from __future__ import annotations

import math
import operator
import threading
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from . import guards
from .cycles import Cycle, load_cycle
from .engine import compile as engine_compile
from .engine import layout as L
from .engine.layout import ocv_table, option_codes, pack_scalars, pack_vehicle
from .engine.loop import (
    MOTION_INTERVAL,
    MOTION_PAPER,
    MOTION_ROWS,
    params_version,
    run_parts,
)
from .errors import InfeasibleError, InputError
from .params import Params, load_params
from .thermal import heat_terms_W
from .vehicle import pressure_at_elevation_Pa, slope

TIMESERIES_COLUMNS = [
    "time_s", "speed_mps", "accel_mps2", "force_N", "current_A", "voltage_V", "power_W",
    "temperature_C", "soc_pct", "charge_Ah", "energy_Wh", "distance_km",
]  # fmt: skip
SUMMARY_KEYS = [
    "duration_s", "distance_km", "charge_Ah", "energy_kWh", "consumption_Wh_per_km",
    "soc_initial_pct", "soc_final_pct", "temperature_initial_C", "temperature_final_C",
    "temperature_max_C", "temperature_min_C", "warnings",
]  # fmt: skip


@dataclass
class Result:
    """The outcome of a run: ``timeseries`` (DataFrame), ``summary`` (dict) and ``warnings``.

    ``arrays`` holds every output as a NumPy array (the same columns as ``timeseries``); both
    are built on first access (the arrays from the loop's output rows, the DataFrame from the
    arrays), so a run that only needs the summary does not pay for them.
    """

    _arrays: dict[str, np.ndarray] | None
    summary: dict
    warnings: list[str] = field(default_factory=list)
    params: Params | None = None
    cycle: Cycle | None = None
    status: str = "complete"
    _frame: Any = field(default=None, repr=False, compare=False)
    _build: Any = field(default=None, repr=False, compare=False)

    @property
    def arrays(self) -> dict[str, np.ndarray]:
        """Every output as a NumPy array, by column name (built on first access)."""
        if self._arrays is None:
            # the loop's rows and what the columns need (simulate's _ColumnBuilder arguments)
            self._arrays = _ColumnBuilder(*self._build)()
            self._build = None
        return self._arrays

    @property
    def timeseries(self):
        """The time series as a pandas DataFrame (contract columns first)."""
        if self._frame is None:
            import pandas as pd

            self._frame = pd.DataFrame(self.arrays, copy=False)
        return self._frame

    def to_parquet(self, path) -> Path:
        """Write the time series to a Parquet file (needs ``pyarrow``: ``evtherm[parquet]``)."""
        from .fileio import atomic_write, require_parquet

        require_parquet()
        path = Path(path)
        atomic_write(path, lambda tmp: self.timeseries.to_parquet(tmp, index=False))
        return path

    def plot(self, title: str | None = None):
        """The run's time series as a ``matplotlib.figure.Figure`` (no backend is changed)."""
        from .report import draw_run

        return draw_run(self, title)

    def _repr_html_(self) -> str:
        from .html_report import summary_html

        return summary_html(self.summary, self.warnings, title=repr(self))

    def __repr__(self) -> str:
        s = self.summary
        return (
            f"Result({self.cycle.name if self.cycle else 'drive'}: {s['duration_s']:.0f} s, "
            f"{s['distance_km']:.2f} km, SOC {s['soc_initial_pct']:.1f} -> "
            f"{s['soc_final_pct']:.1f} %, T {s['temperature_initial_C']:.2f} -> "
            f"{s['temperature_final_C']:.2f} C, {len(self.warnings)} warning(s))"
        )


def simulate(
    cycle: Cycle | str = "sinusoid",
    params: Params | str | None = None,
    *,
    t0_C: float | None = None,
    soc0_pct: float | None = None,
    ambient_C: float | None = None,
    integrator: str = "exact",
    drive_from: str = "speed",
    stop_at_floor: bool | None = None,
    on_infeasible: str = "stop",
    jit: bool | str = "auto",
    charge_voltage_max_V: float | None = None,
    soc_target_pct: float | None = None,
    charge_cutoff_current_A: float | None = None,
) -> Result:
    """Simulate a drive with the seed paper's electrothermal model.

    Parameters
    ----------
    cycle : Cycle or str
        The drive, or a spec for :func:`evtherm.load_cycle` (``"udds"``, ``"constant:80"``...).
    params : Params or str, optional
        A parameter set or a preset name / TOML path; the default preset when None.
    t0_C : float, optional
        Initial pack temperature [C]; when None, ``thermal.initial_C``, else a measured drive's
        first temperature, else the initial ambient.
    soc0_pct : float, optional
        Initial state of charge [%]; when None, a measured drive's first SOC, else
        ``battery.soc_initial_pct``.
    ambient_C : float, optional
        Constant ambient temperature [C], overriding the drive's and the parameter set's.
    integrator : {"exact", "euler"}
        Thermal step: the exact step of Eq. 16 (default) or explicit Euler (Eq. 17, corrected).
    drive_from : {"speed", "current"}
        Compute the current from the speed (the full chain) or take the drive's measured current.
    stop_at_floor : bool, optional
        Stop when the SOC reaches ``battery.soc_floor_pct`` (default: True) or run on and flag.
    on_infeasible : {"stop", "clip"}
        When a power demand exceeds what the pack can deliver (``U_oc^2/(4R)``): stop the run
        there, or clip the current to the maximum-power point and go on. Either way a warning
        names the time.
    jit : bool or "auto"
        ``True``: the compiled loop; ``False``: the same loop as plain Python. ``"auto"``
        (default): plain Python for the first steps of a process that has not loaded numba
        (20,000 in all: importing numba, and in a fresh environment compiling the loop, costs
        more than they do), compiled from then on (the same results;
        :func:`evtherm.engine.compile.prefer_compiled`).
    charge_voltage_max_V : float, optional
        Terminal-voltage cap while charging [V]: the constant-voltage phase of a CC-CV charge
        (needs ``battery.resistance_ohm > 0``).
    soc_target_pct : float, optional
        Stop when the SOC reaches this value [%] (a charge's target).
    charge_cutoff_current_A : float, optional
        Stop when, in the constant-voltage phase, the charging current falls below this [A].

    Returns
    -------
    Result
        ``timeseries`` (pandas DataFrame), ``summary`` (dict) and ``warnings`` (list of str).

    Examples
    --------
    >>> from evtherm import simulate
    >>> result = simulate("constant:80", "nissan-leaf-2013", integrator="exact")
    >>> result.summary["soc_final_pct"] <= 0.0 + 1e-9 or result.status
    True
    """

    if not isinstance(cycle, Cycle):
        cycle = load_cycle(cycle)
    if not isinstance(params, Params):
        params = load_params(params)
    plan = params.__dict__.get("_simulate_plan") or _plan(params)
    if integrator == "exact" and drive_from == "speed" and on_infeasible == "stop":
        integrator_code, use_measured, on_infeasible_code = _DEFAULT_OPTIONS
    else:
        integrator_code, use_measured, on_infeasible_code = option_codes(
            integrator, drive_from, on_infeasible
        )
    if drive_from == "current" and cycle.current_A is None:
        raise InputError(f"{cycle.name}: drive_from='current' needs a measured current channel")

    time_s = np.ascontiguousarray(cycle.time_s, dtype=float)
    speed = np.ascontiguousarray(cycle.speed_mps, dtype=float)
    n = time_s.size
    # a constant ambient is one value (stride 0), a drive's channel one per sample
    if ambient_C is not None:
        _check_temperature("ambient_C", ambient_C)
        ambient, ambient_stride = np.array([float(ambient_C)]), 0
    elif cycle.ambient_C is not None:
        ambient, ambient_stride = np.ascontiguousarray(cycle.ambient_C, dtype=float), 1
    else:
        ambient, ambient_stride = plan.ambient, 0
    if t0_C is None:
        t0_C = plan.t0_C
    if t0_C is None:
        t0_C = cycle.meta.get("initial_temperature_C", float(ambient[0]))
    if not (type(t0_C) is float and -80.0 <= t0_C <= 150.0):  # noqa: E721 - the common case
        _check_temperature("t0_C", t0_C)
    meta = cycle.meta
    if soc0_pct is None:
        soc0_pct = meta.get("initial_soc_pct", plan.soc0_pct) if meta else plan.soc0_pct
    soc0 = float(soc0_pct)
    if not (math.isfinite(soc0) and 0.0 <= soc0 <= 100.0):
        raise InputError(f"soc0_pct = {soc0_pct!r}: expected a value in [0, 100]")

    # the rows' speed and acceleration (the parameter set's convention) are the loop's own
    compiled = jit is True or (jit == "auto" and engine_compile.prefer_compiled(0))
    if cycle.grade is None and cycle.wind_mps is None:
        sin_g, cos_g, wind_arr, g_stride = _ZERO, _ONE, _ZERO, 0
    else:
        sin_g, cos_g, wind_arr, g_stride = _grade_channels(n, cycle.grade, cycle.wind_mps, compiled)
    if cycle.aux_power_W is not None:
        extra, extra_stride = np.ascontiguousarray(cycle.aux_power_W, dtype=float), 1
    else:
        extra, extra_stride = _ZERO, 0
    if cycle.aux_current_A is not None:
        aux_current, aux_stride = np.ascontiguousarray(cycle.aux_current_A, dtype=float), 1
    else:
        aux_current, aux_stride = plan.aux_current, 0
    measured = np.ascontiguousarray(cycle.current_A, dtype=float) if use_measured else _ZERO
    # the parameter set's vectors (kept on it, read-only to the loop); a copy only for the
    # options of a charge, which the loop reads among them
    scalars = plan.scalars
    if (charge_voltage_max_V, soc_target_pct, charge_cutoff_current_A) != (None, None, None):
        scalars = scalars.copy()
        if charge_voltage_max_V is not None:
            scalars[L.P_V_MAX] = float(charge_voltage_max_V)
        if soc_target_pct is not None:
            scalars[L.P_SOC_TARGET] = float(soc_target_pct)
        if charge_cutoff_current_A is not None:
            scalars[L.P_I_CUTOFF] = float(charge_cutoff_current_A)
    if cycle.btms_enable is not None:
        btms_enable, btms_stride = np.ascontiguousarray(cycle.btms_enable, dtype=float), 1
    else:
        btms_enable, btms_stride = _ONE, 0
    if cycle.elevation_m is not None:
        pressure, pressure_stride = pressure_channel(cycle)
    else:
        pressure, pressure_stride = _NAN, 0
    if cycle.heat_W is not None:
        heat, heat_stride = np.ascontiguousarray(cycle.heat_W, dtype=float), 1
    else:
        heat, heat_stride = _ZERO, 0
    # the compiled version of the loop without the parts of the step this run does not use
    # (plan.version), and those parts (plan.parts: their output rows are constants, left to
    # _ColumnBuilder)
    inputs = (
        time_s, speed, _ZERO, sin_g, cos_g, wind_arr, g_stride, extra, extra_stride, heat,
        heat_stride, aux_current, aux_stride, ambient, ambient_stride,
        pressure, pressure_stride, measured, use_measured, btms_enable, btms_stride, plan.ocv,
        scalars, plan.vehicle, float(t0_C), soc0, integrator_code, on_infeasible_code,
        True if stop_at_floor is None else bool(stop_at_floor),
    )  # fmt: skip
    out = np.empty((L.N_OUTPUTS, n))
    # the summary vector and the run constants: this thread's scratch (read before return)
    scratch = _SCRATCH.__dict__.get("vectors") or _scratch()
    summary_vector, constants = scratch
    written = plan.written_heat if heat_stride else plan.written
    if compiled and not (
        g_stride or extra_stride or heat_stride or aux_stride or ambient_stride
        or pressure_stride or use_measured or btms_stride
    ):  # fmt: skip
        # a drive without channels: the same loop in half the arguments, and the magnitude
        # of the rows it wrote in the same call (engine.loop.run_plain)
        run_plain = plan.plain_kernel
        if run_plain is None:
            run_plain = engine_compile.kernel("run_plain", True, steps=n, version=plan.version)
            # kept once it is the loaded kernel itself (not its first call's wrapper)
            plan.plain_kernel = engine_compile.loaded_kernel("run_plain", plan.version, run_plain)
        rows, status, infeasible_row, floor_row, total = run_plain(
            time_s, speed, plan.motion, aux_current, ambient, plan.ocv, scalars, plan.vehicle,
            inputs[24], soc0, integrator_code, on_infeasible_code, inputs[28], out, _WRITE_ROWS,
            summary_vector, constants, written,
        )  # fmt: skip
    else:
        rows, status, infeasible_row, floor_row = engine_compile.kernel(
            "run", jit, steps=n, version=plan.version
        )(*inputs, out, _WRITE_ROWS, summary_vector, constants, plan.motion)
        total = None
    if rows == 0:
        raise InfeasibleError(
            f"{cycle.name}: the power demand at the first sample (t = {time_s[0]:.6g} s) exceeds "
            "the pack's maximum (U_oc - R*i_0)^2/(4R); check battery.resistance_ohm or use "
            "--on-infeasible clip"
        )
    if rows < n:
        out = out[:, :rows]
        if ambient_stride:
            ambient = ambient[:rows]
    summary_vector = summary_vector.tolist()  # floats: indexed many times below
    warnings = list(meta["warnings"]) if meta and "warnings" in meta else []
    status_name = L.STATUS_NAMES[status]
    parts = plan.parts
    # the time series' inputs, its columns built on first access (Result.arrays)
    build = (
        out, time_s, speed, ambient, params, parts, heat_stride != 0,
        float(constants[L.K_AIR_DENSITY]), plan.interval, compiled,
    )  # fmt: skip
    if _sound(out, written, ambient, summary_vector, params, compiled, total):
        frame = None
        # an SOC below 0 is below the floor (in [0, 100]), which the loop notes (S_BELOW_ROW)
        if summary_vector[L.S_SOC_MAX] > 100.0 + 1e-9 or (
            summary_vector[L.S_BELOW_ROW] >= 0 and out[L.O_SOC].min() < -1e-9
        ):
            guards.soc_warnings(
                out[L.O_SOC], time_s[:rows], warnings, stopped_at_floor=status_name == "soc-floor"
            )
    else:
        # something is not finite or not physical: the guard finds the first such row in any
        # column (derived ones included) and cuts the run before it
        frame = _ColumnBuilder(*build)()
        status_name = guards.finish_run(frame, status_name, warnings, cycle.name)
        kept = len(frame["time_s"])
        if kept < rows:
            # the summary of the rows kept, not of the run past its failure: the same kernel
            # on the first `kept` samples gives those rows and their accumulators
            summary_vector = np.empty(L.N_SUMMARY)
            engine_compile.kernel("run", jit, steps=kept, version=plan.version)(
                *_cut_inputs(inputs, kept, plan.motion, compiled), np.empty((L.N_OUTPUTS, kept)),
                _WRITE_ROWS, summary_vector, constants, MOTION_ROWS,
            )  # fmt: skip
            summary_vector = summary_vector.tolist()
    if summary_vector[L.S_ETA_NEG_COUNT] or not (
        -60.0 <= summary_vector[L.S_TEMP_MIN] and summary_vector[L.S_TEMP_MAX] <= 100.0
    ):
        _physics_warnings(summary_vector, time_s, params, warnings)
    if plan.hvac and cycle.aux_power_W is not None and np.any(cycle.aux_power_W):
        warnings.append(
            "hvac_double_count: the drive's aux_power_W channel (a logged heater and A/C?) is "
            "drawn on top of the modelled climate control (hvac.enabled = 1); evtherm validate "
            "--hvac model leaves the logged channel out"
        )
    if frame is None:
        # without the responses the limit row is LIMIT_NONE throughout (not written): no
        # limit acted, and an SOC above 100 % is the one warning left to look for
        if parts["responsive"] or summary_vector[L.S_SOC_MAX] > 100.0:
            _limit_warnings(
                time_s[:rows], out[L.O_LIMIT] if parts["responsive"] else None, out[L.O_SOC],
                summary_vector, warnings, from_summary=True, compiled=compiled,
            )  # fmt: skip
    else:
        limit = np.where(frame["trace_miss"] != 0, L.LIMIT_TRACE_MISS, L.LIMIT_NONE)
        limit = np.where(frame["regen_limited"] != 0, L.LIMIT_REGEN, limit)
        _limit_warnings(
            frame["time_s"], limit, frame["soc_pct"], summary_vector, warnings,
            compiled=compiled,
        )  # fmt: skip
    if infeasible_row >= 0:
        action = (
            "the run stops there"
            if status == L.STATUS_INFEASIBLE
            else "current clipped to the maximum-power point from there on where needed"
        )
        warnings.append(
            f"power demand exceeds what the pack can deliver ((U_oc - R*i_0)^2/(4R)) at "
            f"t = {time_s[infeasible_row]:.1f} s (row {infeasible_row}); {action}"
        )
    summary = summarise(summary_vector, time_s, params, cycle, status_name, warnings)
    return Result(frame, summary, warnings, params, cycle, status_name, _build=build)


def _cut_inputs(inputs: tuple, m: int, motion: int, compiled: bool) -> tuple:
    """The loop's inputs (:func:`evtherm.engine.loop.run`'s arguments up to the outputs) on the
    first ``m`` samples (after a guard cut): those with a row per sample cut, the others as
    they are. The rows' motion (``motion``: the run's convention) is computed here on the
    whole drive and handed over (for ``MOTION_ROWS``): the interval's convention takes the
    last kept row's from the sample after it."""
    time_s, speed = inputs[0], inputs[1]
    n = time_s.size
    speed_row, accel = np.empty(n), np.empty(n)
    engine_compile.kernel("motion", compiled)(
        time_s, speed, motion == MOTION_INTERVAL, speed_row, accel
    )
    g_stride, extra_stride, heat_stride = inputs[6], inputs[8], inputs[10]
    aux_stride, ambient_stride, pressure_stride = inputs[12], inputs[14], inputs[16]
    use_measured, btms_stride = inputs[18], inputs[20]
    per_sample = (
        True, True, True, g_stride, g_stride, g_stride, False, extra_stride, False,
        heat_stride, False, aux_stride, False, ambient_stride, False, pressure_stride, False,
        use_measured, False, btms_stride, False, False, False, False, False, False, False,
        False, False,
    )  # fmt: skip
    rows = (time_s, speed_row, accel, *inputs[3:])
    return tuple(x[:m] if cut else x for x, cut in zip(rows, per_sample, strict=True))


class _Plan:
    """What :func:`simulate` hands the loop for one parameter set, computed once and kept on
    it (a parameter set is immutable): its vectors, voltage table, compiled version and parts,
    the rows the loop writes, the channels it gives when the drive has none."""

    __slots__ = ("scalars", "vehicle", "ocv", "version", "parts", "motion", "interval",
                 "ambient", "aux_current", "t0_C", "soc0_pct", "written", "written_heat",
                 "hvac", "plain_kernel")  # fmt: skip


def _plan(params: Params) -> _Plan:
    plan = _Plan()
    plan.scalars = pack_scalars(params, copy=False)
    plan.vehicle = pack_vehicle(params, copy=False)
    plan.ocv = ocv_table(params)
    plan.version = params_version(params)
    plan.parts = params_parts(params)
    plan.interval = bool(params.vehicle.interval_speed)
    plan.motion = MOTION_INTERVAL if plan.interval else MOTION_PAPER
    plan.ambient = np.array([float(params.thermal.ambient_C)])
    plan.aux_current = np.array([float(params.powertrain.aux_current_A)])
    plan.t0_C = params.thermal.initial_C
    plan.soc0_pct = params.battery.soc_initial_pct
    plan.written = _written_rows(params, plan.parts, False)
    plan.written_heat = _written_rows(params, plan.parts, True)
    plan.hvac = bool(params.hvac.enabled)
    plan.plain_kernel = None
    object.__setattr__(params, "_simulate_plan", plan)
    return plan


_DEFAULT_OPTIONS = (L.INTEGRATOR_EXACT, False, L.ON_INFEASIBLE_STOP)
#: The rows the loop writes for :func:`simulate`: those that vary in the run (the constant
#: ones are filled in by ``_ColumnBuilder`` when the time series is asked for).
_WRITE_ROWS = L.ROWS_VARYING


def params_parts(params: Params) -> dict[str, bool]:
    """:func:`evtherm.engine.loop.run_parts` of one parameter set, as bools, computed once and
    kept on it (a parameter set is immutable)."""
    cached = params.__dict__.get("_run_parts")
    if cached is None:
        parts = run_parts(pack_scalars(params), pack_vehicle(params))
        cached = {name: bool(value) for name, value in parts.items()}
        object.__setattr__(params, "_run_parts", cached)
    return cached


class _ColumnBuilder:
    """The time series of a run from the loop's output rows (called once, on first access).

    The loop writes the rows that vary in the run (``layout.ROWS_VARYING``); those of the
    parts of the step the run does not use (``parts``: :func:`params_parts`) hold their
    constants (:data:`evtherm.engine.layout.CONSTANT_ROWS`), filled in here. The rows' speed
    and acceleration, which the loop computes as it goes, are computed again here for the
    acceleration column (:func:`evtherm.engine.arrays.motion_rows`, the same arithmetic) from
    the whole drive (``time_s``, ``speed``), cut to the run's rows."""

    __slots__ = ("out", "time_s", "speed", "ambient", "params", "parts", "heat",
                 "air_density", "interval", "compiled")  # fmt: skip

    def __init__(
        self, out, time_s, speed, ambient, params: Params, parts, heat, air_density,
        interval=False, compiled=True,
    ) -> None:  # fmt: skip
        self.out, self.time_s, self.speed = out, time_s, speed
        self.ambient, self.params, self.parts = ambient, params, parts
        self.heat, self.air_density = heat, air_density
        self.interval, self.compiled = interval, compiled

    def fill_constants(self) -> None:
        """The rows the loop left to the caller, with their constants."""
        for part, rows in L.CONSTANT_ROWS.items():
            if self.parts[part]:
                continue
            for k, value in rows:
                if k == L.O_HEAT_TO_PACK and self.heat:
                    continue  # the drive's heat channel: written by the loop
                self.out[k] = self.air_density if value is None else value

    def __call__(self) -> dict[str, np.ndarray]:
        self.fill_constants()
        out, params = self.out, self.params
        rows = out.shape[1]
        n = self.time_s.size
        speed_row, accel = np.empty(n), np.empty(n)
        engine_compile.kernel("motion", self.compiled)(
            self.time_s, self.speed, self.interval, speed_row, accel
        )
        time_s, speed, accel = self.time_s[:rows], self.speed[:rows], accel[:rows]
        if self.ambient.size == 1:  # a constant ambient (one value, the plan's: not shared)
            self.ambient = np.full(rows, self.ambient[0])
        current = out[L.O_CURRENT]
        voltage = out[L.O_VOLTAGE]
        temperature = out[L.O_TEMPERATURE]
        th = params.thermal
        ua_effective = th.conductance_W_K + np.where(
            out[L.O_MODE] == L.MODE_COOL, params.btms.cooling_conductance_W_K, 0.0
        )
        r_factor = out[L.O_R_FACTOR]
        limit = out[L.O_LIMIT]
        columns = {
            "time_s": time_s,
            "speed_mps": speed,
            "accel_mps2": accel,
            "force_N": out[L.O_FORCE],
            "current_A": current,
            "voltage_V": voltage,
            "power_W": voltage * current,
            "temperature_C": temperature,
            "soc_pct": out[L.O_SOC],
            "charge_Ah": out[L.O_CHARGE],
            "energy_Wh": out[L.O_ENERGY],
            "distance_km": out[L.O_DISTANCE],
            "ocv_V": out[L.O_OCV],
            "ambient_C": self.ambient,
            **heat_terms_W(
                current,
                temperature,
                th.resistance_ohm * r_factor,
                th.entropic_V_K,
                th.conductance_W_K,
                self.ambient,
                th.heat_offset_W,
            ),  # fmt: skip
            "heat_btms_W": out[L.O_BTMS_HEAT],
            # the coolant loop's conduction while cooling, -UA_cool (T - T_coolant): heat into
            # the pack like heat_btms_W, so that the heat columns sum to C dT/dt
            "heat_coolant_W": np.where(
                out[L.O_MODE] == L.MODE_COOL,
                -params.btms.cooling_conductance_W_K * (temperature - params.btms.coolant_C),
                0.0,
            ),
            "btms_power_W": out[L.O_BTMS_ELEC],
            "btms_mode": out[L.O_MODE].astype(np.int8),
            "eta_per_s": out[L.O_ETA],
            "conductance_W_K": ua_effective,
            "resistance_ohm": params.battery.resistance_ohm * r_factor,
            "air_density_kg_m3": out[L.O_AIR_DENSITY],
            "regen_limited": (limit == L.LIMIT_REGEN).astype(np.int8),
            "trace_miss": (limit == L.LIMIT_TRACE_MISS).astype(np.int8),
            # the cabin and its climate control (issue 12): 0 with the cabin off (cabin_C below)
            "hvac_power_W": out[L.O_HVAC_ELEC],
            "hvac_heat_W": out[L.O_HVAC_HEAT],
            "heat_to_pack_W": out[L.O_HEAT_TO_PACK],
        }
        if params.hvac.enabled:
            columns["cabin_C"] = out[L.O_CABIN]
            if params.hvac.heater_loop:
                columns["heater_loop_C"] = out[L.O_LOOP]
            if params.hvac.interior():
                columns["interior_C"] = out[L.O_INTERIOR]
        return columns


#: Magnitudes below which the derived columns (products of two or three outputs) of a run
#: whose outputs are finite cannot overflow.
_SAFE_MAGNITUDE = 1e100


def _sound(
    out: np.ndarray, written, ambient: np.ndarray, sv, params: Params, jit, total=None
) -> bool:
    """True when the guard of :func:`evtherm.guards.finish_run` would find nothing: every
    output finite, the temperatures physical, and the magnitudes such that the derived columns
    (power, heat terms: products of two or three of them) are finite too. One compiled pass
    over the rows the loop wrote (``written``; the others hold finite constants) sums their
    magnitudes (:func:`evtherm.engine.arrays.magnitude`: NaN or inf when one is, and at least
    the largest); False sends the run through the guard itself, which finds the first bad
    row. ``jit``: as :func:`simulate`'s (a bool: the compiled pass or NumPy's); ``total``: that
    sum when the loop's call gave it (:func:`evtherm.engine.loop.run_plain`). The tests in the
    order of their cost (they are all made unless one fails)."""
    rows = out.shape[1]
    if rows == 0:
        return True
    return (
        _ABSOLUTE_ZERO_C <= sv[S_TEMP_MIN]
        and sv[S_TEMP_MAX] <= _MAX_TEMPERATURE_C
        and _parameter_scale(params) < _SAFE_MAGNITUDE
        # a drive's ambient channel (a constant one is checked where it is set)
        and (ambient.size == 1 or abs(float(ambient.max())) < _SAFE_MAGNITUDE)
        and (ambient.size == 1 or abs(float(ambient.min())) < _SAFE_MAGNITUDE)
        and (
            engine_compile.kernel("magnitude", _compiled(jit))(out, written, rows)
            if total is None
            else total
        )
        < _SAFE_MAGNITUDE  # False for NaN
    )


_ABSOLUTE_ZERO_C = guards.ABSOLUTE_ZERO_C
_MAX_TEMPERATURE_C = guards.MAX_TEMPERATURE_C
S_TEMP_MIN, S_TEMP_MAX = L.S_TEMP_MIN, L.S_TEMP_MAX


def _compiled(jit) -> bool:
    """The passes around the loop (:mod:`evtherm.engine.arrays`): compiled where numba is (or
    is to be) loaded, NumPy in a plain-Python process; their budget is not the loop's."""
    return jit is True or (jit == "auto" and engine_compile.prefer_compiled(0))


def _written_rows(params: Params, parts: dict[str, bool], heat: bool) -> np.ndarray:
    """The output rows the loop writes for a run of ``params`` (``ROWS_VARYING``) whose values
    are states or results (not the NaN of a cabin or loop a run does not have); ``heat``: the
    drive has a heat channel. Kept on the parameter set."""
    key = "_written_rows_heat" if heat else "_written_rows"
    cached = params.__dict__.get(key)
    if cached is None:
        rows = [L.O_CURRENT, L.O_VOLTAGE, L.O_OCV, L.O_TEMPERATURE, L.O_SOC, L.O_CHARGE,
                L.O_ENERGY, L.O_DISTANCE, L.O_ETA, L.O_FORCE]  # fmt: skip
        if parts["general"]:
            rows += [L.O_BTMS_HEAT, L.O_BTMS_ELEC, L.O_MODE]
        if parts["responsive"]:
            rows += [L.O_R_FACTOR, L.O_AIR_DENSITY, L.O_LIMIT]
        if parts["cabin"] or heat:
            rows.append(L.O_HEAT_TO_PACK)
        if parts["cabin"]:
            rows += [L.O_CABIN, L.O_HVAC_ELEC, L.O_HVAC_HEAT]
            if params.hvac.heater_loop:
                rows.append(L.O_LOOP)
            if params.hvac.interior():
                rows.append(L.O_INTERIOR)
        cached = np.array(sorted(rows), dtype=np.int64)
        object.__setattr__(params, key, cached)
    return cached


def _parameter_scale(params: Params) -> float:
    """The largest magnitude among the parameters the derived columns multiply (kept on the
    parameter set, which is immutable)."""
    cached = params.__dict__.get("_guard_scale")
    if cached is None:
        th, bt = params.thermal, params.battery
        cached = max(
            abs(th.resistance_ohm), abs(th.entropic_V_K), abs(th.heat_offset_W),
            abs(th.conductance_W_K) + abs(params.btms.cooling_conductance_W_K),
            abs(bt.resistance_ohm), abs(params.btms.coolant_C),
        )  # fmt: skip
        object.__setattr__(params, "_guard_scale", float(cached))
    return cached


def pressure_channel(cycle: Cycle) -> tuple[np.ndarray, int]:
    """The air pressure of a drive's elevation channel for the loop [Pa], and its stride.

    A drive without one gives NaN (stride 0): the loop then takes the run's own pressure, that
    of ``vehicle.elevation_m``. Only used when ``vehicle.air_density_from_ambient = 1``.
    """
    if cycle.elevation_m is None:
        return _NAN, 0
    return np.ascontiguousarray(pressure_at_elevation_Pa(cycle.elevation_m), dtype=float), 1


def _flagged_time_s(t: np.ndarray, flags: np.ndarray) -> float:
    """Seconds over which flagged rows held (a row acts until the next one)."""
    return float(np.sum(np.diff(t)[flags[:-1]]))


def _spans(t: np.ndarray, codes: np.ndarray, code: int, compiled: bool, limit: int = 3):
    """``(count, "t = a-b s, c-d s, ...")``: how many spans of consecutive rows flagged
    ``code`` there are in ``codes`` (the loop's limit row), and the first ``limit`` of them as
    times (:func:`evtherm.engine.arrays.flag_spans`; count 0, no text, when none)."""
    starts = np.empty(limit, dtype=np.int64)
    ends = np.empty(limit, dtype=np.int64)
    count = engine_compile.kernel("flag_spans", compiled)(codes, float(code), limit, starts, ends)
    if count == 0:
        return 0, ""
    shown = min(count, limit)
    # Python floats: formatting a NumPy scalar costs several microseconds
    first = t[starts[:shown]].tolist()
    last = t[ends[:shown]].tolist()
    text = ", ".join(f"{a:.0f}-{b:.0f} s" for a, b in zip(first, last, strict=True))
    more = f" and {count - limit} more" if count > limit else ""
    return count, "t = " + text + more


def _limit_warnings(
    t, limit, soc, sv, warnings: list[str], from_summary: bool = False, compiled: bool = False
) -> None:
    """Say where the BMS limits acted and where the SOC left 0-100 %: never silently.

    ``limit`` is the loop's limit output per row (``LIMIT_*``), ``soc`` its SOC [%]. With
    ``from_summary`` the flagged seconds are the loop's own sums (``S_TRACE_MISS_S``,
    ``S_REGEN_LIMITED_S``: the same sums over the same rows), else they are summed here.
    ``compiled``: the spans are found by the compiled pass."""
    t = np.asarray(t)
    if limit is None:  # a run without the responses: no limit acted
        miss_any = regen_any = False
    elif from_summary:
        # the loop's sums hold time over every flagged row but the last (held over nothing;
        # times increase strictly): a code is there when its sum is, or on the last row
        last = limit[-1] if limit.size else L.LIMIT_NONE
        miss_any = sv[L.S_TRACE_MISS_S] > 0.0 or last == L.LIMIT_TRACE_MISS
        regen_any = sv[L.S_REGEN_LIMITED_S] > 0.0 or last == L.LIMIT_REGEN
    else:
        limit = np.ascontiguousarray(limit, dtype=float)
        miss_any = regen_any = bool(limit.size) and limit.max() > L.LIMIT_NONE
    count, spans = _spans(t, limit, L.LIMIT_TRACE_MISS, compiled) if miss_any else (0, "")
    if count:
        seconds = (
            sv[L.S_TRACE_MISS_S]
            if from_summary
            else _flagged_time_s(t, limit == L.LIMIT_TRACE_MISS)
        )
        warnings.append(
            f"the car cannot follow the speed trace: the power demand exceeds the BMS "
            f"discharge limit (battery.discharge_power_limit_W, derated by SOC and "
            f"temperature) for {seconds:.0f} s ({spans}); the "
            "trace is kept as given and the pack delivers only the limit there"
        )
    count, spans = _spans(t, limit, L.LIMIT_REGEN, compiled) if regen_any else (0, "")
    if count:
        seconds = (
            sv[L.S_REGEN_LIMITED_S] if from_summary else _flagged_time_s(t, limit == L.LIMIT_REGEN)
        )
        warnings.append(
            f"regeneration limited by the BMS charge limit (battery.charge_power_limit_W, "
            f"tapered to 0 at full and derated cold) for "
            f"{seconds:.0f} s ({spans}); the "
            "friction brakes take the rest"
        )
    if sv[L.S_SOC_MAX] > 100.0:
        soc = np.asarray(soc)
        above = np.flatnonzero(soc > 100.0)
        when = f" from t = {t[above[0]]:.0f} s" if above.size else ""
        warnings.append(
            f"SOC rises above 100 % (to {sv[L.S_SOC_MAX]:.1f} %){when}: "
            "regeneration into a full pack is not limited (set battery.charge_power_limit_W)"
        )


def _check_temperature(name: str, value: float) -> None:
    guards.check_real(name, value, -80.0, 150.0)  # numpy scalars too; a short number shown


def _physics_warnings(sv, time_s, params: Params, warnings: list[str]) -> None:
    """Warnings from the summary vector ``sv`` of the loop (``S_*``) over its rows."""
    rows = int(sv[L.S_ROWS])
    negative = int(sv[L.S_ETA_NEG_COUNT])
    if negative:
        warnings.append(
            f"eta < 0 (entropic heating outruns the conductance: the temperature runs away "
            f"instead of settling) in {negative} of {rows} steps, first at "
            f"t = {time_s[int(sv[L.S_ETA_NEG_ROW])]:.1f} s; check thermal.entropic_V_K and "
            "thermal.conductance_W_K (evtherm check)"
        )
    t_min, t_max = sv[L.S_TEMP_MIN], sv[L.S_TEMP_MAX]
    if rows and (t_min < -60 or t_max > 100):
        warnings.append(
            f"pack temperature leaves the physical range ({t_min:.1f} to "
            f"{t_max:.1f} C): the thermal parameters are not consistent "
            f"(preset {params.name!r}; run evtherm check)"
        )


def soc_at_range_end(summary: dict) -> float:
    """The SOC at the end of the range of a :func:`simulate` summary: the floor for a run
    stopped at it (its last step crosses the floor by a fraction of a step, and the range and
    time to empty are interpolated to the floor), else the last row's SOC."""
    soc, floor = summary["soc_final_pct"], summary.get("soc_floor_pct")
    if summary.get("status") == "soc-floor" and floor is not None and soc < floor:
        return float(floor)
    return soc


#: The entries of the loop's summary vector that :func:`summarise` reads, in one C call.
_SUMMARY_ENTRIES = operator.itemgetter(
    L.S_ROWS, L.S_TIME_FIRST, L.S_TIME_LAST, L.S_DISTANCE_KM, L.S_CHARGE_AH, L.S_ENERGY_WH,
    L.S_SOC_FIRST, L.S_SOC_LAST, L.S_TEMP_FIRST, L.S_TEMP_LAST, L.S_TEMP_MAX, L.S_TEMP_MIN,
    L.S_CURRENT_MAX, L.S_CURRENT_MIN, L.S_CURRENT_SQ_SUM, L.S_BTMS_ENERGY_J,
    L.S_HVAC_ENERGY_J, L.S_CABIN_LAST, L.S_TRACE_MISS_S, L.S_REGEN_LIMITED_S, L.S_BELOW_ROW,
)  # fmt: skip


def summarise(sv, time_s, params: Params, cycle: Cycle, status: str, warnings: list[str]) -> dict:
    """The summary dict of the contract, plus range and time to empty.

    Built from the summary vector ``sv`` the loop accumulates over its rows (``S_*`` of
    :mod:`evtherm.engine.layout`: first and last values, extremes, sums, the first row at or
    below the SOC floor and the row before it), not from the time series.
    """
    # sv holds Python floats (the loop's vector as a list): one dict, no conversions
    (rows, time_first, time_last, distance, charge, energy_Wh, soc0, soc_last, temp_first,
     temp_last, temp_max, temp_min, current_max, current_min, current_sq_sum, btms_J, hvac_J,
     cabin_last, trace_miss_s, regen_limited_s, below) = _SUMMARY_ENTRIES(sv)  # fmt: skip
    rows = int(rows)
    duration = time_last - time_first
    energy_kWh = energy_Wh / 1000.0
    floor = params.battery.soc_floor_pct
    range_km, time_to_empty_s, range_basis = _range(
        sv, floor, duration, distance, status, soc0, soc_last, below
    )
    summary: dict[str, Any] = {
        "duration_s": duration,
        "distance_km": distance,
        "charge_Ah": charge,
        "energy_kWh": energy_kWh,
        "consumption_Wh_per_km": energy_kWh * 1000.0 / distance if distance > 0 else None,
        "soc_initial_pct": soc0,
        "soc_final_pct": soc_last,
        "temperature_initial_C": temp_first,
        "temperature_final_C": temp_last,
        "temperature_max_C": temp_max,
        "temperature_min_C": temp_min,
        "warnings": warnings,
        "range_km": range_km,
        "time_to_empty_s": time_to_empty_s,
        "range_basis": range_basis,
        "status": status,
        "soc_floor_pct": floor,
        "average_speed_kmh": distance / duration * 3600.0 if duration > 0 else 0.0,
        "current_max_A": current_max,
        "current_min_A": current_min,
        "current_rms_A": math.sqrt(current_sq_sum / rows),
        "btms_energy_kWh": btms_J / 3.6e6,
        "hvac_energy_kWh": hvac_J / 3.6e6,
        "cabin_final_C": cabin_last if math.isfinite(cabin_last) else None,
        "trace_miss_s": trace_miss_s,
        "regen_limited_s": regen_limited_s,
        "preset": params.name,
        "cycle": cycle.name,
    }
    if status == "voltage-cutoff":
        warnings.append(
            f"terminal voltage under load fell below the cut-off "
            f"(battery.cutoff_voltage_V = {params.battery.cutoff_voltage_V:g} V) at "
            f"t = {time_s[rows - 1]:.0f} s after {distance:.2f} km, SOC "
            f"{float(soc_last):.1f} %; the run stops there"
        )
    below = int(below)
    if soc0 <= floor:
        warnings.append(
            f"SOC starts at or below the floor ({soc0:g} % <= {floor:g} %): no range left"
            + ("; the run stops there" if status == "soc-floor" else "")
        )
    elif status == "soc-floor":
        warnings.append(
            f"SOC reached the floor ({floor:g} %) at t = {time_to_empty_s:.0f} s "
            f"after {range_km:.2f} km; the run stops there"
        )
    elif below >= 0:
        warnings.append(
            f"SOC is at or below the floor ({floor:g} %) from t = {time_s[below]:.0f} s"
        )
    return summary


def _range(
    sv, floor: float, duration: float, distance: float, status: str, soc0, soc_last, below
) -> tuple:
    """``(range_km, time_to_empty_s, range_basis)``: distance and time to the SOC floor,
    reached (interpolated in the step) or extrapolated; or to the row where the BMS cut-off
    ended the drive (``voltage_cutoff``). ``soc0``, ``soc_last`` and ``below`` are the summary
    vector's ``S_SOC_FIRST``, ``S_SOC_LAST`` and ``S_BELOW_ROW`` (as :func:`summarise` reads
    them in one call); the vector itself is read only for a floor reached in the drive."""
    if soc0 <= floor:
        return 0.0, 0.0, "starts at the floor"
    if status == "voltage-cutoff":
        # the terminal voltage under load reached battery.cutoff_voltage_V at the last row,
        # before the SOC reached the floor
        return distance, duration, "voltage_cutoff"
    if below > 0:
        soc_prev, soc_b = sv[L.S_BELOW_SOC_PREV], sv[L.S_BELOW_SOC]
        d_prev, d_b = sv[L.S_BELOW_DIST_PREV], sv[L.S_BELOW_DIST]
        t_prev, t_b = sv[L.S_BELOW_TIME_PREV], sv[L.S_BELOW_TIME]
        frac = (soc_prev - floor) / (soc_prev - soc_b)
        return (
            float(d_prev + frac * (d_b - d_prev)),
            float(t_prev + frac * (t_b - t_prev) - sv[L.S_TIME_FIRST]),
            "reached",
        )
    used_pct = soc0 - soc_last
    remaining_pct = soc_last - floor
    if used_pct <= 0:
        return None, None, "no net discharge"
    scale = 1.0 + remaining_pct / used_pct
    return (
        float(distance * scale) if distance > 0 else None,
        float(duration * scale),
        "extrapolated from the drive's consumption",
    )


#: Each thread's summary vector and run-constants vector for the loop (read into Python
#: objects before simulate() returns: two allocations less a run).
_SCRATCH = threading.local()


def _scratch() -> tuple[np.ndarray, np.ndarray]:
    vectors = (np.empty(L.N_SUMMARY), np.empty(L.N_CONSTANTS))
    _SCRATCH.vectors = vectors
    return vectors


_ZERO = np.zeros(1)
_ONE = np.ones(1)
_NAN = np.full(1, np.nan)
_TRUE = np.ones(1, dtype=bool)


def _grade_channels(n: int, grade, wind, compiled: bool = True):
    """A drive's grade and wind (None, or one value per sample) as the loop's channels: their
    sine, cosine and wind, with one shared stride, 0 when both are constant (0 throughout:
    :func:`evtherm.engine.arrays.all_zero`, compiled or NumPy's ``count_nonzero``)."""
    all_zero = engine_compile.kernel("all_zero", compiled)
    if grade is not None and all_zero(np.ascontiguousarray(grade, dtype=float)):
        grade = None
    if wind is not None and all_zero(np.ascontiguousarray(wind, dtype=float)):
        wind = None
    if grade is None and wind is None:
        return _ZERO, _ONE, _ZERO, 0
    sin_g, cos_g = slope(0.0 if grade is None else grade)

    def full(x):
        # a new writeable array (a broadcast view is read-only, which numba types apart: the
        # loop would be compiled again for it)
        out = np.empty(n)
        out[:] = x
        return out

    return full(sin_g), full(cos_g), full(0.0 if wind is None else wind), 1

"""The cabin stage (issue 12): the cabin's heat balance from its temperature sensor.

A drive with a cabin temperature channel (``cabin_C``), the ambient and the logged heater
and/or A/C power gives the cabin's heat capacity ``C_cab``, its conductance to the ambient
``UA_cab``, the constant internal gain ``Q_int`` (occupants, fan, electronics) and the A/C's
cooling per watt of its electrical power (``hvac.ac_cop_at_25C``): the open-loop balance of
:mod:`evtherm.cabin` with the logged powers in place of the controller,

    C_cab dT/dt = UA_cab (T_amb - T) + Q_solar + Q_int + (1 - f) COP_h P_heater - COP_c P_ac,

``f`` the heater-to-pack fraction and ``COP_h``, ``COP_c`` the COP lines of
:func:`evtherm.cabin.cop` (kept at the base set's values except the A/C's reference COP). The
drive is averaged to :data:`CABIN_EVERY_S` bins, the inputs held over a bin and the
temperature moved by the exact step of ``dT/dt = tau - eta T`` (constant ``eta = UA/C``, so
the recursion is a first-order linear filter: :func:`cabin_path`). Output error on the
sensor, in log coordinates (every parameter is positive, so no interval crosses zero); a
sensor that saturates (the i3's reads 10.0 C at its floor, 39.8 C at its ceiling:
``meta["cabin_sensor_range_C"]``) is not observed there, and a drive starts at its first bin
inside the range, from the measured value.

With the base set's heater loop on (``hvac.heater_loop = 1``) and a heater-core coolant
channel (``heater_core_C``) the loop's heat capacity and the heater core's conductance
(:data:`LOOP_KEYS`) can be fitted too: the heater's heat then enters the loop, the loop warms
the cabin through the core (the two nodes of :func:`evtherm.cabin.loop_matrix`, held inputs,
the exact step of each bin by the matrix exponential: :func:`loop_path`), and the output error
takes the heater-core reading besides the cabin sensor.

The controller (set point, time constant, heater maximum) and the heater-to-pack fraction are
not fitted here: ``scripts/fit_i3_cabin.py`` records how the i3 preset's were obtained.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np
from scipy import linalg, optimize, signal

from ..cabin import cop
from ..io.arrays import DriveArrays
from ..params import Params
from .estimates import StageResult, channel_metrics
from .stages import (
    DEFAULT_BOUNDS,
    LOG_FLOOR,
    bounds_for,
    fit_coordinates,
    from_fit_coordinates,
    nonlinear_uncertainty,
    per_drive_metrics,
)

CAB_C = "hvac.cabin_heat_capacity_J_K"
CAB_UA = "hvac.cabin_conductance_W_K"
CAB_GAIN = "hvac.internal_gain_W"
AC_COP = "hvac.ac_cop_at_25C"
CABIN_KEYS = (CAB_C, CAB_UA, CAB_GAIN, AC_COP)
LOOP_C = "hvac.loop_heat_capacity_J_K"
CORE_UA = "hvac.heater_core_conductance_W_K"
#: The heater loop's keys the stage fits with ``hvac.heater_loop = 1`` and a heater-core channel.
LOOP_KEYS = (LOOP_C, CORE_UA)
#: Width of the bins the cabin stage averages a drive to [s] (the cabin's time constant is
#: many minutes; the heater and A/C channels are noisy at 10 Hz).
CABIN_EVERY_S = 5.0
#: A/C power below which a drive says nothing about the A/C's COP [W] (mean over the drive).
AC_MIN_MEAN_W = 50.0
#: Fewest observed bins the stage needs over all its drives.
MIN_BINS = 30
DEFAULT_BOUNDS.update(
    {
        CAB_C: (1.0e3, 1.0e7),
        CAB_UA: (0.0, 1.0e4),
        CAB_GAIN: (0.0, 5.0e3),
        AC_COP: (0.0, 10.0),
        LOOP_C: (1.0e2, 1.0e7),
        CORE_UA: (0.0, 1.0e4),
    }  # fmt: skip
)
LOG_FLOOR.update({CAB_C: 1.0e3, CAB_UA: 1e-2, CAB_GAIN: 1.0, AC_COP: 1e-3, LOOP_C: 1.0e2,
                  CORE_UA: 1e-2})  # fmt: skip


def cabin_drives(drives: Sequence[DriveArrays]) -> list[DriveArrays]:
    """The drives the cabin stage can use: a cabin sensor, the ambient and a logged power."""
    return [
        d
        for d in drives
        if d.cabin_C is not None
        and d.ambient_C is not None
        and (d.heater_power_W is not None or d.ac_power_W is not None)
    ]


def binned(d: DriveArrays, every_s: float = CABIN_EVERY_S) -> dict | None:
    """One drive as bin means: ``ambient``, ``heater``, ``ac`` (inputs, gaps interpolated),
    ``cabin`` and ``observed`` (bins whose every sample lies inside the sensor's range), from
    the first observed bin on. None when no bin is observed."""
    t = np.asarray(d.time_s, dtype=float)
    bins = np.floor((t - t[0]) / every_s).astype(np.int64)
    n = int(bins[-1]) + 1
    zero = np.zeros_like(t)
    low, high = (d.meta or {}).get("cabin_sensor_range_C", (-np.inf, np.inf))
    cabin = np.asarray(d.cabin_C, dtype=float)
    inside = (cabin > low) & (cabin < high) & np.isfinite(cabin)
    count = np.bincount(bins, minlength=n)
    observed = (np.bincount(bins, weights=inside.astype(float), minlength=n) == count) & (count > 0)

    def means(x: np.ndarray) -> np.ndarray:  # NaN in an empty bin
        with np.errstate(invalid="ignore", divide="ignore"):
            return np.bincount(bins, weights=x, minlength=n) / count

    out = {"cabin": means(np.where(inside, cabin, 0.0))}
    for key, x in (("ambient", d.ambient_C), ("heater", d.heater_power_W), ("ac", d.ac_power_W)):
        x = zero if x is None else np.asarray(x, dtype=float)
        m = means(x)
        ok = np.isfinite(m)
        grid = np.arange(n)
        out[key] = np.interp(grid, grid[ok], m[ok]) if not ok.all() else m
    # the heater and A/C draw power, never return it
    out["heater"] = np.clip(out["heater"], 0.0, None)
    out["ac"] = np.clip(out["ac"], 0.0, None)
    if d.heater_core_C is not None:
        core = np.asarray(d.heater_core_C, dtype=float)
        finite = np.isfinite(core)
        whole = np.bincount(bins, weights=finite.astype(float), minlength=n) == count
        out["core"] = np.where(whole & (count > 0), means(np.where(finite, core, 0.0)), np.nan)
    first = np.flatnonzero(observed)
    if first.size == 0:
        return None
    k0 = int(first[0])
    piece = {k: v[k0:] for k, v in out.items()}
    piece["observed"] = observed[k0:]
    piece["time_s"] = t[0] + every_s * (np.arange(k0, n) + 0.5)
    piece["every_s"] = every_s
    return piece


def cabin_path(piece: dict, values: dict, base: Params) -> np.ndarray:
    """The modelled cabin temperature at each bin of ``piece`` (from its first, measured).

    ``values``: the cabin parameters (:data:`CABIN_KEYS`); the heater's COP line, the A/C's
    COP slope, the solar gain and the heater-to-pack fraction are the base set's.
    """
    hv = base.hvac
    c_cab, ua, gain, ac_cop = (values[k] for k in CABIN_KEYS)
    ambient = piece["ambient"]
    heat_in = (1.0 - hv.heater_to_pack_fraction) * piece["heater"] * cop(
        ambient, hv.heater_cop_at_0C, hv.heater_cop_per_K, 0.0
    ) - piece["ac"] * cop(ambient, ac_cop, hv.ac_cop_per_K, 25.0)
    # dT/dt = tau_k - eta T over bin k: T_{k+1} = s_k + (T_k - s_k) decay, s_k = tau_k/eta
    steady = ambient + (hv.solar_gain_W + gain + heat_in) / ua
    decay = float(np.exp(-ua / c_cab * piece["every_s"]))
    t0 = piece["cabin"][0]
    path = np.empty(len(steady))
    path[0] = t0
    if len(steady) > 1:
        path[1:] = signal.lfilter([1.0 - decay], [1.0, -decay], steady[:-1], zi=[decay * t0])[0]
    return path


def loop_path(piece: dict, values: dict, base: Params) -> tuple[np.ndarray, np.ndarray]:
    """The modelled cabin and heater-loop temperatures at each bin of ``piece`` (with the heater
    loop, ``hvac.heater_loop = 1``), from the measured cabin and heater-core temperature of its
    first bin (the cabin's when the core is not logged there).

    ``C_cab dT/dt = UA (T_amb - T) + Q_solar + Q_int + k (T_L - T) - COP_c P_ac`` and
    ``C_L dT_L/dt = (1 - f) COP_h P_heater - k (T_L - T)``, the inputs held over a bin:
    ``x_{k+1} = E x_k + G u_k`` with ``E = exp(A dt)``, ``G = int_0^dt exp(A s) ds`` (the block
    exponential of ``[[A, I], [0, 0]] dt``). ``values``: :data:`CABIN_KEYS` and :data:`LOOP_KEYS`.
    """
    hv = base.hvac
    c_cab, ua, gain, ac_cop = (values[k] for k in CABIN_KEYS)
    c_loop, k_core = (values[k] for k in LOOP_KEYS)
    ambient = piece["ambient"]
    u_cab = (
        ua * ambient + hv.solar_gain_W + gain
        - piece["ac"] * cop(ambient, ac_cop, hv.ac_cop_per_K, 25.0)
    ) / c_cab  # fmt: skip
    u_loop = (
        (1.0 - hv.heater_to_pack_fraction)
        * piece["heater"]
        * cop(ambient, hv.heater_cop_at_0C, hv.heater_cop_per_K, 0.0)
        / c_loop
    )
    a = np.array([[-(ua + k_core) / c_cab, k_core / c_cab], [k_core / c_loop, -k_core / c_loop]])
    block = np.zeros((4, 4))
    block[:2, :2] = a * piece["every_s"]
    block[:2, 2:] = np.eye(2) * piece["every_s"]
    big = linalg.expm(block)
    e00, e01, e10, e11 = (float(v) for v in big[:2, :2].ravel())
    g00, g01, g10, g11 = (float(v) for v in big[:2, 2:].ravel())
    n = len(ambient)
    cabin, loop = np.empty(n), np.empty(n)
    x0 = float(piece["cabin"][0])
    core0 = piece["core"][0] if piece.get("core") is not None else math.nan
    x1 = float(core0) if math.isfinite(core0) else x0
    for j in range(n):
        cabin[j], loop[j] = x0, x1
        v0, v1 = float(u_cab[j]), float(u_loop[j])
        x0, x1 = (e00 * x0 + e01 * x1 + g00 * v0 + g01 * v1,
                  e10 * x0 + e11 * x1 + g10 * v0 + g11 * v1)  # fmt: skip
    return cabin, loop


def fit_cabin(
    drives: Sequence[DriveArrays],
    params: Params,
    free: Sequence[str],
    bounds: dict | None = None,
    every_s: float = CABIN_EVERY_S,
) -> StageResult:
    """Fit the cabin's heat balance (:data:`CABIN_KEYS` in ``free``) to its sensor.

    Raises
    ------
    ValueError
        When the drives give fewer than :data:`MIN_BINS` observed bins (the pipeline skips the
        stage with that reason).
    """
    pieces, used = [], []
    for d in cabin_drives(drives):
        p = binned(d, every_s)
        if p is not None and p["observed"].sum() >= 2:
            pieces.append(p)
            used.append(d)
    n_obs = int(sum(p["observed"][1:].sum() for p in pieces))
    if n_obs < MIN_BINS:
        raise ValueError(
            f"the cabin sensor is observed in {n_obs} {every_s:g} s bins (inside its range, "
            f"after the first); at least {MIN_BINS} needed"
        )
    # the heater loop: with the base set's loop on and a heater-core channel in some drive
    with_loop = bool(params.hvac.heater_loop) and any(p.get("core") is not None for p in pieces)
    keys = CABIN_KEYS + LOOP_KEYS if with_loop else CABIN_KEYS
    free = [k for k in keys if k in free]
    if AC_COP in free and not any(np.mean(p["ac"]) >= AC_MIN_MEAN_W for p in pieces):
        free.remove(AC_COP)
    base = {k: float(params.get(k)) for k in keys}
    lo, hi = bounds_for(free, bounds)
    start = [base[k] for k in free]
    x0, xlo, xhi, is_log = fit_coordinates(free, start, lo, hi, positive=keys)

    def values_at(x) -> dict:
        v = dict(base)
        v.update(zip(free, from_fit_coordinates(x, is_log), strict=True))
        return v

    def core_rows(p) -> np.ndarray:
        core = p.get("core")
        return np.zeros(len(p["cabin"]) - 1, dtype=bool) if core is None else np.isfinite(core[1:])

    def parts(v) -> list[tuple[np.ndarray, np.ndarray]]:
        """Per piece: the cabin residuals (observed bins after the first), then the loop's."""
        out = []
        for p in pieces:
            if with_loop:
                cab, loop = loop_path(p, v, params)
                rows = core_rows(p)
                loop_err = (loop - p["core"])[1:][rows] if rows.any() else np.zeros(0)
                out.append(((cab - p["cabin"])[1:][p["observed"][1:]], loop_err))
            else:
                out.append(((cabin_path(p, v, params) - p["cabin"])[1:][p["observed"][1:]],
                            np.zeros(0)))  # fmt: skip
        return out

    def residual(x) -> np.ndarray:
        return np.concatenate([np.concatenate(pair) for pair in parts(values_at(x))])

    res = optimize.least_squares(residual, x0, bounds=(xlo, xhi), method="trf", x_scale="jac")
    segments, start_row = [], 0
    cabin_rows, core_err = [], []
    for cab_err, loop_err in parts(values_at(res.x)):
        m = cab_err.size + loop_err.size
        segments.append(slice(start_row, start_row + m))
        cabin_rows.append(np.arange(start_row, start_row + cab_err.size))
        core_err.append(loop_err)
        start_row += m
    stderr, interval, corr, info, warns, at_bound = nonlinear_uncertainty(
        "cabin", free, res, res.jac, res.fun, segments, is_log, xlo, xhi
    )
    fitted = values_at(res.x)
    measured = np.concatenate([p["cabin"][1:][p["observed"][1:]] for p in pieces])
    model = measured + res.fun[np.concatenate(cabin_rows)]
    metrics = channel_metrics(measured, model) | {"channel": "cabin_C", "unit": "C"}
    cabin_segments, row0 = [], 0
    for rows in cabin_rows:
        cabin_segments.append(slice(row0, row0 + rows.size))
        row0 += rows.size
    metrics["per_drive"] = per_drive_metrics(cabin_segments, used, measured, model)
    if with_loop:
        err = np.concatenate(core_err)
        metrics["heater_loop"] = True
        metrics["heater_core_rmse_C"] = float(np.sqrt(np.mean(err**2))) if err.size else None
    metrics.update({k: info[k] for k in ("autocorrelation_factor", "condition")})
    metrics["bin_s"] = every_s
    fixed = {k: base[k] for k in keys if k not in free}
    times = np.concatenate([p["time_s"][1:][p["observed"][1:]] for p in pieces])
    series = {"time_s": times, "measured": measured, "model": model, "segments": cabin_segments,
              "drives": [d.name for d in used]}  # fmt: skip
    return StageResult(
        "cabin", {k: float(fitted[k]) for k in free}, stderr, interval, corr, free, fixed,
        metrics, warns,
        {"iterations": int(res.nfev), "converged": bool(res.success), "message": res.message,
         "log_coordinates": list(free), "at_bound": at_bound,
         "drives": [d.name for d in used]},
        series,
    )  # fmt: skip

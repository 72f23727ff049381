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

The controller (set point, time constant, heater maximum) and the heater-to-pack fraction are
not fitted here: ``scripts/fit_i3_cabin.py`` records how the i3 preset's were obtained.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from scipy import optimize, signal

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
#: Width of the bins the cabin stage averages a drive to [s] (the cabin's time constant is
#: many minutes; the heater and A/C channels are noisy at 10 Hz).
CABIN_EVERY_S = 5.0
#: A/C power below which a drive says nothing about the A/C's COP [W] (mean over the drive).
AC_MIN_MEAN_W = 50.0
#: Fewest observed bins the stage needs over all its drives.
MIN_BINS = 30
DEFAULT_BOUNDS.update(
    {CAB_C: (1.0e3, 1.0e7), CAB_UA: (0.0, 1.0e4), CAB_GAIN: (0.0, 5.0e3), AC_COP: (0.0, 10.0)}
)
LOG_FLOOR.update({CAB_C: 1.0e3, CAB_UA: 1e-2, CAB_GAIN: 1.0, AC_COP: 1e-3})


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
    free = [k for k in CABIN_KEYS if k in free]
    if AC_COP in free and not any(np.mean(p["ac"]) >= AC_MIN_MEAN_W for p in pieces):
        free.remove(AC_COP)
    base = {k: float(params.get(k)) for k in CABIN_KEYS}
    lo, hi = bounds_for(free, bounds)
    start = [base[k] for k in free]
    x0, xlo, xhi, is_log = fit_coordinates(free, start, lo, hi, positive=CABIN_KEYS)

    def values_at(x) -> dict:
        v = dict(base)
        v.update(zip(free, from_fit_coordinates(x, is_log), strict=True))
        return v

    def residual(x) -> np.ndarray:
        v = values_at(x)
        return np.concatenate(
            [(cabin_path(p, v, params) - p["cabin"])[1:][p["observed"][1:]] for p in pieces]
        )

    res = optimize.least_squares(residual, x0, bounds=(xlo, xhi), method="trf", x_scale="jac")
    segments, start_row = [], 0
    for p in pieces:
        m = int(p["observed"][1:].sum())
        segments.append(slice(start_row, start_row + m))
        start_row += m
    stderr, interval, corr, info, warns, at_bound = nonlinear_uncertainty(
        "cabin", free, res, res.jac, res.fun, segments, is_log, xlo, xhi
    )
    fitted = values_at(res.x)
    measured = np.concatenate([p["cabin"][1:][p["observed"][1:]] for p in pieces])
    model = measured + res.fun
    metrics = channel_metrics(measured, model) | {"channel": "cabin_C", "unit": "C"}
    metrics["per_drive"] = per_drive_metrics(segments, used, measured, model)
    metrics.update({k: info[k] for k in ("autocorrelation_factor", "condition")})
    metrics["bin_s"] = every_s
    fixed = {k: base[k] for k in CABIN_KEYS if k not in free}
    times = np.concatenate([p["time_s"][1:][p["observed"][1:]] for p in pieces])
    series = {"time_s": times, "measured": measured, "model": model, "segments": segments,
              "drives": [d.name for d in used]}  # fmt: skip
    return StageResult(
        "cabin", {k: float(fitted[k]) for k in free}, stderr, interval, corr, free, fixed,
        metrics, warns,
        {"iterations": int(res.nfev), "converged": bool(res.success), "message": res.message,
         "log_coordinates": list(free), "at_bound": at_bound,
         "drives": [d.name for d in used]},
        series,
    )  # fmt: skip

"""Output-error fit of the thermal model: simulate the temperature and fit it to the measurement.

The paper fits the heat balance to ``dT/dt``; a sensor with 1 C resolution has ``dT/dt = 0``
almost everywhere and a spike at each step, so that fit is dominated by quantisation. Here the
temperature trajectory itself is simulated with the exact step of Eq. 16 from the measured (or
modelled) current, and the parameters minimise ``sum (T_model - T_measured)^2`` over all drives
by ``scipy.optimize.least_squares``. Rounding to 1 C adds an error of at most 0.5 C that is
uncorrelated with the parameters' effect over a trip, so the estimate is not biased by it;
its correlation in time is accounted for in the standard errors
(:func:`evtherm.identify.estimates.covariance`).

Each drive has its own initial temperature, a free nuisance parameter by default (a 1 C reading
leaves it uncertain by +-0.5 C), started from the first reading. The Jacobian is analytic: the
sensitivities ``dT_j/dtheta`` are propagated through the exact step alongside the temperature.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence

import numpy as np
from scipy import optimize

from ..constants import GAS_CONSTANT_J_MOL_K as GAS_CONSTANT
from ..constants import KELVIN_OFFSET
from ..engine import compile as engine_compile
from ..engine.layout import K_SOC_PER_AS, N_CONSTANTS, pack_scalars, pack_vehicle
from ..engine.step import (
    heat_coefficients,
    phi,
    resistance_factor,
    run_constants,
    soc_factor,
    temperature_step,
)
from ..errors import InputError
from ..params import Params
from .data import DriveArrays, concat, require
from .estimates import (
    StageResult,
    channel_metrics,
    covariance,
    identifiability_warnings,
    summarise_uncertainty,
)
from .stages import (
    ACTIVATION,
    C_THERM,
    ENTROPIC,
    Q0,
    R_THERM,
    THERMAL_KEYS,
    UA,
    ambient_series,
    bounds_for,
    fit_coordinates,
    fit_thermal_linear,
    from_fit_coordinates,
    observation_rows,
)

#: Order of the thermal parameters in the kernel (the activation energy of R(T) last: the
#: factor is shared with the battery resistance, issue 11).
KERNEL_KEYS = (UA, ENTROPIC, Q0, R_THERM, C_THERM, ACTIVATION)
#: Fraction of samples with eta < 0 above which the fit warns.
ETA_NEGATIVE_FRACTION = 0.01
#: Name of the optional gain on a heating-power channel (heat into the pack = gain * power).
HEATING_GAIN = "heating_gain"


def _dphi(x: float) -> float:
    """Derivative of ``phi(x) = (exp(x) - 1)/x``."""
    if abs(x) < 1e-3:
        return 0.5 + x / 3.0 + x * x / 8.0 + x * x * x / 30.0
    return (math.exp(x) * (x - 1.0) + 1.0) / (x * x)


def temperature_kernel(
    time_s: np.ndarray,
    current_A: np.ndarray,
    ambient_C: np.ndarray,
    heat_W: np.ndarray,
    starts: np.ndarray,
    initial_C: np.ndarray,
    soc_initial_pct: np.ndarray,
    theta: np.ndarray,
    heat_gain: float,
    inv_reference_K: float,
    constants: np.ndarray,
    temperature: np.ndarray,
    sens: np.ndarray,
    sens_t0: np.ndarray,
    sens_gain: np.ndarray,
    with_sensitivity: bool,
) -> None:
    """Temperature by the exact step (Eq. 16) over concatenated drives, with sensitivities.

    ``theta = (UA, C_entrop, Q_0, R, C_therm, E_a)``; drive ``k`` starts at row ``starts[k]``
    at ``initial_C[k]`` and SOC ``soc_initial_pct[k]``. The ohmic heat is ``R*f*i^2`` with the
    engine's factor ``f = f_T(T) f_SOC(SOC)``: Arrhenius ``exp(E_a/R_g*(1/T - 1/T_ref))`` at the
    row's (model) temperature (:func:`evtherm.engine.step.resistance_factor`; exactly 1 when
    ``E_a = 0``) times the resistance against SOC of the run constants ``constants``
    (:func:`evtherm.engine.step.soc_factor`; exactly 1 without a table) at the row's SOC,
    counted from the current as the engine's step does, as in the engine's row. Writes
    ``temperature[j]``, ``sens[j, m] = dT_j/dtheta_m``, ``sens_t0[j] = dT_j/dT_0`` (of the
    row's own drive) and ``sens_gain[j] = dT_j/d gain``. The heat
    coefficients, the factor, phi and the step are the engine's (:mod:`evtherm.engine.step`);
    only the sensitivity recursion is written here (the factor makes ``tau`` depend on the
    state, so ``dT_j/dT_{j-1} = exp(-eta dt) + dt*phi*d tau/dT``).
    """
    n = time_s.shape[0]
    ua, ce, q0, r, c = theta[0], theta[1], theta[2], theta[3], theta[4]
    ea_over_rg = theta[5] / GAS_CONSTANT
    entropic_offset = ce * KELVIN_OFFSET
    inv_c = 1.0 / c
    k = 0
    n_drives = starts.shape[0]
    s = np.zeros(6)
    s_t0 = 1.0
    s_g = 0.0
    soc_per_As = constants[K_SOC_PER_AS]
    soc = 0.0
    for j in range(n):
        if k < n_drives and j == starts[k]:
            temperature[j] = initial_C[k]
            soc = soc_initial_pct[k]
            for m in range(6):
                s[m] = 0.0
            s_t0 = 1.0
            s_g = 0.0
            k += 1
        else:
            jp = j - 1
            tp = temperature[jp]
            i = current_A[jp]
            factor = resistance_factor(tp, ea_over_rg, inv_reference_K) * soc_factor(
                constants, 1, 0, soc
            )
            dt = time_s[j] - time_s[jp]
            soc = soc - i * dt * soc_per_As
            tau, eta = heat_coefficients(
                i, ua, ua * ambient_C[jp], heat_gain * heat_W[jp], r * factor, ce,
                entropic_offset, q0, inv_c,
            )  # fmt: skip
            x = -eta * dt
            ph = phi(x)
            temperature[j] = temperature_step(tp, tau, eta, dt, ph)
            if with_sensitivity:
                e = math.exp(x)
                a_tau = dt * ph
                a_eta = -dt * tp * e - tau * dt * dt * _dphi(x)
                kelvin = tp + KELVIN_OFFSET
                ohmic = r * factor * i * i / c
                # the state's own pull through the factor: d tau / dT_{j-1}
                carry = e + a_tau * (-ohmic * ea_over_rg / (kelvin * kelvin))
                # d tau / d theta and d eta / d theta
                dtau0 = ambient_C[jp] / c
                deta0 = 1.0 / c
                dtau1 = KELVIN_OFFSET * i / c
                deta1 = -i / c
                dtau2 = -1.0 / c
                dtau3 = factor * i * i / c
                dtau4 = -tau / c
                deta4 = -eta / c
                dtau5 = ohmic * (1.0 / kelvin - inv_reference_K) / GAS_CONSTANT
                s[0] = carry * s[0] + a_tau * dtau0 + a_eta * deta0
                s[1] = carry * s[1] + a_tau * dtau1 + a_eta * deta1
                s[2] = carry * s[2] + a_tau * dtau2
                s[3] = carry * s[3] + a_tau * dtau3
                s[4] = carry * s[4] + a_tau * dtau4 + a_eta * deta4
                s[5] = carry * s[5] + a_tau * dtau5
                s_t0 = carry * s_t0
                s_g = carry * s_g + a_tau * heat_W[jp] / c
        if with_sensitivity:
            for m in range(6):
                sens[j, m] = s[m]
            sens_t0[j] = s_t0
            sens_gain[j] = s_g


def get_kernel(jit: bool = True):
    """The temperature kernel, compiled by the engine's registry (cached), or plain Python."""
    return engine_compile.kernel("identify_temperature", jit)


def simulate_temperature(
    drives: Sequence[DriveArrays],
    params: Params,
    initial_C: Sequence[float] | None = None,
    current: Sequence[np.ndarray] | None = None,
    heat_W: Sequence[np.ndarray] | None = None,
    heat_gain: float = 0.0,
    jit: bool = True,
) -> list[np.ndarray]:
    """Pack temperature of each drive from its current (Eq. 16, exact step) [C].

    Parameters
    ----------
    drives : sequence of DriveArrays
        Drives with ``current_A`` (unless ``current`` is given) and optionally ``ambient_C``.
    params : Params
        Thermal parameters (``thermal.*``).
    initial_C : sequence of float, optional
        Initial temperature of each drive [C]; the first measured temperature when None.
    current : sequence of numpy.ndarray, optional
        Current per drive [A] instead of the measured one.
    heat_W : sequence of numpy.ndarray, optional
        An extra heating power per drive [W] (e.g. a heater channel), entering the heat
        balance as ``heat_gain * heat_W``.
    heat_gain : float, optional
        Fraction of ``heat_W`` that heats the pack [-].
    jit : bool, optional
        Use the compiled kernel.

    Returns
    -------
    list of numpy.ndarray
        Temperature per drive [C], identical to :func:`evtherm.simulation.simulate` with
        ``drive_from="current"`` and a constant voltage.
    """
    arrays = _stack(drives, params, current, heat_W)
    if initial_C is None:
        initial_C = [float(d.temperature_C[0]) for d in drives]
    theta = np.array([params.get(k) for k in KERNEL_KEYS], dtype=float)
    out = _run(arrays, np.asarray(initial_C, dtype=float), theta, heat_gain, False, jit)[0]
    return [out[s] for s in arrays["segments"]]


def _stack(drives, params, current, heat_W) -> dict:
    t, segments = concat(drives, "time_s")
    i = np.concatenate(current) if current is not None else concat(drives, "current_A")[0]
    amb = np.concatenate(ambient_series(drives, params))
    heat = np.concatenate(heat_W) if heat_W is not None else np.zeros_like(t)
    starts = np.array([s.start for s in segments], dtype=np.int64)
    inv_ref = 1.0 / (params.battery.reference_temperature_C + KELVIN_OFFSET)
    # the SOC of each drive's first row (the resistance against SOC): the drive's own first
    # reading when it logs one, else the parameter set's initial SOC (as evtherm validate)
    soc0 = [
        float(d.soc_pct[0]) if d.soc_pct is not None and len(d.soc_pct) else
        float(params.battery.soc_initial_pct)
        for d in drives
    ]  # fmt: skip
    constants = np.empty(N_CONSTANTS)
    run_constants(pack_scalars(params), pack_vehicle(params), constants, 1, 0)
    return {
        "inv_ref": float(inv_ref),
        "soc0": np.array(soc0, dtype=float), "constants": constants,
        "t": np.ascontiguousarray(t), "i": np.ascontiguousarray(i, dtype=float),
        "amb": np.ascontiguousarray(amb), "heat": np.ascontiguousarray(heat, dtype=float),
        "starts": starts, "segments": segments,
    }  # fmt: skip


def _run(arrays, initial, theta, gain, with_sens, jit=True):
    n = arrays["t"].size
    temp = np.empty(n)
    m = len(KERNEL_KEYS)
    sens = np.empty((n, m)) if with_sens else np.empty((1, m))
    s0 = np.empty(n) if with_sens else np.empty(1)
    sg = np.empty(n) if with_sens else np.empty(1)
    get_kernel(jit)(
        arrays["t"], arrays["i"], arrays["amb"], arrays["heat"], arrays["starts"],
        np.ascontiguousarray(initial, dtype=float), arrays["soc0"],
        np.ascontiguousarray(theta, dtype=float), float(gain), arrays["inv_ref"],
        arrays["constants"], temp, sens, s0, sg, with_sens,
    )  # fmt: skip
    return temp, sens, s0, sg


def fit_thermal(
    drives: Sequence[DriveArrays],
    params: Params,
    free: Sequence[str] = (UA, ENTROPIC, Q0, R_THERM),
    bounds: dict | None = None,
    fit_initial: bool = True,
    current: Sequence[np.ndarray] | None = None,
    heat_W: Sequence[np.ndarray] | None = None,
    fit_heat_gain: bool = False,
    heat_gain: float = 0.0,
    start: dict | None = None,
    max_nfev: int = 100,
    progress: Callable[[str], None] | None = None,
    loss: str = "linear",
    f_scale_C: float = 1.0,
    observe_every_s: float | None = None,
) -> StageResult:
    """Output-error fit of the thermal parameters to measured temperature trajectories.

    Parameters
    ----------
    drives : sequence of DriveArrays
        Drives with ``temperature_C`` [C] and ``current_A`` [A] (or ``current``).
    params : Params
        Base set: start values and the imposed parameters (``C_therm`` unless freed).
    free : sequence of str, optional
        Free keys among ``thermal.conductance_W_K``, ``thermal.entropic_V_K``,
        ``thermal.heat_offset_W``, ``thermal.resistance_ohm`` and
        ``thermal.heat_capacity_J_K``. Freeing all five is rank-deficient (the trajectory
        depends only on their ratios to ``C_therm``): the fit says so.
    bounds : dict, optional
        ``{key: (lower, upper)}``.
    fit_initial : bool, optional
        Free each drive's initial temperature (default), started at its first reading.
    current : sequence of numpy.ndarray, optional
        Current per drive [A] instead of the measured one.
    heat_W : sequence of numpy.ndarray, optional
        Heating power per drive [W] whose fraction ``heating_gain`` heats the pack.
    fit_heat_gain : bool, optional
        Free ``heating_gain`` (in [0, 1]).
    heat_gain : float, optional
        Its value when not free.
    start : dict, optional
        Start values ``{key: value}``; by default the integrated linear stage (when it gives
        a physical set) or the base parameters.
    max_nfev : int, optional
        Limit on iterations (function evaluations).
    progress : callable, optional
        Called with a line of text every few iterations.
    loss : {"linear", "soft_l1", "huber", "cauchy"}
        Loss of ``scipy.optimize.least_squares``: ``"linear"`` is least squares; a robust loss
        limits the pull of drives the model cannot follow (e.g. active cooling), residuals
        beyond ``f_scale_C`` counting less than quadratically.
    f_scale_C : float, optional
        Residual scale of a robust loss [C].
    observe_every_s : float, optional
        Compare model and measurement only at samples at least this far apart [s] (the model
        is still simulated at every sample). A pack temperature with a time constant of hours,
        logged in 1 C steps at 10 Hz, holds no more information at 10 Hz than at 1 Hz; the
        fit is then about 10x cheaper. None: every sample.

    Returns
    -------
    StageResult
        ``info`` holds ``iterations``, ``converged``, ``message``, ``initial_C`` per drive
        and ``initial_C_stderr``. ``conductance``, ``resistance`` and ``heat capacity`` are
        fitted as logarithms (:data:`~evtherm.identify.stages.POSITIVE_KEYS`): their 95 %
        intervals are computed in log space and never reach zero.
    """
    require(drives, ["temperature_C"], "thermal")
    if current is None:
        require(drives, ["current_A"], "thermal")
    free = [k for k in KERNEL_KEYS if k in free]
    if not free and not fit_initial and not fit_heat_gain:
        raise InputError("thermal stage: nothing to fit")
    base = {k: float(params.get(k)) for k in KERNEL_KEYS}
    init = dict(base)
    if start:
        init.update(start)
    arrays = _stack(drives, params, current, heat_W)
    measured = np.concatenate([d.temperature_C for d in drives])
    segments = arrays["segments"]
    n_drives = len(drives)
    t0_start = np.array([float(d.temperature_C[0]) for d in drives])
    lo, hi = bounds_for(free, bounds)
    x0_free, lo, hi, is_log = fit_coordinates(free, [init[k] for k in free], lo, hi)
    x0 = list(x0_free)
    scales = [1.0 if is_log[j] else max(abs(init[k]), 1.0) for j, k in enumerate(free)]
    names = list(free)
    if fit_heat_gain and heat_W is None:
        raise InputError("thermal stage: fitting a heating gain needs a heater power channel")
    if fit_heat_gain:
        names.append(HEATING_GAIN)
        x0.append(float(np.clip(heat_gain, 0, 1)))
        scales.append(0.1)
        lo, hi = np.append(lo, 0.0), np.append(hi, 1.0)
    if fit_initial:
        names += [f"initial_C[{d.name}]" for d in drives]
        x0 += list(t0_start)
        scales += [1.0] * n_drives
        lo = np.concatenate([lo, t0_start - 5.0])
        hi = np.concatenate([hi, t0_start + 5.0])
    x0 = np.array(x0, dtype=float)
    n_free = len(free)
    counter = {"n": 0}

    def unpack(x):
        theta = np.array([base[k] for k in KERNEL_KEYS])
        for j, k in enumerate(free):
            theta[KERNEL_KEYS.index(k)] = np.exp(x[j]) if is_log[j] else x[j]
        pos = n_free
        gain = heat_gain
        if fit_heat_gain:
            gain = x[pos]
            pos += 1
        t0 = x[pos : pos + n_drives] if fit_initial else t0_start
        return theta, gain, t0

    cache: dict = {}

    def evaluate(x):
        key = x.tobytes()
        if cache.get("key") != key:
            theta, gain, t0 = unpack(x)
            cache["key"] = key
            cache["out"] = _run(arrays, t0, theta, gain, True)
        return cache["out"]

    obs, obs_segments = observation_rows(arrays["t"], segments, observe_every_s)
    measured_obs = measured[obs]

    def residual(x):
        counter["n"] += 1
        if progress is not None and counter["n"] % 5 == 0:
            progress(f"  thermal output-error fit: iteration {counter['n']}")
        return evaluate(x)[0][obs] - measured_obs

    def jacobian(x):
        _, sens, s0, sg = evaluate(x)
        theta = unpack(x)[0]
        cols = []
        for j, k in enumerate(free):
            col = sens[obs, KERNEL_KEYS.index(k)]
            cols.append(col * theta[KERNEL_KEYS.index(k)] if is_log[j] else col)
        if fit_heat_gain:
            cols.append(sg[obs])
        if fit_initial:
            s0_obs = s0[obs]
            for s in obs_segments:
                col = np.zeros_like(s0_obs)
                col[s] = s0_obs[s]
                cols.append(col)
        return np.column_stack(cols)

    res = optimize.least_squares(
        residual, x0, jac=jacobian, bounds=(lo, hi), x_scale=np.array(scales), method="trf",
        max_nfev=max_nfev, xtol=1e-10, ftol=1e-10, loss=loss, f_scale=f_scale_C,
    )  # fmt: skip
    J = jacobian(res.x)
    resid = res.fun
    cov, info = covariance(J, resid, obs_segments)
    log_flags = list(is_log) + [False] * (len(names) - len(free))
    stderr_all, interval_all, corr_all = summarise_uncertainty(
        names, res.x, cov, info["dof"], log_flags
    )
    keep = names[: n_free + (1 if fit_heat_gain else 0)]
    idx = [names.index(k) for k in keep]
    corr = corr_all[np.ix_(idx, idx)]
    warns = identifiability_warnings(keep, corr, _rank_of(J[:, idx]), "thermal")
    if info["rank"] < len(names) and _rank_of(J[:, idx]) == len(keep):
        warns.append(
            "thermal: the initial temperatures are not all identifiable together with the "
            "parameters (a drive too short or too flat); its initial value is poorly known"
        )
    at_bound = []
    for j, k in enumerate(keep):
        if np.isclose(res.x[j], lo[j], rtol=1e-6, atol=1e-9) or np.isclose(
            res.x[j], hi[j], rtol=1e-6, atol=1e-9
        ):
            value = float(np.exp(res.x[j])) if j < n_free and is_log[j] else float(res.x[j])
            warns.append(f"thermal: {k} is held at a bound ({value:g})")
            at_bound.append(k)
    theta, gain, t0 = unpack(res.x)
    eta = (theta[0] - theta[1] * arrays["i"]) / theta[4]
    negative = float(np.mean(eta < 0))
    if negative > ETA_NEGATIVE_FRACTION:
        warns.append(
            f"thermal: eta = (UA - C_entrop*i)/C_therm < 0 in {100 * negative:.1f} % of the "
            f"samples (min {eta.min():.3g} 1/s): the fitted set lets entropic heat outrun the "
            "conductance there (a physical red flag)"
        )
    if not res.success:
        warns.append(f"thermal: the output-error fit did not converge ({res.message})")
    model_T = evaluate(res.x)[0]
    metrics = channel_metrics(measured, model_T) | {"channel": "temperature_C", "unit": "C"}
    metrics["per_drive"] = {
        d.name: channel_metrics(measured[s], model_T[s])
        for d, s in zip(drives, segments, strict=True)
    }
    metrics.update({k: info[k] for k in ("autocorrelation_factor", "condition")})
    fixed = {k: base[k] for k in KERNEL_KEYS if k not in free}
    if not fit_heat_gain and heat_W is not None:
        fixed[HEATING_GAIN] = heat_gain
    extra = {
        "iterations": int(res.nfev),
        "jacobian_evaluations": int(res.njev or 0),
        "converged": bool(res.success),
        "message": str(res.message),
        "method": "output-error (exact step, Eq. 16), scipy.optimize.least_squares trf",
        "loss": loss,
        "initial_C": {d.name: float(v) for d, v in zip(drives, t0, strict=True)},
        "log_coordinates": [k for k, f in zip(free, is_log, strict=True) if f],
        "at_bound": at_bound,
        "observed_samples": int(obs.size),
    }
    if fit_initial:
        extra["initial_C_stderr"] = {d.name: stderr_all[f"initial_C[{d.name}]"] for d in drives}
    values_x = from_fit_coordinates(res.x[: len(keep)], np.array(log_flags[: len(keep)]))
    values = {k: float(values_x[j]) for j, k in enumerate(keep)}
    series = {"time_s": arrays["t"], "measured": measured, "model": model_T,
              "segments": segments, "drives": [d.name for d in drives]}  # fmt: skip
    return StageResult(
        "thermal", values, {k: stderr_all[k] for k in keep},
        {k: interval_all[k] for k in keep}, corr, keep, fixed, metrics, warns, extra, series,
    )  # fmt: skip


def _rank_of(J: np.ndarray) -> int:
    scale = np.sqrt(np.sum(J * J, axis=0))
    scale = np.where(scale > 0, scale, 1.0)
    sv = np.linalg.svd(J / scale, compute_uv=False)
    return int(np.sum(sv > 1e-8 * sv[0])) if sv.size else 0


def start_values(drives, params, free, current=None, observe_every_s=None) -> dict:
    """Start values for the output-error fit from the integrated linear stage, when physical."""
    lin_free = [k for k in free if k in (UA, ENTROPIC, Q0, R_THERM)]
    if not lin_free:
        return {}
    try:
        lin = fit_thermal_linear(
            drives, params, lin_free, method="integral", current=current,
            observe_every_s=observe_every_s,
        )  # fmt: skip
    except InputError:
        return {}
    values = dict(lin.values)
    trial = params.with_values(
        {k: max(v, 0.0) if k in (UA, R_THERM) else v for k, v in values.items()}
    )
    return {k: trial.get(k) for k in lin_free}


__all__ = ["fit_thermal", "simulate_temperature", "start_values", "THERMAL_KEYS"]

"""The seed paper's three least-squares stages, and the joint vehicle + current fit for road data.

Stage 1, force (Eq. 10, 9 with grade): ``F = M*(k*a + g*sin(alpha) + mu*g*cos(alpha)) +
C_D*(A_f*rho*V*|V|/2)``, linear in ``M``, ``M*mu`` and ``C_D``.

Stage 2, current (Eq. 11 to 13): ``i - P_aux/U = i_0 + (1/eps_drive)*(F*V/U)[F>0] +
(1/eps_regen)*(F*V/U)[F<0]``, linear in ``i_0``, ``1/eps_drive`` and ``1/eps_regen``.

Stage 3, thermal (Eq. 1 to 6): ``C_therm*dT/dt = R*i^2 + C_entrop*i*(T + 273) - UA*(T - T_amb)
- Q_0``, linear in ``R``, ``C_entrop``, ``UA`` and ``Q_0`` with ``C_therm`` imposed. The paper's
form needs ``dT/dt``, which a 1 C quantised sensor does not give; :func:`fit_thermal_linear`
also offers the integrated form (``C_therm*(T_j - T_0)`` against the running integrals of the
regressors, with one unknown ``T_0`` per drive), which is the starting point of the output-error
fit in :mod:`evtherm.identify.thermal`.

Joint vehicle + current (beyond the paper, for road logs without a force channel): the current
model with the force of Eq. 9 inside, fitted by nonlinear least squares to the measured current.
The overall scale of ``(M, C_D, mu)`` and of ``(eps_drive, eps_regen)`` is one direction that
the electrical power alone cannot resolve: free the mass only when another channel fixes it.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from scipy import optimize

from ..constants import GAS_CONSTANT_J_MOL_K as GAS_CONSTANT
from ..constants import KELVIN_OFFSET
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

MASS = "vehicle.mass_kg"
DRAG = "vehicle.drag_coefficient"
ROLLING = "vehicle.rolling_resistance"
AUX = "powertrain.aux_current_A"
EFF_DRIVE = "powertrain.efficiency_drive"
EFF_REGEN = "powertrain.efficiency_regen"
UA = "thermal.conductance_W_K"
ENTROPIC = "thermal.entropic_V_K"
Q0 = "thermal.heat_offset_W"
R_THERM = "thermal.resistance_ohm"
C_THERM = "thermal.heat_capacity_J_K"
ACTIVATION = "battery.activation_energy_J_mol"

FORCE_KEYS = (MASS, DRAG, ROLLING)
CURRENT_KEYS = (AUX, EFF_DRIVE, EFF_REGEN)
THERMAL_KEYS = (UA, ENTROPIC, Q0, R_THERM, C_THERM)

#: The paper's free set (Section 3): what ``evtherm fit`` identifies when ``--free`` is not given.
PAPER_FREE = (MASS, DRAG, AUX, EFF_DRIVE, EFF_REGEN, UA, ENTROPIC, Q0, R_THERM)

#: Physical bounds applied unless the user gives others.
DEFAULT_BOUNDS: dict[str, tuple[float, float]] = {
    MASS: (1.0, np.inf),
    DRAG: (0.0, 3.0),
    ROLLING: (0.0, 0.5),
    AUX: (0.0, np.inf),
    EFF_DRIVE: (0.05, 1.0),
    EFF_REGEN: (1.0, 20.0),
    UA: (0.0, np.inf),
    ENTROPIC: (-np.inf, np.inf),
    Q0: (-np.inf, np.inf),
    R_THERM: (0.0, np.inf),
    C_THERM: (1.0e3, np.inf),
    ACTIVATION: (0.0, 1.0e5),
}


def bounds_for(keys: Sequence[str], bounds: dict | None) -> tuple[np.ndarray, np.ndarray]:
    """Lower and upper bounds of ``keys``: the user's where given, else :data:`DEFAULT_BOUNDS`."""
    merged = {**DEFAULT_BOUNDS, **(bounds or {})}
    lo = np.array([merged.get(k, (-np.inf, np.inf))[0] for k in keys], dtype=float)
    hi = np.array([merged.get(k, (-np.inf, np.inf))[1] for k in keys], dtype=float)
    bad = np.flatnonzero(lo >= hi)
    if bad.size:
        k = keys[bad[0]]
        raise InputError(f"bounds of {k}: lower {lo[bad[0]]!r} is not below upper {hi[bad[0]]!r}")
    return lo, hi


#: Parameters that must be positive: the nonlinear stages fit their logarithm (when the lower
#: bound is >= 0), so the estimate and its 95 % interval stay above zero.
POSITIVE_KEYS = (MASS, DRAG, ROLLING, AUX, EFF_DRIVE, EFF_REGEN, UA, R_THERM, C_THERM)
#: Smallest value of a positive parameter in log coordinates (its lower bound there); an
#: estimate that ends on it is "held at a bound": the data do not resolve it from zero.
LOG_FLOOR = {MASS: 1.0, DRAG: 1e-4, ROLLING: 1e-5, AUX: 1e-3, EFF_DRIVE: 1e-3, EFF_REGEN: 1e-3,
             UA: 1e-3, R_THERM: 1e-5, C_THERM: 1.0}  # fmt: skip
#: Start values of positive parameters whose base value is zero (log 0 is no start).
START_IF_ZERO = {DRAG: 0.3, ROLLING: 0.008, AUX: 1.0, UA: 10.0, R_THERM: 0.05}


def held_at_bounds(free: Sequence[str], x, lo, hi) -> list[str]:
    """The free quantities a fit left at one of their bounds (``x``, ``lo``, ``hi`` in fit
    coordinates)."""
    return [
        k
        for k, v, a, b in zip(free, x, lo, hi, strict=True)
        if np.isclose(v, a, rtol=1e-6, atol=1e-9) or np.isclose(v, b, rtol=1e-6, atol=1e-9)
    ]


def nonlinear_uncertainty(stage: str, free: Sequence[str], res, jacobian, residual, segments,
                          is_log, xlo, xhi):  # fmt: skip
    """Standard errors, 95 % intervals, correlation and warnings of a bounded least-squares fit
    (``res`` of :func:`scipy.optimize.least_squares` in fit coordinates, ``jacobian`` and
    ``residual`` of the samples at its optimum): not-identifiable pairs, the quantities held at
    a bound, and a fit that did not converge, each warning named by ``stage``.

    Returns ``(stderr, interval95, correlation, info, warnings, at_bound)``.
    """
    cov, info = covariance(jacobian, residual, segments)
    stderr, interval, corr = summarise_uncertainty(free, res.x, cov, info["dof"], is_log)
    warns = identifiability_warnings(free, corr, info["rank"], stage)
    at_bound = held_at_bounds(free, res.x, xlo, xhi)
    warns += [f"{stage}: {k} is held at a bound" for k in at_bound]
    if not res.success:
        warns.append(f"{stage}: did not converge ({res.message})")
    return stderr, interval, corr, info, warns, at_bound


def fit_coordinates(
    keys: Sequence[str],
    start: Sequence[float],
    lo: np.ndarray,
    hi: np.ndarray,
    positive: Sequence[str] | None = None,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Start, bounds and log flags of the coordinates a nonlinear stage fits.

    A key of ``positive`` (default :data:`POSITIVE_KEYS`) whose lower bound is >= 0 is fitted
    as its logarithm, bounded below by ``log(max(lower, LOG_FLOOR))``; any other key as itself.

    Returns
    -------
    x0, lower, upper : numpy.ndarray
        In fit coordinates.
    is_log : numpy.ndarray of bool
    """
    positive = POSITIVE_KEYS if positive is None else positive
    is_log = np.array([k in positive and lo[j] >= 0 for j, k in enumerate(keys)], dtype=bool)
    x0, xlo, xhi = [], [], []
    for j, k in enumerate(keys):
        v = float(start[j])
        if is_log[j]:
            floor = max(float(lo[j]), LOG_FLOOR.get(k, 1e-12))
            if not v > 0:
                v = START_IF_ZERO.get(k, 10 * floor)
            v = min(max(v, floor * 1.0001), hi[j] if np.isfinite(hi[j]) else v)
            x0.append(np.log(v))
            xlo.append(np.log(floor))
            xhi.append(np.log(hi[j]) if np.isfinite(hi[j]) else np.inf)
        else:
            x0.append(float(np.clip(v, lo[j], hi[j])))
            xlo.append(float(lo[j]))
            xhi.append(float(hi[j]))
    x0a, xloa, xhia = np.array(x0), np.array(xlo), np.array(xhi)
    # strictly inside the bounds, as least_squares requires
    span = np.where(np.isfinite(xhia - xloa), xhia - xloa, 1.0)
    x0a = np.clip(x0a, xloa + 1e-9 * span, xhia - 1e-9 * span)
    return x0a, xloa, xhia, is_log


def from_fit_coordinates(x: np.ndarray, is_log: np.ndarray) -> np.ndarray:
    """Parameter values from fit coordinates (exp of the logarithms)."""
    x = np.asarray(x, dtype=float)
    return np.where(is_log, np.exp(np.where(is_log, x, 0.0)), x)


# --------------------------------------------------------------------------------------------
# Linear solve with bounds and uncertainty


def solve_linear(
    A: np.ndarray, y: np.ndarray, lower: np.ndarray, upper: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Least squares ``min |A x - y|^2`` subject to ``lower <= x <= upper``.

    Parameters
    ----------
    A : numpy.ndarray
        Design matrix (n, p).
    y : numpy.ndarray
        Observations (n,).
    lower, upper : numpy.ndarray
        Bounds (p,).

    Returns
    -------
    x : numpy.ndarray
        The solution; the unconstrained normal-equations solution whenever it lies within the
        bounds.
    active : numpy.ndarray of bool
        Coefficients held at a bound.
    """
    x, *_ = np.linalg.lstsq(A, y, rcond=None)
    if np.all(x >= lower) and np.all(x <= upper):
        return x, np.zeros(x.size, dtype=bool)
    res = optimize.lsq_linear(A, y, bounds=(lower, upper), method="bvls")
    x = res.x
    active = (np.isclose(x, lower, rtol=1e-9, atol=1e-12)) | np.isclose(x, upper, 1e-9, 1e-12)
    return x, active


def _finish_linear(
    stage: str,
    names: list[str],
    theta_names: list[str],
    theta: np.ndarray,
    active: np.ndarray,
    A: np.ndarray,
    resid: np.ndarray,
    to_params,
    segments: list[slice],
    fixed: dict,
    extra_warnings: list[str] | None = None,
) -> tuple[dict, dict, dict, np.ndarray, dict, list[str]]:
    """Covariance of the linear coefficients, mapped to the parameters by the delta method."""
    free_cols = ~active
    cov_theta = np.zeros((theta.size, theta.size))
    info: dict = {}
    if np.any(free_cols):
        cov_free, info = covariance(A[:, free_cols], resid, segments)
        idx = np.flatnonzero(free_cols)
        cov_theta[np.ix_(idx, idx)] = cov_free
    values, jac = to_params(theta)
    cov = jac @ cov_theta @ jac.T
    dof = info.get("dof", max(resid.size - theta.size, 1))
    stderr, interval, corr = summarise_uncertainty(names, values, cov, dof)
    warns = list(extra_warnings or [])
    warns += identifiability_warnings(names, corr, info.get("rank", len(names)), stage)
    for k, a in zip(theta_names, active, strict=True):
        if a:
            warns.append(
                f"{stage}: {k} is held at a bound (its unconstrained estimate lies outside); its "
                "interval is not meaningful"
            )
    return (
        {k: float(v) for k, v in zip(names, values, strict=True)},
        stderr,
        interval,
        corr,
        info,
        warns,
    )


def _series(drives, segments, measured, model) -> dict:
    t = np.concatenate([d.time_s for d in drives])
    return {"time_s": t, "measured": measured, "model": model, "segments": segments,
            "drives": [d.name for d in drives]}  # fmt: skip


def per_drive_metrics(
    segments: list[slice], drives: Sequence[DriveArrays], measured, model
) -> dict:
    return {
        d.name: channel_metrics(measured[s], model[s])
        for d, s in zip(drives, segments, strict=True)
    }


def row_motion(drives: Sequence[DriveArrays], params: Params) -> tuple[np.ndarray, np.ndarray]:
    """Row speed and acceleration over all drives in the set's convention, as the engine runs
    them (:func:`evtherm.vehicle.step_motion`: the paper's sample speed and backward
    difference, or with ``vehicle.interval_speed = 1`` the interval's mean speed and slope)."""
    from ..vehicle import step_motion

    interval = bool(params.vehicle.interval_speed)
    parts = [step_motion(d.time_s, d.speed_mps, interval) for d in drives]
    return np.concatenate([p[0] for p in parts]), np.concatenate([p[1] for p in parts])


# --------------------------------------------------------------------------------------------
# Stage 1: force


def force_regressors(
    drives: Sequence[DriveArrays], params: Params
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """The force stage's regressors over all drives.

    Returns
    -------
    x_mass : numpy.ndarray
        ``k*a + g*sin(alpha)`` [m/s^2] (the coefficient of ``M``).
    x_rolling : numpy.ndarray
        ``g*cos(alpha)`` while moving, else 0 [m/s^2] (the coefficient of ``M*mu``).
    x_drag : numpy.ndarray
        ``A_f*rho*V*|V|/2`` [N] (the coefficient of ``C_D``).
    speed : numpy.ndarray
        Speed [m/s].
    """
    veh = params.vehicle
    v, a = row_motion(drives, params)
    grade, _ = concat(drives, "grade")
    alpha = np.arctan(grade)
    x_mass = veh.rotating_mass_factor * a + veh.gravity_m_s2 * np.sin(alpha)
    x_rolling = np.where(v > 0, veh.gravity_m_s2 * np.cos(alpha), 0.0)
    x_drag = 0.5 * veh.frontal_area_m2 * veh.air_density_kg_m3 * v * np.abs(v)
    return x_mass, x_rolling, x_drag, v


def model_force(drives: Sequence[DriveArrays], params: Params) -> np.ndarray:
    """Force of Eq. 9 (signed drag, no wind) over all drives [N]."""
    x_mass, x_rolling, x_drag, _ = force_regressors(drives, params)
    veh = params.vehicle
    return (
        veh.mass_kg * x_mass
        + veh.mass_kg * veh.rolling_resistance * x_rolling
        + veh.drag_coefficient * x_drag
    )


def fit_force(
    drives: Sequence[DriveArrays],
    params: Params,
    free: Sequence[str] = (MASS, DRAG),
    bounds: dict | None = None,
) -> StageResult:
    """Stage 1: mass and drag coefficient from measured force, speed and acceleration.

    Parameters
    ----------
    drives : sequence of DriveArrays
        Drives with a ``force_N`` channel [N].
    params : Params
        Base set: imposed ``k``, ``g``, ``A_f``, ``rho`` and the values of parameters not freed.
    free : sequence of str, optional
        Free keys among ``vehicle.mass_kg``, ``vehicle.drag_coefficient`` and
        ``vehicle.rolling_resistance`` (default: the paper's ``M`` and ``C_D``).
    bounds : dict, optional
        ``{key: (lower, upper)}`` overriding :data:`DEFAULT_BOUNDS`.

    Returns
    -------
    StageResult
        Values, uncertainty and force metrics [N].

    Notes
    -----
    ``F = M*(k*a + g*sin(alpha)) + (M*mu)*g*cos(alpha)[V>0] + C_D*A_f*rho*V*|V|/2`` (Eq. 9,
    Eq. 10 on a flat road), linear in ``theta = (M, M*mu, C_D)``; ``mu = (M*mu)/M`` when both
    are free, with its standard error by the delta method. The solution is the
    normal-equations solution ``(A^T A)^-1 A^T F`` unless a bound is active.
    """
    require(drives, ["force_N"], "force")
    free = [k for k in FORCE_KEYS if k in free]
    if not free:
        raise InputError("force stage: no free parameter (choose among " + ", ".join(FORCE_KEYS))
    veh = params.vehicle
    force, segments = concat(drives, "force_N")
    x_mass, x_rolling, x_drag, _ = force_regressors(drives, params)
    mass_free, rolling_free, drag_free = MASS in free, ROLLING in free, DRAG in free
    cols, theta_names = [], []
    y = force.copy()
    if mass_free:
        col = x_mass if rolling_free else x_mass + veh.rolling_resistance * x_rolling
        cols.append(col)
        theta_names.append(MASS)
    else:
        y -= veh.mass_kg * x_mass
        if not rolling_free:
            y -= veh.mass_kg * veh.rolling_resistance * x_rolling
    if rolling_free:
        cols.append(x_rolling if mass_free else veh.mass_kg * x_rolling)
        theta_names.append("M*mu" if mass_free else ROLLING)
    if drag_free:
        cols.append(x_drag)
        theta_names.append(DRAG)
    else:
        y -= veh.drag_coefficient * x_drag
    A = np.column_stack(cols)
    lo, hi = bounds_for(free, bounds)
    theta_lo = dict(zip(free, lo, strict=True))
    theta_hi = dict(zip(free, hi, strict=True))
    lower = np.array([theta_lo.get(n, 0.0 if n == "M*mu" else -np.inf) for n in theta_names])
    upper = np.array([theta_hi.get(n, np.inf) for n in theta_names])
    theta, active = solve_linear(A, y, lower, upper)
    resid = A @ theta - y

    def to_params(th):
        values = []
        jac = np.zeros((len(free), th.size))
        pos = {n: j for j, n in enumerate(theta_names)}
        for r, k in enumerate(free):
            if k == ROLLING and mass_free:
                m, mmu = th[pos[MASS]], th[pos["M*mu"]]
                values.append(mmu / m)
                jac[r, pos[MASS]] = -mmu / m**2
                jac[r, pos["M*mu"]] = 1.0 / m
            else:
                values.append(th[pos[k]])
                jac[r, pos[k]] = 1.0
        return np.array(values), jac

    fixed = {k: params.get(k) for k in FORCE_KEYS if k not in free}
    fixed.update(
        {
            "vehicle.rotating_mass_factor": veh.rotating_mass_factor,
            "vehicle.frontal_area_m2": veh.frontal_area_m2,
            "vehicle.air_density_kg_m3": veh.air_density_kg_m3,
            "vehicle.gravity_m_s2": veh.gravity_m_s2,
        }
    )
    values, stderr, interval, corr, info, warns = _finish_linear(
        "force", free, theta_names, theta, active, A, resid, to_params, segments, fixed
    )
    model = force + resid
    metrics = channel_metrics(force, model) | {"channel": "force_N", "unit": "N"}
    metrics["per_drive"] = per_drive_metrics(segments, drives, force, model)
    metrics.update({k: info[k] for k in ("autocorrelation_factor", "condition") if k in info})
    return StageResult(
        "force", values, stderr, interval, corr, free, fixed, metrics, warns,
        {"design_matrix_columns": theta_names,
         "at_bound": [ROLLING if n == "M*mu" else n
                      for n, a in zip(theta_names, active, strict=True) if a]},
        _series(drives, segments, force, model),
    )  # fmt: skip


# --------------------------------------------------------------------------------------------
# Stage 2: current


def _voltage(drives: Sequence[DriveArrays], params: Params) -> np.ndarray:
    parts = [
        d.voltage_V if d.voltage_V is not None else np.full(len(d), params.battery.voltage_V)
        for d in drives
    ]
    return np.concatenate(parts)


def _aux_power(drives: Sequence[DriveArrays]) -> np.ndarray:
    return np.concatenate(
        [d.aux_power_W if d.aux_power_W is not None else np.zeros(len(d)) for d in drives]
    )


def current_regressors(
    drives: Sequence[DriveArrays], params: Params, force_N: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``(F*V/U)[F>0]``, ``(F*V/U)[F<0]`` [A] and the auxiliary current ``P_aux/U`` [A]."""
    v, _ = row_motion(drives, params)
    u = _voltage(drives, params)
    wheel_current = force_N * v / u
    drive_part = np.where(force_N > 0, wheel_current, 0.0)
    regen_part = np.where(force_N < 0, wheel_current, 0.0)
    return drive_part, regen_part, _aux_power(drives) / u


def fit_current(
    drives: Sequence[DriveArrays],
    params: Params,
    free: Sequence[str] = CURRENT_KEYS,
    bounds: dict | None = None,
    force_N: np.ndarray | None = None,
) -> StageResult:
    """Stage 2: ``i_0``, ``eps_drive`` and ``eps_regen`` from current, voltage and force.

    Parameters
    ----------
    drives : sequence of DriveArrays
        Drives with ``current_A`` [A] (and ``voltage_V`` [V]; ``battery.voltage_V`` otherwise).
        An ``aux_power_W`` channel [W] is taken as a known auxiliary load.
    params : Params
        Base set; its vehicle gives the force when ``force_N`` is None.
    free : sequence of str, optional
        Free keys among ``powertrain.aux_current_A``, ``powertrain.efficiency_drive`` and
        ``powertrain.efficiency_regen``.
    bounds : dict, optional
        ``{key: (lower, upper)}``.
    force_N : numpy.ndarray, optional
        Force over the concatenated drives [N]; by default the force of Eq. 9 from ``params``
        (the paper uses the force calculated by its stage-1 model).

    Returns
    -------
    StageResult

    Notes
    -----
    ``i - P_aux/U = i_0 + (1/eps_drive)*(F*V/U)[F>0] + (1/eps_regen)*(F*V/U)[F<0]`` (Eq. 12,
    13), linear in ``theta = (i_0, 1/eps_drive, 1/eps_regen)``; the efficiencies are
    ``1/theta`` with standard errors by the delta method.
    """
    require(drives, ["current_A"], "current")
    free = [k for k in CURRENT_KEYS if k in free]
    if not free:
        raise InputError("current stage: no free parameter")
    pt = params.powertrain
    if force_N is None:
        force_N = model_force(drives, params)
    current, segments = concat(drives, "current_A")
    drive_part, regen_part, aux_part = current_regressors(drives, params, force_N)
    y = current - aux_part
    columns = {AUX: np.ones_like(y), EFF_DRIVE: drive_part, EFF_REGEN: regen_part}
    fixed_theta = {AUX: pt.aux_current_A, EFF_DRIVE: 1 / pt.efficiency_drive,
                   EFF_REGEN: 1 / pt.efficiency_regen}  # fmt: skip
    for k in CURRENT_KEYS:
        if k not in free:
            y = y - fixed_theta[k] * columns[k]
    A = np.column_stack([columns[k] for k in free])
    empty = [k for k in free if not np.any(columns[k])]
    if empty:
        raise InputError(
            f"current stage: the data never excite {', '.join(empty)} (no "
            + ("driving" if EFF_DRIVE in empty else "braking")
            + " samples); fix it with --free"
        )
    lo, hi = bounds_for(free, bounds)
    # bounds on eps map to bounds on 1/eps (monotone decreasing)
    lower, upper = lo.copy(), hi.copy()
    for j, k in enumerate(free):
        if k != AUX:
            lower[j] = 1.0 / hi[j] if hi[j] > 0 else 0.0
            upper[j] = 1.0 / lo[j] if lo[j] > 0 else np.inf
    theta, active = solve_linear(A, y, lower, upper)
    resid = A @ theta - y

    def to_params(th):
        values = np.array([th[j] if k == AUX else 1.0 / th[j] for j, k in enumerate(free)])
        jac = np.diag([1.0 if k == AUX else -1.0 / th[j] ** 2 for j, k in enumerate(free)])
        return values, jac

    fixed = {k: params.get(k) for k in CURRENT_KEYS if k not in free}
    values, stderr, interval, corr, info, warns = _finish_linear(
        "current", free, free, theta, active, A, resid, to_params, segments, fixed
    )
    model = current + resid
    metrics = channel_metrics(current, model) | {"channel": "current_A", "unit": "A"}
    metrics["per_drive"] = per_drive_metrics(segments, drives, current, model)
    metrics.update({k: info[k] for k in ("autocorrelation_factor", "condition") if k in info})
    return StageResult(
        "current", values, stderr, interval, corr, free, fixed, metrics, warns,
        {"linear_coefficients": {f"1/{k}" if k != AUX else k: float(t)
                                 for k, t in zip(free, theta, strict=True)},
         "at_bound": [k for k, a in zip(free, active, strict=True) if a]},
        _series(drives, segments, current, model),
    )  # fmt: skip


def model_current(drives: Sequence[DriveArrays], params: Params, force_N=None) -> np.ndarray:
    """Current of Eq. 11 to 13 with the measured voltage and auxiliary power [A]."""
    if force_N is None:
        force_N = model_force(drives, params)
    pt = params.powertrain
    drive_part, regen_part, aux_part = current_regressors(drives, params, force_N)
    return (
        pt.aux_current_A
        + aux_part
        + drive_part / pt.efficiency_drive
        + regen_part / pt.efficiency_regen
    )


# --------------------------------------------------------------------------------------------
# Joint vehicle + current from electrical power (road data)

JOINT_KEYS = (MASS, DRAG, ROLLING, AUX, EFF_DRIVE, EFF_REGEN)


def fit_vehicle_current(
    drives: Sequence[DriveArrays],
    params: Params,
    free: Sequence[str] = (DRAG, AUX, EFF_DRIVE, EFF_REGEN),
    bounds: dict | None = None,
    max_nfev: int = 200,
    loss: str = "linear",
    f_scale_A: float = 1.0,
) -> StageResult:
    """Vehicle and current model together from measured current, voltage, speed and grade.

    Parameters
    ----------
    drives : sequence of DriveArrays
        Drives with ``current_A`` (and ``voltage_V``, ``grade``, ``aux_power_W`` when
        measured); no force channel is needed.
    params : Params
        Base set (start values and imposed parameters).
    free : sequence of str, optional
        Free keys among the vehicle's ``mass_kg``, ``drag_coefficient``,
        ``rolling_resistance`` and the powertrain's three; the default imposes the mass,
        because ``(M, C_D, mu)`` and ``(eps_drive, eps_regen)`` scaled together give the same
        current (a non-identifiable direction, reported when the mass is freed too).
    bounds : dict, optional
        ``{key: (lower, upper)}``.
    max_nfev : int, optional
        Limit on model evaluations.
    loss : str, optional
        Loss of ``scipy.optimize.least_squares`` (``"linear"``, or ``"soft_l1"``/``"huber"``
        to limit the pull of outliers, residuals beyond ``f_scale_A`` counting less).
    f_scale_A : float, optional
        Residual scale of a robust loss [A].

    Returns
    -------
    StageResult
        Fitted to the current [A]; ``info`` holds the iteration count and convergence.
        Positive parameters are fitted as logarithms (:data:`POSITIVE_KEYS`): their 95 %
        intervals are computed in log space and never reach zero.

    Notes
    -----
    ``i = i_0 + P_aux/U + F*V/(U*eps(F))`` with ``F`` of Eq. 9 (signed drag, grade), minimised
    over the free keys by ``scipy.optimize.least_squares`` (trust-region reflective, analytic
    Jacobian), starting from the linear current stage with the base vehicle.
    """
    require(drives, ["current_A"], "vehicle+current")
    free = [k for k in JOINT_KEYS if k in free]
    if not free:
        raise InputError("vehicle+current stage: no free parameter")
    current, segments = concat(drives, "current_A")
    x_mass, x_rolling, x_drag, v = force_regressors(drives, params)
    u = _voltage(drives, params)
    aux_part = _aux_power(drives) / u
    base = {k: params.get(k) for k in JOINT_KEYS}
    start = dict(base)
    cur_free = [k for k in free if k in CURRENT_KEYS]
    if cur_free:
        first = fit_current(drives, params, cur_free, bounds)
        start.update(first.values)
    lo, hi = bounds_for(free, bounds)
    x0, xlo, xhi, is_log = fit_coordinates(free, [start[k] for k in free], lo, hi)
    scale = np.where(is_log, 1.0, np.maximum(np.abs(x0), 1e-3))

    def unpack(x):
        p = dict(base)
        p.update(zip(free, from_fit_coordinates(x, is_log), strict=True))
        return p

    def model(x):
        p = unpack(x)
        force = p[MASS] * x_mass + p[MASS] * p[ROLLING] * x_rolling + p[DRAG] * x_drag
        eff = np.where(force > 0, p[EFF_DRIVE], p[EFF_REGEN])
        wheel = force * v / u
        return p, force, eff, wheel, p[AUX] + aux_part + wheel / eff

    def residual(x):
        return model(x)[-1] - current

    def jacobian(x):
        p, force, eff, wheel, _ = model(x)
        cols = []
        for j, k in enumerate(free):
            if k == MASS:
                col = (x_mass + p[ROLLING] * x_rolling) * v / (u * eff)
            elif k == ROLLING:
                col = p[MASS] * x_rolling * v / (u * eff)
            elif k == DRAG:
                col = x_drag * v / (u * eff)
            elif k == AUX:
                col = np.ones_like(v)
            elif k == EFF_DRIVE:
                col = np.where(force > 0, -wheel / p[EFF_DRIVE] ** 2, 0.0)
            else:
                col = np.where(force < 0, -wheel / p[EFF_REGEN] ** 2, 0.0)
            cols.append(col * p[k] if is_log[j] else col)  # d/d log(p) = p d/dp
        return np.column_stack(cols)

    res = optimize.least_squares(
        residual, x0, jac=jacobian, bounds=(xlo, xhi), x_scale=scale, method="trf",
        max_nfev=max_nfev, loss=loss, f_scale=f_scale_A,
    )  # fmt: skip
    resid = res.fun
    stderr, interval, corr, info, warns, at_bound = nonlinear_uncertainty(
        "vehicle+current", free, res, jacobian(res.x), resid, segments, is_log, xlo, xhi
    )
    values = from_fit_coordinates(res.x, is_log)
    model_i = current + resid
    metrics = channel_metrics(current, model_i) | {"channel": "current_A", "unit": "A"}
    metrics["per_drive"] = per_drive_metrics(segments, drives, current, model_i)
    metrics.update({k: info[k] for k in ("autocorrelation_factor", "condition")})
    fixed = {k: base[k] for k in JOINT_KEYS if k not in free}
    return StageResult(
        "vehicle+current", {k: float(x) for k, x in zip(free, values, strict=True)}, stderr,
        interval, corr, free, fixed, metrics, warns,
        {"iterations": int(res.nfev), "converged": bool(res.success), "message": res.message,
         "loss": loss, "log_coordinates": [k for k, f in zip(free, is_log, strict=True) if f],
         "at_bound": at_bound},
        _series(drives, segments, current, model_i),
    )  # fmt: skip


# --------------------------------------------------------------------------------------------
# Stage 3: thermal, linear (the paper's form, and the integrated form)

THERMAL_LINEAR_KEYS = (UA, ENTROPIC, Q0, R_THERM)


def thermal_regressors(
    drives: Sequence[DriveArrays], ambient_C=None, current=None, params: Params | None = None
) -> dict:
    """Heat-balance regressors [W per unit parameter] at the measured temperature.

    The ohmic heat's regressor is ``f(T) i^2`` with the Arrhenius factor of ``params``
    (:func:`evtherm.battery.arrhenius_factor` at the measured temperature; 1 without
    ``params`` or with ``E_a = 0``) times its resistance-SOC factor at the measured SOC
    (:func:`soc_factor_at` at :func:`drive_soc_pct`), so the linear forms share R(T, SOC) with
    the engine.
    """
    temp, _ = concat(drives, "temperature_C")
    i = np.concatenate(current) if current is not None else concat(drives, "current_A")[0]
    amb = np.concatenate(ambient_C)
    factor = 1.0
    if params is not None and params.battery.activation_energy_J_mol != 0.0:
        from ..battery import arrhenius_factor

        factor = arrhenius_factor(
            temp, params.battery.activation_energy_J_mol, params.battery.reference_temperature_C
        )
    if params is not None and params.battery.resistance_soc()[0].size:
        soc = np.concatenate([drive_soc_pct(d, params) for d in drives])
        factor = factor * soc_factor_at(params, soc)
    return {
        R_THERM: factor * i * i,
        ENTROPIC: i * (temp + KELVIN_OFFSET),
        UA: -(temp - amb),
        Q0: -np.ones_like(temp),
    }


def ambient_series(drives: Sequence[DriveArrays], params: Params) -> list[np.ndarray]:
    """Each drive's ambient temperature [C]: measured, else ``thermal.ambient_C``."""
    return [
        d.ambient_C if d.ambient_C is not None else np.full(len(d), params.thermal.ambient_C)
        for d in drives
    ]


def _smooth(x: np.ndarray, window: int) -> np.ndarray:
    if window <= 1:
        return x
    kernel = np.ones(window) / window
    pad = window // 2
    xp = np.pad(x, (pad, window - 1 - pad), mode="edge")
    return np.convolve(xp, kernel, mode="valid")


def fit_thermal_linear(
    drives: Sequence[DriveArrays],
    params: Params,
    free: Sequence[str] = THERMAL_LINEAR_KEYS,
    bounds: dict | None = None,
    method: str = "integral",
    smooth_samples: int = 1,
    current: list[np.ndarray] | None = None,
    observe_every_s: float | None = None,
) -> StageResult:
    """Stage 3 by linear least squares: UA, C_entrop, Q_0, R with C_therm imposed.

    Parameters
    ----------
    drives : sequence of DriveArrays
        Drives with ``temperature_C`` [C] and ``current_A`` [A].
    params : Params
        Base set: imposed ``C_therm`` (and ``T_amb`` when no ambient channel).
    free : sequence of str, optional
        Free keys among ``thermal.conductance_W_K``, ``thermal.entropic_V_K``,
        ``thermal.heat_offset_W``, ``thermal.resistance_ohm``.
    bounds : dict, optional
        ``{key: (lower, upper)}``.
    method : {"integral", "derivative"}
        ``"derivative"`` is the paper's: ``C_therm*dT/dt`` (backward difference of the
        temperature, optionally smoothed over ``smooth_samples``) against the heat terms.
        ``"integral"`` regresses ``C_therm*T_j`` on the running integrals of the heat terms
        plus one intercept per drive (its ``C_therm*T_0``), robust to quantised sensors.
    smooth_samples : int, optional
        Moving-average window on the temperature for ``"derivative"``.
    current : list of numpy.ndarray, optional
        Current per drive [A] to use instead of the measured one (e.g. the model current).
    observe_every_s : float, optional
        Integral form only: regress on samples at least this far apart [s] (the integrals
        still run over every sample); None: every sample.

    Returns
    -------
    StageResult
        Fitted to ``C_therm*dT/dt`` [W] (derivative) or to the temperature [C] (integral).
    """
    require(drives, ["temperature_C", "current_A"], "thermal")
    if method not in {"integral", "derivative"}:
        raise InputError(f"thermal stage: method {method!r}: expected 'integral' or 'derivative'")
    free = [k for k in THERMAL_LINEAR_KEYS if k in free]
    if not free:
        raise InputError("thermal stage: no free parameter")
    th = params.thermal
    c_therm = th.heat_capacity_J_K
    ambient = ambient_series(drives, params)
    temps = [_smooth(d.temperature_C, smooth_samples) for d in drives]
    regs = thermal_regressors(drives, ambient, current, params)
    n = sum(len(d) for d in drives)
    _, segments = concat(drives, "time_s")
    fixed_vals = {R_THERM: th.resistance_ohm, ENTROPIC: th.entropic_V_K, UA: th.conductance_W_K,
                  Q0: th.heat_offset_W}  # fmt: skip
    known = sum(fixed_vals[k] * regs[k] for k in THERMAL_LINEAR_KEYS if k not in free)
    if method == "derivative":
        rows = np.ones(n, dtype=bool)
        dTdt = np.zeros(n)
        for s, d, temp in zip(segments, drives, temps, strict=True):
            dTdt[s][1:] = np.diff(temp) / np.diff(d.time_s)
            # backward difference: the heat at j-1 drives the change to j
            rows[s.start] = False
        y_all = c_therm * dTdt
        shifted = {k: np.roll(v, 1) for k, v in regs.items()}
        known_s = np.roll(known, 1) if np.ndim(known) else known
        A = np.column_stack([shifted[k] for k in free])[rows]
        y = (y_all - known_s)[rows]
        seg_rows = _subset_segments(segments, rows)
        n_theta = len(free)
    else:
        cols, y_parts = [], []
        for s, d, temp in zip(segments, drives, temps, strict=True):
            dt = np.diff(d.time_s)
            integ = {}
            for k in free:
                integ[k] = np.concatenate([[0.0], np.cumsum(regs[k][s][:-1] * dt)])
            kn = known[s] if np.ndim(known) else np.full(len(d), float(known))
            known_int = np.concatenate([[0.0], np.cumsum(kn[:-1] * dt)])
            cols.append(np.column_stack([integ[k] for k in free]))
            y_parts.append(c_therm * temp - known_int)
        A_par = np.vstack(cols)
        intercepts = np.zeros((n, len(drives)))
        for j, s in enumerate(segments):
            intercepts[s, j] = c_therm
        A_full = np.hstack([A_par, intercepts])
        y_full = np.concatenate(y_parts)
        t_all, _ = concat(drives, "time_s")
        obs, seg_rows = observation_rows(t_all, segments, observe_every_s)
        A, y = A_full[obs], y_full[obs]
        n_theta = len(free)
    lo, hi = bounds_for(free, bounds)
    p_all = A.shape[1]
    lower = np.concatenate([lo, np.full(p_all - n_theta, -np.inf)])
    upper = np.concatenate([hi, np.full(p_all - n_theta, np.inf)])
    theta, active = solve_linear(A, y, lower, upper)
    resid = A @ theta - y

    def to_params(t):
        jac = np.zeros((n_theta, t.size))
        jac[:, :n_theta] = np.eye(n_theta)
        return t[:n_theta], jac

    fixed = {k: fixed_vals[k] for k in THERMAL_LINEAR_KEYS if k not in free}
    fixed[C_THERM] = c_therm
    names_all = free + [f"T0[{d.name}]" for d in drives][: p_all - n_theta]
    values, stderr, interval, corr, info, warns = _finish_linear(
        "thermal-linear", free, names_all, theta, active, A, resid, to_params, seg_rows, fixed
    )
    if method == "derivative":
        metrics = channel_metrics(y, y + resid) | {"channel": "C_therm*dT/dt", "unit": "W"}
    else:
        temp_all = np.concatenate(temps)
        model_T = temp_all + (A_full @ theta - y_full) / c_therm
        metrics = channel_metrics(temp_all, model_T) | {"channel": "temperature_C", "unit": "C"}
        metrics["per_drive"] = per_drive_metrics(segments, drives, temp_all, model_T)
    metrics.update({k: info[k] for k in ("autocorrelation_factor", "condition") if k in info})
    extra = {"method": method}
    if method == "integral":
        extra["initial_C"] = {d.name: float(theta[n_theta + j]) for j, d in enumerate(drives)}
    result = StageResult(
        "thermal-linear", values, stderr, interval, corr, free, fixed, metrics, warns, extra
    )
    if method == "integral":
        result.series = _series(drives, segments, temp_all, model_T)
    return result


def observation_rows(
    t: np.ndarray, segments: list[slice], every_s: float | None
) -> tuple[np.ndarray, list[slice]]:
    """Rows compared with the measurement: per drive, its first sample and then every sample
    at least ``every_s`` after the last one kept (all rows when ``every_s`` is None)."""
    if not every_s:
        return np.arange(t.size), list(segments)
    rows, out, start = [], [], 0
    for s in segments:
        ts = t[s]
        # the first sample of each every_s bin since the drive's start
        bins = np.floor((ts - ts[0]) / every_s)
        keep = np.flatnonzero(np.concatenate([[True], np.diff(bins) > 0])) + s.start
        rows.append(keep)
        out.append(slice(start, start + keep.size))
        start += keep.size
    return np.concatenate(rows), out


def _subset_segments(segments: list[slice], rows: np.ndarray) -> list[slice]:
    out, start = [], 0
    for s in segments:
        k = int(np.sum(rows[s]))
        out.append(slice(start, start + k))
        start += k
    return out


# --------------------------------------------------------------------------------------------
# Battery: capacity from SOC and charge, constant voltage from energy and charge (beyond the paper)

CAPACITY = "battery.capacity_Ah"
VOLTAGE = "battery.voltage_V"
BATTERY_KEYS = (CAPACITY, VOLTAGE)


def _log_interval(value: float, se: float) -> tuple[float, float]:
    """95 % interval of a positive quantity, normal in log space (never reaches zero)."""
    if not (np.isfinite(se) and value > 0):
        return (float("nan"), float("nan"))
    rel = se / value
    return (float(value * np.exp(-1.96 * rel)), float(value * np.exp(1.96 * rel)))


def fit_battery(
    drives: Sequence[DriveArrays],
    params: Params,
    free: Sequence[str] = BATTERY_KEYS,
) -> StageResult:
    """Capacity and a constant pack voltage from measured SOC, current and voltage.

    Parameters
    ----------
    drives : sequence of DriveArrays
        Drives with ``current_A`` [A] and ``soc_pct`` [%] (for the capacity) and
        ``voltage_V`` [V] (for the voltage).
    params : Params
        Base set.
    free : sequence of str, optional
        ``battery.capacity_Ah`` and/or ``battery.voltage_V``.

    Returns
    -------
    StageResult

    Notes
    -----
    Capacity: ``SOC_j = SOC_0 - 100*Ah_j/Ah_cap`` (Eq. 21 as corrected), linear in
    ``1/Ah_cap`` with one intercept ``SOC_0`` per drive; ``Ah_j`` is the running charge of
    Eq. 18. Voltage: the constant ``U`` that gives the measured energy from the measured
    charge, ``U = sum(U_j*i_j*dt)/sum(i_j*dt)`` (so a constant-voltage run draws the measured
    energy); its standard error is that of a ratio of sums over drives.
    """
    free = [k for k in BATTERY_KEYS if k in free]
    values, stderr, interval, names = {}, {}, {}, []
    warns: list[str] = []
    metrics: dict = {}
    series = None
    if CAPACITY in free:
        require(drives, ["current_A", "soc_pct"], "battery capacity")
        # one intercept SOC_0 per drive, eliminated by demeaning each drive (Frisch-Waugh-
        # Lovell: the same slope and standard error as the regression with the intercepts)
        xs, ys, fitted_parts = [], [], []
        for d in drives:
            ah = np.concatenate([[0.0], np.cumsum(d.current_A[:-1] * np.diff(d.time_s))]) / 3600.0
            xs.append(-100.0 * ah)
            ys.append(d.soc_pct)
        _, segments = concat(drives, "time_s")
        xc = np.concatenate([x - x.mean() for x in xs])
        yc = np.concatenate([y - y.mean() for y in ys])
        y = np.concatenate(ys)
        sxx = float(xc @ xc)
        slope = float(xc @ yc) / sxx if sxx > 0 else 0.0
        for x, yy in zip(xs, ys, strict=True):
            fitted_parts.append(yy.mean() + slope * (x - x.mean()))
        resid = np.concatenate(fitted_parts) - y
        cov, info = covariance(xc[:, None], resid, segments)
        # the drives' intercepts are parameters too: dof n - 1 - n_drives
        dof = max(resid.size - 1 - len(drives), 1)
        cov *= info["dof"] / dof
        theta = np.array([slope])
        inv_cap, se_inv = theta[0], np.sqrt(cov[0, 0])
        if not inv_cap > 0:
            raise InputError("battery capacity stage: the SOC does not fall with the charge drawn")
        cap = 1.0 / inv_cap
        se = se_inv / inv_cap**2
        values[CAPACITY] = float(cap)
        stderr[CAPACITY] = float(se)
        interval[CAPACITY] = _log_interval(cap, se)
        names.append(CAPACITY)
        metrics = channel_metrics(y, y + resid) | {"channel": "soc_pct", "unit": "%"}
        metrics["per_drive"] = per_drive_metrics(segments, drives, y, y + resid)
        metrics["autocorrelation_factor"] = info["autocorrelation_factor"]
        series = _series(drives, segments, y, y + resid)
    if VOLTAGE in free:
        require(drives, ["current_A", "voltage_V"], "battery voltage")
        energy = np.array([np.sum((d.voltage_V * d.current_A)[:-1] * np.diff(d.time_s))
                           for d in drives])  # fmt: skip
        charge = np.array([np.sum(d.current_A[:-1] * np.diff(d.time_s)) for d in drives])
        u = float(energy.sum() / charge.sum())
        per = energy / charge
        se = float(np.std(per, ddof=1) / np.sqrt(len(per))) if len(per) > 1 else float("nan")
        values[VOLTAGE] = u
        stderr[VOLTAGE] = se
        interval[VOLTAGE] = _log_interval(u, se)
        names.append(VOLTAGE)
        metrics["voltage_per_drive_V"] = {
            d.name: float(x) for d, x in zip(drives, per, strict=True)
        }
    corr = np.eye(len(names))
    fixed = {k: params.get(k) for k in BATTERY_KEYS if k not in free}
    return StageResult("battery", values, stderr, interval, corr, names, fixed, metrics, warns,
                       {}, series)  # fmt: skip


# --------------------------------------------------------------------------------------------
# Joint vehicle + powertrain losses from electrical power (the issue 11 terms)

LOSS_C0 = "powertrain.loss_noload_W"
LOSS_C1 = "powertrain.loss_linear"
LOSS_C2 = "powertrain.loss_quadratic_per_W"
ACCESSORY = "powertrain.accessory_power_W"
LOAD_A = "vehicle.road_load_A_N"
LOAD_B = "vehicle.road_load_B_N_per_mps"
LOAD_C = "vehicle.road_load_C_N_per_mps2"
#: What the vehicle+losses stage can free: the vehicle (physical or road-load form), the loss
#: polynomial and the accessory load (c0 and the accessories are one constant at every sample:
#: only one of them is a candidate, see :func:`loss_candidates`).
LOSS_KEYS = (MASS, DRAG, ROLLING, LOAD_A, LOAD_B, LOAD_C, LOSS_C0, LOSS_C1, LOSS_C2, ACCESSORY)
#: Bounds and log floors of the loss stage's parameters (added to the defaults).
DEFAULT_BOUNDS.update({
    LOAD_A: (0.0, 5000.0), LOAD_B: (-200.0, 200.0), LOAD_C: (0.0, 20.0),
    LOSS_C0: (0.0, 2.0e4), LOSS_C1: (0.0, 1.0), LOSS_C2: (0.0, 1.0e-3), ACCESSORY: (0.0, 2.0e4),
})  # fmt: skip
LOG_FLOOR.update({LOAD_A: 1e-2, LOAD_C: 1e-5, LOSS_C0: 1e-2, LOSS_C1: 1e-5, LOSS_C2: 1e-12,
                  ACCESSORY: 1e-2})  # fmt: skip
START_IF_ZERO.update({LOAD_A: 100.0, LOAD_C: 0.4, LOSS_C0: 300.0, LOSS_C1: 0.05, LOSS_C2: 1e-7,
                      ACCESSORY: 300.0})  # fmt: skip
#: Positive quantities of the loss stage (fitted as logarithms): B may be negative.
LOSS_POSITIVE = (MASS, DRAG, ROLLING, LOAD_A, LOAD_C, LOSS_C0, LOSS_C1, LOSS_C2, ACCESSORY)


def loss_form(params: Params) -> bool:
    """True when ``params`` describes its powertrain by the loss polynomial of issue 11.

    That is: a no-load loss, a linear or quadratic loss or an accessory load is set (the paper's
    constant efficiencies alone otherwise). The identification then fits the losses, not the
    efficiencies (:func:`fit_vehicle_losses`).
    """
    pt = params.powertrain
    return any(
        v != 0.0
        for v in (pt.loss_noload_W, pt.loss_linear, pt.loss_quadratic_per_W, pt.accessory_power_W)
    )


def loss_candidates(params: Params) -> list[str]:
    """The default free keys of the vehicle+losses stage for ``params``.

    The vehicle's form decides its keys (``C_D`` and ``mu``, or the coast-down ``A``, ``B``,
    ``C``); the mass, the linear and quadratic losses and one constant: the accessory load
    when it is set or the no-load loss is not, else the no-load loss (both act at every
    sample, so only their sum is identified).
    """
    veh, pt = params.vehicle, params.powertrain
    keys = [MASS] + ([LOAD_A, LOAD_B, LOAD_C] if veh.uses_road_load else [DRAG, ROLLING])
    keys += [LOSS_C1, LOSS_C2]
    keys.append(ACCESSORY if pt.accessory_power_W != 0.0 or pt.loss_noload_W == 0.0 else LOSS_C0)
    return keys


def _air_density(drives: Sequence[DriveArrays], params: Params) -> np.ndarray | None:
    """The air density of every sample as the engine takes it, or None for the constant."""
    from ..vehicle import drive_air_density_kg_m3

    veh = params.vehicle
    if not veh.air_density_from_ambient:
        return None
    parts = []
    for d, amb in zip(drives, ambient_series(drives, params), strict=True):
        elevation = d.meta.get("elevation_m") if d.meta else None
        if elevation is not None and len(elevation) != len(d):
            elevation = None
        parts.append(np.asarray(drive_air_density_kg_m3(veh, amb, elevation), dtype=float))
    return np.concatenate(parts)


def loss_model(drives: Sequence[DriveArrays], params: Params):
    """Pieces of the battery power of the vehicle+losses model, for fitting and checking.

    Returns a dict with the speed ``v``, the measured voltage ``u`` (``battery.voltage_V``
    where not measured), the auxiliary power ``aux`` and the force regressors: ``x_mass`` (the
    coefficient of ``M``: ``k a + g sin``), ``x_rolling`` (``g cos`` while moving, the
    coefficient of ``M mu``), ``x_drag`` (``A_f rho V|V|/2``, the coefficient of ``C_D``),
    ``x_a`` (1 while moving), ``x_b`` (``V``), ``x_c`` (``V|V| rho/rho_ref``).
    """
    from ..vehicle import rolling_temperature_factor

    veh = params.vehicle
    v, a = row_motion(drives, params)
    grade, _ = concat(drives, "grade")
    alpha = np.arctan(grade)
    rho = _air_density(drives, params)
    rho_arr = np.full_like(v, veh.air_density_kg_m3) if rho is None else rho
    moving = v > 0
    ambient = np.concatenate(ambient_series(drives, params))
    # the rolling resistance at the ambient, as the engine takes it (1 with the term off)
    cold = rolling_temperature_factor(veh, ambient)
    return {
        "v": v,
        "u": _voltage(drives, params),
        "aux": _aux_power(drives),
        "rho": rho,
        "ambient": ambient,
        "x_mass": veh.rotating_mass_factor * a + veh.gravity_m_s2 * np.sin(alpha),
        "x_rolling": np.where(moving, veh.gravity_m_s2 * np.cos(alpha) * cold, 0.0),
        "x_drag": 0.5 * veh.frontal_area_m2 * rho_arr * v * np.abs(v),
        "x_a": np.where(moving, 1.0 * cold, 0.0),
        "x_b": v,
        "x_c": v * np.abs(v) * (rho_arr / veh.air_density_kg_m3),
    }


def model_power_current(drives: Sequence[DriveArrays], params: Params) -> np.ndarray:
    """Current of the full model with the measured voltage: ``i_0 + P_batt/U`` [A].

    ``P_batt`` is the package's own NumPy twin of the engine's power
    (:func:`evtherm.vehicle.vehicle_force`, :func:`evtherm.powertrain.battery_power_W`) plus the
    accessory load and the measured auxiliary power: the reference the stage's fast model is
    checked against in the tests.
    """
    from ..powertrain import battery_power_W
    from ..vehicle import vehicle_force

    pieces = loss_model(drives, params)
    _, a = row_motion(drives, params)
    grade, _ = concat(drives, "grade")
    force = vehicle_force(
        params.vehicle, pieces["v"], a, grade, 0.0, pieces["rho"], pieces["ambient"]
    )
    pt = params.powertrain
    power = battery_power_W(force, pieces["v"], pt.efficiency_drive, pt.efficiency_regen,
                            pt.loss_noload_W, pt.loss_linear, pt.loss_quadratic_per_W)  # fmt: skip
    power = power + pt.accessory_power_W + pieces["aux"]
    return pt.aux_current_A + power / pieces["u"]


def fit_vehicle_losses(
    drives: Sequence[DriveArrays],
    params: Params,
    free: Sequence[str] | None = None,
    bounds: dict | None = None,
    max_nfev: int = 200,
    loss: str = "linear",
    f_scale_A: float = 1.0,
    observe_every_s: float | None = None,
    energy_weight: float = 0.0,
) -> StageResult:
    """Vehicle and powertrain losses together from measured current, voltage, speed and grade.

    Parameters
    ----------
    drives : sequence of DriveArrays
        Drives with ``current_A`` (and ``voltage_V``, ``grade``, ``aux_power_W``, ambient
        when measured).
    params : Params
        Base set (start values and imposed parameters); its vehicle's form (physical or
        road-load) decides which vehicle keys exist.
    free : sequence of str, optional
        Free keys among :data:`LOSS_KEYS` (default :func:`loss_candidates`).
    bounds : dict, optional
        ``{key: (lower, upper)}``.
    max_nfev, loss, f_scale_A : optional
        As in :func:`fit_vehicle_current`.
    observe_every_s : float, optional
        Compare model and measurement only at samples at least this far apart [s] (the model
        is pointwise, so this only thins the observations: the current residuals of road logs
        are correlated over seconds, so 10 Hz holds little more than 1 Hz, at 10x the cost).
        The metrics are of every sample. None: every sample.
    energy_weight : float, optional
        Weight of one extra residual per drive, ``w*sqrt(n_d)*(mean model current - mean
        measured current)`` over its observed samples (the drive's charge, hence its energy
        at the measured voltage); 0: none. The covariance is of the sample residuals alone.

    Returns
    -------
    StageResult
        Stage ``"vehicle+losses"``, fitted to the current [A].

    Notes
    -----
    ``i = i_0 + (P_w/eps + c0 + c1|P_w| + c2 P_w^2 + P_acc + P_aux)/U``, ``P_w = F V`` with
    ``F`` of the base set's form (Eq. 9 with the engine's air density, or the coast-down
    ``A + B V + C V|V| + k M a + M g sin``): the engine's battery power (issue 11 contract)
    with the measured voltage. Unlike the constant efficiencies, the loss polynomial
    separates the scale of the road load from the losses (driving costs ``(1 + c1) P_w``,
    braking returns ``(1 - c1)|P_w|``), so the mass is a candidate here.
    """
    require(drives, ["current_A"], "vehicle+losses")
    road = params.vehicle.uses_road_load
    allowed = [k for k in LOSS_KEYS if (k not in (DRAG, ROLLING) if road
                                        else k not in (LOAD_A, LOAD_B, LOAD_C))]  # fmt: skip
    free = [k for k in allowed if k in (loss_candidates(params) if free is None else free)]
    if not free:
        raise InputError("vehicle+losses stage: no free parameter")
    current_all, segments_all = concat(drives, "current_A")
    pieces_all = loss_model(drives, params)
    time_all, _ = concat(drives, "time_s")
    obs, segments = observation_rows(time_all, segments_all, observe_every_s)
    current = current_all[obs]
    pieces = {k: (None if x is None else x[obs]) for k, x in pieces_all.items()}
    v, u, aux = pieces["v"], pieces["u"], pieces["aux"]
    pt = params.powertrain
    base = {k: (params.get(k) if params.get(k) is not None else 0.0) for k in allowed}
    inv_d, inv_r = 1.0 / pt.efficiency_drive, 1.0 / pt.efficiency_regen
    lo, hi = bounds_for(free, bounds)
    start = [base[k] for k in free]
    x0, xlo, xhi, is_log = fit_coordinates(free, start, lo, hi, positive=LOSS_POSITIVE)
    scale = np.where(is_log, 1.0, np.maximum(np.abs(x0), 1e-3))

    def unpack(x):
        p = dict(base)
        p.update(zip(free, from_fit_coordinates(x, is_log), strict=True))
        return p

    def force_of(p):
        f = p[MASS] * pieces["x_mass"]
        if road:
            f = (
                f
                + p[LOAD_A] * pieces["x_a"]
                + p[LOAD_B] * pieces["x_b"]
                + p[LOAD_C] * pieces["x_c"]
            )
        else:
            f = f + p[MASS] * p[ROLLING] * pieces["x_rolling"] + p[DRAG] * pieces["x_drag"]
        return f

    def model(x):
        p = unpack(x)
        force = force_of(p)
        wheel = force * v
        power = (np.where(force > 0, inv_d, inv_r) * wheel + p[LOSS_C0] + p[LOSS_C1]
                 * np.abs(wheel) + p[LOSS_C2] * wheel * wheel + p[ACCESSORY] + aux)  # fmt: skip
        return p, force, wheel, pt.aux_current_A + power / u

    n_obs = current.size
    root_n = np.array([np.sqrt(sg.stop - sg.start) for sg in segments])

    def with_energy(rows):
        if not energy_weight:
            return rows
        means = np.array([np.mean(rows[sg], axis=0) for sg in segments])
        extra = energy_weight * (root_n[:, None] * means if rows.ndim == 2 else root_n * means)
        return np.concatenate([rows, extra])

    def residual(x):
        return with_energy(model(x)[-1] - current)

    def jacobian(x):
        return with_energy(sample_jacobian(x))

    def sample_jacobian(x):
        p, force, wheel, _ = model(x)
        # d i / d P_w, times V for d i / d F
        d_wheel = (np.where(force > 0, inv_d, inv_r) + p[LOSS_C1] * np.sign(wheel)
                   + 2.0 * p[LOSS_C2] * wheel) / u  # fmt: skip
        d_force = d_wheel * v
        cols = []
        for j, k in enumerate(free):
            if k == MASS:
                dfm = (
                    pieces["x_mass"]
                    if road
                    else pieces["x_mass"] + p[ROLLING] * pieces["x_rolling"]
                )
                col = d_force * dfm
            elif k == ROLLING:
                col = d_force * p[MASS] * pieces["x_rolling"]
            elif k == DRAG:
                col = d_force * pieces["x_drag"]
            elif k == LOAD_A:
                col = d_force * pieces["x_a"]
            elif k == LOAD_B:
                col = d_force * pieces["x_b"]
            elif k == LOAD_C:
                col = d_force * pieces["x_c"]
            elif k == LOSS_C1:
                col = np.abs(wheel) / u
            elif k == LOSS_C2:
                col = wheel * wheel / u
            else:  # c0, accessories
                col = 1.0 / u
            cols.append(col * p[k] if is_log[j] else col)
        return np.column_stack(cols)

    res = optimize.least_squares(
        residual, x0, jac=jacobian, bounds=(xlo, xhi), x_scale=scale, method="trf",
        max_nfev=max_nfev, loss=loss, f_scale=f_scale_A,
    )  # fmt: skip
    stderr, interval, corr, info, warns, at_bound = nonlinear_uncertainty(
        "vehicle+losses", free, res, sample_jacobian(res.x), res.fun[:n_obs], segments, is_log,
        xlo, xhi,
    )  # fmt: skip
    values = from_fit_coordinates(res.x, is_log)
    pieces = pieces_all  # the metrics on every sample
    v, u, aux = pieces["v"], pieces["u"], pieces["aux"]
    model_i = model(res.x)[-1]
    current, segments = current_all, segments_all
    metrics = channel_metrics(current, model_i) | {"channel": "current_A", "unit": "A"}
    metrics["per_drive"] = per_drive_metrics(segments, drives, current, model_i)
    metrics.update({k: info[k] for k in ("autocorrelation_factor", "condition")})
    metrics["observed_samples"] = int(obs.size)
    fixed = {k: base[k] for k in allowed if k not in free}
    return StageResult(
        "vehicle+losses", {k: float(x) for k, x in zip(free, values, strict=True)}, stderr,
        interval, corr, free, fixed, metrics, warns,
        {"iterations": int(res.nfev), "converged": bool(res.success), "message": res.message,
         "loss": loss, "log_coordinates": [k for k, f in zip(free, is_log, strict=True) if f],
         "at_bound": at_bound},
        _series(drives, segments, current, model_i),
    )  # fmt: skip


# --------------------------------------------------------------------------------------------
# Battery resistance and its temperature dependence from the voltage response (issue 11 terms)

R_BATT = "battery.resistance_ohm"
RESISTANCE_KEYS = (R_BATT, ACTIVATION)
#: A current step worth reading the resistance from [A] (between samples 1 s apart).
STEP_A = 30.0
#: Spacing of the samples whose differences are the steps [s].
STEP_EVERY_S = 1.0
#: Fewest steps a resistance fit needs.
MIN_STEPS = 20
DEFAULT_BOUNDS.update({R_BATT: (0.0, 10.0)})
LOG_FLOOR.update({R_BATT: 1e-6})
START_IF_ZERO.update({R_BATT: 0.05})


def current_steps(drives: Sequence[DriveArrays], every_s: float = STEP_EVERY_S,
                  step_A: float = STEP_A, params: Params | None = None) -> dict:  # fmt: skip
    """The current steps of every drive: samples ``every_s`` apart whose current changes by more
    than ``step_A``; the change of current and voltage and the temperature at the step.

    Over a step that short the open-circuit voltage does not move (the SOC changes by a
    hundredth of a per cent), so ``dV = -R(T) dI``: the pack resistance at the time scale of
    the step, the one the engine's terminal voltage ``U_oc - R(T) i`` uses. The SOC at the step
    is :func:`drive_soc_pct` (with ``params``; NaN without).
    """
    d_i, d_v, temp, soc, seg, start = [], [], [], [], [], 0
    for d in drives:
        obs, _ = observation_rows(d.time_s, [slice(0, len(d))], every_s)
        i, v = d.current_A[obs], d.voltage_V[obs]
        t = d.temperature_C[obs] if d.temperature_C is not None else np.full(obs.size, np.nan)
        q = drive_soc_pct(d, params)[obs] if params is not None else np.full(obs.size, np.nan)
        di, dv = np.diff(i), np.diff(v)
        keep = np.abs(di) > step_A
        d_i.append(di[keep])
        d_v.append(dv[keep])
        temp.append(0.5 * (t[:-1] + t[1:])[keep])
        soc.append(0.5 * (q[:-1] + q[1:])[keep])
        seg.append(slice(start, start + int(keep.sum())))
        start += int(keep.sum())
    return {"d_i": np.concatenate(d_i), "d_v": np.concatenate(d_v),
            "temperature_C": np.concatenate(temp), "soc_pct": np.concatenate(soc),
            "segments": seg}  # fmt: skip


def drive_soc_pct(d: DriveArrays, params: Params) -> np.ndarray:
    """A drive's SOC [%]: its logged channel, else counted from ``battery.soc_initial_pct``
    with its current as the engine's step does (row ``j``'s current held until ``t_{j+1}``,
    ``battery.capacity_Ah``)."""
    if d.soc_pct is not None:
        return np.asarray(d.soc_pct, dtype=float)
    per_As = 100.0 / (params.battery.capacity_Ah * 3600.0)
    drawn = np.concatenate([[0.0], np.cumsum(d.current_A[:-1] * np.diff(d.time_s))])
    return params.battery.soc_initial_pct - drawn * per_As


def soc_factor_at(params: Params | None, soc_pct) -> np.ndarray | float:
    """The resistance-SOC factor of ``params`` (``battery.resistance_soc_factor``, by its NumPy
    twin :func:`evtherm.battery.soc_resistance_factor`) at ``soc_pct``; 1 without a table."""
    if params is None or params.battery.resistance_soc()[0].size == 0:
        return 1.0
    from ..battery import soc_resistance_factor

    return soc_resistance_factor(soc_pct, *params.battery.resistance_soc())


def fit_resistance(
    drives: Sequence[DriveArrays],
    params: Params,
    free: Sequence[str] = RESISTANCE_KEYS,
    bounds: dict | None = None,
    max_nfev: int | None = None,
) -> StageResult:
    """The pack resistance at ``T_ref`` and its activation energy from current steps.

    Parameters
    ----------
    drives : sequence of DriveArrays
        Drives with ``current_A`` and ``voltage_V`` (and ``temperature_C`` for ``E_a``).
    params : Params
        Base set (start values, ``battery.reference_temperature_C``).
    free : sequence of str, optional
        Among ``battery.resistance_ohm`` (``R_ref``) and ``battery.activation_energy_J_mol``.
    bounds : dict, optional
        ``{key: (low, high)}`` replacing the default bounds.
    max_nfev : int, optional
        Evaluation budget of ``scipy.optimize.least_squares`` (its default when None); a fit
        that runs out of it warns ``resistance: did not converge``.

    Returns
    -------
    StageResult
        Stage ``"resistance"``, fitted to the voltage change over the steps [V].

    Notes
    -----
    ``dV_k = -R_ref exp(E_a/R_g (1/T_k - 1/T_ref)) f_SOC(SOC_k) dI_k`` (:func:`current_steps`),
    nonlinear least squares with ``R_ref`` in log space; the factor is the one the engine
    applies to both resistances (model notes, "Beyond the paper"), at the measured pack
    temperature and SOC (``f_SOC = 1`` without ``battery.resistance_soc_factor``; the table is
    taken as given).
    """
    require(drives, ["current_A", "voltage_V"], "resistance")
    free = [k for k in RESISTANCE_KEYS if k in free]
    if ACTIVATION in free:
        require(drives, ["temperature_C"], "resistance")
    if not free:
        raise InputError("resistance stage: no free parameter")
    steps = current_steps(drives, params=params)
    n = steps["d_i"].size
    if n < MIN_STEPS:
        raise InputError(
            f"resistance stage: only {n} current steps of more than {STEP_A:g} A within "
            f"{STEP_EVERY_S:g} s (needs {MIN_STEPS})"
        )
    d_i, d_v, temp = steps["d_i"], steps["d_v"], steps["temperature_C"]
    # the table of battery.resistance_soc_factor is given, not fitted: R_ref is the resistance
    # the engine scales by it
    soc_f = soc_factor_at(params, steps["soc_pct"])
    kelvin = temp + KELVIN_OFFSET
    inv_ref = 1.0 / (params.battery.reference_temperature_C + KELVIN_OFFSET)
    x_t = np.where(np.isfinite(kelvin), 1.0 / kelvin - inv_ref, 0.0)
    base = {
        R_BATT: params.battery.resistance_ohm,
        ACTIVATION: params.battery.activation_energy_J_mol,
    }
    lo, hi = bounds_for(free, bounds)
    x0, xlo, xhi, is_log = fit_coordinates(
        free, [base[k] for k in free], lo, hi, positive=(R_BATT,)
    )
    scale = np.where(is_log, 1.0, np.maximum(np.abs(x0), 1e3))

    def unpack(x):
        p = dict(base)
        p.update(zip(free, from_fit_coordinates(x, is_log), strict=True))
        return p

    def model(x):
        p = unpack(x)
        factor = np.exp(p[ACTIVATION] / GAS_CONSTANT * x_t) * soc_f
        return p, factor, -p[R_BATT] * factor * d_i

    def residual(x):
        return model(x)[-1] - d_v

    def jacobian(x):
        p, factor, dv = model(x)
        cols = []
        for j, k in enumerate(free):
            if k == R_BATT:
                col = -factor * d_i
                cols.append(col * p[k] if is_log[j] else col)
            else:
                cols.append(dv * x_t / GAS_CONSTANT)
        return np.column_stack(cols)

    res = optimize.least_squares(residual, x0, jac=jacobian, bounds=(xlo, xhi), x_scale=scale,
                                 method="trf", max_nfev=max_nfev)  # fmt: skip
    stderr, interval, corr, info, warns, at_bound = nonlinear_uncertainty(
        "resistance", free, res, jacobian(res.x), res.fun, steps["segments"], is_log, xlo, xhi
    )
    values = from_fit_coordinates(res.x, is_log)
    model_v = d_v + res.fun
    metrics = channel_metrics(d_v, model_v) | {"channel": "voltage step", "unit": "V"}
    metrics["per_drive"] = {
        d.name: channel_metrics(d_v[s], model_v[s])
        for d, s in zip(drives, steps["segments"], strict=True)
        if s.stop > s.start
    }
    metrics.update({k: info[k] for k in ("autocorrelation_factor", "condition")})
    metrics["steps"] = int(n)
    fixed = {k: base[k] for k in RESISTANCE_KEYS if k not in free}
    return StageResult(
        "resistance", {k: float(v) for k, v in zip(free, values, strict=True)}, stderr,
        interval, corr, free, fixed, metrics, warns,
        {"iterations": int(res.nfev), "converged": bool(res.success), "message": res.message,
         "at_bound": at_bound, "step_A": STEP_A, "step_every_s": STEP_EVERY_S},
        None,
    )  # fmt: skip

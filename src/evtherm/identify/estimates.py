"""Least-squares estimates with their uncertainty: the common core of every identification stage.

A stage returns a :class:`StageResult`: the estimated values of its free parameters, their
standard errors, 95 % intervals and correlation matrix, the fit metrics and warnings when the
parameters are not separately identifiable.

Uncertainty
-----------
The covariance is ``s^2 (J^T J)^-1`` with ``s^2 = RSS/(n - p)`` (Gauss-Newton at the optimum).
Residuals of measured drives are correlated in time (a 1 C quantised temperature stays on the
same step for minutes), so ``n`` overstates the independent information. Every stage therefore
inflates the covariance by the integrated autocorrelation time of its residuals,
``k = 1 + 2*sum_l rho_l`` (lags summed over Geyer's initial positive sequence), i.e.
it uses the effective sample size ``n/k``. For white residuals ``k`` is close to 1.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np
from scipy import stats

#: |correlation| above which two free parameters are reported as not separately identifiable.
CORRELATION_WARNING = 0.95
#: Relative singular value below which the Jacobian counts as rank-deficient.
RANK_TOLERANCE = 1e-8
#: Longest lag used for the autocorrelation correction, as a fraction of the samples.
MAX_LAG_FRACTION = 0.25


@dataclass
class StageResult:
    """The outcome of one identification stage.

    Attributes
    ----------
    stage : str
        ``"force"``, ``"current"``, ``"vehicle+current"``, ``"vehicle+losses"``,
        ``"thermal-linear"`` or ``"thermal"``.
    values : dict of str to float
        Estimated value of each free parameter key (``"vehicle.mass_kg"``...).
    stderr : dict of str to float
        Standard errors (NaN when not identifiable).
    interval95 : dict of str to tuple of float
        95 % confidence intervals.
    correlation : numpy.ndarray
        Correlation matrix of the free parameters, in the order of ``names``.
    names : list of str
        Free parameter keys, in the order of the correlation matrix.
    fixed : dict of str to float
        Imposed parameters of the stage and their values.
    metrics : dict
        ``rmse``, ``mae``, ``max_abs``, ``r2`` of the fitted channel, ``n_samples``, the
        ``autocorrelation_factor`` and ``per_drive`` metrics.
    warnings : list of str
        Non-identifiability, parameters at a bound, no convergence.
    info : dict
        Stage-specific extras (iterations, convergence, initial temperatures...).
    series : dict or None
        ``time_s``, ``measured``, ``model`` (concatenated over drives), ``segments`` (a slice
        per drive) and ``drives`` (names), for figures; not part of :meth:`to_dict`.
    """

    stage: str
    values: dict[str, float]
    stderr: dict[str, float]
    interval95: dict[str, tuple[float, float]]
    correlation: np.ndarray
    names: list[str]
    fixed: dict[str, float] = field(default_factory=dict)
    metrics: dict = field(default_factory=dict)
    warnings: list[str] = field(default_factory=list)
    info: dict = field(default_factory=dict)
    series: dict | None = field(default=None, repr=False)

    def to_dict(self) -> dict:
        """A JSON-ready dict of the stage."""
        return {
            "stage": self.stage,
            "parameters": {
                k: {
                    "value": self.values[k],
                    "stderr": self.stderr.get(k),
                    "interval95": list(self.interval95.get(k, (np.nan, np.nan))),
                }
                for k in self.names
            },
            "correlation": {
                "names": list(self.names),
                "matrix": np.asarray(self.correlation).tolist(),
            },
            "fixed": dict(self.fixed),
            "metrics": self.metrics,
            "warnings": list(self.warnings),
            "info": self.info,
        }


def autocorrelation_factor(residual: np.ndarray, segments: list[slice] | None = None) -> float:
    """Integrated autocorrelation time of residuals, ``1 + 2*sum rho_l`` [-], at least 1.

    Parameters
    ----------
    residual : numpy.ndarray
        Residuals in time order.
    segments : list of slice, optional
        Separate drives: the autocorrelation is pooled over them, never across a boundary.

    Returns
    -------
    float
        The factor by which the residuals' correlation inflates the variance of a mean; the
        sum runs over Geyer's initial positive sequence (pairs ``rho_2k + rho_2k+1`` summed
        while positive) of the pooled autocorrelation.
    """
    r = np.asarray(residual, dtype=float)
    if segments is None:
        segments = [slice(0, r.size)]
    pieces = [r[s] - r[s].mean() for s in segments if r[s].size > 2]
    if not pieces:
        return 1.0
    n_max = max(p.size for p in pieces)
    max_lag = max(1, int(MAX_LAG_FRACTION * n_max))
    nfft = 1 << int(np.ceil(np.log2(2 * n_max)))
    acov = np.zeros(max_lag + 1)
    count = np.zeros(max_lag + 1)
    for p in pieces:
        f = np.fft.rfft(p, nfft)
        c = np.fft.irfft(f * np.conj(f), nfft)[: max_lag + 1]
        lags = np.arange(max_lag + 1)
        valid = p.size - lags
        acov[: min(max_lag + 1, p.size)] += c[: min(max_lag + 1, p.size)]
        count += np.clip(valid, 0, None)
    with np.errstate(invalid="ignore", divide="ignore"):
        acov = np.where(count > 0, acov / np.maximum(count, 1), 0.0)
    if acov[0] <= 0:
        return 1.0
    rho = acov / acov[0]
    # Geyer's initial positive sequence: sum pairs rho_2k + rho_2k+1 while they are positive
    n_pairs = (rho.size - 1) // 2
    pairs = rho[0 : 2 * n_pairs : 2] + rho[1 : 2 * n_pairs + 1 : 2]
    negative = np.flatnonzero(pairs <= 0)
    m = int(negative[0]) if negative.size else n_pairs
    factor = -1.0 + 2.0 * float(np.sum(pairs[:m]))
    return max(1.0, factor)


def covariance(
    jacobian: np.ndarray,
    residual: np.ndarray,
    segments: list[slice] | None = None,
    correct_autocorrelation: bool = True,
) -> tuple[np.ndarray, dict]:
    """Parameter covariance at a least-squares optimum.

    Parameters
    ----------
    jacobian : numpy.ndarray
        ``d residual / d parameter``, shape (n, p), in the parameters' own units.
    residual : numpy.ndarray
        Residuals at the optimum, shape (n,).
    segments : list of slice, optional
        Drive boundaries for the autocorrelation correction.
    correct_autocorrelation : bool, optional
        Inflate by :func:`autocorrelation_factor` (default True).

    Returns
    -------
    cov : numpy.ndarray
        Covariance matrix (p, p); rows and columns of unidentifiable directions are NaN.
    info : dict
        ``rank``, ``condition``, ``sigma`` (residual standard deviation), ``dof``,
        ``autocorrelation_factor``.
    """
    J = np.asarray(jacobian, dtype=float)
    r = np.asarray(residual, dtype=float)
    n, p = J.shape
    if segments is None:
        segments = [slice(0, n)]
    dof = max(n - p, 1)
    sigma2 = float(r @ r) / dof
    factor = autocorrelation_factor(r, segments) if correct_autocorrelation else 1.0
    scale = np.sqrt(np.sum(J * J, axis=0))
    scale = np.where(scale > 0, scale, 1.0)
    Js = J / scale
    if n > 4 * p:
        # same singular values and right vectors as Js, at a fraction of the cost for tall J
        Js = np.linalg.qr(Js, mode="r")
    _, sv, vt = np.linalg.svd(Js, full_matrices=False)
    tol = RANK_TOLERANCE * (sv[0] if sv.size else 0.0)
    keep = sv > tol
    rank = int(np.sum(keep))
    inv = (vt[keep].T / sv[keep] ** 2) @ vt[keep]
    cov = inv / np.outer(scale, scale) * sigma2 * factor
    if rank < p:
        # directions in the null space have unbounded variance
        null = vt[~keep]
        touched = np.any(np.abs(null) > 1e-6, axis=0)
        cov[touched, :] = np.nan
        cov[:, touched] = np.nan
    condition = float(sv[0] / sv[-1]) if sv.size and sv[-1] > 0 else float("inf")
    return cov, {
        "rank": rank,
        "condition": condition,
        "sigma": float(np.sqrt(sigma2)),
        "dof": dof,
        "autocorrelation_factor": factor,
        "effective_samples": n / factor,
    }


def summarise_uncertainty(
    names: list[str], values: np.ndarray, cov: np.ndarray, dof: float, log: Sequence[bool] = ()
) -> tuple[dict, dict, np.ndarray]:
    """Standard errors, 95 % intervals (Student t) and the correlation matrix.

    Parameters
    ----------
    names : list of str
    values : numpy.ndarray
        The fitted coordinates: the parameter itself, or its logarithm where ``log`` is True.
    cov : numpy.ndarray
        Covariance of the fitted coordinates.
    dof : float
        Degrees of freedom of the Student t quantile.
    log : sequence of bool, optional
        Which coordinates are logarithms of a positive parameter. Their interval is computed
        in log space, ``exp(x -+ t*se_x)``, so it never reaches zero; their standard error is
        given for the parameter by the delta method, ``exp(x)*se_x``.

    Returns
    -------
    stderr, interval : dict
        Keyed by name, for the parameter (not its logarithm).
    corr : numpy.ndarray
        Correlation matrix of the fitted coordinates.
    """
    se = np.sqrt(np.clip(np.diag(cov), 0, None))
    se = np.where(np.isfinite(np.diag(cov)), se, np.nan)
    t95 = float(stats.t.ppf(0.975, max(dof, 1)))
    with np.errstate(invalid="ignore", divide="ignore"):
        corr = cov / np.outer(se, se)
    flags = list(log) + [False] * (len(names) - len(log))
    stderr, interval = {}, {}
    for k, x, s, is_log in zip(names, values, se, flags, strict=True):
        if is_log:
            with np.errstate(over="ignore"):  # an unresolved parameter: interval up to inf
                v = float(np.exp(x))
                stderr[k] = float(v * s)
                interval[k] = (float(np.exp(x - t95 * s)), float(np.exp(x + t95 * s)))
        else:
            stderr[k] = float(s)
            interval[k] = (float(x - t95 * s), float(x + t95 * s))
    return stderr, interval, corr


def identifiability_warnings(
    names: list[str], corr: np.ndarray, rank: int, stage: str
) -> list[str]:
    """Warnings for pairs with |correlation| > :data:`CORRELATION_WARNING` and rank deficiency."""
    out = []
    p = len(names)
    if rank < p:
        out.append(
            f"{stage}: the Jacobian is rank-deficient (rank {rank} of {p}): the free parameters "
            f"{', '.join(names)} are not all separately identifiable from these data; fix some "
            "of them (--free) or add data that excite them"
        )
    for a in range(p):
        for b in range(a + 1, p):
            c = corr[a, b]
            if np.isfinite(c) and abs(c) > CORRELATION_WARNING:
                out.append(
                    f"{stage}: {names[a]} and {names[b]} are not separately identifiable "
                    f"(correlation {c:+.3f}); their individual values are unreliable, fix one of "
                    "them to identify the other"
                )
    return out


def channel_metrics(measured: np.ndarray, model: np.ndarray) -> dict:
    """RMSE, mean absolute error, max |error|, bias and R^2 of a fitted channel."""
    m = np.asarray(measured, dtype=float)
    y = np.asarray(model, dtype=float)
    e = y - m
    ss_tot = float(np.sum((m - m.mean()) ** 2))
    return {
        "rmse": float(np.sqrt(np.mean(e * e))),
        "mae": float(np.mean(np.abs(e))),
        "max_abs": float(np.max(np.abs(e))),
        "bias": float(np.mean(e)),
        "r2": float(1.0 - np.sum(e * e) / ss_tot) if ss_tot > 0 else float("nan"),
        "n_samples": int(m.size),
    }

"""Voltage-SOC curves of the pack (seed paper Section 5), terminal voltage, power and SOC.

The simulation needs the pack open-circuit voltage ``U_oc`` as a function of the state of
charge (``../shared/docs/model-notes.md``, "Voltage-SOC curve"). Three curve types share one
interface, :class:`VoltageCurve`:

- :class:`ConstantVoltage`: ``U_oc = U`` (the paper's Eq. 7 with a constant ``U``);
- :class:`TableCurve`: measured or tabulated points, monotone cubic (PCHIP) interpolation;
- :class:`ScaledSOCCurve`: the scaled-SOC family of Ahmed, Raihan and Balasingam (2020), linear
  in its eight coefficients, fitted by least squares with :func:`fit_scaled_soc`.

Every curve takes SOC in percent (0 to 100), is vectorised, and serialises to a TOML table with
``to_dict`` (read back with :func:`curve_from_dict`). A fitted curve carries a
:class:`FitReport`.

The pack terminal voltage is ``U = U_oc(SOC) - R*i`` (current positive while discharging); the
power ``P = U*i`` then has a largest deliverable value ``U_oc**2/(4R)``
(:func:`max_deliverable_power_W`) and the current for a given power is the smaller root of a
quadratic (:func:`current_for_power_A`). The SOC follows Eq. 21 with the sign corrected
(:func:`state_of_charge_pct`).
"""

from __future__ import annotations

import math
from abc import ABC, abstractmethod
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any, ClassVar

import numpy as np

from .constants import GAS_CONSTANT_J_MOL_K, KELVIN_OFFSET
from .errors import DataError, ParameterError

__all__ = [
    "DEFAULT_EPSILON",
    "SCALED_SOC_TERMS",
    "ConstantVoltage",
    "FitReport",
    "ScaledSOCCurve",
    "TableCurve",
    "VoltageCurve",
    "current_for_power_A",
    "curve_from_dict",
    "fit_scaled_soc",
    "fit_table",
    "max_deliverable_power_W",
    "scaled_soc_basis",
    "state_of_charge_pct",
    "terminal_voltage_V",
]

#: Default end margin of the scaled SOC ``s = eps + (1 - 2*eps)*SOC`` (Ahmed et al. 2020).
DEFAULT_EPSILON = 0.175

#: The eight terms of the scaled-SOC curve, in coefficient order ``K0 .. K7``.
SCALED_SOC_TERMS: tuple[str, ...] = (
    "1",
    "1/s",
    "1/s^2",
    "1/s^3",
    "1/s^4",
    "s",
    "ln(s)",
    "ln(1-s)",
)

SOC_MIN_PCT = 0.0
SOC_MAX_PCT = 100.0
PCT_PER_UNIT = 100.0

#: Points of the grid on which a curve's monotonicity is checked.
MONOTONE_CHECK_POINTS = 2001
#: A curve is monotone when no step on the check grid falls by more than this [V].
MONOTONE_TOL_V = 1e-9


# --------------------------------------------------------------------------------------------
# Fit report
# --------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class FitReport:
    """The quality of a curve fitted to (SOC, voltage) samples.

    Attributes
    ----------
    rmse_V : float
        Root-mean-square residual (weighted when weights were given) [V].
    max_abs_V : float
        Largest absolute residual [V].
    n_samples : int
        Number of samples used.
    monotone : bool
        True when the fitted curve is non-decreasing in SOC over ``soc_range_pct``.
    soc_range_pct : tuple of float
        Lowest and highest SOC of the samples [%].
    method : str
        How the curve was obtained.
    constrained : bool
        True when the monotonicity constraint was active (the unconstrained least-squares fit was
        non-monotone where the data are monotone, and the curve was refitted under the
        constraint).
    data_monotone : bool or None
        The verdict of the test on the data (binned means non-decreasing within two standard
        errors), None when not tested.
    notes : tuple of str
        Anything the user should know about the fit.
    """

    rmse_V: float
    max_abs_V: float
    n_samples: int
    monotone: bool
    soc_range_pct: tuple[float, float]
    method: str = ""
    constrained: bool = False
    data_monotone: bool | None = None
    notes: tuple[str, ...] = field(default_factory=tuple)

    def to_dict(self) -> dict[str, Any]:
        """The report as a TOML-serialisable dict (``data_monotone`` left out when None)."""
        out: dict[str, Any] = {
            "rmse_V": float(self.rmse_V),
            "max_abs_V": float(self.max_abs_V),
            "n_samples": int(self.n_samples),
            "monotone": bool(self.monotone),
            "soc_range_pct": [float(self.soc_range_pct[0]), float(self.soc_range_pct[1])],
            "method": self.method,
            "constrained": bool(self.constrained),
            "notes": list(self.notes),
        }
        if self.data_monotone is not None:
            out["data_monotone"] = bool(self.data_monotone)
        return out


# --------------------------------------------------------------------------------------------
# Curves
# --------------------------------------------------------------------------------------------
class VoltageCurve(ABC):
    """Pack (or cell) open-circuit voltage as a function of the state of charge.

    Subclasses implement :meth:`open_circuit_V` and :meth:`to_dict`. SOC is in percent; inputs
    outside 0 to 100 % are clamped to the end values (the curve is extended flat), so that a
    simulation that runs past empty or full sees a finite voltage and says so itself.
    """

    #: The curve type, the ``type`` key of :meth:`to_dict`.
    kind: ClassVar[str] = ""
    #: Fit quality when the curve was fitted to data, otherwise None.
    fit_report: FitReport | None = None

    @abstractmethod
    def open_circuit_V(self, soc_pct: Any) -> np.ndarray:
        """Open-circuit voltage at ``soc_pct`` [V] (same shape; NaN in gives NaN out)."""

    @abstractmethod
    def to_dict(self) -> dict[str, Any]:
        """A TOML-serialisable dict ``{"type": kind, ...}`` that :func:`curve_from_dict` reads."""

    def table(self, n: int = 1001) -> tuple[np.ndarray, np.ndarray]:
        """The curve on a uniform SOC grid, for linear interpolation in a compiled kernel.

        Parameters
        ----------
        n : int, default 1001
            Number of grid points (at least 2), from 0 to 100 % inclusive.

        Returns
        -------
        soc_pct : ndarray
            ``linspace(0, 100, n)`` [%].
        voltage_V : ndarray
            Open-circuit voltage on that grid [V].
        """
        if isinstance(n, bool) or not isinstance(n, int | np.integer) or n < 2:
            raise ParameterError(f"table n = {n!r}: expected an integer >= 2")
        soc = np.linspace(SOC_MIN_PCT, SOC_MAX_PCT, int(n))
        return soc, np.asarray(self.open_circuit_V(soc), dtype=float)

    def is_monotone(
        self,
        soc_range_pct: tuple[float, float] = (SOC_MIN_PCT, SOC_MAX_PCT),
        n: int = MONOTONE_CHECK_POINTS,
        tol_V: float = MONOTONE_TOL_V,
    ) -> bool:
        """True when the curve is non-decreasing in SOC over ``soc_range_pct``.

        Checked on ``n`` uniformly spaced points: no step may fall by more than ``tol_V`` [V].
        """
        lo, hi = float(soc_range_pct[0]), float(soc_range_pct[1])
        if not (math.isfinite(lo) and math.isfinite(hi)) or hi < lo:
            raise ParameterError(
                f"soc_range_pct = {soc_range_pct!r}: expected two finite values, low <= high"
            )
        if hi == lo:
            return True
        u = np.asarray(self.open_circuit_V(np.linspace(lo, hi, int(n))), dtype=float)
        return bool(np.all(np.diff(u) >= -tol_V))

    def __repr__(self) -> str:
        return f"{type(self).__name__}({self.to_dict()!r})"


class ConstantVoltage(VoltageCurve):
    """A constant open-circuit voltage, ``U_oc(SOC) = voltage_V``.

    Parameters
    ----------
    voltage_V : float
        Pack voltage [V], finite and positive.

    Examples
    --------
    >>> ConstantVoltage(360.0).open_circuit_V([0.0, 50.0, 100.0])
    array([360., 360., 360.])
    """

    kind: ClassVar[str] = "constant"

    def __init__(self, voltage_V: float) -> None:
        self.voltage_V = _positive_number(voltage_V, "voltage_V")
        self.fit_report = None

    def open_circuit_V(self, soc_pct: Any) -> np.ndarray:
        soc = np.asarray(soc_pct, dtype=float)
        out = np.full(soc.shape, self.voltage_V)
        return out[()] if out.ndim == 0 else out

    def to_dict(self) -> dict[str, Any]:
        return {"type": self.kind, "voltage_V": float(self.voltage_V)}


class TableCurve(VoltageCurve):
    """Tabulated open-circuit voltage with monotone cubic interpolation.

    Parameters
    ----------
    soc_pct : array_like
        State of charge of the points [%], strictly increasing, finite, within 0 to 100.
    voltage_V : array_like
        Open-circuit voltage at those points [V], finite and positive.

    Notes
    -----
    Between points the curve is the piecewise cubic Hermite interpolant (PCHIP, Fritsch and
    Carlson 1980, :class:`scipy.interpolate.PchipInterpolator`): it passes through every point
    and is monotone wherever the points are, with no overshoot. Outside the table the curve is
    flat: SOC is clamped to ``[soc_pct[0], soc_pct[-1]]``.

    Examples
    --------
    >>> c = TableCurve([0, 50, 100], [300.0, 360.0, 400.0])
    >>> float(c.open_circuit_V(50.0)), float(c.open_circuit_V(120.0))
    (360.0, 400.0)
    """

    kind: ClassVar[str] = "table"

    def __init__(self, soc_pct: Any, voltage_V: Any) -> None:
        soc, volt = _validate_table(soc_pct, voltage_V, "soc_pct", "voltage_V")
        self.soc_pct = soc
        self.voltage_V = volt
        self._pchip = pchip_coefficients(soc, volt)
        self.fit_report = None

    def open_circuit_V(self, soc_pct: Any) -> np.ndarray:
        soc = np.clip(np.asarray(soc_pct, dtype=float), self.soc_pct[0], self.soc_pct[-1])
        out = np.asarray(pchip_evaluate(self.soc_pct, self._pchip, soc), dtype=float)
        return out[()] if out.ndim == 0 else out

    def slope_V_per_pct(self, soc_pct: Any) -> np.ndarray:
        """``dU_oc/dSOC`` of the interpolant [V/%] (zero outside the table)."""
        soc = np.asarray(soc_pct, dtype=float)
        inside = (soc >= self.soc_pct[0]) & (soc <= self.soc_pct[-1])
        clipped = np.clip(soc, *self.soc_pct[[0, -1]])
        d = np.where(inside, pchip_evaluate(self.soc_pct, self._pchip, clipped, derivative=1), 0.0)
        return d[()] if d.ndim == 0 else d

    def to_dict(self) -> dict[str, Any]:
        return {
            "type": self.kind,
            "soc_pct": [float(x) for x in self.soc_pct],
            "voltage_V": [float(x) for x in self.voltage_V],
        }


def pchip_coefficients(x: np.ndarray, y: np.ndarray) -> np.ndarray:
    """Piecewise-cubic coefficients (4, n - 1) of the PCHIP interpolant of ``(x, y)``.

    The interpolant of :class:`scipy.interpolate.PchipInterpolator` (Fritsch and Carlson 1980:
    slopes by the weighted harmonic mean of the secants, zero at a local extremum, the
    one-sided three-point end condition), written out in NumPy so that using a tabulated
    voltage curve does not import scipy.interpolate (about 0.7 s of CPU, twice the start-up
    budget of a whole ``evtherm simulate``; ``tests/test_battery.py`` holds the two equal).
    Interval ``i`` is ``y = ((c0*s + c1)*s + c2)*s + c3`` with ``s = x - x[i]``.
    """
    x = np.asarray(x, dtype=float)
    y = np.asarray(y, dtype=float)
    h = np.diff(x)
    m = np.diff(y) / h
    if x.size == 2:
        d = np.full(2, m[0])
    else:
        d = np.zeros_like(y)
        flat = (np.sign(m[1:]) != np.sign(m[:-1])) | (m[1:] == 0.0) | (m[:-1] == 0.0)
        w1 = 2.0 * h[1:] + h[:-1]
        w2 = h[1:] + 2.0 * h[:-1]
        with np.errstate(divide="ignore", invalid="ignore"):
            harmonic = (w1 / m[:-1] + w2 / m[1:]) / (w1 + w2)
            d[1:-1] = np.where(flat, 0.0, 1.0 / np.where(flat, 1.0, harmonic))
        d[0] = _pchip_end_slope(h[0], h[1], m[0], m[1])
        d[-1] = _pchip_end_slope(h[-1], h[-2], m[-1], m[-2])
    t = (d[:-1] + d[1:] - 2.0 * m) / h
    return np.array([t / h, (m - d[:-1]) / h - t, d[:-1], y[:-1]])


def _pchip_end_slope(h0: float, h1: float, m0: float, m1: float) -> float:
    d = ((2.0 * h0 + h1) * m0 - h0 * m1) / (h0 + h1)
    if np.sign(d) != np.sign(m0):
        return 0.0
    if np.sign(m0) != np.sign(m1) and abs(d) > 3.0 * abs(m0):
        return 3.0 * m0
    return float(d)


def pchip_evaluate(x: np.ndarray, coefficients: np.ndarray, at: Any, derivative: int = 0):
    """The piecewise cubic of :func:`pchip_coefficients` (or its first derivative) at ``at``.

    ``at`` must lie within ``[x[0], x[-1]]`` (callers clamp); the last point belongs to the
    last interval.
    """
    at = np.asarray(at, dtype=float)
    i = np.clip(np.searchsorted(x, at, side="right") - 1, 0, x.size - 2)
    s = at - x[i]
    c0, c1, c2, c3 = (coefficients[k][i] for k in range(4))
    if derivative:
        return (3.0 * c0 * s + 2.0 * c1) * s + c2
    return ((c0 * s + c1) * s + c2) * s + c3


def scaled_soc_basis(s: Any) -> np.ndarray:
    """The eight basis functions of the scaled-SOC curve at scaled SOC ``s``.

    Parameters
    ----------
    s : array_like
        Scaled state of charge, ``0 < s < 1`` [-].

    Returns
    -------
    ndarray
        Shape ``s.shape + (8,)``: ``[1, 1/s, 1/s^2, 1/s^3, 1/s^4, s, ln(s), ln(1-s)]``.
    """
    s = np.asarray(s, dtype=float)
    inv = 1.0 / s
    return np.stack(
        [np.ones_like(s), inv, inv**2, inv**3, inv**4, s, np.log(s), np.log1p(-s)], axis=-1
    )


def _scaled_soc_basis_derivative(s: np.ndarray) -> np.ndarray:
    """``d(basis)/ds``, shape ``s.shape + (8,)``."""
    inv = 1.0 / s
    return np.stack(
        [
            np.zeros_like(s),
            -(inv**2),
            -2.0 * inv**3,
            -3.0 * inv**4,
            -4.0 * inv**5,
            np.ones_like(s),
            inv,
            -1.0 / (1.0 - s),
        ],
        axis=-1,
    )


class ScaledSOCCurve(VoltageCurve):
    """The scaled-SOC open-circuit-voltage curve of Ahmed, Raihan and Balasingam (2020).

    Parameters
    ----------
    coefficients : sequence of 8 float
        ``K0 .. K7`` [V], in the order of :data:`SCALED_SOC_TERMS`.
    epsilon : float, default 0.175
        End margin ``eps`` of the scaled SOC, ``0 < eps < 0.5`` [-].

    Notes
    -----
    With ``x = SOC/100`` (0 to 1) and the scaled SOC

    .. math:: s = \\varepsilon + (1 - 2\\varepsilon)\\,x ,

    the open-circuit voltage is

    .. math::

        U_{oc}(s) = K_0 + \\frac{K_1}{s} + \\frac{K_2}{s^2} + \\frac{K_3}{s^3} + \\frac{K_4}{s^4}
                    + K_5\\,s + K_6\\ln s + K_7\\ln(1 - s) .

    This is the eight-term "combined+3" OCV model of Balasingam's group (Pattipati et al. 2014)
    evaluated on the scaled SOC of Ahmed et al. (2020); Plett's "combined" model (2004) is the
    subset ``K0, K1, K5, K6, K7`` on the unscaled SOC.
    The seed paper (Section 5) fits "using the scaling approach" of Ahmed et al. without printing
    the form; this form is the one ``../shared/docs/model-notes.md`` adopts. The scaling keeps
    ``s`` within ``[eps, 1 - eps]``, so every term is finite at 0 and 100 % SOC.

    SOC outside 0 to 100 % is clamped (the curve is flat beyond the ends).

    References
    ----------
    .. [1] M. S. Ahmed, S. A. Raihan, B. Balasingam, "A scaling approach for improved state of
       charge representation in rechargeable batteries", Applied Energy 267 (2020) 114880.
    .. [2] B. Pattipati, B. Balasingam, G. V. Avvari, K. R. Pattipati, Y. Bar-Shalom, "Open
       circuit voltage characterization of lithium-ion batteries", J. Power Sources 269 (2014)
       317-333.
    .. [3] G. L. Plett, "Extended Kalman filtering for battery management systems of LiPB-based
       HEV battery packs: Part 2. Modeling and identification", J. Power Sources 134 (2004)
       262-276.
    .. [4] ENCIT 2022-0077 (the seed paper), Section 5 and Figure 8a.

    Examples
    --------
    >>> c = ScaledSOCCurve([350.0, 0, 0, 0, 0, 60.0, 0, 0])
    >>> round(float(c.open_circuit_V(50.0)), 6)  # s = 0.5
    380.0
    """

    kind: ClassVar[str] = "scaled-soc"

    def __init__(self, coefficients: Sequence[float], epsilon: float = DEFAULT_EPSILON) -> None:
        self.epsilon = _validate_epsilon(epsilon, "epsilon")
        self.coefficients = _validate_coefficients(coefficients, "coefficients")
        self.fit_report = None

    def scaled_soc(self, soc_pct: Any) -> np.ndarray:
        """Scaled SOC ``s = eps + (1 - 2 eps) * clamp(SOC, 0, 100)/100`` [-]."""
        soc = np.clip(np.asarray(soc_pct, dtype=float), SOC_MIN_PCT, SOC_MAX_PCT)
        return self.epsilon + (1.0 - 2.0 * self.epsilon) * soc / PCT_PER_UNIT

    def open_circuit_V(self, soc_pct: Any) -> np.ndarray:
        out = scaled_soc_basis(self.scaled_soc(soc_pct)) @ self.coefficients
        out = np.asarray(out, dtype=float)
        return out[()] if out.ndim == 0 else out

    def slope_V_per_pct(self, soc_pct: Any) -> np.ndarray:
        """``dU_oc/dSOC`` [V/%] (analytic; zero outside 0 to 100 %)."""
        soc = np.asarray(soc_pct, dtype=float)
        ds_dpct = (1.0 - 2.0 * self.epsilon) / PCT_PER_UNIT
        d = _scaled_soc_basis_derivative(self.scaled_soc(soc)) @ self.coefficients * ds_dpct
        d = np.where((soc >= SOC_MIN_PCT) & (soc <= SOC_MAX_PCT), d, 0.0)
        return d[()] if d.ndim == 0 else d

    def to_dict(self) -> dict[str, Any]:
        return {
            "type": self.kind,
            "epsilon": float(self.epsilon),
            "coefficients": [float(k) for k in self.coefficients],
        }


# --------------------------------------------------------------------------------------------
# Reading a curve from a parameter table
# --------------------------------------------------------------------------------------------
_CURVE_KEYS: dict[str, tuple[set[str], set[str]]] = {
    # type: (required keys, optional keys), besides "type"
    ConstantVoltage.kind: ({"voltage_V"}, set()),
    TableCurve.kind: ({"soc_pct", "voltage_V"}, set()),
    ScaledSOCCurve.kind: ({"coefficients"}, {"epsilon"}),
}


def curve_from_dict(d: Mapping[str, Any], where: str = "battery.voltage_curve") -> VoltageCurve:
    """Build a voltage curve from a parameter table (the inverse of ``VoltageCurve.to_dict``).

    Parameters
    ----------
    d : mapping
        ``{"type": "constant", "voltage_V": U}``,
        ``{"type": "table", "soc_pct": [...], "voltage_V": [...]}`` or
        ``{"type": "scaled-soc", "coefficients": [K0, ..., K7], "epsilon": 0.175}``
        (``epsilon`` optional, default 0.175). Units: [%] and [V].
    where : str, default "battery.voltage_curve"
        The key of the table in the parameter file, used in error messages.

    Returns
    -------
    VoltageCurve

    Raises
    ------
    ParameterError
        On a missing, unknown or bad key or value; the message names the full key (and the
        list index for arrays), e.g. ``battery.voltage_curve.soc_pct[3]``.

    Examples
    --------
    >>> c = curve_from_dict({"type": "table", "soc_pct": [0, 100], "voltage_V": [300, 400]})
    >>> float(c.open_circuit_V(50))
    350.0
    """
    if not isinstance(d, Mapping):
        raise ParameterError(
            f"{where} = {d!r}: expected a table with a 'type' key "
            f"(one of {', '.join(map(repr, _CURVE_KEYS))})"
        )
    if "type" not in d:
        raise ParameterError(
            f"{where}.type: missing; expected one of {', '.join(map(repr, _CURVE_KEYS))}"
        )
    kind = d["type"]
    if not isinstance(kind, str) or kind not in _CURVE_KEYS:
        raise ParameterError(
            f"{where}.type = {kind!r}: unknown curve type; expected one of "
            f"{', '.join(map(repr, _CURVE_KEYS))}"
        )
    required, optional = _CURVE_KEYS[kind]
    for key in d:
        if key != "type" and key not in required | optional:
            allowed = ", ".join(sorted(required | optional))
            raise ParameterError(
                f"{where}.{key}: unknown key for a {kind!r} curve; expected {allowed}"
            )
    for key in sorted(required):
        if key not in d:
            raise ParameterError(f"{where}.{key}: missing (required for a {kind!r} curve)")

    if kind == ConstantVoltage.kind:
        return ConstantVoltage(_positive_number(d["voltage_V"], f"{where}.voltage_V"))
    if kind == TableCurve.kind:
        soc, volt = _validate_table(
            d["soc_pct"], d["voltage_V"], f"{where}.soc_pct", f"{where}.voltage_V"
        )
        return TableCurve(soc, volt)
    eps = _validate_epsilon(d.get("epsilon", DEFAULT_EPSILON), f"{where}.epsilon")
    coeffs = _validate_coefficients(d["coefficients"], f"{where}.coefficients")
    return ScaledSOCCurve(coeffs, epsilon=eps)


# --------------------------------------------------------------------------------------------
# Fitting
# --------------------------------------------------------------------------------------------
def fit_scaled_soc(
    soc_pct: Any,
    voltage_V: Any,
    epsilon: float = DEFAULT_EPSILON,
    terms: Iterable[int | str] | None = None,
    weights: Any = None,
) -> ScaledSOCCurve:
    """Fit a :class:`ScaledSOCCurve` to (SOC, voltage) samples by linear least squares.

    Parameters
    ----------
    soc_pct : array_like
        State of charge of the samples [%], within 0 to 100.
    voltage_V : array_like
        Voltage of the samples [V].
    epsilon : float, default 0.175
        End margin of the scaled SOC [-].
    terms : iterable of int or str, optional
        Terms to fit, as indices 0 to 7 or names ``"K0"`` to ``"K7"``; the other coefficients
        are zero. Default: all eight.
    weights : array_like, optional
        Non-negative weight of each sample (the residual sum is ``sum(w * r**2)``).

    Returns
    -------
    ScaledSOCCurve
        With ``fit_report`` filled in.

    Raises
    ------
    DataError
        Samples that are not finite, have SOC outside 0 to 100, or are too few for the terms.
    ParameterError
        A bad ``epsilon`` or ``terms``.

    Notes
    -----
    The curve is linear in ``K``, so the fit is ``min ||W^(1/2) (A K - U)||`` with ``A`` the
    basis of :func:`scaled_soc_basis` at the scaled SOC of the samples; it is solved by
    :func:`numpy.linalg.lstsq` (SVD) on unit-norm columns, because the columns ``1/s^k`` and
    ``ln s`` are nearly collinear.

    The fit is then checked for monotonicity over the samples' SOC range. If it falls
    somewhere while the data do not (binned means of the samples, sorted by SOC, are
    non-decreasing within two standard errors), the curve is refitted with the constraint
    that ``U`` does not fall between neighbouring points of a grid of 2001 points over that
    range (the grid on which monotonicity is checked): least squares with linear inequality
    constraints, solved exactly through non-negative least squares (Lawson and Hanson 1974,
    :func:`scipy.optimize.nnls`; SLSQP as fallback), and the report says so
    (``constrained=True``). If the data themselves fall, no constraint is imposed and the report
    says ``monotone=False``.

    References
    ----------
    .. [1] M. S. Ahmed, S. A. Raihan, B. Balasingam, "A scaling approach for improved state of
       charge representation in rechargeable batteries", Applied Energy 267 (2020) 114880.
    .. [2] C. L. Lawson, R. J. Hanson, "Solving Least Squares Problems", Prentice-Hall (1974),
       Ch. 23 (least squares with linear inequality constraints).

    Examples
    --------
    >>> soc = np.linspace(0, 100, 101)
    >>> truth = ScaledSOCCurve([3.2, 0.01, 0, 0, 0, 1.0, 0.1, -0.05])
    >>> fitted = fit_scaled_soc(soc, truth.open_circuit_V(soc))
    >>> fitted.fit_report.rmse_V < 1e-9
    True
    """
    eps = _validate_epsilon(epsilon, "epsilon")
    idx = _validate_terms(terms)
    soc, volt, w = _validate_samples(soc_pct, voltage_V, weights)
    if soc.size <= len(idx):
        raise DataError(
            f"fit_scaled_soc: {soc.size} samples for {len(idx)} terms; need more samples than terms"
        )
    s = eps + (1.0 - 2.0 * eps) * soc / PCT_PER_UNIT
    basis = scaled_soc_basis(s)[:, idx]
    sw = np.sqrt(w)
    a = basis * sw[:, None]
    b = volt * sw
    norms = np.linalg.norm(a, axis=0)
    norms[norms == 0.0] = 1.0
    z, *_ = np.linalg.lstsq(a / norms, b, rcond=None)
    coeffs = np.zeros(len(SCALED_SOC_TERMS))
    coeffs[idx] = z / norms
    curve = ScaledSOCCurve(coeffs, epsilon=eps)

    lo, hi = float(soc.min()), float(soc.max())
    notes: list[str] = []
    constrained = False
    monotone = curve.is_monotone((lo, hi))
    data_monotone = _data_look_monotone(soc, volt, w)
    if not monotone and data_monotone:
        # U non-decreasing between neighbouring points of the check grid of ``is_monotone``
        grid = np.linspace(lo, hi, MONOTONE_CHECK_POINTS)
        s_grid = eps + (1.0 - 2.0 * eps) * grid / PCT_PER_UNIT
        g = np.diff(scaled_soc_basis(s_grid)[:, idx] / norms, axis=0)
        g /= np.maximum(np.linalg.norm(g, axis=1, keepdims=True), np.finfo(float).tiny)
        z_c = _monotone_lsq(a / norms, b, g, z)
        coeffs_c = np.zeros(len(SCALED_SOC_TERMS))
        coeffs_c[idx] = z_c / norms
        curve = ScaledSOCCurve(coeffs_c, epsilon=eps)
        constrained = True
        monotone = curve.is_monotone((lo, hi))
        notes.append(
            "the unconstrained least-squares fit was non-monotone over the data's SOC range "
            "although the data are monotone; refitted with U non-decreasing imposed on "
            f"{MONOTONE_CHECK_POINTS} points (constrained least squares)"
        )
        if not monotone:
            notes.append("the constrained refit is still not monotone on the check grid")
    elif not monotone:
        notes.append("the data are not monotone in SOC; no monotonicity constraint imposed")

    resid = volt - curve.open_circuit_V(soc)
    curve.fit_report = FitReport(
        rmse_V=float(np.sqrt(np.sum(w * resid**2) / np.sum(w))),
        max_abs_V=float(np.max(np.abs(resid))),
        n_samples=int(soc.size),
        monotone=bool(monotone),
        soc_range_pct=(lo, hi),
        method=(
            f"scaled-SOC least squares, epsilon={eps:g}, terms "
            + ",".join(f"K{i}" for i in idx)
            + (", monotone-constrained" if constrained else "")
        ),
        constrained=constrained,
        data_monotone=bool(data_monotone),
        notes=tuple(notes),
    )
    return curve


def fit_table(
    soc_pct: Any,
    voltage_V: Any,
    n_knots: int = 21,
    weights: Any = None,
    monotone: bool = True,
) -> TableCurve:
    """Fit a :class:`TableCurve` to (SOC, voltage) samples: binned local fits, then isotonic.

    Parameters
    ----------
    soc_pct : array_like
        State of charge of the samples [%], within 0 to 100.
    voltage_V : array_like
        Voltage of the samples [V].
    n_knots : int, default 21
        Number of table points, uniformly spaced over the samples' SOC range (21 over 0 to 100 %
        gives a point every 5 %).
    weights : array_like, optional
        Non-negative weight of each sample.
    monotone : bool, default True
        Make the table non-decreasing by weighted isotonic regression (pool adjacent
        violators) of the knot values.

    Returns
    -------
    TableCurve
        With ``fit_report`` filled in.

    Notes
    -----
    Knot ``k`` at ``x_k`` takes the samples with ``|SOC - x_k| <= h/2`` (``h`` the knot
    spacing; half bins at the ends). Its value is the weighted least-squares line through those
    samples evaluated at ``x_k`` (the binned mean when the bin has fewer than three distinct
    SOC values), which removes the first-order bias a plain mean has at the end knots and on a
    sloping curve. Knots with no samples are left out. The knot values are then made monotone
    by isotonic regression weighted with the bin weights, and the table is interpolated with
    PCHIP (:class:`TableCurve`).
    """
    if isinstance(n_knots, bool) or not isinstance(n_knots, int | np.integer) or n_knots < 2:
        raise ParameterError(f"n_knots = {n_knots!r}: expected an integer >= 2")
    soc, volt, w = _validate_samples(soc_pct, voltage_V, weights)
    lo, hi = float(soc.min()), float(soc.max())
    if hi <= lo:
        raise DataError("fit_table: all samples have the same SOC; cannot build a table")
    knots = np.linspace(lo, hi, int(n_knots))
    half = 0.5 * (hi - lo) / (int(n_knots) - 1)
    kx: list[float] = []
    kv: list[float] = []
    kw: list[float] = []
    for x in knots:
        m = np.abs(soc - x) <= half * (1.0 + 1e-12)
        m &= w > 0
        if not np.any(m):
            continue
        xs, vs, ws = soc[m], volt[m], w[m]
        if np.unique(xs).size >= 3:
            sw = np.sqrt(ws)
            a = np.column_stack([np.ones_like(xs), xs - x]) * sw[:, None]
            coef, *_ = np.linalg.lstsq(a, vs * sw, rcond=None)
            val = float(coef[0])
        else:
            val = float(np.sum(ws * vs) / np.sum(ws))
        kx.append(float(x))
        kv.append(val)
        kw.append(float(np.sum(ws)))
    if len(kx) < 2:
        raise DataError("fit_table: fewer than two knots have samples; use fewer knots")
    values = np.asarray(kv)
    notes: list[str] = []
    if len(kx) < len(knots):
        notes.append(f"{len(knots) - len(kx)} knot(s) without samples left out")
    n_changed = 0
    if monotone:
        iso = _isotonic_increasing(values, np.asarray(kw))
        n_changed = int(np.sum(np.abs(iso - values) > 0))
        if n_changed:
            notes.append(f"isotonic regression adjusted {n_changed} knot value(s)")
        values = iso
    curve = TableCurve(np.asarray(kx), values)
    resid = volt - curve.open_circuit_V(soc)
    curve.fit_report = FitReport(
        rmse_V=float(np.sqrt(np.sum(w * resid**2) / np.sum(w))),
        max_abs_V=float(np.max(np.abs(resid))),
        n_samples=int(soc.size),
        monotone=curve.is_monotone((lo, hi)),
        soc_range_pct=(lo, hi),
        method=f"binned local-linear table, {len(kx)} knots"
        + (", isotonic" if monotone else "")
        + ", PCHIP",
        constrained=n_changed > 0,
        data_monotone=bool(_data_look_monotone(soc, volt, w)),
        notes=tuple(notes),
    )
    return curve


# --------------------------------------------------------------------------------------------
# Terminal voltage, power, SOC
# --------------------------------------------------------------------------------------------
def terminal_voltage_V(
    curve: VoltageCurve, soc_pct: Any, current_A: Any, resistance_ohm: Any
) -> np.ndarray:
    """Terminal voltage of the pack, ``U = U_oc(SOC) - R*i``.

    Parameters
    ----------
    curve : VoltageCurve
        Open-circuit voltage curve of the pack.
    soc_pct : array_like
        State of charge [%].
    current_A : array_like
        Pack current [A], positive while discharging.
    resistance_ohm : array_like
        Pack resistance [ohm], non-negative.

    Returns
    -------
    ndarray
        Terminal voltage [V] (broadcast shape of the inputs).

    Notes
    -----
    The resistance-drop extension of the seed paper's Eq. 7 stated in
    ``../shared/docs/model-notes.md`` ("Voltage-SOC curve"); with ``R = 0`` it is the paper's
    ``U = U(SOC)`` of Section 5.

    Examples
    --------
    >>> float(terminal_voltage_V(ConstantVoltage(360.0), 50.0, 100.0, 0.1))
    350.0
    """
    r = _non_negative_array(resistance_ohm, "resistance_ohm")
    out = np.asarray(curve.open_circuit_V(soc_pct), dtype=float) - r * np.asarray(
        current_A, dtype=float
    )
    return out[()] if np.ndim(out) == 0 else out


def max_deliverable_power_W(u_oc_V: Any, resistance_ohm: Any) -> np.ndarray:
    """Largest power a source ``U_oc`` behind ``R`` can deliver, ``U_oc**2 / (4 R)``.

    Parameters
    ----------
    u_oc_V : array_like
        Open-circuit voltage [V].
    resistance_ohm : array_like
        Resistance [ohm], non-negative.

    Returns
    -------
    ndarray
        Maximum power [W]; ``inf`` where ``R = 0``.

    Notes
    -----
    ``P = (U_oc - R i) i`` is largest at ``i = U_oc/(2R)``; above that power the quadratic of
    :func:`current_for_power_A` has no real root (``../shared/docs/model-notes.md``,
    "Voltage-SOC curve").

    Examples
    --------
    >>> float(max_deliverable_power_W(360.0, 0.1))
    324000.0
    """
    r = _non_negative_array(resistance_ohm, "resistance_ohm")
    u = np.asarray(u_oc_V, dtype=float)
    with np.errstate(divide="ignore", invalid="ignore"):
        out = np.where(r > 0.0, u * u / (4.0 * r), np.inf)
    out = np.asarray(out, dtype=float)
    return out[()] if out.ndim == 0 else out


def current_for_power_A(power_W: Any, u_oc_V: Any, resistance_ohm: Any) -> np.ndarray:
    """Pack current that delivers terminal power ``P`` from ``U_oc`` behind ``R``.

    Parameters
    ----------
    power_W : array_like
        Terminal power ``U*i`` [W], positive while discharging (negative: charging).
    u_oc_V : array_like
        Open-circuit voltage [V], positive.
    resistance_ohm : array_like
        Resistance [ohm], non-negative.

    Returns
    -------
    ndarray
        Current [A] (positive while discharging); NaN where ``P > U_oc**2/(4R)`` (no real
        root: the demand cannot be delivered).

    Notes
    -----
    ``P = (U_oc - R i) i`` is the quadratic ``R i^2 - U_oc i + P = 0``. Its physical root, the
    one of smaller magnitude (the other lies beyond the power maximum at ``i = U_oc/(2R)``), is

    .. math:: i = \\frac{2P}{U_{oc} + \\sqrt{U_{oc}^2 - 4RP}} ,

    the rationalised form of ``(U_oc - sqrt(U_oc^2 - 4RP))/(2R)``. It does not cancel when
    ``4RP << U_oc^2`` and gives exactly ``P/U_oc`` at ``R = 0`` (the seed paper's Eq. 11 with
    ``U = U_oc``). Feasibility is decided with :func:`max_deliverable_power_W`, so the NaNs are
    exactly where ``P`` exceeds it.

    Examples
    --------
    >>> float(current_for_power_A(36000.0, 360.0, 0.0))
    100.0
    >>> bool(np.isnan(current_for_power_A(400000.0, 360.0, 0.1)))
    True
    """
    r = _non_negative_array(resistance_ohm, "resistance_ohm")
    p = np.asarray(power_W, dtype=float)
    u = np.asarray(u_oc_V, dtype=float)
    feasible = p <= max_deliverable_power_W(u, r)
    disc = np.where(feasible, np.maximum(u * u - 4.0 * r * p, 0.0), np.nan)
    with np.errstate(invalid="ignore", divide="ignore"):
        out = np.where(feasible, 2.0 * p / (u + np.sqrt(disc)), np.nan)
    out = np.asarray(out, dtype=float)
    return out[()] if out.ndim == 0 else out


def state_of_charge_pct(soc0_pct: Any, charge_Ah: Any, capacity_Ah: Any) -> np.ndarray:
    """State of charge after a charge throughput, ``SOC = SOC_0 - 100 Ah / Ah_cap``.

    Parameters
    ----------
    soc0_pct : array_like
        Initial state of charge [%].
    charge_Ah : array_like
        Charge drawn since the start [Ah], positive while discharging (Eq. 18).
    capacity_Ah : array_like
        Capacity ``Ah_cap`` [Ah], positive.

    Returns
    -------
    ndarray
        State of charge [%]; not clamped (below 0 or above 100 is the caller's to flag).

    Notes
    -----
    The seed paper's Eq. 21 prints ``SOC_j = SOC_0 + 100 Ah_j/Ah_cap``, which raises the SOC
    while discharging; with discharge positive the sign is minus
    (``../shared/docs/model-notes.md``, "Consumption, range, SOC").

    Examples
    --------
    >>> float(state_of_charge_pct(97.0, 28.0, 56.0))
    47.0
    """
    cap = np.asarray(capacity_Ah, dtype=float)
    if not np.all(np.isfinite(cap)) or np.any(cap <= 0.0):
        raise ParameterError(f"capacity_Ah = {_show(capacity_Ah)}: expected a finite value > 0")
    out = np.asarray(soc0_pct, dtype=float) - PCT_PER_UNIT * np.asarray(charge_Ah, float) / cap
    return out[()] if out.ndim == 0 else out


# --------------------------------------------------------------------------------------------
# Helpers
# --------------------------------------------------------------------------------------------
def _show(x: Any) -> str:
    """``repr`` of a value for a message, NumPy scalars shown as plain Python numbers."""
    if isinstance(x, np.generic):
        x = x.item()
    if isinstance(x, float) and len(repr(x)) > 12:
        return f"{x:.6g}"  # 6 digits: a message, not 17 (or 300) of them
    return repr(x) if len(repr(x)) <= 40 else repr(x)[:37] + "..."


def _is_number(x: Any) -> bool:
    return isinstance(x, int | float | np.integer | np.floating) and not isinstance(
        x, bool | np.bool_
    )


def _positive_number(x: Any, name: str) -> float:
    if not _is_number(x) or not math.isfinite(float(x)) or float(x) <= 0.0:
        raise ParameterError(f"{name} = {_show(x)}: expected a finite number > 0 [V]")
    return float(x)


def _check_soc_axis(soc: np.ndarray, name: str) -> None:
    """An SOC axis of a table (``name`` in the messages): within 0..100 %, strictly increasing."""
    out = np.flatnonzero((soc < SOC_MIN_PCT) | (soc > SOC_MAX_PCT))
    if out.size:
        i = out[0]
        raise ParameterError(f"{name}[{i}] = {_show(soc[i])}: expected an SOC within 0..100 [%]")
    dec = np.flatnonzero(np.diff(soc) <= 0.0)
    if dec.size:
        i = dec[0] + 1
        raise ParameterError(
            f"{name}[{i}] = {_show(soc[i])} is not greater than {name}[{i - 1}] = "
            f"{_show(soc[i - 1])}: expected strictly increasing SOC"
        )


def _number_array(x: Any, name: str) -> np.ndarray:
    """A 1-D float array from a list or array, naming the first bad entry."""
    if isinstance(x, str | bytes | Mapping) or _is_number(x):
        raise ParameterError(f"{name} = {x!r}: expected a list of numbers")
    if isinstance(x, np.ndarray):
        if x.ndim != 1:
            raise ParameterError(f"{name}: expected a 1-D list, got shape {x.shape}")
        if not np.issubdtype(x.dtype, np.number) or np.issubdtype(x.dtype, np.bool_):
            raise ParameterError(f"{name}: expected numbers, got dtype {x.dtype}")
        arr = x.astype(float)
    else:
        try:
            items = list(x)
        except TypeError:
            raise ParameterError(f"{name} = {x!r}: expected a list of numbers") from None
        for i, item in enumerate(items):
            if not _is_number(item):
                raise ParameterError(f"{name}[{i}] = {_show(item)}: expected a number")
        arr = np.asarray(items, dtype=float)
    bad = np.flatnonzero(~np.isfinite(arr))
    if bad.size:
        raise ParameterError(f"{name}[{bad[0]}] = {_show(arr[bad[0]])}: expected a finite number")
    return arr


def _validate_table(soc_pct: Any, voltage_V: Any, soc_name: str, v_name: str):
    soc = _number_array(soc_pct, soc_name)
    volt = _number_array(voltage_V, v_name)
    if soc.size != volt.size:
        raise ParameterError(
            f"{soc_name} has {soc.size} entries and {v_name} has {volt.size}: expected the same "
            "number"
        )
    if soc.size < 2:
        raise ParameterError(f"{soc_name}: {soc.size} entries; expected at least 2")
    _check_soc_axis(soc, soc_name)
    nonpos = np.flatnonzero(volt <= 0.0)
    if nonpos.size:
        i = nonpos[0]
        raise ParameterError(f"{v_name}[{i}] = {_show(volt[i])}: expected a voltage > 0 [V]")
    soc.setflags(write=False)
    volt.setflags(write=False)
    return soc, volt


def _validate_epsilon(eps: Any, name: str) -> float:
    if not _is_number(eps) or not (0.0 < float(eps) < 0.5):
        raise ParameterError(f"{name} = {_show(eps)}: expected a number with 0 < epsilon < 0.5")
    return float(eps)


def _validate_coefficients(coefficients: Any, name: str) -> np.ndarray:
    k = _number_array(coefficients, name)
    if k.size != len(SCALED_SOC_TERMS):
        raise ParameterError(
            f"{name}: {k.size} entries; expected {len(SCALED_SOC_TERMS)} (K0..K7 for the terms "
            f"{', '.join(SCALED_SOC_TERMS)})"
        )
    k.setflags(write=False)
    return k


def _validate_terms(terms: Iterable[int | str] | None) -> list[int]:
    n = len(SCALED_SOC_TERMS)
    if terms is None:
        return list(range(n))
    if isinstance(terms, str | bytes):
        terms = [terms]
    idx: list[int] = []
    for t in terms:
        if isinstance(t, str) and t.upper().startswith("K") and t[1:].isdigit():
            i = int(t[1:])
        elif isinstance(t, int | np.integer) and not isinstance(t, bool):
            i = int(t)
        else:
            raise ParameterError(f"terms: {t!r} is not a term; expected 0..7 or 'K0'..'K7'")
        if not 0 <= i < n:
            raise ParameterError(f"terms: {t!r} is out of range; expected 0..7 or 'K0'..'K7'")
        if i in idx:
            raise ParameterError(f"terms: {t!r} given twice")
        idx.append(i)
    if not idx:
        raise ParameterError("terms: empty; expected at least one of 'K0'..'K7'")
    return sorted(idx)


def _validate_samples(soc_pct: Any, voltage_V: Any, weights: Any):
    soc = np.asarray(soc_pct, dtype=float).ravel()
    volt = np.asarray(voltage_V, dtype=float).ravel()
    if soc.size != volt.size:
        raise DataError(
            f"soc_pct has {soc.size} samples and voltage_V has {volt.size}: expected the same "
            "number"
        )
    if soc.size < 2:
        raise DataError(f"{soc.size} samples: expected at least 2")
    for name, arr in (("soc_pct", soc), ("voltage_V", volt)):
        bad = np.flatnonzero(~np.isfinite(arr))
        if bad.size:
            raise DataError(f"{name}[{bad[0]}] = {_show(arr[bad[0]])}: expected a finite value")
    out = np.flatnonzero((soc < SOC_MIN_PCT) | (soc > SOC_MAX_PCT))
    if out.size:
        raise DataError(f"soc_pct[{out[0]}] = {_show(soc[out[0]])}: expected 0..100 [%]")
    if weights is None:
        w = np.ones_like(soc)
    else:
        w = np.asarray(weights, dtype=float).ravel()
        if w.size != soc.size:
            raise DataError(f"weights has {w.size} entries; expected {soc.size}")
        bad = np.flatnonzero(~np.isfinite(w) | (w < 0.0))
        if bad.size:
            raise DataError(f"weights[{bad[0]}] = {_show(w[bad[0]])}: expected a finite value >= 0")
        if not np.any(w > 0.0):
            raise DataError("weights: all zero")
    return soc, volt, w


def _data_look_monotone(soc: np.ndarray, volt: np.ndarray, w: np.ndarray) -> bool:
    """True when binned means of the samples (sorted by SOC) do not fall beyond the noise.

    The samples are split into up to 20 bins of equal count (at least 5 samples each); a fall
    between neighbouring bin means larger than twice their combined standard error (from the
    residuals of a straight line in each bin) makes the data non-monotone.
    """
    keep = w > 0
    order = np.argsort(soc[keep], kind="stable")
    x, y = soc[keep][order], volt[keep][order]
    n_bins = int(min(20, x.size // 5))
    if n_bins < 2:
        return bool(np.all(np.diff(y) >= 0.0))
    means, ses = [], []
    for xb, yb in zip(np.array_split(x, n_bins), np.array_split(y, n_bins), strict=True):
        means.append(float(np.mean(yb)))
        if np.unique(xb).size >= 3:
            a = np.column_stack([np.ones_like(xb), xb - xb.mean()])
            coef, *_ = np.linalg.lstsq(a, yb, rcond=None)
            r = yb - a @ coef
            dof = max(yb.size - 2, 1)
        else:
            r = yb - yb.mean()
            dof = max(yb.size - 1, 1)
        ses.append(float(np.sqrt(np.sum(r**2) / dof / yb.size)))
    m, se = np.asarray(means), np.asarray(ses)
    tol = 2.0 * np.sqrt(se[1:] ** 2 + se[:-1] ** 2)
    return bool(np.all(np.diff(m) >= -tol))


def _monotone_lsq(a: np.ndarray, b: np.ndarray, g: np.ndarray, z0: np.ndarray) -> np.ndarray:
    """``min ||a z - b||^2`` subject to ``g z >= 0``.

    Least squares with linear inequality constraints (LSI), reduced to least distance
    programming and solved by non-negative least squares (Lawson and Hanson 1974, Ch. 23):
    exact, and much faster than a general-purpose solver. SLSQP from ``z0`` is the fallback
    should the reduction fail numerically.
    """
    u, sv, vt = np.linalg.svd(a, full_matrices=False)
    keep = sv > sv[0] * 1e-13
    u, sv, vt = u[:, keep], sv[keep], vt[keep]
    ub = u.T @ b
    e = (g @ vt.T) / sv  # constraints on y = S V^T z - U^T b: e y >= -e ub
    f = -e @ ub
    m = np.vstack([e.T, f[None, :]])
    d = np.zeros(m.shape[0])
    d[-1] = 1.0
    from scipy.optimize import minimize, nnls

    try:
        x, _ = nnls(m, d, maxiter=50 * m.shape[1])
        r = m @ x - d
        if abs(r[-1]) > 1e-12:
            y = -r[:-1] / r[-1]
            return vt.T @ ((y + ub) / sv)
    except RuntimeError:
        pass
    scale = max(float(np.dot(b, b)), np.finfo(float).tiny)
    res = minimize(
        lambda z: float((a @ z - b) @ (a @ z - b)) / scale,
        z0,
        jac=lambda z: 2.0 * (a.T @ (a @ z - b)) / scale,
        method="SLSQP",
        constraints=[{"type": "ineq", "fun": lambda z: g @ z, "jac": lambda z: g}],
        options={"maxiter": 500, "ftol": 1e-15},
    )
    return np.asarray(res.x, dtype=float)


def _isotonic_increasing(y: np.ndarray, w: np.ndarray) -> np.ndarray:
    """Weighted least-squares non-decreasing fit to ``y`` (pool adjacent violators)."""
    vals: list[float] = []
    wts: list[float] = []
    counts: list[int] = []
    for yi, wi in zip(y.astype(float), np.maximum(w.astype(float), 1e-300), strict=True):
        vals.append(float(yi))
        wts.append(float(wi))
        counts.append(1)
        while len(vals) > 1 and vals[-2] > vals[-1]:
            w_sum = wts[-2] + wts[-1]
            v = (vals[-2] * wts[-2] + vals[-1] * wts[-1]) / w_sum
            c = counts[-2] + counts[-1]
            del vals[-1], wts[-1], counts[-1]
            vals[-1], wts[-1], counts[-1] = v, w_sum, c
    return np.repeat(np.asarray(vals), counts)


def _non_negative_array(x: Any, name: str) -> np.ndarray:
    arr = np.asarray(x, dtype=float)
    if np.any(~np.isfinite(arr)) or np.any(arr < 0.0):
        raise ParameterError(f"{name} = {_show(x)}: expected finite values >= 0 [ohm]")
    return arr


# --------------------------------------------------------------------------------------------
# Responses to temperature (model notes, "Beyond the paper")
# --------------------------------------------------------------------------------------------
def arrhenius_factor(
    temperature_C: Any, activation_energy_J_mol: float, reference_temperature_C: float = 25.0
) -> np.ndarray:
    """Arrhenius factor of the pack resistance, ``R(T)/R(T_ref)``.

    Parameters
    ----------
    temperature_C : array_like
        Pack temperature T [C].
    activation_energy_J_mol : float
        Activation energy E_a [J/mol], >= 0 (0: no temperature dependence).
    reference_temperature_C : float, default 25
        Temperature T_ref at which the resistance is given [C].

    Returns
    -------
    ndarray
        ``exp(E_a/R_g*(1/T - 1/T_ref))`` [-], temperatures in kelvin (``T + KELVIN_OFFSET``),
        ``R_g = 8.314 J/(mol K)``. Above 1 below ``T_ref``.

    Notes
    -----
    ``../shared/docs/model-notes.md``, "Beyond the paper": one factor scales the resistance of
    the terminal-voltage drop (``battery.resistance_ohm``) and of the ohmic heat
    (``thermal.resistance_ohm``). For Li-ion packs E_a is typically 20-50 kJ/mol, roughly a
    doubling of R from 25 C to 0 C.

    Examples
    --------
    >>> round(float(arrhenius_factor(0.0, 30000.0, 25.0)), 4)
    3.0309
    """
    t_k = np.asarray(temperature_C, dtype=float) + KELVIN_OFFSET
    t_ref_k = float(reference_temperature_C) + KELVIN_OFFSET
    exponent = float(activation_energy_J_mol) / GAS_CONSTANT_J_MOL_K * (1.0 / t_k - 1.0 / t_ref_k)
    out = np.exp(exponent)
    return out[()] if out.ndim == 0 else out


def open_circuit_voltage_at_temperature_V(
    ocv_reference_V: Any,
    temperature_C: Any,
    entropic_V_K: float,
    reference_temperature_C: float = 25.0,
) -> np.ndarray:
    """Open-circuit voltage at temperature T, ``U_oc(SOC, T_ref) + dU_oc/dT*(T - T_ref)``.

    Parameters
    ----------
    ocv_reference_V : array_like
        ``U_oc(SOC, T_ref)`` [V], the voltage curve.
    temperature_C : array_like
        Pack temperature [C].
    entropic_V_K : float
        ``thermal.entropic_V_K``, C_entrop of the heat balance [V/K].
    reference_temperature_C : float, default 25
        Temperature of the voltage curve [C].

    Returns
    -------
    ndarray
        ``U_oc(SOC, T)`` [V].

    Notes
    -----
    The heat balance (seed paper Eq. 1-2, ``../shared/docs/model-notes.md``) carries the
    reversible heat as ``+C_entrop*i*T``; thermodynamics gives it as ``-i*T*dU_oc/dT``
    (discharge positive). One coefficient therefore serves both: ``dU_oc/dT = -C_entrop``.

    Examples
    --------
    >>> float(open_circuit_voltage_at_temperature_V(360.0, 35.0, -0.05, 25.0))
    360.5
    """
    slope_V_K = -float(entropic_V_K)
    shift = slope_V_K * (np.asarray(temperature_C, dtype=float) - float(reference_temperature_C))
    out = np.asarray(ocv_reference_V, dtype=float) + shift
    return out[()] if out.ndim == 0 else out


# --------------------------------------------------------------------------------------------
# Resistance against SOC (issue 11, item 1: R(T, SOC) = R_ref * f_T(T) * f_SOC(SOC))
# --------------------------------------------------------------------------------------------
#: Most points a resistance-SOC table may have: the compiled step keeps them in fixed slots
#: of its run constants (:mod:`evtherm.engine.layout`).
RESISTANCE_SOC_MAX_POINTS = 12
#: The entries of the ``battery.resistance_soc_factor`` table.
RESISTANCE_SOC_KEYS = ("soc_pct", "factor")


def resistance_soc_table(
    d: Mapping[str, Any] | None, where: str = "battery.resistance_soc_factor"
) -> tuple[np.ndarray, np.ndarray]:
    """``(soc_pct, factor)`` of a resistance-SOC table, checked; two empty arrays when off.

    Parameters
    ----------
    d : mapping or None
        ``{"soc_pct": [...], "factor": [...]}``: the relative resistance ``f_SOC`` [-] at
        strictly increasing SOC [%] within 0..100, 2 to :data:`RESISTANCE_SOC_MAX_POINTS`
        points, every factor finite and > 0. None, or both lists empty: off (``f_SOC = 1``).
    where : str
        The key of the table, used in error messages.

    Raises
    ------
    ParameterError
        Naming the key (and the list index) of the first bad entry.

    Examples
    --------
    >>> soc, f = resistance_soc_table({"soc_pct": [10, 50, 90], "factor": [1.3, 1.0, 1.1]})
    >>> f.tolist()
    [1.3, 1.0, 1.1]
    """
    empty = np.empty(0)
    if d is None:
        return empty, empty
    if not isinstance(d, Mapping):
        raise ParameterError(
            f"{where} = {_show(d)}: expected a table {{ soc_pct = [...], factor = [...] }}"
        )
    for key in d:
        if key not in RESISTANCE_SOC_KEYS:
            raise ParameterError(f"{where}.{key}: unknown key; expected soc_pct and factor")
    for key in RESISTANCE_SOC_KEYS:
        if key not in d:
            raise ParameterError(f"{where}.{key}: missing (the table needs soc_pct and factor)")
    soc = _number_array(d["soc_pct"], f"{where}.soc_pct")
    factor = _number_array(d["factor"], f"{where}.factor")
    if soc.size != factor.size:
        raise ParameterError(
            f"{where}.soc_pct has {soc.size} entries and {where}.factor has {factor.size}: "
            "expected the same number"
        )
    if soc.size == 0:
        return empty, empty
    if not 2 <= soc.size <= RESISTANCE_SOC_MAX_POINTS:
        raise ParameterError(
            f"{where}.soc_pct: {soc.size} entries; expected 2 to {RESISTANCE_SOC_MAX_POINTS} "
            "(or none: off)"
        )
    _check_soc_axis(soc, f"{where}.soc_pct")
    nonpos = np.flatnonzero(factor <= 0.0)
    if nonpos.size:
        i = nonpos[0]
        raise ParameterError(
            f"{where}.factor[{i}] = {_show(factor[i])}: expected a relative resistance > 0"
        )
    soc.setflags(write=False)
    factor.setflags(write=False)
    return soc, factor


def soc_resistance_factor(soc_pct: Any, table_soc_pct: Any, table_factor: Any) -> np.ndarray:
    """Relative resistance against SOC, ``f_SOC(SOC)`` [-]: linear between the table's points,
    the end values beyond them; exactly 1 for an empty table (off).

    ``R(T, SOC) = R_ref * f_T(T) * f_SOC(SOC)`` with ``f_T`` :func:`arrhenius_factor`: one factor
    for the terminal-voltage drop and the ohmic heat (``battery.resistance_ohm`` and
    ``thermal.resistance_ohm``), evaluated at the SOC at the start of each step. Twin of
    :func:`evtherm.engine.step.soc_factor`.

    Examples
    --------
    >>> float(soc_resistance_factor(30.0, [10.0, 50.0], [1.4, 1.0]))
    1.2
    """
    soc = np.asarray(soc_pct, dtype=float)
    x = np.asarray(table_soc_pct, dtype=float)
    if x.size == 0:
        out = np.ones_like(soc)
    else:
        out = np.interp(soc, x, np.asarray(table_factor, dtype=float))
    return out[()] if out.ndim == 0 else out

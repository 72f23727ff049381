"""Plain-Python restatement of issue 11's responses to temperature and load.

Like :mod:`reference_model` it shares no code with the package: no ``evtherm`` import, no
NumPy, only :mod:`math`. Each function is written from its definition in
``../shared/docs/model-notes.md`` ("Beyond the paper") and the shared contract of issue 11
(HELPERS), the BMS limits from the definitions in the ``evtherm.bms`` module docstring (a
piecewise-linear share, restated here as interpolation between two points):

- Arrhenius: ``R(T)/R(T_ref) = exp(E_a/8.314*(1/T - 1/T_ref))``, kelvin = C + 273;
- resistance against SOC: the relative resistance of a table of points, the straight line
  between the two points around the SOC, the end value beyond the first and the last point
  (1 without a table); ``R(T, SOC) = R_ref * arrhenius * soc_factor``;
- open-circuit voltage: ``U_oc(T) = U_oc(T_ref) + dU/dT*(T - T_ref)`` with ``dU/dT = -C_entrop``;
- pressure ``101325*(1 - 2.25577e-5*h)^5.25588`` Pa, density ``p/(287.05*(T_amb + 273))``;
- rolling resistance in the cold: ``mu(T_amb) = mu*max(0, 1 + k*(T_ref - T_amb))``, and the
  road-load form's ``A`` by the same factor;
- battery-side power ``P_w/eps + c0 + c1*|P_w| + c2*P_w^2`` (eps by the sign of the force,
  ``eps_regen > 1``: the model notes' Eq. 13);
- temperature derating, charge taper (0 at 100 % SOC), discharge taper (to a floor fraction);
- the current at a terminal power, ``(U_oc - R*i)*i = P``, by the textbook quadratic formula and
  bisection (not the package's rationalised root), ``U_oc/(2R)`` beyond the power maximum.
"""

from __future__ import annotations

import math

KELVIN = 273.0
R_GAS = 8.314
R_AIR = 287.05


def arrhenius(temperature_C, activation_J_mol, reference_C):
    if activation_J_mol == 0.0:
        return 1.0
    return math.exp(
        activation_J_mol / R_GAS * (1.0 / (temperature_C + KELVIN) - 1.0 / (reference_C + KELVIN))
    )


def rolling_factor(ambient_C, per_K, reference_C):
    """Rolling resistance at ``ambient_C`` relative to the reference temperature's."""
    return max(0.0, 1.0 + per_K * (reference_C - ambient_C))


def soc_factor(soc_pct, points_soc_pct, points_factor):
    """Relative resistance at ``soc_pct`` from the table's points (see the module docstring)."""
    if not points_soc_pct:
        return 1.0
    if soc_pct <= points_soc_pct[0]:
        return points_factor[0]
    for k in range(1, len(points_soc_pct)):
        if soc_pct <= points_soc_pct[k]:
            return _between(soc_pct, points_soc_pct[k - 1], points_factor[k - 1],
                            points_soc_pct[k], points_factor[k])  # fmt: skip
    return points_factor[-1]


def ocv_at(ocv_reference_V, temperature_C, entropic_V_K, reference_C):
    return ocv_reference_V - entropic_V_K * (temperature_C - reference_C)


def pressure_Pa(elevation_m):
    return 101325.0 * (1.0 - 2.25577e-5 * elevation_m) ** 5.25588


def density(ambient_C, elevation_m=None, pressure=None):
    p = pressure_Pa(elevation_m) if pressure is None else pressure
    return p / (R_AIR * (ambient_C + KELVIN))


def battery_power(force_N, speed, eff_drive, eff_regen, c0=0.0, c1=0.0, c2=0.0):
    wheel = force_N * speed
    traction = wheel / (eff_drive if force_N > 0 else eff_regen)  # model notes, Eq. 13
    return traction + c0 + c1 * abs(wheel) + c2 * wheel**2


def _between(x, x0, y0, x1, y1):
    """The straight line through (x0, y0) and (x1, y1) at x, held flat outside [x0, x1]."""
    if x <= x0:
        return y0
    if x >= x1:
        return y1
    return y0 + (y1 - y0) * (x - x0) / (x1 - x0)


def derating(temperature_C, cold_C, warm_C, cold_fraction):
    """``cold_fraction`` at and below cold_C, 1 at and above warm_C, linear in between."""
    if warm_C <= cold_C:
        return 1.0 if temperature_C >= warm_C else cold_fraction
    return _between(temperature_C, cold_C, cold_fraction, warm_C, 1.0)


def charge_share(soc_pct, taper_soc_pct):
    """1 up to the taper SOC, 0 at 100 % and above, linear in between."""
    if taper_soc_pct >= 100.0:
        return 1.0 if soc_pct < 100.0 else 0.0
    return _between(soc_pct, taper_soc_pct, 1.0, 100.0, 0.0)


def discharge_share(soc_pct, taper_soc_pct, floor_pct, floor_fraction):
    """1 down to the taper SOC, ``floor_fraction`` at the floor and below, linear between."""
    if taper_soc_pct <= floor_pct:
        return 1.0 if soc_pct > floor_pct else floor_fraction
    return _between(soc_pct, floor_pct, floor_fraction, taper_soc_pct, 1.0)


def charge_limit_W(limit_W, soc, temperature, taper, cold, warm, cold_fraction):
    if limit_W <= 0.0:
        return math.inf
    return limit_W * charge_share(soc, taper) * derating(temperature, cold, warm, cold_fraction)


def discharge_limit_W(limit_W, soc, temperature, taper, floor, floor_fraction, cold, warm,
                      cold_fraction):  # fmt: skip
    if limit_W <= 0.0:
        return math.inf
    share = discharge_share(soc, taper, floor, floor_fraction)
    return limit_W * share * derating(temperature, cold, warm, cold_fraction)


def current_at_power(power_W, u_oc, r):
    """The smaller root of ``r*i^2 - u_oc*i + P = 0`` by the textbook formula; ``u_oc/(2r)``
    when there is none (beyond the power maximum ``u_oc^2/(4r)``)."""
    if r == 0.0:
        return power_W / u_oc
    disc = u_oc * u_oc - 4.0 * r * power_W
    if disc < 0.0:
        return u_oc / (2.0 * r)
    return (u_oc - math.sqrt(disc)) / (2.0 * r)


def limited_current(current, u_oc, r, charge_W, discharge_W):
    """``(current, regen_limited, trace_miss)`` within ``-P_chg <= U*i <= P_dis``."""
    if math.isfinite(charge_W):
        i_min = current_at_power(-charge_W, u_oc, r)
        if current < i_min:
            return i_min, True, False
    if math.isfinite(discharge_W):
        i_max = current_at_power(discharge_W, u_oc, r)
        if current > i_max:
            return i_max, False, True
    return current, False, False


def below_cutoff(voltage, current, cutoff_V):
    return cutoff_V > 0.0 and voltage < cutoff_V and current > 0.0

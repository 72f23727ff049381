"""Vehicle longitudinal dynamics: traction force and acceleration (seed paper Eq. 9, 10, 15).

All functions are pure and vectorised: NumPy arrays in, NumPy arrays out, SI units.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike

from .constants import (
    AIR_GAS_CONSTANT_J_KG_K,
    BAROMETRIC_EXPONENT,
    BAROMETRIC_K_PER_M,
    KELVIN_OFFSET,
    SEA_LEVEL_PRESSURE_PA,
)


def acceleration_backward(time_s: ArrayLike, speed_mps: ArrayLike) -> np.ndarray:
    """Acceleration by backward difference (seed paper Eq. 15).

    Parameters
    ----------
    time_s : array_like
        Sample times [s], strictly increasing.
    speed_mps : array_like
        Vehicle speed at those times [m/s].

    Returns
    -------
    numpy.ndarray
        ``a_j = (V_j - V_{j-1}) / (t_j - t_{j-1})`` [m/s^2], with ``a_0 = 0``.

    Notes
    -----
    Eq. 15 of the seed paper. The backward difference pairs with the zero-order hold of the
    time loop: the force at sample ``j`` is the one that brought the speed to ``V_j``.

    Examples
    --------
    >>> acceleration_backward([0, 1, 3], [0, 2, 2]).tolist()
    [0.0, 2.0, 0.0]
    """
    t = np.asarray(time_s, dtype=float)
    v = np.asarray(speed_mps, dtype=float)
    accel = np.empty_like(v)
    if v.size:
        accel[0] = 0.0
        np.divide(v[1:] - v[:-1], t[1:] - t[:-1], out=accel[1:])
    return accel


def step_motion(
    time_s: ArrayLike, speed_mps: ArrayLike, interval: bool
) -> tuple[np.ndarray, np.ndarray]:
    """The speed and acceleration each row of a run is computed with.

    Parameters
    ----------
    time_s : array_like
        Sample times [s], strictly increasing.
    speed_mps : array_like
        Vehicle speed at those times [m/s].
    interval : bool
        ``vehicle.interval_speed``: False for the paper's convention, True for the interval's.

    Returns
    -------
    (numpy.ndarray, numpy.ndarray)
        Row speed [m/s] and row acceleration [m/s^2].

    Notes
    -----
    Row ``j`` of a run is held over ``[t_j, t_{j+1}]`` (zero-order hold).

    - The paper (Eq. 15, ``interval`` False): the sample speed ``V_j`` and the backward
      difference ``a_j = (V_j - V_{j-1})/(t_j - t_{j-1})``. The inertia power
      ``k M a_j V_j`` then sums over a drive to the kinetic-energy change plus
      ``k M/2 * sum (V_j - V_{j-1})^2``: at 1 s steps on UDDS about 10 Wh/km for a 1.6 t car,
      a bias that vanishes only as the step shrinks.
    - The interval (``interval`` True): the mean speed ``(V_j + V_{j+1})/2`` and the
      acceleration ``(V_{j+1} - V_j)/(t_{j+1} - t_j)`` of the interval the row is held over,
      as chassis-dynamometer and FASTSim-style models integrate. The inertia power integrates
      exactly to the kinetic-energy change and the distance is the trapezoidal rule (exact
      for a speed linear between samples). The last row, held over nothing, uses ``V_n`` and
      zero acceleration.

    Examples
    --------
    >>> v, a = step_motion([0, 1, 3], [0, 2, 2], interval=True)
    >>> v.tolist(), a.tolist()
    ([1.0, 2.0, 2.0], [2.0, 0.0, 0.0])
    >>> step_motion([0, 1, 3], [0, 2, 2], interval=False)[1].tolist()
    [0.0, 2.0, 0.0]
    """
    t = np.asarray(time_s, dtype=float)
    v = np.asarray(speed_mps, dtype=float)
    if not interval:
        return v, acceleration_backward(t, v)
    # into preallocated rows (no temporaries: a run's per-call cost on a short cycle)
    speed = np.empty_like(v)
    accel = np.empty_like(v)
    if v.size:
        np.add(v[:-1], v[1:], out=speed[:-1])
        np.multiply(speed[:-1], 0.5, out=speed[:-1])
        speed[-1] = v[-1]
        np.subtract(v[1:], v[:-1], out=accel[:-1])
        np.divide(accel[:-1], t[1:] - t[:-1], out=accel[:-1])
        accel[-1] = 0.0
    return speed, accel


def slope(grade: ArrayLike) -> tuple[np.ndarray | float, np.ndarray | float]:
    """``sin(alpha)`` and ``cos(alpha)`` of the slope angle ``alpha = arctan(grade)``.

    A flat road (a scalar 0) gives ``(0.0, 1.0)`` without trigonometry. The compiled engine
    takes the grade through these two arrays.
    """
    g = np.asarray(grade, dtype=float)
    if g.ndim == 0 and g == 0.0:
        return 0.0, 1.0
    alpha = np.arctan(g)
    return np.sin(alpha), np.cos(alpha)


def traction_force(
    speed_mps: ArrayLike,
    accel_mps2: ArrayLike,
    mass_kg: float,
    rotating_mass_factor: float,
    rolling_resistance: float,
    drag_coefficient: float,
    frontal_area_m2: float,
    air_density_kg_m3: float,
    gravity_m_s2: float,
    grade: ArrayLike = 0.0,
    wind_speed_mps: ArrayLike = 0.0,
) -> np.ndarray:
    """Traction force at the wheels (seed paper Eq. 9 with signed drag; Eq. 10 when flat, calm).

    Parameters
    ----------
    speed_mps : array_like
        Vehicle speed V [m/s], >= 0.
    accel_mps2 : array_like
        Vehicle acceleration a [m/s^2].
    mass_kg : float
        Vehicle mass M [kg].
    rotating_mass_factor : float
        Equivalent-mass factor of the rotating parts k [-].
    rolling_resistance : float
        Rolling resistance coefficient mu [-].
    drag_coefficient : float
        Aerodynamic drag coefficient C_D [-].
    frontal_area_m2 : float
        Frontal area A_f [m^2].
    air_density_kg_m3 : float
        Air density rho [kg/m^3].
    gravity_m_s2 : float
        Gravitational acceleration g [m/s^2] (the paper uses 10).
    grade : array_like, optional
        Road grade as rise over run [-]; the slope angle is ``alpha = arctan(grade)``.
    wind_speed_mps : array_like, optional
        Wind speed V_w [m/s], positive for a headwind.

    Returns
    -------
    numpy.ndarray
        Force F [N]; positive to drive, negative to brake.

    Notes
    -----
    ``F = k*M*a + M*g*sin(alpha) + M*g*mu*cos(alpha) + 1/2*C_D*A_f*rho*(V+V_w)*|V+V_w|``.
    The paper's Eq. 9 prints ``(V - V_w)^2``, which loses the sign of the drag when the relative
    wind reverses; the signed form is used (``../shared/docs/model-notes.md``). Rolling
    resistance acts only while the vehicle moves (zero at ``V = 0``), so a car at rest on a flat
    road needs no force. With ``alpha = 0`` and ``V_w = 0`` this is Eq. 10,
    ``F = M*(k*a + mu*g) + C_D*A_f*rho*V^2/2``.

    References
    ----------
    .. [1] J. M. Goncalves et al., "Electrothermal simulation of electric vehicle battery under
       driving conditions", ENCIT 2022-0077, Eq. 9 and 10.
    .. [2] T. D. Gillespie, Fundamentals of Vehicle Dynamics, SAE International, 1992.

    Examples
    --------
    >>> round(float(traction_force(20.0, 0.0, 1285, 1.15, 0.0, 0.2475, 2.27, 1.2, 10.0)), 3)
    134.838
    """
    v = np.asarray(speed_mps, dtype=float)
    a = np.asarray(accel_mps2, dtype=float)
    sin_alpha, cos_alpha = slope(grade)
    moving = v > 0
    relative_air_speed = v + np.asarray(wind_speed_mps, dtype=float)
    inertia_N = rotating_mass_factor * mass_kg * a
    grade_N = mass_kg * gravity_m_s2 * sin_alpha
    rolling_N = np.where(moving, mass_kg * gravity_m_s2 * rolling_resistance * cos_alpha, 0.0)
    drag_N = (
        0.5
        * drag_coefficient
        * frontal_area_m2
        * air_density_kg_m3
        * relative_air_speed
        * np.abs(relative_air_speed)
    )
    return inertia_N + grade_N + rolling_N + drag_N


def road_load_force(
    speed_mps: ArrayLike,
    accel_mps2: ArrayLike,
    mass_kg: float,
    rotating_mass_factor: float,
    road_load_A_N: float,
    road_load_B_N_per_mps: float,
    road_load_C_N_per_mps2: float,
    gravity_m_s2: float,
    grade: ArrayLike = 0.0,
    wind_speed_mps: ArrayLike = 0.0,
) -> np.ndarray:
    """Traction force from coast-down (road-load) coefficients, as used by the US EPA.

    Parameters
    ----------
    speed_mps, accel_mps2 : array_like
        Speed [m/s] and acceleration [m/s^2].
    mass_kg : float
        Test mass [kg].
    rotating_mass_factor : float
        Equivalent-mass factor k [-] applied to the inertia term.
    road_load_A_N, road_load_B_N_per_mps, road_load_C_N_per_mps2 : float
        Coast-down coefficients A [N], B [N/(m/s)], C [N/(m/s)^2].
    gravity_m_s2 : float
        Gravitational acceleration [m/s^2].
    grade : array_like, optional
        Road grade, rise over run [-].
    wind_speed_mps : array_like, optional
        Headwind [m/s]; it enters the quadratic term as ``C*(V+V_w)*|V+V_w|``.

    Returns
    -------
    numpy.ndarray
        Force [N].

    Notes
    -----
    ``F = A + B*V + C*(V+V_w)*|V+V_w| + k*M*a + M*g*sin(alpha)`` (``../shared/docs/
    model-notes.md``, road-load form). ``A`` holds the rolling losses and acts only while
    moving. EPA lists give A in lbf, B in lbf/mph and C in lbf/mph^2: convert before use
    (1 lbf = 4.44822 N, 1 mph = 0.44704 m/s).
    """
    v = np.asarray(speed_mps, dtype=float)
    a = np.asarray(accel_mps2, dtype=float)
    sin_alpha, _ = slope(grade)
    relative_air_speed = v + np.asarray(wind_speed_mps, dtype=float)
    constant_N = np.where(v > 0, road_load_A_N, 0.0)
    linear_N = road_load_B_N_per_mps * v
    quadratic_N = road_load_C_N_per_mps2 * relative_air_speed * np.abs(relative_air_speed)
    inertia_N = rotating_mass_factor * mass_kg * a
    grade_N = mass_kg * gravity_m_s2 * sin_alpha
    return constant_N + linear_N + quadratic_N + inertia_N + grade_N


def rolling_temperature_factor(vehicle, ambient_C: ArrayLike) -> np.ndarray | float:
    """Rolling resistance at the ambient relative to its value at the reference temperature.

    Parameters
    ----------
    vehicle : evtherm.params.VehicleParams
        Its ``rolling_resistance_per_K`` (k, 0 = off) and ``rolling_reference_temperature_C``
        (T_ref).
    ambient_C : array_like
        Ambient temperature [C].

    Returns
    -------
    numpy.ndarray or float
        ``max(0, 1 + k (T_ref - T_amb))`` (1.0 when k = 0).

    Notes
    -----
    Tyres roll harder in the cold (stiffer rubber, more hysteresis), and a cold drivetrain
    adds oil drag. ISO 28580 corrects rolling-resistance measurements to 25 C by 0.008 per K
    for passenger-car tyres; the BMW i3 trips give 0.028 per K for tyres and drivetrain
    together (docs/validation.md, "Issue 11").

    Examples
    --------
    >>> from evtherm.params import VehicleParams
    >>> cold = VehicleParams(rolling_resistance_per_K=0.01)
    >>> round(float(rolling_temperature_factor(cold, 5.0)), 6)
    1.2
    """
    per_K = vehicle.rolling_resistance_per_K
    if per_K == 0.0:
        return 1.0
    out = np.maximum(
        0.0, 1.0 + per_K * (vehicle.rolling_reference_temperature_C - np.asarray(ambient_C, float))
    )
    return out[()] if out.ndim == 0 else out


def vehicle_force(
    vehicle,
    speed_mps,
    accel_mps2,
    grade=0.0,
    wind_speed_mps=0.0,
    air_density_kg_m3=None,
    ambient_C=None,
) -> np.ndarray:
    """Force for a :class:`evtherm.params.VehicleParams`, by physical or road-load form.

    ``air_density_kg_m3`` (array or float), when given, replaces the constant
    ``vehicle.air_density_kg_m3``: in the physical form it is rho of the drag; in the road-load
    form the coefficient C scales by ``rho/vehicle.air_density_kg_m3`` (C as measured at that
    density). See :func:`drive_air_density_kg_m3`. ``ambient_C`` (array or float), when given,
    scales the rolling resistance (the road-load form's A) by
    :func:`rolling_temperature_factor`; None leaves it at its reference value.
    """
    cold = 1.0 if ambient_C is None else rolling_temperature_factor(vehicle, ambient_C)
    if vehicle.uses_road_load:
        load_c = vehicle.road_load_C_N_per_mps2
        if air_density_kg_m3 is not None:
            load_c = load_c * (np.asarray(air_density_kg_m3, float) / vehicle.air_density_kg_m3)
        return road_load_force(
            speed_mps, accel_mps2, vehicle.mass_kg, vehicle.rotating_mass_factor,
            vehicle.road_load_A_N * cold, vehicle.road_load_B_N_per_mps, load_c,
            vehicle.gravity_m_s2, grade, wind_speed_mps,
        )  # fmt: skip
    rho = vehicle.air_density_kg_m3 if air_density_kg_m3 is None else air_density_kg_m3
    return traction_force(
        speed_mps, accel_mps2, vehicle.mass_kg, vehicle.rotating_mass_factor,
        vehicle.rolling_resistance * cold, vehicle.drag_coefficient, vehicle.frontal_area_m2,
        rho, vehicle.gravity_m_s2, grade, wind_speed_mps,
    )  # fmt: skip


def drive_air_density_kg_m3(vehicle, ambient_C: ArrayLike, elevation_m: ArrayLike | None = None):
    """The air density of a drive for :func:`vehicle_force`: None when the constant is used.

    With ``vehicle.air_density_from_ambient = 1`` it is :func:`air_density_kg_m3` of the ambient
    temperature and the elevation (the drive's channel when given, else ``vehicle.elevation_m``).
    """
    if not vehicle.air_density_from_ambient:
        return None
    h = vehicle.elevation_m if elevation_m is None else elevation_m
    return air_density_kg_m3(ambient_C, h)


def pressure_at_elevation_Pa(elevation_m: ArrayLike) -> np.ndarray:
    """Air pressure at an elevation, standard atmosphere (troposphere) [Pa].

    Parameters
    ----------
    elevation_m : array_like
        Elevation above sea level h [m].

    Returns
    -------
    numpy.ndarray
        ``p = 101325*(1 - 2.25577e-5*h)**5.25588`` [Pa].

    References
    ----------
    .. [1] ISO 2533:1975, Standard Atmosphere; the form in ``../shared/docs/model-notes.md``.

    Examples
    --------
    >>> round(float(pressure_at_elevation_Pa(1609.0)))
    83431
    """
    h = np.asarray(elevation_m, dtype=float)
    out = SEA_LEVEL_PRESSURE_PA * (1.0 - BAROMETRIC_K_PER_M * h) ** BAROMETRIC_EXPONENT
    return out[()] if out.ndim == 0 else out


def air_density_kg_m3(ambient_C: ArrayLike, elevation_m: ArrayLike = 0.0) -> np.ndarray:
    """Dry-air density from the ambient temperature and the elevation (ideal gas) [kg/m^3].

    Parameters
    ----------
    ambient_C : array_like
        Ambient temperature [C].
    elevation_m : array_like, optional
        Elevation above sea level [m] (pressure by :func:`pressure_at_elevation_Pa`).

    Returns
    -------
    numpy.ndarray
        ``rho = p(h)/(R_air*T_amb)``, ``R_air = 287.05 J/(kg K)``, ``T_amb`` in kelvin
        (``ambient_C + KELVIN_OFFSET``).

    Notes
    -----
    ``../shared/docs/model-notes.md``, "Beyond the paper": air at -5 C is about 11 % denser than
    at 25 C, so drag rises in winter. Used when ``vehicle.air_density_from_ambient = 1``.

    Examples
    --------
    >>> round(float(air_density_kg_m3(20.0)), 4)
    1.2047
    """
    temperature_K = np.asarray(ambient_C, dtype=float) + KELVIN_OFFSET
    out = pressure_at_elevation_Pa(elevation_m) / (AIR_GAS_CONSTANT_J_KG_K * temperature_K)
    out = np.asarray(out, dtype=float)
    return out[()] if out.ndim == 0 else out

"""Consistency check of a parameter set over the operating range (``evtherm check``).

The pack is evaluated at steady speeds from 0 to 130 km/h and at plug-in charging currents:
current, the coefficients of Eq. 5 and 6, the equilibrium temperature ``tau/eta`` and the time
constant ``1/eta``. A set is *not physical* when at any of these operating points

* ``eta <= 0`` (the temperature would run away instead of settling), or
* the equilibrium lies more than ``MAX_BELOW_AMBIENT_K`` below ambient (a pack cannot cool
  itself far below ambient by driving or charging), or
* at standstill (only the auxiliary current) the equilibrium is more than
  ``MAX_STANDSTILL_OFFSET_K`` away from ambient (a parked pack settles near ambient).

It is also *not physical* when a value of the table is not finite, when a parameter lies outside
the range any vehicle takes (:data:`PLAUSIBLE`: a 1e300 kg car), when the open-circuit voltage
curve is not finite, positive and non-decreasing from 0 to 100 % SOC, or when the explicit
Euler step (``--integrator euler``) at the default step ``EULER_DT_S`` is unstable: ``eta*dt > 2``
at an operating point (the error then grows each step instead of decaying).

Findings that are physical but worth knowing are notes, not failures: an equilibrium above
``HOT_C`` (a sustained load that needs cooling), the temperature rise over one hour of driving
or over the length of a charge, a time constant shorter than a minute.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from .battery import arrhenius_factor, soc_resistance_factor
from .constants import KMH_PER_MPS
from .params import Params
from .powertrain import battery_power_W
from .thermal import equilibrium_temperature_C, heat_coefficients, temperature_constant_current
from .vehicle import drive_air_density_kg_m3, vehicle_force

CHECK_SPEEDS_KMH = np.arange(0.0, 131.0, 10.0)
CHECK_CHARGE_C_RATES = np.array([0.5, 1.0, 2.0, 3.0])
MAX_BELOW_AMBIENT_K = 20.0
MAX_STANDSTILL_OFFSET_K = 5.0
HOT_C = 60.0
DRIVE_HORIZON_S = 3600.0
#: SOC of the steady tables: the open-circuit voltage and the resistance are taken there [%]
NOMINAL_SOC_PCT = 50.0
SHORT_TIME_CONSTANT_S = 60.0
#: A rise beyond this is not a temperature any pack reaches: shown as "runaway".
MAX_SHOWN_RISE_K = 1000.0
#: Step at which the stability of explicit Euler is checked [s] (simulate's default --dt).
EULER_DT_S = 1.0
#: Explicit Euler on dT/dt = tau - eta*T is stable only for eta*dt <= 2.
EULER_STABLE_ETA_DT = 2.0
#: Ranges of values any road vehicle takes: outside them a value is a typo or a unit error.
PLAUSIBLE = {
    "vehicle.mass_kg": (50.0, 100_000.0),
    "vehicle.frontal_area_m2": (0.1, 50.0),
    "battery.capacity_Ah": (0.01, 100_000.0),
    "battery.voltage_V": (1.0, 5_000.0),
    "thermal.heat_capacity_J_K": (1.0, 1e9),
}


@dataclass
class CheckReport:
    params_name: str
    rows: list[dict]
    problems: list[str] = field(default_factory=list)
    notes: list[str] = field(default_factory=list)

    @property
    def consistent(self) -> bool:
        return not self.problems

    def format(self) -> str:
        head = (
            f"{'operating point':>18} {'current A':>10} {'eta 1/s':>11} {'1/eta h':>9} "
            f"{'T_eq C':>9} {'rise K':>8} {'over h':>7}"
        )
        lines = [f"consistency check of {self.params_name!r}", head, "-" * len(head)]
        for r in self.rows:
            if r["eta_per_s"] <= 0:  # no equilibrium: the temperature grows without bound
                tc_h, t_eq, rise = "runaway", "none", "runaway"
            else:
                tc_h = f"{r['time_constant_s'] / 3600:.2f}"
                t_eq = f"{r['equilibrium_C']:.1f}"
                rise = f"{r['rise_K']:.2f}" if abs(r["rise_K"]) < MAX_SHOWN_RISE_K else "runaway"
            lines.append(
                f"{r['label']:>18} {r['current_A']:10.2f} {r['eta_per_s']:11.3e} "
                f"{tc_h:>9} {t_eq:>9} {rise:>8} {r['horizon_s'] / 3600:7.2f}"
            )
        lines.append("")
        for note in self.notes:
            lines.append(f"note: {note}")
        for problem in self.problems:
            lines.append(f"PROBLEM: {problem}")
        verdict = "CONSISTENT" if self.consistent else "NOT PHYSICAL"
        lines.append(f"verdict: {verdict}")
        return "\n".join(lines)


def check_params(params: Params) -> CheckReport:
    """Evaluate ``params`` over steady speeds and charging currents (see module docstring)."""
    ambient = params.thermal.ambient_C
    drive = steady_state_table(params, CHECK_SPEEDS_KMH)
    charge_current = -CHECK_CHARGE_C_RATES * params.battery.capacity_Ah
    charge = thermal_table(params, charge_current)
    rows: list[dict] = []
    for k, speed in enumerate(drive["speed_kmh"]):
        rows.append(_row(f"{speed:.0f} km/h", drive, k, DRIVE_HORIZON_S, ambient))
    for k, rate in enumerate(CHECK_CHARGE_C_RATES):
        rows.append(_row(f"charge {rate:g}C", charge, k, 3600.0 / rate, ambient))
    report = CheckReport(params.name, rows)
    voltage = nominal_voltage(params)
    report.notes.append(
        f"pack voltage {voltage:.1f} V, ambient {ambient:.1f} C, C_therm "
        f"{params.thermal.heat_capacity_J_K:.0f} J/K"
    )
    _sanity_problems(params, rows, report.problems)
    for r in rows:
        where = r["label"]
        if r["eta_per_s"] <= 0:
            report.problems.append(
                f"{where}: eta = {r['eta_per_s']:.3e} 1/s <= 0: the temperature runs away "
                f"(thermal.entropic_V_K x current exceeds thermal.conductance_W_K)"
            )
        elif r["equilibrium_C"] < ambient - MAX_BELOW_AMBIENT_K:
            report.problems.append(
                f"{where}: equilibrium {r['equilibrium_C']:.1f} C is more than "
                f"{MAX_BELOW_AMBIENT_K:g} K below ambient ({ambient:g} C): the heat sink "
                f"(thermal.heat_offset_W = {params.thermal.heat_offset_W:g} W, entropic "
                f"cooling) is not physical"
            )
        elif where == "0 km/h" and abs(r["equilibrium_C"] - ambient) > MAX_STANDSTILL_OFFSET_K:
            report.problems.append(
                f"{where}: a pack at rest settles at {r['equilibrium_C']:.1f} C, more than "
                f"{MAX_STANDSTILL_OFFSET_K:g} K from ambient ({ambient:g} C)"
            )
        elif r["equilibrium_C"] > HOT_C:
            report.notes.append(
                f"{where}: equilibrium {r['equilibrium_C']:.1f} C (rise {r['rise_K']:.1f} K "
                f"over {r['horizon_s'] / 3600:.2f} h from ambient): sustained, this load needs "
                "cooling"
            )
        if 0 < r["time_constant_s"] < SHORT_TIME_CONSTANT_S:
            report.notes.append(
                f"{where}: time constant {r['time_constant_s']:.0f} s is very short for a pack"
            )
    return report


def _sanity_problems(params: Params, rows: list[dict], problems: list[str]) -> None:
    """Non-finite table values, implausible parameters, a bad voltage curve, unstable Euler."""
    from .guards import curve_values, number_text

    for r in rows:
        bad = [k for k, v in r.items() if isinstance(v, float) and not np.isfinite(v)]
        bad = [k for k in bad if k != "time_constant_s" or not r["eta_per_s"] <= 0]
        if bad:
            problems.append(f"{r['label']}: {', '.join(bad)} not finite (overflowing parameters)")
    for key, (low, high) in PLAUSIBLE.items():
        value = params.get(key)
        if not low <= value <= high:
            problems.append(
                f"{key} = {number_text(value)} is outside the range of any vehicle "
                f"[{low:g}, {high:g}] (a typo or a unit error?)"
            )
    soc, voltage = curve_values(params.battery.curve())
    falls = np.flatnonzero(np.diff(voltage) < -1e-9)
    if not np.all(np.isfinite(voltage) & (voltage > 0)):
        problems.append("battery.voltage_curve: not finite and positive from 0 to 100 % SOC")
    elif falls.size:
        k = falls[0]
        problems.append(
            f"battery.voltage_curve: the open-circuit voltage falls from {voltage[k]:.6g} V to "
            f"{voltage[k + 1]:.6g} V at SOC {soc[k + 1]:g} % ({falls.size} steps): expected a "
            "curve that does not decrease as the SOC rises"
        )
    etas = [r["eta_per_s"] for r in rows if np.isfinite(r["eta_per_s"])]
    worst = max(etas, default=0.0)
    if worst * EULER_DT_S > EULER_STABLE_ETA_DT:
        label = next(r["label"] for r in rows if r["eta_per_s"] == worst)
        problems.append(
            f"{label}: eta*dt = {worst * EULER_DT_S:.3g} > {EULER_STABLE_ETA_DT:g} at dt = "
            f"{EULER_DT_S:g} s: explicit Euler (--integrator euler) is unstable; use the exact "
            f"integrator or dt < {EULER_STABLE_ETA_DT / worst:.3g} s (thermal.heat_capacity_J_K "
            f"= {params.thermal.heat_capacity_J_K:g} J/K)"
        )


def _row(label: str, table: dict, k: int, horizon_s: float, ambient_C: float) -> dict:
    """One operating point; ``rise_K`` is the rise from ambient after ``horizon_s`` (Eq. 14)."""
    tau, eta = float(table["tau_K_per_s"][k]), float(table["eta_per_s"][k])
    end = float(temperature_constant_current(horizon_s, ambient_C, tau, eta))
    return {
        "rise_K": end - ambient_C,
        "horizon_s": horizon_s,
        "label": label,
        "current_A": float(table["current_A"][k]),
        "tau_K_per_s": float(table["tau_K_per_s"][k]),
        "eta_per_s": float(table["eta_per_s"][k]),
        "equilibrium_C": float(table["equilibrium_C"][k]),
        "time_constant_s": float(table["time_constant_s"][k]),
    }


def steady_state_table(params: Params, speeds_kmh) -> dict[str, np.ndarray]:
    """Current, tau, eta, equilibrium and time constant at steady speeds (constant voltage).

    The NumPy functions of the documented modules: force (:func:`evtherm.vehicle.vehicle_force`
    at zero acceleration, the air density of the ambient when it follows it), battery power
    with the powertrain losses and the accessory load (:func:`evtherm.powertrain.battery_power_W`)
    as a current at the voltage of :func:`nominal_voltage` (Eq. 11), and the heat balance
    (:func:`thermal_table`).
    """
    v = np.asarray(speeds_kmh, dtype=float) / KMH_PER_MPS
    rho = drive_air_density_kg_m3(params.vehicle, params.thermal.ambient_C)
    force = vehicle_force(
        params.vehicle, v, np.zeros_like(v), air_density_kg_m3=rho,
        ambient_C=params.thermal.ambient_C,
    )  # fmt: skip
    pt = params.powertrain
    power = battery_power_W(
        force, v, pt.efficiency_drive, pt.efficiency_regen, pt.loss_noload_W, pt.loss_linear,
        pt.loss_quadratic_per_W,
    ) + pt.accessory_power_W  # fmt: skip
    current = pt.aux_current_A + power / nominal_voltage(params)
    return thermal_table(params, current) | {"speed_kmh": np.asarray(speeds_kmh, float)}


def nominal_voltage(params: Params) -> float:
    """Open-circuit voltage at 50 % SOC: the representative voltage of steady tables."""
    curve = params.battery.curve()
    return float(np.asarray(curve.open_circuit_V(np.array([NOMINAL_SOC_PCT])))[0])


def thermal_table(params: Params, current) -> dict[str, np.ndarray]:
    """tau, eta (Eq. 5, 6), equilibrium ``tau/eta`` and time constant ``1/eta`` at currents.

    The ohmic resistance is taken at the ambient temperature (its Arrhenius factor, 1 when
    ``battery.activation_energy_J_mol = 0``) and at 50 % SOC, the SOC of :func:`nominal_voltage`
    (its factor against SOC, 1 without ``battery.resistance_soc_factor``).
    """
    th, b = params.thermal, params.battery
    factor = arrhenius_factor(th.ambient_C, b.activation_energy_J_mol, b.reference_temperature_C)
    factor = factor * soc_resistance_factor(NOMINAL_SOC_PCT, *b.resistance_soc())
    tau, eta = heat_coefficients(
        current, th.resistance_ohm * float(factor), th.entropic_V_K, th.conductance_W_K,
        th.ambient_C,
        th.heat_offset_W, th.heat_capacity_J_K,
    )  # fmt: skip
    with np.errstate(divide="ignore"):
        time_constant = np.where(eta > 0, 1.0 / np.where(eta > 0, eta, 1.0), np.inf)
    return {
        "current_A": np.asarray(current, float),
        "tau_K_per_s": tau,
        "eta_per_s": eta,
        "equilibrium_C": equilibrium_temperature_C(tau, eta),
        "time_constant_s": time_constant,
    }

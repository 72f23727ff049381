"""Identify the BMW i3's cabin and the pack's heat paths from the TU Munich logs (issue 12).

Usage (from the project root)::

    python3 scripts/fit_i3_cabin.py --data ../shared/data/bmw-i3-tum [--json OUT.json]

Reads the trips in place with pandas (the cabin sensor, heater and A/C power, ambient, pack
temperature and current; 5 s means) and fits, on the fit trips of ``docs/validation.md``
(winter B02, B05, B11, B16, B18, B20, B22, B24; summer A01, A03, ..., A23), validating on the
others:

1. **heater-to-pack fraction** ``f``: the pack's heat balance of the preset as the package
   computes it (``evtherm.validate`` from the measured current, with the preset's R(T)), with
   only ``f`` free, on the winter fit trips' pack temperature: a grid of ``f`` per trip, the
   minimum of the summed squares refined by a parabola (the pack is the package's model here,
   R(T) included: a constant-R balance written out here wants twice the heat);
2. **cabin capacity and conductance** ``C_cab``, ``UA_cab`` and the internal gain ``Q_int``
   (occupants, fan, electronics): ``C_cab dT/dt = UA_cab (T_amb - T) + Q_int + (1 - f) P_heater``
   (PTC heater, COP 1), on the winter fit trips' cabin sensor; the sensor reads a floor of
   10.0 C when colder, so a trip starts at its first sample above the floor;
3. **A/C**: the cooling COP times the cabin's share of it, ``COP_cab``, and the solar gain
   ``Q_solar``: ``C_cab dT/dt = UA_cab (T_amb - T) + Q_int + Q_solar - COP_cab P_ac`` on the
   summer fit trips (``C_cab``, ``UA_cab`` and ``Q_int`` from step 2); the sensor's ceiling
   (39.8 C) ends a trip's start the same way as the floor;
4. **chiller**: the heat the refrigerant removes from the pack on TripA07 (the only actively
   cooled trip) as the BTMS thermostat's constant cooling power (on above 30 C, off below
   28 C, as the active-cooling rule of ``identify.screen``), through the package as in 1 (a
   grid); its share of the A/C power while cooling;
5. **controller**: the set point tracked (the overview's target, 22 C in every winter trip,
   plus the sensor's steady offset), the heater's maximum power (99th percentile of the
   logged heater power), and the controller's time constant, fitted so that the modelled
   heater power follows the logged one on the winter fit trips;
6. **heater loop** (``hvac.heater_loop``): the loop's capacity and the heater core's
   conductance with the logged heater power, then the loop's controller (see below);
7. **interior mass** (``hvac.interior_*``): the cabin node as the air the sensor reads and a
   third node (seats, trim, glass) exchanging ``g (T - T_i)`` with it; every cabin and loop
   constant refitted with it on the winter fit trips (logged heater power driving the three
   nodes; cabin sensor and heater-core temperature), then the controller whose demand holds
   the air against both losses (``--nodes-boot`` replicates);
8. **automatic blower** (``hvac.blower_conductance_W_K``): the heater core's conductance
   rising with the cabin's demand, ``k + dk min(Q/Q_h,max, 1)`` (more air at a high demand);
   the model mode as the package runs it (controller, loop and cabin; the blower's extra heat
   held over each step) fitted at once on the winter fit trips' cabin sensor, heater-core
   temperature and heater power (kW, weight 2), ``UA_cab`` and ``Q_int`` kept from step 7
   (they carry the steady heater energy), the same fit without the blower beside it
   (``--blower-boot`` replicates).

Intervals: 95 % percentile intervals of a bootstrap over trips (each replicate refits on fit
trips drawn with replacement; ``--boot`` replicates). The model is written out here with
NumPy (exact step per sample with the coefficients held over it) and shares no code with the
package; ``evtherm validate --hvac model`` then checks the package's cabin against the logs.
"""

from __future__ import annotations

import argparse
import json
import math
from pathlib import Path

import numpy as np
import pandas as pd
from scipy.optimize import least_squares

ROOT = Path(__file__).resolve().parents[1]
SUMMER_FIT = [f"TripA{n:02d}" for n in range(1, 25, 2)]
SUMMER_VAL = [f"TripA{n:02d}" for n in range(2, 25, 2)]
WINTER_FIT = [f"TripB{n}" for n in ("02", "05", "11", "16", "18", "20", "22", "24")]
WINTER_VAL = [f"TripB{n}" for n in ("03", "06", "13", "17", "19", "21", "23")]
DT_S = 5.0
SENSOR_FLOOR_C = 10.0
SENSOR_CEILING_C = 39.8
#: the preset's pack heat balance (src/evtherm/presets/bmw-i3-60ah.toml, thermal rows)
PACK_C_J_K = 220000.0
PACK_UA_W_K = 17.769842933175507
PACK_R_OHM = 0.11455390022503725
PACK_Q0_W = -8.64495671654839
#: identify.screen's active-cooling rule
COOLING_AC_W, COOLING_FROM_C = 1000.0, 30.0
#: a 5 s mean of the heater channel above this is a spike of the channel, clipped [W]
HEATER_PLAUSIBLE_W = 7000.0

CHANNELS = {
    "time": "Time [s]",
    "cabin": "Cabin Temperature Sensor",
    "ambient": "Ambient Temperature",
    "heater_kw": "Heating Power CAN",
    "ac_kw": "AirCon Power",
    "pack": "Battery Temperature",
    "current": "Battery Current",
    "speed": "Velocity",
    "core": "Coolant Temperature Heatercore",
}
#: channels some trips lack (the heater core's temperature: not in every summer trip)
OPTIONAL = ("core",)


def load(data: Path, trip: str) -> dict[str, np.ndarray]:
    """One trip as 5 s means (current: discharge positive)."""
    raw = pd.read_csv(data / f"{trip}.csv.gz", sep=";", encoding="latin-1")
    out = {}
    for key, prefix in CHANNELS.items():
        cols = [c for c in raw.columns if c.lower().startswith(prefix.lower())]
        if not cols and key in OPTIONAL:
            out[key] = np.full(len(raw), np.nan)
            continue
        if not cols:
            raise SystemExit(f"{trip}: no column starting with {prefix!r}")
        out[key] = raw[cols[0]].to_numpy(dtype=float)
    bins = np.floor(out["time"] / DT_S).astype(int)
    frame = pd.DataFrame(out).groupby(bins).mean()
    d = {k: frame[k].to_numpy() for k in frame.columns}
    d["time"] = frame.index.to_numpy() * DT_S
    # TripB02's CAN channel has spikes to 38 kW; the i3's heater draws at most about 7 kW
    d["heater_W"] = np.clip(d.pop("heater_kw") * 1000.0, 0.0, HEATER_PLAUSIBLE_W)
    d["ac_W"] = np.clip(d.pop("ac_kw") * 1000.0, 0.0, None)
    d["current"] = -d["current"]
    d["name"] = trip
    return d


def exact_path(t0, tau, eta, dt):
    """``T_{k+1} = T_k + (tau_k - eta T_k) dt phi(-eta dt)``, eta constant > 0."""
    decay = math.exp(-eta * dt)
    out = np.empty(len(tau) + 1)
    out[0] = t0
    steady = tau / eta
    for k in range(len(tau)):
        out[k + 1] = steady[k] + (out[k] - steady[k]) * decay
    return out


# ------------------------------------------------------------------------------------------
# 1. heater-to-pack fraction
# ------------------------------------------------------------------------------------------
def pack_path(d, fraction, chiller_W=0.0, chill=None):
    i = d["current"][:-1]
    heat = (
        PACK_UA_W_K * d["ambient"][:-1]
        + PACK_R_OHM * i * i
        - PACK_Q0_W
        + fraction * d["heater_W"][:-1]
        - (chiller_W * chill[:-1] if chill is not None else 0.0)
    )
    return exact_path(d["pack"][0], heat / PACK_C_J_K, PACK_UA_W_K / PACK_C_J_K, DT_S)[
        : len(d["time"])
    ]


def fit_fraction(trips):
    def res(x):
        return np.concatenate([pack_path(d, x[0]) - d["pack"] for d in trips])

    return float(least_squares(res, [0.1], bounds=([0.0], [1.0])).x[0])


# ------------------------------------------------------------------------------------------
# 2, 3. cabin
# ------------------------------------------------------------------------------------------
def usable_start(d):
    """First sample off the sensor's floor and ceiling (its reading is then the state)."""
    ok = (d["cabin"] > SENSOR_FLOOR_C + 0.05) & (d["cabin"] < SENSOR_CEILING_C - 0.05)
    idx = np.flatnonzero(ok)
    return int(idx[0]) if len(idx) else None


def cabin_path(d, c_cab, ua_cab, q_int, heat_share, cop_ac=0.0, q_solar=0.0, start=0):
    q = (
        ua_cab * d["ambient"][start:-1]
        + q_int
        + q_solar
        + heat_share * d["heater_W"][start:-1]
        - cop_ac * d["ac_W"][start:-1]
    )
    return exact_path(d["cabin"][start], q / c_cab, ua_cab / c_cab, DT_S)


def fit_winter_cabin(trips, fraction):
    starts = [usable_start(d) for d in trips]

    def res(x):
        c_cab, ua, q_int = x[0] * 1e5, x[1] * 100.0, x[2] * 100.0  # scaled
        return np.concatenate(
            [
                cabin_path(d, c_cab, ua, q_int, 1.0 - fraction, start=s) - d["cabin"][s:]
                for d, s in zip(trips, starts, strict=True)
                if s is not None
            ]
        )

    sol = least_squares(res, [1.0, 0.5, 1.0], bounds=([0.01, 0.01, 0.0], [50.0, 20.0, 5.0]))
    return sol.x[0] * 1e5, sol.x[1] * 100.0, sol.x[2] * 100.0


def fit_summer_cabin(trips, c_cab, ua, q_int):
    starts = [usable_start(d) for d in trips]

    def res(x):
        cop, q_solar = x[0], x[1] * 100.0
        parts = []
        for d, s in zip(trips, starts, strict=True):
            if s is None:
                continue
            model = cabin_path(d, c_cab, ua, q_int, 1.0, cop, q_solar, start=s)
            meas = d["cabin"][s:]
            ok = meas < SENSOR_CEILING_C - 0.05
            parts.append((model - meas)[ok])
        return np.concatenate(parts)

    sol = least_squares(res, [1.0, 1.0], bounds=([0.0, 0.0], [10.0, 30.0]))
    return float(sol.x[0]), float(sol.x[1] * 100.0)


# ------------------------------------------------------------------------------------------
# 4. chiller (TripA07)
# ------------------------------------------------------------------------------------------
def chill_mask(d):
    return ((d["ac_W"] >= COOLING_AC_W) & (d["pack"] >= COOLING_FROM_C)).astype(float)


def fit_chiller(d, fraction):
    chill = chill_mask(d)

    def res(x):
        return pack_path(d, fraction, x[0] * 1000.0, chill) - d["pack"]

    sol = least_squares(res, [0.5], bounds=([0.0], [20.0]))
    q = float(sol.x[0] * 1000.0)
    ac_on = float(np.mean(d["ac_W"][chill > 0])) if chill.any() else math.nan
    return q, ac_on, float(np.mean(chill) * (d["time"][-1] - d["time"][0]))


# ------------------------------------------------------------------------------------------
# 5. controller: Q = UA (T - T_amb) - Q_int + C/tau_ctrl (T_set - T), within [0, Q_max]
# ------------------------------------------------------------------------------------------
def controlled(d, c_cab, ua, q_int, share, setpoint, tau_ctrl, q_max, start=0):
    """The model mode: cabin and heater power from the ambient and the set point alone."""
    n = len(d["time"]) - start
    cab = np.empty(n)
    heater = np.empty(n)
    cab[0] = d["cabin"][start]
    eta = ua / c_cab
    decay = math.exp(-eta * DT_S)
    for k in range(n):
        amb = d["ambient"][start + k]
        want = ua * (cab[k] - amb) - q_int + c_cab / tau_ctrl * (setpoint - cab[k])
        q_cab = min(max(want, 0.0), q_max * share)
        heater[k] = q_cab / share
        if k + 1 < n:
            steady = (ua * amb + q_int + q_cab) / ua
            cab[k + 1] = steady + (cab[k] - steady) * decay
    return cab, heater


def fit_controller(trips, c_cab, ua, q_int, share, setpoint, q_max):
    def res(x):
        parts = []
        for d in trips:
            _, heater = controlled(d, c_cab, ua, q_int, share, setpoint, x[0] * 100.0, q_max)
            parts.append((heater - d["heater_W"]) / 1000.0)
        return np.concatenate(parts)

    sol = least_squares(res, [3.0], bounds=([0.05], [100.0]))
    return float(sol.x[0] * 100.0)


# ------------------------------------------------------------------------------------------
# 6. the heater's coolant loop: a second node between the heater and the cabin
#    C_cab dT/dt = UA (T_amb - T) + Q_int + k (T_L - T) - COP_c P_ac
#    C_L dT_L/dt = (1 - f) P_heater - k (T_L - T)
#    (the logged heater power drives it: C_L and k from the heater-core coolant temperature
#    and the cabin sensor of the winter fit trips; C_cab, UA, Q_int kept from step 2 unless
#    --loop-cabin-free)
# ------------------------------------------------------------------------------------------
def two_node_maps(c_cab, ua, q_int, c_loop, k, dt=DT_S):
    """``(E, G)`` of the exact step ``x_{n+1} = E x_n + G u_n`` (``u`` held over the step),
    ``dx/dt = A x + u``: ``E = exp(A dt)``, ``G = int_0^dt exp(A s) ds`` from the exponential
    of the block matrix ``[[A, I], [0, 0]] dt`` (scipy; no package code)."""
    from scipy.linalg import expm

    a = np.array([[-(ua + k) / c_cab, k / c_cab], [k / c_loop, -k / c_loop]])
    block = np.zeros((4, 4))
    block[:2, :2] = a * dt
    block[:2, 2:] = np.eye(2) * dt
    big = expm(block)
    return big[:2, :2], big[:2, 2:]


def loop_path(d, c_cab, ua, q_int, c_loop, k, share, start=0, cop_ac=0.0, q_solar=0.0):
    """Cabin and loop temperature driven by the logged heater power, from the logged cabin
    and heater-core temperatures at ``start``."""
    e, g = two_node_maps(c_cab, ua, q_int, c_loop, k)
    e00, e01, e10, e11 = (float(v) for v in e.ravel())
    g00, g01, g10, g11 = (float(v) for v in g.ravel())
    amb = d["ambient"][start:]
    u_cab = (ua * amb + q_int + q_solar - cop_ac * d["ac_W"][start:]) / c_cab
    u_loop = share * d["heater_W"][start:] / c_loop
    n = len(amb)
    cab = np.empty(n)
    loop = np.empty(n)
    x0, x1 = cabin_start(d, start), float(d["core"][start])
    for j in range(n):
        cab[j], loop[j] = x0, x1
        a0, a1 = float(u_cab[j]), float(u_loop[j])
        x0, x1 = (
            e00 * x0 + e01 * x1 + g00 * a0 + g01 * a1,
            e10 * x0 + e11 * x1 + g10 * a0 + g11 * a1,
        )
    return cab, loop


def inside_sensor(values):
    return (values > SENSOR_FLOOR_C + 0.05) & (values < SENSOR_CEILING_C - 0.05)


def cabin_start(d, start=0):
    """The cabin's start as ``evtherm validate --hvac model`` takes it: the first reading; at
    the sensor's floor, the heater-core coolant's reading or the ambient, whichever is warmer,
    capped at the floor (the core sits in the dashboard: a soaked cabin's temperature)."""
    first = float(d["cabin"][start])
    if first <= SENSOR_FLOOR_C + 0.05:
        soak = float(d["ambient"][start])
        core = float(d["core"][start]) if "core" in d else math.nan
        if math.isfinite(core):
            soak = max(soak, core)
        first = min(first, soak)
    return first


def fit_winter_loop(trips, fraction, cabin, free_cabin=False):
    """``C_L``, ``k`` (and with ``free_cabin`` ``C_cab``, ``UA``, ``Q_int``) on the cabin
    sensor (inside its range) and the heater-core temperature of the winter fit trips, each
    trip from its first sample (the core is logged from the start)."""
    c_cab0, ua0, q_int0 = cabin

    def unpack(x):
        if free_cabin:
            return x[2] * 1e5, x[3] * 100.0, x[4] * 100.0, x[0] * 1e4, x[1] * 10.0
        return c_cab0, ua0, q_int0, x[0] * 1e4, x[1] * 10.0

    def res(x):
        c_cab, ua, q_int, c_loop, k = unpack(x)
        parts = []
        for d in trips:
            cab, loop = loop_path(d, c_cab, ua, q_int, c_loop, k, 1.0 - fraction)
            ok = inside_sensor(d["cabin"])
            parts += [(cab - d["cabin"])[ok], loop - d["core"]]
        return np.concatenate(parts)

    x0 = [2.0, 5.0] + ([c_cab0 / 1e5, ua0 / 100.0, q_int0 / 100.0] if free_cabin else [])
    lo = [0.1, 0.5] + ([0.1, 0.1, 0.0] if free_cabin else [])
    hi = [20.0, 100.0] + ([50.0, 20.0, 10.0] if free_cabin else [])
    sol = least_squares(res, x0, bounds=(lo, hi), x_scale="jac")
    return unpack(sol.x)


def loop_controlled(d, cab_p, c_loop, k, share, setpoint, tau_ctrl, tau_loop, supply_max,
                    q_max, start=0):  # fmt: skip
    """The model mode with the loop: the heater tracks the supply temperature
    ``min(T + Q/k, T_sup,max)`` of the cabin's demand ``Q`` (see evtherm.params.HvacParams),
    held over each 5 s step; written out here (no package code)."""
    c_cab, ua, q_int = cab_p
    e, g = two_node_maps(c_cab, ua, q_int, c_loop, k)
    e00, e01, e10, e11 = (float(v) for v in e.ravel())
    g00, g01, g10, g11 = (float(v) for v in g.ravel())
    amb = d["ambient"][start:]
    n = len(amb)
    cab, loop, heater = np.empty(n), np.empty(n), np.empty(n)
    x0, x1 = cabin_start(d, start), float(d["core"][start])
    gain_ctrl, gain_loop = c_cab / tau_ctrl, c_loop / tau_loop
    for j in range(n):
        a = float(amb[j])
        want = ua * (x0 - a) - q_int + gain_ctrl * (setpoint - x0)
        supply = min(x0 + max(want, 0.0) / k, supply_max)
        ask = k * (x1 - x0) + gain_loop * (supply - x1)
        q_h = min(max(ask, 0.0) / share, q_max) if want > 0.0 else 0.0
        cab[j], loop[j], heater[j] = x0, x1, q_h
        u0 = (ua * a + q_int) / c_cab
        u1 = share * q_h / c_loop
        x0, x1 = (
            e00 * x0 + e01 * x1 + g00 * u0 + g01 * u1,
            e10 * x0 + e11 * x1 + g10 * u0 + g11 * u1,
        )
    return cab, loop, heater


def fit_loop_controller(trips, cab_p, c_loop, k, share, setpoint, q_max):
    """``tau_ctrl``, ``tau_loop`` and ``T_sup,max``: modelled heater power against the logged
    one (kW) on the winter fit trips."""

    def res(x):
        parts = []
        for d in trips:
            _, _, heater = loop_controlled(
                d, cab_p, c_loop, k, share, setpoint, x[0] * 100.0, x[1] * 100.0, x[2] * 10.0,
                q_max,
            )  # fmt: skip
            parts.append((heater - d["heater_W"]) / 1000.0)
        return np.concatenate(parts)

    sol = least_squares(res, [1.5, 1.0, 6.5], bounds=([0.05, 0.05, 3.0], [50.0, 50.0, 10.0]),
                        x_scale="jac")  # fmt: skip
    return float(sol.x[0] * 100.0), float(sol.x[1] * 100.0), float(sol.x[2] * 10.0)


def fit_loop_all(winter, fit, free_cabin=False):
    f = fit["heater_to_pack_fraction"]
    cabin = (fit["cabin_heat_capacity_J_K"], fit["cabin_conductance_W_K"],
             fit["cabin_internal_gain_W"])  # fmt: skip
    c_cab, ua, q_int, c_loop, k = fit_winter_loop(winter, f, cabin, free_cabin)
    tau_c, tau_l, supply = fit_loop_controller(
        winter, (c_cab, ua, q_int), c_loop, k, 1.0 - f, fit["setpoint_tracked_C"],
        fit["heater_max_W"],
    )  # fmt: skip
    return {
        "loop_cabin_heat_capacity_J_K": float(c_cab),
        "loop_cabin_conductance_W_K": float(ua),
        "loop_cabin_internal_gain_W": float(q_int),
        "loop_heat_capacity_J_K": float(c_loop),
        "heater_core_conductance_W_K": float(k),
        "loop_control_time_constant_s": tau_c,
        "loop_time_constant_s": tau_l,
        "loop_supply_max_C": supply,
    }


def evaluate_loop(fit, loop_fit, trips):
    rows = []
    f = fit["heater_to_pack_fraction"]
    cab_p = (loop_fit["loop_cabin_heat_capacity_J_K"], loop_fit["loop_cabin_conductance_W_K"],
             loop_fit["loop_cabin_internal_gain_W"])  # fmt: skip
    c_loop, k = loop_fit["loop_heat_capacity_J_K"], loop_fit["heater_core_conductance_W_K"]
    for d in trips:
        ok = inside_sensor(d["cabin"])
        cab_l, loop_l = loop_path(d, *cab_p, c_loop, k, 1.0 - f)
        cab, loop, heater = loop_controlled(
            d, cab_p, c_loop, k, 1.0 - f, fit["setpoint_tracked_C"],
            loop_fit["loop_control_time_constant_s"], loop_fit["loop_time_constant_s"],
            loop_fit["loop_supply_max_C"], fit["heater_max_W"],
        )  # fmt: skip
        mean_heater = float(np.mean(d["heater_W"]))
        rows.append(
            {
                "trip": d["name"],
                "cabin_rmse_logged_C": rmse(cab_l[ok], d["cabin"][ok]),
                "core_rmse_logged_C": rmse(loop_l, d["core"]),
                "cabin_rmse_model_C": rmse(cab[ok], d["cabin"][ok]),
                "core_rmse_model_C": rmse(loop, d["core"]),
                "heater_rmse_pct_of_mean": 100 * rmse(heater, d["heater_W"]) / mean_heater,
                "heater_energy_error_pct": 100
                * (np.sum(heater) - np.sum(d["heater_W"]))
                / np.sum(d["heater_W"]),
            }
        )
    return rows


# ------------------------------------------------------------------------------------------
# 7. the cabin's interior mass: the cabin node becomes the air the sensor reads, a third node
#    (seats, trim, glass) exchanges g (T - T_i) with it
#    C_a dT/dt = UA (T_amb - T) + Q_int + g (T_i - T) + k (T_L - T)
#    C_i dT_i/dt = g (T - T_i)
#    C_L dT_L/dt = (1 - f) P_heater - k (T_L - T)
#    (the logged heater power drives it; every cabin and loop constant refitted on the cabin
#    sensor and the heater-core temperature of the winter fit trips; the interior starts at the
#    cabin's start), then the controller (its demand holds the air against both losses) on the
#    logged heater power
# ------------------------------------------------------------------------------------------
NODES_KEYS = ("cabin_heat_capacity_J_K", "cabin_conductance_W_K", "cabin_internal_gain_W",
              "interior_heat_capacity_J_K", "interior_conductance_W_K", "loop_heat_capacity_J_K",
              "heater_core_conductance_W_K")  # fmt: skip
#: scales of the fitted values (least_squares works on values / scale) and their bounds
NODES_SCALE = (1e4, 100.0, 100.0, 1e5, 100.0, 1e4, 10.0)
NODES_LOW = (0.2, 0.1, 0.0, 0.1, 0.05, 0.1, 0.5)
NODES_HIGH = (30.0, 5.0, 5.0, 30.0, 30.0, 20.0, 100.0)


def three_node_maps(v, dt=DT_S):
    """``(E, G)`` of the exact step of the three nodes (air, interior, loop) with the inputs
    held, from the exponential of ``[[A, I], [0, 0]] dt`` (scipy; no package code)."""
    from scipy.linalg import expm

    ca, ua, _, ci, g, cl, k = (v[key] for key in NODES_KEYS)
    a = np.array([[-(ua + g + k) / ca, g / ca, k / ca], [g / ci, -g / ci, 0.0],
                  [k / cl, 0.0, -k / cl]])  # fmt: skip
    block = np.zeros((6, 6))
    block[:3, :3] = a * dt
    block[:3, 3:] = np.eye(3) * dt
    big = expm(block)
    return big[:3, :3], big[:3, 3:]


def nodes_path(d, v, share, *, controller=None):
    """Air, interior and loop temperatures from the logged cabin and heater-core temperatures
    at the start, driven by the logged heater power, or with ``controller = (setpoint,
    tau_ctrl, tau_loop, supply_max, q_max)`` by the modelled one (the package's equations:
    ``Q = UA (T - T_amb) + g (T - T_i) - Q_int + C_a/tau_ctrl (T_set - T)``, the heater
    tracking ``min(T + Q/k, T_sup,max)``). Returns ``(air, interior, loop, heater)``."""
    e, gm = three_node_maps(v)
    ca, ua, q_int, ci, g, cl, k = (v[key] for key in NODES_KEYS)
    amb = d["ambient"]
    n = len(amb)
    out = np.empty((4, n))
    x = np.array([cabin_start(d), cabin_start(d), float(d["core"][0])])
    for j in range(n):
        a = float(amb[j])
        if controller is None:
            q_h = float(d["heater_W"][j])
        else:
            setpoint, tau_c, tau_l, supply_max, q_max = controller
            want = ua * (x[0] - a) + g * (x[0] - x[1]) - q_int + ca / tau_c * (setpoint - x[0])
            supply = min(x[0] + max(want, 0.0) / k, supply_max)
            ask = k * (x[2] - x[0]) + cl / tau_l * (supply - x[2])
            q_h = min(max(ask, 0.0) / share, q_max) if want > 0.0 else 0.0
        out[:, j] = x[0], x[1], x[2], q_h
        u = np.array([(ua * a + q_int) / ca, 0.0, share * q_h / cl])
        x = e @ x + gm @ u
    return out


#: the interior's constants (fixed at 1 J/K and 0 W/K, the node decoupled, with interior off)
INTERIOR_KEYS = ("interior_heat_capacity_J_K", "interior_conductance_W_K")


def fit_winter_nodes(trips, fraction, start_values, interior=True):
    """The seven constants of :data:`NODES_KEYS` on the cabin sensor (inside its range) and the
    heater-core temperature of the winter fit trips (logged heater power); without
    ``interior`` the five of the air and the loop, the interior decoupled (``g = 0``)."""
    free = [i for i, key in enumerate(NODES_KEYS) if interior or key not in INTERIOR_KEYS]

    def unpack(x):
        v = {"interior_heat_capacity_J_K": 1.0, "interior_conductance_W_K": 0.0}
        for i, xi in zip(free, x, strict=True):
            v[NODES_KEYS[i]] = float(xi * NODES_SCALE[i])
        return v

    def res(x):
        v = unpack(x)
        parts = []
        for d in trips:
            air, _, loop, _ = nodes_path(d, v, 1.0 - fraction)
            ok = inside_sensor(d["cabin"])
            parts += [(air - d["cabin"])[ok], loop - d["core"]]
        return np.concatenate(parts)

    low = [NODES_LOW[i] for i in free]
    high = [NODES_HIGH[i] for i in free]
    x0 = [min(max(start_values[NODES_KEYS[i]] / NODES_SCALE[i], lo * 1.01), hi * 0.99)
          for i, lo, hi in zip(free, low, high, strict=True)]  # fmt: skip
    sol = least_squares(res, x0, bounds=(low, high), x_scale="jac")
    return unpack(sol.x)


def fit_nodes_controller(trips, v, share, setpoint, q_max):
    """``tau_ctrl``, ``tau_loop``, ``T_sup,max`` of the controller with the interior: the
    modelled heater power against the logged one (kW) on the winter fit trips."""

    def res(x):
        parts = []
        for d in trips:
            heater = nodes_path(d, v, share, controller=(setpoint, x[0] * 100.0, x[1] * 100.0,
                                                         x[2] * 10.0, q_max))[3]  # fmt: skip
            parts.append((heater - d["heater_W"]) / 1000.0)
        return np.concatenate(parts)

    sol = least_squares(res, [1.0, 0.6, 7.0], bounds=([0.02, 0.05, 3.0], [50.0, 50.0, 10.0]),
                        x_scale="jac")  # fmt: skip
    return float(sol.x[0] * 100.0), float(sol.x[1] * 100.0), float(sol.x[2] * 10.0)


def fit_nodes_all(winter, fit, loop_fit, interior=True):
    f = fit["heater_to_pack_fraction"]
    start = {
        "cabin_heat_capacity_J_K": 3e4,
        "cabin_conductance_W_K": loop_fit["loop_cabin_conductance_W_K"],
        "cabin_internal_gain_W": min(loop_fit["loop_cabin_internal_gain_W"], 300.0),
        "interior_heat_capacity_J_K": 1.5e5,
        "interior_conductance_W_K": 150.0,
        "loop_heat_capacity_J_K": loop_fit["loop_heat_capacity_J_K"],
        "heater_core_conductance_W_K": loop_fit["heater_core_conductance_W_K"],
    }
    v = fit_winter_nodes(winter, f, start, interior)
    tau_c, tau_l, supply = fit_nodes_controller(winter, v, 1.0 - f, fit["setpoint_tracked_C"],
                                                fit["heater_max_W"])  # fmt: skip
    return {**v, "control_time_constant_s": tau_c, "loop_time_constant_s": tau_l,
            "loop_supply_max_C": supply}  # fmt: skip


def summer_refit(summer, nodes_fit, boots, seed):
    """Step 3 (the A/C's effective COP and the solar gain on the summer fit trips) again with
    the cabin of ``nodes_fit``, its A/C maximum (the largest 99th percentile of the A/C power
    times the COP) and 95 % intervals of a bootstrap over the summer fit trips."""
    c, ua, q_int = (nodes_fit[k] for k in NODES_KEYS[:3])

    def one(trips):
        cop, q_solar = fit_summer_cabin(trips, c, ua, q_int)
        q99 = max(float(np.percentile(d["ac_W"], 99)) for d in trips)
        return {"ac_cabin_cop": cop, "solar_gain_W": q_solar, "ac_max_W": q99 * cop}

    out = one(summer)
    rng = np.random.default_rng(seed)
    reps = [one([summer[i] for i in rng.integers(0, len(summer), len(summer))])
            for _ in range(boots)]  # fmt: skip
    return out, bootstrap_intervals(out, reps)


def evaluate_nodes(fit, nodes_fit, trips):
    rows = []
    share = 1.0 - fit["heater_to_pack_fraction"]
    ctrl = (fit["setpoint_tracked_C"], nodes_fit["control_time_constant_s"],
            nodes_fit["loop_time_constant_s"], nodes_fit["loop_supply_max_C"],
            fit["heater_max_W"])  # fmt: skip
    for d in trips:
        ok = inside_sensor(d["cabin"])
        logged = nodes_path(d, nodes_fit, share)
        model = nodes_path(d, nodes_fit, share, controller=ctrl)
        mean_heater = float(np.mean(d["heater_W"]))
        rows.append({
            "trip": d["name"],
            "cabin_rmse_logged_C": rmse(logged[0][ok], d["cabin"][ok]),
            "core_rmse_logged_C": rmse(logged[2], d["core"]),
            "cabin_rmse_model_C": rmse(model[0][ok], d["cabin"][ok]),
            "core_rmse_model_C": rmse(model[2], d["core"]),
            "heater_rmse_pct_of_mean": 100 * rmse(model[3], d["heater_W"]) / mean_heater,
            "heater_energy_error_pct": 100 * (np.sum(model[3]) - np.sum(d["heater_W"]))
            / np.sum(d["heater_W"]),
        })  # fmt: skip
    return rows


# ------------------------------------------------------------------------------------------
# 8. the automatic blower: the heater core's conductance rises with the cabin's demand
#    k_eff = k + dk min(max(Q, 0)/Q_h,max, 1), Q = UA (T - T_amb) - Q_int + C/tau (T_set - T)
#    in the core's heat k_eff (T_L - T) and the supply min(T + Q/k_eff, T_sup,max); the exact
#    step keeps k in its matrix and holds the extra (k_eff - k)(T_L - T) over the step (as the
#    package does); every transient constant fitted at once in the model mode on the cabin
#    sensor, the heater-core temperature and the heater power (kW, x2) of the winter fit trips
# ------------------------------------------------------------------------------------------
BLOWER_KEYS = ("cabin_heat_capacity_J_K", "loop_heat_capacity_J_K",
               "heater_core_conductance_W_K", "blower_conductance_W_K",
               "control_time_constant_s", "loop_time_constant_s", "loop_supply_max_C")  # fmt: skip
BLOWER_SCALE = (1e4, 1e3, 10.0, 10.0, 100.0, 10.0, 10.0)
BLOWER_LOW = (1.0, 2.0, 1.0, 0.0, 0.2, 0.5, 4.0)
BLOWER_HIGH = (30.0, 50.0, 30.0, 100.0, 30.0, 50.0, 9.5)
#: weight of the heater power's residual per kW against 1 K of the cabin's and the core's: a
#: heater error of 25 % of its mean (about 0.45 kW on these trips) then counts as about 1 K,
#: half the cabin's 2 K target (the two targets' scales); with 1 the fit trips' heater RMSE
#: median is 33 % (cabin worst 1.89 C), with 2 it is 23.5 % (cabin worst 2.22 C), 3 as 2
BLOWER_HEATER_WEIGHT = 2.0


def blower_path(d, v, share, setpoint, q_max):
    """Cabin, loop and heater power of the model mode with the blower (``v``: the keys of
    :data:`BLOWER_KEYS` and ``cabin_conductance_W_K``, ``cabin_internal_gain_W``), from the
    cabin's start as ``validate`` takes it and the logged heater core; 5 s steps, written out
    here (no package code). Returns ``(cabin, loop, heater)``."""
    ca, ua, q_int = (
        v["cabin_heat_capacity_J_K"],
        v["cabin_conductance_W_K"],
        v["cabin_internal_gain_W"],
    )
    cl, k, dk = (
        v["loop_heat_capacity_J_K"],
        v["heater_core_conductance_W_K"],
        v["blower_conductance_W_K"],
    )
    tau_c, tau_l, supply_max = (v[key] for key in BLOWER_KEYS[4:])
    e, g = two_node_maps(ca, ua, q_int, cl, k)
    amb = d["ambient"]
    n = len(amb)
    out = np.empty((3, n))
    x = np.array([cabin_start(d), float(d["core"][0])])
    for j in range(n):
        a = float(amb[j])
        want = ua * (x[0] - a) - q_int + ca / tau_c * (setpoint - x[0])
        k_eff = k + dk * min(max(want, 0.0) / q_max, 1.0)
        supply = min(x[0] + max(want, 0.0) / k_eff, supply_max)
        ask = k_eff * (x[1] - x[0]) + cl / tau_l * (supply - x[1])
        q_h = min(max(ask, 0.0) / share, q_max) if want > 0.0 else 0.0
        extra = (k_eff - k) * (x[1] - x[0])
        out[:, j] = x[0], x[1], q_h
        u = np.array([(ua * a + q_int + extra) / ca, (share * q_h - extra) / cl])
        x = e @ x + g @ u
    return out


def fit_blower(trips, fit, nodes_off, blower=True, heater_weight=BLOWER_HEATER_WEIGHT):
    """The constants of :data:`BLOWER_KEYS` (without ``blower``: ``dk = 0``, the rest free) on
    the cabin sensor (inside its range), the heater core and the heater power (kW) of the
    winter fit trips; ``UA_cab`` and ``Q_int`` from step 7 with the interior off."""
    share = 1.0 - fit["heater_to_pack_fraction"]
    setpoint, q_max = fit["setpoint_tracked_C"], fit["heater_max_W"]
    fixed = {"cabin_conductance_W_K": nodes_off["cabin_conductance_W_K"],
             "cabin_internal_gain_W": nodes_off["cabin_internal_gain_W"],
             "blower_conductance_W_K": 0.0}  # fmt: skip
    free = [i for i, key in enumerate(BLOWER_KEYS) if blower or key != "blower_conductance_W_K"]

    def unpack(x):
        v = dict(fixed)
        for i, xi in zip(free, x, strict=True):
            v[BLOWER_KEYS[i]] = float(xi * BLOWER_SCALE[i])
        return v

    def res(x):
        v = unpack(x)
        parts = []
        for d in trips:
            cab, loop, heater = blower_path(d, v, share, setpoint, q_max)
            ok = inside_sensor(d["cabin"])
            parts += [
                (cab - d["cabin"])[ok],
                loop - d["core"],
                heater_weight * (heater - d["heater_W"]) / 1000.0,
            ]
        return np.concatenate(parts)

    start = {**nodes_off, "blower_conductance_W_K": 30.0}
    low = [BLOWER_LOW[i] for i in free]
    high = [BLOWER_HIGH[i] for i in free]
    x0 = [min(max(start[BLOWER_KEYS[i]] / BLOWER_SCALE[i], lo * 1.01 + 1e-3), hi * 0.99)
          for i, lo, hi in zip(free, low, high, strict=True)]  # fmt: skip
    sol = least_squares(res, x0, bounds=(low, high), x_scale="jac")
    return {**unpack(sol.x), "cost": float(np.sum(sol.fun**2))}


def evaluate_blower(fit, v, trips):
    share = 1.0 - fit["heater_to_pack_fraction"]
    rows = []
    for d in trips:
        ok = inside_sensor(d["cabin"])
        cab, loop, heater = blower_path(d, v, share, fit["setpoint_tracked_C"],
                                        fit["heater_max_W"])  # fmt: skip
        rows.append({
            "trip": d["name"],
            "cabin_rmse_model_C": rmse(cab[ok], d["cabin"][ok]),
            "core_rmse_model_C": rmse(loop, d["core"]),
            "heater_rmse_pct_of_mean": 100 * rmse(heater, d["heater_W"]) / np.mean(d["heater_W"]),
            "heater_energy_error_pct": 100 * (np.sum(heater) - np.sum(d["heater_W"]))
            / np.sum(d["heater_W"]),
        })  # fmt: skip
    return rows


# ------------------------------------------------------------------------------------------
# 1, 4 through the package (the pack model with R(T) is the package's)
# ------------------------------------------------------------------------------------------
FRACTION_GRID = np.round(np.arange(0.0, 0.2001, 0.01), 3)
CHILLER_GRID_W = np.arange(0.0, 3001.0, 100.0)
PRESET = "bmw-i3-60ah"


def _package():
    import sys

    sys.path.insert(0, str(ROOT / "src"))
    from evtherm import load_params
    from evtherm.io import load_bmw_i3_tum
    from evtherm.validate import validate_drive

    return load_params, load_bmw_i3_tum, validate_drive


ROWS: dict[str, int] = {}


def engine_sse(data: Path, trip: str, values: list[dict]) -> np.ndarray:
    """Sum of squared pack-temperature errors of ``trip`` from its current, per value set
    (the trip's row count goes to :data:`ROWS`)."""
    load_params, load_i3, validate_drive = _package()
    drive = load_i3(data / f"{trip}.csv.gz")
    base = load_params(PRESET)
    ROWS[trip] = len(drive.data)
    out = []
    for v in values:
        m = validate_drive(drive, base.with_values(v), "current").metrics
        out.append(m["temperature_rmse_C"] ** 2 * len(drive.data))
    return np.array(out)


def grid_minimum(grid: np.ndarray, sse: np.ndarray) -> float:
    """The minimum of a sampled curve, refined by the parabola through its three points."""
    k = int(np.argmin(sse))
    if 0 < k < len(grid) - 1:
        y0, y1, y2 = sse[k - 1], sse[k], sse[k + 1]
        h = grid[1] - grid[0]
        den = y0 - 2 * y1 + y2
        if den > 0:
            return float(grid[k] + 0.5 * h * (y0 - y2) / den)
    return float(grid[k])


CHILLER_VALUES = {
    "btms.cooling_setpoint_C": 29.0,
    "btms.hysteresis_K": 2.0,
    "btms.cop_cooling": 1.0,
}


def fit_all(winter, summer, a07, fraction_sse, chiller_sse):
    names = [d["name"] for d in winter]
    f = grid_minimum(FRACTION_GRID, sum(fraction_sse[n] for n in names))
    c_cab, ua, q_int = fit_winter_cabin(winter, f)
    cop_ac, q_solar = fit_summer_cabin(summer, c_cab, ua, q_int)
    q_chiller = grid_minimum(CHILLER_GRID_W, chiller_sse)
    chill = chill_mask(a07)
    ac_on = float(np.mean(a07["ac_W"][chill > 0])) if chill.any() else math.nan
    steady = np.concatenate([d["cabin"][len(d["cabin"]) // 2 :] for d in winter])
    setpoint = float(np.median(steady))
    q_max = float(np.median([np.percentile(d["heater_W"], 99) for d in winter]))
    tau = fit_controller(winter, c_cab, ua, q_int, 1.0 - f, setpoint, q_max)
    return {
        "heater_to_pack_fraction": f,
        "cabin_heat_capacity_J_K": c_cab,
        "cabin_conductance_W_K": ua,
        "cabin_internal_gain_W": q_int,
        "ac_cabin_cop": cop_ac,
        "solar_gain_W": q_solar,
        "chiller_heat_W": q_chiller,
        "chiller_share_of_ac": q_chiller / (cop_ac * ac_on) if cop_ac > 0 else math.nan,
        "setpoint_tracked_C": setpoint,
        "heater_max_W": q_max,
        "control_time_constant_s": tau,
    }


def rmse(a, b):
    return float(np.sqrt(np.mean((np.asarray(a) - np.asarray(b)) ** 2)))


def evaluate(fit, trips, *, winter):
    rows = []
    f = fit["heater_to_pack_fraction"]
    for d in trips:
        s = usable_start(d)
        if s is None:
            continue
        c, ua, qi = (
            fit["cabin_heat_capacity_J_K"],
            fit["cabin_conductance_W_K"],
            fit["cabin_internal_gain_W"],
        )
        if winter:
            logged = cabin_path(d, c, ua, qi, 1.0 - f, start=s)
            cab, heater = controlled(
                d, c, ua, qi, 1.0 - f, fit["setpoint_tracked_C"],
                fit["control_time_constant_s"], fit["heater_max_W"], start=s,
            )  # fmt: skip
            mean_heater = float(np.mean(d["heater_W"][s:]))
            rows.append(
                {
                    "trip": d["name"],
                    "cabin_rmse_logged_C": rmse(logged, d["cabin"][s:]),
                    "cabin_rmse_model_C": rmse(cab, d["cabin"][s:]),
                    "heater_rmse_pct_of_mean": 100 * rmse(heater, d["heater_W"][s:]) / mean_heater,
                    "heater_energy_error_pct": 100
                    * (np.sum(heater) - np.sum(d["heater_W"][s:]))
                    / np.sum(d["heater_W"][s:]),
                }
            )
        else:
            logged = cabin_path(
                d, c, ua, qi, 1.0, fit["ac_cabin_cop"], fit["solar_gain_W"], start=s
            )
            meas = d["cabin"][s:]
            ok = meas < SENSOR_CEILING_C - 0.05
            rows.append({"trip": d["name"], "cabin_rmse_logged_C": rmse(logged[ok], meas[ok])})
    return rows


def bootstrap_intervals(fit: dict, boots: list[dict]) -> dict:
    """``{key: [2.5 %, 97.5 %]}`` percentiles of each fitted value over the bootstrap
    replicates (NaN with none)."""
    return {
        k: [float(np.percentile([b[k] for b in boots], q)) if boots else math.nan
            for q in (2.5, 97.5)]
        for k in fit
    }  # fmt: skip


def bound_note(key, value, keys, low, high, scale):
    """``"  (at its bound)"`` when ``value`` of fitted ``key`` sits within 0.1 % of its lower or
    upper bound (``low[i]*scale[i]``, ``high[i]*scale[i]`` for ``key = keys[i]``), else ``""``
    (a key outside ``keys`` has no bound)."""
    if key not in keys:
        return ""
    i = keys.index(key)
    lo, hi = low[i] * scale[i], high[i] * scale[i]
    return "  (at its bound)" if value <= lo * 1.001 or value >= hi * 0.999 else ""


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--data", type=Path, default=ROOT.parent / "shared" / "data" / "bmw-i3-tum")
    ap.add_argument("--boot", type=int, default=100, help="bootstrap replicates over trips")
    ap.add_argument("--json", type=Path, default=None, help="write the results here")
    ap.add_argument("--seed", type=int, default=12)
    ap.add_argument(
        "--loop-boot", type=int, default=20,
        help="bootstrap replicates of the heater loop's fit (about 8 s each)",
    )  # fmt: skip
    ap.add_argument(
        "--nodes-boot", type=int, default=20,
        help="bootstrap replicates of the interior mass's fit (step 7, about 20 s each)",
    )  # fmt: skip
    ap.add_argument(
        "--blower-boot", type=int, default=20,
        help="bootstrap replicates of the blower's fit (step 8, about 10 s each)",
    )  # fmt: skip
    ap.add_argument(
        "--loop-cabin-free", action="store_true",
        help="refit the cabin's capacity, conductance and gain with the heater loop too",
    )  # fmt: skip
    args = ap.parse_args(argv)
    trips = {t: load(args.data, t) for t in SUMMER_FIT + SUMMER_VAL + WINTER_FIT + WINTER_VAL}
    winter = [trips[t] for t in WINTER_FIT]
    summer = [trips[t] for t in SUMMER_FIT]
    a07 = trips["TripA07"]
    fraction_sse = {
        t: engine_sse(args.data, t, [{"hvac.heater_to_pack_fraction": f} for f in FRACTION_GRID])
        for t in WINTER_FIT + WINTER_VAL
    }
    chiller_sse = engine_sse(
        args.data, "TripA07", [CHILLER_VALUES | {"btms.cooling_power_W": q} for q in CHILLER_GRID_W]
    )
    fit = fit_all(winter, summer, a07, fraction_sse, chiller_sse)
    rng = np.random.default_rng(args.seed)
    boots = []
    for _ in range(args.boot):
        w = [winter[i] for i in rng.integers(0, len(winter), len(winter))]
        s = [summer[i] for i in rng.integers(0, len(summer), len(summer))]
        boots.append(fit_all(w, s, a07, fraction_sse, chiller_sse))
    intervals = bootstrap_intervals(fit, boots)
    print(f"{'parameter':28s} {'value':>12s}   95 % interval (bootstrap over trips, n={args.boot})")
    for k, v in fit.items():
        lo, hi = intervals[k]
        print(f"{k:28s} {v:12.4g}   [{lo:.4g}, {hi:.4g}]")
    n_rows = ROWS
    pack = {}
    for t in WINTER_FIT + WINTER_VAL:
        curve = fraction_sse[t]
        at_fit = float(np.interp(fit["heater_to_pack_fraction"], FRACTION_GRID, curve))
        pack[t] = {
            "pack_rmse_C": math.sqrt(at_fit / n_rows[t]),
            "pack_rmse_no_heating_C": math.sqrt(curve[0] / n_rows[t]),
        }
    print("\npack temperature RMSE from current (package), heater share f / none:")
    for t, v in pack.items():
        tag = "fit" if t in WINTER_FIT else "val"
        print(f"  {t} ({tag}): {v['pack_rmse_C']:.3f} / {v['pack_rmse_no_heating_C']:.3f} C")
    at_q = float(np.interp(fit["chiller_heat_W"], CHILLER_GRID_W, chiller_sse))
    pack["TripA07"] = {
        "pack_rmse_C": math.sqrt(at_q / ROWS["TripA07"]),
        "pack_rmse_no_chiller_C": math.sqrt(chiller_sse[0] / ROWS["TripA07"]),
    }
    print(
        f"  TripA07 (chiller): {pack['TripA07']['pack_rmse_C']:.3f} C, "
        f"without {pack['TripA07']['pack_rmse_no_chiller_C']:.3f} C"
    )
    # 6. the heater loop (hvac.heater_loop): on the winter fit trips, intervals from the same
    # bootstrap over trips
    loop_fit = fit_loop_all(winter, fit, args.loop_cabin_free)
    rng = np.random.default_rng(args.seed + 1)
    loop_boots = []
    for _ in range(args.loop_boot):
        w = [winter[i] for i in rng.integers(0, len(winter), len(winter))]
        loop_boots.append(fit_loop_all(w, fit, args.loop_cabin_free))
    loop_intervals = bootstrap_intervals(loop_fit, loop_boots)
    print(f"\nheater loop ({'cabin refitted' if args.loop_cabin_free else 'cabin of step 2'}):")
    for k, v in loop_fit.items():
        lo, hi = loop_intervals[k]
        print(f"{k:30s} {v:12.4g}   [{lo:.4g}, {hi:.4g}]")
    # 7. the cabin's interior mass (hvac.interior_*): three nodes on the winter fit trips, and
    # the same refit with the interior off (two nodes), intervals from the same bootstrap over
    # trips
    report = {}
    for tag, interior in (("interior", True), ("interior_off", False)):
        nodes_fit = fit_nodes_all(winter, fit, loop_fit, interior)
        rng = np.random.default_rng(args.seed + 2)
        nodes_boots = []
        for _ in range(args.nodes_boot):
            w = [winter[i] for i in rng.integers(0, len(winter), len(winter))]
            nodes_boots.append(fit_nodes_all(w, fit, loop_fit, interior))
        nodes_intervals = bootstrap_intervals(nodes_fit, nodes_boots)
        print(f"\n{tag} (step 7, every cabin and loop constant refitted):")
        for k, v in nodes_fit.items():
            if not interior and k in INTERIOR_KEYS:
                continue
            lo, hi = nodes_intervals[k]
            at_bound = bound_note(k, v, NODES_KEYS, NODES_LOW, NODES_HIGH, NODES_SCALE)
            print(f"{k:30s} {v:12.4g}   [{lo:.4g}, {hi:.4g}]{at_bound}")
        if not interior:
            summer_fit, summer_intervals = summer_refit(summer, nodes_fit, args.boot, args.seed + 3)
            print("  with this cabin, step 3 again on the summer fit trips:")
            for k, v in summer_fit.items():
                lo, hi = summer_intervals[k]
                print(f"  {k:28s} {v:12.4g}   [{lo:.4g}, {hi:.4g}]")
            report |= {"interior_off_summer": summer_fit,
                       "interior_off_summer_interval_95": summer_intervals}  # fmt: skip
        report |= {
            tag: nodes_fit,
            f"{tag}_interval_95": nodes_intervals,
            f"{tag}_winter_fit": evaluate_nodes(fit, nodes_fit, winter),
            f"{tag}_winter_validation": evaluate_nodes(
                fit, nodes_fit, [trips[t] for t in WINTER_VAL]
            ),
        }
    # 8. the automatic blower: the model mode fitted at once (UA and Q_int of step 7 with the
    # interior off), and the same fit without the blower
    nodes_off = report["interior_off"]
    for tag, on in (("blower", True), ("blower_off", False)):
        b_fit = fit_blower(winter, fit, nodes_off, on)
        rng = np.random.default_rng(args.seed + 4)
        b_boots = []
        for _ in range(args.blower_boot if on else 0):
            w = [winter[i] for i in rng.integers(0, len(winter), len(winter))]
            b_boots.append(fit_blower(w, fit, nodes_off, on))
        b_intervals = bootstrap_intervals(b_fit, b_boots)
        print(f"\n{tag} (step 8, model mode fitted at once; cost {b_fit['cost']:.0f}):")
        for k, v in b_fit.items():
            if k == "cost" or (not on and k == "blower_conductance_W_K"):
                continue
            lo, hi = b_intervals[k]
            at_bound = bound_note(k, v, BLOWER_KEYS, BLOWER_LOW, BLOWER_HIGH, BLOWER_SCALE)
            print(f"{k:30s} {v:12.4g}   [{lo:.4g}, {hi:.4g}]{at_bound}")
        report |= {
            tag: b_fit,
            f"{tag}_interval_95": b_intervals,
            f"{tag}_winter_fit": evaluate_blower(fit, b_fit, winter),
            f"{tag}_winter_validation": evaluate_blower(fit, b_fit, [trips[t] for t in WINTER_VAL]),
        }
        if on:
            summer_fit, summer_intervals = summer_refit(
                summer, {**nodes_off, "cabin_heat_capacity_J_K": b_fit["cabin_heat_capacity_J_K"]},
                args.boot, args.seed + 3,
            )  # fmt: skip
            print("  with this cabin, step 3 again on the summer fit trips:")
            for k, v in summer_fit.items():
                lo, hi = summer_intervals[k]
                print(f"  {k:28s} {v:12.4g}   [{lo:.4g}, {hi:.4g}]")
            report |= {"blower_summer": summer_fit, "blower_summer_interval_95": summer_intervals}
    report |= {
        "heater_loop": loop_fit,
        "heater_loop_interval_95": loop_intervals,
        "heater_loop_winter_fit": evaluate_loop(fit, loop_fit, winter),
        "heater_loop_winter_validation": evaluate_loop(
            fit, loop_fit, [trips[t] for t in WINTER_VAL]
        ),
        "fit": fit,
        "pack_from_current": pack,
        "interval_95": intervals,
        "bootstrap": args.boot,
        "winter_fit": evaluate(fit, winter, winter=True),
        "winter_validation": evaluate(fit, [trips[t] for t in WINTER_VAL], winter=True),
        "summer_fit": evaluate(fit, summer, winter=False),
        "summer_validation": evaluate(fit, [trips[t] for t in SUMMER_VAL], winter=False),
    }
    for part in ("winter_fit", "winter_validation", "summer_fit", "summer_validation",
                 "heater_loop_winter_fit", "heater_loop_winter_validation",
                 "interior_winter_fit", "interior_winter_validation",
                 "interior_off_winter_fit", "interior_off_winter_validation",
                 "blower_winter_fit", "blower_winter_validation",
                 "blower_off_winter_fit", "blower_off_winter_validation"):  # fmt: skip
        print(f"\n{part}:")
        for r in report[part]:
            cells = (f"{k}={v:.3f}" if isinstance(v, float) else v for k, v in r.items())
            print("  " + "  ".join(cells))
    if args.json:
        args.json.write_text(json.dumps(report, indent=1))


if __name__ == "__main__":
    main()

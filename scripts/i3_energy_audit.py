"""What the BMW i3 logs can and cannot tell about a trip's battery energy from its speed.

Usage (from the project root, with ``../shared/data``)::

    python3 scripts/i3_energy_audit.py [--data ../shared/data/bmw-i3-tum]

Issue 11's i3 targets (energy from speed within 3 % median, 8 % worst on the summer validation
trips) are measured against ``sum(U i dt)``. This script checks the logs behind that number,
with its own NumPy (the trips read by pandas, 10 Hz averaged to 1 s bins; the package's
loader only where said), and prints the tables of docs/validation.md ("The i3 energy audit"):

1. the measured energy itself: charge against the logged SOC (Ah per SOC point), time steps;
2. the heater channel: the bursts :func:`evtherm.io.bmw_i3.remove_heater_glitches` finds in
   the logged channel, what the battery power does during them, and what the LIN channel (the
   heater's own voltage times current, in four summer trips) reads there;
3. the power at standstill net of the (cleaned) heater and A/C power: the 12 V and idle load;
4. the **motor torque channel** ``Motor Torque [Nm]``: the mechanical power at the motor,
   ``P_m = T v G / r`` (i3 gear ratio G = 9.665, tyre rolling radius r = 0.35 m, 155/70 R19),
   is logged in every trip. A road-load model ``(k M a + M g (mu f(T_amb) cos + sin) + 1/2
   rho C_D A_f v^2) v`` fitted to ``P_m`` on the summer fit trips, then each trip's energy
   error of that road load alone: the part of a from-speed prediction no powertrain or
   battery model can remove (wind, payload, road surface, the grade between the logged
   elevation points);
5. the electrical side: ``P_b - P_hvac`` against ``P_m`` (one linear fit), each trip's error;
6. TripB13 against the other winter trips, channel by channel;
7. the cold road load against the time into the trip: the excess rolling resistance of the
   winter trips over the summer road load in 5-minute bins, then a warm-up of the cold term
   (a tyre and drivetrain warming over the distance driven, from a cold soak) fitted on the
   winter fit trips against the constant cold term of item 4 on the validation trips;
8. the pack temperature channel (session 11, issue 12's pack worst max): it reads whole
   degrees, so two upward steps of the reading, into level ``L`` at ``t_a`` and into ``L + m``
   at ``t_b``, mean the sensed temperature rose by ``m`` C in ``t_b - t_a``; the most a lumped
   pack can warm in that time is its ohmic heat with the measured current and no loss at all,
   ``sum(R(T) i^2 dt) / C`` (the preset's heat resistance and Arrhenius factor at ``L - 1``,
   the colder end, so a larger R: an upper bound). Each trip's fastest rise against that bound.
"""

from __future__ import annotations

import argparse
import math
import sys
from pathlib import Path

import numpy as np
import pandas as pd
from scipy.optimize import least_squares

try:
    import evtherm  # noqa: F401
except ImportError:  # running from a source checkout without an installed package
    sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "src"))

from evtherm.io.bmw_i3 import heater_is_stale, remove_heater_glitches

SUMMER_FIT = [f"TripA{n:02d}" for n in range(1, 25, 2)]
SUMMER_VAL = [f"TripA{n:02d}" for n in range(2, 25, 2)]
WINTER_FIT = [f"TripB{n}" for n in ("02", "05", "11", "16", "18", "20", "22", "24")]
WINTER_VAL = [f"TripB{n}" for n in ("03", "06", "13", "17", "19", "21", "23")]
GEAR_RATIO, TYRE_RADIUS_M = 9.665, 0.35
K_ROT, AREA_M2, G, R_AIR, KELVIN = 1.05, 2.38, 9.81, 287.05, 273.0
CAPACITY_AH = 61.75


def _col(df: pd.DataFrame, start: str) -> np.ndarray | None:
    for c in df.columns:
        if c.startswith(start):
            return df[c].to_numpy(float)
    return None


def load(folder: Path) -> dict[str, dict]:
    trips = {}
    for path in sorted(folder.glob("Trip*.csv.gz")):
        df = pd.read_csv(path, sep=";", encoding="latin-1")
        t = _col(df, "Time")
        lin = _col(df, "Heating Power LIN")
        heater = lin if lin is not None else 1000.0 * _col(df, "Heating Power CAN")
        cleaned, n_glitch = remove_heater_glitches(heater, t)
        stale = heater_is_stale(cleaned, t)[0]
        raw = {
            "v": _col(df, "Velocity") / 3.6,
            "elev": _col(df, "Elevation"),
            "tq": _col(df, "Motor Torque"),
            "U": _col(df, "Battery Voltage"),
            "I": -_col(df, "Battery Current"),  # positive = discharge
            "soc": _col(df, "SoC"),
            "heater_raw": heater,
            "heater": cleaned,
            "ac": 1000.0 * _col(df, "AirCon Power"),
            "amb": _col(df, "Ambient Temperature"),
            "lin": lin,
            "ax": _col(df, "Longitudinal Acceleration"),
            "pack": _col(df, "Battery Temperature"),
        }
        bins = np.floor(t + 1e-6).astype(int)
        bins -= bins[0]
        count = np.bincount(bins)
        one = {k: np.bincount(bins, weights=np.nan_to_num(x)) / count
               for k, x in raw.items() if x is not None}  # fmt: skip
        one["t"] = np.arange(len(count), dtype=float)
        one["P"] = np.bincount(bins, weights=raw["U"] * raw["I"]) / count
        one["hvac"] = one["ac"] + (0.0 if stale else one["heater"])
        trips[path.name[:7]] = {"raw": raw, "t10": t, "glitches": n_glitch, "stale": stale,
                                "one": one, "can": _col(df, "Heating Power CAN")}  # fmt: skip
    return trips


def energy_Wh(p: np.ndarray) -> float:
    return float(np.sum(p[:-1])) / 3600.0  # 1 s bins


def grade(one: dict) -> np.ndarray:
    """Grade from the logged elevation over the distance, 100 m centred window."""
    s = np.concatenate([[0.0], np.cumsum(one["v"][:-1])])
    z = one["elev"]
    lo = np.interp(s - 50.0, s, z)
    hi = np.interp(s + 50.0, s, z)
    span = np.clip(s + 50.0, 0, s[-1]) - np.clip(s - 50.0, 0, s[-1])
    return np.where(span > 25.0, (hi - lo) / np.maximum(span, 1e-9), 0.0)


def road_power(x, one: dict) -> np.ndarray:
    mu, c_d, mass, k_t = x
    v = one["v"]
    a = np.concatenate([[0.0], np.diff(v)])
    g = one["grade"]
    hyp = np.sqrt(1.0 + g * g)
    rho = 101325.0 * (1.0 - 2.25577e-5 * one["elev"]) ** 5.25588 / (R_AIR * (one["amb"] + KELVIN))
    cold = np.maximum(0.0, 1.0 + k_t * (25.0 - one["amb"]))
    force = (K_ROT * mass * a + mass * G * g / hyp + np.where(v > 0, mass * G * mu * cold / hyp, 0)
             + 0.5 * c_d * AREA_M2 * rho * v * v)  # fmt: skip
    return force * v


def fit_power(power, trips: dict, names: list[str], x0, lo, hi) -> np.ndarray:
    """``q`` of ``power(q, one)`` fitted to the motor power ``P_m`` of the trips ``names``:
    every second's residual (kW, each trip weighted by its length) and each trip's energy
    error (30 times its share of the battery energy)."""

    def residuals(q):
        out = []
        for n in names:
            one = trips[n]["one"]
            pw = power(q, one)
            out.append((pw - one["Pm"]) / 1000.0 / math.sqrt(pw.size))
            e = (energy_Wh(pw) - energy_Wh(one["Pm"])) / energy_Wh(one["P"])
            out.append([30.0 * e])
        return np.concatenate(out)

    return least_squares(residuals, x0, bounds=(lo, hi)).x


def fit_road(trips: dict, names: list[str], with_cold: bool) -> np.ndarray:
    x0, lo, hi = [0.01, 0.28, 1400.0], [0.0, 0.1, 1000.0], [0.05, 0.6, 2000.0]
    if with_cold:
        x0, lo, hi = x0 + [0.0], lo + [0.0], hi + [0.1]
        return fit_power(road_power, trips, names, x0, lo, hi)
    q = fit_power(lambda q, one: road_power([*q, 0.0], one), trips, names, x0, lo, hi)
    return np.array([*q, 0.0])


def warm_road_power(q, x, one: dict) -> np.ndarray:
    """:func:`road_power` of the summer road load ``x`` with a rolling resistance in the cold
    that fades as the car warms up: ``mu (1 + k max(0, 25 C - T_amb) (f + (1 - f) exp(-s/s0)))``,
    ``s`` the distance driven since the start; ``q = (k [1/K], f, s0 [km])``."""
    k, f, s0 = q
    mu, _, mass, _ = x
    v = one["v"]
    s = np.concatenate([[0.0], np.cumsum(v[:-1])])
    fade = f + (1.0 - f) * np.exp(-s / (1000.0 * s0))
    cold = np.maximum(0.0, 1.0 + k * np.maximum(0.0, 25.0 - one["amb"]) * fade)
    hyp = np.sqrt(1.0 + one["grade"] ** 2)
    rolling = np.where(v > 0, mass * G * mu / hyp, 0.0) * v
    return road_power([*x[:3], 0.0], one) + rolling * (cold - 1.0)


def fit_warm(trips: dict, names: list[str], x) -> np.ndarray:
    """:func:`warm_road_power`'s ``q`` fitted to ``P_m`` on ``names`` (:func:`fit_power`)."""
    return fit_power(lambda q, one: warm_road_power(q, x, one), trips, names,
                     [0.03, 0.3, 5.0], [0, 0, 0.1], [0.2, 1, 100])  # fmt: skip


def summary(values: dict[str, float]) -> str:
    a = np.abs(np.array(list(values.values())))
    return f"median |.| {np.median(a):.2f} %, worst {a.max():.2f} %"


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--data", type=Path, default=Path("../shared/data/bmw-i3-tum"))
    args = parser.parse_args(argv)
    if not args.data.is_dir() or not any(args.data.glob("Trip*.csv.gz")):
        print(f"error: --data {args.data}: no Trip*.csv.gz files there", file=sys.stderr)
        return 2
    trips = load(args.data)
    for tr in trips.values():
        one = tr["one"]
        one["grade"] = grade(one)
        one["Pm"] = one["tq"] * one["v"] * GEAR_RATIO / TYRE_RADIUS_M

    print("== 1. measured energy: charge against the logged SOC, time steps")
    ratio = {}
    for n, tr in trips.items():
        raw = tr["raw"]
        dt = np.diff(tr["t10"])
        ah = float(np.sum(raw["I"][:-1] * dt)) / 3600.0
        dsoc = float(np.nanmean(raw["soc"][:50]) - np.nanmean(raw["soc"][-50:]))
        ratio[n] = ah / dsoc
        if dt.min() <= 0 or dt.max() > 0.15:
            print(f"   {n}: time steps {dt.min():.3f}-{dt.max():.3f} s")
    overview = pd.read_csv(args.data / "overview.csv").set_index("Trip")["Distance [km]"]
    gap = max(abs(float(np.sum(tr["one"]["v"][:-1])) / 1000.0 - overview[n])
              for n, tr in trips.items())  # fmt: skip
    print(f"   distance from speed against overview.csv: largest difference {gap:.3f} km")
    r = np.array(list(ratio.values()))
    odd = {n: f"{x:.3f}" for n, x in ratio.items() if abs(x / np.median(r) - 1) > 0.03}
    print(
        f"   Ah per SOC point: median {np.median(r):.4f} ({100 * np.median(r):.2f} Ah per 100 %, "
        f"preset {CAPACITY_AH} Ah); beyond 3 % of it: {odd}; every step 0.1 s, none repeated"
    )

    print("== 2. heater channel: bursts of the logged reading")
    print(
        "| trip | bursts | energy [Wh] | share of the battery energy [%] | battery power step / "
        "heater step (median) | LIN channel during the bursts [W] | stale |"
    )
    print("|---|---|---|---|---|---|---|")
    for n, tr in trips.items():
        raw = tr["raw"]
        h, hc = raw["heater_raw"], raw["heater"]
        if tr["glitches"] == 0 and not tr["stale"]:
            continue
        burst = h != hc
        e = float(np.sum((h - hc)[:-1] * np.diff(tr["t10"]))) / 3600.0
        p = raw["U"] * raw["I"]
        steps = []
        edges = np.flatnonzero(np.diff(burst.astype(int)) == 1) + 1
        for s in edges:
            stop = s + int(np.argmax(~burst[s:])) if (~burst[s:]).any() else len(burst)
            if s >= 10 and stop + 10 < len(p):
                around = 0.5 * (p[s - 10 : s].mean() + p[stop : stop + 10].mean())
                steps.append((p[s:stop].mean() - around) / (h[s:stop] - hc[s:stop]).mean())
        lin = "-" if raw["lin"] is None or not burst.any() else f"{raw['lin'][burst].max():.0f}"
        e_b = energy_Wh(tr["one"]["P"])
        print(
            f"| {n} | {tr['glitches']} | {e:.1f} | {100 * e / e_b:.1f} | "
            f"{np.median(steps) if steps else float('nan'):+.3f} | {lin} | {tr['stale']} |"
        )
    print("   (winter trips: no burst)" if all(trips[n]["glitches"] == 0 for n in trips
                                             if n.startswith("TripB")) else "")  # fmt: skip

    steps = {n: float(np.max(np.diff(tr["raw"]["heater_raw"]))) for n, tr in trips.items()
             if tr["glitches"] == 0}  # fmt: skip
    print("   largest rise of the heater reading in one sample, trips without a burst [W]: "
          + ", ".join(f"{n[4:]} {x:.0f}" for n, x in steps.items()))  # fmt: skip
    for n, tr in trips.items():
        raw = tr["raw"]
        if raw["lin"] is None or not n.startswith("TripA"):
            continue
        can = 1000.0 * tr["can"]
        cleaned, count = remove_heater_glitches(can, tr["t10"])
        burst = can != cleaned
        if count:
            print(f"   {n}: {count} bursts in the CAN channel; the LIN channel reads at most "
                  f"{raw['lin'][burst].max():.0f} W during them")  # fmt: skip

    print("== 3. standstill: battery power net of the cleaned heater and A/C power [W]")
    still = {}
    for n, tr in trips.items():
        one = tr["one"]
        at = one["v"] == 0.0
        if at.sum() >= 10:
            still[n] = float(np.mean((one["P"] - one["hvac"])[at]))
    for season, key in (("summer", "TripA"), ("winter", "TripB")):
        vals = {n: x for n, x in still.items() if n.startswith(key)}
        print(
            f"   {season}: median {np.median(list(vals.values())):.0f} W; "
            + ", ".join(f"{n[4:]} {x:.0f}" for n, x in vals.items())
        )

    print("== 4. road load against the motor torque channel (P_m = T v G / r)")
    x = fit_road(trips, SUMMER_FIT, with_cold=False)
    print(f"   fit on the summer fit trips: mu {x[0]:.4f}, C_D {x[1]:.3f}, M {x[2]:.0f} kg")
    road = {n: 100.0 * (energy_Wh(road_power(x, tr["one"])) - energy_Wh(tr["one"]["Pm"]))
            / energy_Wh(tr["one"]["P"]) for n, tr in trips.items()}  # fmt: skip
    groups = (("summer fit", SUMMER_FIT), ("summer validation", SUMMER_VAL),
              ("winter fit", WINTER_FIT), ("winter validation", WINTER_VAL))  # fmt: skip
    for title, names in groups:
        sub = {n: road[n] for n in names}
        print(
            f"   {title}: road-load energy error [% of the battery energy] {summary(sub)}; "
            + ", ".join(f"{n[4:]} {v:+.1f}" for n, v in sub.items())
        )
    # the longitudinal accelerometer reads dv/dt + g sin(alpha) + bias: the climb it gives,
    # with each trip's bias fitted to the logged net elevation, then with one median bias
    bias, climb = {}, {}
    for n, tr in trips.items():
        one = tr["one"]
        sin = (one["ax"] - np.concatenate([[0.0], np.diff(one["v"])])) / G
        dist = float(np.sum(one["v"][:-1]))
        logged = float(one["elev"][-1] - one["elev"][0])
        bias[n] = G * (float(np.sum((one["v"] * sin)[:-1])) - logged) / dist
        climb[n] = (sin, dist, logged)
    b_med = float(np.median([bias[n] for n in SUMMER_FIT + SUMMER_VAL if n != "TripA04"]))
    print(
        f"   accelerometer bias (fitted to the logged net elevation), summer median "
        f"{b_med:+.4f} m/s^2; net climb with it against the logged one [m]:"
    )
    for n in ("TripA04", "TripA06", "TripA07", "TripA19"):
        sin, dist, logged = climb[n]
        one = trips[n]["one"]
        acc = float(np.sum((one["v"] * (sin - b_med / G))[:-1]))
        flat = np.ptp(one["elev"]) == 0
        print(
            f"     {n}: accelerometer {acc:+.0f}, logged {logged:+.0f}"
            + (" (elevation channel constant)" if flat else "")
        )
    xc = fit_road(trips, SUMMER_FIT + WINTER_FIT, with_cold=True)
    print(
        f"   with the rolling resistance in the cold, fit on the summer and winter fit trips: "
        f"mu {xc[0]:.4f}, C_D {xc[1]:.3f}, M {xc[2]:.0f} kg, k {xc[3]:.4f} per K"
    )
    cold = {n: 100.0 * (energy_Wh(road_power(xc, tr["one"])) - energy_Wh(tr["one"]["Pm"]))
            / energy_Wh(tr["one"]["P"]) for n, tr in trips.items()}  # fmt: skip
    for title, names in (("summer validation", SUMMER_VAL), ("winter validation", WINTER_VAL)):
        sub = {n: cold[n] for n in names}
        print(
            f"   {title}: {summary(sub)}; " + ", ".join(f"{n[4:]} {v:+.1f}" for n, v in sub.items())
        )

    print("== 5. electrical side: P_b - P_hvac = a + b P_m+ + c P_m- (fit trips), per trip")

    def design(one):  # noqa: E306
        pm = one["Pm"]
        return np.column_stack([np.ones_like(pm), np.clip(pm, 0, None), np.clip(pm, None, 0)])

    fit = SUMMER_FIT + WINTER_FIT
    a_mat = np.vstack([design(trips[n]["one"]) for n in fit])
    y = np.concatenate([trips[n]["one"]["P"] - trips[n]["one"]["hvac"] for n in fit])
    coef = np.linalg.lstsq(a_mat, y, rcond=None)[0]
    print(f"   a {coef[0]:.0f} W, b {coef[1]:.4f}, c {coef[2]:.4f}")
    elec = {}
    for n, tr in trips.items():
        one = tr["one"]
        pred = design(one) @ coef + one["hvac"]
        elec[n] = 100.0 * (energy_Wh(pred) / energy_Wh(one["P"]) - 1.0)
    for title, names in (("summer validation", SUMMER_VAL), ("winter validation", WINTER_VAL)):
        sub = {n: elec[n] for n in names}
        print(
            f"   {title}: {summary(sub)}; " + ", ".join(f"{n[4:]} {v:+.1f}" for n, v in sub.items())
        )

    print("== 6. TripB13 against the other winter trips: is its log at fault? (session 6)")
    # every channel the energy rests on, per winter trip: the same fit as 5 on the trip alone
    # (the regen branch c: battery power back per W of motor power in regen), the share of the
    # motor energy that comes back in regen, the elevation's largest departure from one
    # straight line (a channel interpolated between two fixes), repeated samples and the start
    # (battery and ambient temperature: a car warm from a charge or a garage)
    print(
        "   trip: a [W], b, c; regen share; elevation off a line [m]; repeated rows; "
        "start battery / ambient [C]"
    )
    for n in sorted(t for t in trips if t.startswith("TripB")):
        one, raw = trips[n]["one"], trips[n]["raw"]
        own = np.linalg.lstsq(design(one), one["P"] - one["hvac"], rcond=None)[0]
        pm = one["Pm"]
        regen = -float(np.sum(np.clip(pm, None, 0))) / float(np.sum(np.clip(pm, 0, None)))
        t10 = trips[n]["t10"]
        z = raw["elev"]
        line = np.polyval(np.polyfit(t10, z, 1), t10)
        frame = np.column_stack([x for x in raw.values() if x is not None])
        repeated = int(np.sum(np.all(np.diff(frame, axis=0) == 0, axis=1)))
        pack0 = float(_col(pd.read_csv(args.data / f"{n}.csv.gz", sep=";", encoding="latin-1",
                                       nrows=1), "Battery Temperature")[0])  # fmt: skip
        print(
            f"   {n[4:]}: {own[0]:4.0f}, {own[1]:.3f}, {own[2]:.3f}; {regen:.2f}; "
            f"{np.max(np.abs(z - line)):5.1f}; {repeated}; {pack0:.0f} / {raw['amb'][0]:.1f}"
        )

    print("== 7. the cold road load against the time into the trip (session 9)")
    # the motor power beyond the summer road load (item 4's x), as a rolling coefficient:
    # sum(P_m - road) / sum(M g v) over the moving seconds of each bin, in % of mu
    mu, mass = x[0], x[2]
    edges = (0, 300, 600, 900, 1200, 1800)
    spans = list(zip(edges, edges[1:], strict=False))
    print("   excess rolling resistance over the summer road load [% of mu] in the minutes "
          + ", ".join(f"{a // 60}-{b // 60}" for a, b in spans))  # fmt: skip

    def bins(one):
        extra, moving = one["Pm"] - road_power(x, one), one["v"] > 1.0
        out = []
        for lo, hi in spans:
            m = moving & (one["t"] >= lo) & (one["t"] < hi)
            out.append(100.0 * np.sum(extra[m]) / np.sum(mass * G * one["v"][m]) / mu
                       if m.sum() >= 60 else math.nan)  # fmt: skip
        return out

    for title, key in (("summer", "TripA"), ("winter", "TripB")):
        table = np.array([bins(tr["one"]) for n, tr in trips.items() if n.startswith(key)])
        print(f"   {title} median over trips: "
              + ", ".join(f"{np.nanmedian(c):+.0f}" for c in table.T))  # fmt: skip
    for n in sorted(t for t in trips if t.startswith("TripB")):
        print(f"     {n[4:]}: " + ", ".join("-" if math.isnan(b) else f"{b:+.0f}"
                                            for b in bins(trips[n]["one"])))  # fmt: skip
    q = fit_warm(trips, WINTER_FIT, x)
    print(f"   warm-up fitted on the winter fit trips: k {q[0]:.4f} per K, {100 * q[1]:.0f} % of "
          f"it left when warm, fading over s0 = {q[2]:.2f} km")  # fmt: skip
    for title, names in (("winter fit", WINTER_FIT), ("winter validation", WINTER_VAL)):
        warm = {n: 100.0 * (energy_Wh(warm_road_power(q, x, trips[n]["one"]))
                            - energy_Wh(trips[n]["one"]["Pm"])) / energy_Wh(trips[n]["one"]["P"])
                for n in names}  # fmt: skip
        print(f"   {title}, warm-up: {summary(warm)}; "
              + ", ".join(f"{n[4:]} {v:+.1f}" for n, v in warm.items()))  # fmt: skip
        sub = {n: cold[n] for n in names}
        print(f"   {title}, constant cold term (item 4): {summary(sub)}; "
              + ", ".join(f"{n[4:]} {v:+.1f}" for n, v in sub.items()))  # fmt: skip
    sensor_rises(trips)
    return 0


def pack_heat_constants() -> tuple[float, float, float]:
    """``(R at 25 C [ohm], heat capacity [J/K], activation energy [J/mol])`` of the
    bmw-i3-60ah preset, read from its TOML (values, not package code)."""
    import tomllib

    path = Path(__file__).resolve().parents[1] / "src" / "evtherm" / "presets" / "bmw-i3-60ah.toml"
    doc = tomllib.loads(path.read_text(encoding="utf-8"))
    return (doc["thermal"]["resistance_ohm"]["value"], doc["thermal"]["heat_capacity_J_K"]["value"],
            doc["battery"]["activation_energy_J_mol"]["value"])  # fmt: skip


def fastest_rise(
    t: np.ndarray,
    reading: np.ndarray,
    current: np.ndarray,
    r25: float,
    capacity: float,
    ea: float,
    window_s: float = 300.0,
) -> tuple | None:
    """The sensed rise that beats the lumped pack's ohmic bound by the largest factor:
    ``(factor, t_a, t_b, L, m, bound_C)`` over pairs of upward level steps at most
    ``window_s`` apart, or None when the reading never steps up twice."""  # fmt: skip
    whole = np.isclose(reading, np.round(reading))
    level = np.round(reading[whole])
    tw = t[whole]
    up = np.flatnonzero(np.diff(level) > 0) + 1  # the first sample at each new level
    ups = [(tw[k], level[k]) for k in up]
    heat = np.concatenate([[0.0], np.cumsum((current * current)[:-1] * np.diff(t))])
    best = None
    for a in range(len(ups)):
        for b in range(a + 1, len(ups)):
            (ta, la), (tb, lb) = ups[a], ups[b]
            if tb - ta > window_s:
                break
            m = lb - la
            if m <= 0:  # the reading fell back in between: no net rise between the two steps
                continue
            cold_k = la - 1.0 + 273.15
            r = r25 * math.exp(ea / 8.314462618 * (1.0 / cold_k - 1.0 / 298.15))
            i_a, i_b = np.searchsorted(t, [ta, tb])
            bound = r * (heat[i_b] - heat[i_a]) / capacity
            factor = m / bound if bound > 0 else math.inf
            if best is None or factor > best[0]:
                best = (factor, ta, tb, la, m, bound)
    return best


#: A sensed rise more than this many times the lumped bound is beyond the fitted heat
#: resistance's uncertainty (its 95 % interval reaches 1.39x the preset's value).
CLEARLY = 2.0


def sensor_rises(trips: dict) -> None:
    print("== 8. the pack temperature channel against a lumped pack's ohmic heat (session 11)")
    r25, capacity, ea = pack_heat_constants()
    print(
        f"   preset: R(25 C) {r25:.4f} ohm, C {capacity / 1e3:.0f} kJ/K, E_a {ea / 1e3:.1f} "
        "kJ/mol; per trip the fastest sensed rise (two upward steps of the whole-degree"
    )
    print("   reading, at most 300 s apart) against the most the pack's own heat can give")
    beaten = []
    for n, tr in trips.items():
        raw = tr["raw"]
        if raw["pack"] is None:
            continue
        best = fastest_rise(tr["t10"], raw["pack"], raw["I"], r25, capacity, ea)
        if best is None:
            print(f"   {n[4:]}: the reading never steps up twice")
            continue
        factor, ta, tb, level, m, bound = best
        if factor > CLEARLY:
            beaten.append(n[4:])
        print(f"   {n[4:]}: {level:.0f} -> {level + m:.0f} C in {tb - ta:.0f} s (at {ta:.0f} s); "
              f"bound {bound:.2f} C: x{factor:.1f}")  # fmt: skip
    print(f"   more than {CLEARLY:g}x faster than the lumped pack can warm (beyond the heat "
          f"resistance's 95 % interval, up to 1.39x the preset's): {len(beaten)} of "
          f"{len(trips)} trips ({', '.join(beaten)})")  # fmt: skip


if __name__ == "__main__":
    sys.exit(main())

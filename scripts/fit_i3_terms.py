"""Re-identify the BMW i3 with the issue 11 terms: R(T), U_oc(SOC), losses (from its own logs).

Usage (from the project root)::

    python3 scripts/fit_i3_terms.py --data ../shared/data/bmw-i3-tum [--write-preset]

Reads the TU Munich trips in place (``evtherm.io.load_bmw_i3_tum``, averaged to 1 Hz), and

1. **R(T)**: the pack resistance from the voltage response to current steps: for every pair of
   1 s samples whose current changes by more than ``STEP_A``, ``R = -dV/dI`` (least squares
   through the origin per trip); then ``ln R = ln R_ref + E_a/R_g (1/T - 1/T_ref)`` over the
   trips' mean pack temperatures (summer 17-31 C, winter 5-20 C);
   **R(T, SOC)**: the same steps, each at its logged pack temperature and SOC, fitted jointly
   by ``dV = -R_ref exp(E_a/R_g x) f(SOC) dI`` with ``f`` linear between ``SOC_KNOTS_PCT``
   (1 at ``SOC_REF_PCT``); the SOC factor is kept only if the data support it
   (:func:`soc_evidence`: intervals from a bootstrap over trips, the profile from the
   variation within trips alone, the steps of the validation trips);
2. **U_oc(SOC)**: ``U_oc = V + R(T) i`` on every sample, fitted by ``evtherm.battery.fit_table``
   against the logged SOC;
3. **losses**: the measured terminal power minus the logged heater and A/C power against the
   wheel power from speed and grade, ``P_b - P_hvac = P0 + P_w + c1 |P_w| + c2 P_w^2`` with
   ``P_w = (k M a + M g (mu f(T_amb) cos + sin) + 1/2 rho C_D A_f v^2) v`` (``rho`` from the
   ambient temperature and the logged elevation; ``f = 1 + k_T (25 C - T_amb)`` the rolling
   resistance in the cold), ``mu``, ``C_D``, ``M``, ``P0``, ``c1``, ``c2``, ``k_T`` free;

everything on the fit trips of ``docs/validation.md`` (summer A01, A03, ..., A23; winter B02,
B05, B11, B16, B18, B20, B22, B24), and evaluates every trip from speed with this script's own
NumPy model (it shares no code with the engine): energy error, final SOC error. With
``--write-preset`` it writes ``src/evtherm/presets/bmw-i3-60ah.toml`` (the thermal values of the
existing preset are kept; they were identified by ``scripts/fit_i3.py``).
"""

from __future__ import annotations

import argparse
import math
import sys
import tomllib
from pathlib import Path

import numpy as np
from scipy.optimize import least_squares

try:
    import evtherm  # noqa: F401
except ImportError:  # running from a source checkout without an installed package
    sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "src"))

from evtherm import battery
from evtherm.io import load_bmw_i3_tum, resample
from evtherm.io.arrays import drive_arrays

ROOT = Path(__file__).resolve().parents[1]
GAS_CONSTANT = 8.314
KELVIN = 273.0  # the model's offset (constants.KELVIN_OFFSET)
R_AIR = 287.05
STEP_A = 30.0  # a current step worth reading the resistance from [A]
T_REF_C = 25.0
SUMMER_FIT = [f"TripA{n:02d}" for n in range(1, 25, 2)]
SUMMER_VAL = [f"TripA{n:02d}" for n in range(2, 25, 2)]
WINTER_FIT = [f"TripB{n}" for n in ("02", "05", "11", "16", "18", "20", "22", "24")]
WINTER_VAL = [f"TripB{n}" for n in ("03", "06", "13", "17", "19", "21", "23")]
PRESET = ROOT / "src" / "evtherm" / "presets" / "bmw-i3-60ah.toml"
#: imposed vehicle values (identify_i3_base.toml)
MASS_KG, K_ROT, AREA_M2, G = 1300.0, 1.05, 2.38, 9.81
LOSS_NAMES = ("P0_W", "c1", "c2_per_MW", "mu", "C_D", "M_kg", "k_T_per_K")
LOSS_X0 = (300.0, 0.05, 1.0, 0.008, 0.25, 1300.0, 0.0)
LOSS_LO = (0.0, 0.0, 0.0, 0.0, 0.1, 1100.0, 0.0)
LOSS_HI = (3000.0, 0.5, 20.0, 0.03, 0.6, 2000.0, 0.1)
LOSS_SCALE = (100.0, 0.05, 1.0, 0.002, 0.05, 50.0, 0.01)
#: reference temperature of the rolling resistance's temperature factor [C] (ISO 28580's)
ROLLING_REF_C = 25.0
ENERGY_WEIGHT = 30.0
#: Points of the resistance-SOC factor fitted jointly with the Arrhenius law (the steps span
#: 30.6-88.0 % SOC), and the point where it is 1
SOC_KNOTS_PCT = (35.0, 50.0, 65.0, 80.0, 88.0)
SOC_REF_PCT = 80.0
BOOTSTRAP_REPLICATES = 200
#: Targets of issue 11
SUMMER_MEDIAN_PCT, SUMMER_WORST_PCT, SUMMER_SOC_PTS, WINTER_MEDIAN_PCT = 3.0, 8.0, 1.5, 5.0


def load(folder: Path) -> dict[str, dict]:
    out = {}
    for path in sorted(folder.glob("Trip*.csv.gz")):
        drive = resample(load_bmw_i3_tum(path), 1.0)
        d = drive.data
        # the auxiliary load exactly as `evtherm validate` takes it (A/C alone where the loader
        # flags the heater signal as stale)
        arrays = drive_arrays(drive)
        hvac = arrays.aux_power_W if arrays.aux_power_W is not None else np.zeros(len(d))
        t = d["time_s"].to_numpy(float)
        v = d["speed_mps"].to_numpy(float)
        a = np.zeros_like(v)
        a[1:] = np.diff(v) / np.diff(t)
        out[drive.name] = {
            "t": t,
            "dt": np.r_[np.diff(t), np.median(np.diff(t))],
            "v": v,
            "a": a,
            "grade": d["grade"].to_numpy(float),
            "elev": d["elevation_m"].to_numpy(float),
            "I": d["current_A"].to_numpy(float),
            "U": d["voltage_V"].to_numpy(float),
            "P": d["power_W"].to_numpy(float),
            "T": d["temperature_C"].to_numpy(float),
            "T_amb": d["ambient_C"].to_numpy(float),
            "soc": d["soc_pct"].to_numpy(float),
            "hvac": np.asarray(hvac, float),
        }
    return out


# --------------------------------------------------------------------------------------------
# 1. resistance against temperature
# --------------------------------------------------------------------------------------------
def step_resistance(trip: dict) -> tuple[float, int]:
    d_i, d_v = np.diff(trip["I"]), np.diff(trip["U"])
    sel = np.abs(d_i) > STEP_A
    if sel.sum() < 5:
        return math.nan, int(sel.sum())
    return float(-np.sum(d_v[sel] * d_i[sel]) / np.sum(d_i[sel] ** 2)), int(sel.sum())


def arrhenius(temps_C: np.ndarray, r_ohm: np.ndarray, weights: np.ndarray) -> dict:
    x = 1.0 / (temps_C + KELVIN) - 1.0 / (T_REF_C + KELVIN)
    a = np.column_stack([np.ones_like(x), x]) * np.sqrt(weights)[:, None]
    y = np.log(r_ohm) * np.sqrt(weights)
    coef, *_ = np.linalg.lstsq(a, y, rcond=None)
    resid = y - a @ coef
    cov = float(resid @ resid) / max(y.size - 2, 1) * np.linalg.inv(a.T @ a)
    return {
        "R_ref_ohm": float(np.exp(coef[0])),
        "E_a_J_mol": float(coef[1] * GAS_CONSTANT),
        "E_a_se_J_mol": float(math.sqrt(cov[1, 1]) * GAS_CONSTANT),
        "R_ref_se_rel": float(math.sqrt(cov[0, 0])),
    }


def step_rows(trips: dict, names: list[str]) -> np.ndarray:
    """Every 1 s current step above ``STEP_A`` of the trips: columns trip index, dI [A],
    dV [V], pack temperature [C] and SOC [%] at the step's first sample."""
    rows = []
    for k, n in enumerate(names):
        tr = trips[n]
        d_i, d_v = np.diff(tr["I"]), np.diff(tr["U"])
        sel = np.abs(d_i) > STEP_A
        rows.append(
            np.column_stack([np.full(sel.sum(), k), d_i[sel], d_v[sel], tr["T"][:-1][sel],
                             tr["soc"][:-1][sel]])
        )  # fmt: skip
    return np.vstack(rows)


def _joint_unpack(p: np.ndarray, with_soc: bool, n_trips: int):
    knots = len(SOC_KNOTS_PCT)
    ref = SOC_KNOTS_PCT.index(SOC_REF_PCT)
    levels = np.insert(p[2 : 1 + knots], ref, 1.0) if with_soc else np.ones(knots)
    offsets = p[1 + knots if with_soc else 2 :]
    trip = np.concatenate([[0.0], offsets]) if n_trips else None
    return p[0], p[1], levels, trip


def joint_resistance(rows: np.ndarray, p: np.ndarray, with_soc: bool, n_trips: int = 0):
    """``R_ref exp(b x) f(SOC)`` [ohm] of each step (``b = E_a/R_g``), with a free offset of
    ``ln R`` per trip when ``n_trips`` (the first trip's is 0)."""
    ln_r, b, levels, trip = _joint_unpack(p, with_soc, n_trips)
    x = 1.0 / (rows[:, 3] + KELVIN) - 1.0 / (T_REF_C + KELVIN)
    ln = ln_r + b * x + (trip[rows[:, 0].astype(int)] if trip is not None else 0.0)
    return np.exp(ln) * np.interp(rows[:, 4], SOC_KNOTS_PCT, levels)


def fit_joint(rows: np.ndarray, with_soc: bool, n_trips: int = 0) -> dict:
    """Least squares of ``dV + R dI`` over the steps (:func:`joint_resistance`)."""
    p0 = [math.log(0.07), 24000.0 / GAS_CONSTANT]
    p0 += [1.0] * (len(SOC_KNOTS_PCT) - 1) if with_soc else []
    p0 += [0.0] * max(n_trips - 1, 0)
    res = least_squares(
        lambda p: rows[:, 2] + joint_resistance(rows, p, with_soc, n_trips) * rows[:, 1], p0
    )
    ln_r, b, levels, _ = _joint_unpack(res.x, with_soc, n_trips)
    dof = res.fun.size - res.x.size
    cov = np.linalg.pinv(res.jac.T @ res.jac) * float(res.fun @ res.fun) / dof
    return {
        "p": res.x, "R_ref_ohm": float(math.exp(ln_r)), "E_a_J_mol": float(b * GAS_CONSTANT),
        "E_a_se_J_mol": float(math.sqrt(cov[1, 1]) * GAS_CONSTANT), "levels": levels,
        "rss": float(res.fun @ res.fun), "dof": dof, "with_soc": with_soc, "n_trips": n_trips,
    }  # fmt: skip


def soc_evidence(trips: dict, fit_names: list[str], val_names: list[str]) -> dict:
    """Does the resistance depend on SOC beyond its temperature? Four looks at the steps.

    1. joint fit over the fit trips' steps, with and without the SOC factor (F statistic on the
       steps, which treats them as independent: an upper bound on the evidence);
    2. 95 % intervals of the factor from a bootstrap over the fit trips (trips resampled whole:
       steps of one trip share its unmodelled state);
    3. the factor from the variation within trips alone (a free ``ln R`` per trip; then the
       Arrhenius term only sees the 1 C steps of the logged temperature within a trip);
    4. the steps of the validation trips: rms of ``dV + R dI`` and each trip's ``R``.
    """
    rows = step_rows(trips, fit_names)
    plain, soc = fit_joint(rows, False), fit_joint(rows, True)
    f_stat = ((plain["rss"] - soc["rss"]) / (plain["dof"] - soc["dof"])) / (soc["rss"] / soc["dof"])
    rng = np.random.default_rng(11)
    boot = []
    index = [rows[rows[:, 0] == k] for k in range(len(fit_names))]
    for _ in range(BOOTSTRAP_REPLICATES):
        pick = rng.integers(0, len(fit_names), len(fit_names))
        sample = np.vstack([np.column_stack([np.full(len(index[k]), j), index[k][:, 1:]])
                            for j, k in enumerate(pick)])  # fmt: skip
        boot.append(fit_joint(sample, True)["levels"])
    within = fit_joint(rows, True, n_trips=len(fit_names))
    val_rows = step_rows(trips, val_names)
    out = {"plain": plain, "soc": soc, "within": within, "F": float(f_stat),
           "interval": np.percentile(np.array(boot), [2.5, 97.5], axis=0)}  # fmt: skip
    for tag, fit in (("plain", plain), ("soc", soc)):
        r = joint_resistance(val_rows, fit["p"], fit["with_soc"])
        out[tag]["val_rms_V"] = float(np.sqrt(np.mean((val_rows[:, 2] + r * val_rows[:, 1]) ** 2)))
        devs = []
        for k in range(len(val_names)):
            sel = val_rows[:, 0] == k
            if sel.sum() < 5:
                continue
            d_i, d_v = val_rows[sel, 1], val_rows[sel, 2]
            measured = -np.sum(d_v * d_i) / np.sum(d_i**2)
            devs.append(100.0 * (np.sum(r[sel] * d_i**2) / np.sum(d_i**2) / measured - 1.0))
        out[tag]["val_trip_dev_pct"] = np.array(devs)
    lo, hi = out["interval"]
    resolved = bool(np.any((hi < 1.0) | (lo > 1.0)))
    # the profile within trips agrees with the joint one where both are resolved
    agree = bool(np.all(np.abs(within["levels"] - soc["levels"]) <= np.maximum(hi - lo, 1e-9)))
    better = out["soc"]["val_rms_V"] < out["plain"]["val_rms_V"]
    out["keep"] = resolved and agree and better
    out["reasons"] = {"an interval excludes 1": resolved, "within-trip profile agrees": agree,
                      "validation steps better": better}  # fmt: skip
    return out


def resistance_ohm(temp_C: np.ndarray, r: dict) -> np.ndarray:
    x = 1.0 / (temp_C + KELVIN) - 1.0 / (T_REF_C + KELVIN)
    return r["R_ref_ohm"] * np.exp(r["E_a_J_mol"] / GAS_CONSTANT * x)


# --------------------------------------------------------------------------------------------
# 3. losses
# --------------------------------------------------------------------------------------------
def air_density(trip: dict) -> np.ndarray:
    p = 101325.0 * (1.0 - 2.25577e-5 * trip["elev"]) ** 5.25588
    return p / (R_AIR * (trip["T_amb"] + KELVIN))


def wheel_power(p: np.ndarray, trip: dict) -> np.ndarray:
    mu, c_d, mass_kg = p[3], p[4], p[5]
    k_t = p[6] if len(p) > 6 else 0.0
    cold = np.maximum(0.0, 1.0 + k_t * (ROLLING_REF_C - trip["T_amb"]))
    v, g = trip["v"], trip["grade"]
    hyp = np.sqrt(1.0 + g * g)
    moving = v > 0
    force = (
        K_ROT * mass_kg * trip["a"]
        + mass_kg * G * g / hyp
        + np.where(moving, mass_kg * G * mu * cold / hyp, 0.0)
        + 0.5 * c_d * AREA_M2 * air_density(trip) * v * v
    )
    return force * v


def battery_power(p: np.ndarray, trip: dict) -> np.ndarray:
    p_w = wheel_power(p, trip)
    return p[0] + p_w + p[1] * np.abs(p_w) + p[2] * 1e-6 * p_w * p_w + trip["hvac"]


def energy_Wh(power: np.ndarray, trip: dict) -> float:
    return float(np.sum(power[:-1] * trip["dt"][:-1])) / 3600.0


def fit_losses(trips: dict, names: list[str]) -> tuple[np.ndarray, np.ndarray]:
    def residuals(p):
        out = []
        for n in names:
            tr = trips[n]
            pm = battery_power(p, tr)
            out.append((pm - tr["P"]) / 1000.0 / math.sqrt(pm.size))
            out.append([ENERGY_WEIGHT * (energy_Wh(pm, tr) / energy_Wh(tr["P"], tr) - 1.0)])
        return np.concatenate(out)

    res = least_squares(residuals, LOSS_X0, bounds=(LOSS_LO, LOSS_HI), x_scale=LOSS_SCALE)
    dof = max(res.fun.size - res.x.size, 1)
    cov = np.linalg.pinv(res.jac.T @ res.jac) * float(res.fun @ res.fun) / dof
    return res.x, np.sqrt(np.diag(cov))


# --------------------------------------------------------------------------------------------
# evaluation from speed (own NumPy model)
# --------------------------------------------------------------------------------------------
def from_speed(p, trip, r, curve, capacity_Ah) -> dict:
    """Energy and SOC from speed: power from the loss model, current from ``U_oc - R i``.

    The SOC is stepped with the current (row ``j`` acts until ``t_{j+1}``), the open-circuit
    voltage read from the curve at the running SOC and the resistance at the logged pack
    temperature (the thermal model is not part of this check).
    """
    power = battery_power(p, trip)
    soc = np.empty_like(power)
    soc[0] = trip["soc"][0]
    current = np.empty_like(power)
    r_t = resistance_ohm(trip["T"], r)
    for j in range(power.size):
        u_oc = float(curve.open_circuit_V(np.clip(soc[j], 0.0, 100.0)))
        disc = u_oc * u_oc - 4.0 * r_t[j] * power[j]
        current[j] = 2.0 * power[j] / (u_oc + math.sqrt(max(disc, 0.0)))
        if j + 1 < power.size:
            soc[j + 1] = soc[j] - 100.0 * current[j] * trip["dt"][j] / 3600.0 / capacity_Ah
    e_model, e_meas = energy_Wh(power, trip), energy_Wh(trip["P"], trip)
    return {
        "energy_error_pct": 100.0 * (e_model / e_meas - 1.0),
        "soc_final_error_pts": float(soc[-1] - trip["soc"][-1]),
        "current_rmse_A": float(np.sqrt(np.mean((current - trip["I"]) ** 2))),
        "energy_meas_Wh": e_meas,
        "km": float(np.sum(trip["v"][:-1] * trip["dt"][:-1])) / 1000.0,
        "hvac_share_pct": 100.0 * energy_Wh(trip["hvac"], trip) / e_meas,
    }


def table(rows: dict[str, dict], title: str) -> tuple[float, float, float]:
    print(f"-- {title}")
    print("| trip | km | energy error [%] | final SOC error [pts] | current RMSE [A] |"
          " HVAC share [%] |")  # fmt: skip
    print("|---|---|---|---|---|---|")
    for n, m in rows.items():
        print(
            f"| {n} | {m['km']:.1f} | {m['energy_error_pct']:+.2f} | "
            f"{m['soc_final_error_pts']:+.2f} | {m['current_rmse_A']:.1f} | "
            f"{m['hvac_share_pct']:.0f} |"
        )
    e = np.abs([m["energy_error_pct"] for m in rows.values()])
    s = np.abs([m["soc_final_error_pts"] for m in rows.values()])
    print(
        f"   abs energy error median {np.median(e):.2f} %, worst {e.max():.2f} %; abs final SOC "
        f"error median {np.median(s):.2f}, worst {s.max():.2f} pts"
    )
    return float(np.median(e)), float(e.max()), float(s.max())


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--data", type=Path, default=Path("../shared/data/bmw-i3-tum"))
    parser.add_argument("--write-preset", action="store_true")
    args = parser.parse_args(argv)
    if not args.data.is_dir() or not any(args.data.glob("Trip*.csv.gz")):
        print(f"error: --data {args.data}: no Trip*.csv.gz files there", file=sys.stderr)
        return 2
    trips = load(args.data)
    fit_names = [n for n in SUMMER_FIT + WINTER_FIT if n in trips]

    # 1. R(T)
    print("== 1. resistance from current steps (> 30 A within 1 s), per trip")
    print("| trip | mean pack T [C] | steps | R [mOhm] |")
    print("|---|---|---|---|")
    per_trip = {}
    for n, tr in trips.items():
        r_ohm, n_steps = step_resistance(tr)
        per_trip[n] = (float(np.mean(tr["T"])), n_steps, r_ohm)
        print(f"| {n} | {per_trip[n][0]:.1f} | {n_steps} | {1e3 * r_ohm:.1f} |")
    use = [n for n in fit_names if math.isfinite(per_trip[n][2])]
    r = arrhenius(
        np.array([per_trip[n][0] for n in use]),
        np.array([per_trip[n][2] for n in use]),
        np.array([per_trip[n][1] for n in use], float),
    )
    print(
        f"   Arrhenius over {len(use)} fit trips (weighted by steps): R_ref(25 C) "
        f"{1e3 * r['R_ref_ohm']:.1f} mOhm (+- {100 * r['R_ref_se_rel']:.1f} %), E_a "
        f"{r['E_a_J_mol'] / 1e3:.1f} +- {r['E_a_se_J_mol'] / 1e3:.1f} kJ/mol"
    )
    val = [
        n for n in SUMMER_VAL + WINTER_VAL if math.isfinite(per_trip.get(n, (0, 0, math.nan))[2])
    ]
    dev = [100 * (resistance_ohm(np.array(per_trip[n][0]), r) / per_trip[n][2] - 1) for n in val]
    print(
        f"   on the {len(val)} validation trips: model/measured R - 1 median "
        f"{np.median(dev):+.1f} %, worst {max(dev, key=abs):+.1f} %"
    )

    # 1b. R(T, SOC)
    ev = soc_evidence(trips, fit_names, [n for n in SUMMER_VAL + WINTER_VAL if n in trips])
    rows = step_rows(trips, fit_names)
    print(
        f"== 1b. R(T, SOC): joint fit over the {len(rows)} steps of the fit trips (SOC "
        f"{rows[:, 4].min():.1f}-{rows[:, 4].max():.1f} %, T {rows[:, 3].min():.0f}-"
        f"{rows[:, 3].max():.0f} C), factor 1 at {SOC_REF_PCT:g} %"
    )
    print("   SOC point [%]             " + "".join(f"{x:>12.0f}" for x in SOC_KNOTS_PCT))
    lo, hi = ev["interval"]
    print("   factor, joint fit         " + "".join(f"{x:>12.3f}" for x in ev["soc"]["levels"]))
    print(
        "   95 % (bootstrap, trips)   "
        + "".join(f"{f'{a:.3f}-{b:.3f}':>12}" for a, b in zip(lo, hi, strict=True))
    )
    print("   factor, within trips only " + "".join(f"{x:>12.3f}" for x in ev["within"]["levels"]))
    for tag, title in (("plain", "R(T)     "), ("soc", "R(T, SOC)"), ("within", "within   ")):
        f_ = ev[tag]
        line = (
            f"   {title}: R_ref {1e3 * f_['R_ref_ohm']:.2f} mOhm, E_a "
            f"{f_['E_a_J_mol'] / 1e3:.1f} +- {f_['E_a_se_J_mol'] / 1e3:.1f} kJ/mol, rms dV fit "
            f"{math.sqrt(f_['rss'] / len(rows)):.4f} V"
        )
        if "val_rms_V" in f_:
            d = f_["val_trip_dev_pct"]
            line += (
                f", validation steps rms {f_['val_rms_V']:.4f} V, per-trip R error median "
                f"{np.median(d):+.1f} %, median abs {np.median(np.abs(d)):.1f} %, rms "
                f"{np.sqrt(np.mean(d**2)):.1f} %"
            )
        print(line)
    print(
        f"   F statistic of the SOC factor over the steps (independent steps assumed): "
        f"{ev['F']:.1f} on {ev['plain']['dof'] - ev['soc']['dof']} and {ev['soc']['dof']} dof"
    )
    print("   " + "; ".join(f"{k}: {v}" for k, v in ev["reasons"].items()))
    print(f"   -> SOC factor {'kept' if ev['keep'] else 'not kept: R(T) alone'}")
    soc_table = (
        {"soc_pct": list(SOC_KNOTS_PCT), "factor": [round(float(x), 3) for x in
                                                    ev["soc"]["levels"]]}
        if ev["keep"] else None
    )  # fmt: skip

    # 2. U_oc(SOC)
    soc = np.concatenate([trips[n]["soc"] for n in fit_names])
    u_oc = np.concatenate(
        [trips[n]["U"] + resistance_ohm(trips[n]["T"], r) * trips[n]["I"] for n in fit_names]
    )
    curve = battery.fit_table(soc, u_oc, n_knots=11)
    rep = curve.fit_report
    print(
        f"== 2. U_oc(SOC) = V + R(T) i, 11-point table over SOC {rep.soc_range_pct[0]:.1f}-"
        f"{rep.soc_range_pct[1]:.1f} %: rmse {rep.rmse_V:.2f} V, max {rep.max_abs_V:.2f} V, "
        f"monotone {rep.monotone}"
    )
    print("   soc_pct = [" + ", ".join(f"{x:.4g}" for x in curve.soc_pct) + "]")
    print("   voltage_V = [" + ", ".join(f"{x:.2f}" for x in curve.voltage_V) + "]")
    for group, names in (("summer val", SUMMER_VAL), ("winter val", WINTER_VAL)):
        res = np.concatenate(
            [
                trips[n]["U"]
                - (
                    curve.open_circuit_V(trips[n]["soc"])
                    - resistance_ohm(trips[n]["T"], r) * trips[n]["I"]
                )
                for n in names
            ]
        )
        print(f"   terminal voltage on {group} trips: rmse {np.sqrt(np.mean(res**2)):.2f} V")

    # 3. losses
    p, se = fit_losses(trips, fit_names)
    print(f"== 3. losses and vehicle on {len(fit_names)} fit trips (value +- standard error)")
    for k, name in enumerate(LOSS_NAMES):
        print(f"   {name:10s} {p[k]:10.5g} +- {se[k]:.3g}")
    capacity = tomllib.loads(PRESET.read_text(encoding="utf-8"))["battery"]["capacity_Ah"]
    capacity_Ah = float(capacity["value"] if isinstance(capacity, dict) else capacity)
    print(f"== from speed (this script's NumPy model), capacity {capacity_Ah:.2f} Ah")
    results = {}
    for title, names in (
        ("summer fit trips", SUMMER_FIT),
        ("summer validation trips", SUMMER_VAL),
        ("winter fit trips", WINTER_FIT),
        ("winter validation trips", WINTER_VAL),
    ):
        rows = {n: from_speed(p, trips[n], r, curve, capacity_Ah) for n in names if n in trips}
        results[title] = table(rows, title)
    med, worst, soc_worst = results["summer validation trips"]
    w_med = results["winter validation trips"][0]
    print("== targets (validation trips)")
    print(f"   summer energy median {med:.2f} % (<= {SUMMER_MEDIAN_PCT:g}): {med <= 3.0}")
    print(f"   summer energy worst {worst:.2f} % (<= {SUMMER_WORST_PCT:g}): {worst <= 8.0}")
    print(f"   summer final SOC worst {soc_worst:.2f} pts (<= 1.5): {soc_worst <= 1.5}")
    print(f"   winter energy median {w_med:.2f} % (<= {WINTER_MEDIAN_PCT:g}): {w_med <= 5.0}")
    if args.write_preset:
        ambients = np.concatenate([trips[n]["T_amb"] for n in fit_names if n in trips])
        ambient_range = (float(np.nanmin(ambients)), float(np.nanmax(ambients)))
        write_preset(p, se, r, curve, fit_names, soc_table, ambient_range)
        print(f"== preset written: {PRESET}")
    return 0


def write_preset(p, se, r, curve, fit_names, soc_table=None, ambient_range=None) -> None:
    """Write the bmw-i3-60ah preset: these fits, plus the thermal values of the old preset
    (``ambient_range``: the fit trips' ambient [C], named in the cold rolling term's source)."""
    import tomli_w

    old = tomllib.loads(PRESET.read_text(encoding="utf-8"))
    trips = ", ".join(fit_names)
    src = f"scripts/fit_i3_terms.py, fit on {trips}"

    def fitted(k: int, what: str) -> str:
        return f"{src}; {what}, standard error {se[k]:.3g}"

    doc = {
        "meta": {
            "name": "bmw-i3-60ah",
            "description": (
                "BMW i3 (60 Ah): vehicle, losses, R(T) and U_oc(SOC) from the TU Munich trips "
                "(scripts/fit_i3_terms.py); thermal model by evtherm fit (scripts/fit_i3.py)"
            ),
        },
        "vehicle": {
            "mass_kg": {"value": round(float(p[5]), 1), "source": fitted(5, "loss fit")},
            "rotating_mass_factor": old["vehicle"]["rotating_mass_factor"],
            "rolling_resistance": {"value": float(p[3]), "source": fitted(3, "loss fit")},
            "drag_coefficient": {"value": float(p[4]), "source": fitted(4, "loss fit")},
            "frontal_area_m2": old["vehicle"]["frontal_area_m2"],
            "air_density_kg_m3": {
                "value": 1.2,
                "source": "used only with air_density_from_ambient = 0",
            },
            "rolling_resistance_per_K": {
                "value": float(p[6]),
                "source": fitted(
                    6,
                    "loss fit, rise of the rolling resistance per K below 25 C (tyres and "
                    "drivetrain; ISO 28580 gives 0.008/K for the tyres alone)"
                    + (
                        f"; the fit trips' ambient spans {ambient_range[0]:.1f} to "
                        f"{ambient_range[1]:.1f} C: colder is an extrapolation of the line"
                        if ambient_range is not None
                        else ""
                    ),
                ),
            },
            "rolling_reference_temperature_C": {
                "value": ROLLING_REF_C,
                "source": "reference of the loss fit (ISO 28580's 25 C)",
            },
            "air_density_from_ambient": {
                "value": 1.0,
                "source": "on: the loss fit used rho = p(h)/(287.05 T_amb) with the logged "
                "elevation and ambient temperature",
            },
            "elevation_m": {
                "value": 520.0,
                "source": "Munich, used only when a drive has no elevation channel",
            },
            "gravity_m_s2": old["vehicle"]["gravity_m_s2"],
        },
        "powertrain": {
            "aux_current_A": {"value": 0.0, "source": "replaced by accessory_power_W"},
            "efficiency_drive": {"value": 1.0, "source": "pure loss polynomial (issue 11)"},
            "efficiency_regen": {"value": 1.0, "source": "pure loss polynomial (issue 11)"},
            "loss_noload_W": {
                "value": 0.0,
                "source": "carried by accessory_power_W: c0 and the accessories are one "
                "constant at every sample (issue 11 contract); the fit gives their sum",
            },
            "loss_linear": {"value": float(p[1]), "source": fitted(1, "loss fit")},
            "loss_quadratic_per_W": {
                "value": float(p[2]) * 1e-6,
                "source": fitted(2, "loss fit (x1e-6)"),
            },
            "accessory_power_W": {
                "value": round(float(p[0]), 1),
                "source": fitted(
                    0,
                    "loss fit, 12 V load plus no-load loss; the logged "
                    "heater and A/C power come on top as the drive's auxiliary channel",
                ),
            },
        },
        "battery": {
            "capacity_Ah": old["battery"]["capacity_Ah"],
            "voltage_V": {
                "value": round(float(np.mean(curve.voltage_V)), 2),
                "source": "mean of the voltage curve (used only when no curve is set)",
            },
            "resistance_ohm": {
                "value": round(r["R_ref_ohm"], 5),
                "source": f"{src}: R = -dV/dI at current steps > {STEP_A:g} A, Arrhenius fit "
                f"over the trips' pack temperatures, value at 25 C, +- "
                f"{100 * r['R_ref_se_rel']:.1f} %",
            },
            "activation_energy_J_mol": {
                "value": round(r["E_a_J_mol"], 0),
                "source": f"{src}: the same Arrhenius fit, +- {r['E_a_se_J_mol']:.0f} J/mol",
            },
            "reference_temperature_C": {"value": T_REF_C, "source": "reference of the fit"},
            "soc_initial_pct": old["battery"]["soc_initial_pct"],
            "soc_floor_pct": old["battery"]["soc_floor_pct"],
            "voltage_curve": {
                "source": f"{src}: U_oc = V + R(T) i against the logged SOC, "
                f"{curve.soc_pct.size}-point table (rmse {curve.fit_report.rmse_V:.2f} V); flat "
                "beyond the logged SOC range",
                "type": "table",
                "soc_pct": [round(float(x), 3) for x in curve.soc_pct],
                "voltage_V": [round(float(x), 3) for x in curve.voltage_V],
            },
        },
        "thermal": old["thermal"],
        "btms": old.get("btms", {}),
        "hvac": old.get("hvac", {}),
    }
    if soc_table is not None:
        doc["battery"]["resistance_soc_factor"] = {
            "source": f"{src}: joint fit of R(T, SOC) to the current steps (docs/validation.md)",
            **soc_table,
        }
    header = (
        "# BMW i3 (60 Ah cells, 96s1p, about 22 kWh gross) from the TU Munich real-driving data:\n"
        '# Steinstraeter, Buberger, Trifonov, "Battery and Heating Data in Real Driving '
        'Cycles",\n# IEEE DataPort, doi 10.21227/6jr9-5235. Vehicle, losses, R(T) and U_oc(SOC):'
        "\n# scripts/fit_i3_terms.py (issue 11); thermal row: evtherm fit (scripts/fit_i3.py).\n"
        "# Validation: docs/validation.md.\n\n"
    )
    PRESET.write_text(header + tomli_w.dumps(doc), encoding="utf-8")


if __name__ == "__main__":
    sys.exit(main())

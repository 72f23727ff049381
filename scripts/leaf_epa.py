"""The default Nissan Leaf against its EPA certification tests (issue 11).

Usage (from the project root)::

    python3 scripts/leaf_epa.py --data ../shared/data

Prints, from the data in place (nothing is copied):

1. the 2013 Nissan Leaf rows of the EPA test car list (``epa-test-car-list/13tstcar.csv``):
   test weight, target road-load coefficients A, B, C (lbf, lbf/mph, lbf/mph^2 and SI), and the
   charge-depleting UDDS and Highway results (``RND_ADJ_FE``, MPGe of wall energy);
2. the battery energy per km those results imply for a stated charger efficiency;
3. the powertrain loss polynomial ``c0 + c1*|P| + c2*P^2`` fitted to the motor efficiency curve
   and transmission efficiency of the FASTSim Leaf file (``fastsim-vehicles/2016 Nissan Leaf
   30 kWh thrml.yaml``; same EM57 80 kW motor as the 2013 Leaf) and its accessory power;
4. UDDS and HWFET battery energy per km from this script's own NumPy evaluation (shares no code
   with evtherm), in the engine's discretisation at 1 s and on the cycles interpolated to 0.1 s;
5. when the package has the powertrain-loss keys of issue 11, the same numbers from
   ``evtherm.simulate`` with the ``nissan-leaf-2013`` preset.

Conventions of the evaluation: row ``j`` acts until ``t_{j+1}`` (README, "Time
discretisation"). With the paper's rows (Eq. 15) it holds speed ``V_j`` and the
backward-difference acceleration ``a_j = (V_j - V_{j-1})/dt``: that scheme adds
``M/2 * sum (V_j - V_{j-1})^2`` of spurious kinetic energy per drive (10 Wh/km on UDDS at 1 s,
0.95 Wh/km on HWFET), an O(dt) error that vanishes on a finer step. The interval rows of the
preset (``vehicle.interval_speed = 1``) take the mean speed and acceleration of
``[t_j, t_{j+1}]``: the kinetic energy is exact at any step. All three are printed.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np
import pandas as pd
from scipy.optimize import nnls

LBF_N = 4.4482216152605
MPH_MPS = 0.44704
LB_KG = 0.45359237
KM_PER_MILE = 1.609344
WH_PER_GALLON_EQUIVALENT = 33705.0  # EPA: 33.705 kWh per gallon of gasoline equivalent
#: Charger efficiency (wall AC to battery) assumed for the EPA comparison and its source.
CHARGER_EFFICIENCY = 0.86
CHARGER_SOURCE = (
    "NREL FASTSim vehicle database (FASTSim_py_veh_db.csv, column chg_eff = 0.86 for the "
    "2016 Leaf 24 kWh and 30 kWh entries), the factor FASTSim itself uses to turn battery "
    "energy into the wall-energy MPGe of the EPA tests"
)
FASTSIM_LEAF = "fastsim-vehicles/2016 Nissan Leaf 30 kWh thrml.yaml"
#: Power range over which the loss polynomial is fitted to the FASTSim curve [W]
LOSS_FIT_MAX_W = 40_000.0
FINE_STEP_S = 0.1


# --------------------------------------------------------------------------------------------
# EPA test car list
# --------------------------------------------------------------------------------------------
def epa_leaf(path: Path) -> pd.DataFrame:
    """The 2013 Nissan Leaf charge-depleting tests of the EPA test car list."""
    df = pd.read_csv(path, low_memory=False, encoding="latin-1")
    leaf = df[df["Represented Test Veh Model"].str.contains("LEAF", case=False, na=False)]
    leaf = leaf[leaf["Test Procedure Description"].str.startswith("Charge Depleting")]
    out = pd.DataFrame(
        {
            "model": leaf["Represented Test Veh Model"].str.strip(),
            "vehicle_id": leaf["Test Vehicle ID"],
            "config": leaf["Test Veh Configuration #"],
            "test": leaf["Test Procedure Description"].str.replace("Charge Depleting ", ""),
            "mpge": leaf["RND_ADJ_FE"].astype(float),
            "etw_lb": leaf["Equivalent Test Weight (lbs.)"].astype(float),
            "A_lbf": leaf["Target Coef A (lbf)"].astype(float),
            "B_lbf_mph": leaf["Target Coef B (lbf/mph)"].astype(float),
            "C_lbf_mph2": leaf["Target Coef C (lbf/mph**2)"].astype(float),
        }
    ).reset_index(drop=True)
    out["wall_Wh_per_km"] = WH_PER_GALLON_EQUIVALENT / out["mpge"] / KM_PER_MILE
    return out


def road_load_si(leaf: pd.DataFrame) -> dict:
    """Mean target coefficients over the tested configurations, in SI; and the test mass."""
    cfg = leaf.drop_duplicates(["vehicle_id", "config"])
    return {
        "n_configurations": len(cfg),
        "A_N": float(cfg["A_lbf"].mean() * LBF_N),
        "B_N_per_mps": float(cfg["B_lbf_mph"].mean() * LBF_N / MPH_MPS),
        "C_N_per_mps2": float(cfg["C_lbf_mph2"].mean() * LBF_N / MPH_MPS**2),
        "A_range_N": (float(cfg["A_lbf"].min() * LBF_N), float(cfg["A_lbf"].max() * LBF_N)),
        "mass_kg": float(cfg["etw_lb"].mean() * LB_KG),
    }


def epa_targets(leaf: pd.DataFrame, charger_efficiency: float) -> dict:
    """Battery energy per km of each test type: EPA's harmonic mean of MPGe (= the arithmetic
    mean of wall energy per distance), times the charger efficiency."""
    out = {}
    for test, g in leaf.groupby("test"):
        wall = float(g["wall_Wh_per_km"].mean())
        out[str(test)] = {
            "n": len(g),
            "mpge_range": (float(g["mpge"].min()), float(g["mpge"].max())),
            "wall_Wh_per_km": wall,
            "battery_Wh_per_km": charger_efficiency * wall,
        }
    return out


# --------------------------------------------------------------------------------------------
# Losses from the FASTSim Leaf file
# --------------------------------------------------------------------------------------------
def fastsim_leaf(path: Path) -> dict:
    try:
        import yaml
    except ImportError:  # pragma: no cover - PyYAML comes with the fastsim extra
        sys.exit("error: reading the FASTSim vehicle file needs PyYAML (pip install pyyaml)")
    doc = yaml.safe_load(path.read_text(encoding="utf-8"))
    bev = doc["pt_type"]["BatteryElectricVehicle"]
    em = bev["em"]
    curve = em["eff_interp_achieved"]["data"]
    return {
        "power_fraction": np.asarray(curve["grid"][0]["data"], float),
        "efficiency": np.asarray(curve["values"]["data"], float),
        "motor_max_W": float(em["pwr_out_max_watts"]),
        "transmission_efficiency": float(bev["transmission"]["eff_interp"]),
        "accessory_W": float(doc["pwr_aux_base_watts"]),
    }


def loss_polynomial(fs: dict, max_W: float = LOSS_FIT_MAX_W) -> dict:
    """Least-squares ``c0 + c1 P + c2 P^2`` to the electrical loss of the FASTSim chain.

    Driving, the battery supplies ``P/(eta_em(P) eta_tr)`` for a wheel power ``P``; the loss
    is that minus ``P``. The curve is linear between its points (FASTSim steps to the left
    point; the fit smooths either). Fitted on ``0 <= P <= max_W``, where UDDS and HWFET spend
    all but a few seconds.
    """
    p = np.linspace(0.0, max_W, 401)
    eta = np.interp(p / fs["motor_max_W"], fs["power_fraction"], fs["efficiency"])
    loss = p / (eta * fs["transmission_efficiency"]) - p
    x = np.column_stack([np.ones_like(p), p, p * p])
    # non-negative coefficients: a loss never falls with power (a free fit gives c2 < 0)
    scale = np.array([1.0, max_W, max_W**2])
    coef = nnls(x / scale, loss)[0] / scale
    resid = loss - x @ coef
    return {
        "c0_W": float(coef[0]),
        "c1": float(coef[1]),
        "c2_per_W": float(coef[2]),
        "rms_W": float(np.sqrt(np.mean(resid**2))),
        "max_abs_W": float(np.max(np.abs(resid))),
        "max_W": max_W,
    }


# --------------------------------------------------------------------------------------------
# Reference evaluation (NumPy, independent of evtherm)
# --------------------------------------------------------------------------------------------
def read_cycle(path: Path) -> tuple[np.ndarray, np.ndarray]:
    df = pd.read_csv(path)
    return df.iloc[:, 0].to_numpy(float), df.iloc[:, 1].to_numpy(float)


def refine(t: np.ndarray, v: np.ndarray, step_s: float) -> tuple[np.ndarray, np.ndarray]:
    """The cycle on a finer uniform step, linear between its points."""
    tf = np.arange(t[0], t[-1] + 0.5 * step_s, step_s)
    return tf, np.interp(tf, t, v)


def battery_energy(t: np.ndarray, v_samples: np.ndarray, car: dict, interval: bool) -> dict:
    """Battery (terminal) energy per km of a speed trace, the engine's time convention.

    ``F = A [v > 0] + B v + C v^2 + k M a``; wheel power ``P = F v``; battery power
    ``P_b = P + c0 + c1 |P| + c2 P^2 + P_acc`` (efficiencies 1; c0 at every sample, standstill
    included, as in ``evtherm.powertrain.battery_power_W``); row ``j`` acts over
    ``[t_j, t_{j+1})``. Row ``j`` takes the sample speed and the backward difference (the
    paper's rows) or, with ``interval``, the mean speed and the acceleration of
    ``[t_j, t_{j+1}]`` (``vehicle.interval_speed = 1``).
    """
    v = v_samples.copy()
    a = np.zeros_like(v)
    if interval:
        v[:-1] = 0.5 * (v_samples[:-1] + v_samples[1:])
        a[:-1] = np.diff(v_samples) / np.diff(t)
    else:
        a[1:] = np.diff(v_samples) / np.diff(t)
    moving = v > 0
    force = (
        np.where(moving, car["A_N"], 0.0)
        + car["B_N_per_mps"] * v
        + car["C_N_per_mps2"] * v * v
        + car["k"] * car["mass_kg"] * a
    )
    p_wheel = force * v
    p_batt = (
        p_wheel
        + car["c0_W"]
        + car["c1"] * np.abs(p_wheel)
        + car["c2_per_W"] * p_wheel**2
        + car["accessory_W"]
    )
    dt = np.diff(t)
    km = float(np.sum(v[:-1] * dt)) / 1000.0
    wh = float(np.sum(p_batt[:-1] * dt)) / 3600.0
    traction = float(np.sum(np.clip(p_wheel[:-1], 0, None) * dt)) / 3600.0
    braking = float(np.sum(np.clip(p_wheel[:-1], None, 0) * dt)) / 3600.0
    return {
        "Wh_per_km": wh / km,
        "km": km,
        "wheel_drive_Wh_per_km": traction / km,
        "wheel_brake_Wh_per_km": braking / km,
        "spurious_kinetic_Wh_per_km": 0.5
        * car["k"]
        * car["mass_kg"]
        * float(np.sum(np.diff(v_samples) ** 2))
        / 3600.0
        / km,
    }


def package_energy(cycles_dir: Path, step_s: float | None) -> dict | None:
    """UDDS and HWFET through ``evtherm.simulate`` with the default preset, if it can."""
    try:
        from evtherm import load_params, simulate
        from evtherm.cycles import Cycle
    except ImportError:
        sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "src"))
        from evtherm import load_params, simulate
        from evtherm.cycles import Cycle
    params = load_params("nissan-leaf-2013")
    if "powertrain.loss_linear" not in params.flat():
        return None
    out = {}
    for name in ("udds", "hwfet"):
        t, v = read_cycle(cycles_dir / f"{name}.csv")
        if step_s is not None:
            t, v = refine(t, v, step_s)
        cyc = Cycle(time_s=t, speed_mps=v, name=name)
        res = simulate(cyc, params, t0_C=25.0, soc0_pct=90.0, ambient_C=25.0)
        out[name] = float(res.summary["consumption_Wh_per_km"])
    return out


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--data", type=Path, default=Path("../shared/data"))
    parser.add_argument("--charger-efficiency", type=float, default=CHARGER_EFFICIENCY)
    args = parser.parse_args(argv)
    data: Path = args.data
    for sub in ("epa-test-car-list/13tstcar.csv", FASTSIM_LEAF, "cycles/udds.csv"):
        if not (data / sub).exists():
            print(f"error: --data {data}: {sub} not found", file=sys.stderr)
            return 2

    leaf = epa_leaf(data / "epa-test-car-list/13tstcar.csv")
    print("== EPA test car list 2013, Nissan Leaf, charge-depleting tests")
    print(leaf.to_string(index=False, float_format=lambda x: f"{x:.4g}"))
    rl = road_load_si(leaf)
    print(
        f"   road load (mean of {rl['n_configurations']} configurations): A {rl['A_N']:.2f} N "
        f"(range {rl['A_range_N'][0]:.2f}-{rl['A_range_N'][1]:.2f}), B {rl['B_N_per_mps']:.4f} "
        f"N/(m/s), C {rl['C_N_per_mps2']:.4f} N/(m/s)^2; test weight {rl['mass_kg']:.1f} kg"
    )
    eta_c = args.charger_efficiency
    targets = epa_targets(leaf, eta_c)
    print(f"== targets, charger efficiency {eta_c:g} ({CHARGER_SOURCE})")
    for test, d in targets.items():
        print(
            f"   {test:8s}: {d['n']} tests, {d['mpge_range'][0]:.1f}-{d['mpge_range'][1]:.1f} "
            f"MPGe, wall {d['wall_Wh_per_km']:.2f} Wh/km -> battery {d['battery_Wh_per_km']:.2f}"
            " Wh/km"
        )
    ratio = targets["Highway"]["wall_Wh_per_km"] / targets["UDDS"]["wall_Wh_per_km"]
    print(f"   highway / city energy per km: {ratio:.3f}")

    fs = fastsim_leaf(data / FASTSIM_LEAF)
    poly = loss_polynomial(fs)
    print(f"== losses from {FASTSIM_LEAF}")
    print(
        f"   motor curve {fs['efficiency'].min():.2f}-{fs['efficiency'].max():.2f} over "
        f"{fs['motor_max_W'] / 1e3:.0f} kW, transmission {fs['transmission_efficiency']:.2f}, "
        f"accessories {fs['accessory_W']:.0f} W"
    )
    print(
        f"   fit 0-{poly['max_W'] / 1e3:.0f} kW: c0 {poly['c0_W']:.1f} W, c1 {poly['c1']:.5f}, "
        f"c2 {poly['c2_per_W']:.4e} 1/W (rms {poly['rms_W']:.1f} W, max {poly['max_abs_W']:.1f} W)"
    )
    car = {
        **rl,
        "k": 1.0,
        "c0_W": poly["c0_W"],
        "c1": poly["c1"],
        "c2_per_W": poly["c2_per_W"],
        "accessory_W": fs["accessory_W"],
    }
    print("== reference evaluation (this script's NumPy), battery energy per km")
    results = {}
    for name, test in (("udds", "UDDS"), ("hwfet", "Highway")):
        t, v = read_cycle(data / "cycles" / f"{name}.csv")
        coarse = battery_energy(t, v, car, interval=False)
        fine = battery_energy(*refine(t, v, FINE_STEP_S), car, interval=False)
        rows = battery_energy(t, v, car, interval=True)
        target = targets[test]["battery_Wh_per_km"]
        results[name] = (coarse["Wh_per_km"], fine["Wh_per_km"])
        print(
            f"   {name:5s}: paper rows 1 s {coarse['Wh_per_km']:.2f} Wh/km "
            f"({100 * (coarse['Wh_per_km'] / target - 1):+.1f} %), "
            f"{FINE_STEP_S:g} s {fine['Wh_per_km']:.2f} Wh/km "
            f"({100 * (fine['Wh_per_km'] / target - 1):+.1f} %); interval rows 1 s "
            f"{rows['Wh_per_km']:.2f} Wh/km ({100 * (rows['Wh_per_km'] / target - 1):+.1f} %) "
            f"against {target:.2f}; wheel +{fine['wheel_drive_Wh_per_km']:.1f}/"
            f"{fine['wheel_brake_Wh_per_km']:.1f} Wh/km; spurious kinetic energy of the paper "
            f"rows at 1 s {coarse['spurious_kinetic_Wh_per_km']:.2f} Wh/km"
        )
    print("   charger efficiency for which each test is matched exactly (0.1 s):")
    for name, test in (("udds", "UDDS"), ("hwfet", "Highway")):
        print(f"     {name}: {results[name][1] / targets[test]['wall_Wh_per_km']:.3f}")

    print("== package (evtherm.simulate, nissan-leaf-2013, 25 C)")
    for label, step in (("1 s", None), (f"{FINE_STEP_S:g} s", FINE_STEP_S)):
        pkg = package_energy(data / "cycles", step)
        if pkg is None:
            print("   not available: the package has no powertrain-loss keys yet (issue 11)")
            break
        line = ", ".join(
            f"{n} {e:.2f} Wh/km ({100 * (e / targets[t]['battery_Wh_per_km'] - 1):+.1f} %)"
            for (n, e), t in zip(pkg.items(), ("UDDS", "Highway"), strict=True)
        )
        print(f"   {label}: {line}")
    return 0


if __name__ == "__main__":
    sys.exit(main())

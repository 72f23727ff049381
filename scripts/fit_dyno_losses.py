"""Powertrain loss polynomial and road load of the BEV dyno car from all 17 tests (issue 11).

Usage (from the project root)::

    python3 scripts/fit_dyno_losses.py --data ../shared/data/bev-dyno/UDDS_HWY_US06_NYCC_CSS \\
        --out scripts/dyno-losses.toml

Reads the 17 workbooks in place with ``evtherm.io.load_bev_dyno`` at their own 20 Hz, the rate
``evtherm validate`` runs them at without ``--resample`` (``--resample HZ`` averages them first
with ``evtherm.io.resample``), fits the battery power

    P_b = P_acc + c0 + P_w + c1*|P_w| + c2*P_w^2,   P_w = (A [v > 0] + B v + C v^2 + M a) v

(the issue 11 contract with efficiencies 1; ``v`` and ``a`` the mean speed and the acceleration
of the interval each row is held over, ``vehicle.interval_speed = 1``, which the parameter file
selects) by least squares to the measured terminal power ``U i`` of every test,
prints per test the energy error and the current RMSE (model current = model power / measured
voltage), and writes the parameter file. The car is unknown (Yuan et al. 2024 do not name it),
so its road load A, B, C and inertial mass M are identified with the losses.

Why the interval rows: with the paper's rows (the sample speed and the backward difference,
Eq. 15) the inertia power sums to the kinetic-energy change plus ``M/2 sum dV^2``, a bias
that grows with the step (about 110 Wh on UDDS at 1 s for this car, nothing at the files'
20 Hz). Losses fitted at 1 s on those rows absorbed it and came out 5-18 % low on the
stop-and-go tests at 20 Hz; with the interval rows the kinetic energy is exact at any step
and one parameter set holds at 1 Hz and at the files' own rate alike (fitted at 20 Hz, the
energy errors at 1 Hz differ from those at 20 Hz by less than 1 point). What separates the
parameters:

- standstill samples give ``P_acc + c0`` (the contract applies c0 at every sample);
- the constant-speed tests (50, 65, 80 km/h) fix ``(1 + c1) F_road(v) v + c2 (F_road v)^2``
  at three speeds;
- the cycles add the inertia term ``M a v``, and the sign of ``P_w``: driving costs
  ``(1 + c1) P_w``, braking returns ``(1 - c1) |P_w|``; that asymmetry separates c1 from the
  scale of the road load.

Each test's energy enters the fit as an extra residual (weight ``ENERGY_WEIGHT``) besides its
power samples (normalised by their number), so that no long test dominates another's energy.

Data: Yuan et al., Patterns 5(4), 2024, MOTIVES-LAB (MIT licence).
"""

from __future__ import annotations

import argparse
import math
import sys
from pathlib import Path

import numpy as np
from scipy.optimize import least_squares

try:
    import evtherm  # noqa: F401
except ImportError:  # running from a source checkout without an installed package
    sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "src"))

from evtherm.io import load_bev_dyno, resample
from evtherm.vehicle import step_motion

#: Residual weight of a test's relative energy error against its power samples (per 1 kW rms)
ENERGY_WEIGHT = 30.0
#: Speed below which the car counts as standing [m/s]
STANDSTILL_MPS = 0.05
PARAM_NAMES = ("P0_W", "c1", "c2_per_MW", "A_N", "B_N_per_mps", "C_N_per_mps2", "M_kg")
X0 = (30.0, 0.1, 1.0, 150.0, 3.0, 0.4, 1800.0)
LOWER = (0.0, 0.0, 0.0, 0.0, -50.0, 0.0, 800.0)
UPPER = (3000.0, 0.5, 10.0, 1000.0, 50.0, 2.0, 4000.0)
SCALE = (10.0, 0.05, 1.0, 50.0, 1.0, 0.1, 200.0)
TARGET_ENERGY_PCT = 5.0
TARGET_CURRENT_PCT_OF_PEAK = 6.0


def load_tests(folder: Path, rate_hz: float | None = None) -> dict[str, dict]:
    """The workbooks at their own rate (20 Hz, what ``evtherm validate`` runs on without
    ``--resample``), or averaged to ``rate_hz`` with ``evtherm.io.resample``."""
    tests = {}
    for path in sorted(folder.glob("*.xlsx")):
        drive = load_bev_dyno(path)[0]
        if rate_hz is not None:
            drive = resample(drive, rate_hz)
        d = drive.data
        t = d["time_s"].to_numpy(float)
        v = d["speed_mps"].to_numpy(float)
        # the interval rows the parameter file selects (vehicle.interval_speed = 1)
        v_row, a_row = step_motion(t, v, interval=True)
        tests[drive.name] = {
            "t": t,
            "v": v_row,
            "a": a_row,
            "P": d["power_W"].to_numpy(float),
            "I": d["current_A"].to_numpy(float),
            "U": d["voltage_V"].to_numpy(float),
            "dt": np.r_[np.diff(t), np.median(np.diff(t))],
            "test": drive.meta.get("test"),
        }
    return tests


def model_power(p: np.ndarray, T: dict, *, moving_noload_W: float = 0.0) -> np.ndarray:
    """Battery power [W] of parameter vector ``p`` (see ``PARAM_NAMES``) on test ``T``."""
    p0, c1, c2_mw, a_n, b_n, c_n, m_kg = p
    v = T["v"]
    moving = v > 0.0  # the engine's gate of the constant road-load term
    p_w = (np.where(moving, a_n, 0.0) + b_n * v + c_n * v * v + m_kg * T["a"]) * v
    return (
        p0
        + np.where(moving, moving_noload_W, 0.0)
        + p_w
        + c1 * np.abs(p_w)
        + c2_mw * 1e-6 * p_w * p_w
    )


def energy_Wh(power_W: np.ndarray, T: dict) -> float:
    return float(np.sum(power_W * T["dt"])) / 3600.0


def fit(
    tests: dict, names: list[str], *, standstill_W: float | None = None
) -> tuple[np.ndarray, np.ndarray]:
    """Least squares; with ``standstill_W`` the constant is held at that measured standstill
    power and ``P0_W`` becomes a no-load loss acting only while the wheels turn (a variant
    outside the contract, printed for comparison)."""

    def power(p, T):
        if standstill_W is None:
            return model_power(p, T)
        q = np.r_[standstill_W, p[1:]]
        return model_power(q, T, moving_noload_W=p[0])

    def residuals(p):
        out = []
        for n in names:
            T = tests[n]
            pm = power(p, T)
            out.append((pm - T["P"]) / 1000.0 / math.sqrt(pm.size))
            out.append([ENERGY_WEIGHT * (energy_Wh(pm, T) / energy_Wh(T["P"], T) - 1.0)])
        return np.concatenate(out)

    res = least_squares(residuals, X0, bounds=(LOWER, UPPER), x_scale=SCALE)
    jac = res.jac
    dof = max(res.fun.size - res.x.size, 1)
    cov = np.linalg.pinv(jac.T @ jac) * float(res.fun @ res.fun) / dof
    return res.x, np.sqrt(np.diag(cov))


def metrics(p: np.ndarray, tests: dict, *, standstill_W: float | None = None) -> list[dict]:
    rows = []
    for n, T in tests.items():
        if standstill_W is None:
            pm = model_power(p, T)
        else:
            pm = model_power(np.r_[standstill_W, p[1:]], T, moving_noload_W=p[0])
        e_meas, e_model = energy_Wh(T["P"], T), energy_Wh(pm, T)
        i_model = pm / T["U"]
        rmse = float(np.sqrt(np.mean((i_model - T["I"]) ** 2)))
        peak = float(np.max(np.abs(T["I"])))
        rows.append(
            {
                "test": n,
                "energy_meas_Wh": e_meas,
                "energy_model_Wh": e_model,
                "energy_error_pct": 100.0 * (e_model / e_meas - 1.0),
                "current_rmse_A": rmse,
                "peak_A": peak,
                "current_rmse_pct_of_peak": 100.0 * rmse / peak,
                "distance_km": float(np.sum(T["v"] * T["dt"])) / 1000.0,
            }
        )
    return rows


def print_table(rows: list[dict]) -> None:
    print("| test | energy measured [Wh] | model [Wh] | energy error [%] | current RMSE [A] |"
          " peak [A] | RMSE [% of peak] |")  # fmt: skip
    print("|---|---|---|---|---|---|---|")
    for r in rows:
        print(
            f"| {r['test']} | {r['energy_meas_Wh']:.0f} | {r['energy_model_Wh']:.0f} | "
            f"{r['energy_error_pct']:+.2f} | {r['current_rmse_A']:.2f} | {r['peak_A']:.0f} | "
            f"{r['current_rmse_pct_of_peak']:.2f} |"
        )
    worst_e = max(rows, key=lambda r: abs(r["energy_error_pct"]))
    worst_i = max(rows, key=lambda r: r["current_rmse_pct_of_peak"])
    n_e = sum(abs(r["energy_error_pct"]) <= TARGET_ENERGY_PCT for r in rows)
    n_i = sum(r["current_rmse_pct_of_peak"] <= TARGET_CURRENT_PCT_OF_PEAK for r in rows)
    print(
        f"energy within {TARGET_ENERGY_PCT:g} %: {n_e} of {len(rows)} (worst "
        f"{worst_e['energy_error_pct']:+.2f} %, {worst_e['test']}); current RMSE <= "
        f"{TARGET_CURRENT_PCT_OF_PEAK:g} % of peak: {n_i} of {len(rows)} (worst "
        f"{worst_i['current_rmse_pct_of_peak']:.2f} %, {worst_i['test']})"
    )


def parameter_file(
    p: np.ndarray,
    se: np.ndarray,
    names: list[str],
    standstill_W: float,
    mean_voltage_V: float,
    rate: str,
) -> str:
    """A parameter file (TOML) ``simulate`` and ``validate`` accept, every value sourced."""
    p0, c1, c2_mw, a_n, b_n, c_n, m_kg = p
    fit_src = (
        f"scripts/fit_dyno_losses.py, least squares on all {len(names)} bev-dyno tests "
        f"({rate} power and per-test energy)"
    )

    def src(i: int) -> str:
        return f"{fit_src}; standard error {se[i]:.4g}"

    lines = [
        "# BEV dyno car (Yuan et al., Patterns 5(4), 2024, MOTIVES-LAB, MIT licence): road load",
        "# and powertrain losses identified from its 17 chassis-dynamometer tests by",
        "# scripts/fit_dyno_losses.py (docs/validation.md). The car is not named by the data set,",
        "# so its road load and inertial mass are identified values, not published ones.",
        "",
        "[meta]",
        'name = "bev-dyno-losses"',
        'description = "BEV dyno car: road load and loss polynomial from all 17 dyno tests"',
        "",
        "[vehicle]",
        f'mass_kg = {{ value = {m_kg:.1f}, source = "{src(6)} (inertial mass, k = 1)" }}',
        'rotating_mass_factor = { value = 1.0, source = "identified mass is the inertial mass" }',
        f'road_load_A_N = {{ value = {a_n:.3f}, source = "{src(3)}" }}',
        f'road_load_B_N_per_mps = {{ value = {b_n:.4f}, source = "{src(4)}" }}',
        f'road_load_C_N_per_mps2 = {{ value = {c_n:.5f}, source = "{src(5)}" }}',
        'gravity_m_s2 = { value = 9.81, source = "standard gravity" }',
        'interval_speed = { value = 1.0, source = "the rows the losses were fitted on: each '
        "step at its interval's mean speed and acceleration (exact kinetic energy at any step; "
        'scripts/fit_dyno_losses.py)" }',
        "",
        "[powertrain]",
        'aux_current_A = { value = 0.0, source = "replaced by powertrain.accessory_power_W" }',
        'efficiency_drive = { value = 1.0, source = "pure loss polynomial (issue 11 contract)" }',
        'efficiency_regen = { value = 1.0, source = "pure loss polynomial (issue 11 contract)" }',
        f'loss_noload_W = {{ value = 0.0, source = "standstill power {standstill_W:.1f} W '
        "measured in all tests is carried by accessory_power_W (c0 and the accessories are one "
        'constant at every sample in the contract)" }',
        f'loss_linear = {{ value = {c1:.5f}, source = "{src(1)}" }}',
        f'loss_quadratic_per_W = {{ value = {c2_mw * 1e-6:.4e}, source = "{src(2)} (x1e-6)" }}',
        f'accessory_power_W = {{ value = {p0:.2f}, source = "{src(0)}; the measured mean at '
        f'standstill is {standstill_W:.1f} W" }}',
        "",
        "[battery]",
        'capacity_Ah = { value = 150.0, source = "assumed, as in docs/voltage-curve.md (the data '
        'set gives no capacity); enters only the SOC" }',
        f'voltage_V = {{ value = {mean_voltage_V:.1f}, source = "mean measured pack voltage over '
        'the 17 tests (constant-voltage model)" }',
        'resistance_ohm = { value = 0.0, source = "constant-voltage model" }',
        'soc_initial_pct = { value = 100.0, source = "assumed (no SOC channel)" }',
        "",
        "[thermal]",
        "# no temperature channel in the dyno set: a neutral, consistent thermal row (not fitted)",
        'heat_capacity_J_K = { value = 200000.0, source = "not identified (no temperature data)" }',
        'conductance_W_K = { value = 10.0, source = "not identified (no temperature data)" }',
        'resistance_ohm = { value = 0.05615, source = "docs/voltage-curve.md: dyno pack R from '
        'current steps, 56.15 mOhm" }',
        'entropic_V_K = { value = 0.0, source = "not identified" }',
        'heat_offset_W = { value = 0.0, source = "not identified" }',
        'ambient_C = { value = 23.0, source = "assumed test-cell temperature (not logged)" }',
    ]
    return "\n".join(lines) + "\n"


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument(
        "--data", type=Path, default=Path("../shared/data/bev-dyno/UDDS_HWY_US06_NYCC_CSS")
    )
    parser.add_argument("--out", type=Path, default=None, help="write the parameter file here")
    parser.add_argument(
        "--resample",
        type=float,
        default=None,
        metavar="HZ",
        help="average the tests to this rate before fitting (default: their own 20 Hz)",
    )
    args = parser.parse_args(argv)
    if not args.data.is_dir() or not any(args.data.glob("*.xlsx")):
        print(f"error: --data {args.data}: no .xlsx workbooks there", file=sys.stderr)
        return 2
    if args.resample is not None and not args.resample > 0.0:
        print(f"error: --resample {args.resample:g}: expected a rate > 0 Hz", file=sys.stderr)
        return 2
    tests = load_tests(args.data, args.resample)
    rate = "20 Hz" if args.resample is None else f"{args.resample:g} Hz"
    names = list(tests)
    stand = np.concatenate([T["P"][T["v"] <= STANDSTILL_MPS] for T in tests.values()])
    print(
        f"== {len(names)} tests; standstill samples {stand.size}, mean power {stand.mean():.1f} W"
    )
    p, se = fit(tests, names)
    print("== fitted (value, standard error)")
    for k, (name, val) in enumerate(zip(PARAM_NAMES, p, strict=True)):
        print(f"   {name:14s} {val:12.5g}  +- {se[k]:.3g}")
    rows = metrics(p, tests)
    print("== all tests from speed (this script's NumPy evaluation)")
    print_table(rows)
    # the contract applies c0 at every sample, standstill included; the data say otherwise
    # (about 17 W at standstill): the variant with a no-load loss only while moving
    pv, sev = fit(tests, names, standstill_W=float(stand.mean()))
    print(
        "== variant outside the contract: accessories = the measured standstill power, no-load "
        "loss only while moving"
    )
    for k, (name, val) in enumerate(zip(PARAM_NAMES, pv, strict=True)):
        label = "c0_moving_W" if k == 0 else name
        print(f"   {label:14s} {val:12.5g}  +- {sev[k]:.3g}")
    print_table(metrics(pv, tests, standstill_W=float(stand.mean())))
    if args.out:
        mean_u = float(np.mean(np.concatenate([T["U"] for T in tests.values()])))
        text = parameter_file(p, se, names, float(stand.mean()), mean_u, rate)
        args.out.write_text(text, encoding="utf-8")
        print(f"== parameter file written to {args.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())

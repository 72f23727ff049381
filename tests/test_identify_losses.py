"""The vehicle+losses stage (issue 13, item 5): the loss polynomial, accessory load and vehicle of
the issue 11 contract recovered from drives generated here from the contract's formula.

The drives' current is written out from the equations of ``../shared/docs/model-notes.md``
("Beyond the paper") in plain NumPy below; it shares no code with the package.
"""

from __future__ import annotations

import numpy as np
import pytest

from evtherm.identify import identify
from evtherm.identify.data import DriveArrays
from evtherm.identify.stages import fit_vehicle_losses, loss_candidates, model_power_current
from evtherm.params import load_params

K_ROT, G, AREA, RHO, VOLT = 1.05, 9.81, 2.3, 1.2, 360.0
TRUTH = {"vehicle.mass_kg": 1500.0, "vehicle.drag_coefficient": 0.29,
         "vehicle.rolling_resistance": 0.009, "powertrain.loss_linear": 0.08,
         "powertrain.loss_quadratic_per_W": 1.5e-6, "powertrain.accessory_power_W": 600.0,
}  # fmt: skip
ROAD = {"vehicle.road_load_A_N": 150.0, "vehicle.road_load_B_N_per_mps": 2.0,
        "vehicle.road_load_C_N_per_mps2": 0.45}  # fmt: skip


def _speed(n, seed):
    rng = np.random.default_rng(seed)
    t = np.arange(n, dtype=float)
    v = 14 + 10 * np.sin(2 * np.pi * t / (400 + 50 * seed)) + 5 * np.sin(2 * np.pi * t / 37)
    v += np.convolve(rng.normal(0, 2.0, n), np.ones(9) / 9, mode="same")
    stops = np.clip(((t % 500) - 30) / 12, 0, 1) * np.clip((500 - (t % 500)) / 12, 0, 1)
    return t, np.clip(v, 0, None) * stops


def _current(t, v, grade, values, road=False, interval=False):
    """i = (P_w + c1|P_w| + c2 P_w^2 + P_acc)/U, efficiencies 1 (the pure loss polynomial).

    Rows: the paper's sample speed and backward difference (Eq. 15), or with ``interval`` the
    mean speed and slope of the interval ``[t_j, t_j+1]`` (the last row: V_n, no slope)."""
    a = np.zeros_like(v)
    if interval:
        a[:-1] = np.diff(v) / np.diff(t)
        v = np.concatenate([0.5 * (v[:-1] + v[1:]), v[-1:]])
    else:
        a[1:] = np.diff(v) / np.diff(t)  # Eq. 15, backward difference
    m = values["vehicle.mass_kg"]
    alpha = np.arctan(grade)
    moving = v > 0
    if road:
        f = (np.where(moving, values["vehicle.road_load_A_N"], 0.0)
             + values["vehicle.road_load_B_N_per_mps"] * v
             + values["vehicle.road_load_C_N_per_mps2"] * v * v
             + K_ROT * m * a + m * G * np.sin(alpha))  # fmt: skip
    else:
        f = (K_ROT * m * a + m * G * np.sin(alpha)
             + np.where(moving, m * G * values["vehicle.rolling_resistance"] * np.cos(alpha), 0)
             + 0.5 * RHO * AREA * values["vehicle.drag_coefficient"] * v * v)  # fmt: skip
    pw = f * v
    p = (pw + values["powertrain.loss_linear"] * np.abs(pw)
         + values["powertrain.loss_quadratic_per_W"] * pw * pw
         + values["powertrain.accessory_power_W"])  # fmt: skip
    return p / VOLT, a


def _drives(values, road=False, noise_A=3.0, seed=0, n_drives=3, n=4000, interval=False):
    rng = np.random.default_rng(seed)
    out = []
    for k in range(n_drives):
        t, v = _speed(n, k + 1)
        grade = 0.03 * np.sin(2 * np.pi * t / (900 + 100 * k))
        i, a = _current(t, v, grade, values, road, interval)
        out.append(DriveArrays(f"d{k}", t, v, a, grade, current_A=i + rng.normal(0, noise_A, n),
                               voltage_V=np.full(n, VOLT)))  # fmt: skip
    return out


def _base(road=False):
    values = {"vehicle.rotating_mass_factor": K_ROT, "vehicle.gravity_m_s2": G,
              "vehicle.frontal_area_m2": AREA, "vehicle.air_density_kg_m3": RHO,
              "vehicle.air_density_from_ambient": 0.0, "vehicle.interval_speed": 0.0,
              "powertrain.efficiency_drive": 1.0,
              "powertrain.efficiency_regen": 1.0, "powertrain.aux_current_A": 0.0,
              "powertrain.loss_noload_W": 0.0,
              # start values away from the truth
              "vehicle.mass_kg": 1300.0, "vehicle.drag_coefficient": 0.35,
              "vehicle.rolling_resistance": 0.012, "powertrain.loss_linear": 0.05,
              "powertrain.loss_quadratic_per_W": 1e-7, "powertrain.accessory_power_W": 300.0,
    }  # fmt: skip
    if road:
        values.update({"vehicle.road_load_A_N": 100.0, "vehicle.road_load_B_N_per_mps": 0.5,
                       "vehicle.road_load_C_N_per_mps2": 0.3})  # fmt: skip
    else:
        values.update({"vehicle.road_load_A_N": None, "vehicle.road_load_B_N_per_mps": None,
                       "vehicle.road_load_C_N_per_mps2": None})  # fmt: skip
    return load_params("nissan-leaf-2013").with_values(values)


def test_package_power_model_matches_the_formula_written_here():
    truth = _base().with_values(TRUTH)
    drives = _drives(TRUTH, noise_A=0.0)
    got = model_power_current(drives, truth)
    np.testing.assert_allclose(got, np.concatenate([d.current_A for d in drives]), atol=1e-9)
    values = {**TRUTH, **ROAD}
    road = _base(road=True).with_values(values)
    drives = _drives(values, road=True, noise_A=0.0)
    got = model_power_current(drives, road)
    np.testing.assert_allclose(got, np.concatenate([d.current_A for d in drives]), atol=1e-9)


def test_power_model_follows_the_interval_rows_of_the_set():
    """With vehicle.interval_speed = 1 the stage's rows are the interval's, as the engine's."""
    truth = _base().with_values({**TRUTH, "vehicle.interval_speed": 1.0})
    drives = _drives(TRUTH, noise_A=0.0, interval=True)
    got = model_power_current(drives, truth)
    np.testing.assert_allclose(got, np.concatenate([d.current_A for d in drives]), atol=1e-9)
    paper = model_power_current(drives, truth.with_values({"vehicle.interval_speed": 0.0}))
    assert np.max(np.abs(paper - got)) > 1.0  # the conventions differ by amps here
    result = fit_vehicle_losses(_drives(TRUTH, seed=12, interval=True), truth.with_values(
        {"vehicle.mass_kg": 1300.0, "powertrain.loss_linear": 0.05}))  # fmt: skip
    for key in ("vehicle.mass_kg", "powertrain.loss_linear"):
        est, se = result.values[key], result.stderr[key]
        assert abs(est - TRUTH[key]) < 4 * se, (key, est, se)


@pytest.mark.parametrize("road", [False, True])
def test_vehicle_losses_recovered_within_their_intervals(road):
    values = {**TRUTH, **(ROAD if road else {})}
    base = _base(road)
    drives = _drives(values, road=road, seed=11)
    free = loss_candidates(base)
    assert ("vehicle.road_load_A_N" in free) == road and (
        "vehicle.drag_coefficient" in free
    ) != road
    result = fit_vehicle_losses(drives, base, free)
    assert result.info["converged"]
    for key in free:
        est, se = result.values[key], result.stderr[key]
        assert np.isfinite(se) and se > 0, key
        assert abs(est - values[key]) < 4 * se, (key, est, values[key], se)
        lo, hi = result.interval95[key]
        assert lo > 0 or key == "vehicle.road_load_B_N_per_mps"  # log space: never below zero


def test_identify_fits_the_losses_not_the_efficiencies_for_a_loss_form_set():
    """A base set in the loss form gets the loss stage, and its efficiencies stay 1."""
    drives = _drives(TRUTH, seed=3)
    ident = identify(drives, _base(), check=False)
    assert [s.stage for s in ident.stages][0] == "vehicle+losses"
    assert ident.params.powertrain.efficiency_drive == 1.0
    assert ident.params.powertrain.loss_linear == pytest.approx(0.08, abs=0.02)
    assert ident.params.powertrain.accessory_power_W == pytest.approx(600.0, rel=0.1)


def test_an_accessory_load_of_zero_is_fixed_at_zero_or_resolved_as_small():
    """Truth 0 (a physical value for it): either fixed at 0 by the identifiability analysis,
    or an estimate within 4 standard errors of 0; never a written negative load."""
    values = {**TRUTH, "powertrain.accessory_power_W": 0.0}
    for seed in (5, 6, 7):
        ident = identify(_drives(values, seed=seed), _base(), check=False)
        got = ident.params.powertrain.accessory_power_W
        stage = ident.stage("vehicle+losses")
        if "powertrain.accessory_power_W" in ident.fixed_by_data:
            assert got == 0.0
        else:
            assert 0.0 < got < 4 * stage.stderr["powertrain.accessory_power_W"]


def test_fit_command_takes_a_bound_on_a_default_loss_parameter(tmp_path):
    """--bound on a loss-stage candidate of the default free set is accepted (it was refused
    as 'not a free parameter' when the check knew only the paper's nine), and it binds."""
    import pandas as pd

    from evtherm.cli import main
    from evtherm.params import read_params, write_params

    base = tmp_path / "base.toml"
    write_params(_base(), base)
    paths = []
    for d in _drives(TRUTH, seed=4, n_drives=2):
        path = tmp_path / f"{d.name}.csv"
        frame = {"time_s": d.time_s, "speed_mps": d.speed_mps, "current_A": d.current_A,
                 "voltage_V": d.voltage_V, "grade": d.grade}  # fmt: skip
        pd.DataFrame(frame).to_csv(path, index=False)
        paths.append(str(path))
    out = tmp_path / "fit" / "set.toml"
    args = ["fit", *paths, "--params", str(base), "--quiet", "--no-figures", "--out", str(out),
            "--bound", "powertrain.loss_linear=0:0.05"]  # fmt: skip
    assert main(args) == 0
    assert read_params(out).powertrain.loss_linear <= 0.05 + 1e-9


def _voltage_drives(r_ref, ea, seed, n_drives=4, n=3000):
    """Terminal voltage ``U_oc - R_ref exp(E_a/R_g (1/T - 1/T_ref)) i`` written out here, the
    pack at a different temperature in each drive (5..35 C), a slow OCV drift, noise 0.2 V."""
    rng = np.random.default_rng(seed)
    out = []
    for k in range(n_drives):
        t = np.arange(n, dtype=float)
        i = np.repeat(rng.uniform(-60, 180, n // 20), 20)[:n] + rng.normal(0, 2, n)
        temp = np.full(n, 5.0 + 10.0 * k) + 2.0 * t / n
        factor = np.exp(ea / 8.314 * (1.0 / (temp + 273.0) - 1.0 / (25.0 + 273.0)))
        u = 380.0 - 0.002 * t - r_ref * factor * i + rng.normal(0, 0.2, n)
        out.append(DriveArrays(f"v{k}", t, np.zeros(n), np.zeros(n), np.zeros(n), current_A=i,
                               voltage_V=u, temperature_C=np.round(temp)))  # fmt: skip
    return out


def test_resistance_and_activation_energy_recovered_from_current_steps():
    from evtherm.identify.stages import fit_resistance

    base = _base().with_values({"battery.resistance_ohm": 0.05,
                                "battery.activation_energy_J_mol": 10000.0,
                                "battery.reference_temperature_C": 25.0})  # fmt: skip
    result = fit_resistance(_voltage_drives(0.08, 30000.0, seed=2), base)
    assert result.info["converged"] and result.metrics["steps"] > 100
    for key, truth in (("battery.resistance_ohm", 0.08),
                       ("battery.activation_energy_J_mol", 30000.0)):  # fmt: skip
        est, se = result.values[key], result.stderr[key]
        assert abs(est - truth) < 4 * se, (key, est, truth, se)
        assert se < 0.05 * truth
    assert result.interval95["battery.resistance_ohm"][0] > 0


def test_resistance_stage_warns_when_it_runs_out_of_evaluations():
    """A fit stopped by its evaluation budget is not presented as converged: the stage says so
    among its warnings (which the report and the command line print), as the other nonlinear
    stages do."""
    from evtherm.identify.stages import fit_resistance

    base = _base().with_values({"battery.resistance_ohm": 0.01,
                                "battery.activation_energy_J_mol": 1000.0})  # fmt: skip
    drives = _voltage_drives(0.08, 30000.0, seed=4)
    stopped = fit_resistance(drives, base, max_nfev=1)
    assert not stopped.info["converged"]
    assert any(w.startswith("resistance: did not converge") for w in stopped.warnings)
    full = fit_resistance(drives, base)
    assert full.info["converged"]
    assert not any("did not converge" in w for w in full.warnings)


def test_resistance_stage_takes_the_soc_factor_as_given():
    """With battery.resistance_soc_factor the steps follow R_ref f_T(T) f_SOC(SOC) (written out
    here: the straight line between the table's points); the stage fits R_ref and E_a with the
    table as given, and recovers them; without the table in the model the same steps give a
    different R_ref. A drive without an SOC channel has its SOC counted from the current."""
    from evtherm.identify.stages import drive_soc_pct, fit_resistance

    table = {"soc_pct": [20.0, 50.0, 90.0], "factor": [1.6, 1.0, 1.3]}
    rng = np.random.default_rng(5)
    drives = []
    for k in range(4):
        n = 3000
        t = np.arange(n, dtype=float)
        i = np.repeat(rng.uniform(-60, 180, n // 20), 20)[:n] + rng.normal(0, 2, n)
        temp = np.full(n, 5.0 + 10.0 * k)
        soc = 95.0 - 75.0 * t / n
        f_soc = np.where(soc < 50.0, 1.6 + (1.0 - 1.6) * (soc - 20.0) / 30.0,
                         1.0 + (1.3 - 1.0) * (soc - 50.0) / 40.0)  # fmt: skip
        f_soc = np.where(soc > 90.0, 1.3, f_soc)
        factor = np.exp(30000.0 / 8.314 * (1.0 / (temp + 273.0) - 1.0 / 298.0)) * f_soc
        u = 380.0 - 0.002 * t - 0.08 * factor * i + rng.normal(0, 0.2, n)
        drives.append(DriveArrays(f"s{k}", t, np.zeros(n), np.zeros(n), np.zeros(n),
                                  current_A=i, voltage_V=u, temperature_C=temp,
                                  soc_pct=soc))  # fmt: skip
    base = _base().with_values({"battery.resistance_ohm": 0.05,
                                "battery.activation_energy_J_mol": 10000.0,
                                "battery.resistance_soc_factor": table})  # fmt: skip
    result = fit_resistance(drives, base)
    for key, truth in (("battery.resistance_ohm", 0.08),
                       ("battery.activation_energy_J_mol", 30000.0)):  # fmt: skip
        est, se = result.values[key], result.stderr[key]
        assert abs(est - truth) < 4 * se and se < 0.05 * truth, (key, est, truth, se)
    plain = fit_resistance(drives, base.with_values({"battery.resistance_soc_factor": None}))
    assert plain.values["battery.resistance_ohm"] > 0.088  # the table's mean is above 1
    # without the SOC channel: counted from soc_initial_pct with the current (Eq. 21)
    d = drives[0]
    start = base.with_values({"battery.soc_initial_pct": 95.0})
    d.soc_pct = None
    counted = drive_soc_pct(d, start)
    charge = np.concatenate([[0.0], np.cumsum(d.current_A[:-1])]) / 3600.0  # 1 s steps
    np.testing.assert_allclose(counted, 95.0 - 100.0 * charge / start.battery.capacity_Ah)
    assert fit_resistance(drives, start).info["converged"]


def test_resistance_stage_skipped_with_the_reason_without_steps():
    """A drive whose current never steps by 30 A within 1 s cannot give the resistance: the
    stage is skipped with the reason (here the only stage: no set, a DataError naming it)."""
    from evtherm.errors import DataError

    drives = _voltage_drives(0.08, 30000.0, seed=3, n_drives=1)
    d = drives[0]
    d.current_A = np.full(len(d), 50.0) + np.sin(d.time_s / 100.0)
    base = _base().with_values({"battery.resistance_ohm": 0.05})
    with pytest.raises(DataError, match="resistance: resistance stage: only 0 current steps"):
        identify(drives, base, free=["battery.resistance_ohm"], check=False)

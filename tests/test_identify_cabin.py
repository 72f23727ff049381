"""The cabin stage of the identification (issue 12): its model against an independent
closed form, and recovery of a cabin the compiled engine simulated."""

from __future__ import annotations

import math

import numpy as np
import pytest

from evtherm import load_params, simulate
from evtherm.cycles import Cycle
from evtherm.identify import identify
from evtherm.identify.cabin import (
    AC_COP,
    CAB_C,
    CAB_GAIN,
    CAB_UA,
    CABIN_KEYS,
    binned,
    cabin_path,
    fit_cabin,
)
from evtherm.io.arrays import DriveArrays

LEAF = "nissan-leaf-2013"
TRUTH = {CAB_C: 120000.0, CAB_UA: 80.0, CAB_GAIN: 250.0, AC_COP: 2.6}


def cabin_set(**extra):
    return load_params(LEAF).with_values(
        {
            "hvac.enabled": 1.0,
            "hvac.setpoint_C": 22.0,
            "hvac.solar_gain_W": 0.0,
            "hvac.control_time_constant_s": 200.0,
            "hvac.heater_max_W": 5000.0,
            "hvac.ac_max_W": 3500.0,
            "hvac.heater_cop_at_0C": 1.0,
            "hvac.heater_cop_per_K": 0.0,
            "hvac.ac_cop_per_K": 0.0,
            "hvac.heater_to_pack_fraction": 0.0,
            **TRUTH,
            **extra,
        }
    )


def engine_drive(ambient_C: float, cabin0_C: float, name: str, duration_s: float = 3600.0,
                 **extra):  # fmt: skip
    """A parked hour simulated by the package with its climate control: the cabin sensor,
    the heater's and the A/C's electrical power as a logger would record them (``extra``:
    more parameter values; with the heater loop on, its temperature as the heater-core
    channel)."""
    t = np.arange(0.0, duration_s + 0.5, 1.0)
    cyc = Cycle(t, np.zeros_like(t), name=name, ambient_C=np.full(t.size, ambient_C))
    p = cabin_set(**{"hvac.cabin_initial_C": cabin0_C}, **extra)
    ts = simulate(cyc, p, t0_C=20.0, soc0_pct=90.0).timeseries
    heat = np.asarray(ts["hvac_heat_W"])
    elec = np.asarray(ts["hvac_power_W"])
    heating = heat > 0
    core = np.asarray(ts["heater_loop_C"]) if "heater_loop_C" in ts else None
    return DriveArrays(
        name=name, time_s=t, speed_mps=np.zeros_like(t), accel_mps2=np.zeros_like(t),
        grade=np.zeros_like(t), ambient_C=np.full(t.size, ambient_C),
        heater_power_W=np.where(heating, elec, 0.0), ac_power_W=np.where(heating, 0.0, elec),
        cabin_C=np.asarray(ts["cabin_C"]), heater_core_C=core, source=name,
    )  # fmt: skip


def test_cabin_path_is_the_exact_step_written_out():
    """``cabin_path`` (a linear filter) against the exact step of ``dT/dt = tau - eta T`` with
    the coefficients held over each bin, written here as T + (tau - eta T) dt phi(-eta dt)."""
    rng = np.random.default_rng(3)
    n = 200
    piece = {
        "ambient": rng.uniform(-10, 35, n),
        "heater": rng.uniform(0, 4000, n) * (rng.random(n) < 0.5),
        "ac": rng.uniform(0, 2500, n) * (rng.random(n) < 0.5),
        "cabin": np.full(n, 30.0),
        "every_s": 5.0,
    }
    base = cabin_set(**{"hvac.solar_gain_W": 40.0, "hvac.heater_to_pack_fraction": 0.2,
                        "hvac.heater_cop_at_0C": 2.0, "hvac.heater_cop_per_K": 0.03,
                        "hvac.ac_cop_per_K": -0.04})  # fmt: skip
    got = cabin_path(piece, TRUTH, base)
    c, ua, gain, cop_ref = (TRUTH[k] for k in CABIN_KEYS)
    temp = 30.0
    for k in range(n):
        assert got[k] == pytest.approx(temp, abs=1e-9)
        amb = min(max(piece["ambient"][k], -40.0), 60.0)
        heater = piece["heater"][k] * (2.0 + 0.03 * amb) * (1 - 0.2)
        cooler = piece["ac"][k] * (cop_ref - 0.04 * (amb - 25.0))
        tau = (ua * piece["ambient"][k] + 40.0 + gain + heater - cooler) / c
        eta = ua / c
        x = -eta * 5.0
        temp = temp + (tau - eta * temp) * 5.0 * (math.expm1(x) / x)


def test_the_stage_recovers_a_cabin_the_engine_simulated():
    """Heating in the cold and cooling in the heat, from the package's own climate control:
    at 1 s bins the stage's recursion is the engine's, so the fit returns the cabin's
    parameters to rounding."""
    drives = [engine_drive(-7.0, -7.0, "cold"), engine_drive(35.0, 45.0, "hot")]
    assert drives[0].heater_power_W.mean() > 500 and drives[1].ac_power_W.mean() > 500
    start = cabin_set(**{CAB_C: 60000.0, CAB_UA: 150.0, CAB_GAIN: 50.0, AC_COP: 1.5})
    stage = fit_cabin(drives, start, list(CABIN_KEYS), every_s=1.0)
    assert stage.names == list(CABIN_KEYS)
    for k in CABIN_KEYS:
        assert stage.values[k] == pytest.approx(TRUTH[k], rel=1e-5), k
        lo, hi = stage.interval95[k]
        assert 0 < lo <= stage.values[k] <= hi, k
    assert stage.metrics["rmse"] < 1e-4


def test_noisy_sensor_intervals_cover_the_truth_and_stay_positive():
    rng = np.random.default_rng(11)
    drives = [engine_drive(-7.0, -7.0, "cold"), engine_drive(35.0, 45.0, "hot")]
    for d in drives:
        d.cabin_C = d.cabin_C + rng.normal(0.0, 0.3, d.cabin_C.size)
    stage = fit_cabin(drives, cabin_set(), list(CABIN_KEYS), every_s=5.0)
    for k in (CAB_C, CAB_UA, AC_COP):
        lo, hi = stage.interval95[k]
        assert 0 < lo < hi
        # 5 s bins of a 1 s process: a small bias besides the noise
        assert lo * 0.97 <= TRUTH[k] <= hi * 1.03, (k, lo, hi)


def test_a_saturated_sensor_is_not_observed_and_a_drive_starts_inside_its_range():
    d = engine_drive(-7.0, -7.0, "cold")
    d.meta = {"cabin_sensor_range_C": [10.0, 39.8]}
    d.cabin_C = np.maximum(d.cabin_C, 10.0)  # the i3's sensor floor
    piece = binned(d, 5.0)
    assert piece["cabin"][0] > 10.0
    assert piece["observed"].all()  # everything from the first bin above the floor
    first = np.flatnonzero(d.cabin_C > 10.0)[0]
    assert piece["time_s"][0] >= d.time_s[first] - 5.0


def test_no_ac_power_keeps_the_ac_cop_and_the_pipeline_reports_the_stage():
    d = engine_drive(-7.0, -7.0, "cold")
    stage = fit_cabin([d], cabin_set(), list(CABIN_KEYS), every_s=1.0)
    assert AC_COP not in stage.names and stage.fixed[AC_COP] == TRUTH[AC_COP]
    out = identify([d], cabin_set(), free=[CAB_C, CAB_UA, CAB_GAIN, AC_COP], check=False)
    cabin = out.stage("cabin")
    assert cabin is not None
    # the pipeline's 5 s bins of the 1 s process: within a few per cent
    assert out.params.hvac.cabin_conductance_W_K == cabin.values[CAB_UA]
    assert cabin.values[CAB_UA] == pytest.approx(80.0, rel=0.05)
    assert any("hvac.ac_cop_at_25C kept" in n for n in out.notes)
    assert "cabin" in [s["stage"] for s in out.to_dict()["stages"]]


def test_drives_without_a_cabin_sensor_skip_the_stage_with_the_reason():
    d = engine_drive(-7.0, -7.0, "cold")
    d.cabin_C = None
    d.current_A = np.full(d.time_s.size, 10.0)
    d.temperature_C = np.full(d.time_s.size, 20.0)
    out = identify([d], cabin_set(), free=[CAB_C, "thermal.conductance_W_K"], check=False)
    assert "cabin_C" in out.skipped["cabin"]


# --------------------------------------------------------------------------------------------
# the heater loop (hvac.heater_loop)
# --------------------------------------------------------------------------------------------
LOOP_TRUTH = {"hvac.loop_heat_capacity_J_K": 15000.0, "hvac.heater_core_conductance_W_K": 60.0}
LOOP_ON = {"hvac.heater_loop": 1.0, "hvac.loop_supply_max_C": 70.0,
           "hvac.loop_time_constant_s": 60.0, **LOOP_TRUTH}  # fmt: skip


def loop_drive(ambient_C, cabin0_C, loop0_C, name, duration_s=3600.0):
    """A parked hour with the heater loop, as a logger records it: cabin sensor, heater-core
    coolant temperature, heater and A/C power."""
    drive = engine_drive(ambient_C, cabin0_C, name, duration_s, **LOOP_ON,
                         **{"hvac.loop_initial_C": loop0_C})  # fmt: skip
    assert drive.heater_core_C is not None
    return drive


def test_loop_path_is_the_two_node_exact_step_written_out():
    """``loop_path`` against the two nodes' exact step with the inputs held over each bin,
    written here through the eigen-decomposition of A (no block exponential)."""
    from evtherm.identify.cabin import loop_path

    rng = np.random.default_rng(8)
    n = 150
    piece = {
        "ambient": rng.uniform(-10, 35, n),
        "heater": rng.uniform(0, 4000, n) * (rng.random(n) < 0.5),
        "ac": rng.uniform(0, 2500, n) * (rng.random(n) < 0.3),
        "cabin": np.full(n, 12.0),
        "core": np.full(n, 40.0),
        "every_s": 5.0,
    }
    base = cabin_set(**LOOP_ON, **{"hvac.solar_gain_W": 40.0, "hvac.heater_to_pack_fraction": 0.2})
    values = {**TRUTH, **LOOP_TRUTH}
    cab, loop = loop_path(piece, values, base)
    c, ua, gain, cop_ref = (TRUTH[k] for k in CABIN_KEYS)
    cl, k = LOOP_TRUTH.values()
    a = np.array([[-(ua + k) / c, k / c], [k / cl, -k / cl]])
    lam, vec = np.linalg.eig(a)
    inv = np.linalg.inv(vec)
    x = np.array([12.0, 40.0])
    for j in range(n):
        assert cab[j] == pytest.approx(x[0], abs=1e-9) and loop[j] == pytest.approx(x[1], abs=1e-9)
        amb = piece["ambient"][j]
        b = np.array([(ua * amb + 40.0 + gain - cop_ref * piece["ac"][j]) / c,
                      0.8 * piece["heater"][j] / cl])  # fmt: skip
        steady = -np.linalg.solve(a, b)
        x = steady + (vec * np.exp(lam * 5.0)) @ inv @ (x - steady)


def test_the_stage_recovers_a_heater_loop_the_engine_simulated():
    drives = [loop_drive(-7.0, -7.0, -7.0, "cold"), loop_drive(35.0, 45.0, 40.0, "hot"),
              loop_drive(0.0, 15.0, 55.0, "warm loop")]  # fmt: skip
    assert drives[0].heater_power_W.mean() > 500 and drives[1].ac_power_W.mean() > 500
    start = cabin_set(**{**LOOP_ON, CAB_C: 60000.0, CAB_UA: 150.0, CAB_GAIN: 50.0, AC_COP: 1.5,
                         "hvac.loop_heat_capacity_J_K": 5000.0,
                         "hvac.heater_core_conductance_W_K": 150.0})  # fmt: skip
    free = [*CABIN_KEYS, *LOOP_TRUTH]
    stage = fit_cabin(drives, start, free, every_s=1.0)
    assert stage.names == free
    for key, value in {**TRUTH, **LOOP_TRUTH}.items():
        assert stage.values[key] == pytest.approx(value, rel=1e-5), key
    assert stage.metrics["rmse"] < 1e-4 and stage.metrics["heater_core_rmse_C"] < 1e-4
    # without the loop in the base set, the loop keys are not the stage's
    plain = fit_cabin([engine_drive(-7.0, -7.0, "cold")], cabin_set(), free, every_s=1.0)
    assert not set(LOOP_TRUTH) & set(plain.names)

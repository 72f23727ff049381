"""The cabin, its climate control and the pack's heat paths (issue 12).

Checked against what shares no code with the package: closed forms of the cabin's exponential
approach (saturated heater: exact at any step; tracking controller: first order in dt), the
energy balance of an ``R = 0`` pack at constant voltage, the pack's closed form under a
constant heat input, the COP lines and the capacity limits written out here, and the
plain-Python reference model (``tests/reference_model.py``) on a drive that heats and cools.
The engine's ``cabin_terms`` is held equal to its NumPy twin ``evtherm.cabin.controller``.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

import reference_model as ref
from evtherm import load_params, simulate
from evtherm.cycles import Cycle
from modelsets import PAPER_CONSTANT_V as PAPER

LEAF = "nissan-leaf-2013"
#: the paper's model (every issue 11 term off), a constant-voltage pack with R = 0
CABIN = {
    "hvac.enabled": 1.0,
    "hvac.setpoint_C": 22.0,
    "hvac.cabin_heat_capacity_J_K": 120000.0,
    "hvac.cabin_conductance_W_K": 80.0,
    "hvac.solar_gain_W": 150.0,
    "hvac.internal_gain_W": 100.0,
    "hvac.control_time_constant_s": 200.0,
    "hvac.heater_max_W": 5000.0,
    "hvac.ac_max_W": 3500.0,
    "hvac.heater_cop_at_0C": 1.0,
    "hvac.heater_cop_per_K": 0.0,
    "hvac.ac_cop_at_25C": 2.6,
    "hvac.ac_cop_per_K": -0.05,
    "hvac.heater_to_pack_fraction": 0.1,
}


def params(**extra):
    return load_params(LEAF).with_values({**PAPER, **CABIN, **extra})


def standstill(duration_s=3600.0, dt=1.0, ambient=-7.0, **channels):
    t = np.arange(0.0, duration_s + dt / 2, dt)
    return Cycle(t, np.zeros_like(t), name="parked", ambient_C=np.full(t.size, ambient), **channels)


# --------------------------------------------------------------------------------------------
# closed forms
# --------------------------------------------------------------------------------------------
@pytest.mark.parametrize("dt", [1.0, 10.0, 60.0])
def test_saturated_heater_is_the_exact_exponential_at_any_step(dt):
    """Heater at its maximum all along: dT/dt = (UA (T_a - T) + gains + (1-f) Q_max)/C."""
    ua, c, gains, f, q_max, amb = 80.0, 120000.0, 250.0, 0.1, 1500.0, -10.0
    p = params(**{"hvac.heater_max_W": q_max})
    r = simulate(standstill(3600.0, dt, amb), p)
    t = r.timeseries["time_s"].to_numpy()
    t_inf = amb + (gains + (1 - f) * q_max) / ua
    expected = t_inf + (amb - t_inf) * np.exp(-ua / c * t)  # soaked start at the ambient
    assert t_inf < 22.0  # never reaches the set point: saturated throughout
    np.testing.assert_allclose(r.timeseries["cabin_C"], expected, rtol=0, atol=1e-9)
    np.testing.assert_allclose(r.timeseries["hvac_heat_W"], q_max, rtol=1e-15)
    np.testing.assert_allclose(r.timeseries["heat_to_pack_W"], f * q_max, rtol=1e-15)
    np.testing.assert_allclose(r.timeseries["hvac_power_W"], q_max, rtol=1e-15)  # PTC: COP 1


def test_tracking_controller_converges_first_order_to_the_exponential_approach():
    """Unsaturated: dT/dt = (T_set - T)/tau, so T = T_set + (T0 - T_set) exp(-t/tau)."""
    tau, t0, t_set = 200.0, 16.0, 22.0
    errors = []
    for dt in (4.0, 2.0, 1.0):
        p = params(**{"hvac.cabin_initial_C": t0, "hvac.heater_max_W": 1e5})
        r = simulate(standstill(1200.0, dt, 5.0), p)
        t = r.timeseries["time_s"].to_numpy()
        expected = t_set + (t0 - t_set) * np.exp(-t / tau)
        errors.append(np.max(np.abs(r.timeseries["cabin_C"].to_numpy() - expected)))
    assert errors[-1] < 0.02
    orders = [math.log2(errors[k] / errors[k + 1]) for k in range(2)]
    assert all(0.9 < q < 1.1 for q in orders), (errors, orders)


def test_steady_state_at_the_set_point_holds_the_losses():
    """At the set point the heater covers UA (T_set - T_a) - gains, a share f of it to the pack."""
    amb, ua, gains, f = 0.0, 80.0, 250.0, 0.1
    p = params(**{"hvac.cabin_initial_C": 22.0})
    r = simulate(standstill(600.0, 1.0, amb), p)
    heater = (ua * (22.0 - amb) - gains) / (1 - f)
    np.testing.assert_allclose(r.timeseries["cabin_C"], 22.0, atol=1e-9)
    np.testing.assert_allclose(r.timeseries["hvac_heat_W"], heater, rtol=1e-9)
    np.testing.assert_allclose(r.timeseries["heat_to_pack_W"], f * heater, rtol=1e-9)


def test_ac_saturated_in_the_heat_draws_its_heat_over_the_cop_line():
    amb = 40.0
    p = params(**{"hvac.ac_max_W": 2000.0, "hvac.cabin_initial_C": 45.0})
    r = simulate(standstill(300.0, 1.0, amb), p)
    cop = 2.6 - 0.05 * (amb - 25.0)
    np.testing.assert_allclose(r.timeseries["hvac_heat_W"], -2000.0, rtol=1e-15)
    np.testing.assert_allclose(r.timeseries["hvac_power_W"], 2000.0 / cop, rtol=1e-12)
    np.testing.assert_allclose(r.timeseries["heat_to_pack_W"], 0.0, atol=0)


def test_cop_is_evaluated_at_the_clamped_ambient():
    p = params(**{"hvac.heater_cop_at_0C": 2.0, "hvac.heater_cop_per_K": 0.02})
    r = simulate(standstill(60.0, 1.0, -50.0), p)
    cop = 2.0 + 0.02 * (-40.0)  # clamped at -40 C
    ts = r.timeseries
    np.testing.assert_allclose(ts["hvac_power_W"], ts["hvac_heat_W"] / cop, rtol=1e-12)


def test_limits_hold_on_a_drive_that_heats_and_cools():
    t = np.arange(0.0, 4000.0, 1.0)
    amb = 12.0 + 25.0 * np.sin(t / 600.0)  # -13 .. 37 C
    cyc = Cycle(t, 12.0 + 8.0 * np.sin(t / 40.0), name="swing", ambient_C=amb)
    ts = simulate(cyc, params()).timeseries
    assert (ts["hvac_heat_W"] > 0).any() and (ts["hvac_heat_W"] < 0).any()
    assert ts["hvac_heat_W"].max() <= 5000.0 and ts["hvac_heat_W"].min() >= -3500.0
    assert (ts["hvac_power_W"] >= 0).all()


def test_energy_balance_of_the_climate_control():
    """R = 0 and a constant voltage: the pack's energy with the cabin on minus off is the
    integral of the HVAC's electrical power (held over each step), and that is the summary's."""
    cyc = Cycle(np.arange(0.0, 1800.0, 0.5), np.full(3600, 15.0), name="steady",
                ambient_C=np.full(3600, -5.0))  # fmt: skip
    on = simulate(cyc, params())
    off = simulate(cyc, params(**{"hvac.enabled": 0.0}))
    t = on.timeseries["time_s"].to_numpy()
    p = on.timeseries["hvac_power_W"].to_numpy()
    integral_Wh = float(np.sum(p[:-1] * np.diff(t))) / 3600.0
    delta_Wh = on.timeseries["energy_Wh"].iloc[-1] - off.timeseries["energy_Wh"].iloc[-1]
    assert integral_Wh > 500.0
    assert delta_Wh == pytest.approx(integral_Wh, rel=1e-12)
    # the summary integrates over the rows written (the last row's power acts past the end)
    assert on.summary["hvac_energy_kWh"] * 1000.0 == pytest.approx(integral_Wh, rel=1e-12)
    assert off.summary["hvac_energy_kWh"] == 0.0 and off.summary["cabin_final_C"] is None


def test_a_drive_heat_input_enters_the_pack_as_its_closed_form():
    """Standstill, no current: C dT/dt = UA (T_a - T) - Q0 + Q_in, so T -> T_a + (Q_in - Q0)/UA."""
    q_in, amb, t0 = 900.0, 0.0, 5.0
    p = load_params(LEAF).with_values(PAPER | {"powertrain.aux_current_A": 0.0})
    th = p.thermal
    cyc = standstill(7200.0, 5.0, amb, heat_W=np.full(1441, q_in))
    r = simulate(cyc, p, t0_C=t0)
    t = r.timeseries["time_s"].to_numpy()
    assert np.all(r.timeseries["current_A"] == 0.0)
    t_inf = amb + (q_in - th.heat_offset_W) / th.conductance_W_K
    expected = t_inf + (t0 - t_inf) * np.exp(-th.conductance_W_K / th.heat_capacity_J_K * t)
    np.testing.assert_allclose(r.timeseries["temperature_C"], expected, rtol=0, atol=1e-9)
    np.testing.assert_allclose(r.timeseries["heat_to_pack_W"], q_in)


# --------------------------------------------------------------------------------------------
# the plain-Python reference model, and the twin
# --------------------------------------------------------------------------------------------
REF_BASE = {
    **{k: v for k, v in load_params(LEAF).with_values(PAPER).flat().items()
       if not k.startswith("hvac.")},
    **CABIN,
    "hvac.cabin_initial_C": None,
    "btms.heating_setpoint_C": 12.0,
    "btms.heating_power_W": 2000.0,
    "battery.resistance_ohm": 0.05,
}  # fmt: skip


@pytest.mark.parametrize("integrator", ["exact", "euler"])
def test_cabin_against_the_reference_model(integrator):
    rng = np.random.default_rng(12)
    t = np.cumsum(rng.uniform(0.5, 3.0, 3000))
    speed = np.clip(14.0 + 10.0 * np.sin(t / 70.0) + rng.normal(0, 1, t.size), 0, None)
    amb = 10.0 + 22.0 * np.sin(t / 900.0)
    heat = 300.0 * (1 + np.sin(t / 200.0))
    p = load_params(LEAF).with_values(REF_BASE)
    cyc = Cycle(t, speed, name="ref", ambient_C=amb, heat_W=heat)
    result = simulate(cyc, p, t0_C=3.0, soc0_pct=95.0, integrator=integrator)
    values = {k: v for k, v in REF_BASE.items()}
    columns, status = ref.run(
        values, list(t), list(speed), curve=values["battery.voltage_V"], t0_C=3.0,
        soc0_pct=95.0, integrator=integrator, ambient_C=amb, pack_heat_W=heat,
    )  # fmt: skip
    ts = result.timeseries
    assert result.status == status
    assert (ts["hvac_heat_W"] > 0).any() and (ts["hvac_heat_W"] < 0).any()
    assert (ts["btms_mode"] == 1).any()
    for name in (*ref.COLUMNS, *ref.CABIN_COLUMNS):
        expected = np.asarray(columns[name], dtype=float)
        scale = max(float(np.max(np.abs(expected))), 1e-300)
        np.testing.assert_allclose(
            ts[name].to_numpy(dtype=float), expected, rtol=1e-9, atol=1e-9 * scale, err_msg=name
        )


def test_engine_cabin_terms_equal_the_numpy_twin():
    from evtherm.cabin import controller
    from evtherm.engine import layout
    from evtherm.engine.step import cabin_terms, run_constants

    rng = np.random.default_rng(5)
    for k in range(300):
        extra = {
            "hvac.heater_to_pack_fraction": rng.uniform(0, 0.9),
            "hvac.heater_cop_at_0C": rng.uniform(1, 3),
            "hvac.heater_cop_per_K": rng.uniform(0, 0.02),
            "hvac.ac_cop_per_K": rng.uniform(-0.03, 0),
            "hvac.setpoint_C": rng.uniform(16, 28),
        }
        p = params(**extra)
        c = np.empty(layout.N_CONSTANTS)
        run_constants(layout.pack_scalars(p), layout.pack_vehicle(p), c, 1, 0)
        cabin, amb = rng.uniform(-30, 60), rng.uniform(-45, 50)
        elec, to_pack, heater, cooler, tau, eta = cabin_terms(list(c), 1, 0, cabin, amb)
        want = controller(p.hvac, cabin, amb)
        got = {"electrical_W": elec, "to_pack_W": to_pack, "heater_W": heater,
               "cooler_W": cooler, "tau_K_s": tau, "eta_per_s": eta}  # fmt: skip
        for key, value in got.items():
            assert value == pytest.approx(float(want[key]), rel=1e-12, abs=1e-12), (k, key)


def test_numpy_twin_against_the_reference_model():
    """``evtherm.cabin.controller`` (the documented NumPy form) against the reference's
    ``cabin_control`` (plain Python, written from the model notes) over the whole range: both
    saturations, COPs on both sides of their clamps, heater-to-pack fractions 0-0.9; ``tau``
    and ``eta`` against ``C dT/dt = UA (T_amb - T) + gains + (1 - f) Q_h - Q_c`` written here."""
    from evtherm.cabin import controller

    rng = np.random.default_rng(9)
    for k in range(400):
        extra = {
            "hvac.heater_to_pack_fraction": float(rng.choice([0.0, rng.uniform(0, 0.9)])),
            "hvac.heater_cop_at_0C": rng.uniform(1, 3),
            "hvac.heater_cop_per_K": rng.uniform(0, 0.02),
            "hvac.ac_cop_at_25C": rng.uniform(2, 4),
            "hvac.ac_cop_per_K": rng.uniform(-0.03, 0),
            "hvac.setpoint_C": rng.uniform(16, 28),
            "hvac.heater_max_W": rng.uniform(500, 6000),
            "hvac.ac_max_W": rng.uniform(500, 5000),
        }
        p = params(**extra)
        values = {**CABIN, **extra}
        cabin, amb = rng.uniform(-30, 60), rng.uniform(-60, 75)  # beyond the COP clamps too
        elec, to_pack, heater, cooler = ref.cabin_control(values, cabin, amb)
        got = controller(p.hvac, cabin, amb)
        f = values["hvac.heater_to_pack_fraction"]
        ua, c_cab = values["hvac.cabin_conductance_W_K"], values["hvac.cabin_heat_capacity_J_K"]
        gains = values["hvac.solar_gain_W"] + values["hvac.internal_gain_W"]
        dT_dt = (ua * (amb - cabin) + gains + (1.0 - f) * heater - cooler) / c_cab
        expected = {"electrical_W": elec, "to_pack_W": to_pack, "heater_W": heater,
                    "cooler_W": cooler, "to_cabin_W": (1.0 - f) * heater - cooler}  # fmt: skip
        for key, value in expected.items():
            assert float(got[key]) == pytest.approx(value, rel=1e-12, abs=1e-9), (k, key)
        rate = float(got["tau_K_s"]) - float(got["eta_per_s"]) * cabin
        assert rate == pytest.approx(dT_dt, rel=1e-9, abs=1e-12), k
        assert float(got["eta_per_s"]) == pytest.approx(ua / c_cab, rel=1e-15)


@pytest.mark.parametrize("interval", [0.0, 1.0])
def test_online_stepper_with_the_cabin_against_the_reference_model(interval):
    """The online stepper's own cabin coupling (heat to the pack, the climate control's power,
    the cabin's step) against the reference model, both row conventions."""
    from evtherm import OnlineStepper

    rng = np.random.default_rng(4)
    t = np.arange(0.0, 1800.0, 2.0)
    speed = np.clip(13.0 + 9.0 * np.sin(t / 60.0) + rng.normal(0, 0.5, t.size), 0, None)
    amb = np.where(t < 900.0, -8.0, 34.0)  # the heater, then the A/C
    values = {**REF_BASE, "vehicle.interval_speed": interval, "hvac.heater_to_pack_fraction": 0.3}
    columns, status = ref.run(
        values, list(t), list(speed), curve=values["battery.voltage_V"], t0_C=3.0,
        soc0_pct=95.0, ambient_C=amb,
    )  # fmt: skip
    assert status == "complete"
    assert max(columns["heat_to_pack_W"]) > 100.0 and min(columns["hvac_heat_W"]) < -100.0
    stepper = OnlineStepper(load_params(LEAF).with_values(values), 3.0, 95.0)
    got = np.array(
        [stepper.step(speed[j], amb[j], t[j] - t[j - 1] if j else 0.0) for j in range(t.size)]
    )
    for k, name in enumerate(("temperature_C", "soc_pct")):
        np.testing.assert_allclose(got[:, k], columns[name], rtol=1e-9, atol=1e-9, err_msg=name)
    current = np.asarray(columns["current_A"])
    if interval:  # the current returned is that of the interval just ended
        np.testing.assert_allclose(got[1:, 2], current[:-1], rtol=1e-9, atol=1e-9)
    else:
        np.testing.assert_allclose(got[:, 2], current, rtol=1e-9, atol=1e-9)


# --------------------------------------------------------------------------------------------
# every path: compiled loop, batch (cabins in the lock-step lanes), online stepper
# --------------------------------------------------------------------------------------------
def test_compiled_batch_and_online_agree_with_simulate():
    from evtherm import OnlineStepper
    from evtherm.batch import simulate_batch

    t = np.arange(0.0, 900.0, 1.0)
    speed = np.clip(12.0 + 9.0 * np.sin(t / 50.0), 0, None)
    cyc = Cycle(t, speed, name="mixed", ambient_C=np.full(t.size, -3.0))
    p_on, p_off = params(), params(**{"hvac.enabled": 0.0})
    plain = simulate(cyc, p_on, t0_C=0.0, soc0_pct=90.0, jit=False)
    compiled = simulate(cyc, p_on, t0_C=0.0, soc0_pct=90.0, jit=True)
    for name in ("cabin_C", "hvac_power_W", "temperature_C", "energy_Wh"):
        np.testing.assert_allclose(compiled.timeseries[name], plain.timeseries[name], rtol=1e-12)
    batch = simulate_batch([cyc], [p_off, p_on, p_off], t0_C=0.0, soc0_pct=90.0).summary
    assert batch["hvac_energy_kWh"].iloc[1] == pytest.approx(
        compiled.summary["hvac_energy_kWh"], rel=1e-12
    )
    assert batch["energy_kWh"].iloc[1] == pytest.approx(compiled.summary["energy_kWh"], rel=1e-12)
    assert batch["hvac_energy_kWh"].iloc[0] == 0.0 == batch["hvac_energy_kWh"].iloc[2]
    assert batch["energy_kWh"].iloc[0] < batch["energy_kWh"].iloc[1]
    stepper = OnlineStepper(p_on, 0.0, 90.0)
    got = np.array([stepper.step(speed[j], -3.0, 1.0 if j else 0.0) for j in range(t.size)])
    np.testing.assert_allclose(got[:, 0], compiled.timeseries["temperature_C"], rtol=1e-12)
    np.testing.assert_allclose(got[:, 2], compiled.timeseries["current_A"], rtol=1e-12)


def test_batch_refuses_a_heat_channel_it_would_not_use():
    from evtherm.batch import simulate_batch
    from evtherm.errors import InputError

    cyc = standstill(60.0, 1.0, 0.0, heat_W=np.full(61, 100.0))
    with pytest.raises(InputError, match="heat_W"):
        simulate_batch([cyc], [params()])


# --------------------------------------------------------------------------------------------
# bad input
# --------------------------------------------------------------------------------------------
@pytest.mark.parametrize(
    "assignment, key",
    [
        ("hvac.setpoint_C=40", "hvac.setpoint_C"),
        ("hvac.setpoint_C=5", "hvac.setpoint_C"),
        ("hvac.ac_cop_at_25C=0", "hvac.ac_cop_at_25C"),
        ("hvac.heater_cop_per_K=-0.1", "hvac.heater_cop_per_K"),
        ("hvac.heater_to_pack_fraction=1.5", "hvac.heater_to_pack_fraction"),
        ("hvac.cabin_conductance_W_K=0", "hvac.cabin_conductance_W_K"),
    ],
)
def test_bad_cabin_parameters_exit_2_naming_the_key(tmp_path, capsys, assignment, key):
    from evtherm.cli import main

    out = tmp_path / "out"
    code = main(["simulate", "--duration", "10", "--set", "hvac.enabled=1", "--set", assignment,
                 "--out", str(out)])  # fmt: skip
    err = capsys.readouterr().err
    assert code == 2, err
    assert key in err and "Traceback" not in err
    assert not out.exists()


# --------------------------------------------------------------------------------------------
# the climate study with the cabin on
# --------------------------------------------------------------------------------------------
def test_climate_study_climate_control_costs_range_most_in_the_cold():
    import copy

    from evtherm.studies import DEFAULTS, run_study

    s = copy.deepcopy(DEFAULTS["climate"])
    s["sweep"]["ambient_C"] = [-7.0, 24.0, 35.0]
    tab = run_study(s, load_params(LEAF)).table
    assert set(tab.columns) >= {
        "ambient_C",
        "hvac",
        "btms",
        "range_km",
        "consumption_Wh_per_km",
        "hvac_energy_kWh",
        "btms_energy_kWh",
    }
    r = tab.set_index(["ambient_C", "hvac", "btms"])["range_km"]
    loss = {a: 1.0 - r[(a, "on", "off")] / r[(a, "off", "off")] for a in (-7.0, 24.0, 35.0)}
    assert loss[-7.0] > 0.1  # the heater: about 3.3 kWh of the 17 kWh to empty
    assert 0.0 <= loss[24.0] < loss[35.0] and loss[-7.0] > 3.0 * loss[35.0]
    off = tab[tab["hvac"] == "off"]
    assert (off["hvac_energy_kWh"] == 0.0).all()
    # the study's energy is the pack's: the climate control's share is part of it
    on = tab[(tab["hvac"] == "on") & (tab["btms"] == "off")]
    assert (on["hvac_energy_kWh"] < on["energy_kWh"]).all()


def test_a_heat_w_column_of_a_drive_csv_is_read_and_checked(tmp_path):
    from evtherm.cycles import load_cycle
    from evtherm.errors import DataError

    path = tmp_path / "parked.csv"
    rows = "".join(f"{t},0.0,{800.0},0.0\n" for t in range(0, 3601, 10))
    path.write_text("time_s,speed_mps,heat_W,ambient_C\n" + rows)
    p = load_params(LEAF).with_values(PAPER | {"powertrain.aux_current_A": 0.0})
    th = p.thermal
    r = simulate(load_cycle(str(path)), p, t0_C=0.0)
    t = r.timeseries["time_s"].to_numpy()
    t_inf = (800.0 - th.heat_offset_W) / th.conductance_W_K
    expected = t_inf * (1.0 - np.exp(-th.conductance_W_K / th.heat_capacity_J_K * t))
    np.testing.assert_allclose(r.timeseries["temperature_C"], expected, rtol=0, atol=1e-9)
    path.write_text("time_s,speed_mps,heat_W\n0,0,1\n1,0,x\n")
    with pytest.raises(DataError, match="heat_W"):
        load_cycle(str(path))

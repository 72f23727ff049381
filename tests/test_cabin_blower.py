"""The heater loop's automatic blower (issue 12): ``hvac.blower_conductance_W_K``.

The heater core's conductance rises with the cabin's demand, ``k_eff = k + dk min(max(Q, 0) /
Q_h,max, 1)``, in the core's heat and in the supply temperature. Checked against what shares
no code with the package: the controller's equations and the closed-form rest state written out
here, the convergence order against ``scipy.integrate.solve_ivp`` of the continuous system, and
the limit ``dk = 0`` (today's loop, to the bit). The engine's ``loop_terms`` and
``nodes_terms`` are held equal to their NumPy twins in ``evtherm.cabin``; lanes, batch and
online to the per-run kernel.
"""

from __future__ import annotations

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from evtherm import load_params, simulate
from evtherm.cycles import Cycle
from modelsets import PAPER_CONSTANT_V as PAPER

LEAF = "nissan-leaf-2013"
BLOWER = {
    "hvac.enabled": 1.0,
    "hvac.setpoint_C": 22.0,
    "hvac.cabin_heat_capacity_J_K": 90000.0,
    "hvac.cabin_conductance_W_K": 80.0,
    "hvac.solar_gain_W": 150.0,
    "hvac.internal_gain_W": 100.0,
    "hvac.control_time_constant_s": 300.0,
    "hvac.heater_max_W": 5000.0,
    "hvac.ac_max_W": 3500.0,
    "hvac.ac_cop_at_25C": 2.6,
    "hvac.heater_to_pack_fraction": 0.1,
    "hvac.heater_loop": 1.0,
    "hvac.loop_heat_capacity_J_K": 8000.0,
    "hvac.heater_core_conductance_W_K": 30.0,
    "hvac.blower_conductance_W_K": 70.0,
    "hvac.loop_supply_max_C": 70.0,
    "hvac.loop_time_constant_s": 60.0,
}


def params(**extra):
    return load_params(LEAF).with_values({**PAPER, **BLOWER, **extra})


def parked(duration_s, dt, ambient):
    t = np.arange(0.0, duration_s + dt / 2, dt)
    return Cycle(t, np.zeros_like(t), name="parked", ambient_C=np.full(t.size, ambient))


def k_eff(want, v=BLOWER):
    """The core's conductance at the demand ``want``, written from HvacParams' docstring."""
    q = max(want, 0.0)
    frac = min(q / v["hvac.heater_max_W"], 1.0)
    return v["hvac.heater_core_conductance_W_K"] + v["hvac.blower_conductance_W_K"] * frac


def rhs_of(v, ambient, setpoint=22.0):
    """``dx/dt`` of (cabin, loop) with the controller continuous, written out here."""
    ua, cc = v["hvac.cabin_conductance_W_K"], v["hvac.cabin_heat_capacity_J_K"]
    cl, f = v["hvac.loop_heat_capacity_J_K"], v["hvac.heater_to_pack_fraction"]
    gains = v["hvac.solar_gain_W"] + v["hvac.internal_gain_W"]
    q_max, supply_max = v["hvac.heater_max_W"], v["hvac.loop_supply_max_C"]

    def rhs(_t, x):
        cab, loop = x
        want = (
            ua * (cab - ambient) - gains + cc / v["hvac.control_time_constant_s"] * (setpoint - cab)
        )
        k = k_eff(want, v)
        supply = min(cab + max(want, 0.0) / k, supply_max)
        ask = k * (loop - cab) + cl / v["hvac.loop_time_constant_s"] * (supply - loop)
        q_h = min(max(ask, 0.0) / (1 - f), q_max) if want > 0 else 0.0
        cooler = min(max(-want, 0.0), v["hvac.ac_max_W"])
        return [(ua * (ambient - cab) + gains + k * (loop - cab) - cooler) / cc,
                ((1 - f) * q_h - k * (loop - cab)) / cl]  # fmt: skip

    return rhs


def test_controller_with_the_blower_written_out():
    """Supply, heater and rates with the blower's conductance, written out here: a demand
    within the heater's maximum (the blower part way) and above it (the blower at full)."""
    from evtherm.cabin import loop_controller

    h = params().hvac
    cab, loop, amb = 20.5, 45.0, 0.0
    want = 80.0 * (cab - amb) - 250.0 + 90000.0 / 300.0 * (22.0 - cab)
    assert 0 < want < 5000.0
    k = 30.0 + 70.0 * want / 5000.0
    supply = cab + want / k
    ask = k * (loop - cab) + 8000.0 / 60.0 * (supply - loop)
    got = loop_controller(h, cab, loop, amb)
    assert float(got["supply_C"]) == pytest.approx(supply, rel=1e-14)
    assert float(got["core_W"]) == pytest.approx(k * (loop - cab), rel=1e-14)
    assert float(got["heater_W"]) == pytest.approx(ask / 0.9, rel=1e-14)
    rate_cab = (80.0 * (amb - cab) + 250.0 + k * (loop - cab)) / 90000.0
    rate_loop = (ask - k * (loop - cab)) / 8000.0
    assert float(got["rate_cabin_K_s"]) == pytest.approx(rate_cab, rel=1e-13)
    assert float(got["rate_loop_K_s"]) == pytest.approx(rate_loop, rel=1e-12, abs=1e-15)
    # a cold cabin: the demand above the heater's maximum, the blower at full (k + dk)
    got = loop_controller(h, -10.0, 30.0, -10.0)
    assert float(got["core_W"]) == pytest.approx(100.0 * 40.0, rel=1e-14)
    # no demand: the core at its own conductance (heat still leaves a warm loop)
    got = loop_controller(h, 30.0, 40.0, 35.0)
    assert float(got["heater_W"]) == 0.0
    assert float(got["core_W"]) == pytest.approx(30.0 * 10.0, rel=1e-14)


@pytest.mark.parametrize("ambient", [-15.0, 0.0, 10.0])
def test_parked_car_comes_to_the_closed_form_rest(ambient):
    """A car parked for hours at a constant ambient: the cabin at its set point, the heater
    carrying the cabin's losses ``Q = UA (T_set - T_amb) - gains`` (``Q_h = Q/(1 - f)``), the
    loop at ``T_set + Q/k_eff(Q)``; the step's fixed point is the continuous rest state."""
    v = {**BLOWER, "hvac.cabin_initial_C": ambient, "hvac.loop_initial_C": ambient}
    ts = simulate(parked(3 * 3600.0, 2.0, ambient), params(**v), t0_C=20.0,
                  soc0_pct=90.0).timeseries  # fmt: skip
    q = 80.0 * (22.0 - ambient) - 250.0
    assert 0 < q < 5000.0
    k = 30.0 + 70.0 * q / 5000.0
    assert ts["cabin_C"].iloc[-1] == pytest.approx(22.0, abs=1e-6)
    assert ts["heater_loop_C"].iloc[-1] == pytest.approx(22.0 + q / k, abs=1e-6)
    assert ts["hvac_heat_W"].iloc[-1] == pytest.approx(q / 0.9, rel=1e-7)
    # without the blower the loop rests higher (T_set + Q/k alone): the blower matters here
    assert 22.0 + q / 30.0 - ts["heater_loop_C"].iloc[-1] > 1.0


def test_held_blower_converges_first_order():
    """The controller and the blower's extra heat held over each step: first order in dt
    against solve_ivp of the continuous system written out here."""
    amb = -5.0
    v = {**BLOWER, "hvac.cabin_initial_C": amb, "hvac.loop_initial_C": amb}
    t_end = 1800.0
    ref = solve_ivp(rhs_of(v, amb), (0, t_end), [amb, amb], method="LSODA", rtol=1e-11,
                    atol=1e-11, max_step=2.0)  # fmt: skip
    errors = []
    for dt in (8.0, 4.0, 2.0):
        ts = simulate(parked(t_end, dt, amb), params(**v), t0_C=0.0, soc0_pct=90.0).timeseries
        errors.append(abs(ts["cabin_C"].iloc[-1] - ref.y[0, -1]))
    assert errors[0] > 1e-4
    orders = np.log2(np.array(errors[:-1]) / np.array(errors[1:]))
    assert np.all((orders > 0.8) & (orders < 1.3)), (errors, orders)


def test_blower_off_and_without_the_loop_is_todays_run():
    """``dk = 0`` is the loop without the blower to the bit; the blower is inert without the
    loop and with the cabin off."""
    t = np.arange(0.0, 900.0, 1.0)
    cyc = Cycle(t, np.clip(12 + 8 * np.sin(t / 40), 0, None), name="m",
                ambient_C=np.full(t.size, -4.0))  # fmt: skip
    base = load_params(LEAF).with_values({**PAPER, **BLOWER})
    keys = [k for k in BLOWER if k != "hvac.blower_conductance_W_K"]
    today = load_params(LEAF).with_values({**PAPER, **{k: BLOWER[k] for k in keys}})
    for extra in ({}, {"hvac.heater_loop": 0.0}, {"hvac.enabled": 0.0}):
        a = simulate(cyc, today.with_values(extra), t0_C=0.0, soc0_pct=90.0).timeseries
        b = simulate(cyc, base.with_values({**extra, "hvac.blower_conductance_W_K": 0.0}),
                     t0_C=0.0, soc0_pct=90.0).timeseries  # fmt: skip
        assert a.equals(b), extra
        if extra:
            c = simulate(cyc, base.with_values(extra), t0_C=0.0, soc0_pct=90.0).timeseries
            assert a.equals(c), extra
    on = simulate(cyc, base, t0_C=0.0, soc0_pct=90.0).timeseries
    off = simulate(cyc, today, t0_C=0.0, soc0_pct=90.0).timeseries
    assert np.max(np.abs(on["cabin_C"] - off["cabin_C"])) > 0.1


def test_engine_blower_equals_the_numpy_twin():
    from evtherm import cabin
    from evtherm.engine import layout
    from evtherm.engine.step import loop_terms, nodes_terms, run_constants

    rng = np.random.default_rng(21)
    for n in range(300):
        extra = {
            "hvac.heater_to_pack_fraction": rng.uniform(0, 0.9),
            "hvac.setpoint_C": rng.uniform(16, 28),
            "hvac.loop_heat_capacity_J_K": rng.uniform(2e3, 1e5),
            "hvac.heater_core_conductance_W_K": rng.uniform(5, 500),
            "hvac.blower_conductance_W_K": float(rng.choice([0.0, rng.uniform(0, 400)])),
            "hvac.heater_max_W": float(rng.choice([0.0, rng.uniform(500, 8000)])),
            "hvac.loop_supply_max_C": rng.uniform(30, 95),
            "hvac.loop_time_constant_s": rng.uniform(5, 600),
        }
        if n % 2:
            extra |= {"hvac.interior_heat_capacity_J_K": rng.uniform(1e4, 5e5),
                      "hvac.interior_conductance_W_K": rng.uniform(5, 400)}  # fmt: skip
        p = params(**extra)
        c = list(np.zeros(layout.N_CONSTANTS))
        run_constants(layout.pack_scalars(p), layout.pack_vehicle(p), c, 1, 0)
        cab, loop, amb = rng.uniform(-30, 45), rng.uniform(-30, 95), rng.uniform(-40, 45)
        if n % 2:
            interior = rng.uniform(-30, 45)
            terms = nodes_terms(c, 1, 0, cab, interior, loop, amb)
            got = dict(zip(("electrical_W", "to_pack_W", "heater_W", "cooler_W",
                            "rate_cabin_K_s", "rate_interior_K_s", "rate_loop_K_s"),
                           terms, strict=True))  # fmt: skip
            want = cabin.nodes_controller(p.hvac, cab, interior, loop, amb)
        else:
            got = dict(zip(("electrical_W", "to_pack_W", "heater_W", "cooler_W",
                            "rate_cabin_K_s", "rate_loop_K_s"),
                           loop_terms(c, 1, 0, cab, loop, amb), strict=True))  # fmt: skip
            want = cabin.loop_controller(p.hvac, cab, loop, amb)
        for key, value in got.items():
            assert value == pytest.approx(float(want[key]), rel=1e-12, abs=1e-12), (n, key)


def test_lanes_batch_and_online_with_the_blower_equal_the_per_run_kernel():
    from evtherm import OnlineStepper
    from evtherm.batch import _run, pack_drives, pack_params

    t = np.arange(0.0, 900.0, 1.0)
    speed = np.clip(12.0 + 9.0 * np.sin(t / 50.0), 0, None)
    cyc = Cycle(t, speed, name="mixed", ambient_C=np.full(t.size, -3.0))
    rng = np.random.default_rng(5)
    sets = [params(**{"hvac.blower_conductance_W_K": float(rng.uniform(0, 150)),
                      "hvac.loop_initial_C": float(rng.uniform(-3, 60))})
            for _ in range(8)] + [params(**{"hvac.enabled": 0.0})]  # fmt: skip
    packed, drives = pack_params(sets), pack_drives([cyc])
    lanes = _run(packed, drives, t0_C=0.0, soc0_pct=90.0, layout="lanes", outputs="full")
    runs = _run(packed, drives, t0_C=0.0, soc0_pct=90.0, layout="runs", outputs="full")
    np.testing.assert_array_equal(lanes.raw_summary, runs.raw_summary)
    for name in ("cabin_C", "heater_loop_C", "hvac_power_W"):
        np.testing.assert_array_equal(lanes.histories[name], runs.histories[name], name)
    one = simulate(cyc, sets[0], t0_C=0.0, soc0_pct=90.0)
    r = int(np.flatnonzero(runs.run_param == 0)[0])
    np.testing.assert_allclose(runs.histories["cabin_C"][r, : len(one.timeseries)],
                               one.timeseries["cabin_C"], rtol=1e-12)  # fmt: skip
    stepper = OnlineStepper(sets[0], 0.0, 90.0)
    got = np.array([stepper.step(speed[j], -3.0, 1.0 if j else 0.0) for j in range(t.size)])
    np.testing.assert_allclose(got[:, 2], one.timeseries["current_A"], rtol=1e-12)


@pytest.mark.parametrize("ambient", [-15.0, 5.0])
def test_a_preconditioned_loop_with_the_blower_is_at_rest(ambient):
    from evtherm.cabin import loop_controller, preconditioned_loop_C

    h = params().hvac
    loop0 = preconditioned_loop_C(h, ambient)
    q = 80.0 * (22.0 - ambient) - 250.0
    assert loop0 == pytest.approx(min(22.0 + q / k_eff(q), 70.0), rel=1e-14)
    got = loop_controller(h, 22.0, loop0, ambient)
    assert float(got["rate_cabin_K_s"]) == pytest.approx(0.0, abs=1e-12)
    assert float(got["rate_loop_K_s"]) == pytest.approx(0.0, abs=1e-12)


@pytest.mark.parametrize("value", ["-1", "nan"])
def test_bad_blower_exits_2_naming_the_key(tmp_path, capsys, value):
    from evtherm.cli import main

    out = tmp_path / "out"
    code = main(["simulate", "--duration", "10", "--set", "hvac.enabled=1", "--set",
                 "hvac.heater_loop=1", "--set", f"hvac.blower_conductance_W_K={value}",
                 "--out", str(out)])  # fmt: skip
    err = capsys.readouterr().err
    assert code == 2, err
    assert "hvac.blower_conductance_W_K" in err and "Traceback" not in err
    assert not out.exists()

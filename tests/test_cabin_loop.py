"""The heater's coolant loop, a second node between the heater and the cabin (issue 12).

Checked against what shares no code with the package: the exact solution of the two-node
linear system for held inputs written with ``scipy.linalg.expm`` (a saturated heater, a heater
switched off: every row of a run at any step), the convergence order of the tracking controller
against ``scipy.integrate.solve_ivp`` of the continuous system, the energy balance of the loop
and the cabin written out here, and the controller's equations written out here. The engine's
``loop_terms``, ``loop_phi`` and ``loop_step`` are held equal to their NumPy twin in
``evtherm.cabin`` (which steps through the eigenvectors, the engine through Newton's form).
"""

from __future__ import annotations

import numpy as np
import pytest
from scipy.integrate import solve_ivp
from scipy.linalg import expm

from evtherm import load_params, simulate
from evtherm.cycles import Cycle
from modelsets import PAPER_CONSTANT_V as PAPER

LEAF = "nissan-leaf-2013"
LOOP = {
    "hvac.enabled": 1.0,
    "hvac.setpoint_C": 22.0,
    "hvac.cabin_heat_capacity_J_K": 120000.0,
    "hvac.cabin_conductance_W_K": 80.0,
    "hvac.solar_gain_W": 150.0,
    "hvac.internal_gain_W": 100.0,
    "hvac.control_time_constant_s": 300.0,
    "hvac.heater_max_W": 5000.0,
    "hvac.ac_max_W": 3500.0,
    "hvac.ac_cop_at_25C": 2.6,
    "hvac.heater_to_pack_fraction": 0.1,
    "hvac.heater_loop": 1.0,
    "hvac.loop_heat_capacity_J_K": 15000.0,
    "hvac.heater_core_conductance_W_K": 60.0,
    "hvac.loop_supply_max_C": 70.0,
    "hvac.loop_time_constant_s": 60.0,
}


def params(**extra):
    return load_params(LEAF).with_values({**PAPER, **LOOP, **extra})


def parked(duration_s, dt, ambient):
    t = np.arange(0.0, duration_s + dt / 2, dt)
    return Cycle(t, np.zeros_like(t), name="parked", ambient_C=np.full(t.size, ambient))


def matrix(v):
    """``A`` and the held input ``b`` of ``dx/dt = A x + b``, written from the docstring of
    ``HvacParams`` (cabin, loop)."""
    ua, k = v["hvac.cabin_conductance_W_K"], v["hvac.heater_core_conductance_W_K"]
    cc, cl = v["hvac.cabin_heat_capacity_J_K"], v["hvac.loop_heat_capacity_J_K"]
    return np.array([[-(ua + k) / cc, k / cc], [k / cl, -k / cl]])


def held_solution(v, x0, heater, cooler, ambient, t):
    """The exact solution at times ``t`` of the two nodes with the heater, the A/C and the
    ambient held: ``x(t) = e^{At} x0 + int_0^t e^{As} ds b`` (block exponential)."""
    a = matrix(v)
    f = v["hvac.heater_to_pack_fraction"]
    gains = v["hvac.solar_gain_W"] + v["hvac.internal_gain_W"]
    b = np.array([
        (v["hvac.cabin_conductance_W_K"] * ambient + gains - cooler)
        / v["hvac.cabin_heat_capacity_J_K"],
        (1.0 - f) * heater / v["hvac.loop_heat_capacity_J_K"],
    ])  # fmt: skip
    out = []
    for tk in t:
        block = np.zeros((3, 3))
        block[:2, :2] = a * tk
        block[:2, 2] = b * tk
        out.append(expm(block)[:2, :2] @ x0 + expm(block)[:2, 2])
    return np.array(out)


# --------------------------------------------------------------------------------------------
# exact solutions
# --------------------------------------------------------------------------------------------
@pytest.mark.parametrize("dt", [1.0, 10.0, 120.0])
def test_saturated_heater_is_the_exact_two_node_solution_at_any_step(dt):
    """Heater at its maximum all along (a small heater in the cold): every row of the run is
    the exact solution of the held system, whatever the step."""
    v = {**LOOP, "hvac.heater_max_W": 600.0, "hvac.cabin_initial_C": -15.0,
         "hvac.loop_initial_C": -12.0}  # fmt: skip
    res = simulate(parked(3600.0, dt, -20.0), params(**v), t0_C=0.0, soc0_pct=90.0)
    ts = res.timeseries
    assert np.all(ts["hvac_heat_W"].to_numpy() == 600.0)
    want = held_solution(v, np.array([-15.0, -12.0]), 600.0, 0.0, -20.0, ts["time_s"].to_numpy())
    np.testing.assert_allclose(ts["cabin_C"], want[:, 0], rtol=0, atol=1e-10)
    np.testing.assert_allclose(ts["heater_loop_C"], want[:, 1], rtol=0, atol=1e-10)
    # the pack gets f Q_h and the pack's own balance is unchanged otherwise
    np.testing.assert_allclose(ts["heat_to_pack_W"], 0.1 * 600.0, rtol=1e-15)


@pytest.mark.parametrize("dt", [0.1, 5.0, 300.0])
def test_heater_off_is_the_free_decay_of_the_two_nodes(dt):
    """No heating demand (a warm cabin in the heat, the A/C off): the loop cools into the
    cabin, the cabin into the ambient, exactly."""
    v = {**LOOP, "hvac.ac_max_W": 0.0, "hvac.cabin_initial_C": 30.0, "hvac.loop_initial_C": 65.0}
    res = simulate(parked(1800.0, dt, 35.0), params(**v), t0_C=25.0, soc0_pct=90.0)
    ts = res.timeseries
    assert np.all(ts["hvac_heat_W"].to_numpy() == 0.0)
    want = held_solution(v, np.array([30.0, 65.0]), 0.0, 0.0, 35.0, ts["time_s"].to_numpy())
    np.testing.assert_allclose(ts["cabin_C"], want[:, 0], rtol=0, atol=1e-10)
    np.testing.assert_allclose(ts["heater_loop_C"], want[:, 1], rtol=0, atol=1e-10)


def test_step_keeps_its_precision_at_tiny_steps():
    """The engine's step against the closed form at dt from 1 ms to a day (the divided
    difference of Newton's form is taken on close eigenvalues at small steps)."""
    from evtherm.engine import layout
    from evtherm.engine.step import loop_phi, loop_step, run_constants

    p = params()
    c = np.empty(layout.N_CONSTANTS)
    run_constants(layout.pack_scalars(p), layout.pack_vehicle(p), c, 1, 0)
    a = matrix(LOOP)
    x0 = np.array([5.0, 40.0])
    b = np.array([0.01, 0.2])
    for dt in (1e-3, 0.1, 1.0, 60.0, 3600.0, 86400.0):
        r = a @ x0 + b
        alpha, beta = loop_phi(list(c), 1, 0, dt, True)
        got = np.array(loop_step(list(c), 1, 0, x0[0], x0[1], r[0], r[1], dt, alpha, beta))
        block = np.zeros((3, 3))
        block[:2, :2] = a * dt
        block[:2, 2] = b * dt
        e = expm(block)
        want = e[:2, :2] @ x0 + e[:2, 2]
        # the change over the step to full precision, not only the state
        np.testing.assert_allclose(got - x0, want - x0, rtol=1e-9, atol=1e-13, err_msg=str(dt))


def test_tracking_controller_converges_first_order():
    """The controller held over each step: first order in dt against the continuous system
    (solve_ivp at tight tolerance of the same equations written out here)."""
    v = {**LOOP, "hvac.cabin_initial_C": -5.0, "hvac.loop_initial_C": -5.0}
    ua, cc = v["hvac.cabin_conductance_W_K"], v["hvac.cabin_heat_capacity_J_K"]
    k, cl = v["hvac.heater_core_conductance_W_K"], v["hvac.loop_heat_capacity_J_K"]
    gains = v["hvac.solar_gain_W"] + v["hvac.internal_gain_W"]
    f, amb = v["hvac.heater_to_pack_fraction"], -5.0

    def rhs(_t, x):
        cab, loop = x
        want = ua * (cab - amb) - gains + cc / v["hvac.control_time_constant_s"] * (22.0 - cab)
        supply = min(cab + max(want, 0.0) / k, 70.0)
        ask = k * (loop - cab) + cl / v["hvac.loop_time_constant_s"] * (supply - loop)
        q_h = min(max(ask, 0.0) / (1 - f), 5000.0) if want > 0 else 0.0
        cooler = min(max(-want, 0.0), 3500.0)
        return [(ua * (amb - cab) + gains + k * (loop - cab) - cooler) / cc,
                ((1 - f) * q_h - k * (loop - cab)) / cl]  # fmt: skip

    t_end = 1800.0
    ref = solve_ivp(rhs, (0, t_end), [-5.0, -5.0], method="LSODA", rtol=1e-11, atol=1e-11,
                    max_step=2.0)  # fmt: skip
    errors = []
    for dt in (8.0, 4.0, 2.0):
        ts = simulate(parked(t_end, dt, amb), params(**v), t0_C=0.0, soc0_pct=90.0).timeseries
        errors.append(abs(ts["cabin_C"].iloc[-1] - ref.y[0, -1]))
    assert errors[0] > 1e-4
    orders = np.log2(np.array(errors[:-1]) / np.array(errors[1:]))
    assert np.all((orders > 0.8) & (orders < 1.3)), (errors, orders)


def test_energy_balance_of_the_loop_and_the_cabin():
    """Heater energy into the loop = the change of the heat stored in the loop and the cabin
    plus the losses, with the trajectories of the exact solution between rows (a saturated
    heater and cooling A/C-free run, so the inputs are known in closed form)."""
    v = {**LOOP, "hvac.heater_max_W": 800.0, "hvac.cabin_initial_C": 0.0,
         "hvac.loop_initial_C": 0.0}  # fmt: skip
    dt = 30.0
    ts = simulate(parked(3600.0, dt, -10.0), params(**v), t0_C=0.0, soc0_pct=90.0).timeseries
    cab, loop = ts["cabin_C"].to_numpy(), ts["heater_loop_C"].to_numpy()
    # the losses UA (T_cab - T_amb) integrated over the exact path (fine quadrature of it)
    fine = held_solution(v, np.array([0.0, 0.0]), 800.0, 0.0, -10.0, np.linspace(0, 3600, 7201))
    loss_J = np.trapezoid(80.0 * (fine[:, 0] + 10.0), dx=0.5)
    gains_J = 250.0 * 3600.0
    stored_J = 120000.0 * (cab[-1] - cab[0]) + 15000.0 * (loop[-1] - loop[0])
    heater_J = 0.9 * 800.0 * 3600.0
    assert stored_J + loss_J == pytest.approx(heater_J + gains_J, rel=1e-6)


# --------------------------------------------------------------------------------------------
# the controller and the twin
# --------------------------------------------------------------------------------------------
def test_controller_written_out():
    """Supply temperature, tracking and saturation, written out here."""
    from evtherm.cabin import loop_controller

    p = params()
    h = p.hvac
    # cold cabin: the supply is capped, the heater at its maximum
    got = loop_controller(h, -5.0, 20.0, -10.0)
    assert float(got["supply_C"]) == 70.0
    assert float(got["heater_W"]) == 5000.0
    # a warm cabin near the set point: a supply below the cap, the heater tracks it
    cab, loop, amb = 21.5, 40.0, 0.0
    want = 80.0 * (cab - amb) - 250.0 + 120000.0 / 300.0 * (22.0 - cab)
    supply = cab + want / 60.0
    ask = 60.0 * (loop - cab) + 15000.0 / 60.0 * (supply - loop)
    got = loop_controller(h, cab, loop, amb)
    assert float(got["supply_C"]) == pytest.approx(supply, rel=1e-14)
    assert float(got["heater_W"]) == pytest.approx(ask / 0.9, rel=1e-14)
    assert float(got["to_pack_W"]) == pytest.approx(0.1 * ask / 0.9, rel=1e-14)
    # no demand: heater off even with a cold loop, the A/C removes the excess
    got = loop_controller(h, 30.0, 10.0, 35.0)
    assert float(got["heater_W"]) == 0.0 and float(got["cooler_W"]) > 0.0


def test_engine_loop_equals_the_numpy_twin():
    from evtherm import cabin
    from evtherm.engine import layout
    from evtherm.engine.step import loop_phi, loop_step, loop_terms, run_constants

    rng = np.random.default_rng(12)
    for n in range(300):
        extra = {
            "hvac.heater_to_pack_fraction": rng.uniform(0, 0.9),
            "hvac.setpoint_C": rng.uniform(16, 28),
            "hvac.loop_heat_capacity_J_K": rng.uniform(2e3, 1e5),
            "hvac.heater_core_conductance_W_K": rng.uniform(5, 500),
            "hvac.loop_supply_max_C": rng.uniform(30, 95),
            "hvac.loop_time_constant_s": rng.uniform(5, 600),
            "hvac.heater_cop_at_0C": rng.uniform(1, 3),
        }
        p = params(**extra)
        c = list(np.zeros(layout.N_CONSTANTS))
        run_constants(layout.pack_scalars(p), layout.pack_vehicle(p), c, 1, 0)
        cab, loop, amb = rng.uniform(-30, 45), rng.uniform(-30, 95), rng.uniform(-40, 45)
        elec, to_pack, heater, cooler, r_cab, r_loop = loop_terms(c, 1, 0, cab, loop, amb)
        want = cabin.loop_controller(p.hvac, cab, loop, amb)
        got = {"electrical_W": elec, "to_pack_W": to_pack, "heater_W": heater,
               "cooler_W": cooler, "rate_cabin_K_s": r_cab, "rate_loop_K_s": r_loop}  # fmt: skip
        for key, value in got.items():
            assert value == pytest.approx(float(want[key]), rel=1e-12, abs=1e-12), (n, key)
        dt = float(rng.choice([0.1, 1.0, 10.0, 600.0]))
        for exact in (True, False):
            alpha, beta = loop_phi(c, 1, 0, dt, exact)
            new = loop_step(c, 1, 0, cab, loop, r_cab, r_loop, dt, alpha, beta)
            twin = cabin.loop_step(p.hvac, cab, loop, [r_cab, r_loop], dt, exact)
            np.testing.assert_allclose(new, twin, rtol=1e-11, atol=1e-11, err_msg=str(n))


# --------------------------------------------------------------------------------------------
# off by default, every path, bad input
# --------------------------------------------------------------------------------------------
def test_loop_off_leaves_every_result_unchanged():
    """heater_loop = 0 with every loop key changed is today's cabin to the bit; with the cabin
    off the loop flag changes nothing."""
    t = np.arange(0.0, 600.0, 1.0)
    cyc = Cycle(t, np.clip(12 + 8 * np.sin(t / 40), 0, None), name="m",
                ambient_C=np.full(t.size, -4.0))  # fmt: skip
    loop_keys = {"hvac.loop_heat_capacity_J_K": 3e4, "hvac.heater_core_conductance_W_K": 90.0,
                 "hvac.loop_supply_max_C": 55.0, "hvac.loop_time_constant_s": 20.0,
                 "hvac.loop_initial_C": 50.0}  # fmt: skip
    base = load_params(LEAF).with_values({**LOOP, "hvac.heater_loop": 0.0})
    a = simulate(cyc, base, t0_C=0.0, soc0_pct=90.0).timeseries
    b = simulate(cyc, base.with_values(loop_keys), t0_C=0.0, soc0_pct=90.0).timeseries
    assert "heater_loop_C" not in a.columns
    assert a.equals(b)
    off = load_params(LEAF).with_values(
        {**LOOP, "hvac.enabled": 0.0, "hvac.heater_to_pack_fraction": 0.0}
    )
    c = simulate(cyc, off, t0_C=0.0, soc0_pct=90.0).timeseries
    d = simulate(cyc, off.with_values({"hvac.heater_loop": 0.0}), t0_C=0.0, soc0_pct=90.0)
    assert c.equals(d.timeseries)


def test_compiled_plain_batch_and_online_agree():
    from evtherm import OnlineStepper
    from evtherm.batch import _run, pack_drives, pack_params

    t = np.arange(0.0, 900.0, 1.0)
    speed = np.clip(12.0 + 9.0 * np.sin(t / 50.0), 0, None)
    cyc = Cycle(t, speed, name="mixed", ambient_C=np.full(t.size, -3.0))
    p_on = params(**{"hvac.loop_initial_C": 30.0})
    plain = simulate(cyc, p_on, t0_C=0.0, soc0_pct=90.0, jit=False)
    compiled = simulate(cyc, p_on, t0_C=0.0, soc0_pct=90.0, jit=True)
    for name in ("cabin_C", "heater_loop_C", "hvac_power_W", "temperature_C", "energy_Wh"):
        np.testing.assert_allclose(compiled.timeseries[name], plain.timeseries[name], rtol=1e-12)
    p_off = params(**{"hvac.enabled": 0.0})
    for layout_name in ("auto", "lanes", "runs"):
        batch = _run(pack_params([p_off, p_on] * 20), pack_drives([cyc] * 3), t0_C=0.0,
                     soc0_pct=90.0, layout=layout_name).summary  # fmt: skip
        for k in (3, 4, 9):  # runs of p_on (3 drives a set)
            assert batch["energy_kWh"].iloc[k] == pytest.approx(
                compiled.summary["energy_kWh"], rel=1e-12
            )
            assert batch["hvac_energy_kWh"].iloc[k] == pytest.approx(
                compiled.summary["hvac_energy_kWh"], rel=1e-12
            )
    stepper = OnlineStepper(p_on, 0.0, 90.0)
    got = np.array([stepper.step(speed[j], -3.0, 1.0 if j else 0.0) for j in range(t.size)])
    np.testing.assert_allclose(got[:, 0], compiled.timeseries["temperature_C"], rtol=1e-12)
    np.testing.assert_allclose(got[:, 2], compiled.timeseries["current_A"], rtol=1e-12)


@pytest.mark.parametrize(
    "assignment, key",
    [
        ("hvac.loop_heat_capacity_J_K=-1", "hvac.loop_heat_capacity_J_K"),
        ("hvac.loop_heat_capacity_J_K=0", "hvac.loop_heat_capacity_J_K"),
        ("hvac.heater_core_conductance_W_K=0", "hvac.heater_core_conductance_W_K"),
        ("hvac.heater_core_conductance_W_K=-5", "hvac.heater_core_conductance_W_K"),
        ("hvac.loop_time_constant_s=0", "hvac.loop_time_constant_s"),
        ("hvac.loop_supply_max_C=200", "hvac.loop_supply_max_C"),
        ("hvac.loop_initial_C=500", "hvac.loop_initial_C"),
        ("hvac.heater_loop=2", "hvac.heater_loop"),
    ],
)
def test_bad_loop_parameters_exit_2_naming_the_key(tmp_path, capsys, assignment, key):
    from evtherm.cli import main

    out = tmp_path / "out"
    code = main(["simulate", "--duration", "10", "--set", "hvac.enabled=1", "--set",
                 "hvac.heater_loop=1", "--set", assignment, "--out", str(out)])  # fmt: skip
    err = capsys.readouterr().err
    assert code == 2, err
    assert key in err and "Traceback" not in err
    assert not out.exists()


def test_validate_starts_the_loop_at_the_logged_heater_core():
    """``validate --hvac model`` starts the cabin and the loop at the drive's first logged
    cabin and heater-core temperatures; without a heater-core channel the loop is soaked."""
    from evtherm.io.arrays import DriveArrays
    from evtherm.validate import validate_drive

    t = np.arange(0.0, 120.0, 1.0)
    n = t.size
    base = dict(name="d", time_s=t, speed_mps=np.full(n, 10.0), accel_mps2=np.zeros(n),
                grade=np.zeros(n), ambient_C=np.full(n, -2.0), cabin_C=np.full(n, 18.0),
                temperature_C=np.full(n, 10.0), soc_pct=np.full(n, 80.0))  # fmt: skip
    p = params()
    with_core = validate_drive(DriveArrays(**base, heater_core_C=np.full(n, 55.0)), p, "speed",
                               hvac="model")  # fmt: skip
    without = validate_drive(DriveArrays(**base), p, "speed", hvac="model")
    assert with_core.model["cabin_C"][0] == 18.0 == without.model["cabin_C"][0]
    assert with_core.model["heater_loop_C"][0] == 55.0
    assert without.model["heater_loop_C"][0] == -2.0


@pytest.mark.parametrize(
    ("core_C", "expected_C"),
    [
        (None, -2.0),  # no core channel: soaked at the ambient
        (np.nan, -2.0),  # a core channel without a reading at the start: the same
        (-6.0, -2.0),  # a core colder than the air (a stale reading): the ambient
        (4.5, 4.5),  # a soak warmer than the air (a garage): the core's coolant
        (55.0, 10.0),  # a loop still hot from an earlier trip: at most the sensor's floor
    ],
)
def test_validate_starts_a_cabin_read_at_the_floor_at_its_soak(core_C, expected_C):
    """A cabin sensor at its floor bounds the cabin from above only: ``validate --hvac
    model`` starts it at the heater core's coolant (in the dashboard) when that is warmer
    than the ambient, else at the ambient, and never above the floor."""
    from evtherm.io.arrays import DriveArrays
    from evtherm.validate import validate_drive

    t = np.arange(0.0, 60.0, 1.0)
    n = t.size
    cabin = np.full(n, 10.0)  # the i3 sensor's floor at the start, then readings above it
    cabin[30:] = 12.0
    fields = dict(name="d", time_s=t, speed_mps=np.full(n, 10.0), accel_mps2=np.zeros(n),
                  grade=np.zeros(n), ambient_C=np.full(n, -2.0), cabin_C=cabin,
                  temperature_C=np.full(n, 10.0), soc_pct=np.full(n, 80.0),
                  meta={"cabin_sensor_range_C": [10.0, 39.8]})  # fmt: skip
    if core_C is not None:
        fields["heater_core_C"] = np.full(n, core_C)
    result = validate_drive(DriveArrays(**fields), params(), "speed", hvac="model")
    assert result.model["cabin_C"][0] == expected_C
    assert result.metrics["cabin_initial_C"] == expected_C  # metrics.json says where
    # a first reading inside the sensor's range is the state, whatever the core says
    fields["cabin_C"] = np.full(n, 14.0)
    fields["heater_core_C"] = np.full(n, 4.5)
    assert (
        validate_drive(DriveArrays(**fields), params(), "speed", hvac="model").model["cabin_C"][0]
        == 14.0
    )


@pytest.mark.parametrize("integrator", ["exact", "euler"])
@pytest.mark.parametrize("outputs", ["summary", "full"])
def test_lanes_with_the_loop_equal_the_per_run_kernel(integrator, outputs):
    """Blocks mixing lanes with the loop, with the cabin alone and with no cabin, on an uneven
    time grid (the loop's alpha, beta redone when dt changes): the lanes equal the per-run
    kernel to the bit, summaries and histories."""
    from evtherm.batch import HISTORY_NAMES, _run, pack_drives, pack_params

    rng = np.random.default_rng(3)
    t = np.cumsum(np.concatenate([[0.0], rng.choice([0.5, 1.0, 2.0], 1200)]))
    speed = np.clip(12.0 + 9.0 * np.sin(t / 50.0), 0, None)
    cyc = Cycle(t, speed, name="uneven", ambient_C=np.where(t < 900, -6.0, 30.0))
    sets = []
    for n in range(24):
        kind = n % 3
        extra = {
            "hvac.loop_heat_capacity_J_K": float(rng.uniform(5e3, 4e4)),
            "hvac.heater_core_conductance_W_K": float(rng.uniform(20, 200)),
            "hvac.loop_initial_C": float(rng.uniform(-6, 60)),
        }
        if kind == 1:
            extra["hvac.heater_loop"] = 0.0
        if kind == 2:
            extra["hvac.enabled"] = 0.0
        sets.append(params(**extra))
    options = dict(t0_C=0.0, soc0_pct=90.0, integrator=integrator, outputs=outputs)
    packed, drives = pack_params(sets), pack_drives([cyc, cyc])
    lanes = _run(packed, drives, layout="lanes", **options)
    runs = _run(packed, drives, layout="runs", **options)
    np.testing.assert_array_equal(lanes.raw_summary, runs.raw_summary)
    if outputs == "full":
        for name in HISTORY_NAMES:
            np.testing.assert_array_equal(lanes.histories[name], runs.histories[name], name)
        for name in ("cabin_C", "hvac_power_W", "hvac_heat_W", "heat_to_pack_W",
                     "heater_loop_C"):  # fmt: skip
            np.testing.assert_array_equal(lanes.histories[name], runs.histories[name], name)
        # the loop's history is simulate()'s heater_loop_C (NaN for the runs without a loop)
        for r in (0, 2, 4):  # sets 0, 1, 2: the loop, the cabin alone, no cabin
            p = int(runs.run_param[r])
            want = simulate(cyc, sets[p], t0_C=0.0, soc0_pct=90.0, integrator=integrator)
            got = runs.histories["heater_loop_C"][r, : len(want.timeseries)]
            if "heater_loop_C" in want.timeseries:
                np.testing.assert_allclose(got, want.timeseries["heater_loop_C"], rtol=1e-12)
            else:
                assert np.isnan(got).all()


@pytest.mark.parametrize("ambient", [-15.0, 5.0, 35.0])
def test_a_preconditioned_loop_is_at_rest_with_the_cabin_at_its_set_point(ambient):
    """The climate study's pre-conditioned start: cabin at T_set, loop at the supply that
    carries the cabin's losses; both rates zero there (written out), or the supply capped."""
    from evtherm.cabin import loop_controller, preconditioned_loop_C

    h = params().hvac
    loop0 = preconditioned_loop_C(h, ambient)
    losses = 80.0 * (22.0 - ambient) - 250.0
    want = min(22.0 + max(losses, 0.0) / 60.0, 70.0)
    assert loop0 == pytest.approx(want, rel=1e-14)
    got = loop_controller(h, 22.0, loop0, ambient)
    if loop0 < 70.0:
        assert float(got["rate_cabin_K_s"]) == pytest.approx(0.0, abs=1e-12)
        assert float(got["rate_loop_K_s"]) == pytest.approx(0.0, abs=1e-12)

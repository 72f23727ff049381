"""The cabin's interior mass, a third node beside the cabin air and the heater loop (issue 12).

Checked against what shares no code with the package: the exact solution of the nodes' linear
system for held inputs written here with ``scipy.linalg.expm`` (a saturated heater: every row
at any step; the step's precision from 1 ms to a day), the plain-Python reference model
(``tests/reference_model.py``, its own Taylor series of the augmented exponential in 60-digit
decimals), the limits ``g -> 0`` and ``C_int -> 0`` (today's model, approached linearly), the
steady state written out here, the nodes' energy balance, and the convergence order of the
tracking controller against ``scipy.integrate.solve_ivp``. The engine's ``nodes_terms``,
``nodes_phi`` and ``nodes_step`` are held equal to their NumPy twin in ``evtherm.cabin``
(eigenvectors of the symmetrised matrix; the engine scales and squares a Taylor series).
"""

from __future__ import annotations

import numpy as np
import pytest
from scipy.integrate import solve_ivp
from scipy.linalg import expm

import reference_model as ref
from evtherm import load_params, simulate
from evtherm.cycles import Cycle
from modelsets import PAPER_CONSTANT_V as PAPER

LEAF = "nissan-leaf-2013"
NODES = {
    "hvac.enabled": 1.0,
    "hvac.setpoint_C": 22.0,
    "hvac.cabin_heat_capacity_J_K": 25000.0,
    "hvac.cabin_conductance_W_K": 80.0,
    "hvac.solar_gain_W": 150.0,
    "hvac.internal_gain_W": 100.0,
    "hvac.control_time_constant_s": 120.0,
    "hvac.heater_max_W": 5000.0,
    "hvac.ac_max_W": 3500.0,
    "hvac.ac_cop_at_25C": 2.6,
    "hvac.heater_to_pack_fraction": 0.1,
    "hvac.heater_loop": 1.0,
    "hvac.loop_heat_capacity_J_K": 15000.0,
    "hvac.heater_core_conductance_W_K": 60.0,
    "hvac.loop_supply_max_C": 70.0,
    "hvac.loop_time_constant_s": 60.0,
    "hvac.interior_heat_capacity_J_K": 150000.0,
    "hvac.interior_conductance_W_K": 200.0,
}


def values(**extra):
    return {**NODES, **extra}


def params(**extra):
    return load_params(LEAF).with_values({**PAPER, **values(**extra)})


def parked(duration_s, dt, ambient):
    t = np.arange(0.0, duration_s + dt / 2, dt)
    return Cycle(t, np.zeros_like(t), name="parked", ambient_C=np.full(t.size, ambient))


def matrix(v):
    """``A`` of ``dx/dt = A x + b`` over (air, interior, loop), written from the docstring of
    ``HvacParams`` (the loop's row and column zero without the loop)."""
    ua, g = v["hvac.cabin_conductance_W_K"], v["hvac.interior_conductance_W_K"]
    k = v["hvac.heater_core_conductance_W_K"] if v["hvac.heater_loop"] else 0.0
    ca, ci = v["hvac.cabin_heat_capacity_J_K"], v["hvac.interior_heat_capacity_J_K"]
    cl = v["hvac.loop_heat_capacity_J_K"]
    return np.array([[-(ua + g + k) / ca, g / ca, k / ca], [g / ci, -g / ci, 0.0],
                     [k / cl, 0.0, -k / cl]])  # fmt: skip


def held_solution(v, x0, heater, ambient, t):
    """``x(t) = e^{At} x0 + int_0^t e^{As} ds b`` with the heater and the ambient held (block
    exponential; the A/C off)."""
    a = matrix(v)
    f = v["hvac.heater_to_pack_fraction"]
    gains = v["hvac.solar_gain_W"] + v["hvac.internal_gain_W"]
    ca = v["hvac.cabin_heat_capacity_J_K"]
    into_air = 0.0 if v["hvac.heater_loop"] else (1.0 - f) * heater
    b = np.array([
        (v["hvac.cabin_conductance_W_K"] * ambient + gains + into_air) / ca,
        0.0,
        (1.0 - f) * heater / v["hvac.loop_heat_capacity_J_K"] if v["hvac.heater_loop"] else 0.0,
    ])  # fmt: skip
    out = []
    for tk in t:
        block = np.zeros((4, 4))
        block[:3, :3] = a * tk
        block[:3, 3] = b * tk
        e = expm(block)
        out.append(e[:3, :3] @ x0 + e[:3, 3])
    return np.array(out)


# --------------------------------------------------------------------------------------------
# closed forms
# --------------------------------------------------------------------------------------------
@pytest.mark.parametrize("loop", [1.0, 0.0])
@pytest.mark.parametrize("dt", [1.0, 30.0, 600.0])
def test_saturated_heater_is_the_exact_three_node_solution_at_any_step(loop, dt):
    """A small heater at its maximum all along: every row is the held system's solution."""
    v = values(**{"hvac.heater_loop": loop, "hvac.heater_max_W": 700.0,
                  "hvac.cabin_initial_C": -15.0, "hvac.loop_initial_C": -12.0,
                  "hvac.interior_initial_C": -18.0})  # fmt: skip
    res = simulate(parked(3600.0, dt, -20.0), params(**v), t0_C=0.0, soc0_pct=90.0)
    ts = res.timeseries
    assert np.all(ts["hvac_heat_W"].to_numpy() == 700.0)
    x0 = np.array([-15.0, -18.0, -12.0 if loop else 0.0])
    want = held_solution(v, x0, 700.0, -20.0, ts["time_s"].to_numpy())
    np.testing.assert_allclose(ts["cabin_C"], want[:, 0], rtol=0, atol=1e-10)
    np.testing.assert_allclose(ts["interior_C"], want[:, 1], rtol=0, atol=1e-10)
    if loop:
        np.testing.assert_allclose(ts["heater_loop_C"], want[:, 2], rtol=0, atol=1e-10)
    else:
        assert "heater_loop_C" not in ts.columns


@pytest.mark.parametrize("loop", [1.0, 0.0])
def test_step_keeps_its_precision_from_a_millisecond_to_a_day(loop):
    """``nodes_phi``/``nodes_step`` against the closed form: the change over the step to full
    precision, stiff steps (``|A dt|`` in the thousands) included."""
    from evtherm.engine import layout
    from evtherm.engine.step import nodes_phi, nodes_step, run_constants

    v = values(**{"hvac.heater_loop": loop})
    p = params(**v)
    c = np.empty(layout.N_CONSTANTS)
    run_constants(layout.pack_scalars(p), layout.pack_vehicle(p), c, 1, 0)
    a = matrix(v)
    x0 = np.array([5.0, -3.0, 40.0 if loop else 0.0])
    b = np.array([0.01, 0.0, 0.2 if loop else 0.0])
    for dt in (1e-3, 0.1, 1.0, 60.0, 3600.0, 86400.0):
        r = a @ x0 + b
        phi = nodes_phi(list(c), 1, 0, dt, True)
        got = np.array(nodes_step(*x0, *r, dt, *phi))
        block = np.zeros((4, 4))
        block[:3, :3] = a * dt
        block[:3, 3] = b * dt
        e = expm(block)
        want = e[:3, :3] @ x0 + e[:3, 3]
        np.testing.assert_allclose(got - x0, want - x0, rtol=1e-9, atol=1e-12, err_msg=str(dt))


def test_nodes_conserve_their_heat_without_the_ambient():
    """With ``UA = 0`` the heat ``sum C_i x_i`` changes over a step by exactly ``dt`` times the
    heat put in (``C^T A = 0``: the step's ``Phi`` keeps it), at any step."""
    from evtherm.engine import layout
    from evtherm.engine.step import nodes_phi, nodes_step, run_constants

    rng = np.random.default_rng(21)
    for n in range(60):
        caps = {"hvac.cabin_heat_capacity_J_K": rng.uniform(5e3, 2e5),
                "hvac.interior_heat_capacity_J_K": rng.uniform(1e4, 5e5),
                "hvac.loop_heat_capacity_J_K": rng.uniform(2e3, 5e4)}  # fmt: skip
        v = values(**caps, **{"hvac.interior_conductance_W_K": rng.uniform(5, 800),
                              "hvac.heater_core_conductance_W_K": rng.uniform(5, 300),
                              "hvac.heater_loop": float(n % 2)})  # fmt: skip
        c = np.empty(layout.N_CONSTANTS)
        p = params(**v)
        run_constants(layout.pack_scalars(p), layout.pack_vehicle(p), c, 1, 0)
        c[layout.K_N_AA] += v["hvac.cabin_conductance_W_K"] / caps["hvac.cabin_heat_capacity_J_K"]
        w = np.array([caps["hvac.cabin_heat_capacity_J_K"],
                      caps["hvac.interior_heat_capacity_J_K"],
                      caps["hvac.loop_heat_capacity_J_K"] if n % 2 else 0.0])  # fmt: skip
        x0 = rng.uniform(-20, 60, 3) * (w > 0)
        heat_in = np.array([rng.uniform(-500, 3000), 0.0, rng.uniform(0, 5000) if n % 2 else 0.0])
        a = matrix(v)
        a[0, 0] += v["hvac.cabin_conductance_W_K"] / caps["hvac.cabin_heat_capacity_J_K"]
        r = a @ x0 + np.where(w > 0, heat_in / np.where(w > 0, w, 1.0), 0.0)
        dt = float(rng.choice([0.5, 10.0, 600.0, 7200.0]))
        new = np.array(nodes_step(*x0, *r, dt, *nodes_phi(list(c), 1, 0, dt, True)))
        stored = float(w @ (new - x0))
        assert stored == pytest.approx(dt * heat_in.sum(), rel=1e-10), n


def test_energy_balance_of_the_three_nodes_in_a_run():
    """Heater energy into the loop + gains = the heat stored in the three nodes + the losses
    to the ambient over the exact path (fine quadrature of the closed form)."""
    v = values(**{"hvac.heater_max_W": 900.0, "hvac.cabin_initial_C": 0.0,
                  "hvac.loop_initial_C": 0.0, "hvac.interior_initial_C": 0.0})  # fmt: skip
    dt = 30.0
    ts = simulate(parked(3600.0, dt, -10.0), params(**v), t0_C=0.0, soc0_pct=90.0).timeseries
    assert np.all(ts["hvac_heat_W"].to_numpy() == 900.0)
    cab, inte, loop = (ts[k].to_numpy() for k in ("cabin_C", "interior_C", "heater_loop_C"))
    fine = held_solution(v, np.zeros(3), 900.0, -10.0, np.linspace(0, 3600, 7201))
    loss_J = np.trapezoid(80.0 * (fine[:, 0] + 10.0), dx=0.5)
    stored_J = (25000.0 * (cab[-1] - cab[0]) + 150000.0 * (inte[-1] - inte[0])
                + 15000.0 * (loop[-1] - loop[0]))  # fmt: skip
    assert stored_J + loss_J == pytest.approx(0.9 * 900.0 * 3600.0 + 250.0 * 3600.0, rel=1e-6)


@pytest.mark.parametrize("loop", [1.0, 0.0])
def test_steady_state_holds_the_set_point_with_the_interior_at_it(loop):
    """Parked for three hours at a constant ambient: the air and the interior at the set point, the
    heater delivering the air's losses ``(UA (T_set - T_amb) - gains)/(1 - f)`` (no flow into
    the interior at rest), the loop at the supply that carries them."""
    amb = -5.0
    res = simulate(
        parked(3 * 3600.0, 10.0, amb),
        params(**{"hvac.heater_loop": loop, "hvac.interior_conductance_W_K": 800.0}),
        t0_C=0.0,
        soc0_pct=90.0,
    )
    assert res.status == "complete"
    ts = res.timeseries
    last = ts.iloc[-1]
    losses = 80.0 * (22.0 - amb) - 250.0
    assert last["cabin_C"] == pytest.approx(22.0, abs=1e-6)
    assert last["interior_C"] == pytest.approx(22.0, abs=1e-6)
    assert last["hvac_heat_W"] == pytest.approx(losses / 0.9, rel=1e-6)
    assert last["heat_to_pack_W"] == pytest.approx(0.1 * losses / 0.9, rel=1e-6)
    if loop:
        assert last["heater_loop_C"] == pytest.approx(22.0 + losses / 60.0, abs=1e-5)


@pytest.mark.parametrize(
    "key", ["hvac.interior_conductance_W_K", "hvac.interior_heat_capacity_J_K"]
)
@pytest.mark.parametrize("loop", [1.0, 0.0])
def test_small_interior_tends_to_the_model_without_it(key, loop):
    """``g -> 0`` (the interior decoupled) and ``C_int -> 0`` (an interior that stores no heat)
    are the model without the interior: the gap closes linearly in the parameter."""
    t = np.arange(0.0, 1800.0, 1.0)
    cyc = Cycle(t, np.clip(12 + 8 * np.sin(t / 40), 0, None), name="m",
                ambient_C=np.full(t.size, -4.0))  # fmt: skip
    base = {"hvac.heater_loop": loop, "hvac.interior_heat_capacity_J_K": 0.0}
    off = simulate(cyc, params(**base), t0_C=0.0, soc0_pct=90.0).timeseries
    gaps = []
    for size in (1e-2, 1e-3, 1e-4):
        extra = {
            **base,
            "hvac.interior_heat_capacity_J_K": 150000.0 * (size if "capacity" in key else 1.0),
            "hvac.interior_conductance_W_K": 200.0 * (size if "conductance" in key else 1.0),
        }
        on = simulate(cyc, params(**extra), t0_C=0.0, soc0_pct=90.0).timeseries
        gaps.append(float(np.max(np.abs(on["cabin_C"] - off["cabin_C"]))))
    assert gaps[0] > 1e-3
    ratios = np.array(gaps[:-1]) / np.array(gaps[1:])
    assert np.all((ratios > 7.0) & (ratios < 13.0)), (gaps, ratios)


def test_tracking_controller_converges_first_order():
    """The controller held over each step: first order in dt against the continuous system
    (solve_ivp at tight tolerance of the equations written out here)."""
    v = values(**{"hvac.cabin_initial_C": -5.0, "hvac.loop_initial_C": -5.0,
                  "hvac.interior_initial_C": -5.0})  # fmt: skip
    ua, ca, g, ci = 80.0, 25000.0, 200.0, 150000.0
    k, cl, f, amb = 60.0, 15000.0, 0.1, -5.0

    def rhs(_t, x):
        cab, inte, loop = x
        want = ua * (cab - amb) + g * (cab - inte) - 250.0 + ca / 120.0 * (22.0 - cab)
        supply = min(cab + max(want, 0.0) / k, 70.0)
        ask = k * (loop - cab) + cl / 60.0 * (supply - loop)
        q_h = min(max(ask, 0.0) / (1 - f), 5000.0) if want > 0 else 0.0
        cooler = min(max(-want, 0.0), 3500.0)
        return [(ua * (amb - cab) + g * (inte - cab) + 250.0 + k * (loop - cab) - cooler) / ca,
                g * (cab - inte) / ci, ((1 - f) * q_h - k * (loop - cab)) / cl]  # fmt: skip

    t_end = 1800.0
    sol = solve_ivp(rhs, (0, t_end), [-5.0, -5.0, -5.0], method="LSODA", rtol=1e-11,
                    atol=1e-11, max_step=1.0)  # fmt: skip
    errors = []
    for dt in (8.0, 4.0, 2.0):
        ts = simulate(parked(t_end, dt, amb), params(**v), t0_C=0.0, soc0_pct=90.0).timeseries
        errors.append(abs(ts["cabin_C"].iloc[-1] - sol.y[0, -1])
                      + abs(ts["interior_C"].iloc[-1] - sol.y[1, -1]))  # fmt: skip
    assert errors[0] > 1e-4
    orders = np.log2(np.array(errors[:-1]) / np.array(errors[1:]))
    assert np.all((orders > 0.8) & (orders < 1.3)), (errors, orders)


# --------------------------------------------------------------------------------------------
# the reference model, the twin
# --------------------------------------------------------------------------------------------
@pytest.mark.parametrize("integrator", ["exact", "euler"])
@pytest.mark.parametrize("loop, interior", [(1.0, True), (0.0, True), (1.0, False)])
def test_nodes_against_the_reference_model(integrator, loop, interior):
    """A drive that heats then cools, on an uneven grid: the package against the plain-Python
    reference (its own controller and exact step), the loop and the interior each on."""
    rng = np.random.default_rng(8)
    t = np.cumsum(rng.uniform(0.5, 4.0, 800))
    speed = np.clip(14.0 + 10.0 * np.sin(t / 70.0) + rng.normal(0, 1, t.size), 0, None)
    amb = np.where(t < 500.0, -6.0, 40.0)
    v = values(**{"hvac.heater_loop": loop, "hvac.cabin_initial_C": 2.0,
                  "hvac.interior_initial_C": -1.0, "hvac.loop_initial_C": 25.0,
                  "btms.heating_setpoint_C": 12.0, "btms.heating_power_W": 2000.0,
                  "battery.resistance_ohm": 0.05})  # fmt: skip
    if not interior:
        v["hvac.interior_heat_capacity_J_K"] = 0.0
    p = load_params(LEAF).with_values({**PAPER, **v})
    flat = p.flat()
    result = simulate(Cycle(t, speed, name="ref", ambient_C=amb), p, t0_C=3.0, soc0_pct=95.0,
                      integrator=integrator)  # fmt: skip
    columns, status = ref.run(
        flat, list(t), list(speed), curve=flat["battery.voltage_V"], t0_C=3.0, soc0_pct=95.0,
        integrator=integrator, ambient_C=amb,
    )  # fmt: skip
    ts = result.timeseries
    assert result.status == status
    assert (ts["hvac_heat_W"] > 0).any() and (ts["hvac_heat_W"] < 0).any()
    names = [*ref.COLUMNS, *ref.CABIN_COLUMNS]
    names += (["interior_C"] if interior else []) + (["heater_loop_C"] if loop else [])
    for name in names:
        expected = np.asarray(columns[name], dtype=float)
        scale = max(float(np.max(np.abs(expected))), 1e-300)
        np.testing.assert_allclose(
            ts[name].to_numpy(dtype=float), expected, rtol=1e-9, atol=1e-9 * scale, err_msg=name
        )


def test_engine_nodes_equal_the_numpy_twin():
    from evtherm import cabin
    from evtherm.engine import layout
    from evtherm.engine.step import nodes_phi, nodes_step, nodes_terms, run_constants

    rng = np.random.default_rng(13)
    for n in range(300):
        loop = float(n % 2)
        extra = {
            "hvac.heater_loop": loop,
            "hvac.heater_to_pack_fraction": rng.uniform(0, 0.9),
            "hvac.setpoint_C": rng.uniform(16, 28),
            "hvac.cabin_heat_capacity_J_K": rng.uniform(5e3, 2e5),
            "hvac.interior_heat_capacity_J_K": rng.uniform(1e4, 1e6),
            "hvac.interior_conductance_W_K": rng.uniform(1, 1000),
            "hvac.loop_heat_capacity_J_K": rng.uniform(2e3, 1e5),
            "hvac.heater_core_conductance_W_K": rng.uniform(5, 500),
            "hvac.loop_supply_max_C": rng.uniform(30, 95),
            "hvac.loop_time_constant_s": rng.uniform(5, 600),
            "hvac.heater_cop_at_0C": rng.uniform(1, 3),
        }
        p = params(**extra)
        c = list(np.zeros(layout.N_CONSTANTS))
        run_constants(layout.pack_scalars(p), layout.pack_vehicle(p), c, 1, 0)
        cab, inte, amb = rng.uniform(-30, 45), rng.uniform(-30, 60), rng.uniform(-40, 45)
        lp = rng.uniform(-30, 95) if loop else 0.0
        got = nodes_terms(c, 1, 0, cab, inte, lp, amb)
        want = cabin.nodes_controller(p.hvac, cab, inte, lp, amb)
        keys = ("electrical_W", "to_pack_W", "heater_W", "cooler_W", "rate_cabin_K_s",
                "rate_interior_K_s", "rate_loop_K_s")  # fmt: skip
        for key, value in zip(keys, got, strict=True):
            assert value == pytest.approx(float(want[key]), rel=1e-12, abs=1e-12), (n, key)
        dt = float(rng.choice([0.1, 1.0, 10.0, 600.0, 20000.0]))
        for exact in (True, False):
            new = nodes_step(cab, inte, lp, *got[4:], dt, *nodes_phi(c, 1, 0, dt, exact))
            twin = cabin.nodes_step(p.hvac, [cab, inte, lp], got[4:], dt, exact)
            np.testing.assert_allclose(new, twin, rtol=1e-10, atol=1e-10, err_msg=str(n))


def test_numpy_twin_controller_against_the_reference():
    from evtherm.cabin import nodes_controller

    rng = np.random.default_rng(17)
    for n in range(300):
        loop = float(n % 2)
        extra = {"hvac.heater_loop": loop, "hvac.heater_to_pack_fraction": rng.uniform(0, 0.9),
                 "hvac.setpoint_C": rng.uniform(16, 28),
                 "hvac.interior_conductance_W_K": rng.uniform(1, 1000),
                 "hvac.heater_max_W": rng.uniform(500, 6000)}  # fmt: skip
        p = params(**extra)
        v = p.flat()
        cab, inte, amb = rng.uniform(-30, 45), rng.uniform(-30, 60), rng.uniform(-40, 45)
        lp = rng.uniform(-30, 95) if loop else None
        elec, to_pack, heater, cooler, a, b = ref.nodes_control(v, cab, inte, lp, amb)
        got = nodes_controller(p.hvac, cab, inte, lp, amb)
        for key, value in (("electrical_W", elec), ("to_pack_W", to_pack),
                           ("heater_W", heater), ("cooler_W", cooler)):  # fmt: skip
            assert float(got[key]) == pytest.approx(value, rel=1e-12, abs=1e-9), (n, key)
        x = [cab, inte] + ([lp] if loop else [])
        rates = np.array(a) @ np.array(x) + np.array(b)
        assert float(got["rate_cabin_K_s"]) == pytest.approx(rates[0], rel=1e-9, abs=1e-12)
        assert float(got["rate_interior_K_s"]) == pytest.approx(rates[1], rel=1e-9, abs=1e-12)
        if loop:
            assert float(got["rate_loop_K_s"]) == pytest.approx(rates[2], rel=1e-9, abs=1e-12)


# --------------------------------------------------------------------------------------------
# off by default, every path, bad input
# --------------------------------------------------------------------------------------------
@pytest.mark.parametrize("loop", [1.0, 0.0])
def test_interior_off_leaves_every_result_unchanged(loop):
    """A zero capacity or a zero conductance is today's cabin to the bit, whatever the other
    interior keys say."""
    t = np.arange(0.0, 600.0, 1.0)
    cyc = Cycle(t, np.clip(12 + 8 * np.sin(t / 40), 0, None), name="m",
                ambient_C=np.full(t.size, -4.0))  # fmt: skip
    base = load_params(LEAF).with_values({**NODES, "hvac.heater_loop": loop,
                                          "hvac.interior_heat_capacity_J_K": 0.0,
                                          "hvac.interior_conductance_W_K": 0.0})  # fmt: skip
    a = simulate(cyc, base, t0_C=0.0, soc0_pct=90.0).timeseries
    assert "interior_C" not in a.columns
    for extra in ({"hvac.interior_heat_capacity_J_K": 1e5, "hvac.interior_initial_C": 40.0},
                  {"hvac.interior_conductance_W_K": 300.0}):  # fmt: skip
        b = simulate(cyc, base.with_values(extra), t0_C=0.0, soc0_pct=90.0).timeseries
        assert a.equals(b), extra


def test_compiled_plain_batch_lanes_and_online_agree():
    """The interior in every path: compiled and plain ``simulate``, the batch (per-run kernel
    and the lock-step lanes, mixed with loop-only, cabin-only and cabin-off sets on an uneven
    grid, summaries and histories to the bit) and the online stepper."""
    from evtherm import OnlineStepper
    from evtherm.batch import HISTORY_NAMES, _run, pack_drives, pack_params

    rng = np.random.default_rng(3)
    t = np.cumsum(np.concatenate([[0.0], rng.choice([0.5, 1.0, 2.0], 900)]))
    speed = np.clip(12.0 + 9.0 * np.sin(t / 50.0), 0, None)
    cyc = Cycle(t, speed, name="uneven", ambient_C=np.where(t < 700, -6.0, 30.0))
    p_on = params(**{"hvac.loop_initial_C": 30.0, "hvac.interior_initial_C": 5.0})
    plain = simulate(cyc, p_on, t0_C=0.0, soc0_pct=90.0, jit=False)
    compiled = simulate(cyc, p_on, t0_C=0.0, soc0_pct=90.0, jit=True)
    for name in ("cabin_C", "interior_C", "heater_loop_C", "hvac_power_W", "temperature_C"):
        np.testing.assert_allclose(compiled.timeseries[name], plain.timeseries[name],
                                   rtol=1e-12, atol=1e-12)  # fmt: skip
    sets = []
    for n in range(16):
        kind = n % 4
        extra = {"hvac.interior_heat_capacity_J_K": float(rng.uniform(5e4, 5e5)),
                 "hvac.interior_conductance_W_K": float(rng.uniform(20, 500)),
                 "hvac.interior_initial_C": float(rng.uniform(-6, 30))}  # fmt: skip
        if kind == 1:
            extra["hvac.heater_loop"] = 0.0
        if kind == 2:
            extra["hvac.interior_heat_capacity_J_K"] = 0.0
        if kind == 3:
            extra["hvac.enabled"] = 0.0
        sets.append(params(**extra))
    packed, drives = pack_params(sets), pack_drives([cyc, cyc])
    for outputs in ("summary", "full"):
        options = dict(t0_C=0.0, soc0_pct=90.0, outputs=outputs)
        lanes = _run(packed, drives, layout="lanes", **options)
        runs = _run(packed, drives, layout="runs", **options)
        np.testing.assert_array_equal(lanes.raw_summary, runs.raw_summary)
        if outputs == "full":
            for name in (*HISTORY_NAMES, "cabin_C", "heater_loop_C", "interior_C"):
                np.testing.assert_array_equal(lanes.histories[name], runs.histories[name], name)
            for r in (0, 2, 4, 6):  # sets 0-3: interior + loop, interior, loop, no cabin
                p = int(runs.run_param[r])
                want = simulate(cyc, sets[p], t0_C=0.0, soc0_pct=90.0)
                got = runs.histories["interior_C"][r, : len(want.timeseries)]
                if "interior_C" in want.timeseries:
                    np.testing.assert_allclose(got, want.timeseries["interior_C"], rtol=1e-12)
                else:
                    assert np.isnan(got).all()
    stepper = OnlineStepper(p_on, 0.0, 90.0)
    amb = np.where(t < 700, -6.0, 30.0)
    got = np.array([stepper.step(speed[j], amb[j], t[j] - t[j - 1] if j else 0.0)
                    for j in range(t.size)])  # fmt: skip
    np.testing.assert_allclose(got[:, 0], compiled.timeseries["temperature_C"], rtol=1e-12)
    np.testing.assert_allclose(got[:, 2], compiled.timeseries["current_A"], rtol=1e-12)


@pytest.mark.parametrize(
    "assignment, key",
    [
        ("hvac.interior_heat_capacity_J_K=-1", "hvac.interior_heat_capacity_J_K"),
        ("hvac.interior_conductance_W_K=-5", "hvac.interior_conductance_W_K"),
        ("hvac.interior_conductance_W_K=nan", "hvac.interior_conductance_W_K"),
        ("hvac.interior_initial_C=500", "hvac.interior_initial_C"),
    ],
)
def test_bad_interior_parameters_exit_2_naming_the_key(tmp_path, capsys, assignment, key):
    from evtherm.cli import main

    out = tmp_path / "out"
    code = main(["simulate", "--duration", "10", "--set", "hvac.enabled=1", "--set",
                 assignment, "--out", str(out)])  # fmt: skip
    err = capsys.readouterr().err
    assert code == 2, err
    assert key in err and "Traceback" not in err
    assert not out.exists()


def test_interior_starts_at_the_cabins_start():
    """Unset, the interior starts where the cabin air does (a car parked long enough), not at
    the ambient: the run (plain and compiled) and the online stepper."""
    from evtherm import OnlineStepper
    from evtherm.engine import layout

    p = params(**{"hvac.cabin_initial_C": 15.0})
    cyc = parked(60.0, 1.0, -5.0)
    for jit in (False, True):
        ts = simulate(cyc, p, t0_C=0.0, soc0_pct=90.0, jit=jit).timeseries
        assert ts["interior_C"].iloc[0] == 15.0
        assert ts["cabin_C"].iloc[0] == 15.0
    stepper = OnlineStepper(p, 0.0, 90.0)
    stepper.step(0.0, -5.0, 0.0)
    assert stepper.state[layout.X_INTERIOR] == 15.0

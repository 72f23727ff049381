"""evtherm.validate: metrics of a prediction against measurements."""

from __future__ import annotations

import numpy as np
import pytest

import reference_model
from evtherm.errors import InputError
from evtherm.identify import DriveArrays
from evtherm.params import load_params
from evtherm.validate import summarise, validate_drive
from evtherm.vehicle import acceleration_backward


def _self_drive(offset_C: float = 0.0) -> tuple[DriveArrays, object]:
    """A drive 'measured' by the plain-Python reference model (tests/reference_model.py), with
    the parameters the validation then uses: a correct package reproduces it to rounding."""
    params = load_params("paper-table2").with_values(
        {"thermal.conductance_W_K": 12.0, "thermal.entropic_V_K": 0.0,
         "thermal.heat_offset_W": 0.0, "thermal.resistance_ohm": 0.1}
    )  # fmt: skip
    t = np.arange(1800.0)
    v = 15.0 * np.clip(t / 60.0, 0, 1) * (1 + 0.3 * np.sin(2 * np.pi * t / 300))
    run, status = reference_model.run(
        params.flat(), list(t), list(v), curve=params.battery.voltage_V, t0_C=22.0,
        soc0_pct=90.0, ambient_C=[20.0] * t.size, stop_at_floor=False,
    )  # fmt: skip
    assert status == "complete"
    d = DriveArrays("self", t, v, acceleration_backward(t, v), np.zeros_like(t),
                    current_A=np.array(run["current_A"]), voltage_V=np.array(run["voltage_V"]),
                    temperature_C=np.array(run["temperature_C"]) + offset_C,
                    ambient_C=np.full(t.size, 20.0), soc_pct=np.array(run["soc_pct"]))  # fmt: skip
    return d, params


@pytest.mark.parametrize("mode", ["current", "speed"])
def test_model_reproduces_the_reference_drive(mode):
    d, params = _self_drive()
    m = validate_drive(d, params, mode).metrics
    assert m["temperature_rmse_C"] == pytest.approx(0.0, abs=1e-9)
    assert m["soc_final_error_pct"] == pytest.approx(0.0, abs=1e-9)
    if mode == "speed":
        assert m["current_rmse_A"] == pytest.approx(0.0, abs=1e-9)
    else:  # the measured current is the input: no error to report
        assert m["current_rmse_A"] is None and m["current_is_input"]
    assert m["energy_error_pct"] == pytest.approx(0.0, abs=1e-9)


def test_temperature_metrics_are_model_minus_measured():
    # the measured temperature reads 0.3 C high after the start: model - measured = -0.3
    d, params = _self_drive()
    d.temperature_C = d.temperature_C.copy()
    d.temperature_C[1:] += 0.3
    m = validate_drive(d, params, "current").metrics
    assert m["temperature_bias_C"] == pytest.approx(-0.3 * (d.time_s.size - 1) / d.time_s.size)
    assert m["temperature_max_abs_C"] == pytest.approx(0.3)
    s = summarise([validate_drive(d, params, "current")])
    assert s["temperature_rmse_C"]["median"] == pytest.approx(m["temperature_rmse_C"])


def test_bad_mode_is_an_input_error():
    d, params = _self_drive()
    with pytest.raises(InputError, match="drive.from"):
        validate_drive(d, params, "voltage")


# --- the temperature channel's own limits (session 11) -------------------------------------
def _sensor_params(resistance_ohm=0.1, capacity_J_K=200000.0):
    """A pack whose heat is the ohmic term alone (no entropic heat, no offset, E_a = 0)."""
    return load_params("paper-table2").with_values(
        {"thermal.resistance_ohm": resistance_ohm, "thermal.heat_capacity_J_K": capacity_J_K,
         "thermal.entropic_V_K": 0.0, "thermal.heat_offset_W": 0.0,
         "thermal.conductance_W_K": 10.0, "battery.activation_energy_J_mol": 0.0}
    )  # fmt: skip


def test_the_temperature_channels_step_is_found():
    from evtherm.validate import temperature_resolution_C

    rng = np.random.default_rng(3)
    whole = np.repeat([20.0, 21.0, 22.0, 21.0], 50)
    ramped = whole.copy()
    ramped[49:52] = [20.25, 20.5, 20.75]  # a logger's ramp between two levels: off the grid
    assert temperature_resolution_C(whole) == 1.0
    assert temperature_resolution_C(ramped) == 1.0
    assert temperature_resolution_C(np.repeat([20.0, 20.5, 21.0, 20.5], 50)) == 0.5
    assert temperature_resolution_C(20.0 + rng.normal(0.0, 0.3, 400)) is None  # continuous
    assert temperature_resolution_C(np.full(100, 20.0)) is None  # a channel that never moves


@pytest.mark.parametrize(("step_s", "flagged"), [(10.0, True), (200.0, False)])
def test_a_rise_faster_than_the_packs_own_heat_is_flagged(step_s, flagged):
    """Steps 20 -> 21 -> 22 C of a whole-degree reading, ``step_s`` apart, under a constant
    current I: the most the pack can warm between the two upward steps is R I^2 step_s / C
    (ohmic heat only, no loss; written out here), so the rise of 1 C is 1/(that) times it."""
    from evtherm.validate import fast_sensed_rises

    r_ohm, c_j_k, current = 0.1, 200000.0, 100.0
    t = np.arange(0.0, 3.0 * step_s, 0.5)
    reading = np.where(t < step_s, 20.0, np.where(t < 2.0 * step_s, 21.0, 22.0))
    rises = fast_sensed_rises(t, reading, np.full(t.size, current), _sensor_params(r_ohm, c_j_k),
                              1.0, ambient_C=np.full(t.size, 5.0))  # fmt: skip
    bound = r_ohm * current**2 * step_s / c_j_k  # 0.05 C in 10 s, 1.0 C in 200 s
    if not flagged:
        assert rises == []  # a rise of 1 C against a bound of 1 C: a pack can do that
        return
    (rise,) = rises
    assert rise["start_s"] == step_s and rise["end_s"] == 2.0 * step_s
    assert rise["rise_C"] == 1.0
    assert rise["bound_C"] == pytest.approx(bound, rel=1e-12)
    assert rise["factor"] == pytest.approx(1.0 / bound, rel=1e-12)


def test_warm_air_and_the_arrhenius_factor_raise_the_bound():
    """The bound takes every heat the pack can get: air warmer than the pack adds UA (T_amb -
    T) over the span, and the resistance is the Arrhenius one at the colder end."""
    from evtherm.validate import fast_sensed_rises

    t = np.arange(0.0, 30.0, 0.5)
    reading = np.where(t < 10.0, 20.0, np.where(t < 20.0, 21.0, 22.0))
    i = np.full(t.size, 100.0)
    base = _sensor_params()
    ea = 30000.0
    hot = fast_sensed_rises(t, reading, i, base, 1.0, ambient_C=np.full(t.size, 40.0))
    cold_r = fast_sensed_rises(
        t, reading, i, base.with_values({"battery.activation_energy_J_mol": ea}), 1.0
    )
    ohmic = 0.1 * 100.0**2 * 10.0  # J over the 10 s between the steps
    # the colder end is 21 - 1 = 20 C, the air at 40 C: 10 W/K * 20 K more heat
    assert hot[0]["bound_C"] == pytest.approx((ohmic + 10.0 * 20.0 * 10.0) / 200000.0, rel=1e-12)
    factor = np.exp(ea / 8.314 * (1.0 / (20.0 + 273.0) - 1.0 / (25.0 + 273.0)))
    assert cold_r[0]["bound_C"] == pytest.approx(ohmic * factor / 200000.0, rel=1e-12)


def test_validate_reports_the_channels_step_and_a_fast_rise():
    """``metrics.json`` gets the step and the fast rises, with a warning that says where."""
    d, params = _self_drive()
    m = validate_drive(d, params, "current").metrics
    assert m["temperature_resolution_C"] is None  # the reference drive reads continuously
    assert "temperature_fast_rises" not in m
    # a whole-degree channel that sits at 22 C but for 23 C from 600 s and 24 C from 605 s
    # to 700 s: 1 C in 5 s, far more than the reference drive's current can heat the pack by
    stepped = np.full(d.time_s.size, 22.0)
    stepped[(d.time_s >= 600.0) & (d.time_s < 700.0)] = 23.0
    stepped[(d.time_s >= 605.0) & (d.time_s < 700.0)] = 24.0
    d.temperature_C = stepped
    k = int(np.searchsorted(d.time_s, 600.0))
    result = validate_drive(d, params, "current")
    m = result.metrics
    assert m["temperature_resolution_C"] == 1.0
    assert m["temperature_fast_rises"] >= 1
    fastest = m["temperature_fastest_rise"]
    assert (fastest["start_s"], fastest["end_s"], fastest["rise_C"]) == (600.0, 605.0, 1.0)
    assert fastest["factor"] > 2.0 and fastest["model_error_C"] == pytest.approx(
        result.model["temperature_C"][k + 5] - 24.0
    )
    assert any("rises" in w and "lumped pack cannot follow" in w for w in result.warnings)

"""The compiled versions of the one-run loop (``engine.loop.VERSION_*``): a run that does not
use the BTMS thermostat and road-load form, the responses to temperature and load, or the cabin
takes a version compiled without them. Leaving out only work whose result is known, every
version must give the results of the full version (every part decided at run time) to the bit,
on the rows and the summary; a version that lacks a part a run needs must refuse the run."""

from __future__ import annotations

import numpy as np
import pytest

from evtherm import load_params
from evtherm.engine import compile as engine_compile
from evtherm.engine import layout as L
from evtherm.engine.loop import params_version, run_parts, run_version
from evtherm.vehicle import acceleration_backward

pytest.importorskip("numba")


def _args(params, n: int = 600, ambient: float = 5.0):
    t = np.arange(float(n))
    v = 14.0 + 9.0 * np.sin(t / 35.0)
    v[v < 0.0] = 0.0
    zero, one = np.zeros(1), np.ones(1)
    return [
        t, v, acceleration_backward(t, v), zero, one, zero, 0, zero, 0, zero, 0,
        np.array([params.powertrain.aux_current_A]), 0, np.full(n, ambient), 1,
        np.full(1, np.nan), 0, zero, False, one, 0, L.ocv_table(params), L.pack_scalars(params),
        L.pack_vehicle(params), 20.0, 90.0, L.INTEGRATOR_EXACT, L.ON_INFEASIBLE_STOP, True,
        np.empty((L.N_OUTPUTS, n)), L.ROWS_EVERY, np.empty(L.N_SUMMARY), np.empty(L.N_CONSTANTS),
    ]  # fmt: skip


def _paper_like():
    """The paper's model on the Leaf: no response, physical force form, no BTMS, no cabin."""
    return load_params("nissan-leaf-2013").with_values({
        "battery.activation_energy_J_mol": 0.0, "battery.ocv_temperature_shift": 0.0,
        "battery.resistance_soc_factor": None, "battery.cutoff_voltage_V": 0.0,
        "battery.charge_power_limit_W": 0.0, "battery.discharge_power_limit_W": 0.0,
        "powertrain.loss_noload_W": 0.0, "powertrain.loss_linear": 0.0,
        "powertrain.loss_quadratic_per_W": 0.0, "powertrain.accessory_power_W": 0.0,
        "vehicle.air_density_from_ambient": 0.0, "vehicle.road_load_A_N": None,
        "vehicle.road_load_B_N_per_mps": None, "vehicle.road_load_C_N_per_mps2": None,
        "vehicle.rolling_resistance": 0.009,
    })  # fmt: skip


FULL = (True, True, True)
CASES = {
    # (parameter set, the parts it uses: general, responsive, cabin); a run that uses none
    # takes the lean version, any other the full one (engine.loop.run_version)
    "paper-like": (_paper_like, (False, False, False)),
    "paper-like + BTMS": (
        lambda: _paper_like().with_values(
            {"btms.heating_setpoint_C": 10.0, "btms.heating_power_W": 2000.0}
        ),  # fmt: skip
        (True, False, False),
    ),
    "default Leaf": (lambda: load_params("nissan-leaf-2013"), (True, True, False)),
    "paper-like + cabin": (
        lambda: _paper_like().with_values({"hvac.enabled": 1}),
        (False, False, True),
    ),
    "default Leaf + cabin": (
        lambda: load_params("nissan-leaf-2013").with_values({"hvac.enabled": 1}),
        (True, True, True),
    ),
}


@pytest.mark.parametrize("case", sorted(CASES))
def test_the_parts_a_run_uses_choose_its_version(case):
    make, parts = CASES[case]
    params = make()
    got = run_parts(L.pack_scalars(params), L.pack_vehicle(params))
    assert tuple(bool(got[k]) for k in ("general", "responsive", "cabin")) == parts
    assert params_version(params) == ((False, False, False) if not any(parts) else FULL)


@pytest.mark.parametrize("integrator", [L.INTEGRATOR_EXACT, L.INTEGRATOR_EULER])
def test_the_lean_version_gives_the_full_versions_results_to_the_bit(integrator):
    params = _paper_like()
    full_args, lean_args = _args(params), _args(params)
    for a in (full_args, lean_args):
        a[26] = integrator
    full = engine_compile.kernel("run", True)(*full_args)
    lean = engine_compile.kernel("run", True, version=(False, False, False))(*lean_args)
    assert full == lean
    rows = full[0]
    assert rows == full_args[0].size  # the drive ran to its end
    # rows and summary equal to the bit (NaN where both have NaN: the cabin row without one)
    np.testing.assert_array_equal(lean_args[-4][:, :rows], full_args[-4][:, :rows])
    np.testing.assert_array_equal(lean_args[-2], full_args[-2])


def test_a_version_without_a_part_the_run_needs_refuses_it():
    params = load_params("nissan-leaf-2013")  # road-load form and responses: (True, True, ...)
    lean = engine_compile.kernel("run", True, version=(False, False, False))
    with pytest.raises(ValueError, match="lacks a part"):
        lean(*_args(params))


def test_a_batchs_version_is_what_any_of_its_runs_needs():
    sets = [CASES["paper-like"][0](), CASES["paper-like + cabin"][0](),
            CASES["paper-like + BTMS"][0]()]  # fmt: skip
    scalars = np.array([L.pack_scalars(p) for p in sets])
    vehicle = np.array([L.pack_vehicle(p) for p in sets])
    assert run_version(scalars.T, vehicle.T) == FULL
    assert run_version(scalars[:1].T, vehicle[:1].T) == (False, False, False)
    parts = run_parts(scalars.T, vehicle.T)
    assert parts["general"].tolist() == [False, False, True]
    assert parts["cabin"].tolist() == [False, True, False]

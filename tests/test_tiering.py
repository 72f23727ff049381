"""``jit="auto"``, the default of ``simulate`` and ``simulate_batch``: the first steps of a
process without numba run as plain Python, with the compiled kernels' results."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from evtherm import load_params, simulate, simulate_batch
from evtherm.batch import _run, pack_drives, pack_params
from evtherm.cycles import Cycle
from evtherm.engine import compile as engine_compile

SRC = str(Path(__file__).resolve().parents[1] / "src")

FRESH = """
import json, sys
import numpy as np
from evtherm import simulate, simulate_batch
from evtherm.cycles import Cycle
t = np.arange(0.0, 1200.0)
v = 12.0 + 8.0 * np.sin(t / 40.0)
cyc = Cycle(t, v, name="wave")
r = simulate(cyc, "nissan-leaf-2013")
b = simulate_batch([cyc], ["nissan-leaf-2013", "paper-table2"])
print(json.dumps({
    "numba": "numba" in sys.modules,
    "temperature": r.timeseries["temperature_C"].tolist(),
    "current": r.timeseries["current_A"].tolist(),
    "energy": r.summary["energy_kWh"],
    "batch_energy": b.summary["energy_kWh"].tolist(),
}))
"""


def wave() -> Cycle:
    t = np.arange(0.0, 1200.0)
    return Cycle(t, 12.0 + 8.0 * np.sin(t / 40.0), name="wave")


def test_a_fresh_process_runs_plain_with_the_compiled_results():
    env = dict(os.environ, PYTHONPATH=SRC)
    done = subprocess.run(
        [sys.executable, "-c", FRESH], env=env, capture_output=True, text=True, timeout=300
    )
    assert done.returncode == 0, done.stderr
    got = json.loads(done.stdout)
    assert got["numba"] is False  # nothing compiled, numba not even imported
    compiled = simulate(wave(), "nissan-leaf-2013", jit=True)
    np.testing.assert_allclose(
        got["temperature"], compiled.timeseries["temperature_C"], rtol=1e-12, atol=0
    )
    np.testing.assert_allclose(got["current"], compiled.timeseries["current_A"], rtol=1e-12)
    assert got["energy"] == pytest.approx(compiled.summary["energy_kWh"], rel=1e-12)
    batch = simulate_batch([wave()], ["nissan-leaf-2013", "paper-table2"], jit=True)
    np.testing.assert_allclose(got["batch_energy"], batch.summary["energy_kWh"], rtol=1e-12)


def test_the_plain_budget_is_counted_over_calls(monkeypatch):
    monkeypatch.setitem(engine_compile._state, "plain_steps", 0)
    # as in a process that has not imported numba (nothing imports it during these calls)
    monkeypatch.delitem(sys.modules, "numba", raising=False)
    budget = engine_compile.AUTO_PLAIN_MAX_STEPS
    assert engine_compile.resolve_jit("auto", budget // 2) is False
    assert engine_compile.resolve_jit("auto", budget // 2) is False
    # the budget is spent: the next run is compiled, whatever its length
    assert engine_compile.resolve_jit("auto", 1) is True
    assert engine_compile.resolve_jit(False, 10**9) is False
    with pytest.raises(ValueError, match="jit"):
        engine_compile.resolve_jit("fast", 1)


def test_a_plain_run_that_python_cannot_finish_is_the_compiled_one(monkeypatch):
    """Plain Python raises where the compiled kernel gives inf (an Euler step that blows up:
    a pack of 1 J/K): the auto path then returns the compiled kernel's run, which the guard
    ends as a numerical failure."""
    off = ("battery.activation_energy_J_mol", "battery.cutoff_voltage_V",
           "battery.charge_power_limit_W", "battery.discharge_power_limit_W")  # fmt: skip
    p = load_params().with_values({**dict.fromkeys(off, 0.0), "thermal.heat_capacity_J_K": 1.0})
    with np.errstate(all="ignore"):
        compiled = simulate("sinusoid", p, integrator="euler", jit=True)
    plain = engine_compile.kernel("run", False)
    calls = []

    def spy(*args):
        try:
            return plain(*args)
        except ArithmeticError as exc:
            calls.append(type(exc).__name__)
            raise

    monkeypatch.setattr(engine_compile, "prefer_compiled", lambda steps: False)
    monkeypatch.setitem(engine_compile._ready, ("run", False), spy)
    auto = simulate("sinusoid", p, integrator="euler", jit="auto")
    assert calls  # plain Python did raise
    assert auto.status == compiled.status == "numerical_failure"
    assert auto.summary == compiled.summary


def test_a_small_batch_without_its_compiled_kernel_runs_run_after_run(monkeypatch):
    """``layout="auto"``: when the batch kernel would have to be compiled for a small batch,
    the runs go one after the other through the one-run kernel, with the same results."""
    params = [
        load_params("nissan-leaf-2013"),
        load_params("nissan-leaf-2013").with_values({"thermal.conductance_W_K": 30.0}),
        load_params("paper-table2"),
    ]
    drives = {"wave": wave(), "flat": Cycle(np.arange(0.0, 300.0), np.full(300, 20.0), name="flat")}
    packed, packed_drives = pack_params(params), pack_drives(list(drives.values()))
    reference = _run(packed, packed_drives, layout="runs", jit=True, outputs="full")
    chosen = []
    real_kernel = engine_compile.kernel

    def spy(name, jit=True, steps=0, version=None):
        chosen.append(name)
        return real_kernel(name, jit, steps, version)

    monkeypatch.setattr(engine_compile, "available", lambda compiled, args: False)
    monkeypatch.setattr(engine_compile, "kernel", spy)
    loop = _run(packed, packed_drives, jit=True, outputs="full")
    assert "batch_run" in chosen
    numbers = reference.summary.select_dtypes("number").columns
    assert list(loop.summary.columns) == list(reference.summary.columns)
    np.testing.assert_allclose(
        loop.summary[numbers].to_numpy(float), reference.summary[numbers].to_numpy(float),
        rtol=1e-12,
    )  # fmt: skip
    others = [c for c in reference.summary.columns if c not in numbers]
    assert loop.summary[others].equals(reference.summary[others])
    assert loop.histories.keys() == reference.histories.keys()
    for name, values in reference.histories.items():
        np.testing.assert_allclose(loop.histories[name], values, rtol=1e-12, err_msg=name)
    for (p, d), row in loop.summary.iterrows():
        one = simulate(drives[d], params[p], jit=True)
        assert row["energy_kWh"] == pytest.approx(one.summary["energy_kWh"], rel=1e-12)


@pytest.mark.parametrize("threads", [1, 2])
def test_run_after_run_on_threads_is_the_per_run_kernel(threads):
    """``layout="loop"`` on several threads (each takes every ``threads``-th run): every
    summary entry and history equal to the per-run kernel's, bit for bit, with runs that stop
    early (a pack that starts near its floor) among them."""
    params = [
        load_params("nissan-leaf-2013"),
        load_params("nissan-leaf-2013").with_values({"battery.soc_initial_pct": 3.0}),
        load_params("paper-table2"),
        load_params("nissan-leaf-2013").with_values({"thermal.conductance_W_K": 30.0}),
        load_params("paper-table2").with_values({"vehicle.mass_kg": 1900.0}),
    ]
    flat = Cycle(np.arange(0.0, 300.0), np.full(300, 20.0), name="flat")
    packed, drives = pack_params(params), pack_drives([wave(), flat])
    reference = _run(packed, drives, layout="runs", jit=True, outputs="full")
    loop = _run(packed, drives, layout="loop", jit=True, outputs="full", threads=threads)
    assert (reference.rows < reference.rows.max()).any()  # some runs did stop early
    np.testing.assert_array_equal(loop.raw_summary, reference.raw_summary)
    for name, values in reference.histories.items():
        np.testing.assert_array_equal(loop.histories[name], values, err_msg=name)

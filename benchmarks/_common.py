"""Shared helpers of the benchmarks: timing (medians of repeats), machine and version lines."""

from __future__ import annotations

import os
import platform
import statistics
import sys
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
SHARED_DATA = REPO.parent / "shared" / "data"
CYCLES_DIR = SHARED_DATA / "cycles"
LEAF_YAML = SHARED_DATA / "fastsim-vehicles" / "2016 Nissan Leaf 30 kWh thrml.yaml"


#: Every response to temperature and load of issue 11 off: with these values a parameter set
#: runs the paper's model (the default preset has them on).
RESPONSES_OFF = {
    "battery.activation_energy_J_mol": 0.0,
    "battery.ocv_temperature_shift": 0.0,
    "battery.resistance_soc_factor": None,
    "battery.cutoff_voltage_V": 0.0,
    "battery.charge_power_limit_W": 0.0,
    "battery.discharge_power_limit_W": 0.0,
    "powertrain.loss_noload_W": 0.0,
    "powertrain.loss_linear": 0.0,
    "powertrain.loss_quadratic_per_W": 0.0,
    "powertrain.accessory_power_W": 0.0,
    "vehicle.air_density_from_ambient": 0.0,
}
#: The physical force form (Eq. 9, 10) instead of the preset's coast-down coefficients.
PHYSICAL_FORM = {
    "vehicle.road_load_A_N": None,
    "vehicle.road_load_B_N_per_mps": None,
    "vehicle.road_load_C_N_per_mps2": None,
    "vehicle.rolling_resistance": 0.009,
}

#: The cabin and the pack's heat paths on (issue 12's batch target): the climate control, a
#: heater share into the pack and a chiller thermostat; bench_batch.py, bench_cabin.py and
#: bench_public_batch.py time the default preset with these values.
CABIN_ON = {
    "hvac.enabled": 1.0,
    "hvac.heater_to_pack_fraction": 0.1,
    "btms.cooling_setpoint_C": 29.0,
    "btms.cooling_power_W": 450.0,
}


def paper_terms(params, **values):
    """``params`` with every issue-11 response off and the physical force form (plus
    ``values``, parameter keys with ``__`` for ``.``): the paper's model on that vehicle."""
    extra = {k.replace("__", "."): v for k, v in values.items()}
    return params.with_values({**RESPONSES_OFF, **PHYSICAL_FORM, **extra})


def kernel_call(cycle, params, ambient_C: float, t0_C: float, write_rows):
    """``(kernel, args)``: the one-run loop (``engine.loop.run``) in the version ``simulate()``
    takes for ``params``, with the inputs ``simulate()`` hands it for ``cycle`` at a constant
    ``ambient_C`` from ``t0_C`` and SOC 97 %, compiled or loaded (one call made). ``write_rows``:
    ``layout.ROWS_VARYING`` as ``simulate()``, or True for every row."""
    import numpy as np

    from evtherm.engine import compile as engine_compile
    from evtherm.engine import layout
    from evtherm.engine.loop import params_version
    from evtherm.simulation import pressure_channel
    from evtherm.vehicle import acceleration_backward

    n = len(cycle)
    speed = np.ascontiguousarray(cycle.speed_mps, dtype=float)
    time_s = np.ascontiguousarray(cycle.time_s, dtype=float)
    zero, one = np.zeros(1), np.ones(1)
    args = (
        time_s, speed, acceleration_backward(time_s, speed), zero, one, zero, 0, zero, 0,
        zero, 0, np.array([params.powertrain.aux_current_A]), 0, np.full(n, ambient_C), 1,
        *pressure_channel(cycle), zero, False, one, 0, layout.ocv_table(params),
        layout.pack_scalars(params), layout.pack_vehicle(params),
        t0_C, 97.0, layout.INTEGRATOR_EXACT, layout.ON_INFEASIBLE_STOP, True,
        np.empty((layout.N_OUTPUTS, n)), write_rows, np.empty(layout.N_SUMMARY),
        np.empty(layout.N_CONSTANTS),
    )  # fmt: skip
    kernel = engine_compile.kernel("run", version=params_version(params))
    kernel(*args)  # compile / load
    return kernel, args


def median_time(fn, repeats: int, *, setup=None, warmup: int = 1) -> float:
    """Median wall time of ``fn()`` over ``repeats`` calls [s] (``setup()`` untimed before each)."""
    for _ in range(warmup):
        if setup is not None:
            setup()
        fn()
    times = []
    for _ in range(repeats):
        if setup is not None:
            setup()
        start = time.perf_counter()
        fn()
        times.append(time.perf_counter() - start)
    return statistics.median(times)


def cpu_model() -> str:
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or "unknown"


def machine_line() -> str:
    import numpy as np

    parts = [
        f"python {platform.python_version()}",
        f"numpy {np.__version__}",
        f"nproc {os.cpu_count()}",
        f"cpu {cpu_model()!r}",
    ]
    try:
        import numba

        parts.append(f"numba {numba.__version__}")
    except ImportError:
        pass
    for var in ("OPENBLAS_CORETYPE", "OPENBLAS_L2_SIZE", "NUMBA_NUM_THREADS"):
        if var in os.environ:
            parts.append(f"{var}={os.environ[var]}")
    try:
        parts.append(f"load {os.getloadavg()[0]:.2f}")
    except OSError:
        pass
    return "machine: " + ", ".join(parts)


def smoke_flag() -> bool:
    return "--smoke" in sys.argv[1:]


def fmt_time(seconds: float) -> str:
    if seconds < 1e-3:
        return f"{seconds * 1e6:.1f} us"
    if seconds < 1:
        return f"{seconds * 1e3:.2f} ms"
    return f"{seconds:.3f} s"

"""The inter-process compile lock: a second process waits for the first one's compile.

Two processes that start with a cold numba cache (the suite's xdist workers, a sweep's worker
processes) would otherwise each compile the same kernel; with the lock one compiles and the
others load its machine code from the cache.
"""

from __future__ import annotations

import fcntl
import threading
import time
from pathlib import Path

from evtherm.engine import compile as engine_compile


def _dispatcher():
    # the first call's wrapper, or the dispatcher itself once the kernel has run in this process
    kernel = engine_compile.kernel("identify_temperature")
    return getattr(kernel, "dispatcher", kernel)


def test_the_lock_is_a_file_in_the_kernels_cache_folder_and_excludes_another_holder():
    dispatcher = _dispatcher()
    lock_file = Path(dispatcher._cache.cache_path) / (
        f"{dispatcher.py_func.__qualname__}.evtherm-lock"
    )
    entered = threading.Event()

    def second():
        with engine_compile.compile_lock(dispatcher):
            entered.set()

    with engine_compile.compile_lock(dispatcher):
        assert lock_file.exists()
        # another holder of the same file (another process; here an independent open file)
        # cannot take the lock while this one holds it
        with open(lock_file, "a") as other:
            try:
                fcntl.flock(other, fcntl.LOCK_EX | fcntl.LOCK_NB)
                taken = True
            except BlockingIOError:
                taken = False
        assert not taken
        thread = threading.Thread(target=second, daemon=True)
        thread.start()
        time.sleep(0.3)
        assert not entered.is_set()
    thread.join(10.0)
    assert entered.is_set()


def test_a_kernel_called_under_the_lock_gives_its_result():
    import numpy as np

    from evtherm import simulate
    from evtherm.cycles import Cycle
    from modelsets import base_params

    t = np.arange(0.0, 30.0)
    cyc = Cycle(t, np.full(t.size, 10.0), name="c")
    compiled = simulate(cyc, base_params(), jit=True).timeseries["temperature_C"].to_numpy()
    plain = simulate(cyc, base_params(), jit=False).timeseries["temperature_C"].to_numpy()
    np.testing.assert_array_equal(compiled, plain)

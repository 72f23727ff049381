"""Each benchmark script imports cleanly (default run) and starts and finishes one tiny
iteration (``--smoke``, deep profile); no timing here.

The default run imports every script in-process without running it (``run_name`` is not
``"__main__"``), which catches a benchmark left behind by a refactoring (a module or name that
no longer exists) in milliseconds; ``EVTHERM_DEEP=1`` runs each in a subprocess with
``--smoke`` (about 50 s). The baselines (FastSim, PyBaMM) are skipped by the scripts when those
packages are not installed, as in the CI environment; docs/performance.md has the real runs.
"""

from __future__ import annotations

import runpy
import subprocess
import sys
from pathlib import Path

import pytest

BENCHMARKS = Path(__file__).resolve().parents[1] / "benchmarks"
SCRIPTS = [
    "bench_fastsim.py", "bench_pybamm.py", "bench_batch.py", "bench_import.py", "bench_sweep.py",
    "fastsim_consumption.py", "bench_public_batch.py",
]  # fmt: skip


@pytest.mark.parametrize("script", sorted(p.name for p in BENCHMARKS.glob("*.py")))
def test_benchmark_imports(script, monkeypatch):
    monkeypatch.setattr(sys, "path", [str(BENCHMARKS), *sys.path])  # restored afterwards
    namespace = runpy.run_path(str(BENCHMARKS / script), run_name="benchmark_import_check")
    if script in SCRIPTS:
        assert callable(namespace.get("main")), f"{script} has no main()"


@pytest.mark.deep
@pytest.mark.parametrize("script", SCRIPTS)
def test_benchmark_starts(script, cycles_dir):
    done = subprocess.run(
        [sys.executable, str(BENCHMARKS / script), "--smoke"],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert done.returncode == 0, done.stderr[-2000:]
    assert "machine:" in done.stdout

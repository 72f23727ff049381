"""Start-up: whole processes, as a new user runs them, against a FASTSim script in the same run.

Each line is the median of ``--repeats`` (>= 5) separate processes, wall time and CPU time
(user + system of the child; on a shared machine CPU time is the steadier number):

- ``import evtherm``;
- ``evtherm simulate --cycle udds --no-figures`` with a warm cache (what a user types);
- a Python script that imports fastsim 3.1 and runs its 2016 Leaf on UDDS (where installed);
- a fresh environment (an empty numba cache in a temporary ``NUMBA_CACHE_DIR``): the command
  line's first ``simulate``, the first ``simulate()`` from Python (the compiled loop) and the
  first ``simulate_batch`` (the lock-step batch kernel); and whether a compile over a second
  prints its one line on a terminal (the child's stderr on a pseudo-terminal).

Ratios are against the FASTSim script's median. Run:
``python benchmarks/bench_start.py [--smoke] [--repeats N]``.
"""

from __future__ import annotations

import os
import pty
import resource
import select
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _common import CYCLES_DIR, LEAF_YAML, REPO, machine_line, smoke_flag  # noqa: E402

PYTHON = sys.executable
SRC = str(REPO / "src")

FASTSIM_SCRIPT = f"""
import fastsim as fsim
veh = fsim.Vehicle.from_file({str(LEAF_YAML)!r})
cyc = fsim.Cycle.from_file({str(CYCLES_DIR / "udds.csv")!r})
sd = fsim.SimDrive(veh, cyc)
sd.run()
"""
FIRST_SIMULATE = """
from evtherm import simulate
simulate("udds").summary
"""
FIRST_BATCH = """
from evtherm import simulate_batch
simulate_batch(["udds"], ["nissan-leaf-2013"]).summary
"""
# the compiled kernels themselves, which the default calls above reach only after their first
# 20,000 plain steps (engine.compile.AUTO_PLAIN_MAX_STEPS): what a long first run costs
FIRST_SIMULATE_COMPILED = """
from evtherm import simulate
simulate("udds", jit=True).summary
"""
FIRST_BATCH_COMPILED = """
from evtherm import simulate_batch
simulate_batch(["udds"], ["nissan-leaf-2013"] * 64, jit=True).summary
"""
# 1024 runs (1.4 M vehicle-steps): run after run on the cores (below
# batch.AUTO_LOOP_MAX_STEPS, session 5; it compiled the lock-step kernel before)
FIRST_LARGE_BATCH = """
from evtherm import simulate_batch
simulate_batch(["udds"], ["nissan-leaf-2013"] * 1024, jit=True).summary
"""


def _env(extra: dict | None = None) -> dict:
    env = dict(os.environ)
    # bytecode as an installed package has it (pip compiles it on install): with
    # PYTHONDONTWRITEBYTECODE set, a module edited since its last .pyc is compiled from source
    # in every process (5-20 ms for the engine's step module)
    env.pop("PYTHONDONTWRITEBYTECODE", None)
    env["PYTHONPATH"] = SRC + os.pathsep + env.get("PYTHONPATH", "")
    env["EVTHERM_CYCLES_DIR"] = str(CYCLES_DIR)
    env.update(extra or {})
    return env


def run_once(argv: list[str], env: dict, cwd: str) -> tuple[float, float]:
    """Wall and CPU time [s] of one child process (which must succeed)."""
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    start = time.perf_counter()
    done = subprocess.run(argv, env=env, cwd=cwd, capture_output=True, text=True)
    wall = time.perf_counter() - start
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    if done.returncode != 0:
        raise RuntimeError(f"{' '.join(argv)} failed:\n{done.stderr[-2000:]}")
    cpu = (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)
    return wall, cpu


def medians(argv, repeats: int, *, env=None, fresh_cache: bool = False, warmup: int = 1):
    """Median wall and CPU time over ``repeats`` processes (a new empty cache each when
    ``fresh_cache``)."""
    walls, cpus = [], []
    with tempfile.TemporaryDirectory() as work:
        for k in range(warmup + repeats):
            extra = {}
            if fresh_cache:
                extra["NUMBA_CACHE_DIR"] = tempfile.mkdtemp(dir=work)
            out = Path(work) / f"out{k}"
            args = [a.replace("{out}", str(out)) for a in argv]
            wall, cpu = run_once(args, _env({**(env or {}), **extra}), work)
            if k >= warmup:
                walls.append(wall)
                cpus.append(cpu)
    return statistics.median(walls), statistics.median(cpus)


def compile_notice(code: str) -> tuple[float, str]:
    """Run ``code`` in a fresh cache with stderr on a pseudo-terminal: (wall s, stderr text)."""
    with tempfile.TemporaryDirectory() as cache:
        master, slave = pty.openpty()
        start = time.perf_counter()
        proc = subprocess.Popen(
            [PYTHON, "-c", code], env=_env({"NUMBA_CACHE_DIR": cache}), stdout=subprocess.DEVNULL,
            stderr=slave,
        )  # fmt: skip
        os.close(slave)
        chunks = []
        while True:
            ready, _, _ = select.select([master], [], [], 0.2)
            if ready:
                try:
                    data = os.read(master, 4096)
                except OSError:
                    data = b""
                if not data and proc.poll() is not None:
                    break
                chunks.append(data)
            elif proc.poll() is not None:
                break
        proc.wait()
        os.close(master)
        return time.perf_counter() - start, b"".join(chunks).decode(errors="replace").strip()


def line(label: str, wall: float, cpu: float, base: float | None, target: str = "") -> None:
    ratio = f"  {wall / base:5.2f}x FASTSim script" if base else ""
    print(f"  {label:48s} {wall:7.3f} s wall  {cpu:6.3f} s cpu{ratio}  {target}")


def main() -> int:
    smoke = smoke_flag()
    repeats = 1 if smoke else 7
    if "--repeats" in sys.argv:
        repeats = max(1, int(sys.argv[sys.argv.index("--repeats") + 1]))
    fresh_repeats = 1 if smoke else max(5, repeats // 2 + 2)
    print(machine_line())
    print(f"medians of {repeats} processes (fresh environment: {fresh_repeats})")

    base = None
    try:
        import fastsim  # noqa: F401

        have_fastsim = LEAF_YAML.is_file() and (CYCLES_DIR / "udds.csv").is_file()
    except ImportError:
        have_fastsim = False
    if have_fastsim:
        base, base_cpu = medians([PYTHON, "-c", FASTSIM_SCRIPT], repeats)
        line("FASTSim 3.1 script: Leaf on UDDS", base, base_cpu, None)
    else:
        print("  fastsim not installed (pip install '.[bench]'): no baseline")

    wall, cpu = medians([PYTHON, "-c", "import evtherm"], repeats)
    line("python -c 'import evtherm'", wall, cpu, None, "(target <= 0.020 s beyond python)")
    bare, bare_cpu = medians([PYTHON, "-c", "pass"], repeats)
    line("python -c 'pass' (the interpreter alone)", bare, bare_cpu, None)
    cli = [PYTHON, "-m", "evtherm", "simulate", "--cycle", "udds", "--no-figures", "--out", "{out}"]
    wall, cpu = medians(cli, repeats)
    line("evtherm simulate --cycle udds --no-figures", wall, cpu, base, "(target <= 0.35 s, 0.4x)")

    print("  fresh environment (empty numba cache):")
    wall, cpu = medians(cli, fresh_repeats, fresh_cache=True, warmup=0)
    line("  evtherm simulate --cycle udds (first run)", wall, cpu, base, "(target <= 3 s)")
    wall, cpu = medians([PYTHON, "-c", FIRST_SIMULATE], fresh_repeats, fresh_cache=True, warmup=0)
    line("  simulate() from Python (first, default jit)", wall, cpu, base, "(target <= 3 s)")
    wall, cpu = medians([PYTHON, "-c", FIRST_BATCH], fresh_repeats, fresh_cache=True, warmup=0)
    line("  simulate_batch() (first, default jit)", wall, cpu, base, "(target <= 5 s)")
    print("  fresh environment, the compiled kernels (a first run past the plain budget):")
    wall, cpu = medians(
        [PYTHON, "-c", FIRST_SIMULATE_COMPILED], fresh_repeats, fresh_cache=True, warmup=0
    )
    line("  simulate(jit=True) (compiles the loop)", wall, cpu, base)
    wall, cpu = medians(
        [PYTHON, "-c", FIRST_BATCH_COMPILED], fresh_repeats, fresh_cache=True, warmup=0
    )
    line("  simulate_batch(64 runs, jit=True) (run after run)", wall, cpu, base)
    wall, cpu = medians([PYTHON, "-c", FIRST_LARGE_BATCH], 1, fresh_cache=True, warmup=0)
    line("  simulate_batch(1024 runs, jit=True) (run after run)", wall, cpu, base, "(1 process)")
    if not smoke:
        wall, notice = compile_notice(FIRST_LARGE_BATCH)
        shown = notice.splitlines()[0] if notice else "(nothing printed)"
        print(f"  on a terminal, first simulate_batch ({wall:.1f} s): {shown}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

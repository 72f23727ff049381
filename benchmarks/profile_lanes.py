"""Where the lock-step batch kernel spends its time, instruction by instruction (run by hand).

numba's compiled code has no symbols that ``perf`` can read, and a kernel loaded from numba's
disk cache keeps neither its LLVM module nor its object code, so ``perf report`` shows it as
one ``[JIT]`` blob and ``inspect_asm`` has nothing to show. This script works around both:

1. ``run``: runs ``simulate_batch``'s lock-step kernel on 4096 sets of the default preset on
   UDDS at -5 C (``--case all``: every issue-11 term on, ``bench_responses.py``'s set;
   ``--case cabin``: the cabin and its paths on, ``bench_cabin.py``'s), after one call that
   loads or compiles it; then copies every anonymous executable mapping of the process (where
   the JIT code lives, ``/proc/self/maps``) to ``DIR/region-ADDRESS.bin`` and runs the kernel
   ``--calls`` more times. Run it under ``perf record``.
2. ``annotate``: disassembles the saved regions (``objdump``) and counts ``perf script``'s
   sampled instruction addresses per instruction and per 256-byte window; prints the hottest
   windows, the samples by opcode, and writes ``DIR/annotated.txt`` (count, address,
   instruction). A sample lands a few instructions after the one that held the pipeline
   (skid): a long-latency divide or square root shows up on the instruction after it.

Usage::

    PYTHONPATH=src perf record -F 4000 -o /tmp/lanes.data \\
        python benchmarks/profile_lanes.py run --dir /tmp/lanes [--case all|cabin] [--calls 40]
    python benchmarks/profile_lanes.py annotate --dir /tmp/lanes --perf-data /tmp/lanes.data

Needs ``perf`` and ``objdump`` (binutils); on a virtual machine without hardware counters
``perf record`` samples the CPU clock, which is what this reads.
"""

from __future__ import annotations

import argparse
import collections
import ctypes
import re
import subprocess
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))


def run(folder: Path, case: str, calls: int) -> int:
    from _common import CABIN_ON, CYCLES_DIR
    from bench_public_batch import distinct_sets
    from bench_responses import ALL_ON

    from evtherm import load_params
    from evtherm.batch import _run, pack_drives, pack_params
    from evtherm.cycles import read_cycle_file

    udds = read_cycle_file(CYCLES_DIR / "udds.csv")
    values = ALL_ON if case == "all" else CABIN_ON
    sets = distinct_sets(load_params("nissan-leaf-2013").with_values(values), 4096)
    packed, drives = pack_params(sets), pack_drives([udds])

    def batch():
        return _run(packed, drives, ambient_C=-5.0, threads=2, layout="lanes")

    batch()  # load or compile the kernel: its code is mapped from here on
    folder.mkdir(parents=True, exist_ok=True)
    saved = 0
    for line in Path("/proc/self/maps").read_text().splitlines():
        fields = line.split()
        if "x" in fields[1] and len(fields) < 6:  # executable, no file behind it
            start, end = (int(x, 16) for x in fields[0].split("-"))
            (folder / f"region-{start:x}.bin").write_bytes(ctypes.string_at(start, end - start))
            saved += end - start
    t = time.perf_counter()
    for _ in range(calls):
        batch()
    per_call = (time.perf_counter() - t) / calls
    print(
        f"saved {saved} bytes of JIT code in {folder}; {calls} calls, {per_call * 1e3:.1f} ms each"
    )
    return 0


def annotate(folder: Path, perf_data: Path, top: int) -> int:
    regions = sorted(folder.glob("region-*.bin"))
    if not regions:
        print(f"error: no region-*.bin in {folder}: run the 'run' step first", file=sys.stderr)
        return 2
    script = subprocess.run(
        ["perf", "script", "-i", str(perf_data), "-F", "ip"],
        capture_output=True, text=True, check=True,
    )  # fmt: skip
    samples = collections.Counter(int(x, 16) for x in script.stdout.split())
    instructions = []
    for path in regions:
        start = int(path.stem.split("-")[1], 16)
        listing = subprocess.run(
            ["objdump", "-D", "-b", "binary", "-m", "i386:x86-64", f"--adjust-vma={start:#x}",
             str(path)],
            capture_output=True, text=True, check=True,
        ).stdout  # fmt: skip
        for line in listing.splitlines():
            m = re.match(r"\s*([0-9a-f]+):\s+(?:[0-9a-f]{2} )+\s*(.+)", line)
            if m:
                instructions.append((int(m.group(1), 16), m.group(2).strip()))
    counts = [(samples.get(a, 0), a, text) for a, text in instructions]
    in_jit = sum(c for c, _, _ in counts)
    print(f"{sum(samples.values())} samples, {in_jit} in the saved JIT code")
    if in_jit == 0:
        return 1
    windows = collections.Counter()
    opcodes = collections.Counter()
    for c, a, text in counts:
        windows[a >> 8] += c
        opcodes[text.split()[0]] += c
    print("hottest 256-byte windows (address: share of the JIT samples):")
    for w, c in windows.most_common(top):
        print(f"  {w << 8:#x}: {100 * c / in_jit:5.1f} %")
    print("by opcode: " + ", ".join(f"{op} {100 * c / in_jit:.1f} %"
                                    for op, c in opcodes.most_common(top)))  # fmt: skip
    out = folder / "annotated.txt"
    out.write_text("\n".join(f"{c:6d} {a:#x} {text}" for c, a, text in counts) + "\n")
    print(f"per instruction: {out}")
    return 0


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    sub = parser.add_subparsers(dest="step", required=True)
    r = sub.add_parser("run")
    r.add_argument("--dir", type=Path, required=True)
    r.add_argument("--case", choices=("all", "cabin"), default="all")
    r.add_argument("--calls", type=int, default=40)
    a = sub.add_parser("annotate")
    a.add_argument("--dir", type=Path, required=True)
    a.add_argument("--perf-data", type=Path, required=True)
    a.add_argument("--top", type=int, default=12)
    args = parser.parse_args(argv)
    if args.step == "run":
        return run(args.dir, args.case, args.calls)
    return annotate(args.dir, args.perf_data, args.top)


if __name__ == "__main__":
    raise SystemExit(main())

"""``evtherm sweep``: a fleet sweep from a spec file into a Parquet dataset (:mod:`evtherm.sweeps`).

``register`` adds the parser and returns ``{command: function(args) -> exit code}``. The spec
is checked completely before any run: a bad one exits 2 with a one-line message naming the key.
A progress bar is shown on a terminal only. Ctrl-C or SIGTERM stops the sweep with exit 130;
the chunks written so far are whole and ``--resume`` continues from them.
"""

from __future__ import annotations

import signal
import sys
from collections.abc import Callable

from .common import EXIT_INTERRUPTED, EXIT_OK


def register(subparsers) -> dict[str, Callable]:
    """Add ``sweep`` to the ``evtherm`` parser."""
    sw = subparsers.add_parser(
        "sweep",
        help="run a fleet sweep (vehicles x drives x ambients x parameter draws) into Parquet",
        description="Expand SPEC.toml ([sweep]: presets/params, cycles, ambient_C, t0_C, "
        "soc0_pct, any parameter key as a list, [sweep.draws], [sweep.outputs]) into runs, run "
        "them in chunks on a Dask cluster and write one Parquet file per chunk into --out. "
        "See docs/sweeps.md.",
    )
    sw.add_argument("spec", metavar="SPEC.toml", help="the sweep spec")
    sw.add_argument("--out", required=True, metavar="DIR", help="dataset folder to write")
    sw.add_argument(
        "--scheduler", metavar="ADDRESS",
        help="a running Dask scheduler (tcp://host:8786); default: a local cluster",
    )  # fmt: skip
    sw.add_argument(
        "--workers", type=int, metavar="N",
        help="workers of the local cluster (default: the cores available)",
    )  # fmt: skip
    sw.add_argument(
        "--resume", action="store_true",
        help="continue the sweep in --out: chunks already written and verified are skipped",
    )  # fmt: skip
    sw.add_argument(
        "--force", action="store_true", help="replace a sweep already in --out (start over)"
    )
    sw.add_argument(
        "--yes", action="store_true", help="run a sweep larger than the limit (sweep.max_runs)"
    )
    sw.add_argument("--max-runs", type=int, metavar="N", help="the limit (default 10,000,000)")
    sw.add_argument(
        "--chunk-size",
        type=int,
        metavar="N",
        help="runs per chunk and file (default: runs/32, within 100 to 10,000)",
    )
    sw.add_argument("--cycles-dir", help="folder of standard cycle CSVs (or $EVTHERM_CYCLES_DIR)")
    sw.add_argument("-q", "--quiet", action="store_true", help="print nothing but errors")
    return {"sweep": cmd_sweep}


def _interrupt(signum, frame):  # SIGTERM: stop like Ctrl-C, so the cluster is shut down
    raise KeyboardInterrupt


def cmd_sweep(args) -> int:
    from ..sweeps import load_sweep
    from ..sweeps.run import execute

    plan = load_sweep(
        args.spec, cycles_dir=args.cycles_dir, chunk_size=args.chunk_size,
        max_runs=args.max_runs, yes=args.yes,
    )  # fmt: skip
    if not args.quiet:
        shape = " x ".join(str(n) for n in plan.shape)
        print(f"sweep: {plan.n_runs:,} runs ({shape}) in {plan.n_chunks:,} chunk(s)")
    previous = signal.signal(signal.SIGTERM, _interrupt)
    try:
        result = execute(
            plan, args.out, scheduler=args.scheduler, workers=args.workers,
            resume=args.resume, force=args.force,
            progress=not args.quiet and sys.stderr.isatty(),
        )  # fmt: skip
    except KeyboardInterrupt:
        print(
            f"evtherm sweep: interrupted; the chunks written to {args.out}/ are whole: continue "
            "with --resume",
            file=sys.stderr,
        )
        return EXIT_INTERRUPTED
    finally:
        signal.signal(signal.SIGTERM, previous)
    if not args.quiet:
        skipped = f" ({result.chunks_skipped:,} already done)" if result.chunks_skipped else ""
        print(
            f"wrote {result.runs_run:,} runs in {result.chunks_run:,} chunk file(s){skipped} to "
            f"{result.out}/ in {result.seconds:.1f} s on {result.workers} worker(s); read it "
            f"with pandas.read_parquet({str(result.out)!r})"
        )
    return EXIT_OK

"""What every command shares: exit codes, the parser class, parameter options, output folders.

Exit codes: 0 success; 1 a check that failed (``evtherm check`` on a set that is not physical);
2 bad input or usage (a one-line message, no traceback); 3 numerical failure (a run ended with
the status ``numerical_failure``: values not finite or not physical; the sound rows before are
written); 130 interrupted (Ctrl-C), 143 terminated (SIGTERM), 129 hung up (SIGHUP): one line,
no partial output is left.
"""

from __future__ import annotations

import argparse
import os
import signal
import sys
import threading
from collections.abc import Callable
from pathlib import Path

from .. import outputs
from ..errors import InputError
from ..fileio import json_safe

__all__ = [
    "DEFAULT_OUT", "EXIT_BAD_INPUT", "EXIT_CHECK_FAILED", "EXIT_INTERRUPTED",
    "EXIT_NUMERICAL_FAILURE", "EXIT_OK", "Parser", "add_loader_options", "add_params_options",
    "add_report_option", "install_signal_handlers", "interrupted_exit", "json_safe",
    "load_params_from_args", "marker", "one_line", "prepare_out", "run_exit", "version",
    "write_outputs", "write_timeseries",
]  # fmt: skip

EXIT_OK = 0
EXIT_CHECK_FAILED = 1
EXIT_BAD_INPUT = 2
EXIT_NUMERICAL_FAILURE = 3
EXIT_INTERRUPTED = 130
EXIT_TERMINATED = 143
EXIT_HANGUP = 129
DEFAULT_OUT = outputs.DEFAULT_OUT
#: With this environment variable set to 1, :func:`marker` lines go to stderr (tests only).
MARKERS_ENV = "EVTHERM_TEST_MARKERS"


def marker(name: str) -> None:
    """Print ``evtherm-marker: NAME`` on stderr when ``EVTHERM_TEST_MARKERS=1``, else nothing.

    The points, in order: ``main`` (the interrupt handler is in place, before the command's
    imports), ``computing`` (``simulate`` starts its run), ``writing`` (the staging folder
    exists and the first file is being written). Tests wait for a marker and then send the
    signal, instead of guessing from CPU time.
    """
    if os.environ.get(MARKERS_ENV) == "1":
        print(f"evtherm-marker: {name}", file=sys.stderr, flush=True)


class Parser(argparse.ArgumentParser):
    def error(self, message: str) -> None:  # usage errors: one line, exit 2
        self.exit(EXIT_BAD_INPUT, f"evtherm: error: {message} (see evtherm --help)\n")


def _add_params_options(p: argparse.ArgumentParser) -> None:
    group = p.add_mutually_exclusive_group()
    group.add_argument("--preset", help="a built-in parameter set (evtherm presets)")
    group.add_argument("--params", help="a TOML parameter file")
    p.add_argument(
        "--set", action="append", default=[], metavar="GROUP.KEY=VALUE",
        help="override one parameter (repeatable), e.g. --set battery.voltage_V=360",
    )  # fmt: skip


def add_params_options(p: argparse.ArgumentParser) -> None:
    """``--preset`` or ``--params``, and repeatable ``--set GROUP.KEY=VALUE``."""
    group = p.add_mutually_exclusive_group()
    group.add_argument("--preset", help="a built-in parameter set (evtherm presets)")
    group.add_argument("--params", help="a TOML parameter file")
    p.add_argument(
        "--set", action="append", default=[], metavar="GROUP.KEY=VALUE",
        help="override one parameter (repeatable), e.g. --set battery.voltage_V=360",
    )  # fmt: skip


def add_loader_options(p: argparse.ArgumentParser) -> None:
    """The measured-data options every command that reads drive files takes."""
    p.add_argument("data", nargs="+", metavar="DATA", help="measured data files (one drive each)")
    p.add_argument(
        "--format", help="force a data format (bmw-i3-tum, bev-dyno, anl-d3, evtherm-csv, csv-map)"
    )
    p.add_argument("--column-map", help="TOML column map for generic CSV files")
    p.add_argument("--resample", type=float, metavar="HZ", help="resample by averaging [Hz]")
    p.add_argument(
        "-q", "--quiet", action="store_true", help="no progress or summary on the terminal"
    )


def version() -> str:
    from .. import __version__

    return f"evtherm {__version__}"


def add_report_option(p: argparse.ArgumentParser) -> None:
    """``--report``: also write the self-contained interactive ``report.html``."""
    p.add_argument(
        "--report", action="store_true",
        help="also write report.html: interactive plots, summary, warnings and the parameter "
        "set with its sources (opens offline in a browser)",
    )  # fmt: skip


def write_timeseries(data, path: Path, fmt: str = "csv") -> None:
    """A time series as CSV (10 significant digits) or Parquet.

    ``data`` is a DataFrame or a :class:`evtherm.Result`; a Result's CSV is written from its
    arrays, without importing pandas.
    """
    from ..fileio import write_columns_csv

    arrays = getattr(data, "arrays", None)
    if arrays is not None and fmt != "parquet":
        write_columns_csv(path, arrays)  # no DataFrame: pandas stays unimported
        return
    frame = data.timeseries if arrays is not None else data
    if fmt == "parquet":
        frame.to_parquet(path, index=False)
    else:
        frame.to_csv(path, index=False, float_format="%.10g")


def load_params_from_args(args):
    from ..params import load_params, parse_set

    vehicle = getattr(args, "vehicle", None)
    if vehicle and (args.params or args.preset):
        raise InputError("--vehicle is a parameter set too: give it or --preset/--params")
    params = load_params(args.params or args.preset or vehicle)
    overrides = dict(parse_set(item) for item in args.set)
    if overrides:
        params = params.with_values(overrides, source="command line --set")
    return params


def prepare_out(
    out: str | None, force: bool, names: list[str], *, lock_name: str | None = None
) -> Path:
    """Claim the output folder before running (:func:`evtherm.outputs.claim`): never overwrite
    a user's files unless --force, never two runs into one target. ``lock_name``: the command
    writes files named ``names`` into a shared folder (``fit --out dir/params.toml``)."""
    return outputs.claim(out, force, names, lock_name=lock_name).folder


def write_outputs(out: Path, writers: dict[str, Callable[[Path], None]]) -> None:
    """Write every file into the claim's staging folder, then publish them together."""
    for c in outputs._CLAIMS:
        if c.folder == Path(out) and not c.published:
            claim = c
            break
    else:
        claim = outputs.claim(str(out), True, list(writers))
    claim.stage()
    marker("writing")  # the staging folder exists (docs/testing.md, "Interrupt tests")
    claim.write(writers)


class Terminated(KeyboardInterrupt):
    """SIGTERM or SIGHUP, raised like Ctrl-C's KeyboardInterrupt so that the same clean-up runs."""

    def __init__(self, signum: int) -> None:
        super().__init__(signum)
        self.signum = signum


#: The signals that asked this run to stop (kept after the handler's exception: see
#: :func:`raise_if_requested`).
_REQUESTED: list[int] = []
#: The signals the command line handles: Ctrl-C (SIGINT), SIGTERM, SIGHUP.
HANDLED = tuple(getattr(signal, n) for n in ("SIGINT", "SIGTERM", "SIGHUP") if hasattr(signal, n))


def _on_signal(signum, frame) -> None:
    if outputs.any_published():
        return  # the results are complete and in place: finish normally
    _REQUESTED.append(signum)
    raise Terminated(signum)


def raise_if_requested() -> None:
    """Raise the stop request again if one arrived and its exception was lost.

    A handler that raises runs between any two bytecodes of the main thread, also inside a
    ``__del__``, a garbage-collector or a ctypes callback (llvmlite runs many while numba
    compiles a kernel), where Python prints "Exception ignored" and goes on: the run would
    finish and publish as if no signal had come (seen: a SIGHUP during a cold compile).
    :mod:`evtherm.outputs` calls this before its commit point
    (:data:`evtherm.outputs.BEFORE_COMMIT`) and :func:`evtherm.cli.main` after the command.
    """
    if _REQUESTED and not outputs.any_published():
        raise Terminated(_REQUESTED[0])


def install_signal_handlers() -> dict:
    """Ctrl-C, SIGTERM and SIGHUP end a run with a message and clean-up: exit 130 / 143 / 129.

    Called first in :func:`evtherm.cli.main`, before the command's modules load. A signal that
    the parent set to be ignored stays ignored (``nohup``; Python leaves an ignored SIGINT alone
    in the same way). Returns the previous handlers (for :func:`restore_signal_handlers`;
    ``main`` called in a process that goes on, such as a test, leaves it as it was)."""
    previous = {}
    _REQUESTED.clear()
    if threading.current_thread() is not threading.main_thread():
        return previous  # signal handlers can only be set in the main thread
    for signum in HANDLED:
        if signal.getsignal(signum) is signal.SIG_IGN:
            continue
        previous[signum] = signal.signal(signum, _on_signal)
    if raise_if_requested not in outputs.BEFORE_COMMIT:
        outputs.BEFORE_COMMIT.append(raise_if_requested)
    return previous


def restore_signal_handlers(previous: dict) -> None:
    for signum, handler in previous.items():
        signal.signal(signum, handler)
    if raise_if_requested in outputs.BEFORE_COMMIT:
        outputs.BEFORE_COMMIT.remove(raise_if_requested)


def interrupted_exit(exc: KeyboardInterrupt) -> int:
    """The message and exit code of an interrupted run: 130 (SIGINT), 143 (SIGTERM), 129
    (SIGHUP); nothing of the run is left on disk."""
    signum = getattr(exc, "signum", signal.SIGINT)
    if signum == signal.SIGINT:
        print("evtherm: interrupted; no partial output was kept", file=sys.stderr)
        return EXIT_INTERRUPTED
    what = {getattr(signal, "SIGHUP", -1): "hung up"}.get(signum, "terminated")
    print(
        f"evtherm: {what} ({signal.Signals(signum).name}); no partial output was kept",
        file=sys.stderr,
    )
    return 128 + int(signum)


#: Longest error line the command line prints (longer messages are cut, with a mark).
MAX_MESSAGE_CHARS = 200


def one_line(exc: BaseException) -> str:
    """An exception as one line of at most :data:`MAX_MESSAGE_CHARS` characters (an OSError
    with its file name)."""
    if isinstance(exc, OSError) and exc.filename is not None:
        text = f"{exc.filename}: {exc.strerror or exc}"
    else:
        text = str(exc)
    return " ".join(text.split())


def run_exit(command: str, warnings: list[str]) -> int:
    """0, or :data:`EXIT_NUMERICAL_FAILURE` with a line on stderr when a run ended with the
    status ``numerical_failure`` (its sound rows were written)."""
    from ..guards import WARN_NUMERICAL

    failed = [w for w in warnings if WARN_NUMERICAL in w]
    if not failed:
        return EXIT_OK
    print(f"evtherm {command}: error: {failed[0]}", file=sys.stderr)
    return EXIT_NUMERICAL_FAILURE

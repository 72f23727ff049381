"""The ``evtherm`` command line: a thin shell over the Python API.

One module per command family (:mod:`.run`: simulate, check, presets, cycles; :mod:`.voltage`:
fit-voltage; :mod:`.identify`: fit, validate; :mod:`.studies`: charge, study; :mod:`.sweep`:
sweep), each with
``register(subparsers) -> {command: function(args) -> exit code}``; shared helpers in
:mod:`.common`. Exit codes: 0 ok, 1 failed check, 2 bad input or usage, 3 numerical failure,
130 interrupted (SIGINT), 143 terminated (SIGTERM), 129 hung up (SIGHUP).

Importing this package is light (the command modules load in :func:`build_parser`, inside
:func:`main`'s handler), so that a Ctrl-C during start-up still exits 130 with one line.
"""

from __future__ import annotations

import sys
import warnings

from ..errors import EvthermError, NumericalError
from ..outputs import release_all
from .common import (
    EXIT_BAD_INPUT,
    EXIT_HANGUP,
    EXIT_INTERRUPTED,
    EXIT_NUMERICAL_FAILURE,
    EXIT_TERMINATED,
    Parser,
    install_signal_handlers,
    interrupted_exit,
    marker,
    one_line,
    raise_if_requested,
    restore_signal_handlers,
    version,
)  # fmt: skip

#: The command modules, in the order of ``evtherm --help`` (imported by :func:`build_parser`).
COMMAND_MODULES = ("run", "voltage", "identify", "studies", "sweep")
INTERRUPTED_MESSAGE = "evtherm: interrupted; no partial output was kept"

#: ``{command: function(args) -> exit code}``, filled by :func:`build_parser`.
COMMANDS: dict = {}


def build_parser() -> Parser:
    """The parser of every command (and :data:`COMMANDS`, their functions)."""
    parser = Parser(
        prog="evtherm",
        description="Electrothermal simulation of an EV battery under driving conditions "
        "(ENCIT 2022-0077): temperature, SOC, energy and range from a drive.",
        epilog="Exit codes: 0 ok, 1 failed check, 2 bad input or usage, 3 numerical failure, "
        "130/143/129 interrupted by SIGINT/SIGTERM/SIGHUP.",
    )
    parser.add_argument("--version", action="version", version=version())
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", parser_class=Parser)
    from importlib import import_module

    for module_name in COMMAND_MODULES:
        module = import_module(f"{__name__}.{module_name}")
        for name, function in module.register(sub).items():
            COMMANDS.setdefault(name, function)  # a function put in by hand (a test) stays
    for command in sub.choices.values():
        _add_verbosity_options(command)
    return parser


def _add_verbosity_options(p) -> None:
    """``-q/--quiet`` and ``-v/--verbose`` on every command (a command may define its own
    ``-q/--quiet``)."""
    if "--quiet" not in p._option_string_actions:
        p.add_argument(
            "-q", "--quiet", action="store_true",
            help="errors only: no progress, summary or warnings",
        )  # fmt: skip

    p.add_argument(
        "-v", "--verbose", action="count", default=0,
        help="more detail on stderr: what the library logs (repeat for debug)",
    )  # fmt: skip


def _run(args) -> int:
    """Run the command with logging, progress bars and warnings set up for a terminal."""
    from .. import progress

    quiet = bool(getattr(args, "quiet", False))
    progress.configure_logging(-1 if quiet else int(getattr(args, "verbose", 0)))
    progress.enable(sys.stderr.isatty() and not quiet)

    def one_line(message, category, filename, lineno, file=None, line=None):
        if not quiet:
            print(f"evtherm {args.command}: warning: {message}", file=sys.stderr)

    with warnings.catch_warnings():
        warnings.showwarning = one_line  # never Python's "file:line: Category" with source
        # numpy's overflow warnings would add lines to a one-line error: a run whose numbers
        # blow up is reported by the finite-and-physical guard (numerical_failure, exit 3)
        warnings.filterwarnings("ignore", category=RuntimeWarning, module=r"(numpy|evtherm)\.")
        try:
            return COMMANDS[args.command](args)
        finally:
            progress.enable(False)
            progress.reset_logging()


def main(argv: list[str] | None = None) -> int:
    command = None
    previous_handlers: dict = {}
    try:
        # first: a signal during the command's imports must end the run as well as one later
        previous_handlers = install_signal_handlers()
        marker("main")
        parser = build_parser()
        args = parser.parse_args(argv)
        command = args.command
        if command is None:
            parser.print_help()
            return EXIT_BAD_INPUT
        code = _run(args)
        if code not in (EXIT_INTERRUPTED, EXIT_TERMINATED, EXIT_HANGUP):  # not handled (sweep)
            raise_if_requested()  # a stop request whose exception was lost (see there)
        return code
    except NumericalError as exc:
        print(f"{_prefix(command)}: error: {one_line(exc)}", file=sys.stderr)
        return EXIT_NUMERICAL_FAILURE
    except EvthermError as exc:
        print(f"{_prefix(command)}: error: {one_line(exc)}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except MemoryError:
        print(
            f"{_prefix(command)}: error: not enough memory for this run; use a shorter "
            "drive, a larger --dt or fewer files",
            file=sys.stderr,
        )
        return EXIT_BAD_INPUT
    except KeyboardInterrupt as exc:  # SIGINT, and SIGTERM / SIGHUP (Terminated)
        return interrupted_exit(exc)
    except OSError as exc:
        if command is None:
            raise
        print(f"{_prefix(command)}: error: {one_line(exc)}", file=sys.stderr)
        return EXIT_BAD_INPUT
    finally:
        release_all()
        restore_signal_handlers(previous_handlers)


def _prefix(command: str | None) -> str:
    return f"evtherm {command}" if command else "evtherm"


def run_module() -> None:
    """What ``python -m evtherm`` and ``python -m evtherm.cli`` do: ``sys.exit(main())``.

    After a handled Ctrl-C it leaves through :func:`os._exit` (streams flushed): CPython 3.11
    keeps a flag "unhandled KeyboardInterrupt" once an interrupt lands inside C code that ran
    Python source (during imports), and ``python -m`` then kills itself with SIGINT at exit
    (-2) although :func:`main` handled the interrupt and returned 130.
    """
    try:
        code = main()
    except KeyboardInterrupt:  # between main's return and here
        print(INTERRUPTED_MESSAGE, file=sys.stderr)
        code = EXIT_INTERRUPTED
    if code in (EXIT_INTERRUPTED, EXIT_TERMINATED, EXIT_HANGUP):
        import os

        for stream in (sys.stdout, sys.stderr):
            try:
                stream.flush()
            except (OSError, ValueError):
                pass
        os._exit(code)
    sys.exit(code)


#: The console script (``evtherm``, pyproject ``[project.scripts]``) is the same entry point.
entry = run_module

"""One registry and one on-disk cache for every compiled kernel of evtherm.

:func:`kernel` returns a kernel by name, compiled with numba on first use (only that kernel
and what it calls) and kept in numba's on-disk cache (``__pycache__``) so that later
processes load the machine code instead of compiling it. Without numba, or with ``jit=False``,
it returns the same function as plain Python.

How it is put together: the step functions of :mod:`.step` are compiled with ``njit`` and
called by the kernels (LLVM inlines them where it pays), except in the lock-step lanes, which
take them with ``inline="always"`` (their loop over lanes vectorises only through inlined
code; :data:`INLINE_MODULES`); each kernel module's own helpers with ``njit``. The compiled
versions see each other through a copy of the module's namespace, so the plain-Python functions
of the modules stay plain. numba's cache only watches the file a kernel is defined in, so the
cache key also holds a hash of the engine's sources: editing :mod:`.step` or :mod:`.layout`
recompiles every kernel instead of loading stale machine code.

A compile that takes longer than a second prints one line on stderr when it is a terminal.
"""

from __future__ import annotations

import contextlib
import hashlib
import sys
import threading
import time
import types
from importlib import import_module
from pathlib import Path
from typing import Any

#: name -> (module, function, parallel)
REGISTRY: dict[str, tuple[str, str, bool]] = {
    "run": ("evtherm.engine.loop", "run", False),
    # simulate()'s on a drive without channels, in fewer arguments
    "run_plain": ("evtherm.engine.loop", "run_plain", False),
    "runs": ("evtherm.engine.loop", "runs_kernel", True),
    # the lock-step batch: one kernel per version of the step, see lanes_kernel() below
    "lanes": ("evtherm.engine.lanes", "lanes_version", True),
    "online": ("evtherm.engine.online", "online_step", False),
    # one run of a batch (the per-run kernel's body), called from Python run after run: a
    # small batch in an environment whose batch kernels are not compiled yet
    "batch_run": ("evtherm.engine.loop", "batch_run", False),
    "identify_temperature": ("evtherm.identify.thermal", "temperature_kernel", False),
    # simulate()'s passes over a run's arrays (engine.arrays): the motion rows before the
    # loop, the bound its outputs are checked by after it
    "motion": ("evtherm.engine.arrays", "motion_rows", False),
    "magnitude": ("evtherm.engine.arrays", "magnitude", False),
    "flag_spans": ("evtherm.engine.arrays", "flag_spans", False),
    "all_zero": ("evtherm.engine.arrays", "all_zero", False),
}
#: Kernels whose plain version is another function of their module (a NumPy one: a Python
#: loop over every entry would cost more than it saves).
PLAIN: dict[str, str] = {
    "motion": "motion_rows_numpy",
    "magnitude": "magnitude_numpy",
    "flag_spans": "flag_spans_numpy",
    "all_zero": "all_zero_numpy",
}
#: fastmath flags of a kernel (none for the physics: its arithmetic is IEEE, bit for bit).
FASTMATH: dict[str, set[str]] = {"magnitude": {"reassoc"}, "all_zero": {"reassoc"}}
#: The functions of a kernel module that its kernels call (compiled with them, not inlined).
HELPERS: dict[str, tuple[str, ...]] = {
    # (magnitude: engine.arrays', run_plain's check, compiled with its FASTMATH flags)
    "evtherm.engine.loop": ("run", "run_plain", "batch_run", "magnitude"),
    "evtherm.engine.lanes": (
        "lanes_step",
        "load_segment",
        "same_input",
        "load_ambient",
        "flush_rows",
        "copy_steps",
        "lanes_block",
    ),
    "evtherm.engine.online": ("_advance_state", "_row_into"),
    "evtherm.identify.thermal": ("_dphi",),
    "evtherm.engine.arrays": (),
}
#: What a kernel is called for, in the line printed during a long compile.
PURPOSE = {
    "run": "simulation",
    "run_plain": "simulation",
    "runs": "batch (per run)",
    "lanes": "batch",
    "online": "online step",
    "batch_run": "simulation",
    "identify_temperature": "identification",
    "motion": "simulation",
    "magnitude": "simulation",
    "flag_spans": "simulation",
    "all_zero": "simulation",
}
#: A first call longer than this [s] prints one line on a terminal.
NOTICE_AFTER_S = 1.0

_ready: dict[tuple[str, bool], Any] = {}
#: (name, version as given) -> the kernel :func:`kernel` returns for a compiled choice, once
#: it has run (its first call done)
_loaded: dict[tuple, Any] = {}
_namespaces: dict[str, dict] = {}
_kernels: dict[str, Any] = {}
_state: dict[str, Any] = {}


#: Kernels whose plain-Python version runs on lists of floats (the arguments are converted,
#: the outputs named here copied back): NumPy scalars in a Python loop are several times
#: slower than floats.
ON_LISTS: dict[str, tuple[str, ...]] = {
    "run": ("out", "summary", "c"),
    "run_plain": ("out", "summary", "c"),
}
#: With ``jit="auto"`` (the default of :func:`evtherm.simulate` and
#: :func:`evtherm.simulate_batch`), a process that has not loaded numba runs its first steps as
#: plain Python, up to this many in all (the runs of every kernel counted together): importing
#: numba and loading the cached machine code costs about as much as this many plain steps, and
#: compiling it in a fresh environment far more (measured: benchmarks/bench_start.py,
#: docs/performance.md). Past the budget, or for a longer run, the compiled kernel is used.
AUTO_PLAIN_MAX_STEPS = 20_000


def lanes_kernel(version: tuple[bool, ...], jit: bool = True):
    """The lock-step batch kernel in one version ``(lean, resistive, table, history, cabin,
    no_btms)`` of the step (:func:`evtherm.engine.lanes.block_variants`), called with the
    arguments of :func:`evtherm.engine.lanes.lanes_version`. Compiled: one kernel per version,
    each compiled (or loaded from the cache) on first use; plain:
    :func:`~evtherm.engine.lanes.lanes_kernel` with the flags."""
    # the flags as bools, the cabin's version as an int (lanes.CABIN_NONE, _ON, _LOOP, _NODES)
    version = (*(bool(v) for v in version[:4]), int(version[4]), bool(version[5]))
    if not jit or _numba() is None:
        from . import lanes

        lean, resistive, table, history, cabin, no_btms = version

        def plain(*args):
            return lanes.lanes_kernel(
                *args[:-2], history, args[-1], lean, resistive, table, cabin, no_btms
            )

        return plain
    hit = _ready.get(("lanes", version))
    if hit is not None:
        return hit
    compiled = _kernels.get(("lanes", version))
    if compiled is None:
        module = import_module("evtherm.engine.lanes")
        namespace = dict(_namespace(module))
        flags = ("LEAN", "RESISTIVE", "TABLE", "HISTORY", "CABIN", "NO_BTMS")
        for flag, value in zip(flags, version, strict=True):
            namespace["VERSION_" + flag] = value
        code = "".join(str(int(v)) for v in version)
        compiled = _jit(module.lanes_version, namespace, True, suffix=code)
        _kernels[("lanes", version)] = compiled
    return _FirstCall("lanes", compiled, key=("lanes", version))


def prefer_compiled(steps: int) -> bool:
    """``jit="auto"``: compiled when numba is loaded already or when this run would take the
    process's plain-Python steps past :data:`AUTO_PLAIN_MAX_STEPS`, else plain."""
    return "numba" in sys.modules or _state.get("plain_steps", 0) + steps > AUTO_PLAIN_MAX_STEPS


def resolve_jit(jit: bool | str, steps: int) -> bool:
    """``jit`` as a bool: ``"auto"`` decided by :func:`prefer_compiled` for a run (or batch) of
    ``steps`` steps; a plain choice counts its steps against the process's budget."""
    if jit == "auto":
        if prefer_compiled(steps):
            return True
        _state["plain_steps"] = _state.get("plain_steps", 0) + int(steps)
        return False
    if isinstance(jit, str):
        raise ValueError(f"jit {jit!r}: expected True, False or 'auto'")
    return bool(jit)


#: The kernels with versions of the one run (:data:`evtherm.engine.loop.VERSION_GENERAL`...).
RUN_VERSIONED = ("run", "run_plain", "runs", "batch_run")
#: The version with every part decided at run time (the plain-Python module's).
FULL_VERSION = (True, True, True)


def loaded_kernel(name: str, version, compiled):
    """``compiled`` when it is the kernel :func:`kernel` now returns for ``name`` and
    ``version`` at once (compiled and loaded: a caller may keep it), else None."""
    return compiled if _loaded.get((name, version)) is compiled else None


def kernel(name: str, jit: bool | str = True, steps: int = 0, version=None):
    """The kernel ``name`` of :data:`REGISTRY`: compiled (cached on disk) or plain Python.

    ``jit="auto"`` chooses by :func:`prefer_compiled` for a run of ``steps`` steps: a short run
    in a fresh process (the command line) does not pay for importing numba. ``version``
    ``(general, responsive, cabin)`` (the kernels of :data:`RUN_VERSIONED`;
    :func:`evtherm.engine.loop.run_version` gives a run's) compiles the run without the parts
    marked False; None is the version with all of them, decided at run time. Plain Python has
    one version.
    """
    given = version if version is None or isinstance(version, tuple) else None
    compiled_choice = (jit is True or (jit == "auto" and prefer_compiled(steps))) and (
        given is not None or version is None
    )
    if compiled_choice:
        # a compiled kernel after its first call: one dict look-up (simulate() calls this
        # for every run)
        hit = _loaded.get((name, given))
        if hit is not None:
            return hit
    auto = jit == "auto"
    jit = resolve_jit(jit, steps)
    if name == "lanes":
        raise ValueError("the lock-step kernel has versions: use lanes_kernel(version, jit)")
    if auto and not jit:
        return with_fallback(name, kernel(name, False))
    version = FULL_VERSION if version is None else tuple(bool(v) for v in version)
    if name not in RUN_VERSIONED or not jit:
        version = FULL_VERSION
    key = (name, jit) if version == FULL_VERSION else (name, jit, version)
    hit = _ready.get(key)
    if hit is not None:
        if compiled_choice and not isinstance(hit, _FirstCall):
            _loaded[(name, given)] = hit
        return hit
    module_name, function, parallel = REGISTRY[name]
    module = import_module(module_name)
    if not jit or _numba() is None:
        plain = getattr(module, PLAIN.get(name, function))
        if name in ON_LISTS:
            plain = _on_lists(plain, ON_LISTS[name])
        _ready[key] = plain
        return plain
    if version == FULL_VERSION:
        namespace, suffix = _namespace(module), ""
    else:
        suffix = "v" + "".join("1" if v else "0" for v in version)
        namespace = _namespace(
            module, {f"VERSION_{f}": v for f, v in zip(_RUN_FLAGS, version, strict=True)}, suffix
        )
    if function in HELPERS[module_name]:
        compiled = namespace[function]
    else:
        compiled = _kernels.get(key)
        if compiled is None:
            compiled = _jit(
                getattr(module, function), namespace, parallel, suffix, FASTMATH.get(name)
            )
            _kernels[key] = compiled
    return _FirstCall(name, compiled, key=key)


_RUN_FLAGS = ("GENERAL", "RESPONSIVE", "CABIN")


def available(compiled, args) -> bool:
    """True when ``compiled`` (what :func:`kernel` or :func:`lanes_kernel` returned) can run
    ``args`` without compiling: compiled in this process already, or its machine code for
    these argument types is in numba's on-disk cache (then loaded, as the call would)."""
    if not isinstance(compiled, _FirstCall):
        return True
    dispatcher = compiled.dispatcher
    try:
        sig = tuple(dispatcher.typeof_pyval(a) for a in args)
        if tuple(sig) in dispatcher.overloads:
            return True
        with compile_lock(dispatcher):
            loaded = dispatcher._cache.load_overload(sig, dispatcher.targetctx)
        if loaded is None:
            return False
        dispatcher.compile(sig)  # registers the loaded code (no compile: a cache hit)
        return True
    except Exception:  # noqa: BLE001 - any doubt: not available, the caller compiles
        return False


def with_fallback(name: str, plain):
    """``plain`` (kernel ``name`` as plain Python), rerun compiled where Python's floats raise.

    The compiled kernels follow IEEE arithmetic (a division by zero gives inf, an overflow
    inf); plain Python raises ``ZeroDivisionError``, ``OverflowError`` or a math domain error,
    and NumPy scalars warn. A run that gets there (an unstable Euler step, a runaway
    temperature) is then the compiled kernel's, which the guards at the end of the run judge as
    usual; the kernel writes every output anew. ``jit="auto"`` runs its plain choice so."""

    def run(*args):
        import numpy as np

        try:
            with np.errstate(all="ignore"):
                return plain(*args)
        except (ArithmeticError, ValueError):
            if _numba() is None:
                raise
            return kernel(name, True)(*args)

    return run


def compiled_step(name: str):
    """The compiled version of a step function, callable from Python (tests)."""
    if _numba() is None:
        from . import step

        return getattr(step, name)
    return _step_namespace()[name]


def _on_lists(func, outputs: tuple[str, ...]):
    """``func`` called with its NumPy array arguments as lists, the ``outputs`` copied back."""
    import inspect

    import numpy as np

    names = list(inspect.signature(func).parameters)
    copy_back = [names.index(n) for n in outputs]

    def on_lists(*args):
        converted = [a.tolist() if isinstance(a, np.ndarray) else a for a in args]
        result = func(*converted)
        for k in copy_back:
            args[k][...] = np.asarray(converted[k], dtype=float)
        return result

    on_lists.__doc__ = func.__doc__
    on_lists.__wrapped__ = func
    return on_lists


class _FirstCall:
    """Calls a kernel the first time, with a notice if compiling it takes over a second."""

    def __init__(self, name: str, dispatcher, key=None) -> None:
        self.name = name
        self.dispatcher = dispatcher
        self.key = (name, True) if key is None else key
        self.done = False

    def __call__(self, *args):
        if self.done:
            return self.dispatcher(*args)
        timer = None
        if _terminal():
            timer = threading.Timer(NOTICE_AFTER_S, _notice, (self.name,))
            timer.daemon = True
            timer.start()
        start = time.perf_counter()
        try:
            # one process compiles, the others wait and load its machine code from the cache
            # (xdist workers, a sweep's worker processes, two commands started together)
            with compile_lock(self.dispatcher):
                _compile_for(self.dispatcher, args)
            result = self.dispatcher(*args)
        finally:
            if timer is not None:
                timer.cancel()
        _state.setdefault("first_call_s", {})[self.name] = time.perf_counter() - start
        _ready[self.key] = self.dispatcher
        self.done = True
        return result


def _compile_for(dispatcher, args) -> None:
    """Compile (or load from the cache) the version of ``dispatcher`` for ``args``, unrun."""
    try:
        dispatcher.compile(tuple(dispatcher.typeof_pyval(a) for a in args))
    except Exception:  # the call that follows compiles again and raises what is wrong
        pass


@contextlib.contextmanager
def compile_lock(dispatcher):
    """An inter-process lock per kernel and cache folder while its first call compiles.

    Two processes that start cold would each compile the kernel (the batch kernel takes about
    80 s of CPU); with the lock the second waits and loads the first one's machine code from
    numba's cache. No lock where ``fcntl`` is missing (Windows) or the folder is not writable.
    """
    try:
        import fcntl

        folder = Path(dispatcher._cache.cache_path)
        folder.mkdir(parents=True, exist_ok=True)
        handle = open(folder / f"{dispatcher.py_func.__qualname__}.evtherm-lock", "a")
    except (ImportError, OSError, AttributeError):
        yield
        return
    with handle:
        fcntl.flock(handle, fcntl.LOCK_EX)
        try:
            yield
        finally:
            fcntl.flock(handle, fcntl.LOCK_UN)


def _terminal() -> bool:
    try:
        return sys.stderr.isatty()
    except (AttributeError, ValueError):
        return False


def _notice(name: str) -> None:
    print(
        f"evtherm: compiling the {PURPOSE.get(name, name)} kernel (once; later runs load it "
        "from the cache)...",
        file=sys.stderr,
        flush=True,
    )


def _numba():
    if "numba" not in _state:
        try:
            import numba
        except ImportError:  # pragma: no cover - numba is a declared dependency
            numba = None
        else:
            prefer_wide_vectors(numba)
        _state["numba"] = numba
    return _state["numba"]


#: ``EVTHERM_VECTOR_WIDTH=256`` keeps LLVM's own vector width on an AVX-512 host.
VECTOR_WIDTH_ENV = "EVTHERM_VECTOR_WIDTH"


def prefer_wide_vectors(numba) -> bool:
    """On an AVX-512 host, let LLVM use 512-bit vectors (the ``-prefer-256-bit`` feature).

    LLVM's tuning for these processors prefers 256-bit vectors (the clock drop of the first
    AVX-512 parts); the lock-step lanes, whose loop over runs is vectorised, run about 1.2x
    faster with 512-bit ones on the project's machine (docs/performance.md). Vector width does
    not change the arithmetic (no reassociation, no contraction): the results are the same to
    the bit. Left alone: a ``NUMBA_CPU_FEATURES`` of the user, ``EVTHERM_VECTOR_WIDTH=256``,
    a host without AVX-512, and a process whose numba has compiled already (the features are
    read when numba's code generator starts). Returns True when it set the features.
    """
    import os

    if os.environ.get(VECTOR_WIDTH_ENV, "") == "256" or numba.config.CPU_FEATURES is not None:
        return False
    try:
        from llvmlite import binding as llvm
        from numba.core.registry import cpu_target

        if "_toplevel_target_context" in vars(cpu_target):
            return False  # numba's code generator runs already (a cached property, set)
        features = llvm.get_host_cpu_features().flatten()
    except Exception:  # an unknown numba/llvmlite: leave the defaults
        return False
    if "+avx512f" not in features.split(","):
        return False
    numba.config.CPU_FEATURES = features + ",-prefer-256-bit"
    return True


def source_hash() -> str:
    """Hash of the engine's sources (and the constants they use): part of every cache key."""
    if "hash" not in _state:
        here = Path(__file__).resolve().parent
        files = sorted(here.glob("*.py")) + [here.parent / "constants.py"]
        digest = hashlib.sha256()
        for path in files:
            digest.update(path.name.encode())
            digest.update(path.read_bytes())
        _state["hash"] = digest.hexdigest()
    return _state["hash"]


def _clone(func, namespace: dict):
    """``func`` with ``namespace`` as its globals (same code, so numba's cache finds it)."""
    clone = types.FunctionType(
        func.__code__, namespace, func.__name__, func.__defaults__, func.__closure__
    )
    clone.__qualname__ = func.__qualname__
    clone.__module__ = func.__module__
    clone.__doc__ = func.__doc__
    clone.__kwdefaults__ = func.__kwdefaults__
    return clone


#: Kernel modules that take the step functions inlined (``inline="always"``, at numba's IR
#: level): the lock-step lanes, whose loop over lanes LLVM vectorises only through inlined
#: code. The other kernels call them as compiled functions (LLVM still inlines what pays), which
#: compiles several times faster: numba types an inlined function anew at every call site.
INLINE_MODULES = ("evtherm.engine.lanes",)
#: Step functions inlined at numba's level into one kernel module that otherwise calls them
#: compiled: the one-run loop's row (one call site, typed once as the compiled row would be;
#: its callees stay compiled functions, which LLVM inlines into it). LLVM did not inline the
#: row, too large for its threshold: a call per step with the row's 24 arguments and 14
#: results through memory, and reference counts of the constants' array (docs/performance.md,
#: "Session 5").
#: ``row_at``'s parts (:func:`.step.ambient_terms`, ``row_demand``, ``row_limits``,
#: ``row_finish``, which the lanes call apart) are inlined into it alike, so that the loop's
#: row is one piece of code as before the split.
INLINE_INTO: dict[str, tuple[str, ...]] = {
    "evtherm.engine.loop": ("row_at", "ambient_terms", "row_demand", "row_limits", "row_finish")
}


def _step_namespace(inline: bool = False) -> dict:
    key = "evtherm.engine.step" + (":inline" if inline else "")
    ns = _namespaces.get(key)
    if ns is None:
        from . import step

        numba = _numba()
        ns = dict(vars(step))
        options = {"nogil": True, "error_model": "numpy"}
        if inline:
            options["inline"] = "always"
        jit = numba.njit(**options)
        for name in step.STEP_FUNCTIONS:
            ns[name] = jit(_clone(getattr(step, name), ns))
        ns["two_to"] = _two_to(numba, options)
        _namespaces[key] = ns
    return ns


def _two_to(numba, options):
    """The compiled :func:`evtherm.engine.step.two_to`: ``2^k`` as the bits of its exponent
    field, ``(k + 1023) << 52`` (exact for ``|k| <= 1022``, as ``math.ldexp``), in three
    integer instructions that vectorise (numba has no scalar bit cast: an intrinsic)."""
    from llvmlite import ir
    from numba.core import types
    from numba.extending import intrinsic

    @intrinsic
    def exponent_field(typingctx, k):
        def codegen(context, builder, signature, args):
            i64 = ir.IntType(64)
            biased = builder.add(builder.fptosi(args[0], i64), ir.Constant(i64, 1023))
            return builder.bitcast(builder.shl(biased, ir.Constant(i64, 52)), ir.DoubleType())

        return types.float64(types.float64), codegen

    def two_to(k):
        return exponent_field(k)

    return numba.njit(**options)(two_to)


def _namespace(module, constants: dict | None = None, suffix: str = "") -> dict:
    """A copy of ``module``'s globals where the step functions and ``helpers`` are compiled;
    ``constants`` replace globals of the module (a version, named ``suffix`` in the cache)."""
    key = module.__name__ + (":" + suffix if suffix else "")
    ns = _namespaces.get(key)
    if ns is not None:
        return ns
    numba = _numba()
    steps = _step_namespace(module.__name__ in INLINE_MODULES)
    from . import step

    ns = dict(vars(module))
    for name, value in vars(module).items():
        if name in step.STEP_FUNCTIONS and value is getattr(step, name):
            ns[name] = steps[name]
    inlined = INLINE_INTO.get(module.__name__, ())
    if inlined:
        # one namespace for the inlined functions, so that they inline into each other
        inner = dict(steps)
        options = {"nogil": True, "error_model": "numpy", "inline": "always"}
        for name in inlined:
            inner[name] = numba.njit(**options)(_clone(getattr(step, name), inner))
            ns[name] = inner[name]
    ns["prange"] = numba.prange
    ns["literally"] = numba.literally
    ns.update(constants or {})
    if "batch_run" in ns and module.__name__ != "evtherm.engine.loop":
        loop_ns = _namespace(import_module("evtherm.engine.loop"))
        ns["batch_run"] = loop_ns["batch_run"]
    for name in HELPERS[module.__name__]:
        ns[name] = _jit(
            getattr(module, name), ns, False, suffix=suffix, fastmath=FASTMATH.get(name)
        )
    _namespaces[key] = ns
    return ns


def _jit(func, namespace: dict, parallel: bool, suffix: str = "", fastmath=None):
    """``func`` compiled against ``namespace``, cached on disk under the engine's hash.

    ``suffix`` names a version of ``func`` compiled with other globals (its own cache file and
    key: numba's cache knows a function by its name and code, not its globals); ``fastmath``
    a set of LLVM fast-math flags (:data:`FASTMATH`)."""
    numba = _numba()
    from numba.core.caching import FunctionCache

    class EngineCache(FunctionCache):
        def _index_key(self, sig, codegen):
            return (*super()._index_key(sig, codegen), source_hash(), suffix)

    # error_model="numpy": a division by zero gives inf/nan instead of raising, which spares a
    # zero test per division in the loop (the inputs are validated before the loop)
    options = {"nogil": True, "error_model": "numpy"}
    if parallel:
        options["parallel"] = True
    if fastmath:
        options["fastmath"] = set(fastmath)
    clone = _clone(func, namespace)
    if suffix:
        clone.__qualname__ = f"{func.__qualname__}_{suffix}"
    dispatcher = numba.njit(**options)(clone)
    dispatcher._cache = EngineCache(dispatcher.py_func)
    return dispatcher

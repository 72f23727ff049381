"""The compiled engine: the physics of one step written once, and the runs built on it.

- :mod:`.layout` - codes, slots of the packed vectors (one table from parameter key to slot),
  packers, the open-circuit voltage table and the option checks;
- :mod:`.step` - the only copy of the step's physics, as small functions on scalars;
- :mod:`.loop` - one run (and many, one per thread);
- :mod:`.lanes` - many runs of one drive in lock-step (SIMD across runs);
- :mod:`.online` - one sample at a time on a state vector;
- :mod:`.compile` - one registry and on-disk cache for every kernel.

Importing the package imports neither numba nor pandas; kernels compile on first use.
This namespace re-exports :mod:`.layout` and the constants of the step and the lanes.
"""

from __future__ import annotations

from ..constants import PHI_SERIES_LIMIT
from . import layout as _layout
from .layout import *  # noqa: F403

__all__ = [n for n in vars(_layout) if n.isupper() and not n.startswith("_")] + [
    "LANES",  # noqa: F405 - module __getattr__ below
    "PHI_SERIES_LIMIT",
]


def __getattr__(name: str):
    """``LANES`` from :mod:`.lanes`, imported when first asked for: a single run (the command
    line's ``simulate``) does not import the lock-step module."""
    if name == "LANES":
        from .lanes import LANES

        return LANES
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")

"""A compiled pass over a run's outputs: the bound :func:`evtherm.simulate` checks them by.

:func:`magnitude` sums the magnitudes of the rows a run wrote: the sum is finite and below a
bound exactly when every entry is (a NaN or an inf anywhere makes it NaN or inf), and it is at
least the largest entry. One pass, vectorised (the kernel is compiled with reassociation
allowed: any order of the sum is such a bound), instead of a NumPy reduction per row.
:func:`magnitude_numpy` is the same sum for a process without the compiled kernels.
"""

from __future__ import annotations

import numpy as np


def magnitude(out, rows, n):
    """``sum |out[k, j]|`` over the rows ``k`` in ``rows`` (int64 array) and ``j < n``."""
    total = 0.0
    for k in rows:
        row = out[k]
        for j in range(n):
            total += abs(row[j])
    return total


def magnitude_numpy(out, rows, n):
    """:func:`magnitude` with NumPy (a plain-Python process: no loop over the entries)."""
    return float(np.abs(out[rows, :n]).sum()) if len(rows) else 0.0

"""Atomic file output: write to a temporary name in the same folder, then rename.

An interrupted run (an exception, Ctrl-C) never leaves a half-written file under the final name.
"""

from __future__ import annotations

import math
import os
import tempfile
from collections.abc import Callable
from pathlib import Path

from .outputs import public_mode


def atomic_write(path: Path, writer: Callable[[Path], None]) -> None:
    """Call ``writer(tmp_path)`` and move the result to ``path`` only if it succeeded."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp_name = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    os.close(fd)
    tmp = Path(tmp_name)
    try:
        writer(tmp)
        public_mode(tmp)  # mkstemp's 0600 -> what open() gives (0644 under umask 022)
        os.replace(tmp, path)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise


def atomic_write_text(path: Path, text: str) -> None:
    atomic_write(path, lambda tmp: tmp.write_text(text, encoding="utf-8"))


def require_parquet() -> None:
    """Raise an :class:`~evtherm.errors.InputError` naming the fix when pyarrow is missing."""
    import importlib.util

    from .errors import InputError

    if importlib.util.find_spec("pyarrow") is None:
        raise InputError(
            "Parquet output needs pyarrow: pip install 'evtherm[parquet]' (or pyarrow)"
        )


def json_safe(value):
    """``value`` with non-finite floats as ``None``, for JSON output."""
    if isinstance(value, float) and not math.isfinite(value):
        return None
    if isinstance(value, dict):
        return {k: json_safe(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [json_safe(v) for v in value]
    return value


#: Rows :func:`write_columns_csv` formats at a time.
CSV_BLOCK_ROWS = 20_000


def write_columns_csv(path: Path, columns: dict, float_format: str = "%.10g") -> None:
    """Write named columns of equal length as CSV, as ``pandas.DataFrame.to_csv`` would.

    Floats with ``float_format`` (NaN as an empty cell), integers and booleans as they are. The
    standard library only: writing a run's time series must not cost the import of pandas.
    """
    import numpy as np

    names = list(columns)
    arrays = [np.asarray(columns[name]) for name in names]
    n = len(arrays[0]) if arrays else 0

    def text(values: np.ndarray) -> list[str]:
        if values.dtype.kind == "f":
            return ["" if v != v else float_format % v for v in values.tolist()]
        if values.dtype.kind == "b":
            return [str(bool(v)) for v in values.tolist()]
        return [str(v) for v in values.tolist()]

    # in blocks of rows: the cells of a whole long run as Python strings took about 3 kB a
    # row (3.4 GB for 1.2 million rows); a block's take a few MB
    with open(path, "w", encoding="utf-8", newline="") as handle:
        handle.write(",".join(names) + "\n")
        for start in range(0, n, CSV_BLOCK_ROWS):
            cells = [text(a[start : start + CSV_BLOCK_ROWS]) for a in arrays]
            handle.write("\n".join(",".join(row) for row in zip(*cells, strict=True)) + "\n")


def format_number(value: float, spec: str) -> str:
    """``format(value, spec)``, but a negative value that rounds to zero prints as zero.

    >>> format_number(-0.001, ".2f"), format_number(-0.001, "+8.2f"), format_number(-1.5, ".1f")
    ('0.00', '   +0.00', '-1.5')
    """
    text = format(value, spec)
    if value < 0 and float(text) == 0.0:
        text = format(0.0, spec)
    return text

"""The time series' CSV writer: pandas' output, byte for byte, in blocks of rows."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest

from evtherm import fileio


@pytest.mark.parametrize("block", [3, 7, 20_000])
def test_blocks_of_rows_write_what_pandas_writes(tmp_path, monkeypatch, block):
    monkeypatch.setattr(fileio, "CSV_BLOCK_ROWS", block)
    rng = np.random.default_rng(5)
    n = 23
    floats = rng.normal(0.0, 1e3, n)
    floats[4] = np.nan
    columns = {
        "time_s": np.arange(n, dtype=float) * 0.1,
        "current_A": floats,
        "btms_mode": rng.integers(-1, 2, n).astype(np.int8),
        "flag": rng.random(n) < 0.5,
    }
    ours = tmp_path / "ours.csv"
    fileio.write_columns_csv(ours, columns)
    theirs = tmp_path / "theirs.csv"
    pd.DataFrame(columns).to_csv(theirs, index=False, float_format="%.10g")
    assert ours.read_bytes() == theirs.read_bytes()


def test_no_rows_is_the_header_alone(tmp_path):
    path = tmp_path / "empty.csv"
    fileio.write_columns_csv(path, {"a": np.array([]), "b": np.array([])})
    assert path.read_text() == "a,b\n"

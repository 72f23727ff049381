"""engine.compile.prefer_wide_vectors: 512-bit vectors on an AVX-512 host, and the two ways to
keep numba's default (a fresh process each: the features are read when numba's code generator
starts)."""

from __future__ import annotations

import ast
import os
import subprocess
import sys
from pathlib import Path

import pytest

SRC = str(Path(__file__).resolve().parents[1] / "src")
PROBE = (
    "from evtherm.engine import compile as ec; nb = ec._numba(); "
    "import llvmlite.binding as ll; "
    "print(repr(nb.config.CPU_FEATURES)); "
    "print('+avx512f' in ll.get_host_cpu_features().flatten().split(','))"
)


def probe(**env):
    full = {k: v for k, v in os.environ.items() if k not in ("NUMBA_CPU_FEATURES",
                                                               "EVTHERM_VECTOR_WIDTH")}  # fmt: skip
    full.update(env, PYTHONPATH=SRC)
    out = subprocess.run([sys.executable, "-c", PROBE], env=full, capture_output=True,
                         text=True, check=True).stdout.split("\n")  # fmt: skip
    return ast.literal_eval(out[0]), out[1] == "True"


def test_avx512_hosts_get_512_bit_vectors_unless_asked_not_to():
    features, avx512 = probe()
    if not avx512:
        assert features is None  # other hosts keep numba's default
        pytest.skip("host without AVX-512: nothing to widen")
    assert features.endswith(",-prefer-256-bit") and "+avx512f" in features.split(",")
    assert probe(EVTHERM_VECTOR_WIDTH="256")[0] is None
    own = "+avx2,+fma"
    assert probe(NUMBA_CPU_FEATURES=own)[0] == own

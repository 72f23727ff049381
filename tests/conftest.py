"""Shared fixtures: where the real data sets are, and skips when they are absent."""

from __future__ import annotations

from pathlib import Path

import pytest

from datapaths import CYCLES_DIR, SHARED_DATA, require  # noqa: F401  (re-exported)
from deep import DEEP, DEEP_REASON


def pytest_configure(config):
    config.addinivalue_line(
        "markers",
        "deep: a slow or exhaustive check that runs only with EVTHERM_DEEP=1; the default run "
        "keeps a cheaper version of it",
    )


def pytest_collection_modifyitems(config, items):
    if DEEP:
        return
    skip = pytest.mark.skip(reason=DEEP_REASON)
    for item in items:
        if "deep" in item.keywords:
            item.add_marker(skip)


@pytest.fixture
def cycles_dir() -> Path:
    return require(CYCLES_DIR)


# Property-based tests: moderate example counts in CI, many more with EVTHERM_DEEP=1 (or
# `pytest --hypothesis-profile=deep`).
try:
    from hypothesis import HealthCheck, settings

    settings.register_profile(
        "ci", max_examples=40, deadline=None, suppress_health_check=[HealthCheck.too_slow]
    )
    settings.register_profile(
        "deep", max_examples=2000, deadline=None, suppress_health_check=[HealthCheck.too_slow]
    )
    settings.load_profile("deep" if DEEP else "ci")
except ImportError:  # pragma: no cover
    pass

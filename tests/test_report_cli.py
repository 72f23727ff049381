"""``--report`` on simulate, validate, fit, charge and study, each report opened in Chromium.

Headless Chromium (Debian's ``chromium``) driven by Playwright loads each file with every request
but the file itself blocked, and checks that each plot has its traces and that the console shows
no error; skipped with the reason where either is missing. With ``EVTHERM_UPDATE_FIGURES=1`` the
simulate report's screenshot is saved as ``docs/figures/report.png`` (the README shows it).
"""

from __future__ import annotations

import os
import re
import shutil
from pathlib import Path

import pytest

from browser import check_view, launch_browser, open_report
from evtherm.cli import main

REPO = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def browser():
    yield from launch_browser()


@pytest.fixture(scope="module")
def measured(tmp_path_factory) -> Path:
    """A 'measured' drive: an evtherm timeseries.csv (its columns need no column map)."""
    folder = tmp_path_factory.mktemp("measured")
    code = main(["simulate", "--cycle", "sinusoid", "--duration", "900", "--no-figures", "--set",
                 "thermal.conductance_W_K=14", "--out", str(folder), "--quiet"])  # fmt: skip
    assert code == 0
    return folder / "timeseries.csv"


def _static(path: Path) -> str:
    """The file alone: self-contained (no script fetched), plots, the parameter table."""
    assert path.is_file()
    page = path.read_text(encoding="utf-8")
    assert not re.search(r"<script[^>]+src=", page)
    assert page.count('class="plotly-graph-div"') >= 1
    assert "<h2>Parameters</h2>" in page
    return page


def _report(browser, path: Path, titles_with: list[str], *, deep_only: bool = False) -> dict:
    """The static checks, then (unless ``deep_only`` and not EVTHERM_DEEP=1) the browser's."""
    _static(path)
    if deep_only and not os.environ.get("EVTHERM_DEEP"):
        return {}  # the same builder is opened in Chromium by the simulate and validate tests
    view = open_report(browser, path)
    check_view(view)
    titles = " | ".join(p["title"] for p in view["plots"])
    for fragment in titles_with:
        assert fragment in titles, titles
    return view


def test_simulate_report(browser, tmp_path):
    out = tmp_path / "sim"
    assert main(["simulate", "--duration", "1800", "--report", "--out", str(out), "--quiet"]) == 0
    shot = tmp_path / "report.png"
    view = open_report(browser, out / "report.html", screenshot=shot)
    check_view(view, [
        ("Speed", ["speed"]),
        ("Battery current (positive discharging)", ["current"]),
        ("Pack voltage", ["terminal", "open circuit"]),
        ("Battery power (terminal)", ["power"]),
        ("Temperature", ["pack", "ambient"]),
        ("State of charge", ["SOC"]),
        ("Heat terms", ["ohmic R i^2", "entropic", "to ambient (+ offset)", "BTMS",
                        "coolant loop"]),
    ])  # fmt: skip
    assert shot.stat().st_size > 10_000
    if os.environ.get("EVTHERM_UPDATE_FIGURES"):  # the screenshot the README shows
        shutil.copyfile(shot, REPO / "docs" / "figures" / "report.png")
    page = (out / "report.html").read_text(encoding="utf-8")
    for text in ("Summary", "Warnings", "Parameters", "thermal.conductance_W_K", "ORNL HPPC"):
        assert text in page  # the parameter table carries each value's source


def test_validate_report_measured_against_model(browser, tmp_path, measured):
    out = tmp_path / "val"
    code = main(["validate", str(measured), "--preset", "nissan-leaf-2013", "--report",
                 "--no-figures", "--out", str(out), "--quiet"])  # fmt: skip
    assert code == 0
    view = _report(browser, out / "report.html", ["Pack temperature", "State of charge"])
    for plot in view["plots"]:
        if "Speed" not in plot["title"]:
            assert plot["names"] == ["measured", "model"], plot


def test_fit_report(browser, tmp_path, measured):
    out = tmp_path / "fit" / "leaf.toml"
    # the report is tested, not the fit: keep the set even if the check finds it unphysical
    code = main(["fit", str(measured), "--preset", "nissan-leaf-2013", "--free",
                 "thermal.conductance_W_K", "--report", "--no-figures", "--out", str(out),
                 "--quiet", "--allow-unphysical"])  # fmt: skip
    assert code == 0
    _report(browser, out.parent / "leaf-report.html", ["Stage"], deep_only=True)


def test_charge_report(browser, tmp_path):
    out = tmp_path / "charge"
    code = main(["charge", "--c-rate", "1", "--soc0", "60", "--target", "70", "--report",
                 "--no-figures", "--out", str(out), "--quiet"])  # fmt: skip
    assert code == 0
    _report(browser, out / "report.html", ["Temperature", "Battery current"], deep_only=True)


def test_study_report(browser, tmp_path):
    scenario = tmp_path / "tiny.toml"
    scenario.write_text(
        'kind = "climate"\nname = "tiny"\n[drive]\ncycle = "sinusoid"\nduration_s = 600.0\n'
        "[sweep]\nambient_C = [0.0, 30.0]\n"
    )
    out = tmp_path / "study"
    code = main(["study", str(scenario), "--report", "--no-figures", "--out", str(out),
                 "--quiet"])  # fmt: skip
    assert code == 0
    _report(browser, out / "report.html", ["Pack temperature, every run"], deep_only=True)

"""The command line as a user runs it: a subprocess, its files, its exit codes, no tracebacks."""

from __future__ import annotations

import json
import os
import subprocess
import sys

import pandas as pd
import pytest

from evtherm.simulation import SUMMARY_KEYS, TIMESERIES_COLUMNS


def run(*args, cwd=None):
    env = dict(os.environ)
    env.pop("EVTHERM_CYCLES_DIR", None)
    return subprocess.run(
        [sys.executable, "-m", "evtherm.cli", *args], capture_output=True, text=True, cwd=cwd,
        env=env, timeout=300,
    )  # fmt: skip


def test_simulate_default_writes_three_kinds_of_output(tmp_path):
    proc = run("simulate", cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr
    out = tmp_path / "evtherm-results"
    ts = pd.read_csv(out / "timeseries.csv")
    assert list(ts.columns[: len(TIMESERIES_COLUMNS)]) == TIMESERIES_COLUMNS
    assert ts["time_s"].iloc[-1] == 3600  # the paper's sinusoid for an hour
    summary = json.loads((out / "summary.json").read_text())
    assert set(SUMMARY_KEYS) <= set(summary)
    assert (out / "run.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert "distance" in proc.stdout
    # a second run does not overwrite the first: it takes a new folder
    assert run("simulate", "--duration", "60", cwd=tmp_path).returncode == 0
    assert (tmp_path / "evtherm-results-2" / "summary.json").exists()
    assert len(pd.read_csv(out / "timeseries.csv")) == len(ts)


def test_explicit_out_is_not_overwritten_without_force(tmp_path):
    out = tmp_path / "res"
    assert run("simulate", "--duration", "30", "--no-figures", "--out", str(out)).returncode == 0
    before = (out / "summary.json").read_text()
    proc = run("simulate", "--duration", "60", "--out", str(out))
    assert proc.returncode == 2 and "--force" in proc.stderr
    assert (out / "summary.json").read_text() == before
    assert run("simulate", "--duration", "60", "--out", str(out), "--force").returncode == 0
    assert (out / "summary.json").read_text() != before


def test_paper_table2_command_from_the_issue(tmp_path):
    proc = run(
        "simulate", "--preset", "paper-table2", "--cycle", "constant:80", "--duration", "600",
        "--set", "battery.voltage_V=360", "--out", str(tmp_path / "t2"),
    )  # fmt: skip
    assert proc.returncode == 0, proc.stderr
    assert "warning:" in proc.stdout
    ts = pd.read_csv(tmp_path / "t2" / "timeseries.csv")
    assert ts["temperature_C"].iloc[-1] < -200  # the printed thermal row's nonsense


def test_check_exit_codes():
    assert run("check", "--preset", "paper-table2").returncode == 1
    proc = run("check")
    assert proc.returncode == 0 and "CONSISTENT" in proc.stdout


@pytest.mark.parametrize(
    ("args", "fragment"),
    [
        (["simulate", "--preset", "nope"], "unknown preset"),
        (["simulate", "--set", "thermal.conductanse_W_K=3"], "did you mean"),
        (["simulate", "--set", "vehicle.mass_kg=-1"], "vehicle.mass_kg"),
        (
            ["simulate", "--set", "battery.activation_energy_J_mol=150000"],
            "battery.activation_energy_J_mol",
        ),
        (["simulate", "--set", "battery.cutoff_voltage_V=500"], "battery.cutoff_voltage_V"),
        (["simulate", "--set", "powertrain.loss_noload_W=-10"], "powertrain.loss_noload_W"),
        (["simulate", "--cycle", "constant:abc"], "constant:abc"),
        # us06: not among the cycles the fastsim package ships (udds, hwfet come from it)
        (["simulate", "--cycle", "us06"], "cycles directory"),
        (["simulate", "--cycle", "missing.csv"], "not found"),
        (["simulate", "--soc0", "150"], "soc0"),
        (["simulate", "--integrator", "rk4"], "invalid choice"),
        (["check", "--params", "nofile.toml"], "not found"),
    ],
)
def test_bad_input_exits_2_with_one_line_and_no_traceback(tmp_path, args, fragment):
    proc = run(*args, "--out", str(tmp_path / "x")) if args[0] == "simulate" else run(*args)
    assert proc.returncode == 2, proc.stdout + proc.stderr
    assert "Traceback" not in proc.stderr
    assert fragment in proc.stderr
    assert len(proc.stderr.strip().splitlines()) == 1
    assert not (tmp_path / "x").exists()


def test_lists():
    assert "nissan-leaf-2013 (default)" in run("presets").stdout
    assert "paper-sequence" in run("cycles").stdout


@pytest.mark.parametrize(
    ("table", "fragment"),
    [
        (
            "soc_pct = [10, 50, 50]\nfactor = [1.2, 1.0, 1.1]",
            "battery.resistance_soc_factor.soc_pct[2]",
        ),
        ("soc_pct = [10, 60, 40]\nfactor = [1.2, 1.0, 1.1]", "strictly increasing"),
        (
            "soc_pct = [10, 50, 90]\nfactor = [1.2, 0.0, 1.1]",
            "battery.resistance_soc_factor.factor[1]",
        ),
        (
            "soc_pct = [10, 50, 90]\nfactor = [1.2, -1.0, 1.1]",
            "battery.resistance_soc_factor.factor[1]",
        ),
        (
            "soc_pct = [10, 50, 90]\nfactor = [1.2, nan, 1.1]",
            "battery.resistance_soc_factor.factor[1]",
        ),
        (
            "soc_pct = [10, 50, 90]\nfactor = [1.2, inf, 1.1]",
            "battery.resistance_soc_factor.factor[1]",
        ),
        ("soc_pct = [10, 50, 90]\nfactor = [1.2, 1.0]", "expected the same number"),
        (
            "soc_pct = [10, 50, 120]\nfactor = [1.2, 1.0, 1.1]",
            "battery.resistance_soc_factor.soc_pct[2]",
        ),
        ("soc_pct = [10, 50]\nfactors = [1.2, 1.0]", "battery.resistance_soc_factor.factors"),
        ("soc_pct = [50]\nfactor = [1.2]", "expected 2 to 12"),
    ],
)
@pytest.mark.parametrize("command", ["check", "simulate"])
def test_bad_resistance_soc_table_exits_2_naming_the_key(tmp_path, table, fragment, command):
    path = tmp_path / "p.toml"
    path.write_text(f"[battery.resistance_soc_factor]\n{table}\n", encoding="utf-8")
    args = [command, "--params", str(path)]
    proc = run(*args, "--out", str(tmp_path / "x")) if command == "simulate" else run(*args)
    assert proc.returncode == 2, proc.stdout + proc.stderr
    assert "Traceback" not in proc.stderr
    assert fragment in proc.stderr, proc.stderr
    assert len(proc.stderr.strip().splitlines()) == 1
    assert not (tmp_path / "x").exists()

"""Issue 14, item by item: races, atomic replacement, NaN and inf, out-of-range states,
tracebacks, stale files and signals, FIFOs, messages, and the smaller items.

Each test states the failure it guards against; the expected values come from the issue's
reproduction (what a user must see), never from the code under test. Command-line cases run
``evtherm.cli.main`` in this process (a chdir'd tmp folder); signals and races need real
processes (``tests/test_output_race.py`` and the subprocess tests below).
"""

from __future__ import annotations

import errno
import json
import math
import os
import signal
import stat
import subprocess
import sys
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from evtherm import load_params, simulate
from evtherm.batch import run_arrays, simulate_batch
from evtherm.check import check_params
from evtherm.cycles import Cycle, constant_speed
from evtherm.errors import EvthermError, InputError, ParameterError
from evtherm.online import OnlineStepper
from modelsets import PAPER_TERMS, paper_leaf

PYTHON = [sys.executable, "-m", "evtherm.cli"]

#: The issue-11 switches that --set can turn off on the command line (the paper's model).
PAPER_OFF = ["battery.activation_energy_J_mol", "battery.cutoff_voltage_V",
             "battery.charge_power_limit_W", "battery.discharge_power_limit_W"]  # fmt: skip
HUGE_CURVE = {"type": "scaled-soc", "coefficients": [1e308] * 8}
TINY_EPSILON = {"type": "scaled-soc", "coefficients": [300, 10, 1, 1, 1, 1, 1, 1],
                "epsilon": 1e-90}  # fmt: skip


def cli(tmp_path, monkeypatch, capsys, *argv):
    """``evtherm ARGV`` in tmp_path: (exit code, stdout, stderr)."""
    from evtherm.cli import main

    monkeypatch.chdir(tmp_path)
    code = main([str(a) for a in argv])
    out, err = capsys.readouterr()
    return code, out, err


def short(text: str) -> str:
    """A message with each absolute path cut to its file name: what the length limit is about
    (a user's own path may be as long as it likes)."""
    import re

    return re.sub(r"/[^\s:'\"]*/", "", text)


def one_line_error(err: str, fragment: str) -> None:
    lines = err.strip().splitlines()
    assert len(lines) == 1, err
    assert lines[0].startswith("evtherm"), err
    assert fragment in lines[0], err
    assert len(short(lines[0])) < 200, lines[0]
    assert "Traceback" not in err and "np.float64" not in err


def hidden(folder: Path) -> list[str]:
    return sorted(p.name for p in folder.iterdir() if p.name.startswith("."))


def write_toml(path: Path, text: str) -> Path:
    path.write_text(text)
    return path


MARKER = "evtherm-marker: "


def _default_signals() -> None:
    """In the child: SIGINT, SIGTERM and SIGHUP at their defaults. The command line leaves a
    signal its parent ignores ignored (``nohup``), and a pytest-xdist worker started from a
    shell without a terminal may ignore SIGINT and SIGHUP."""
    for sig in (signal.SIGINT, signal.SIGTERM, signal.SIGHUP):
        signal.signal(sig, signal.SIG_DFL)


def _start(tmp_path: Path, argv: list[str] | str) -> subprocess.Popen:
    """``evtherm ARGV`` printing the command line's test markers (``EVTHERM_TEST_MARKERS=1``);
    ``argv`` a folder name: a long ``simulate`` into it (1.2 million steps: seconds of
    computing)."""
    if isinstance(argv, str):
        argv = ["simulate", "--cycle", "constant:1", "--dt", "0.01", "--duration", "12000",
                "--no-figures", "--out", argv]  # fmt: skip
    env = os.environ | {"EVTHERM_TEST_MARKERS": "1"}
    return subprocess.Popen(PYTHON + argv, cwd=tmp_path, stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, env=env,
                            preexec_fn=_default_signals)  # fmt: skip


def _signal_at(proc: subprocess.Popen, name: str, sig: int | None) -> None:
    """Read stderr up to the marker ``name``, then send ``sig`` (None: nothing)."""
    seen = []
    while True:
        line = proc.stderr.readline()
        if not line:
            proc.wait(timeout=60)
            pytest.fail(f"the run ended before the marker {name!r}: {seen}, {proc.returncode}")
        seen.append(line.rstrip("\n"))
        if seen[-1] == MARKER + name:
            if sig is not None:
                proc.send_signal(sig)
            return


# --------------------------------------------------------------------------------------------
# 1. two runs into one folder: the second is refused before it runs
# --------------------------------------------------------------------------------------------
def test_1_a_second_run_into_a_claimed_folder_is_refused(tmp_path, monkeypatch, capsys):
    from evtherm import outputs

    outputs.claim(str(tmp_path / "race1"), False, ["summary.json"])
    try:
        code, _, err = cli(tmp_path, monkeypatch, capsys, "simulate", "--no-figures",
                           "--duration", "60", "--out", "race1")  # fmt: skip
        assert code == 2
        one_line_error(err, "another evtherm run")
        # the default folder: a claimed evtherm-results makes the next run take -2
        default = outputs.claim(None, False, ["summary.json"])
        assert default.folder == Path("evtherm-results")
        code, out, _ = cli(tmp_path, monkeypatch, capsys, "simulate", "--no-figures",
                           "--duration", "60")  # fmt: skip
        assert code == 0 and "evtherm-results-2/" in out
    finally:
        outputs.release_all()
    assert not (tmp_path / "race1").exists()
    assert hidden(tmp_path) == []


def test_1_two_real_runs_into_one_folder_one_result(tmp_path):
    """The first run holds its claim (stopped with SIGSTOP right after its ``computing``
    marker, so the overlap does not depend on timing); the second is refused before it runs;
    the first, continued, publishes its results."""
    argv = ["simulate", "--no-figures", "--cycle", "constant:1", "--dt", "1",
            "--duration", "2000", "--out", "race1"]  # fmt: skip
    first = _start(tmp_path, argv)
    _signal_at(first, "computing", signal.SIGSTOP)
    try:
        second = subprocess.run(PYTHON + argv, cwd=tmp_path, capture_output=True, text=True,
                                timeout=300)  # fmt: skip
    finally:
        first.send_signal(signal.SIGCONT)
    _, err = first.communicate(timeout=300)
    assert first.returncode == 0, err
    assert second.returncode == 2, second.stderr
    one_line_error(second.stderr, "another evtherm run")
    assert len(pd.read_csv(tmp_path / "race1" / "timeseries.csv")) == 2001
    assert hidden(tmp_path) == []


# --------------------------------------------------------------------------------------------
# 2. --force replaces all or nothing
# --------------------------------------------------------------------------------------------
def test_2_force_over_a_folder_whose_run_png_is_a_directory(tmp_path, monkeypatch, capsys):
    old = tmp_path / "res"
    (old / "run.png").mkdir(parents=True)
    (old / "summary.json").write_text('{"old": true}\n')
    (old / "notes.txt").write_text("the user's\n")
    code, _, err = cli(tmp_path, monkeypatch, capsys, "simulate", "--duration", "60",
                       "--out", "res", "--force")  # fmt: skip
    assert code == 0, err
    assert (old / "run.png").is_file()
    assert "old" not in json.loads((old / "summary.json").read_text())
    assert (old / "notes.txt").read_text() == "the user's\n"  # not ours: untouched
    assert hidden(tmp_path) == []


def test_2_a_failure_while_publishing_restores_the_old_results(tmp_path, monkeypatch):
    from evtherm import outputs

    old = tmp_path / "res"
    old.mkdir()
    for name in ("a.csv", "b.json"):
        (old / name).write_text(f"old {name}\n")
    c = outputs.claim(str(old), True, ["a.csv", "b.json"])
    real_rename = os.rename

    def failing_rename(src, dst):
        if Path(src).name == "b.json" and ".evtherm-stage-" in str(src):
            raise OSError(errno.EIO, "simulated I/O error")
        return real_rename(src, dst)

    monkeypatch.setattr(outputs.os, "rename", failing_rename)
    with pytest.raises(EvthermError, match="res"):
        c.write({"a.csv": lambda p: p.write_text("new\n"), "b.json": lambda p: p.write_text("n")})
    outputs.release_all()
    assert (old / "a.csv").read_text() == "old a.csv\n"  # the new a.csv was taken back out
    assert (old / "b.json").read_text() == "old b.json\n"
    assert hidden(tmp_path) == []


def test_2_a_replacement_killed_before_its_commit_is_rolled_back(tmp_path):
    from evtherm import outputs

    # what a SIGKILL in the middle of a --force leaves: old files aside, a new one in
    res = tmp_path / "res"
    res.mkdir()
    (res / "a.csv").write_text("new, never reported\n")
    aside = tmp_path / ".res.evtherm-old-999999"
    aside.mkdir()
    (aside / "a.csv").write_text("old\n")
    (aside / "b.json").write_text("old b\n")
    (tmp_path / ".res.evtherm-stage-999999-x").mkdir()
    (tmp_path / ".res.evtherm-lock").write_text("999999\n")
    outputs.clean_stale(tmp_path)
    assert (res / "a.csv").read_text() == "old\n"
    assert (res / "b.json").read_text() == "old b\n"
    assert hidden(tmp_path) == []


# --------------------------------------------------------------------------------------------
# 3. NaN and inf never leave silently
# --------------------------------------------------------------------------------------------
@pytest.mark.parametrize("curve", [HUGE_CURVE, TINY_EPSILON], ids=["coefficients-1e308", "eps"])
def test_3_an_overflowing_voltage_curve_is_refused_at_load(curve):
    expected = "battery.voltage_curve: the open-circuit voltage is .* expected > 0 V"
    with pytest.raises(ParameterError, match=expected):
        load_params().with_values({"battery.voltage_curve": curve})


def test_3_euler_blowing_up_ends_with_numerical_failure():
    params = load_params().with_values({**PAPER_TERMS, "thermal.heat_capacity_J_K": 1.0})
    with np.errstate(all="ignore"):
        result = simulate("sinusoid", params, integrator="euler")
    assert result.status == "numerical_failure"
    assert result.summary["status"] == "numerical_failure"
    assert any(w.startswith("numerical_failure: temperature_C") for w in result.warnings)
    frame = result.timeseries
    assert np.isfinite(frame.select_dtypes("number").to_numpy(float)).all()
    assert frame["temperature_C"].min() >= -273.15


def test_3_euler_blowing_up_on_the_command_line_exits_3(tmp_path, monkeypatch, capsys):
    paper = [a for k in PAPER_OFF for a in ("--set", f"{k}=0")]  # the paper's model: no R(T)
    paper += ["--set", "battery.resistance_soc_factor=none"]  # nor R(SOC)
    code, _, err = cli(tmp_path, monkeypatch, capsys, "simulate", "--no-figures", "--integrator",
                       "euler", "--set", "thermal.heat_capacity_J_K=1", *paper,
                       "--out", "r")  # fmt: skip
    assert code == 3
    one_line_error(err, "numerical_failure")
    ts = pd.read_csv(tmp_path / "r" / "timeseries.csv")
    assert np.isfinite(ts.to_numpy(float)).all()


@pytest.mark.parametrize("channel", ["grade", "current_A", "aux_current_A", "ambient_C",
                                     "wind_mps", "aux_power_W", "btms_enable"])  # fmt: skip
def test_3_nan_in_a_cycle_channel_is_refused(channel):
    values = np.zeros(5)
    values[3] = np.nan
    with pytest.raises(InputError, match=f"{channel} is not finite at row 3"):
        Cycle(np.arange(5.0), np.ones(5), **{channel: values})


def test_3_a_channel_of_the_wrong_length_is_an_input_error():
    with pytest.raises(InputError, match="grade has 3 values for 5 samples"):
        Cycle(np.arange(5.0), np.ones(5), grade=np.zeros(3))


@pytest.mark.parametrize("field", ["value", "ambient_C", "dt_s", "grade", "wind_mps",
                                   "aux_power_W"])  # fmt: skip
def test_3_one_nan_input_to_the_online_stepper_is_refused(field):
    stepper = OnlineStepper("nissan-leaf-2013", t0_C=22.0, soc0_pct=90.0, jit=False)
    stepper.step(5.0, 22.0, 1.0)
    kwargs = {"value": 5.0, "ambient_C": 22.0, "dt_s": 1.0}
    kwargs[field] = math.nan
    with pytest.raises(InputError, match=field if field != "value" else "speed_mps"):
        stepper.step(**kwargs)
    assert math.isfinite(stepper.temperature_C)  # the state is untouched
    assert stepper.step(5.0, 22.0, 1.0)[0] == pytest.approx(stepper.temperature_C)


def test_3_online_reset_checks_its_values():
    stepper = OnlineStepper("nissan-leaf-2013", t0_C=22.0, soc0_pct=90.0, jit=False)
    for kwargs in ({"t0_C": math.nan}, {"soc0_pct": 150.0}, {"t0_C": "warm"}):
        with pytest.raises(InputError):
            stepper.reset(**kwargs)
    stepper.reset(t0_C=np.float32(10.0))  # numpy scalars are numbers
    assert stepper.temperature_C == 10.0


@pytest.mark.parametrize("option", ["t0_C", "soc0_pct", "ambient_C"])
def test_3_simulate_batch_refuses_nan_initial_states_as_simulate_does(option):
    with pytest.raises(InputError, match=option):
        simulate(constant_speed(50, 60), "nissan-leaf-2013", **{option: math.nan})
    with pytest.raises(InputError, match=option):
        simulate_batch(constant_speed(50, 60), "nissan-leaf-2013", **{option: math.nan})
    with pytest.raises(InputError, match=f"{option}.*parameter set 1"):
        simulate_batch(constant_speed(50, 60), ["nissan-leaf-2013"] * 2,
                       **{option: [20.0, math.nan]})  # fmt: skip


@pytest.mark.parametrize("threads", [0, -1, 2.5, "2", True, 10**6])
def test_3_bad_threads_are_input_errors(threads):
    with pytest.raises(InputError, match="threads"):
        simulate_batch(constant_speed(50, 60), "nissan-leaf-2013", threads=threads)


def test_3_with_values_takes_numpy_scalars():
    p = load_params().with_values({"vehicle.mass_kg": np.float32(1500.0),
                                   "battery.capacity_Ah": np.int64(50)})  # fmt: skip
    assert p.vehicle.mass_kg == 1500.0 and p.battery.capacity_Ah == 50.0
    with pytest.raises(ParameterError, match="vehicle.mass_kg = True"):
        load_params().with_values({"vehicle.mass_kg": np.bool_(True)})


def test_3_a_blown_up_batch_run_is_flagged():
    params = load_params().with_values({**PAPER_TERMS, "thermal.heat_capacity_J_K": 1.0})
    with np.errstate(all="ignore"):
        res = simulate_batch("sinusoid", [params, paper_leaf()], integrator="euler")
        arrays = run_arrays("sinusoid", params, integrator="euler")
    assert list(res.summary["status"]) == ["numerical_failure", "complete"]
    assert arrays["status"] == "numerical_failure"
    assert np.isfinite(arrays["temperature_C"]).all()


@pytest.mark.parametrize("column", ["charge_Ah", "current_rms_A", "voltage_min_V"])
@pytest.mark.parametrize("value", [math.nan, math.inf])
def test_3_the_batch_guard_fails_a_run_with_any_summary_value_not_finite(column, value):
    # the guard itself on hand-made columns: three sound runs, one value of run 1 broken
    from evtherm.guards import BATCH_FINITE, finish_batch

    columns = {name: np.full(3, 20.0) for name in BATCH_FINITE}
    columns["soc_initial_pct"] = np.array([90.0, 90.0, 100.0])
    columns["soc_final_pct"] = np.array([80.0, 80.0, 100.5])
    columns["status"] = np.array(["complete"] * 3, dtype=object)
    columns[column][1] = value
    finish_batch(columns)
    assert columns["status"].tolist() == ["complete", "numerical_failure", "complete"]
    assert columns["soc_out_of_range"].tolist() == [False, False, True]


def test_3_check_is_not_consistent_for_an_unstable_euler_step():
    report = check_params(load_params().with_values({"thermal.heat_capacity_J_K": 1.0}))
    assert not report.consistent
    assert any("explicit Euler" in p and "eta*dt" in p for p in report.problems)
    assert check_params(load_params()).consistent  # the preset: eta*dt ~ 5e-5


def test_3_check_flags_a_falling_voltage_curve():
    falling = {"type": "table", "soc_pct": [0.0, 50.0, 100.0], "voltage_V": [400.0, 350.0, 390.0]}
    report = check_params(load_params().with_values({"battery.voltage_curve": falling}))
    assert any("voltage_curve" in p and "falls" in p for p in report.problems)


# --------------------------------------------------------------------------------------------
# 4. out-of-range states
# --------------------------------------------------------------------------------------------
def test_4_soc_above_100_is_a_named_warning():
    # downhill at full: regeneration charges a full pack (the limit itself is issue 11's)
    n = 600
    cyc = Cycle(np.arange(n, dtype=float), np.full(n, 20.0), grade=np.full(n, -0.08))
    result = simulate(cyc, paper_leaf(), soc0_pct=99.9)  # no charge limit: SOC can pass 100
    assert result.timeseries["soc_pct"].max() > 100.0
    assert any(w.startswith("soc_above_100:") for w in result.warnings)


def test_4_a_batch_marks_the_run_whose_soc_passes_100():
    # the same downhill at full, next to a level drive whose SOC stays inside [0, 100]: the
    # batch's soc_out_of_range holds the SOC's own bounds (its initial and final value)
    n = 600
    downhill = Cycle(np.arange(n, dtype=float), np.full(n, 20.0), grade=np.full(n, -0.08),
                     name="downhill")  # fmt: skip
    level = Cycle(np.arange(n, dtype=float), np.full(n, 20.0), name="level")
    res = simulate_batch([downhill, level], paper_leaf(), soc0_pct=99.9)
    final = res.summary["soc_final_pct"].to_numpy()
    assert final[0] > 100.0 and 0.0 < final[1] < 99.9  # the premise, from the kernel's rows
    assert res.summary["soc_out_of_range"].tolist() == [True, False]
    assert list(res.summary.columns)[-1] == "soc_out_of_range"
    assert res.summary["status"].tolist() == ["complete", "complete"]


@pytest.mark.parametrize("ambient", [-300.0, 5000.0])
def test_4_an_ambient_column_out_of_range_is_refused_even_with_t0(tmp_path, ambient):
    path = tmp_path / "drive.csv"
    path.write_text(f"time_s,speed_mps,ambient_C\n0,1,20\n1,2,{ambient}\n2,3,20\n")
    with pytest.raises(InputError, match=r"drive.csv: ambient_C = .* at row 1"):
        simulate(str(path), "nissan-leaf-2013", t0_C=20.0)


def test_4_a_grade_of_1e308_is_refused_not_flat():
    with pytest.raises(InputError, match="grade = 1e\\+308 at row 1"):
        Cycle(np.arange(3.0), np.ones(3), grade=[0.0, 1e308, 0.0])


def test_4_check_refuses_a_1e300_kg_car():
    report = check_params(load_params().with_values({"vehicle.mass_kg": 1e300}))
    assert not report.consistent
    assert any("vehicle.mass_kg = 1e+300" in p for p in report.problems)


# --------------------------------------------------------------------------------------------
# 5. tracebacks that were exit 1
# --------------------------------------------------------------------------------------------
@pytest.mark.parametrize("value", ["", "none"])
def test_5_an_empty_value_for_a_required_key(tmp_path, monkeypatch, capsys, value):
    code, _, err = cli(tmp_path, monkeypatch, capsys, "simulate", "--no-figures",
                       "--set", f"vehicle.mass_kg={value}")  # fmt: skip
    assert code == 2
    one_line_error(err, "vehicle.mass_kg")
    write_toml(tmp_path / "p.toml", '[vehicle]\nmass_kg = ""\n')
    code, _, err = cli(tmp_path, monkeypatch, capsys, "check", "--params", "p.toml")
    assert code == 2
    one_line_error(err, "p.toml: vehicle.mass_kg")


@pytest.mark.parametrize(("body", "fragment"), [
    ('kind = "cold-start"\n[preheat]\ndt_s = 0\n', "preheat.dt_s = 0"),
    ('kind = "cold-start"\n[preheat]\nduration_s = 1e308\n', "preheat.duration_s = 1e+308"),
    ('kind = "climate"\n[limits]\ntemperature_high_C = "x"\n', "limits.temperature_high_C"),
    ('kind = "climate"\n[drive]\nsoc0_pct = "full"\n', "drive.soc0_pct = 'full'"),
    ('kind = "fast-charge"\n[charge]\ndt_s = -1\n', "charge.dt_s = -1"),
])  # fmt: skip
def test_5_bad_numbers_in_a_scenario(tmp_path, monkeypatch, capsys, body, fragment):
    write_toml(tmp_path / "s.toml", body)
    code, _, err = cli(tmp_path, monkeypatch, capsys, "study", "s.toml", "--no-figures")
    assert code == 2
    one_line_error(err, f"s.toml: {fragment}")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["s.toml"]


def test_5_charge_cp_with_an_overflowing_curve(tmp_path, monkeypatch, capsys):
    write_toml(
        tmp_path / "p.toml",
        '[battery.voltage_curve]\ntype = "scaled-soc"\n'
        "coefficients = [1e308, 1e308, 1e308, 1e308, 1e308, 1e308, 1e308, 1e308]\n",
    )
    code, _, err = cli(tmp_path, monkeypatch, capsys, "charge", "--mode", "cp", "--power-kw",
                       "50", "--params", "p.toml", "--no-figures")  # fmt: skip
    assert code == 2
    one_line_error(err, "battery.voltage_curve")


# --------------------------------------------------------------------------------------------
# 6. stale staging and lock files; SIGTERM and SIGHUP
# --------------------------------------------------------------------------------------------
def _wait_claimed(proc: subprocess.Popen, lock: Path) -> None:
    _signal_at(proc, "computing", None)  # the claim is made before the run starts
    assert lock.exists()


@pytest.mark.parametrize("at", ["main", "computing"])
@pytest.mark.parametrize(("sig", "code", "word"), [(signal.SIGTERM, 143, "terminated"),
                                                   (signal.SIGHUP, 129, "hung up")])  # fmt: skip
def test_6_sigterm_and_sighup_end_like_ctrl_c(tmp_path, sig, code, word, at):
    """At ``main`` the command's modules are still loading (the handlers were installed too
    late: the signal killed the run without a word, or was lost where the parent ignores it
    and the run went on to exit 0); at ``computing`` the kernel runs (or compiles)."""
    proc = _start(tmp_path, "run")
    _signal_at(proc, at, sig)
    _, err = proc.communicate(timeout=120)
    assert proc.returncode == code, err
    assert [ln for ln in err.strip().splitlines() if not ln.startswith(MARKER)] == [
        f"evtherm: {word} ({signal.Signals(sig).name}); no partial output was kept"
    ]
    assert sorted(p.name for p in tmp_path.iterdir()) == []


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGHUP])
def test_6_a_signal_whose_exception_is_lost_still_stops_the_run(tmp_path, monkeypatch, capsys,
                                                                sig):  # fmt: skip
    """The handler's exception raised inside a callback from C (a ``__del__`` here; during a
    cold compile, llvmlite's ctypes callback ``_raw_object_cache_notify`` was seen) is printed
    as "Exception ignored" and lost; the run must still stop before its results are
    published, with the signal's exit code (it exited 0 with its results published)."""
    import gc

    from evtherm import cli as cli_package
    from evtherm.cli.common import prepare_out, write_outputs

    class SignalledOnCollection:
        def __del__(self):
            os.kill(os.getpid(), sig)  # the handler runs here, inside __del__
            for _ in range(100):  # bytecodes: the handler's turn comes in this loop
                pass

    def command(args):
        folder = prepare_out("run", False, ["a.txt"])
        SignalledOnCollection()  # collected at once (reference count 0): __del__ runs
        gc.collect()
        write_outputs(folder, {"a.txt": lambda path: path.write_text("results\n")})
        return 0

    lost = []
    monkeypatch.setattr(sys, "unraisablehook", lambda info: lost.append(info.exc_type))
    monkeypatch.setitem(cli_package.COMMANDS, "cycles", command)
    previous = {s: signal.getsignal(s) for s in (signal.SIGINT, signal.SIGHUP)}
    # an xdist worker may ignore both, and the command line leaves an ignored signal ignored
    signal.signal(signal.SIGINT, signal.default_int_handler)
    signal.signal(signal.SIGHUP, signal.SIG_DFL)  # main installs its handler before the command
    try:
        code, _, err = cli(tmp_path, monkeypatch, capsys, "cycles")
    finally:
        for s, handler in previous.items():
            signal.signal(s, handler)
    assert lost and issubclass(lost[0], KeyboardInterrupt)  # lost: what the test is about
    assert code == 128 + int(sig), err
    assert sorted(p.name for p in tmp_path.iterdir()) == []


def test_6_a_command_that_handles_the_interrupt_keeps_its_own_message(tmp_path, monkeypatch,
                                                                      capsys):  # fmt: skip
    """``sweep`` catches the interrupt itself (its chunks are whole: "continue with --resume")
    and returns 130; the request recorded by the handler must not add a second message."""
    from evtherm import cli as cli_package

    def command(args):
        try:
            os.kill(os.getpid(), signal.SIGINT)
            for _ in range(1000):  # the handler runs in this loop
                pass
        except KeyboardInterrupt:
            print("evtherm sweep: interrupted; continue with --resume", file=sys.stderr)
            return 130
        return 0

    monkeypatch.setitem(cli_package.COMMANDS, "cycles", command)
    previous = signal.getsignal(signal.SIGINT)
    signal.signal(signal.SIGINT, signal.default_int_handler)  # an xdist worker ignores it
    try:
        code, _, err = cli(tmp_path, monkeypatch, capsys, "cycles")
    finally:
        signal.signal(signal.SIGINT, previous)
    assert code == 130
    assert err.strip().splitlines() == ["evtherm sweep: interrupted; continue with --resume"]


def test_6_leftovers_of_a_killed_run_go_at_the_next_run(tmp_path, monkeypatch, capsys):
    proc = _start(tmp_path, "run")
    _wait_claimed(proc, tmp_path / ".run.evtherm-lock")
    proc.kill()
    proc.communicate(timeout=60)  # waits, and closes its pipes
    assert hidden(tmp_path)  # the lock file (and perhaps a staging folder) of the dead run
    code, _, _ = cli(tmp_path, monkeypatch, capsys, "simulate", "--no-figures", "--duration",
                     "60", "--out", "other")  # fmt: skip
    assert code == 0
    assert hidden(tmp_path) == []
    assert not (tmp_path / "run").exists()


# --------------------------------------------------------------------------------------------
# 7. FIFOs and folders named like data files
# --------------------------------------------------------------------------------------------
@pytest.mark.skipif(not hasattr(os, "mkfifo"), reason="needs FIFOs")
@pytest.mark.parametrize("name", ["trip.csv.gz", "trip.csv"])
@pytest.mark.parametrize("command", ["simulate", "fit"])
def test_7_a_fifo_is_refused_at_once(tmp_path, monkeypatch, capsys, name, command):
    os.mkfifo(tmp_path / name)
    argv = (["simulate", "--no-figures", "--cycle", name] if command == "simulate"
            else ["fit", name, "--out", "p.toml"])  # fmt: skip
    code, _, err = cli(tmp_path, monkeypatch, capsys, *argv)  # would block forever before
    assert code == 2
    one_line_error(err, f"{name}: a FIFO")


def test_7_a_folder_is_not_reported_as_not_found(tmp_path, monkeypatch, capsys):
    (tmp_path / "d.csv").mkdir()
    (tmp_path / "p.toml").mkdir()
    code, _, err = cli(tmp_path, monkeypatch, capsys, "simulate", "--cycle", "d.csv")
    one_line_error(err, "d.csv: a folder, not a cycle file")
    code, _, err = cli(tmp_path, monkeypatch, capsys, "check", "--params", "p.toml")
    one_line_error(err, "p.toml: a folder, not a parameter file")


# --------------------------------------------------------------------------------------------
# 8. messages that name the wrong thing or nothing
# --------------------------------------------------------------------------------------------
def test_8_a_full_disk_names_the_file(tmp_path, monkeypatch, capsys):
    from evtherm.cli import run as run_cli

    def full(*args, **kwargs):
        raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))

    monkeypatch.setattr(run_cli, "json_safe", lambda s: s)
    from evtherm import fileio

    monkeypatch.setattr(fileio, "write_columns_csv", full)  # the time series' CSV writer
    code, _, err = cli(tmp_path, monkeypatch, capsys, "simulate", "--no-figures",
                       "--duration", "60", "--out", "r")  # fmt: skip
    assert code == 2
    one_line_error(err, "r/timeseries.csv: cannot write: no space left on the device")
    assert sorted(p.name for p in tmp_path.iterdir()) == []


def test_8_out_under_a_file_is_named(tmp_path, monkeypatch, capsys):
    (tmp_path / "afile").write_text("x")
    code, _, err = cli(tmp_path, monkeypatch, capsys, "simulate", "--out", "afile/sub")
    assert code == 2
    one_line_error(err, "afile is a file, not a folder")


def test_8_messages_show_short_numbers(tmp_path):
    with pytest.raises(InputError) as info:
        simulate(constant_speed(50, 60), "nissan-leaf-2013", t0_C=np.float64(-300.0))
    assert str(info.value).startswith("t0_C = -300.0:")
    text = str(check_params(load_params().with_values({"vehicle.mass_kg": 1e300})).problems)
    assert "1e+300" in text and "0" * 30 not in text


def test_8_format_not_recognised_is_one_short_line(tmp_path):
    from evtherm.io import detect_format

    path = tmp_path / "odd.csv"
    path.write_text("alpha,beta\n1,2\n3,4\n")
    with pytest.raises(EvthermError) as info:
        detect_format(path)
    assert len(short(str(info.value))) < 200 and "\n" not in str(info.value)


def test_8_the_interpolation_hint_names_a_real_option(tmp_path, monkeypatch, capsys):
    path = tmp_path / "log.csv"
    rows = "\n".join(f"{t},{10 + t},{50 if t != 3 else ''},25" for t in range(8))
    path.write_text("time_s,speed_mps,current_A,temperature_C\n" + rows + "\n")
    code, _, err = cli(tmp_path, monkeypatch, capsys, "validate", "--preset",
                       "nissan-leaf-2013", "log.csv", "--out", "v")  # fmt: skip
    assert code == 2 and "--interpolate-gaps" in err
    code, _, err = cli(
        tmp_path,
        monkeypatch,
        capsys,
        "validate",
        "--preset",
        "nissan-leaf-2013",
        "log.csv",
        "--out",
        "v",
        "--interpolate-gaps",
        "5",
        "--no-figures",
    )
    assert code == 0, err


# --------------------------------------------------------------------------------------------
# 9. smaller items
# --------------------------------------------------------------------------------------------
def test_9_every_output_file_is_0644_under_umask_022(tmp_path, monkeypatch, capsys):
    old = os.umask(0o022)
    try:
        code, _, err = cli(tmp_path, monkeypatch, capsys, "simulate", "--duration", "60",
                           "--out", "r")  # fmt: skip
    finally:
        os.umask(old)
    assert code == 0, err
    modes = {p.name: stat.S_IMODE(p.stat().st_mode) for p in (tmp_path / "r").iterdir()}
    assert modes == {"run.png": 0o644, "summary.json": 0o644, "timeseries.csv": 0o644}
    assert stat.S_IMODE((tmp_path / "r").stat().st_mode) == 0o755


def test_9_the_atomic_writer_gives_0644(tmp_path):
    from evtherm.fileio import atomic_write_text

    old = os.umask(0o022)
    try:
        atomic_write_text(tmp_path / "p.toml", "x = 1\n")
    finally:
        os.umask(old)
    assert stat.S_IMODE((tmp_path / "p.toml").stat().st_mode) == 0o644


def test_9_out_empty_is_refused(tmp_path, monkeypatch, capsys):
    code, _, err = cli(tmp_path, monkeypatch, capsys, "simulate", "--out", "")
    assert code == 2
    one_line_error(err, "--out '': expected a folder name")
    assert list(tmp_path.iterdir()) == []


def test_9_a_file_named_evtherm_results_is_skipped(tmp_path, monkeypatch, capsys):
    (tmp_path / "evtherm-results").write_text("mine\n")
    code, out, err = cli(tmp_path, monkeypatch, capsys, "simulate", "--no-figures",
                         "--duration", "60")  # fmt: skip
    assert code == 0, err
    assert "evtherm-results-2/" in out
    assert (tmp_path / "evtherm-results").read_text() == "mine\n"


@pytest.mark.parametrize(("argv", "fragment"), [
    (["charge", "--c-rate", "1", "--limit", "nan"], "temperature_limit_C = nan"),
    (["charge", "--c-rate", "1", "--start-hour", "30"], "start_hour = 30"),
])  # fmt: skip
def test_9_charge_options_are_checked(tmp_path, monkeypatch, capsys, argv, fragment):
    code, _, err = cli(tmp_path, monkeypatch, capsys, *argv, "--no-figures")
    assert code == 2
    one_line_error(err, fragment)


@pytest.mark.parametrize(("extra", "fragment"), [
    (["--bound", "thermal.heat_capacity_J_K=1:1e9"], "not a free parameter"),
    (["--thermal-below", "nan"], "--thermal-below = nan"),
])  # fmt: skip
def test_9_fit_options_are_checked(tmp_path, monkeypatch, capsys, extra, fragment):
    path = tmp_path / "log.csv"
    rows = "\n".join(f"{t},{10 + t % 5},{50 + t % 7},{25 + t / 100}" for t in range(50))
    path.write_text("time_s,speed_mps,current_A,temperature_C\n" + rows + "\n")
    code, _, err = cli(tmp_path, monkeypatch, capsys, "fit", "log.csv", "--out", "p.toml",
                       *extra)  # fmt: skip
    assert code == 2
    one_line_error(err, fragment)
    assert not (tmp_path / "p.toml").exists()


def test_9_two_speed_columns_are_refused(tmp_path):
    path = tmp_path / "both.csv"
    path.write_text("time_s,speed_mps,speed_kmh\n0,1,3.6\n1,2,7.2\n2,3,10.8\n")
    with pytest.raises(InputError, match="2 speed columns"):
        simulate(str(path), "nissan-leaf-2013")


def test_9_a_gzipped_fastsim_schedule_reads_like_the_plain_one(tmp_path):
    import gzip

    text = "time_seconds,speed_meters_per_second,grade\n0,0,0\n1,2,0\n2,4,0.01\n3,5,0\n"
    (tmp_path / "s.csv").write_text(text)
    (tmp_path / "s.csv.gz").write_bytes(gzip.compress(text.encode()))
    from evtherm.cycles import load_cycle

    plain, zipped = load_cycle(str(tmp_path / "s.csv")), load_cycle(str(tmp_path / "s.csv.gz"))
    np.testing.assert_array_equal(plain.speed_mps, [0, 2, 4, 5])
    np.testing.assert_array_equal(zipped.speed_mps, plain.speed_mps)
    np.testing.assert_array_equal(zipped.grade, plain.grade)


def test_numerical_error_is_the_packages_own():
    from evtherm.errors import NumericalError

    assert issubclass(NumericalError, EvthermError)

"""Studies, scenario files and the charge/study commands (small sweeps, independent checks)."""

from __future__ import annotations

import copy
import json
from pathlib import Path

import numpy as np
import pytest

from evtherm.cli import main
from evtherm.errors import InputError
from evtherm.params import load_params
from evtherm.studies import CLIMATE_CAUSES, DEFAULTS, load_scenario, markdown_table, run_study
from modelsets import PAPER_TERMS

REPO = Path(__file__).resolve().parents[1]
BASE_VALUES = {
    **PAPER_TERMS,
    "thermal.heat_capacity_J_K": 200000.0,
    "thermal.conductance_W_K": 10.0,
    "thermal.resistance_ohm": 0.08,
    "thermal.entropic_V_K": 0.0096,
    "thermal.heat_offset_W": 0.0,
    "battery.resistance_ohm": 0.0,
    "battery.voltage_curve": None,  # the constant voltage below, whatever the preset has
    "battery.voltage_V": 360.0,
    "battery.capacity_Ah": 56.0,
    "battery.soc_floor_pct": 0.0,
}


@pytest.fixture(scope="module")
def base():
    return load_params("nissan-leaf-2013").with_values(BASE_VALUES)


@pytest.mark.parametrize("kind", sorted(DEFAULTS))
def test_scenario_files_are_the_built_in_scenarios(kind):
    assert load_scenario(REPO / "scenarios" / f"{kind}.toml") == DEFAULTS[kind]


def small(kind: str, **changes) -> dict:
    s = copy.deepcopy(DEFAULTS[kind])
    for path, value in changes.items():
        table, key = path.split(".")
        s[table][key] = value
    return s


def test_climate_without_btms_range_does_not_depend_on_ambient(base):
    """Off = the paper's model, whose current does not depend on temperature (constant U)."""
    s = small("climate", **{"sweep.ambient_C": [-20.0, 25.0, 45.0], "drive.duration_s": 20000.0})
    s["drive"]["precondition"] = 0.0  # soaked: the premise below
    study = run_study(s, base)
    tab = study.table
    tab = tab[tab["hvac"] == "off"]
    off, on = tab[tab["btms"] == "off"], tab[tab["btms"] == "on"]
    assert np.ptp(off["range_km"]) == 0.0 and np.all(off["btms_energy_kWh"] == 0.0)
    assert set(off["range_basis"]) == {"reached"}
    # a run to empty ends at the floor: the table says 0 %, not the last step's -0.01 %
    assert np.all(tab["soc_final_pct"] == 0.0)
    # to empty at constant voltage the pack delivers SOC_0*Ah*U, BTMS or not (one step of overshoot)
    np.testing.assert_allclose(tab["energy_kWh"], 0.97 * 56 * 360 / 1000, rtol=2e-4)
    # heating at -20 C and cooling at 45 C cost range; at 25 C the BTMS stays off
    r = dict(zip(on["ambient_C"], on["range_km"], strict=True))
    r_off = off["range_km"].iloc[0]
    assert r[-20.0] < r[45.0] < r_off and r[25.0] == r_off
    # and they keep the pack nearer its band: less time outside the limits
    assert on["time_below_low_s"].iloc[0] < off["time_below_low_s"].iloc[0]
    assert on["time_above_high_s"].iloc[2] < off["time_above_high_s"].iloc[2]


def test_fast_charge_time_is_capacity_arithmetic_and_cooling_lowers_the_peak(base):
    s = small("fast-charge", **{"sweep.c_rate": [1.0, 3.0], "sweep.cooling_power_W": [0.0, 2000.0]})
    s["charge"]["mode"] = "cc"
    tab = run_study(s, base).table
    # 10 -> 80 % of the capacity at I = C*Ah takes 0.7/C hours
    np.testing.assert_allclose(tab["charge_time_min"], 0.7 * 60 / tab["c_rate"], rtol=1e-9)
    peak = tab.set_index(["c_rate", "cooling_power_W"])["temperature_max_C"]
    assert peak[(3.0, 2000.0)] < peak[(3.0, 0.0)]
    assert peak[(1.0, 0.0)] < peak[(3.0, 0.0)]


def test_cold_start_energy_balances(base):
    s = small("cold-start", **{"drive.duration_s": 600.0, "preheat.duration_s": 1800.0})
    study = run_study(s, base)
    tab = study.table.set_index("case")
    ts = study.timeseries
    btms = base.with_values({f"btms.{k}": v for k, v in s["btms"].items()})
    th = btms.thermal
    # grid pre-heat: the heat into the pack over the parked window is the grid energy * COP
    # minus the loss to the ambient (battery current zero: no Joule or entropic heat)
    part = ts[(ts["case"] == "pre-heat from grid") & (ts["phase"] == "parked")]
    t, temp = part["time_s"].to_numpy(), part["temperature_C"].to_numpy()
    stored_J = th.heat_capacity_J_K * (tab.loc["pre-heat from grid", "temperature_departure_C"]
                                       - s["ambient"]["spec"])  # fmt: skip
    t_end = np.append(t, s["preheat"]["duration_s"])
    temp_end = np.append(temp, tab.loc["pre-heat from grid", "temperature_departure_C"])
    loss_J = np.trapezoid(th.conductance_W_K * (temp_end - s["ambient"]["spec"]), t_end)
    heat_J = tab.loc["pre-heat from grid", "grid_energy_kWh"] * 3.6e6 * btms.btms.cop_heating
    assert stored_J == pytest.approx(heat_J - loss_J, rel=1e-3)
    assert tab.loc["pre-heat from grid", "soc_departure_pct"] == s["drive"]["soc0_pct"]
    # pack pre-heat: the SOC drop while parked is the heater energy at the constant voltage
    drop = s["drive"]["soc0_pct"] - tab.loc["pre-heat from pack", "soc_departure_pct"]
    parked = ts[(ts["case"] == "pre-heat from pack") & (ts["phase"] == "parked")]
    heater_Wh = float(np.sum(parked["btms_power_W"].to_numpy() * 1.0)) / 3600
    assert drop == pytest.approx(100 * heater_Wh / 360 / 56, rel=1e-9)
    # no BTMS: nothing spent on heat, and the pack stays cold
    assert tab.loc["no BTMS", "btms_energy_kWh"] == 0.0
    assert tab.loc["no BTMS", "temperature_departure_C"] == s["ambient"]["spec"]
    assert tab.loc["pre-heat from grid", "time_below_low_drive_s"] == 0.0
    assert tab.loc["heat while driving", "time_below_low_drive_s"] > 0.0


@pytest.mark.parametrize(
    "doc, message",
    [
        ({"kind": "weather"}, "expected one of"),
        ({"kind": "climate", "sweeps": {}}, "did you mean 'sweep'"),
        ({"kind": "climate", "sweep": {"ambient_C": "hot"}}, "list of numbers"),
        ({"kind": "climate", "drive": {"cycles": "udds"}}, "did you mean 'cycle'"),
        ({"kind": "climate", "btms": {"heating_power": 1.0}}, "heating_power_W"),
        ({"kind": "cold-start", "cases": ["warm"]}, "unknown case"),
        ({"kind": "fast-charge", "charge": {"mode": "cp"}}, "cc or cccv"),
    ],
)
def test_bad_scenarios_say_what_is_wrong(doc, message):
    with pytest.raises(InputError, match=message):
        load_scenario(doc)


def test_markdown_table():
    import pandas as pd

    text = markdown_table(pd.DataFrame({"a": [1.234, None], "b": ["x", "y"]}))
    assert text.splitlines() == ["| a | b |", "| --- | --- |", "| 1.23 | x |", "| n/a | y |"]


def test_study_command_writes_table_figure_and_json(tmp_path, capsys):
    scenario = tmp_path / "mini.toml"
    scenario.write_text(
        'kind = "climate"\n[sweep]\nambient_C = [-10.0, 40.0]\n[drive]\nduration_s = 1800.0\n'
    )
    out = tmp_path / "out"
    code = main(["study", str(scenario), "--out", str(out), "--set", "thermal.conductance_W_K=10"])
    assert code == 0
    names = {p.name for p in out.iterdir()}
    assert names == {"study-mini.csv", "study-mini.md", "study-mini.json", "study-mini.png"}
    doc = json.loads((out / "study-mini.json").read_text())
    # 2 ambients x climate control off/on x BTMS off/on
    assert len(doc["table"]) == 8 and doc["scenario"]["sweep"]["ambient_C"] == [-10.0, 40.0]
    assert "| ambient_C | hvac | btms |" in capsys.readouterr().out
    # a second run into the same folder refuses without --force
    assert main(["study", str(scenario), "--out", str(out)]) == 2


def test_charge_command(tmp_path, capsys):
    out = tmp_path / "charge"
    code = main(["charge", "--mode", "cc", "--c-rate", "2", "--soc0", "20", "--target", "80",
                 "--out", str(out), "--no-figures"])  # fmt: skip
    assert code == 0
    summary = json.loads((out / "summary.json").read_text())
    assert summary["charge_time_s"] == pytest.approx(0.6 / 2 * 3600, rel=1e-9)
    assert "ended at target SOC" in capsys.readouterr().out
    assert main(["charge", "--mode", "cp", "--out", str(tmp_path / "x")]) == 2
    assert main(["study", "weather"]) == 2


def test_climate_responses_make_the_cold_cost_range_and_split_it_by_cause(base):
    """Issue 11: with the responses on, BTMS off, range falls in the cold, and the split holds:
    off -> the paper everywhere; the air-density share has the sign of rho(T) - rho_const."""
    s = small("climate", **{"sweep.ambient_C": [-20.0, 21.0, 45.0], "drive.duration_s": 20000.0})
    s["sweep"]["hvac"] = ["off"]
    off_study = run_study(s, base)
    off = off_study.table[off_study.table["btms"] == "off"]
    assert (off["range_terms_off_km"] == off["range_km"]).all()
    for name, _ in CLIMATE_CAUSES:
        assert (off[f"range_loss_{name}_km"] == 0.0).all()
    responses = base.with_values({
        "battery.resistance_ohm": 0.1, "battery.activation_energy_J_mol": 30000.0,
        "battery.cutoff_voltage_V": 300.0, "battery.charge_power_limit_W": 40000.0,
        "vehicle.air_density_from_ambient": 1.0,
    })  # fmt: skip
    tab = run_study(s, responses).table
    off = tab[tab["btms"] == "off"].set_index("ambient_C")
    assert off.loc[-20.0, "range_km"] < off.loc[21.0, "range_km"]
    losses = [f"range_loss_{name}_km" for name, _ in CLIMATE_CAUSES]
    np.testing.assert_allclose(
        off[losses].sum(axis=1), off["range_terms_off_km"] - off["range_km"], atol=1e-9
    )
    # rho = 101325/(287.05*(T + 273)) equals the constant 1.2 kg/m^3 at T = 21.2 C
    assert off.loc[-20.0, "range_loss_air_density_km"] > 0
    assert off.loc[45.0, "range_loss_air_density_km"] < 0
    assert abs(off.loc[21.0, "range_loss_air_density_km"]) < 0.1
    assert off.loc[-20.0, "range_loss_resistance_km"] > off.loc[45.0, "range_loss_resistance_km"]

"""Derive the Nissan Leaf pack parameters from the ORNL 2013 Leaf cell tests.

Usage (from the project root)::

    python3 scripts/derive_leaf_preset.py --data ../shared/data/leaf-cell-ornl \\
        --out docs/figures

Reads the data in place (it is never copied), prints every derived number, writes the figures
``leaf-ocv.png``, ``leaf-resistance.png`` and ``leaf-heat.png`` to ``--out``, and prints a TOML
snippet for the preset. The method is described in ``docs/leaf-preset.md``.

Data: ORNL battery-cell data (Wiggins, Allu, Wang), doi 10.5281/zenodo.2580327, MIT licence.
Cell: 2013 Nissan Leaf (AESC), LiMn2O4-LiNiO2 / graphite laminate, 33.1 Ah nominal, 0.799 kg.
Pack: 96 cells in series x 2 in parallel (192 cells).

Sign convention: the Bitrode files log discharge current as negative; it is turned positive on
load (``../shared/docs/model-notes.md``, Conventions).
"""

from __future__ import annotations

import argparse
import json
import sys
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pandas as pd

try:
    from evtherm import battery
except ImportError:  # running from a source checkout without an installed package
    sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "src"))
    from evtherm import battery

N_SERIES = 96
N_PARALLEL = 2
N_CELLS = N_SERIES * N_PARALLEL
CELL_MASS_KG = 0.799
CELL_NOMINAL_AH = 33.1
PAPER_USABLE_AH = 56.0
GAS_CONSTANT = 8.314  # J/(mol K), as in the model's Arrhenius factor
KELVIN = 273.15  # exact offset for the data analysis (the model's 273 is its own convention)
SECONDS_PER_HOUR = 3600.0
LVM_SAMPLE_S = 3.0  # the .lvm files have no time column; 3 s per sample (ORNL's own reader)
OCV_GRID_PCT = np.linspace(0.0, 100.0, 401)
TABLE_POINTS = 21
EPSILON = battery.DEFAULT_EPSILON
EPSILON_SCAN = (0.05, 0.075, 0.1, 0.125, 0.15, 0.175, 0.2, 0.25)
#: C/15 cycles used for the OCV: 2 to 6 share one voltage-path offset (see derive_ocv)
OCV_CYCLES = (2, 3, 4, 5, 6)
HPPC_FILES = {
    10.0: "NissanLeaf-cell-Low-Current-HPPC-10C.csv",
    25.0: "NissanLeaf-cell-Low-Current-HPPC-25C-2.csv",
    40.0: "NissanLeaf-cell-Low-Current-HPPC-40C-1.csv",
}
HPPC_DISCHARGE_STEP = 6  # 30 A, 30 s discharge pulse
HPPC_CHARGE_STEP = 8  # 22.5 A, 10 s charge ("regen") pulse
RATE_FILES = {
    "1C": ("1C-Discharge-Bitrode-data.csv", "Temperature-1C-discharge.lvm"),
    "2C": ("2C-Discharge-Bitrode-data.csv", "Temperature-2C-discharge.lvm"),
    "3C": ("3C-Discharge-Bitrode-data.csv", "Temperature-3C-discharge.lvm"),
}
MODULE_FILES = {
    "0.3C": "module123-irdischarge-65ah-0_3c.csv",
    "1C": "module123-irdischarge-65ah-1_0c.csv",
    "2C": "module123-irdischarge-65ah-2_0c.csv",
    "2.75C": "module123-irdischarge-65ah-2_75c.csv",
}
MODULE_SERIES_GROUPS = 6  # three Leaf modules of 2s2p in series: six 2P groups
#: SOC band over which resistances are summarised [%]
R_BAND_PCT = (15.0, 92.0)
#: SOC band over which the entropic coefficient is averaged to one number [%]
ENTROPIC_BAND_PCT = (10.0, 95.0)
#: Residual relaxation of the HPPC 1 h rests that may differ between 10 and 40 C [V]: their last
#: 15 min still move by up to 5 mV/h, i.e. about 1 mV left at the end (docs/leaf-preset.md (d))
HPPC_RELAX_V = 1.0e-3
HEAT_WINDOW_SAMPLES = 50  # 150 s windows for the heat-balance regression
ENTROPIC_KNOTS_PCT = np.array([0.0, 20.0, 40.0, 60.0, 80.0, 100.0])
BITRODE_COLUMNS = [
    "exclude",
    "time_s",
    "cycle",
    "loop1",
    "loop2",
    "loop3",
    "step",
    "step_time_s",
    "current_A",
    "voltage_V",
    "power_W",
    "capacity_Ah",
    "energy_Wh",
    "mode",
    "flag",
]


# --------------------------------------------------------------------------------------------
# Loading
# --------------------------------------------------------------------------------------------
def load_bitrode(path: Path) -> pd.DataFrame:
    """A Bitrode cell file (with or without its header row); current positive in discharge."""
    raw = pd.read_csv(path, header=None, low_memory=False, dtype=str)
    if str(raw.iloc[0, 0]).strip().lower() == "exclude":
        raw = raw.iloc[1:]
    raw = raw.iloc[:, : len(BITRODE_COLUMNS)].copy()
    raw.columns = BITRODE_COLUMNS
    df = pd.DataFrame(
        {
            "time_s": pd.to_numeric(raw["time_s"]),
            "cycle": pd.to_numeric(raw["cycle"]).astype(int),
            "step": pd.to_numeric(raw["step"]).astype(int),
            "current_A": -pd.to_numeric(raw["current_A"]),  # Bitrode: discharge negative
            "voltage_V": pd.to_numeric(raw["voltage_V"]),
            "mode": raw["mode"].str.strip(),
            "flag": raw["flag"].fillna("").str.strip(),
        }
    ).reset_index(drop=True)
    df["segment"] = (
        (df[["cycle", "step", "mode"]] != df[["cycle", "step", "mode"]].shift()).any(axis=1)
    ).cumsum()
    return df


def load_lvm(path: Path) -> pd.DataFrame:
    """Thermocouples TC1 (tabs), TC2 (middle), TC3 (bottom), TC4 (ambient) [C] every 3 s.

    The files have no header and no time column; the first column is empty. Sample ``k`` is
    taken at ``3 k`` seconds from the start of the Bitrode record (ORNL's reader does the same;
    the record lengths agree to 0.1 % for 1C and 2C).
    """
    raw = pd.read_csv(path, sep="\t", header=None).iloc[:, 1:5].to_numpy(float)
    df = pd.DataFrame(raw, columns=["tc1_C", "tc2_C", "tc3_C", "tc4_C"])
    df.insert(0, "time_s", np.arange(raw.shape[0]) * LVM_SAMPLE_S)
    return df


def segments(df: pd.DataFrame) -> pd.DataFrame:
    """One row per contiguous (cycle, step, mode) block: first and last row index."""
    g = df.groupby("segment")
    return pd.DataFrame(
        {
            "first": g.apply(lambda s: s.index[0], include_groups=False),
            "last": g.apply(lambda s: s.index[-1], include_groups=False),
            "cycle": g["cycle"].first(),
            "step": g["step"].first(),
            "mode": g["mode"].first(),
        }
    )


def charge_Ah(df: pd.DataFrame) -> np.ndarray:
    """Cumulative discharge [Ah] by Ah counting (each sample's current over the interval before
    it: the Bitrode logs at the end of the interval)."""
    dt = np.diff(df["time_s"].to_numpy(), prepend=df["time_s"].iloc[0])
    return np.cumsum(df["current_A"].to_numpy() * dt) / SECONDS_PER_HOUR


# --------------------------------------------------------------------------------------------
# (a) Open-circuit voltage from the C/15 cycling
# --------------------------------------------------------------------------------------------
@dataclass
class OcvResult:
    soc_pct: np.ndarray  # grid
    per_cycle_V: np.ndarray  # (n_cycles, n_grid): branch average per cycle, cell
    mean_V: np.ndarray  # cell OCV on the grid
    branches: list[dict]  # per cycle: soc and IR-corrected voltages of both branches
    path_resistance_ohm: dict[int, float]
    capacity_Ah: dict[int, tuple[float, float]]  # discharge, charge
    half_gap_mV: dict[int, float]  # median half-difference of corrected branches, 10..90 %
    all_steps: list[tuple[int, str, float]]  # (segment, transition, apparent R [ohm])
    step_jump: tuple[float, float, int] | None  # (Ah, mV, cycle) of a step in the V path


def derive_ocv(cycling: pd.DataFrame) -> OcvResult:
    """Cell OCV: average of the IR-corrected C/15 charge and discharge branches."""
    seg = segments(cycling)
    t = cycling["time_s"].to_numpy()
    cur = cycling["current_A"].to_numpy()
    volt = cycling["voltage_V"].to_numpy()
    # apparent series resistance of the voltage path at every current step: dV/dI over 1 s
    steps = []
    for k, row in seg.iterrows():
        i = row["first"]
        if i == 0:
            continue
        d_i = cur[i] - cur[i - 1]
        if abs(d_i) > 0.1 and t[i] - t[i - 1] <= 1.5:
            steps.append(
                (int(k), f"{seg.loc[k - 1, 'mode']}->{row['mode']}", -(volt[i] - volt[i - 1]) / d_i)
            )
    per_cycle, branches, r_path, caps, gaps = [], [], {}, {}, {}
    for cyc in OCV_CYCLES:
        dch = seg[(seg["cycle"] == cyc) & (seg["mode"] == "DCHG")].iloc[0]
        chg = seg[(seg["cycle"] == cyc) & (seg["mode"] == "CHRG")].iloc[0]
        k_d, k_c = dch.name, chg.name
        r_vals = [r for (k, _, r) in steps if k in (k_d, k_d + 1, k_c)]
        r = float(np.mean(r_vals))
        r_path[cyc] = r
        sl_d = slice(dch["first"], dch["last"] + 1)
        sl_c = slice(chg["first"], chg["last"] + 1)
        q_d = charge_Ah(cycling.iloc[sl_d])
        q_c = -charge_Ah(cycling.iloc[sl_c])
        cap_d, cap_c = float(q_d[-1]), float(q_c[-1])
        caps[cyc] = (cap_d, cap_c)
        soc_d = 100.0 * (1.0 - q_d / cap_d)
        soc_c = 100.0 * q_c / cap_c
        # U = V + i R (i > 0 discharge, < 0 charge): removes the path drop from both branches
        u_d = volt[sl_d] + cur[sl_d] * r
        u_c = volt[sl_c] + cur[sl_c] * r
        order = np.argsort(soc_d)
        ud_g = np.interp(OCV_GRID_PCT, soc_d[order], u_d[order])
        uc_g = np.interp(OCV_GRID_PCT, soc_c, u_c)
        per_cycle.append(0.5 * (ud_g + uc_g))
        mid = (OCV_GRID_PCT >= 10.0) & (OCV_GRID_PCT <= 90.0)
        gaps[cyc] = float(np.median(0.5 * (uc_g - ud_g)[mid]) * 1e3)
        branches.append(
            {
                "cycle": cyc,
                "soc_d": soc_d,
                "u_d": u_d,
                "soc_c": soc_c,
                "u_c": u_c,
                "raw_d": volt[sl_d],
                "raw_c": volt[sl_c],
            }
        )
    # a change of the voltage path inside one step: compare the discharge of the first cycle
    # after OCV_CYCLES with the last of them, on a common Ah axis
    jump = None
    later = seg[(seg["cycle"] == OCV_CYCLES[-1] + 1) & (seg["mode"] == "DCHG")]
    ref = seg[(seg["cycle"] == OCV_CYCLES[-1]) & (seg["mode"] == "DCHG")]
    if len(later) and len(ref):
        curves = []
        for row in (ref.iloc[0], later.iloc[0]):
            sl = slice(row["first"], row["last"] + 1)
            curves.append((charge_Ah(cycling.iloc[sl]), volt[sl]))
        q_grid = np.arange(1.0, min(curves[0][0][-1], curves[1][0][-1]) - 1.0, 0.05)
        diff = np.interp(q_grid, *curves[1]) - np.interp(q_grid, *curves[0])
        j = int(np.argmin(np.gradient(diff)))
        before = np.median(diff[max(0, j - 60) : max(1, j - 10)])
        after = np.median(diff[j + 10 : j + 60])
        jump = (float(q_grid[j]), float((after - before) * 1e3), int(OCV_CYCLES[-1] + 1))
    pc = np.asarray(per_cycle)
    return OcvResult(OCV_GRID_PCT, pc, pc.mean(axis=0), branches, r_path, caps, gaps, steps, jump)


def fit_pack_curves(ocv: OcvResult) -> dict:
    """Pack curve = 96 x cell; scaled-SOC and 21-point table fits, with their errors."""
    soc = np.tile(ocv.soc_pct, ocv.per_cycle_V.shape[0])
    u_pack = N_SERIES * ocv.per_cycle_V.ravel()
    mean_pack = N_SERIES * ocv.mean_V
    scan = {}
    for eps in EPSILON_SCAN:
        c = battery.fit_scaled_soc(soc, u_pack, epsilon=eps)
        scan[eps] = c.fit_report.rmse_V
    scaled = battery.fit_scaled_soc(soc, u_pack, epsilon=EPSILON)
    table = battery.fit_table(soc, u_pack, n_knots=TABLE_POINTS)
    out = {"scaled": scaled, "table": table, "epsilon_scan": scan}
    for name, c in (("scaled", scaled), ("table", table)):
        r = mean_pack - c.open_circuit_V(ocv.soc_pct)
        mid = (ocv.soc_pct >= 10.0) & (ocv.soc_pct <= 95.0)
        out[name + "_vs_mean"] = {
            "rmse_V": float(np.sqrt(np.mean(r**2))),
            "max_abs_V": float(np.max(np.abs(r))),
            "soc_at_max_pct": float(ocv.soc_pct[np.argmax(np.abs(r))]),
            "max_abs_10_95_V": float(np.max(np.abs(r[mid]))),
        }
    scatter = N_SERIES * (ocv.per_cycle_V - ocv.mean_V)
    out["cycle_scatter_rms_V"] = float(np.sqrt(np.mean(scatter**2)))
    return out


# --------------------------------------------------------------------------------------------
# (b) DC resistance from the HPPC pulses
# --------------------------------------------------------------------------------------------
def derive_hppc(data: Path, q_ref_Ah: float) -> tuple[pd.DataFrame, dict[float, float]]:
    """Pulse resistances and rest voltages at 10, 25, 40 C.

    The reference voltage is the last rest sample before a pulse (1 h rest before a discharge
    pulse; 40 s after the discharge pulse for the charge pulse). ``R_x = (V_ref - V(x))/I``
    with ``x`` counted from that sample (the first pulse sample is 0.5 s after it). SOC is by
    Ah counting from the full state at the start of the pulse sequence, on the C/15 capacity
    ``q_ref_Ah`` so that it matches the OCV curve's SOC scale.
    """
    rows = []
    totals = {}
    for temp_C, name in HPPC_FILES.items():
        df = load_bitrode(data / name)
        seg = segments(df)
        t = df["time_s"].to_numpy()
        cur = df["current_A"].to_numpy()
        volt = df["voltage_V"].to_numpy()
        first = int(seg[seg["step"] == HPPC_DISCHARGE_STEP]["first"].iloc[0])
        q = charge_Ah(df)
        q = q - q[first - 1]
        totals[temp_C] = float(q[-1])
        for _, row in seg[seg["step"] == HPPC_DISCHARGE_STEP].iterrows():
            i0, i1 = int(row["first"]), int(row["last"])
            v_ref = volt[i0 - 1]
            tp = t[i0 : i1 + 1] - t[i0 - 1]
            vp = volt[i0 : i1 + 1]
            ip = float(np.median(cur[i0 : i1 + 1]))
            rec = {
                "temperature_C": temp_C,
                "soc_pct": 100.0 * (1.0 - q[i0 - 1] / q_ref_Ah),
                "rest_V": v_ref,
                "pulse_A": ip,
            }
            for tag, x in (("0.5s", 0.5), ("1s", 1.0), ("10s", 10.0), ("30s", tp[-1])):
                rec[f"R_{tag}_ohm"] = (v_ref - float(np.interp(x, tp, vp))) / ip
            # the charge pulse that follows (after 40 s rest)
            nxt = seg[(seg["first"] > i1) & (seg["step"] == HPPC_CHARGE_STEP)]
            if len(nxt):
                j0, j1 = int(nxt["first"].iloc[0]), int(nxt["last"].iloc[0])
                tc = t[j0 : j1 + 1] - t[j0 - 1]
                vc = volt[j0 : j1 + 1]
                ic = cur[j0 : j1 + 1]
                for tag, x in (("1s", 1.0), ("10s", tc[-1])):
                    i_x = float(np.interp(x, tc, ic))
                    rec[f"Rchg_{tag}_ohm"] = (float(np.interp(x, tc, vc)) - volt[j0 - 1]) / -i_x
                rec["chg_A_max"] = float(-ic.min())
            rows.append(rec)
    return pd.DataFrame(rows), totals


def summarise_resistance(hppc: pd.DataFrame) -> dict:
    band = (hppc["soc_pct"] >= R_BAND_PCT[0]) & (hppc["soc_pct"] <= R_BAND_PCT[1])
    out = {}
    for temp_C, g in hppc[band].groupby("temperature_C"):
        d = {}
        for col in ("R_1s_ohm", "R_10s_ohm", "R_30s_ohm", "Rchg_1s_ohm", "Rchg_10s_ohm"):
            d[col] = float(g[col].mean())
            d[col + "_sd"] = float(g[col].std(ddof=1))
        out[float(temp_C)] = d
    return out


def module_check(data: Path) -> list[dict]:
    """Three Leaf modules in series (six 2P groups): capacity and the resistance at the start."""
    out = []
    for rate, name in MODULE_FILES.items():
        raw = pd.read_csv(data / name, skiprows=17, low_memory=False)
        raw = raw[pd.to_numeric(raw["Total Time"], errors="coerce").notna()]
        t = pd.to_numeric(raw["Total Time"]).to_numpy()
        cur = -pd.to_numeric(raw["Current"]).to_numpy()
        volt = pd.to_numeric(raw["Voltage"]).to_numpy()
        ah = -pd.to_numeric(raw["Amp-Hours"]).to_numpy()
        mode = raw["Mode"].str.strip().to_numpy()
        cells = raw[[f"Cell Voltage A{i}" for i in range(1, 7)]].apply(pd.to_numeric).to_numpy()
        temps = raw[[f"Temperature A{i}" for i in range(1, 4)]].apply(pd.to_numeric).to_numpy()
        i0 = int(np.flatnonzero(mode == "DCHG")[0])
        tp = t[i0:] - t[i0 - 1]
        i_d = float(np.median(cur[i0:]))
        r10 = (volt[i0 - 1] - float(np.interp(10.0, tp, volt[i0:]))) / i_d
        r1 = (volt[i0 - 1] - float(np.interp(1.0, tp, volt[i0:]))) / i_d
        out.append(
            {
                "rate": rate,
                "current_A": i_d,
                "capacity_Ah": float(ah[-1]),
                "start_group_V": cells[0].tolist(),
                "end_group_V": cells[-1].tolist(),
                "R_string_1s_ohm": r1,
                "R_string_10s_ohm": r10,
                "R_cell_equiv_10s_ohm": r10 * N_PARALLEL / MODULE_SERIES_GROUPS,
                "R_cell_equiv_1s_ohm": r1 * N_PARALLEL / MODULE_SERIES_GROUPS,
                "temperature_start_C": float(np.mean(temps[0])),
            }
        )
    return out


# --------------------------------------------------------------------------------------------
# (c), (d) Heat capacity and entropic coefficient from the 1C/2C/3C thermocouples
# --------------------------------------------------------------------------------------------
def _hat_basis(soc_pct: np.ndarray) -> np.ndarray:
    eye = np.eye(ENTROPIC_KNOTS_PCT.size)
    return np.stack(
        [np.interp(soc_pct, ENTROPIC_KNOTS_PCT, eye[k]) for k in range(eye.shape[0])], -1
    )


def heat_windows(data: Path, cell_ocv: battery.VoltageCurve, q_ref_Ah: float) -> dict:
    """Windowed heat-balance regression rows for each C-rate test.

    Lumped cell: ``C dT/dt = i (U_oc(SOC) - V) - i T_K dU/dT(SOC) - hA (T - T_amb) + b``,
    integrated over 150 s windows (no numerical derivative of a noisy temperature). ``T`` is
    the mean of TC1..TC3, ``T_amb`` is TC4, ``dU/dT(SOC)`` is piecewise linear on
    ``ENTROPIC_KNOTS_PCT``; ``b`` absorbs a thermocouple offset. Linear in ``1/C``,
    ``(dU/dT)_k/C``, ``hA/C`` and ``b/C``.
    """
    out = {}
    for rate, (bit_name, lvm_name) in RATE_FILES.items():
        b = load_bitrode(data / bit_name)
        lvm = load_lvm(data / lvm_name)
        lvm_span_s = float(lvm["time_s"].iloc[-1])
        tb = b["time_s"].to_numpy()
        t = lvm["time_s"].to_numpy()
        keep = t <= tb[-1]
        lvm, t = lvm[keep], t[keep]
        j = np.clip(np.searchsorted(tb, t, side="right") - 1, 0, len(tb) - 1)
        mode = b["mode"].to_numpy()[j]
        cur = np.where(mode == "REST", 0.0, b["current_A"].to_numpy()[j])
        volt = np.interp(t, tb, b["voltage_V"].to_numpy())
        dt = np.diff(t, prepend=t[0])
        q = np.cumsum(cur * dt) / SECONDS_PER_HOUR
        # SOC: 100 % at the end of every CC-CV charge; a file that starts with a discharge is
        # taken as starting full; a file that starts otherwise is used from its first full.
        ends = np.flatnonzero((mode[:-1] == "CHRG") & (mode[1:] == "REST")) + 1
        starts_full = mode[0] == "DCHG"
        first_use = 0 if starts_full else int(ends[0])
        ref = np.full(t.size, q[0] if starts_full else np.nan)
        for e in ends:
            ref[e:] = q[e]
        soc = 100.0 * (1.0 - (q - ref) / q_ref_Ah)
        soc_c = np.clip(soc, 0.0, 100.0)
        u_oc = np.asarray(cell_ocv.open_circuit_V(soc_c))
        q_irr = cur * (u_oc - volt)
        temp = lvm[["tc1_C", "tc2_C", "tc3_C"]].to_numpy().mean(axis=1)
        t_amb = lvm["tc4_C"].to_numpy()
        q_rev_basis = _hat_basis(soc_c) * (-(cur * (temp + KELVIN)))[:, None]
        rows, ys = [], []
        n = HEAT_WINDOW_SAMPLES
        for s0 in range(first_use, t.size - n, n):
            sl = slice(s0 + 1, s0 + n + 1)
            w = dt[sl]
            rows.append(
                np.r_[
                    np.sum(q_irr[sl] * w),
                    np.sum(q_rev_basis[sl] * w[:, None], axis=0),
                    -np.sum((temp[sl] - t_amb[sl]) * w),
                    np.sum(w),
                ]
            )
            ys.append(temp[s0 + n] - temp[s0])
        out[rate] = {
            "A": np.asarray(rows),
            "y": np.asarray(ys),
            "t": t,
            "temp": temp,
            "t_amb": t_amb,
            "q_irr": q_irr,
            "soc": soc,
            "cur": cur,
            "lvm_span_s": lvm_span_s,
            "bitrode_span_s": float(tb[-1]),
        }
    return out


def fit_heat(win: dict, rates: tuple[str, ...], entropic_fixed: np.ndarray | None = None) -> dict:
    """Least squares on the windows of ``rates``; returns C, c, hA, dU/dT profile, rms."""
    a = np.vstack([win[r]["A"] for r in rates])
    y = np.concatenate([win[r]["y"] for r in rates])
    nk = ENTROPIC_KNOTS_PCT.size
    if entropic_fixed is None:
        coef, *_ = np.linalg.lstsq(a, y, rcond=None)
        inv_c, ent = coef[0], coef[1 : 1 + nk] / coef[0]
        ha, rms = coef[1 + nk] / coef[0], np.sqrt(np.mean((y - a @ coef) ** 2))
        offset = coef[2 + nk] / coef[0]
    else:
        a2 = np.column_stack([a[:, 0] + a[:, 1 : 1 + nk] @ entropic_fixed, a[:, 1 + nk :]])
        coef, *_ = np.linalg.lstsq(a2, y, rcond=None)
        inv_c, ent = coef[0], np.asarray(entropic_fixed)
        ha, rms = coef[1] / coef[0], np.sqrt(np.mean((y - a2 @ coef) ** 2))
        offset = coef[2] / coef[0]
    c_j_k = 1.0 / inv_c
    out_cov = None
    if entropic_fixed is None:
        dof = max(y.size - coef.size, 1)
        s2 = float(np.sum((y - a @ coef) ** 2)) / dof
        out_cov = s2 * np.linalg.pinv(a.T @ a)
    return {
        "rates": rates,
        "C_J_K": float(c_j_k),
        "c_J_kgK": float(c_j_k / CELL_MASS_KG),
        "hA_W_K": float(ha),
        "offset_W": float(offset),
        "dUdT_V_K": ent,
        "rms_K": float(rms),
        "n_windows": int(y.size),
        "coef": coef,
        "cov": out_cov,
    }


def entropic_band_mean_se(fit: dict, band: tuple[float, float]) -> float:
    """Standard error of the SOC-band mean of the fitted dU/dT profile (delta method).

    The band mean is ``w . k / c`` with ``k`` the knot coefficients ``(dU/dT)_k / C``, ``c = 1/C``
    and ``w`` the band weights of the hat basis; its gradient with respect to ``(c, k)`` is
    ``(-w . k / c^2, w / c)``.
    """
    x = np.linspace(band[0], band[1], 1001)
    w = _hat_basis(x).mean(axis=0)
    nk = ENTROPIC_KNOTS_PCT.size
    coef, cov = fit["coef"], fit["cov"]
    c, k = coef[0], coef[1 : 1 + nk]
    grad = np.zeros(coef.size)
    grad[0] = -float(w @ k) / c**2
    grad[1 : 1 + nk] = w / c
    return float(np.sqrt(grad @ cov @ grad))


def arrhenius_fit(r_sum: dict, key: str, t_ref_C: float = 25.0) -> dict:
    """``ln R = ln R_ref + (E_a/R_g)(1/T - 1/T_ref)`` by least squares over the temperatures.

    Returns ``E_a`` [J/mol] with its standard error (from the residuals, 1 degree of freedom
    for three temperatures), ``R_ref`` [ohm] at ``t_ref_C``, and ``E_a`` of each pair of
    neighbouring temperatures.
    """
    temps = np.array(sorted(r_sum))
    r = np.array([r_sum[t][key] for t in temps])
    inv_t = 1.0 / (temps + KELVIN) - 1.0 / (t_ref_C + KELVIN)
    x = np.column_stack([np.ones_like(inv_t), inv_t])
    coef, *_ = np.linalg.lstsq(x, np.log(r), rcond=None)
    resid = np.log(r) - x @ coef
    dof = max(temps.size - 2, 1)
    cov = float(resid @ resid) / dof * np.linalg.inv(x.T @ x)
    pairs = {
        f"{temps[i]:g}-{temps[i + 1]:g} C": float(
            GAS_CONSTANT * np.log(r[i] / r[i + 1]) / (inv_t[i] - inv_t[i + 1])
        )
        for i in range(temps.size - 1)
    }
    return {
        "E_a_J_mol": float(coef[1] * GAS_CONSTANT),
        "E_a_se_J_mol": float(np.sqrt(cov[1, 1]) * GAS_CONSTANT),
        "R_ref_ohm": float(np.exp(coef[0])),
        "pairs_J_mol": pairs,
        "temps_C": temps.tolist(),
        "R_ohm": r.tolist(),
        "fit_resid_pct": (100 * (np.exp(resid) - 1)).tolist(),
    }


def soc_factor_profiles(hppc: pd.DataFrame, key: str = "R_10s_ohm") -> dict:
    """The pulse resistance against SOC, relative to its mean over ``R_BAND_PCT``, per
    temperature: ``{T: (soc_pct, factor)}`` on the lab (C/15) SOC scale, SOC increasing.

    The band mean is the value ``battery.resistance_ohm`` is made of (25 C), so the factor of the
    reference temperature is 1 on average over the band and the preset keeps its resistance.
    """
    out = {}
    for temp_C, g in hppc.groupby("temperature_C"):
        g = g.sort_values("soc_pct")
        band = g["soc_pct"].between(*R_BAND_PCT)
        ref = float(g.loc[band, key].mean())
        out[float(temp_C)] = (g["soc_pct"].to_numpy(), g[key].to_numpy() / ref)
    return out


def usable_soc_factor(soc_lab: np.ndarray, factor: np.ndarray, reserve_pct: float) -> dict:
    """The factor on the usable SOC scale of the preset (``usable_window_table``): the pulses
    inside the usable window at their usable SOC, plus the value at usable 0 % (the lab
    reserve) interpolated between the two pulses around it."""
    soc_u = (soc_lab - reserve_pct) * 100.0 / (100.0 - reserve_pct)
    inside = (soc_u > 0.0) & (soc_u <= 100.0 + 1e-9)
    f0 = float(np.interp(reserve_pct, soc_lab, factor))
    soc = np.concatenate([[0.0], np.minimum(soc_u[inside], 100.0)])
    return {"soc_pct": soc, "factor": np.concatenate([[f0], factor[inside]])}


def entropic_from_hppc(hppc: pd.DataFrame) -> pd.DataFrame:
    """dU/dT from the 1 h rest voltages before each pulse at 10, 25, 40 C (same Ah removed).

    Per block: the slope of a straight line through the three rest voltages and its standard
    error (1 degree of freedom: the scatter about the line, which includes the rests' residual
    relaxation and the 1 mV resolution).
    """
    rows = []
    for k in range(hppc.groupby("temperature_C").size().min()):
        g = hppc.groupby("temperature_C").nth(k)
        (slope, icpt), cov = np.polyfit(g["temperature_C"], g["rest_V"], 1, cov="unscaled")
        resid = g["rest_V"] - (slope * g["temperature_C"] + icpt)
        dof = max(len(g) - 2, 1)
        se = float(np.sqrt(cov[0, 0] * float(resid @ resid) / dof))
        rows.append({"soc_pct": float(g["soc_pct"].mean()), "dUdT_V_K": float(slope), "se_V_K": se})
    return pd.DataFrame(rows)


def band_mean(soc: np.ndarray, val: np.ndarray, band: tuple[float, float]) -> float:
    """Mean of a piecewise-linear profile over an SOC band (trapezoid on a fine grid)."""
    x = np.linspace(band[0], band[1], 1001)
    return float(np.mean(np.interp(x, soc, val)))


# --------------------------------------------------------------------------------------------
# Figures
# --------------------------------------------------------------------------------------------
def plot_ocv(path: Path, ocv: OcvResult, fits: dict, hppc: pd.DataFrame) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, (ax, axr) = plt.subplots(
        2, 1, figsize=(8, 7.5), sharex=True, gridspec_kw={"height_ratios": [3, 1.3]}
    )
    b0 = ocv.branches[0]
    ax.plot(
        b0["soc_d"], N_SERIES * b0["raw_d"], color="0.75", lw=1, label="C/15 discharge, as logged"
    )
    ax.plot(
        b0["soc_c"],
        N_SERIES * b0["raw_c"],
        color="0.6",
        lw=1,
        ls="--",
        label="C/15 charge, as logged",
    )
    for k, row in enumerate(ocv.per_cycle_V):
        ax.plot(
            ocv.soc_pct,
            N_SERIES * row,
            ".",
            ms=2,
            color="tab:blue",
            label="OCV samples (5 cycles)" if k == 0 else None,
        )
    g = np.linspace(0, 100, 1001)
    sc, tb = fits["scaled"], fits["table"]
    ax.plot(
        g,
        sc.open_circuit_V(g),
        color="tab:red",
        lw=1.6,
        label=f"scaled-SOC fit, eps={sc.epsilon:g}",
    )
    ax.plot(
        g,
        tb.open_circuit_V(g),
        color="tab:green",
        lw=1.2,
        ls="-.",
        label=f"table, {tb.soc_pct.size} points (PCHIP)",
    )
    ax.plot(tb.soc_pct, tb.voltage_V, "s", ms=4, mfc="none", color="tab:green")
    h25 = hppc[hppc["temperature_C"] == 25.0]
    ax.plot(
        h25["soc_pct"],
        N_SERIES * h25["rest_V"],
        "k^",
        ms=6,
        mfc="none",
        label="HPPC 1 h rest, 25 C (check)",
    )
    ax.set_ylabel("pack open-circuit voltage [V] (96 x cell)")
    ax.set_title("Nissan Leaf pack OCV from ORNL cell C/15 cycling (96s2p)")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8, loc="lower right")
    sec = ax.secondary_yaxis("right", functions=(lambda v: v / N_SERIES, lambda v: v * N_SERIES))
    sec.set_ylabel("cell [V]")
    mean_pack = N_SERIES * ocv.mean_V
    axr.plot(
        ocv.soc_pct,
        mean_pack - sc.open_circuit_V(ocv.soc_pct),
        color="tab:red",
        label="data - scaled-SOC",
    )
    axr.plot(
        ocv.soc_pct,
        mean_pack - tb.open_circuit_V(ocv.soc_pct),
        color="tab:green",
        ls="-.",
        label="data - table",
    )
    axr.axhline(0, color="k", lw=0.6)
    axr.set_xlabel("state of charge [%] (0 % = C/15 end, 100 % = CC-CV 4.2 V full)")
    axr.set_ylabel("residual [V]")
    axr.grid(alpha=0.3)
    axr.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=130)
    plt.close(fig)


def plot_resistance(path: Path, hppc: pd.DataFrame, modules: list[dict]) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(8, 5))
    colors = {10.0: "tab:blue", 25.0: "tab:green", 40.0: "tab:red"}
    for temp_C, g in hppc.groupby("temperature_C"):
        c = colors[float(temp_C)]
        ax.plot(g["soc_pct"], 1e3 * g["R_10s_ohm"], "o-", color=c, label=f"{temp_C:g} C, 10 s")
        ax.plot(
            g["soc_pct"],
            1e3 * g["R_1s_ohm"],
            "s--",
            color=c,
            mfc="none",
            label=f"{temp_C:g} C, 1 s",
        )
    r_mod = np.mean([m["R_cell_equiv_10s_ohm"] for m in modules])
    ax.axhline(
        1e3 * r_mod, color="0.4", ls=":", label="modules in series, 10 s, ~23 C (cell equivalent)"
    )
    ax.set_xlabel("state of charge [%] (C/15 scale)")
    ax.set_ylabel("cell discharge resistance [mOhm]")
    ax.set_title("HPPC 30 A (0.9C) discharge pulses, ORNL Leaf cell")
    sec = ax.secondary_yaxis(
        "right",
        functions=(lambda r: r * N_SERIES / N_PARALLEL, lambda r: r * N_PARALLEL / N_SERIES),
    )
    sec.set_ylabel("pack (96s2p) resistance [mOhm]")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8, ncol=2)
    fig.tight_layout()
    fig.savefig(path, dpi=130)
    plt.close(fig)


def plot_heat(path: Path, win: dict, fit: dict) -> None:
    """Measured and simulated (fitted lumped model) cell temperature for the three tests."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(3, 1, figsize=(9, 9))
    for ax, (rate, w) in zip(axes, win.items(), strict=True):
        t, temp, t_amb = w["t"], w["temp"], w["t_amb"]
        soc = np.clip(np.nan_to_num(w["soc"], nan=100.0), 0.0, 100.0)
        ent = np.interp(soc, ENTROPIC_KNOTS_PCT, fit["dUdT_V_K"])
        sim = np.empty_like(temp)
        valid = np.flatnonzero(np.isfinite(w["soc"]))
        i_start = int(valid[0])
        sim[: i_start + 1] = temp[: i_start + 1]
        for k in range(i_start + 1, t.size):
            dt = t[k] - t[k - 1]
            q = w["q_irr"][k] - w["cur"][k] * (sim[k - 1] + KELVIN) * ent[k]
            loss = fit["hA_W_K"] * (sim[k - 1] - t_amb[k]) - fit["offset_W"]
            sim[k] = sim[k - 1] + dt * (q - loss) / fit["C_J_K"]
        ax.plot(t / 3600, temp, color="k", lw=1, label="measured (mean of TC1-3)")
        ax.plot(t / 3600, sim, color="tab:red", lw=1, label="lumped model, fitted")
        ax.plot(t / 3600, t_amb, color="0.6", lw=0.8, label="TC4 (ambient)")
        ax.set_ylabel(f"{rate}: T [C]")
        ax.grid(alpha=0.3)
    axes[0].legend(fontsize=8)
    axes[0].set_title(
        f"Lumped fit: C = {fit['C_J_K']:.0f} J/K ({fit['c_J_kgK']:.0f} J/(kg K) apparent), "
        f"hA = {fit['hA_W_K']:.2f} W/K"
    )
    axes[-1].set_xlabel("time [h]")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


# --------------------------------------------------------------------------------------------
# Main
# --------------------------------------------------------------------------------------------
def _fmt_list(values, fmt: str) -> str:
    return "[" + ", ".join(format(float(v), fmt) for v in values) + "]"


def usable_window_table(
    lab_curve: battery.VoltageCurve, usable_Ah: float, lab_Ah: float, n: int = 21
) -> dict:
    """The pack curve on the usable SOC scale: 0 % usable = the lab scale's reserve.

    The paper counts SOC over 56 Ah usable, the lab curve over the C/15 capacity (about 60 Ah
    for the 2P pack). The difference is taken as a reserve the BMS keeps at the bottom, so usable
    SOC ``s_u`` maps to lab SOC ``reserve + s_u * (100 - reserve)/100``.
    """
    reserve_pct = 100.0 * (1.0 - usable_Ah / lab_Ah)
    soc_usable = np.linspace(0.0, 100.0, n)
    soc_lab = reserve_pct + soc_usable * (100.0 - reserve_pct) / 100.0
    return {
        "reserve_pct": reserve_pct,
        "soc_pct": soc_usable,
        "voltage_V": np.asarray(lab_curve.open_circuit_V(soc_lab)),
    }


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--data", type=Path, default=Path("../shared/data/leaf-cell-ornl"))
    parser.add_argument("--out", type=Path, default=Path("docs/figures"))
    parser.add_argument("--json", type=Path, default=None, help="also write the numbers here")
    args = parser.parse_args(argv)
    data: Path = args.data
    if not data.is_dir():
        print(f"error: --data {data}: not a directory", file=sys.stderr)
        return 2
    args.out.mkdir(parents=True, exist_ok=True)
    results: dict = {}

    # (a) OCV
    cycling = load_bitrode(data / "NissanLeaf-cell-Cycling-10C-24C-40C.csv")
    ocv = derive_ocv(cycling)
    q_ref = float(np.mean([c[0] for c in ocv.capacity_Ah.values()]))
    fits = fit_pack_curves(ocv)
    cell_curve = battery.TableCurve(ocv.soc_pct, ocv.mean_V)
    print(f"== (a) open-circuit voltage, C/15 cycling (cycles {OCV_CYCLES})")
    print("   apparent series resistance of the voltage path at current steps [mOhm]:")
    for k, tr, r in ocv.all_steps:
        print(f"     segment {k:2d} {tr:10s} {1e3 * r:6.1f}")
    if ocv.step_jump:
        q_j, mv_j, cyc_j = ocv.step_jump
        print(
            f"   step in the voltage path: {mv_j:+.1f} mV at {q_j:.2f} Ah into the discharge of "
            f"cycle {cyc_j} (vs the previous cycle)"
        )
    for cyc in OCV_CYCLES:
        cd, cc = ocv.capacity_Ah[cyc]
        print(
            f"   cycle {cyc}: R_path {1e3 * ocv.path_resistance_ohm[cyc]:.1f} mOhm, "
            f"Q_dis {cd:.2f} Ah, Q_chg {cc:.2f} Ah, half gap after correction "
            f"{ocv.half_gap_mV[cyc]:.1f} mV"
        )
    print(f"   C/15 capacity (SOC scale) {q_ref:.2f} Ah/cell")
    print(
        f"   cell OCV: {ocv.mean_V[0]:.4f} V at 0 %, {np.interp(50, ocv.soc_pct, ocv.mean_V):.4f}"
        f" V at 50 %, {ocv.mean_V[-1]:.4f} V at 100 %"
    )
    print(f"   cycle-to-cycle scatter (pack) rms {fits['cycle_scatter_rms_V']:.3f} V")
    print(
        "   epsilon scan (pack rmse [V]): "
        + ", ".join(f"{e:g}: {r:.3f}" for e, r in fits["epsilon_scan"].items())
    )
    for name in ("scaled", "table"):
        rep = fits[name].fit_report
        vm = fits[name + "_vs_mean"]
        print(
            f"   pack {name}: rmse {rep.rmse_V:.3f} V, max {rep.max_abs_V:.3f} V "
            f"(n={rep.n_samples}, monotone={rep.monotone}, constrained={rep.constrained}); "
            f"vs cycle mean rmse {vm['rmse_V']:.3f} V, max {vm['max_abs_V']:.3f} V at "
            f"{vm['soc_at_max_pct']:.1f} %, max over 10-95 % {vm['max_abs_10_95_V']:.3f} V"
        )

    # (b) resistance
    hppc, hppc_q = derive_hppc(data, q_ref)
    r_sum = summarise_resistance(hppc)
    modules = module_check(data)
    print(
        "== (b) HPPC discharge-pulse resistance (30 A), cell [mOhm], mean over SOC "
        f"{R_BAND_PCT[0]:g}-{R_BAND_PCT[1]:g} %"
    )
    for temp_C, d in r_sum.items():
        print(
            f"   {temp_C:4.0f} C: R_1s {1e3 * d['R_1s_ohm']:.2f} +- {1e3 * d['R_1s_ohm_sd']:.2f}, "
            f"R_10s {1e3 * d['R_10s_ohm']:.2f} +- {1e3 * d['R_10s_ohm_sd']:.2f}, "
            f"R_30s {1e3 * d['R_30s_ohm']:.2f}; charge pulse R_1s {1e3 * d['Rchg_1s_ohm']:.2f}, "
            f"R_10s {1e3 * d['Rchg_10s_ohm']:.2f}; pack R_10s "
            f"{1e3 * d['R_10s_ohm'] * N_SERIES / N_PARALLEL:.1f} mOhm"
        )
    print(
        "   HPPC total discharge to 3.0 V [Ah]: "
        + ", ".join(f"{k:g} C {v:.2f}" for k, v in hppc_q.items())
    )
    for m in modules:
        print(
            f"   modules {m['rate']:>5s}: {m['current_A']:.1f} A, {m['capacity_Ah']:.2f} Ah, "
            f"R_string_10s {1e3 * m['R_string_10s_ohm']:.2f} mOhm (cell equiv. "
            f"{1e3 * m['R_cell_equiv_10s_ohm']:.2f}), start T {m['temperature_start_C']:.1f} C, "
            f"end groups {np.round(m['end_group_V'], 3).tolist()}"
        )
    h25 = hppc[hppc["temperature_C"] == 25.0]
    dev = N_SERIES * h25["rest_V"].to_numpy() - fits["scaled"].open_circuit_V(h25["soc_pct"])
    print(
        "   check: HPPC 25 C 1 h rest x 96 minus scaled-SOC curve [V] at SOC "
        + _fmt_list(h25["soc_pct"], ".1f")
        + ": "
        + _fmt_list(dev, "+.2f")
    )
    r25 = r_sum[25.0]["R_10s_ohm"]
    r_pack = r25 * N_SERIES / N_PARALLEL

    # (c), (d) heat capacity, entropic coefficient
    win = heat_windows(data, cell_curve, q_ref)
    joint = fit_heat(win, ("1C", "2C", "3C"))
    per_rate = {r: fit_heat(win, (r,)) for r in ("1C", "2C")}
    f12 = fit_heat(win, ("1C", "2C"))
    f3 = fit_heat(win, ("3C",), entropic_fixed=f12["dUdT_V_K"])
    no_ent_a = np.vstack([win[r]["A"] for r in win])
    nk = ENTROPIC_KNOTS_PCT.size
    no_ent = np.linalg.lstsq(
        no_ent_a[:, [0, 1 + nk, 2 + nk]], np.concatenate([win[r]["y"] for r in win]), rcond=None
    )[0]
    print("== (c) heat capacity (lumped fit of TC1-3 mean, 150 s windows)")
    for r, w in win.items():
        print(
            f"   {r}: lvm spans {w['lvm_span_s']:.0f} s, Bitrode {w['bitrode_span_s']:.0f} s, "
            f"{w['y'].size} windows"
        )
    for tag, f in [
        ("1C+2C+3C", joint),
        ("1C", per_rate["1C"]),
        ("2C", per_rate["2C"]),
        ("1C+2C", f12),
        ("3C, dU/dT of 1C+2C", f3),
    ]:
        print(
            f"   {tag:18s}: C {f['C_J_K']:.0f} J/K, c {f['c_J_kgK']:.0f} J/(kg K), "
            f"hA {f['hA_W_K']:.2f} W/K, rms {f['rms_K']:.3f} K/window"
        )
    c_no_ent = 1.0 / no_ent[0]
    print(
        f"   without entropic term: C {c_no_ent:.0f} J/K, c {c_no_ent / CELL_MASS_KG:.0f} J/(kg K)"
    )
    ent_h = entropic_from_hppc(hppc)
    ent_cal = joint["dUdT_V_K"]
    print("== (d) entropic coefficient dU/dT per cell [mV/K] (rough)")
    print(
        "   calorimetric (joint fit) at SOC "
        + _fmt_list(ENTROPIC_KNOTS_PCT, ".0f")
        + ": "
        + _fmt_list(1e3 * ent_cal, "+.3f")
    )
    print(
        "   HPPC rest OCV 10-40 C at SOC "
        + _fmt_list(ent_h["soc_pct"], ".1f")
        + ": "
        + _fmt_list(1e3 * ent_h["dUdT_V_K"], "+.3f")
    )
    e_cal = band_mean(ENTROPIC_KNOTS_PCT, ent_cal, ENTROPIC_BAND_PCT)
    in_band = ent_h["soc_pct"].between(*ENTROPIC_BAND_PCT)
    e_hppc = float(ent_h.loc[in_band, "dUdT_V_K"].mean())
    e_cell = 0.5 * (e_cal + e_hppc)
    c_entrop = -N_SERIES * e_cell
    print(
        f"   mean over SOC {ENTROPIC_BAND_PCT[0]:g}-{ENTROPIC_BAND_PCT[1]:g} %: calorimetric "
        f"{1e3 * e_cal:+.3f}, HPPC {1e3 * e_hppc:+.3f}, adopted {1e3 * e_cell:+.3f} mV/K per cell"
    )
    print(f"   pack C_entrop = -96 dU/dT_cell = {c_entrop:+.4f} V/K")
    # uncertainty: each method's standard error combined with a systematic term, then half
    # the difference of the methods as a method error
    se_cal = entropic_band_mean_se(joint, ENTROPIC_BAND_PCT)
    se_h_blocks = ent_h.loc[in_band, "se_V_K"].to_numpy()
    se_hppc = float(np.sqrt(np.sum(se_h_blocks**2)) / se_h_blocks.size)
    spread_h = float(ent_h.loc[in_band, "dUdT_V_K"].std(ddof=1))
    # HPPC: rests not fully relaxed; a residual relaxation differing by HPPC_RELAX_V between the
    # 10 and 40 C rests biases the slope by HPPC_RELAX_V / 30 K
    sys_hppc = HPPC_RELAX_V / 30.0
    # calorimetric: an OCV error of the table's rms (per cell) moves the irreversible heat
    # i*(U_oc - V) like an entropic term of that error divided by T
    sys_cal = fits["table"].fit_report.rmse_V / N_SERIES / (25.0 + KELVIN)
    u_hppc = float(np.hypot(se_hppc, sys_hppc))
    u_cal = float(np.hypot(se_cal, sys_cal))
    u_cell = float(np.hypot(0.5 * np.hypot(u_hppc, u_cal), 0.5 * abs(e_cal - e_hppc)))
    print(
        f"   uncertainty (1 sigma, mV/K): HPPC se {1e3 * se_hppc:.3f} + relaxation "
        f"{1e3 * sys_hppc:.3f} -> {1e3 * u_hppc:.3f}; calorimetric se {1e3 * se_cal:.3f} + OCV "
        f"{1e3 * sys_cal:.3f} -> {1e3 * u_cal:.3f}; half the method difference "
        f"{1e3 * 0.5 * abs(e_cal - e_hppc):.3f} (block-to-block spread over SOC "
        f"{1e3 * spread_h:.3f})"
    )
    print(
        f"   adopted dU/dT = {1e3 * e_cell:+.3f} +- {1e3 * u_cell:.3f} mV/K per cell, 95 % "
        f"[{1e3 * (e_cell - 1.96 * u_cell):+.3f}, {1e3 * (e_cell + 1.96 * u_cell):+.3f}]"
    )
    print(
        f"   pack C_entrop = {c_entrop:+.4f} +- {N_SERIES * u_cell:.4f} V/K (1 sigma), 95 % "
        f"[{-N_SERIES * (e_cell + 1.96 * u_cell):+.4f}, "
        f"{-N_SERIES * (e_cell - 1.96 * u_cell):+.4f}] V/K"
    )
    i_typ = 60.0
    q_ohm = r_pack * i_typ**2
    q_rev = c_entrop * i_typ * (25.0 + 273.0)
    q_rev_u = N_SERIES * u_cell * i_typ * (25.0 + 273.0)
    print(
        f"   at {i_typ:g} A, 25 C: ohmic heat {q_ohm:.0f} W, entropic {q_rev:+.0f} +- "
        f"{q_rev_u:.0f} W (1 sigma), 95 % [{q_rev - 1.96 * q_rev_u:+.0f}, "
        f"{q_rev + 1.96 * q_rev_u:+.0f}] W: the net heat of the default preset rests on it"
    )
    arr = {key: arrhenius_fit(r_sum, key) for key in ("R_10s_ohm", "R_1s_ohm")}
    print("== (g) Arrhenius factor of the pulse resistance, R = R_ref exp(E_a/R_g (1/T - 1/T_ref))")
    for key, f in arr.items():
        print(
            f"   {key}: E_a {f['E_a_J_mol'] / 1e3:.1f} +- {f['E_a_se_J_mol'] / 1e3:.1f} kJ/mol "
            f"(3-point fit), R_ref(25 C) {1e3 * f['R_ref_ohm']:.3f} mOhm/cell = "
            f"{1e3 * f['R_ref_ohm'] * N_SERIES / N_PARALLEL:.1f} mOhm pack; pairs "
            + ", ".join(f"{k} {v / 1e3:.1f}" for k, v in f["pairs_J_mol"].items())
            + " kJ/mol; fit residuals "
            + _fmt_list(f["fit_resid_pct"], "+.1f")
            + " %"
        )

    # (i) resistance against SOC
    profiles = soc_factor_profiles(hppc)
    print(
        "== (i) resistance against SOC: HPPC 10 s discharge resistance / its mean over SOC "
        f"{R_BAND_PCT[0]:g}-{R_BAND_PCT[1]:g} % (the value of battery.resistance_ohm at 25 C)"
    )
    for temp_C, (soc_l, fac) in profiles.items():
        print(
            f"   {temp_C:4.0f} C at lab SOC "
            + _fmt_list(soc_l, ".1f")
            + ": "
            + _fmt_list(fac, ".3f")
        )
    f25 = profiles[25.0][1]
    for temp_C in (10.0, 40.0):
        dev = profiles[temp_C][1] - f25
        print(
            f"   {temp_C:g} C minus 25 C: "
            + _fmt_list(dev, "+.3f")
            + f" (rms {np.sqrt(np.mean(dev**2)):.3f}; one 1 mV step of the logged voltage is "
            f"{1e-3 / 30.0 / r_sum[25.0]['R_10s_ohm']:.3f})"
        )

    # (e) capacity
    print("== (e) capacity")
    caps = {
        "C/15 (cycling)": q_ref,
        "HPPC 25 C (10 A)": hppc_q[25.0],
    }
    for rate, (bit, _) in RATE_FILES.items():
        b = load_bitrode(data / bit)
        seg = segments(b)
        first_d = seg[seg["mode"] == "DCHG"].iloc[0]
        sl = slice(first_d["first"], first_d["last"] + 1)
        caps[f"{rate} discharge"] = float(charge_Ah(b.iloc[sl])[-1])
    for k, v in caps.items():
        print(
            f"   cell {k:18s}: {v:6.2f} Ah -> pack 2P {N_PARALLEL * v:6.2f} Ah "
            f"({100 * v / CELL_NOMINAL_AH:.1f} % of nominal)"
        )
    module_caps = [m["capacity_Ah"] for m in modules]
    print(
        f"   module string (2P, weakest group to 3.0 V): {min(module_caps):.2f}-"
        f"{max(module_caps):.2f} Ah; paper usable {PAPER_USABLE_AH:g} Ah = "
        f"{100 * PAPER_USABLE_AH / (N_PARALLEL * q_ref):.1f} % of 2 x C/15"
    )

    # heat capacity adopted
    c_lit = 1050.0
    print("== recommended")
    print(
        f"   battery.resistance_ohm = thermal.resistance_ohm = {r_pack:.4f} ohm "
        "(25 C, 10 s, measured)"
    )
    print(
        f"   cell c_p = {c_lit:.0f} J/(kg K) (literature estimate; the data give an apparent "
        f"{joint['c_J_kgK']:.0f})"
    )
    print(f"   pack heat capacity (192 cells) = {N_CELLS * CELL_MASS_KG * c_lit:.0f} J/K")
    print(f"   thermal.entropic_V_K = {c_entrop:+.4f} V/K (rough)")

    # (f) the preset's curve: the pack table on the usable window of the paper's 56 Ah
    usable = usable_window_table(fits["table"], PAPER_USABLE_AH, N_PARALLEL * q_ref)
    print(
        f"== (f) preset curve: usable {PAPER_USABLE_AH:g} Ah of {N_PARALLEL * q_ref:.2f} Ah, "
        f"reserve of {usable['reserve_pct']:.2f} % of the lab SOC scale kept at the bottom"
    )
    print("   soc_pct = " + _fmt_list(usable["soc_pct"], ".0f"))
    print("   voltage_V = " + _fmt_list(usable["voltage_V"], ".3f"))
    rsoc = usable_soc_factor(*profiles[25.0], usable["reserve_pct"])
    print("   [battery.resistance_soc_factor] (25 C profile of (i) on the usable SOC scale)")
    print("   soc_pct = " + _fmt_list(rsoc["soc_pct"], ".1f"))
    print("   factor = " + _fmt_list(rsoc["factor"], ".3f"))

    # figures
    plot_ocv(args.out / "leaf-ocv.png", ocv, fits, hppc)
    plot_resistance(args.out / "leaf-resistance.png", hppc, modules)
    plot_heat(args.out / "leaf-heat.png", win, joint)
    print(f"== figures written to {args.out}")

    sc, tb = fits["scaled"], fits["table"]
    print("\n# ---- TOML ----")
    print("[battery.voltage_curve]")
    print('type = "scaled-soc"')
    print(f"epsilon = {sc.epsilon!r}")
    print("coefficients = [" + ", ".join(repr(float(k)) for k in sc.coefficients) + "]")
    print('\n# alternative:\n# [battery.voltage_curve]\n# type = "table"')
    print("# soc_pct = " + _fmt_list(tb.soc_pct, ".6g"))
    print("# voltage_V = " + _fmt_list(tb.voltage_V, ".3f"))

    results = {
        "cell_capacity_C15_Ah": q_ref,
        "path_resistance_ohm": ocv.path_resistance_ohm,
        "scaled": sc.to_dict() | {"fit_report": sc.fit_report.to_dict()},
        "table": tb.to_dict() | {"fit_report": tb.fit_report.to_dict()},
        "fits_vs_mean": {k: fits[k + "_vs_mean"] for k in ("scaled", "table")},
        "epsilon_scan": {str(k): v for k, v in fits["epsilon_scan"].items()},
        "resistance": {str(k): v for k, v in r_sum.items()},
        "hppc": hppc.to_dict(orient="list"),
        "modules": modules,
        "heat": {
            "joint": {
                k: (v.tolist() if isinstance(v, np.ndarray) else v) for k, v in joint.items()
            },
            "f12": {k: (v.tolist() if isinstance(v, np.ndarray) else v) for k, v in f12.items()},
            "f3": {k: (v.tolist() if isinstance(v, np.ndarray) else v) for k, v in f3.items()},
        },
        "entropic": {
            "hppc": ent_h.to_dict(orient="list"),
            "cal_mean": e_cal,
            "hppc_mean": e_hppc,
            "adopted_cell_V_K": e_cell,
            "pack_C_entrop_V_K": c_entrop,
            "cell_u_V_K": u_cell,
            "se_cal_V_K": se_cal,
            "se_hppc_V_K": se_hppc,
        },
        "arrhenius": arr,
        "resistance_soc": {
            "profiles": {str(k): [v[0].tolist(), v[1].tolist()] for k, v in profiles.items()},
            "preset": {k: v.tolist() for k, v in rsoc.items()},
        },
        "capacity": caps,
        "pack_resistance_ohm": r_pack,
    }
    if args.json:
        args.json.write_text(
            json.dumps(
                results,
                indent=1,
                default=lambda o: o.tolist() if isinstance(o, np.ndarray) else str(o),
            )
        )
    return 0


if __name__ == "__main__":
    sys.exit(main())

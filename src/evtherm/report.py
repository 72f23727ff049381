"""Figures of a run (PNG, matplotlib): the time series against time, and comparisons of runs.

The interactive HTML report is :mod:`evtherm.html_report`.
"""

from __future__ import annotations

from pathlib import Path

from .constants import KMH_PER_MPS
from .fileio import atomic_write


class FigureMaker:
    """``subplots`` and ``close`` in the shape of ``matplotlib.pyplot``, on bare ``Figure`` objects.

    evtherm never selects a matplotlib backend or touches pyplot's global state: each figure is a
    :class:`matplotlib.figure.Figure` drawn and saved on its own, so a user's notebook or GUI
    backend is left exactly as it was.
    """

    @staticmethod
    def subplots(nrows: int = 1, ncols: int = 1, *, figsize=None, constrained_layout=False,
                 **kwargs):  # fmt: skip
        from matplotlib.figure import Figure

        fig = Figure(figsize=figsize, layout="constrained" if constrained_layout else None)
        return fig, fig.subplots(nrows, ncols, **kwargs)

    @staticmethod
    def figure(*, figsize=None, constrained_layout=False):
        from matplotlib.figure import Figure

        return Figure(figsize=figsize, layout="constrained" if constrained_layout else None)

    @staticmethod
    def close(fig) -> None:
        """Nothing to release: the figure is not registered with pyplot."""

    @property
    def cm(self):
        import matplotlib.cm

        return matplotlib.cm


def figure_maker() -> FigureMaker:
    """The drawing helper of every evtherm figure (see :class:`FigureMaker`)."""
    return FigureMaker()


#: Heat terms of ``timeseries.csv`` drawn in the heat panel, with their labels.
HEAT_TERMS = {
    "heat_ohmic_W": "ohmic R i^2",
    "heat_entropic_W": "entropic",
    "heat_to_ambient_W": "to ambient (+ offset)",
    "heat_btms_W": "BTMS",
    "heat_coolant_W": "coolant loop",
}


def draw_run(result, title: str | None = None):
    """Speed, current, voltage, power, temperature, SOC and heat terms of a run, stacked.

    Returns
    -------
    matplotlib.figure.Figure
        A figure not registered with pyplot (no backend is selected or changed).
    """
    plt = figure_maker()
    ts = result.timeseries
    t_min = ts["time_s"].to_numpy() / 60.0
    fig, axes = plt.subplots(7, 1, figsize=(9, 14), sharex=True, constrained_layout=True)
    axes[0].plot(t_min, ts["speed_mps"] * KMH_PER_MPS, color="tab:blue", lw=1)
    axes[0].set_ylabel("speed [km/h]")
    axes[1].plot(t_min, ts["current_A"], color="tab:red", lw=0.8)
    axes[1].axhline(0.0, color="0.6", lw=0.5)
    axes[1].set_ylabel("current [A]")
    axes[2].plot(t_min, ts["voltage_V"], color="tab:purple", lw=0.8, label="terminal")
    if "ocv_V" in ts:
        axes[2].plot(t_min, ts["ocv_V"], color="0.4", lw=0.8, ls="--", label="open circuit")
    axes[2].set_ylabel("voltage [V]")
    axes[2].legend(loc="best", fontsize=8)
    axes[3].plot(t_min, ts["power_W"] / 1000.0, color="tab:brown", lw=0.8)
    axes[3].axhline(0.0, color="0.6", lw=0.5)
    axes[3].set_ylabel("battery power [kW]")
    axes[4].plot(t_min, ts["temperature_C"], color="tab:orange", lw=1.2, label="pack")
    if "ambient_C" in ts:
        axes[4].plot(t_min, ts["ambient_C"], color="0.5", lw=0.8, ls="--", label="ambient")
    axes[4].set_ylabel("temperature [C]")
    axes[4].legend(loc="best", fontsize=8)
    axes[5].plot(t_min, ts["soc_pct"], color="tab:green", lw=1.2)
    axes[5].set_ylabel("SOC [%]")
    for column, label in HEAT_TERMS.items():
        if column in ts:
            axes[6].plot(t_min, ts[column], lw=0.8, label=label)
    axes[6].axhline(0.0, color="0.6", lw=0.5)
    axes[6].set_ylabel("heat [W]")
    axes[6].legend(loc="best", fontsize=8, ncol=2)
    axes[6].set_xlabel("time [min]")
    for ax in axes:
        ax.grid(alpha=0.3)
    s = result.summary
    consumption = s.get("consumption_Wh_per_km")
    fig.suptitle(
        title
        or f"{s.get('cycle', '')} with {s.get('preset', '')}: {s['distance_km']:.1f} km"
        + (f", {consumption:.0f} Wh/km" if consumption is not None else "")
    )
    return fig


def run_figure(result, path: Path, title: str | None = None) -> Path:
    """:func:`draw_run` of a :class:`Result` saved as PNG to ``path``."""
    fig = draw_run(result, title)
    atomic_write(Path(path), lambda tmp: fig.savefig(tmp, dpi=100, format="png"))
    return Path(path)


def comparison_figure(results: dict, path: Path, title: str = "") -> Path:
    """Temperature and SOC of several runs against time (the paper's Figure 8b / 9b)."""
    plt = figure_maker()
    fig, (ax_t, ax_s) = plt.subplots(2, 1, figsize=(9, 6.5), sharex=True, constrained_layout=True)
    for label, result in results.items():
        ts = result.timeseries
        t_min = ts["time_s"].to_numpy() / 60.0
        ax_t.plot(t_min, ts["temperature_C"], lw=1.2, label=label)
        ax_s.plot(t_min, ts["soc_pct"], lw=1.2, label=label)
    ax_t.set_ylabel("pack temperature [C]")
    ax_s.set_ylabel("SOC [%]")
    ax_s.set_xlabel("time [min]")
    for ax in (ax_t, ax_s):
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8)
    fig.suptitle(title)
    atomic_write(Path(path), lambda tmp: fig.savefig(tmp, dpi=110, format="png"))
    plt.close(fig)
    return Path(path)

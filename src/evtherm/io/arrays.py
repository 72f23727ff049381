"""A measured drive's channels as NumPy arrays: what identification and validation run on.

The loaders of :mod:`evtherm.io` return :class:`evtherm.io.MeasuredDrive` objects (a pandas
DataFrame with standard columns, SI units, discharge-positive current). :func:`drive_arrays`
turns one into a :class:`DriveArrays`, computing the acceleration by the backward difference of
the seed paper (Eq. 15, :func:`evtherm.vehicle.acceleration_backward`), as
:func:`evtherm.simulation.simulate` does, so that a model identified on the arrays reproduces
itself when simulated.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from ..errors import DataError
from ..vehicle import acceleration_backward


@dataclass
class DriveArrays:
    """One drive's channels as NumPy arrays (None where the data lack the channel).

    Attributes
    ----------
    name : str
        Drive name.
    time_s : numpy.ndarray
        Time [s].
    speed_mps : numpy.ndarray
        Speed [m/s].
    accel_mps2 : numpy.ndarray
        Backward-difference acceleration [m/s^2] (Eq. 15).
    grade : numpy.ndarray
        Road grade [-] (zeros when not measured).
    force_N, current_A, voltage_V, temperature_C, ambient_C, aux_power_W, soc_pct : ndarray
        Measured tractive force [N], battery current [A] (discharge positive), voltage [V],
        battery temperature [C], ambient temperature [C], auxiliary (heater + A/C) electrical
        power [W] and state of charge [%], or None.
    heater_power_W : numpy.ndarray or None
        Electric heater power [W] (a possible heat input to the pack).
    ac_power_W, cabin_C, heat_W : numpy.ndarray or None
        A/C power [W], cabin temperature [C] and a measured heat input into the pack [W]
        (issue 12), when the data have them.
    heater_core_C : numpy.ndarray or None
        Coolant temperature at the heater core [C] (the heater loop, ``hvac.heater_loop``).
    source : str
        The file the drive came from.
    """

    name: str
    time_s: np.ndarray
    speed_mps: np.ndarray
    accel_mps2: np.ndarray
    grade: np.ndarray
    force_N: np.ndarray | None = None
    current_A: np.ndarray | None = None
    voltage_V: np.ndarray | None = None
    temperature_C: np.ndarray | None = None
    ambient_C: np.ndarray | None = None
    aux_power_W: np.ndarray | None = None
    soc_pct: np.ndarray | None = None
    heater_power_W: np.ndarray | None = None
    ac_power_W: np.ndarray | None = None
    cabin_C: np.ndarray | None = None
    heater_core_C: np.ndarray | None = None
    heat_W: np.ndarray | None = None
    source: str = ""
    meta: dict = field(default_factory=dict)

    def __len__(self) -> int:
        return int(self.time_s.size)

    def has(self, *names: str) -> bool:
        return all(getattr(self, n) is not None for n in names)

    @property
    def dt_s(self) -> np.ndarray:
        """Step lengths [s], ``t_{j+1} - t_j`` (the last sample has none)."""
        return np.diff(self.time_s)

    def measured_energy_Wh(self) -> float | None:
        """Energy drawn from the battery, ``sum U*i*dt`` with zero-order hold [Wh]."""
        if self.current_A is None or self.voltage_V is None:
            return None
        p = self.current_A * self.voltage_V
        return float(np.sum(p[:-1] * self.dt_s) / 3600.0)


def _column(frame, name: str):
    if name in frame.columns:
        values = frame[name].to_numpy(dtype=float)
        return values
    return None


def drive_arrays(drive, *, use_aux: bool = True) -> DriveArrays:
    """Convert a :class:`evtherm.io.MeasuredDrive` into :class:`DriveArrays`.

    Parameters
    ----------
    drive : MeasuredDrive
        A loaded drive (``.name``, ``.source``, ``.data`` with standard columns).
    use_aux : bool, optional
        Keep the ``aux_power_W`` channel (heater + A/C) as a time series of auxiliary load
        (default True); False drops it, e.g. to show what ignoring a heater costs. When the
        loader flagged ``aux_power_W`` as suspect (``meta['suspect_channels']``, e.g. a stale
        heater signal in an i3 trip), the A/C power alone is used.

    Returns
    -------
    DriveArrays

    Raises
    ------
    DataError
        When ``time_s`` or ``speed_mps`` is missing, naming the file and its columns.
    """
    frame = drive.data
    for needed in ("time_s", "speed_mps"):
        if needed not in frame.columns:
            raise DataError(
                f"{drive.source}: drive {drive.name!r} has no column {needed!r} "
                f"(columns: {', '.join(map(str, frame.columns))})"
            )
    t = _column(frame, "time_s")
    v = np.clip(_column(frame, "speed_mps"), 0.0, None)
    grade = _column(frame, "grade")
    meta = dict(getattr(drive, "meta", {}) or {})
    aux = _column(frame, "aux_power_W") if use_aux else None
    suspect = meta.get("suspect_channels", {}) or {}
    if aux is not None and "aux_power_W" in suspect:
        # the loader found the heater signal stale: keep the A/C power alone
        ac = _column(frame, "ac_power_W")
        aux = ac if "ac_power_W" not in suspect else None
        meta.setdefault("identify_notes", []).append(
            "aux_power_W flagged suspect by the loader: "
            + ("ac_power_W alone used as auxiliary load" if aux is not None else "not used")
        )
    return DriveArrays(
        name=str(drive.name),
        time_s=t,
        speed_mps=v,
        accel_mps2=acceleration_backward(t, v),
        grade=np.zeros_like(t) if grade is None else grade,
        force_N=_column(frame, "force_N"),
        current_A=_column(frame, "current_A"),
        voltage_V=_column(frame, "voltage_V"),
        temperature_C=_column(frame, "temperature_C"),
        ambient_C=_column(frame, "ambient_C"),
        aux_power_W=aux,
        soc_pct=_column(frame, "soc_pct"),
        heater_power_W=_column(frame, "heater_power_W"),
        ac_power_W=_column(frame, "ac_power_W"),
        cabin_C=_column(frame, "cabin_C"),
        heater_core_C=_column(frame, "heater_core_C"),
        heat_W=_column(frame, "heat_W"),
        source=str(drive.source),
        meta=meta,
    )

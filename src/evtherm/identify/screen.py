"""What each identification stage may use: channels screened per drive, actuator spans masked.

Two kinds of decision, each with its reason for the report:

* **Screening** (:func:`screen_drive`): a channel that is *stuck* (one value repeated over
  nearly the whole drive while the channel that drives it changes) cannot identify anything:
  a current that stays at one value while the car moves, a speed that stays at one value while
  current flows, a voltage that does not move under load, an SOC that does not fall while
  charge is drawn, a temperature that does not move although the base set's ohmic heat alone
  would warm the pack by several kelvin. The drive is then left out of every stage that needs
  the channel. (Out-of-range temperatures and SOC are refused when the file is read, by
  :func:`evtherm.io.base.finalize_drive`.)
* **Masking** (:func:`actuator_spans`): spans where an actuator the passive heat balance does
  not have acts on the pack are cut out of the thermal stage; the drive is split there, each
  piece with its own initial temperature, so that nothing the model cannot follow enters the
  fit and the pieces after a cut start from the measurement again. By default:
  active cooling (the A/C draws at least :data:`COOLING_AC_W` while the pack is at or above
  :data:`COOLING_FROM_C`: the BMW i3 cools its pack with the A/C refrigerant there) and,
  unless a heating input is fitted, pack heating (a heater channel that is trusted reads at
  least :data:`HEATING_ON_W` while the pack is below :data:`HEATING_BELOW_C`).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from .data import DriveArrays

#: A channel is "stuck" when one value covers at least this fraction of its samples ...
STUCK_FRACTION = 0.95
#: ... over at least this long [s].
STUCK_MIN_S = 60.0
#: The car counts as moving when this fraction of the samples is above 0.5 m/s.
MOVING_FRACTION = 0.05
#: A current that flows: its RMS above this [A].
CURRENT_FLOWS_A = 1.0
#: A temperature that stays on one value is stuck when the base set's ohmic heat alone would
#: warm the pack by more than this over the drive [K].
TEMPERATURE_STUCK_RISE_K = 3.0
#: An SOC that stays on one value is stuck when the charge drawn is above this share [%].
SOC_STUCK_SWING_PCT = 2.0

#: Active cooling: A/C power at least this [W] ...
COOLING_AC_W = 1000.0
#: ... while the pack is at or above this temperature [C].
COOLING_FROM_C = 30.0
#: Pack heating: a trusted heater channel reads at least this [W] ...
HEATING_ON_W = 1000.0
#: ... while the pack is below this temperature [C].
HEATING_BELOW_C = 15.0
#: Margin added on either side of an actuator span [s] (the pack responds with a delay).
MASK_MARGIN_S = 60.0
#: Pieces of a split drive shorter than this are dropped from the thermal stage [s].
MIN_PIECE_S = 300.0


@dataclass
class Screening:
    """What one drive may be used for.

    Attributes
    ----------
    name : str
    unusable : dict of str to str
        Channel -> why it cannot be used (``current_A``, ``speed_mps``, ``voltage_V``,
        ``soc_pct``, ``temperature_C``).
    """

    name: str
    unusable: dict[str, str] = field(default_factory=dict)

    def usable(self, *channels: str) -> bool:
        return not any(c in self.unusable for c in channels)

    def reasons(self, *channels: str) -> str:
        return "; ".join(f"{c} {self.unusable[c]}" for c in channels if c in self.unusable)


def _dominant_value(x: np.ndarray) -> tuple[float, float]:
    """The most frequent value of ``x`` and the fraction of samples holding it."""
    values, counts = np.unique(x, return_counts=True)
    k = int(np.argmax(counts))
    return float(values[k]), float(counts[k] / x.size)


def _stuck(x: np.ndarray | None, duration_s: float) -> tuple[bool, float]:
    if x is None or x.size < 3 or duration_s < STUCK_MIN_S:
        return False, float("nan")
    value, share = _dominant_value(x)
    return share >= STUCK_FRACTION, value


def screen_drive(d: DriveArrays, params) -> Screening:
    """Decide which channels of drive ``d`` can identify anything (see the module docstring).

    Parameters
    ----------
    d : DriveArrays
    params : Params
        Base set (the ohmic-heat estimate of the temperature rule uses its
        ``thermal.resistance_ohm`` and ``thermal.heat_capacity_J_K``).

    Returns
    -------
    Screening
    """
    out = Screening(d.name)
    duration = float(d.time_s[-1] - d.time_s[0]) if len(d) > 1 else 0.0
    moving = float(np.mean(d.speed_mps > 0.5)) >= MOVING_FRACTION
    i = d.current_A
    flows = i is not None and float(np.sqrt(np.mean(i * i))) > CURRENT_FLOWS_A
    stuck_i, i_value = _stuck(i, duration)
    if i is not None and stuck_i and moving:
        out.unusable["current_A"] = (
            f"stays at {i_value:g} A in {100 * STUCK_FRACTION:.0f} % or more of the samples "
            "while the car moves: a stuck or disconnected current channel"
        )
    elif i is not None and not flows:
        out.unusable["current_A"] = (
            f"is zero (RMS below {CURRENT_FLOWS_A:g} A) over the whole drive: no load to "
            "identify the current or heat model from"
        )
    stuck_v, v_value = _stuck(d.speed_mps, duration)
    if stuck_v and flows:
        out.unusable["speed_mps"] = (
            f"stays at {v_value:g} m/s in {100 * STUCK_FRACTION:.0f} % or more of the samples "
            "while current flows: a stuck speed channel"
        )
    stuck_u, u_value = _stuck(d.voltage_V, duration)
    if stuck_u and flows:
        out.unusable["voltage_V"] = (
            f"stays at {u_value:g} V in {100 * STUCK_FRACTION:.0f} % or more of the samples "
            "under load: a stuck voltage channel"
        )
    if d.soc_pct is not None and flows:
        stuck_s, s_value = _stuck(d.soc_pct, duration)
        drawn = np.sum(np.abs(i[:-1]) * np.diff(d.time_s)) / 3600.0
        swing = 100.0 * drawn / max(params.battery.capacity_Ah, 1e-9)
        if stuck_s and swing > SOC_STUCK_SWING_PCT:
            out.unusable["soc_pct"] = (
                f"stays at {s_value:g} % although {swing:.1f} % of the capacity is drawn: a "
                "stuck SOC channel"
            )
    if d.temperature_C is not None and flows:
        stuck_t, t_value = _stuck(d.temperature_C, duration)
        th = params.thermal
        heat_J = th.resistance_ohm * np.sum((i * i)[:-1] * np.diff(d.time_s))
        rise = heat_J / max(th.heat_capacity_J_K, 1.0)
        if stuck_t and rise > TEMPERATURE_STUCK_RISE_K:
            out.unusable["temperature_C"] = (
                f"stays at {t_value:g} C although the ohmic heat alone would warm the pack by "
                f"{rise:.1f} K: a stuck temperature channel"
            )
    return out


def _spans(mask: np.ndarray, t: np.ndarray, margin_s: float) -> list[tuple[float, float]]:
    """Time spans ``(start, end)`` [s] where ``mask`` holds, widened by ``margin_s``, merged."""
    if not mask.any():
        return []
    edges = np.flatnonzero(np.diff(np.concatenate([[0], mask.astype(np.int8), [0]])))
    spans = []
    for a, b in zip(edges[0::2], edges[1::2], strict=True):
        lo, hi = t[a] - margin_s, t[b - 1] + margin_s
        if spans and lo <= spans[-1][1]:
            spans[-1] = (spans[-1][0], max(spans[-1][1], hi))
        else:
            spans.append((lo, hi))
    return spans


#: Actuators a mask rule exists for. The hook for the cabin/HVAC and pack heat-path model
#: (issue 12): once the thermal stage models an actuator, the caller names it in
#: ``modelled`` (``identify(..., modelled_actuators=...)``) and its spans are fitted instead of
#: masked.
ACTUATORS = ("cooling", "heating")


def actuator_spans(
    d: DriveArrays, heating_modelled: bool = False, modelled: tuple[str, ...] = ()
) -> list[tuple[float, float, str]]:
    """Spans of drive ``d`` where an actuator the passive heat balance lacks acts on the pack.

    Parameters
    ----------
    d : DriveArrays
        Uses ``ac_power_W`` and ``heater_power_W`` from ``d.meta['channels']`` when present
        (see :func:`thermal_pieces`), the temperature and the loader's suspect channels.
    heating_modelled : bool, optional
        A heating input is fitted (``heating_input``): the heater is then part of the model
        and not masked (the same as ``"heating"`` in ``modelled``).
    modelled : tuple of str, optional
        Actuators of :data:`ACTUATORS` the thermal model has (not masked).

    Returns
    -------
    list of (start_s, end_s, reason)
    """
    out: list[tuple[float, float, str]] = []
    if d.temperature_C is None:
        return out
    t, temp = d.time_s, d.temperature_C
    suspect = d.meta.get("suspect_channels", {}) or {}
    ac = d.meta.get("ac_power_W")
    if "heating" in modelled:
        heating_modelled = True
    if ac is not None and "ac_power_W" not in suspect and "cooling" not in modelled:
        cooling = (ac >= COOLING_AC_W) & (temp >= COOLING_FROM_C)
        for a, b in _spans(cooling, t, MASK_MARGIN_S):
            out.append((a, b, (
                f"active cooling: the A/C draws >= {COOLING_AC_W:g} W while the pack is at or "
                f"above {COOLING_FROM_C:g} C (refrigerant cooling of the pack, not in the "
                "passive heat balance)"
            )))  # fmt: skip
    heater = d.heater_power_W
    if heater is not None and not heating_modelled and "heater_power_W" not in suspect:
        heating = (heater >= HEATING_ON_W) & (temp < HEATING_BELOW_C)
        for a, b in _spans(heating, t, MASK_MARGIN_S):
            out.append((a, b, (
                f"pack heating: the heater draws >= {HEATING_ON_W:g} W while the pack is below "
                f"{HEATING_BELOW_C:g} C (heat from the coolant loop, not modelled; fit it with "
                "a heating input)"
            )))  # fmt: skip
    out.sort()
    return out


def slice_drive(d: DriveArrays, rows: slice, name: str) -> DriveArrays:
    """The rows ``rows`` of a drive as a drive of its own, time kept."""

    def cut(x):
        return None if x is None else x[rows]

    return DriveArrays(
        name=name, time_s=d.time_s[rows], speed_mps=d.speed_mps[rows],
        accel_mps2=d.accel_mps2[rows], grade=d.grade[rows], force_N=cut(d.force_N),
        current_A=cut(d.current_A), voltage_V=cut(d.voltage_V),
        temperature_C=cut(d.temperature_C), ambient_C=cut(d.ambient_C),
        aux_power_W=cut(d.aux_power_W), soc_pct=cut(d.soc_pct),
        heater_power_W=cut(d.heater_power_W), source=d.source, meta=d.meta,
    )  # fmt: skip


def thermal_pieces(
    drives: list[DriveArrays], heating_modelled: bool = False, modelled: tuple[str, ...] = ()
) -> tuple[list[DriveArrays], list[str]]:
    """The drives for the thermal stage with actuator spans cut out, and what was masked.

    Returns
    -------
    pieces : list of DriveArrays
        Unmasked drives as they are; a masked drive as its pieces outside the spans (named
        ``NAME#1``, ``NAME#2``...), each at least :data:`MIN_PIECE_S` long.
    notes : list of str
        One line per masked span: drive, times and reason.
    """
    pieces: list[DriveArrays] = []
    notes: list[str] = []
    for d in drives:
        spans = actuator_spans(d, heating_modelled, modelled)
        if not spans:
            pieces.append(d)
            continue
        keep = np.ones(len(d), dtype=bool)
        for a, b, why in spans:
            keep &= ~((d.time_s >= a) & (d.time_s <= b))
            masked = float(min(b, d.time_s[-1]) - max(a, d.time_s[0]))
            notes.append(
                f"{d.name}: {max(a, d.time_s[0]):.0f}-{min(b, d.time_s[-1]):.0f} s "
                f"({masked / 60:.1f} min) masked in the thermal stage: {why}"
            )
        edges = np.flatnonzero(np.diff(np.concatenate([[0], keep.astype(np.int8), [0]])))
        k = 0
        for a, b in zip(edges[0::2], edges[1::2], strict=True):
            if d.time_s[b - 1] - d.time_s[a] < MIN_PIECE_S:
                continue
            k += 1
            pieces.append(slice_drive(d, slice(a, b), f"{d.name}#{k}"))
        if k == 0:
            notes.append(f"{d.name}: no unmasked piece of {MIN_PIECE_S:g} s or more is left")
    return pieces, notes

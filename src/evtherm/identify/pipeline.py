"""Identification of a whole parameter set: the stages in order, as the data's channels allow.

``force -> current -> thermal`` (the seed paper, Section 3) when the data have a force channel;
``vehicle+current -> thermal`` when they do not (road logs). Each stage uses the drives that
have its channels; a stage none of the drives can feed is skipped and the report says why.

The data decide what each stage may use (:mod:`evtherm.identify.screen`): drives whose channel
a stage needs is stuck are left out of it, spans where an unmodelled actuator acts are cut out
of the thermal stage. With the default free set, the identifiability analysis decides which
parameters stay free: a parameter the data cannot resolve (rank deficiency, held at a bound,
correlated beyond 0.95 with another, or a relative standard error above 1) is fixed at its base
value and the stage refitted, and the report says which and why. Every identified set goes
through the consistency check of :mod:`evtherm.check`.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass, field

import numpy as np

from ..errors import DataError, InputError
from ..params import Params, split_key
from .cabin import AC_COP as AC_COP_KEY
from .cabin import CAB_GAIN, CABIN_KEYS, LOOP_KEYS, cabin_drives, fit_cabin
from .data import DriveArrays, drive_arrays
from .estimates import CORRELATION_WARNING, StageResult
from .screen import Screening, screen_drive, thermal_pieces
from .stages import (
    ACTIVATION,
    BATTERY_KEYS,
    CAPACITY,
    CURRENT_KEYS,
    FORCE_KEYS,
    JOINT_KEYS,
    LOG_FLOOR,
    LOSS_KEYS,
    LOSS_POSITIVE,
    MASS,
    PAPER_FREE,
    POSITIVE_KEYS,
    R_BATT,
    RESISTANCE_KEYS,
    ROLLING,
    VOLTAGE,
    fit_battery,
    fit_current,
    fit_force,
    fit_resistance,
    fit_thermal_linear,
    fit_vehicle_current,
    fit_vehicle_losses,
    loss_candidates,
    loss_form,
    model_force,
)
from .thermal import KERNEL_KEYS, fit_thermal, start_values

THERMAL_METHODS = ("output-error", "integral", "derivative")


#: The default candidate free set: the paper's nine plus what road logs with SOC and voltage
#: identify. The identifiability analysis then fixes those the data cannot resolve.
DEFAULT_FREE = (*PAPER_FREE, ROLLING, CAPACITY, VOLTAGE)
#: A free parameter whose standard error exceeds this fraction of its value is not identified
#: by the data (its 95 % interval spans more than a factor of about 50 in log coordinates).
RELATIVE_ERROR_LIMIT = 1.0
#: Positive parameters for which zero is a physical value (no auxiliary load): driven to their
#: floor by the data, they are fixed there; any other positive parameter driven to zero is
#: not resolved and keeps its base value.
ZERO_ALLOWED = (
    "powertrain.aux_current_A",
    "powertrain.loss_quadratic_per_W",
    "powertrain.loss_linear",
    "powertrain.accessory_power_W",
    "powertrain.loss_noload_W",
    CAB_GAIN,
)
#: Weight of each drive's charge (energy) in the vehicle+losses fit.
ENERGY_WEIGHT = 3.0
#: Sample spacing at which the thermal stage compares model and measurement [s].
THERMAL_OBSERVE_EVERY_S = 1.0


@dataclass
class Identification:
    """The outcome of :func:`identify`.

    Attributes
    ----------
    params : Params
        The base set with every identified value replaced, each with a source string.
    stages : list of StageResult
        The stages that ran, in order (the final fit of each, after the free set was pruned).
    skipped : dict of str to str
        Stage -> why it did not run.
    notes : list of str
        Decisions taken (parameters imposed, drives left out of a stage).
    drives : list of str
        Names of the drives fitted.
    fixed_by_data : dict of str to str
        Parameter -> why the identifiability analysis fixed it at its base value.
    masked : list of str
        Spans cut out of the thermal stage, with the reason.
    left_out : dict of str to dict
        Stage -> {drive: reason} for drives a stage could not use.
    check : dict or None
        The consistency check of the identified set (``consistent``, ``problems``,
        ``notes``; :func:`evtherm.check.check_params`).
    """

    params: Params
    stages: list[StageResult] = field(default_factory=list)
    skipped: dict[str, str] = field(default_factory=dict)
    notes: list[str] = field(default_factory=list)
    drives: list[str] = field(default_factory=list)
    fixed_by_data: dict[str, str] = field(default_factory=dict)
    masked: list[str] = field(default_factory=list)
    left_out: dict[str, dict[str, str]] = field(default_factory=dict)
    check: dict | None = None
    cv: dict | None = None

    @property
    def warnings(self) -> list[str]:
        return [w for s in self.stages for w in s.warnings]

    @property
    def physical(self) -> bool:
        """True when the consistency check found no problem (or was not run)."""
        return self.check is None or bool(self.check.get("consistent", True))

    def stage(self, name: str) -> StageResult | None:
        return next((s for s in self.stages if s.stage == name), None)

    def to_dict(self) -> dict:
        return {
            "drives": self.drives,
            "stages": [s.to_dict() for s in self.stages],
            "skipped": self.skipped,
            "notes": self.notes,
            "warnings": self.warnings,
            "fixed_by_data": self.fixed_by_data,
            "masked": self.masked,
            "left_out": self.left_out,
            "check": self.check,
            "cross_validation": self.cv,
            "parameters": {
                k: {"value": self.params.get(k), "source": self.params.sources.get(k)}
                for s in self.stages
                for k in s.names
                if "[" not in k and k != "heating_gain"
            },
        }


def parse_free(text: str | Sequence[str] | None) -> list[str] | None:
    """``"a,b"`` or a list of keys -> validated list of keys (None stays None)."""
    if text is None:
        return None
    items = text.split(",") if isinstance(text, str) else list(text)
    keys = [k.strip() for k in items if k.strip()]
    allowed = (set(JOINT_KEYS) | set(KERNEL_KEYS) | set(BATTERY_KEYS) | set(LOSS_KEYS)
               | set(RESISTANCE_KEYS) | set(CABIN_KEYS) | set(LOOP_KEYS))  # fmt: skip
    for k in keys:
        split_key(k)  # unknown key: ParameterError with a suggestion
        if k not in allowed:
            raise InputError(
                f"--free {k}: not an identifiable parameter (choose among "
                f"{', '.join(sorted(allowed))})"
            )
    return keys


def default_free(params: Params) -> list[str]:
    """The default candidate free set for ``params`` (:data:`DEFAULT_FREE`).

    ``battery.voltage_V`` is left out when the set has a voltage curve (the constant is then
    not used by the model); the battery resistance and its activation energy are candidates
    when the set has a resistance (:func:`~evtherm.identify.stages.fit_resistance`). A set
    whose powertrain is the loss polynomial of issue 11
    (:func:`~evtherm.identify.stages.loss_form`) has the loss stage's candidates instead of the
    paper's auxiliary current and efficiencies (:func:`~evtherm.identify.stages.
    loss_candidates`: the vehicle in its own form, c1, c2 and the constant load).
    """
    keys = list(DEFAULT_FREE)
    if params.battery.voltage_curve is not None:
        keys.remove(VOLTAGE)
    if loss_form(params):
        keys = [k for k in keys if k not in (*CURRENT_KEYS, *FORCE_KEYS)]
        keys = loss_candidates(params) + keys
    if params.battery.resistance_ohm > 0.0:
        keys += list(RESISTANCE_KEYS)
    return keys


def _source(stage: StageResult, key: str, drive_names: Sequence[str]) -> str:
    se = stage.stderr.get(key, float("nan"))
    lo, hi = stage.interval95.get(key, (float("nan"), float("nan")))
    names = ", ".join(drive_names)
    if len(names) > 120:
        names = f"{len(drive_names)} drives ({drive_names[0]} ... {drive_names[-1]})"
    return (
        f"evtherm fit, {stage.stage} stage, on {names}; standard error {se:.4g}, "
        f"95 % interval [{lo:.4g}, {hi:.4g}]"
    )


def not_identified(
    stage: StageResult, candidates: Sequence[str]
) -> tuple[str, str, float | None] | None:
    """The parameter among ``candidates`` the data resolve worst, why, and the value to fix it
    at (None: its base value); None if all are resolved.

    In order: a direction the Jacobian does not see (no finite standard error); an estimate
    held at a bound; a pair correlated beyond :data:`~evtherm.identify.estimates.
    CORRELATION_WARNING` (the member with the larger relative standard error); a relative
    standard error above :data:`RELATIVE_ERROR_LIMIT` for a positive quantity. A parameter
    held at a bound is fixed at that bound (the data push it there and the bound is the
    physical limit); the others at their base value (the data carry no information on them).
    """
    names = [k for k in stage.names if k in candidates]
    if len(names) == 0:
        return None

    def rel(k):
        v, se = stage.values.get(k, np.nan), stage.stderr.get(k, np.nan)
        return float(se / abs(v)) if np.isfinite(se) and v != 0 else np.inf

    blind = [k for k in names if not np.isfinite(stage.stderr.get(k, np.nan))]
    if blind:
        return (
            blind[0],
            (
                f"the {stage.stage} stage's Jacobian is rank-deficient in it (no finite standard "
                "error: these data do not see it)"
            ),
            None,
        )
    at_bound = [k for k in stage.info.get("at_bound", []) if k in names]
    if at_bound:
        k = at_bound[0]
        value = float(stage.values[k])
        if k in LOG_FLOOR and value <= 1.01 * LOG_FLOOR[k] and k not in ZERO_ALLOWED:
            why = (
                f"the {stage.stage} fit drives it to zero ({value:.3g}), which is not physical "
                "for it: these data do not resolve it"
            )
            return k, why, None
        if k in LOG_FLOOR and value <= 1.01 * LOG_FLOOR[k]:
            why = (
                f"the {stage.stage} fit drives it to zero ({value:.3g}, the floor of its log "
                "coordinate), a physical value for it: fixed at 0"
            )
            return k, why, 0.0
        why = (
            f"its {stage.stage} estimate is held at the bound {value:.4g}: the unconstrained "
            "optimum is not physical, the bound is the closest physical value"
        )
        return k, why, value
    index = {k: j for j, k in enumerate(stage.names)}
    worst = None
    corr = np.asarray(stage.correlation)
    for a_i, a in enumerate(names):
        for b in names[a_i + 1 :]:
            c = corr[index[a], index[b]]
            if (
                np.isfinite(c)
                and abs(c) > CORRELATION_WARNING
                and (worst is None or abs(c) > abs(worst[2]))
            ):
                worst = (a, b, c)
    if worst is not None:
        a, b, c = worst
        k, other = (a, b) if rel(a) >= rel(b) else (b, a)
        return (
            k,
            (
                f"it is not separable from {other} in the {stage.stage} stage (correlation "
                f"{c:+.3f}); {k} has the larger relative standard error ({rel(k):.2g} against "
                f"{rel(other):.2g})"
            ),
            None,
        )
    # a positive quantity known to no better than its own size is not identified (for a signed
    # one such as the entropic coefficient or the heat offset, it is only compatible with zero)
    positive = [k for k in names if k in POSITIVE_KEYS or k in LOSS_POSITIVE or k == R_BATT]
    loose = max(positive, key=rel) if positive else None
    if loose is not None and rel(loose) > RELATIVE_ERROR_LIMIT and loose in ZERO_ALLOWED:
        return (
            loose,
            (
                f"its {stage.stage} estimate ({stage.values[loose]:.3g}) is below its standard "
                f"error ({stage.stderr[loose]:.3g}): compatible with zero, a physical value "
                "for it: fixed at 0"
            ),
            0.0,
        )
    if loose is not None and rel(loose) > RELATIVE_ERROR_LIMIT:
        return (
            loose,
            (
                f"its {stage.stage} standard error ({stage.stderr[loose]:.3g}) exceeds its value "
                f"({stage.values[loose]:.4g}): these data do not resolve it"
            ),
            None,
        )
    return None


def _prune(fit, free: list[str], prune: bool, out: Identification, params: Params):
    """Run ``fit(free, params)``; while a parameter is not identified, fix it and refit.

    Returns
    -------
    stage : StageResult or None
        The last fit (None when every parameter was fixed).
    params : Params
        ``params`` with the values fixed at a bound.
    """
    free = list(free)
    stage = fit(free, params)
    while prune and free:
        found = not_identified(stage, free)
        if found is None:
            break
        key, why, value = found
        free.remove(key)
        out.fixed_by_data[key] = why
        if value is None:
            out.notes.append(f"{key} fixed at its base value {params.get(key):.6g}: {why}")
        else:
            params = params.with_values(
                {key: value}, source=f"evtherm fit: held at its bound by the data ({why})"
            )
            out.notes.append(f"{key} fixed at {value:.6g}: {why}")
        if not free:
            return None, params
        stage = fit(free, params)
    return stage, params


#: Channels that are not stage inputs but are carried along in ``DriveArrays.meta``: the A/C
#: power and coolant temperatures for the actuator masks, the elevation for the air density.
META_CHANNELS = ("ac_power_W", "elevation_m")


def _measured_channels(drive, arrays: DriveArrays) -> DriveArrays:
    """Carry :data:`META_CHANNELS` along (finite ones only)."""
    frame = getattr(drive, "data", None)
    if frame is None:
        return arrays
    for name in META_CHANNELS:
        if name in frame.columns:
            x = frame[name].to_numpy(dtype=float)
            if np.isfinite(x).all():
                arrays.meta = dict(arrays.meta)
                arrays.meta[name] = x
    return arrays


def identify(
    drives: Sequence,
    params: Params,
    free: Sequence[str] | None = None,
    bounds: dict | None = None,
    thermal_method: str = "output-error",
    fit_initial: bool = True,
    use_aux: bool = True,
    progress: Callable[[str], None] | None = None,
    loss: str = "linear",
    heating_input: bool = False,
    thermal_below_C: float | None = None,
    prune: bool | None = None,
    mask_actuators: bool = True,
    screen: bool = True,
    current_loss: str = "linear",
    check: bool = True,
    observe_every_s: float | None = THERMAL_OBSERVE_EVERY_S,
    modelled_actuators: Sequence[str] = (),
    energy_weight: float = ENERGY_WEIGHT,
) -> Identification:
    """Identify the model's parameters from measured drives, stage by stage.

    Parameters
    ----------
    drives : sequence of MeasuredDrive or DriveArrays
        Measured drives (see :func:`evtherm.identify.data.load_measured`).
    params : Params
        Base set: start and imposed values.
    free : sequence of str, optional
        Keys to identify. By default the candidates of :func:`default_free` (the paper's nine,
        rolling resistance, capacity and constant voltage), of which those the data's channels
        allow, pruned by the identifiability analysis. Without a force channel the mass is
        imposed (it is not separable from the efficiencies by the electrical power alone).
    bounds : dict, optional
        ``{key: (lower, upper)}`` overriding the physical defaults.
    thermal_method : {"output-error", "integral", "derivative"}
        The thermal stage: output-error (default; started from the integral form), the
        integral linear form alone, or the paper's derivative form alone.
    fit_initial : bool, optional
        Free each drive's initial temperature in the output-error fit.
    use_aux : bool, optional
        Take a measured auxiliary power (heater + A/C) as a known load.
    progress : callable, optional
        Receives a line of text at each stage (the CLI prints it; the library does not).
    loss : str, optional
        Loss of the output-error thermal fit (``"linear"`` or a robust one, ``"soft_l1"``...).
    heating_input : bool, optional
        Let a fraction ``heating_gain`` (fitted, in [0, 1]) of the measured heater power heat
        the pack in the output-error thermal fit (winter drives with battery heating).
    thermal_below_C : float, optional
        Leave out of the thermal stage the drives whose measured temperature reaches this
        value [C] (e.g. where a pack is cooled actively, which the passive model lacks).
    prune : bool, optional
        Fix the parameters the data do not identify and refit (see the module docstring).
        Default: True with the default free set, False with an explicit ``free``.
    mask_actuators : bool, optional
        Cut spans where an unmodelled actuator acts out of the thermal stage
        (:func:`evtherm.identify.screen.thermal_pieces`).
    screen : bool, optional
        Leave drives whose needed channel is stuck out of a stage
        (:func:`evtherm.identify.screen.screen_drive`).
    current_loss : str, optional
        Loss of the vehicle+current fit (``"linear"``, ``"soft_l1"``, ``"huber"``).
    check : bool, optional
        Run the consistency check on the identified set (``Identification.check``).
    observe_every_s : float, optional
        Spacing at which the thermal and the vehicle+losses stages compare model and
        measurement [s].
    modelled_actuators : sequence of str, optional
        Actuators (``"cooling"``, ``"heating"``: :data:`evtherm.identify.screen.ACTUATORS`)
        the thermal model has, whose spans are then not masked: the hook for the cabin and
        pack heat-path model of issue 12 (none today; ``heating_input`` implies
        ``"heating"``).
    energy_weight : float, optional
        Weight of each drive's charge in the vehicle+losses fit (one residual per drive; see
        :func:`~evtherm.identify.stages.fit_vehicle_losses`).

    Returns
    -------
    Identification

    Raises
    ------
    DataError
        When no stage can run on these data (the message says why for each).
    """
    if thermal_method not in THERMAL_METHODS:
        raise InputError(
            f"thermal method {thermal_method!r}: expected one of {', '.join(THERMAL_METHODS)}"
        )
    say = progress or (lambda _text: None)
    arrays = [
        d if isinstance(d, DriveArrays) else _measured_channels(d, drive_arrays(d, use_aux=use_aux))
        for d in drives
    ]
    if not arrays:
        raise InputError("identify: no drives given")
    explicit = free is not None
    free = list(default_free(params) if free is None else free)
    if prune is None:
        prune = not explicit
    out = Identification(params=params, drives=[d.name for d in arrays])
    current = params
    screened = {d.name: screen_drive(d, params) if screen else Screening(d.name) for d in arrays}

    def usable(stage: str, pool: list[DriveArrays], *channels: str) -> list[DriveArrays]:
        keep = []
        for d in pool:
            s = screened[d.name]
            if s.usable(*channels):
                keep.append(d)
            else:
                out.left_out.setdefault(stage, {})[d.name] = s.reasons(*channels)
        if len(keep) < len(pool):
            out.notes.append(
                f"left out of the {stage} stage: "
                + "; ".join(f"{n} ({r})" for n, r in out.left_out[stage].items())
            )
        return keep

    def apply(stage: StageResult, used: list[DriveArrays]) -> None:
        nonlocal current
        values = {k: v for k, v in stage.values.items() if k in stage.names and "[" not in k}
        values.pop("heating_gain", None)
        names = sorted({d.name.split("#")[0] for d in used}, key=out.drives.index)
        for k, v in values.items():
            current = current.with_values({k: v}, source=_source(stage, k, names))
        out.stages.append(stage)

    losses = loss_form(params) or any(k in free for k in LOSS_KEYS if k not in FORCE_KEYS)
    loss_free: list[str] = []
    free_before = list(free)
    if losses:
        # with a force channel the force stage keeps the vehicle; the loss stage the rest
        has_force = any(d.has("force_N") for d in arrays)
        moved = [k for k in LOSS_KEYS if not (has_force and k in FORCE_KEYS)]
        loss_free = [k for k in moved if k in free]
        free = [k for k in free if k not in moved]
    vehicle_free = [k for k in FORCE_KEYS if k in free]
    current_free = [k for k in CURRENT_KEYS if k in free]
    # E_a is identified from the voltage (resistance stage); the thermal stage shares it
    thermal_free = [k for k in KERNEL_KEYS if k in free and k != ACTIVATION]
    with_force = [d for d in arrays if d.has("force_N")]
    with_current = [d for d in arrays if d.has("current_A")]

    force_stage = None
    if vehicle_free and with_force:
        say(f"stage 1/3, force: {', '.join(vehicle_free)} from {len(with_force)} drive(s)")
        force_stage, current = _prune(
            lambda f, p: fit_force(with_force, p, f, bounds), vehicle_free, prune, out, current
        )
        if force_stage is not None:
            apply(force_stage, with_force)
    if vehicle_free and not with_force:
        if not with_current:
            out.skipped["force"] = "no drive has a force_N or a current_A channel"
        else:
            joint_free = list(vehicle_free)
            if MASS in joint_free and not explicit:
                joint_free.remove(MASS)
                out.notes.append(
                    "no force channel: vehicle.mass_kg is imposed from the base set "
                    f"({params.vehicle.mass_kg:g} kg), because the electrical power cannot "
                    "separate the mass from the efficiencies (free it explicitly to see the "
                    "correlation)"
                )
            joint_free += current_free
            out.skipped["force"] = "no force_N channel: vehicle fitted with the current model"
            used = usable("vehicle+current", with_current, "current_A", "speed_mps")
            if not used:
                out.skipped["vehicle+current"] = (
                    "no drive has a usable current and speed: "
                    + "; ".join(f"{n}: {r}" for n, r in out.left_out["vehicle+current"].items())
                )
            else:
                say(
                    f"stage 1+2/3, vehicle+current (no force channel): {', '.join(joint_free)} "
                    f"from {len(used)} drive(s)"
                )
                stage, current = _prune(
                    lambda f, p: fit_vehicle_current(used, p, f, bounds, loss=current_loss),
                    joint_free, prune, out, current,
                )  # fmt: skip
                if stage is not None:
                    apply(stage, used)
            current_free = []
    if current_free:
        if not with_current:
            out.skipped["current"] = "no drive has a current_A channel"
        else:
            used = usable("current", with_current, "current_A", "speed_mps")
            force = None
            if force_stage is not None and used:
                force = model_force(used, current)  # the paper: force of the stage-1 model
            if not used:
                out.skipped["current"] = "no drive has a usable current and speed"
            else:
                say(f"stage 2/3, current: {', '.join(current_free)} from {len(used)} drive(s)")
                stage, current = _prune(
                    lambda f, p: fit_current(used, p, f, bounds, force_N=force),
                    current_free, prune, out, current,
                )  # fmt: skip
                if stage is not None:
                    apply(stage, used)
    elif not vehicle_free and not any(k in free for k in CURRENT_KEYS) and not losses:
        out.skipped.setdefault("current", "no current-model parameter free")
    if losses and loss_free:
        if not with_current:
            out.skipped["vehicle+losses"] = "no drive has a current_A channel"
        elif loss_free:
            used = usable("vehicle+losses", with_current, "current_A", "speed_mps")
            if not used:
                out.skipped["vehicle+losses"] = (
                    "no drive has a usable current and speed: "
                    + "; ".join(f"{n}: {r}" for n, r in out.left_out["vehicle+losses"].items())
                )
            else:
                pt = current.powertrain
                acc, c0 = "powertrain.accessory_power_W", "powertrain.loss_noload_W"
                if acc in loss_free and c0 not in loss_free and pt.loss_noload_W != 0.0:
                    # one constant at every sample: fitted as the accessory load (c0 held at 0
                    # would otherwise bound the sum from below)
                    total = pt.loss_noload_W + pt.accessory_power_W
                    current = current.with_values(
                        {c0: 0.0},
                        source=(
                            "evtherm fit: carried by powertrain.accessory_power_W (c0 and the "
                            "accessories act at every sample; the fit gives their sum)"
                        ),
                    )
                    current = current.with_values({acc: total}, source="start value: c0 + "
                                                  "accessories of the base set")  # fmt: skip
                    out.notes.append(
                        f"{c0} ({pt.loss_noload_W:g} W) moved into {acc}: both act at every "
                        "sample, so the data give only their sum, fitted as the accessory load"
                    )
                say(f"stage 1+2/3, vehicle+losses: {', '.join(loss_free)} from {len(used)} "
                    "drive(s)")  # fmt: skip
                stage, current = _prune(
                    lambda f, p: fit_vehicle_losses(
                        used, p, f, bounds, loss=current_loss, observe_every_s=observe_every_s,
                        energy_weight=energy_weight,
                    ),
                    loss_free, prune, out, current,
                )  # fmt: skip
                if stage is not None:
                    apply(stage, used)
                if not with_force:
                    out.skipped["force"] = "no force_N channel: vehicle fitted with the loss model"
    free = free_before

    battery_free = [k for k in BATTERY_KEYS if k in free]
    if battery_free:
        needs = {CAPACITY: ("current_A", "soc_pct"), VOLTAGE: ("current_A", "voltage_V")}
        pools = {k: usable(f"battery ({k})", [d for d in with_current if d.has(*needs[k])],
                           *needs[k]) for k in battery_free}  # fmt: skip
        usable_keys = [k for k in battery_free if pools[k]]
        # one stage on the drives every usable key can use
        common = [d for d in with_current if all(d in pools[k] for k in usable_keys)]
        if usable_keys and common:
            say(f"battery: {', '.join(usable_keys)} from {len(common)} drive(s)")
            apply(fit_battery(common, current, usable_keys), common)
        else:
            out.skipped["battery"] = "the drives lack a usable current_A with soc_pct or voltage_V"

    resistance_free = [k for k in RESISTANCE_KEYS if k in free]
    if resistance_free:
        needs = ("current_A", "voltage_V")
        if ACTIVATION in resistance_free:
            if not any(d.has("temperature_C") for d in arrays) and R_BATT in resistance_free:
                resistance_free.remove(ACTIVATION)
                why = "no drive has a temperature channel (the resistance stage fits R_ref alone)"
                out.fixed_by_data[ACTIVATION] = why
                out.notes.append(f"{ACTIVATION} kept at {params.get(ACTIVATION):g}: {why}")
            else:
                needs += ("temperature_C",)
        pool = usable("resistance", [d for d in arrays if d.has(*needs)], *needs)
        if not pool:
            out.skipped["resistance"] = f"no drive has usable {', '.join(needs)} channels"
        else:
            say(f"resistance: {', '.join(resistance_free)} from the current steps of "
                f"{len(pool)} drive(s)")  # fmt: skip
            try:
                stage, current = _prune(
                    lambda f, p: fit_resistance(pool, p, f, bounds), resistance_free, prune,
                    out, current,
                )  # fmt: skip
            except InputError as exc:
                out.skipped["resistance"] = str(exc)
            else:
                if stage is not None:
                    apply(stage, pool)

    if thermal_free or heating_input:
        with_temp = [d for d in arrays if d.has("temperature_C", "current_A")]
        if thermal_below_C is not None:
            hot = [d.name for d in with_temp if np.max(d.temperature_C) >= thermal_below_C]
            if hot:
                out.notes.append(
                    f"left out of the thermal stage (temperature reaches {thermal_below_C:g} C): "
                    + ", ".join(hot)
                )
            with_temp = [d for d in with_temp if d.name not in hot]
        if with_temp:
            with_temp = usable("thermal", with_temp, "current_A", "temperature_C")
        if with_temp and mask_actuators and thermal_method == "output-error":
            with_temp, masked = thermal_pieces(
                with_temp, heating_modelled=heating_input, modelled=tuple(modelled_actuators)
            )
            out.masked += masked
        if not with_temp:
            why = "no drive has a usable temperature_C and current_A"
            if out.left_out.get("thermal"):
                why += ": " + "; ".join(f"{n}: {r}" for n, r in out.left_out["thermal"].items())
            out.skipped["thermal"] = why
        else:
            if sum(d.has("temperature_C", "current_A") for d in arrays) < len(arrays):
                out.notes.append(
                    f"thermal stage on {len(with_temp)} of {len(arrays)} drives (the others have "
                    "no temperature channel)"
                )
            linear_free = [k for k in thermal_free if k != "thermal.heat_capacity_J_K"]
            if thermal_method in ("integral", "derivative"):
                if len(linear_free) < len(thermal_free):
                    out.notes.append(
                        "thermal.heat_capacity_J_K is imposed in the linear thermal stage (the "
                        "heat balance is homogeneous in it); use the output-error fit to free it"
                    )
                say(f"stage 3/3, thermal ({thermal_method}): {', '.join(linear_free)}")
                stage = fit_thermal_linear(
                    with_temp, current, linear_free, bounds, method=thermal_method
                )
                apply(stage, with_temp)
            else:
                say(f"stage 3/3, thermal (output-error): {', '.join(thermal_free)} from "
                    f"{len(with_temp)} drive(s) or pieces")  # fmt: skip
                heat = None
                if heating_input:
                    heat = [d.heater_power_W if d.heater_power_W is not None
                            else np.zeros(len(d)) for d in with_temp]  # fmt: skip

                warm: dict = {}

                def fit(f, p):
                    lin = [k for k in f if k != "thermal.heat_capacity_J_K"]
                    if warm:  # a refit after fixing a parameter starts where the last ended
                        start = {k: warm[k] for k in f if k in warm}
                    else:
                        start = start_values(with_temp, p, lin, observe_every_s=observe_every_s)
                    stage = fit_thermal(
                        with_temp, p, f, bounds, fit_initial=fit_initial,
                        start=start, progress=say, loss=loss, heat_W=heat,
                        fit_heat_gain=heating_input, observe_every_s=observe_every_s,
                    )  # fmt: skip
                    state = "converged" if stage.info["converged"] else "did NOT converge"
                    say(
                        f"  thermal output-error fit {state} after {stage.info['iterations']} "
                        f"iterations ({stage.info['message']})"
                    )
                    warm.update(stage.values)
                    return stage

                if thermal_free or heating_input:
                    stage, current = _prune(fit, thermal_free, prune, out, current)
                    if stage is None and heating_input:
                        stage = fit([], current)
                    if stage is not None:
                        apply(stage, with_temp)
    cabin_free = [k for k in CABIN_KEYS + LOOP_KEYS if k in free]
    if cabin_free:
        pool = cabin_drives(arrays)
        if not pool:
            out.skipped["cabin"] = (
                "no drive has a cabin_C channel with the ambient and a logged heater or A/C power"
            )
        else:
            say(f"cabin: {', '.join(cabin_free)} from the cabin sensor of {len(pool)} drive(s)")
            try:
                stage, current = _prune(
                    lambda f, p: fit_cabin(pool, p, f, bounds), cabin_free, prune, out, current
                )
            except ValueError as exc:
                out.skipped["cabin"] = str(exc)
            else:
                if stage is not None:
                    apply(stage, [d for d in pool if d.name in stage.info["drives"]])
                    if AC_COP_KEY in cabin_free and AC_COP_KEY not in stage.names:
                        out.notes.append(
                            f"{AC_COP_KEY} kept at {current.get(AC_COP_KEY):g}: no drive draws "
                            "a mean A/C power of 50 W or more"
                        )
    if not out.stages:
        have = sorted({c for d in arrays for c in ("force_N", "current_A", "voltage_V",
                       "temperature_C", "soc_pct") if getattr(d, c) is not None})  # fmt: skip
        raise DataError(
            f"{arrays[0].source or arrays[0].name}: nothing to identify: the free parameters "
            f"({', '.join(free)}) need force_N, current_A or temperature_C channels that "
            f"carry information; the data have {', '.join(have) or 'only time and speed'} "
            f"({'; '.join(f'{k}: {v}' for k, v in out.skipped.items())})"
        )
    for key in free:
        if not any(key in s.names for s in out.stages) and key not in out.fixed_by_data:
            out.notes.append(f"{key} was asked free but no stage could identify it: kept at "
                             f"the base value {params.get(key)!r}")  # fmt: skip
    out.params = current
    if check:
        out.check = consistency(current)
    return out


def consistency(params: Params) -> dict:
    """The consistency check of ``params`` as a dict (``consistent``, ``problems``, ``notes``)."""
    from ..check import check_params

    report = check_params(params)
    return {
        "consistent": report.consistent,
        "problems": list(report.problems),
        "notes": list(report.notes),
        "text": report.format(),
    }

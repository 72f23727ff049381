"""One sample at a time: the electrothermal model as an online estimator (a BMS task).

:class:`OnlineStepper` keeps the model state in a preallocated vector and advances it with
:func:`evtherm.engine.online.online_step`, a compiled function built from the same step
functions (:mod:`evtherm.engine.step`) as the batch loop and :func:`evtherm.simulation`.
Memory is O(1) whatever the drive length, and a step allocates nothing in compiled code (the
Python method returns a tuple of three floats; code compiled with numba can call
:func:`evtherm.engine.online.online_step` directly on the state vector).

Examples
--------
>>> from evtherm.online import OnlineStepper
>>> stepper = OnlineStepper("nissan-leaf-2013", t0_C=22.0, soc0_pct=97.0)
>>> for speed in (0.0, 5.0, 10.0, 15.0):
...     temperature_C, soc_pct, current_A = stepper.step(speed, 22.0, 1.0)
>>> current_A > 50.0, soc_pct < 97.0, temperature_C > 22.0
(True, True, True)
"""

from __future__ import annotations

import numpy as np

from . import guards
from .engine import compile as engine_compile
from .engine import layout as core
from .engine.layout import ocv_table, option_codes, pack_scalars, pack_vehicle
from .engine.online import FLAG_ETA_NEGATIVE, FLAG_INFEASIBLE, FLAG_SOC_FLOOR
from .engine.step import run_constants
from .errors import InputError
from .params import Params, load_params

__all__ = ["FLAG_ETA_NEGATIVE", "FLAG_INFEASIBLE", "FLAG_SOC_FLOOR", "OnlineStepper"]


class OnlineStepper:
    """A stateful model that takes one sample at a time and returns temperature, SOC, current.

    Parameters
    ----------
    params : Params or str
        Parameter set (or preset name / TOML path).
    t0_C : float
        Pack temperature at the first sample [C].
    soc0_pct : float
        State of charge at the first sample [%].
    drive_from : {"speed", "current"}
        What :meth:`step` receives: the vehicle speed [m/s] (the full chain: force, power,
        current) or the measured battery current [A] (discharge positive).
    integrator : {"exact", "euler"}
        Thermal step (Eq. 16 or Eq. 17), as in :func:`evtherm.simulation`.
    jit : bool
        Use the compiled step (default) or the same function as plain Python.

    Notes
    -----
    Sample ``k`` at time ``t_k`` is passed with ``dt_s = t_k - t_{k-1}`` (ignored for the
    first sample). The stepper first advances the state held since ``t_{k-1}`` over
    ``dt_s`` (zero-order hold: the current of sample ``k - 1`` acts until ``t_k``), then
    computes the acceleration by the backward difference of Eq. 15 and the current at
    sample ``k``. The values returned for sample ``k`` are therefore row ``k`` of
    :func:`evtherm.simulation` on the same drive, to rounding (the tests check 1e-12).

    With ``vehicle.interval_speed = 1`` (each step from the mean speed and acceleration of
    its interval, :func:`evtherm.vehicle.step_motion`) the current over ``[t_{k-1}, t_k]``
    is known only at sample ``k``: the temperature, SOC, charge, energy and distance
    returned at sample ``k`` are row ``k`` of :func:`evtherm.simulation`, and the current,
    voltage and flags those of the interval just ended (row ``k - 1``); the first sample
    returns the current at rest.

    Unlike a batch run the stepper never stops: a demand above what the pack can deliver is
    clipped to the maximum-power point and flagged (:attr:`flags`, :attr:`infeasible_steps`),
    and an SOC at or below the floor is flagged.
    """

    def __init__(
        self,
        params: Params | str,
        t0_C: float,
        soc0_pct: float,
        *,
        drive_from: str = "speed",
        integrator: str = "exact",
        jit: bool = True,
    ) -> None:
        params = params if isinstance(params, Params) else load_params(params)
        integrator_code, use_measured, _ = option_codes(integrator, drive_from)
        t0_C, soc0_pct = guards.check_initial_state("OnlineStepper", t0_C, soc0_pct)
        self.params = params
        self.drive_from = drive_from
        self.integrator = integrator
        config = np.zeros(core.N_CONFIG)
        run_constants(pack_scalars(params), pack_vehicle(params), config, 1, core.C_CONSTANTS)
        config[core.C_USE_MEASURED] = 1.0 if use_measured else 0.0
        config[core.C_INTEGRATOR] = integrator_code
        config[core.C_INTERVAL] = 1.0 if params.vehicle.interval_speed else 0.0
        self.config = config
        self.ocv_table_V = np.ascontiguousarray(ocv_table(params), dtype=float)
        self.state = np.zeros(core.N_STATE)
        self._t0_C = float(t0_C)
        self._soc0_pct = float(soc0_pct)
        self._step = engine_compile.kernel("online", jit)
        self.reset()

    def reset(self, t0_C: float | None = None, soc0_pct: float | None = None) -> None:
        """Start again from ``t0_C`` [C] and ``soc0_pct`` [%] (the constructor's by default)."""
        t0_C, soc0_pct = guards.check_initial_state(
            "OnlineStepper.reset", self._t0_C if t0_C is None else t0_C,
            self._soc0_pct if soc0_pct is None else soc0_pct,
        )  # fmt: skip
        state = self.state
        state[:] = 0.0
        state[core.X_TEMPERATURE] = t0_C
        state[core.X_SOC] = soc0_pct
        state[core.X_MODE] = core.MODE_OFF

    def step(
        self,
        value: float,
        ambient_C: float,
        dt_s: float,
        *,
        grade: float = 0.0,
        wind_mps: float = 0.0,
        aux_power_W: float = 0.0,
        btms_enable: bool = True,
    ) -> tuple[float, float, float]:
        """Take one sample and return ``(temperature_C, soc_pct, current_A)`` at it.

        Parameters
        ----------
        value : float
            Speed [m/s] (``drive_from="speed"``) or battery current [A] (``"current"``).
        ambient_C : float
            Ambient temperature [C].
        dt_s : float
            Time since the previous sample [s], > 0 (ignored for the first sample).
        grade : float, optional
            Road grade, rise over run [-].
        wind_mps : float, optional
            Headwind [m/s].
        aux_power_W : float, optional
            Extra electrical demand [W] (heater, A/C), added to the traction demand.
        btms_enable : bool, optional
            Whether the thermal-management system may run.

        Returns
        -------
        tuple of float
            Pack temperature [C], state of charge [%] and battery current [A] at this sample.
        """
        state = self.state
        guards.check_online_step(value, ambient_C, dt_s, grade, wind_mps, aux_power_W,
                                 self.drive_from)  # fmt: skip
        if state[core.X_STARTED] > 0.0 and not dt_s > 0.0:
            raise InputError(f"dt_s = {guards.number_text(dt_s)}: expected a time step > 0 s")
        self._step(
            state,
            self.config,
            self.ocv_table_V,
            float(value),
            float(ambient_C),
            float(dt_s),
            float(grade),
            float(wind_mps),
            float(aux_power_W),
            1.0 if btms_enable else 0.0,
        )
        out = (float(state[core.X_TEMPERATURE]), float(state[core.X_SOC]),
               float(state[core.X_CURRENT]))  # fmt: skip
        guards.check_online_outputs(out, self.steps)
        return out

    # read-only views of the state --------------------------------------------------------
    @property
    def temperature_C(self) -> float:
        """Pack temperature at the last sample [C]."""
        return float(self.state[core.X_TEMPERATURE])

    @property
    def soc_pct(self) -> float:
        """State of charge at the last sample [%]."""
        return float(self.state[core.X_SOC])

    @property
    def current_A(self) -> float:
        """Battery current at the last sample [A], discharge positive."""
        return float(self.state[core.X_CURRENT])

    @property
    def voltage_V(self) -> float:
        """Terminal voltage at the last sample [V]."""
        return float(self.state[core.X_VOLTAGE])

    @property
    def charge_Ah(self) -> float:
        """Charge drawn since the first sample [Ah]."""
        return float(self.state[core.X_CHARGE_AH])

    @property
    def energy_Wh(self) -> float:
        """Terminal energy drawn since the first sample [Wh]."""
        return float(self.state[core.X_ENERGY_WH])

    @property
    def distance_km(self) -> float:
        """Distance since the first sample [km] (0 when driven by current)."""
        return float(self.state[core.X_DISTANCE_KM])

    @property
    def elapsed_s(self) -> float:
        """Time since the first sample [s]."""
        return float(self.state[core.X_TIME_S])

    @property
    def btms_mode(self) -> int:
        """Thermostat mode at the last sample: 0 off, 1 heating, 2 cooling."""
        return int(self.state[core.X_MODE])

    @property
    def flags(self) -> int:
        """Flags of the last sample: 1 SOC at or below the floor, 2 infeasible, 4 eta < 0."""
        return int(self.state[core.X_STATUS])

    @property
    def infeasible_steps(self) -> int:
        """Samples whose demand exceeded what the pack can deliver (clipped)."""
        return int(self.state[core.X_INFEASIBLE_COUNT])

    @property
    def steps(self) -> int:
        """Samples taken since the start or the last :meth:`reset`."""
        return int(self.state[core.X_STEPS])

    def __repr__(self) -> str:
        return (
            f"OnlineStepper({self.params.name!r}: {self.steps} samples, "
            f"T = {self.temperature_C:.3f} C, SOC = {self.soc_pct:.3f} %, "
            f"i = {self.current_A:.2f} A)"
        )

"""A slow, plain-Python restatement of the evtherm model, written from the model notes.

It shares no code with the package: no ``evtherm`` import, no NumPy, only :mod:`math` and
:mod:`decimal`. Every equation is restated from ``../shared/docs/model-notes.md`` and the
documented conventions of ``docs/`` (row ``j`` holds the state at ``t_j`` and the current and
heat terms computed from it; inputs are held over ``[t_j, t_{j+1})``):

- force: Eq. 9 with signed drag and grade ``alpha = atan(grade)``, rolling resistance only while
  moving; or the road-load form ``A + B V + C (V+V_w)|V+V_w|``; acceleration Eq. 15, or, with
  ``vehicle.interval_speed`` 1, each row computed at the mean speed and the acceleration of
  the interval ``[t_j, t_{j+1}]`` it is held over (the last row at its own speed, at rest);
- current: Eq. 11-13 with the terminal-voltage drop, ``(U_oc - R i)(i - i_0) = P``, solved by
  the textbook quadratic formula and polished by Newton steps (not the package's rationalised
  root); the constant-voltage clip of a CC-CV charge;
- open-circuit voltage: the scaled-SOC curve of ``docs/voltage-curve.md`` evaluated from its
  formula, tabulated on a uniform 1001-point grid (the documented discretisation of the time
  loop) and interpolated linearly, flat beyond 0 and 100 %;
- heat: Eq. 1-6 with the BTMS terms; the exact step Eq. 16 evaluated in 50-digit decimal
  arithmetic (no series, no threshold); explicit Euler Eq. 17;
- charge, energy, distance, SOC: Eq. 18-21 (SOC sign corrected);
- the cabin (issue 12, ``hvac.enabled = 1``): ``C_cab dT_cab/dt = UA_cab (T_amb - T_cab) +
  Q_solar + Q_int + Q_cabin``, the controller's heat ``UA_cab (T_cab - T_amb) - Q_solar - Q_int +
  C_cab/tau (T_set - T_cab)`` from the heater (a share ``f`` to the pack, ``1 - f`` to the
  cabin, within its maximum) or the A/C (within its maximum), electrical power heat over the
  COP line of the ambient clamped to -40..60 C, drawn from the pack; the cabin's exact step in
  50 digits like the pack's; a drive's ``heat_W`` into the pack;
- the heater's coolant loop (``hvac.heater_loop = 1``: the heater heats a loop node, the loop
  the cabin through the heater core ``k (T_loop - T_cab)``, the heater tracking the supply
  temperature ``min(T_cab + Q/k, T_sup,max)``) and the cabin's interior mass
  (``hvac.interior_heat_capacity_J_K``, ``hvac.interior_conductance_W_K`` both > 0: a node
  exchanging ``g (T_cab - T_int)`` with the cabin air, whose losses the controller's demand
  includes): the nodes' linear system with the heat held over the step, stepped exactly by the
  Taylor series of the exponential of the augmented matrix ``[[A dt, b dt], [0, 0]]`` applied
  to ``(x, 1)``, summed in 60-digit decimal arithmetic until the terms vanish (halving the step
  while ``|A dt|`` is large).

The parameters are a flat dict with the keys of the parameter files (``thermal.conductance_W_K``
...); the voltage curve is given as ``("scaled-soc", coefficients, epsilon)`` or a constant.
"""

from __future__ import annotations

import math
from decimal import Decimal, localcontext

KELVIN = 273.0  # the paper's offset (model notes, Conventions)
TABLE_POINTS = 1001
OFF, HEAT, COOL = 0, 1, 2


# --- open-circuit voltage ------------------------------------------------------------------
def scaled_soc_voltage(coefficients, epsilon, soc_pct):
    """``U(s) = K0 + K1/s + ... + K5 s + K6 ln s + K7 ln(1 - s)``, SOC clamped to 0..100 %."""
    x = min(max(soc_pct, 0.0), 100.0) / 100.0
    s = epsilon + (1.0 - 2.0 * epsilon) * x
    k = coefficients
    return (
        k[0] + k[1] / s + k[2] / s**2 + k[3] / s**3 + k[4] / s**4
        + k[5] * s + k[6] * math.log(s) + k[7] * math.log(1.0 - s)
    )  # fmt: skip


class Ocv:
    """The open-circuit voltage as the time loop sees it: a uniform table, linear in between."""

    def __init__(self, curve):
        if isinstance(curve, int | float):
            self.table = [float(curve)]
        else:
            kind, coefficients, epsilon = curve
            assert kind == "scaled-soc"
            n = TABLE_POINTS
            self.table = [
                scaled_soc_voltage(coefficients, epsilon, 100.0 * k / (n - 1)) for k in range(n)
            ]

    def __call__(self, soc_pct):
        tab = self.table
        if len(tab) == 1:
            return tab[0]
        step = 100.0 / (len(tab) - 1)
        if soc_pct <= 0.0:
            return tab[0]
        if soc_pct >= 100.0:
            return tab[-1]
        k = min(int(soc_pct / step), len(tab) - 2)
        w = (soc_pct - k * step) / step
        return tab[k] * (1.0 - w) + tab[k + 1] * w


# --- vehicle and current ---------------------------------------------------------------------
def force_N(p, speed, accel, grade=0.0, wind=0.0):
    """Traction force [N]: Eq. 9 (signed drag) or the road-load form."""
    alpha = math.atan(grade)
    mass = p["vehicle.mass_kg"]
    g = p["vehicle.gravity_m_s2"]
    air = speed + wind
    inertia = p["vehicle.rotating_mass_factor"] * mass * accel
    climb = mass * g * math.sin(alpha)
    if p.get("vehicle.road_load_A_N") is not None:
        rolling = p["vehicle.road_load_A_N"] if speed > 0 else 0.0
        return (
            rolling + p["vehicle.road_load_B_N_per_mps"] * speed
            + p["vehicle.road_load_C_N_per_mps2"] * air * abs(air) + inertia + climb
        )  # fmt: skip
    rolling = mass * g * p["vehicle.rolling_resistance"] * math.cos(alpha) if speed > 0 else 0.0
    drag = (
        0.5 * p["vehicle.drag_coefficient"] * p["vehicle.frontal_area_m2"]
        * p["vehicle.air_density_kg_m3"] * air * abs(air)
    )  # fmt: skip
    return inertia + climb + rolling + drag


def current_for_demand(u_oc, r, i0, power):
    """``(i, feasible)`` with ``(U_oc - R i)(i - i_0) = P``: the root of smaller |i - i_0|."""
    if r == 0.0:
        return i0 + power / u_oc, True
    # R i^2 - (U_oc + R i0) i + (U_oc i0 + P) = 0, textbook formula, then Newton polish
    b = u_oc + r * i0
    disc = b * b - 4.0 * r * (u_oc * i0 + power)
    if disc < 0.0:
        return i0 + (u_oc - r * i0) / (2.0 * r), False
    i = (b - math.sqrt(disc)) / (2.0 * r)
    for _ in range(3):
        f = (u_oc - r * i) * (i - i0) - power
        df = u_oc - r * i - r * (i - i0)
        if df == 0.0:
            break
        i -= f / df
    return i, True


# --- heat --------------------------------------------------------------------------------------
def exact_step(temp, tau, eta, dt):
    """Eq. 16, ``T + (tau - eta T)(1 - exp(-eta dt))/eta``, in 50-digit arithmetic."""
    with localcontext() as ctx:
        ctx.prec = 50
        T, ta, et, h = Decimal(temp), Decimal(tau), Decimal(eta), Decimal(dt)
        if et == 0:
            return float(T + ta * h)
        growth = (-et * h).exp() - 1  # exp(-eta dt) - 1, exact to 50 digits before rounding
        return float(T + (ta - et * T) * growth / (-et))


def affine_exact_step(a, b, x, dt):
    """``x(dt)`` of ``dx/dt = A x + b`` (lists; ``A`` square): ``exp([[A, b], [0, 0]] dt)``
    applied to ``(x, 1)`` by its Taylor series in 60-digit decimals, the step halved (the flow
    composes) until ``|A dt|_inf <= 8``."""
    norm = max(sum(abs(v) for v in row) for row in a) * dt
    if norm > 8.0:
        half = affine_exact_step(a, b, x, dt / 2.0)
        return affine_exact_step(a, b, half, dt / 2.0)
    n = len(x)
    with localcontext() as ctx:
        ctx.prec = 60
        h = Decimal(dt)
        ad = [[Decimal(v) * h for v in row] for row in a]
        bd = [Decimal(v) * h for v in b]
        term = [Decimal(v) for v in x]  # (x, 1): the last entry stays 1, then 0
        last = Decimal(1)
        total = list(term)
        k = 0
        while True:
            k += 1
            new = [(sum(ad[i][m] * term[m] for m in range(n)) + bd[i] * last) / k
                   for i in range(n)]  # fmt: skip
            last = Decimal(0)
            term = new
            total = [total[i] + term[i] for i in range(n)]
            if k > 5 and all(abs(v) < Decimal("1e-40") for v in term):
                break
        return [float(v) for v in total]


def nodes_control(p, cabin, interior, loop, ambient):
    """The climate control with the heater loop and/or the interior mass: ``(electrical W,
    heat to the pack W, heater W, A/C W, A, b)`` of ``dx/dt = A x + b`` over the nodes
    ``[cabin, interior (if on), loop (if on)]`` from the state at ``t_j``."""
    ua, C = p["hvac.cabin_conductance_W_K"], p["hvac.cabin_heat_capacity_J_K"]
    gains = p.get("hvac.solar_gain_W", 0.0) + p.get("hvac.internal_gain_W", 0.0)
    f = p.get("hvac.heater_to_pack_fraction", 0.0)
    has_int = interior is not None
    has_loop = loop is not None
    g = p["hvac.interior_conductance_W_K"] if has_int else 0.0
    need = (
        ua * (cabin - ambient) - gains
        + C / p["hvac.control_time_constant_s"] * (p["hvac.setpoint_C"] - cabin)
        + (g * (cabin - interior) if has_int else 0.0)
    )  # fmt: skip
    q_max = p["hvac.heater_max_W"]
    if has_loop:
        k, c_loop = p["hvac.heater_core_conductance_W_K"], p["hvac.loop_heat_capacity_J_K"]
        supply = min(cabin + max(need, 0.0) / k, p["hvac.loop_supply_max_C"])
        ask = k * (loop - cabin) + c_loop / p["hvac.loop_time_constant_s"] * (supply - loop)
        heater = min(max(ask, 0.0) / (1.0 - f), q_max) if need > 0 else 0.0
    else:
        heater = min(need / (1.0 - f), q_max) if need > 0 else 0.0
    cooler = min(-need, p["hvac.ac_max_W"]) if need < 0 else 0.0
    t = min(max(ambient, -40.0), 60.0)
    cop_h = p.get("hvac.heater_cop_at_0C", 1.0) + p.get("hvac.heater_cop_per_K", 0.0) * t
    cop_c = p.get("hvac.ac_cop_at_25C", 2.5) + p.get("hvac.ac_cop_per_K", 0.0) * (t - 25.0)
    # the conductances between the nodes and their capacities
    caps = [C]
    links = []  # (node i, node j, conductance)
    if has_int:
        caps.append(p["hvac.interior_heat_capacity_J_K"])
        links.append((0, len(caps) - 1, g))
    if has_loop:
        caps.append(c_loop)
        links.append((0, len(caps) - 1, k))
    n = len(caps)
    a = [[0.0] * n for _ in range(n)]
    a[0][0] = -ua / C
    for i, j, cond in links:
        a[i][i] -= cond / caps[i]
        a[i][j] += cond / caps[i]
        a[j][j] -= cond / caps[j]
        a[j][i] += cond / caps[j]
    b = [0.0] * n
    b[0] = (ua * ambient + gains - cooler + (0.0 if has_loop else (1.0 - f) * heater)) / C
    if has_loop:
        b[n - 1] = (1.0 - f) * heater / c_loop
    return heater / cop_h + cooler / cop_c, f * heater, heater, cooler, a, b


def mean_temperature_over_step(temp, tau, eta, dt):
    """``(1/dt) * integral of T over the exact step`` (50 digits): for the conservation check."""
    with localcontext() as ctx:
        ctx.prec = 50
        T, ta, et, h = Decimal(temp), Decimal(tau), Decimal(eta), Decimal(dt)
        if et == 0:
            return float(T + ta * h / 2)
        x = -et * h
        # integral_0^dt T ds = T dt + (tau - eta T) (e^x - 1 - x)/eta^2
        return float(T + (ta - et * T) * (x.exp() - 1 - x) / (et * et) / h)


# --- the run -----------------------------------------------------------------------------------
COLUMNS = (
    "time_s", "speed_mps", "accel_mps2", "force_N", "current_A", "voltage_V", "power_W",
    "temperature_C", "soc_pct", "charge_Ah", "energy_Wh", "distance_km", "ocv_V", "ambient_C",
    "heat_ohmic_W", "heat_entropic_W", "heat_to_ambient_W", "heat_btms_W", "heat_coolant_W",
    "btms_power_W", "btms_mode", "eta_per_s",
)  # fmt: skip
#: with the cabin on, or a heat channel given (issue 12)
CABIN_COLUMNS = ("cabin_C", "hvac_power_W", "hvac_heat_W", "heat_to_pack_W")
#: the heater loop's and the interior mass's temperatures (NaN when off)
NODE_COLUMNS = ("heater_loop_C", "interior_C")


def cabin_control(p, cabin, ambient):
    """``(electrical W, heat to the pack W, heater W, A/C W)`` from the cabin at ``t_j``."""
    ua, C = p["hvac.cabin_conductance_W_K"], p["hvac.cabin_heat_capacity_J_K"]
    gains = p.get("hvac.solar_gain_W", 0.0) + p.get("hvac.internal_gain_W", 0.0)
    f = p.get("hvac.heater_to_pack_fraction", 0.0)
    need = (
        ua * (cabin - ambient)
        - gains
        + C / p["hvac.control_time_constant_s"] * (p["hvac.setpoint_C"] - cabin)
    )
    heater = min(need / (1.0 - f), p["hvac.heater_max_W"]) if need > 0 else 0.0
    cooler = min(-need, p["hvac.ac_max_W"]) if need < 0 else 0.0
    t = min(max(ambient, -40.0), 60.0)
    cop_h = p.get("hvac.heater_cop_at_0C", 1.0) + p.get("hvac.heater_cop_per_K", 0.0) * t
    cop_c = p.get("hvac.ac_cop_at_25C", 2.5) + p.get("hvac.ac_cop_per_K", 0.0) * (t - 25.0)
    return heater / cop_h + cooler / cop_c, f * heater, heater, cooler


def run(
    p,
    time_s,
    speed_mps=None,
    *,
    curve,
    t0_C,
    soc0_pct,
    integrator="exact",
    grade=None,
    wind_mps=None,
    ambient_C=None,
    aux_power_W=None,
    current_A=None,
    btms_enable=None,
    stop_at_floor=True,
    on_infeasible="stop",
    charge_voltage_max_V=math.inf,
    pack_heat_W=None,
):
    """One run, one sample at a time. Returns ``(columns, status)``; columns are lists."""
    n = len(time_s)
    speed = list(speed_mps) if speed_mps is not None else [0.0] * n

    def channel(x, default):
        return [default] * n if x is None else [float(v) for v in x]

    grade, wind = channel(grade, 0.0), channel(wind_mps, 0.0)
    ambient = channel(ambient_C, p["thermal.ambient_C"])
    aux_power, enable = channel(aux_power_W, 0.0), channel(btms_enable, 1.0)
    ocv = Ocv(curve)
    r_batt, i0 = p["battery.resistance_ohm"], p["powertrain.aux_current_A"]
    cap = p["battery.capacity_Ah"]
    R, Ce, UA = p["thermal.resistance_ohm"], p["thermal.entropic_V_K"], p["thermal.conductance_W_K"]
    Q0, C = p["thermal.heat_offset_W"], p["thermal.heat_capacity_J_K"]
    half = p.get("btms.hysteresis_K", 2.0) / 2.0
    heat_set, cool_set = p.get("btms.heating_setpoint_C"), p.get("btms.cooling_setpoint_C")
    heat_W, cool_W = p.get("btms.heating_power_W", 0.0), p.get("btms.cooling_power_W", 0.0)
    ua_cool, coolant = p.get("btms.cooling_conductance_W_K", 0.0), p.get("btms.coolant_C", 20.0)
    can_heat = heat_set is not None and heat_W > 0
    can_cool = cool_set is not None and (cool_W > 0 or ua_cool > 0)

    cabin_on = p.get("hvac.enabled", 0.0) == 1.0
    outside_heat = channel(pack_heat_W, 0.0)
    cabin = p.get("hvac.cabin_initial_C")
    cabin = ambient[0] if cabin is None else cabin
    has_loop = cabin_on and p.get("hvac.heater_loop", 0.0) == 1.0
    has_int = (cabin_on and p.get("hvac.interior_heat_capacity_J_K", 0.0) > 0
               and p.get("hvac.interior_conductance_W_K", 0.0) > 0)  # fmt: skip
    loop = p.get("hvac.loop_initial_C") if has_loop else None
    loop = ambient[0] if has_loop and loop is None else loop
    interior = p.get("hvac.interior_initial_C") if has_int else None
    interior = cabin if has_int and interior is None else interior
    nodes = has_loop or has_int
    out = {k: [] for k in COLUMNS + CABIN_COLUMNS + NODE_COLUMNS}
    temp, soc0 = float(t0_C), float(soc0_pct)
    charge_Ah = energy_Wh = distance_km = 0.0
    mode = OFF
    status = "complete"
    interval = p.get("vehicle.interval_speed", 0.0) == 1.0
    for j in range(n):
        soc = soc0 - 100.0 * charge_Ah / cap  # Eq. 21, sign corrected
        if not interval:
            v_row = speed[j]
            accel = 0.0 if j == 0 else (speed[j] - speed[j - 1]) / (time_s[j] - time_s[j - 1])
        elif j == n - 1:
            v_row, accel = speed[j], 0.0
        else:
            v_row = (speed[j] + speed[j + 1]) / 2.0
            accel = (speed[j + 1] - speed[j]) / (time_s[j + 1] - time_s[j])
        # thermostat with hysteresis, evaluated at T_j
        if mode == HEAT and temp >= heat_set + half:
            mode = OFF
        if mode == COOL and temp <= cool_set - half:
            mode = OFF
        if mode == OFF and enable[j] > 0:
            if can_heat and temp < heat_set - half:
                mode = HEAT
            elif can_cool and temp > cool_set + half:
                mode = COOL
        if enable[j] <= 0:
            mode = OFF
        q_btms = heat_W if mode == HEAT else (-cool_W if mode == COOL else 0.0)
        p_btms = (
            heat_W / p["btms.cop_heating"] if mode == HEAT
            else cool_W / p["btms.cop_cooling"] if mode == COOL else 0.0
        )  # fmt: skip
        if nodes:
            p_hvac, to_pack, heater, cooler, a_nodes, b_nodes = nodes_control(
                p, cabin, interior, loop, ambient[j]
            )
        elif cabin_on:
            p_hvac, to_pack, heater, cooler = cabin_control(p, cabin, ambient[j])
        else:
            p_hvac = to_pack = heater = cooler = 0.0
        q_in = outside_heat[j] + to_pack
        u_oc = ocv(soc)
        force = force_N(p, v_row, accel, grade[j], wind[j])
        if current_A is not None:
            current = float(current_A[j])
        else:
            drive = force > 0
            eps = p["powertrain.efficiency_drive" if drive else "powertrain.efficiency_regen"]
            demand = v_row * force / eps + aux_power[j] + p_btms + p_hvac
            current, feasible = current_for_demand(u_oc, r_batt, i0, demand)
            if not feasible and on_infeasible == "stop":
                status = "infeasible"
                break
        if current < 0 and r_batt > 0 and u_oc - r_batt * current > charge_voltage_max_V:
            current = min((u_oc - charge_voltage_max_V) / r_batt, 0.0)
        voltage = u_oc - r_batt * current
        ua_total = UA + (ua_cool if mode == COOL else 0.0)
        eta = (ua_total - Ce * current) / C  # Eq. 6
        row = {
            "time_s": time_s[j], "speed_mps": speed[j], "accel_mps2": accel, "force_N": force,
            "current_A": current, "voltage_V": voltage, "power_W": voltage * current,
            "temperature_C": temp, "soc_pct": soc, "charge_Ah": charge_Ah,
            "energy_Wh": energy_Wh, "distance_km": distance_km, "ocv_V": u_oc,
            "ambient_C": ambient[j], "heat_ohmic_W": R * current**2,
            "heat_entropic_W": Ce * current * (temp + KELVIN),
            "heat_to_ambient_W": UA * (temp - ambient[j]) + Q0, "heat_btms_W": q_btms,
            "heat_coolant_W": -ua_cool * (temp - coolant) if mode == COOL else 0.0,
            "btms_power_W": p_btms, "btms_mode": mode, "eta_per_s": eta,
            "cabin_C": cabin if cabin_on else math.nan, "hvac_power_W": p_hvac,
            "hvac_heat_W": heater - cooler, "heat_to_pack_W": q_in,
            "heater_loop_C": loop if has_loop else math.nan,
            "interior_C": interior if has_int else math.nan,
        }  # fmt: skip
        for k in COLUMNS + CABIN_COLUMNS + NODE_COLUMNS:
            out[k].append(row[k])
        floor = p.get("battery.soc_floor_pct", 0.0)
        if j > 0 and soc <= floor and stop_at_floor:
            status = "soc-floor"
            break
        if j == n - 1:
            break
        dt = time_s[j + 1] - time_s[j]
        # Eq. 1-6: C dT/dt = R i^2 + Ce i (T + 273) - UA (T - T_amb) - Q0 + Q_btms
        #          (- UA_cool (T - T_coolant) while cooling)
        sink = UA * ambient[j] + (ua_cool * coolant if mode == COOL else 0.0)
        tau = (R * current**2 + Ce * KELVIN * current + sink - Q0 + q_btms + q_in) / C  # Eq. 5
        if integrator == "exact":
            temp = exact_step(temp, tau, eta, dt)
        else:
            temp = temp + (tau - eta * temp) * dt  # Eq. 17
        if nodes:
            x = [cabin] + ([interior] if has_int else []) + ([loop] if has_loop else [])
            if integrator == "exact":
                x = affine_exact_step(a_nodes, b_nodes, x, dt)
            else:
                x = [x[i] + dt * (sum(a_nodes[i][m] * x[m] for m in range(len(x)))
                                  + b_nodes[i]) for i in range(len(x))]  # fmt: skip
            cabin = x[0]
            interior = x[1] if has_int else None
            loop = x[-1] if has_loop else None
        elif cabin_on:
            ua_c, c_c = p["hvac.cabin_conductance_W_K"], p["hvac.cabin_heat_capacity_J_K"]
            gains = p.get("hvac.solar_gain_W", 0.0) + p.get("hvac.internal_gain_W", 0.0)
            f = p.get("hvac.heater_to_pack_fraction", 0.0)
            tau_c = (ua_c * ambient[j] + gains + (1.0 - f) * heater - cooler) / c_c
            eta_c = ua_c / c_c
            if integrator == "exact":
                cabin = exact_step(cabin, tau_c, eta_c, dt)
            else:
                cabin = cabin + (tau_c - eta_c * cabin) * dt
        charge_Ah += current * dt / 3600.0  # Eq. 18
        energy_Wh += voltage * current * dt / 3600.0  # Eq. 19
        distance_km += v_row * dt / 1000.0  # Eq. 20
    return out, status

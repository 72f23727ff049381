"""The step's shortcuts give what they stand for, to the bit (evtherm.engine.step, session 5).

The kernels take three shortcuts whose results must equal the long way exactly (the bit-exact
tests of the kernels against each other rely on it): ``two_to`` (exp_small's scale, against
Python's own powers of two), the resistance-SOC table's point kept while the SOC stays in its
interval (``soc_segment`` / ``soc_factor_segment`` against ``soc_factor`` at every SOC of the
interval), ``within_limits`` (skip the BMS limits' roots only where ``limit_current``
returns the current unlimited) and ``within_limit_bounds`` (the lock-step lanes skip the
limits' divisions and roots for a block only where ``row_limits`` returns the current
unlimited). Each is checked plain and compiled.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from evtherm.engine import compile as engine_compile
from evtherm.engine import layout as L
from evtherm.engine import step
from evtherm.engine.layout import LIMIT_NONE, N_CONSTANTS, pack_scalars, pack_vehicle
from evtherm.params import load_params

RNG = np.random.default_rng(2026)


@pytest.fixture(params=["plain", "numba"])
def term(request):
    if request.param == "plain":
        return lambda name: getattr(step, name)
    return engine_compile.compiled_step


def bits(x: float) -> int:
    return int(np.float64(x).view(np.int64))


def test_two_to_is_the_exact_power_of_two(term):
    f = term("two_to")
    for k in range(-1022, 1023):
        assert f(float(k)) == 2.0**k, k
    # exp_small through it: within a few ulp of numpy.exp over its range
    e = term("exp_small")
    x = RNG.uniform(-40.0, 40.0, 2000)
    np.testing.assert_allclose([e(v) for v in x], np.exp(x), rtol=4e-16 * 8, atol=0)


def _table_constants(soc, factor):
    p = load_params("paper-table2").with_values(
        {"battery.resistance_soc_factor": {"soc_pct": soc, "factor": factor}}
    )
    c = np.empty(N_CONSTANTS)
    step.run_constants(pack_scalars(p), pack_vehicle(p), c, 1, 0)
    return c


def _tables():
    yield (
        [0.0, 9.0, 20.4, 31.8, 43.1, 54.5, 65.9, 77.2, 88.6, 100.0],
        [1.18, 1.0, 0.984, 0.984, 0.984, 0.984, 0.968, 1.065, 1.032, 1.258],
    )  # the default Leaf's
    yield [50.0, 50.5], [1.3, 0.7]  # two close points
    for _ in range(12):
        n = int(RNG.integers(2, 13))
        soc = np.sort(RNG.choice(np.arange(0.0, 100.5, 0.5), n, replace=False))
        yield soc.tolist(), RNG.uniform(0.5, 2.5, n).tolist()


@pytest.mark.filterwarnings("ignore:invalid value encountered:RuntimeWarning")
def test_soc_segment_gives_soc_factor_over_its_interval(term):
    # (an SOC of +inf gives 0 * inf = NaN past the last point, in soc_factor as in the segment)
    segment, at_segment, full = term("soc_segment"), term("soc_factor_segment"), term("soc_factor")
    for soc_pts, factors in _tables():
        c = _table_constants(soc_pts, factors)
        probes = [*RNG.uniform(-20.0, 120.0, 60), *soc_pts, -1e300, math.inf, math.nan]
        probes += [math.nextafter(x, -math.inf) for x in soc_pts]
        for soc in probes:
            soc_k, f_k, s_k, low, high = segment(c, 1, 0, soc)
            want = full(c, 1, 0, soc)
            assert bits(at_segment(c, 1, 0, soc, soc_k, f_k, s_k)) == bits(want), (soc_pts, soc)
            if not math.isfinite(soc):
                continue  # NaN and +inf lie in no interval: the lookup is redone at each step
            assert low <= soc < high, (soc_pts, soc, low, high)
            # every SOC of the interval gives soc_factor's bits from the same point
            lo = max(low, -1e3)
            hi = min(high, 1e3)
            inner = [lo, math.nextafter(hi, -math.inf), *RNG.uniform(lo, hi, 8)]
            for other in inner:
                if low <= other < high:
                    got = at_segment(c, 1, 0, other, soc_k, f_k, s_k)
                    assert bits(got) == bits(full(c, 1, 0, other)), (soc_pts, soc, other)
            # and the interval is the point's own: at its upper end the lookup finds another
            if math.isfinite(high):
                assert segment(c, 1, 0, high)[3] > low


def test_soc_segment_without_a_table_is_one(term):
    segment, at_segment = term("soc_segment"), term("soc_factor_segment")
    p = load_params("paper-table2")
    c = np.empty(N_CONSTANTS)
    step.run_constants(pack_scalars(p), pack_vehicle(p), c, 1, 0)
    for soc in (-5.0, 0.0, 37.5, 100.0, 130.0, math.nan):
        soc_k, f_k, s_k, _, _ = segment(c, 1, 0, soc)
        assert at_segment(c, 1, 0, soc, soc_k, f_k, s_k) == 1.0


def _current_near_limits(u_oc, r, charge, discharge, widest, anywhere):
    """A random current at a relative distance of 1e-16 to
    ``10**widest`` from one of the limits' own currents (:func:`step.current_at_power`), the
    power maximum ``U_oc/(2R)`` or zero, or with probability ``anywhere`` uniform in
    ``+-1.2 peak``."""
    peak = u_oc / (2.0 * r) if r > 0.0 else 2000.0
    i_min = step.current_at_power(-(charge if charge < math.inf else 0.0), u_oc, r)
    i_max = step.current_at_power(discharge if discharge < math.inf else 0.0, u_oc, r)
    anchor = RNG.choice([i_min, i_max, peak, 0.0])
    current = anchor * (1.0 + RNG.choice([-1.0, 1.0]) * 10.0 ** RNG.uniform(-16, widest))
    if RNG.random() < anywhere:
        current = RNG.uniform(-1.2 * peak, 1.2 * peak)
    return current


def test_within_limits_only_where_limit_current_returns_the_current(term):
    within, limit = term("within_limits"), term("limit_current")
    kept = 0
    for _ in range(6000):
        u_oc = RNG.uniform(250.0, 420.0)
        r = RNG.choice([0.0, RNG.uniform(0.01, 0.3)])
        charge = RNG.choice([math.inf, 0.0, RNG.uniform(1e3, 8e4)])
        discharge = RNG.choice([math.inf, 0.0, RNG.uniform(1e4, 1.5e5)])
        current = _current_near_limits(u_oc, r, charge, discharge, -2, 0.5)
        if within(current, u_oc, r, charge, discharge):
            kept += 1
            got, flag = limit(current, u_oc, r, charge, discharge)
            assert bits(got) == bits(current) and flag == LIMIT_NONE, (
                current, u_oc, r, charge, discharge,
            )  # fmt: skip
    assert kept > 1000  # the shortcut is taken where the current is well inside
    # a limit that binds, a current past the power maximum, NaN: never taken
    assert not within(200.0, 360.0, 0.1, math.inf, 200.0 * 340.0)
    assert not within(-150.0, 360.0, 0.1, 150.0 * 370.0, math.inf)
    assert not within(1900.0, 360.0, 0.1, math.inf, math.inf)
    assert not within(math.nan, 360.0, 0.1, math.inf, math.inf)


def _limit_constants(scalars, vehicle):
    """Run constants of random BMS limits: tapers (a ramp, or a step at 100 % / at the floor),
    derating (a ramp, or a step: cold = warm), fractions anywhere in 0-1 and at the ends."""
    s = scalars.copy()
    s[L.P_CHARGE_LIMIT_W] = RNG.choice([0.0, RNG.uniform(1e3, 8e4)])
    s[L.P_DISCHARGE_LIMIT_W] = RNG.choice([0.0, RNG.uniform(1e4, 1.5e5)])
    s[L.P_SOC_FLOOR] = RNG.uniform(0.0, 15.0)
    s[L.P_CHARGE_TAPER] = RNG.choice([100.0, RNG.uniform(50.0, 100.0)])
    s[L.P_DISCHARGE_TAPER] = RNG.choice(
        [s[L.P_SOC_FLOOR], s[L.P_SOC_FLOOR] * RNG.uniform(0, 1), RNG.uniform(15.0, 40.0)]
    )
    s[L.P_LIMIT_COLD] = RNG.uniform(-20.0, 10.0)
    s[L.P_LIMIT_WARM] = s[L.P_LIMIT_COLD] + RNG.choice([0.0, RNG.uniform(0.0, 30.0)])
    for key in (L.P_CHARGE_COLD_FRACTION, L.P_DISCHARGE_COLD_FRACTION,
                L.P_DISCHARGE_FLOOR_FRACTION):  # fmt: skip
        s[key] = RNG.choice([0.0, 1.0, RNG.uniform(0.0, 1.0)])
    c = np.empty(N_CONSTANTS)
    step.run_constants(s, vehicle, c, 1, 0)
    return c


def _limits_at(c, soc, temperature):
    k = lambda name: c[getattr(L, name)]  # noqa: E731
    charge = step.charge_limit(
        soc, temperature, k("K_CHARGE_W"), k("K_CHARGE_TAPER"), k("K_LIMIT_COLD"),
        k("K_LIMIT_WARM"), k("K_CHARGE_COLD"),
    )  # fmt: skip
    discharge = step.discharge_limit(
        soc, temperature, k("K_DISCHARGE_W"), k("K_DISCHARGE_TAPER"), k("K_SOC_FLOOR"),
        k("K_DISCHARGE_FLOOR"), k("K_LIMIT_COLD"), k("K_LIMIT_WARM"), k("K_DISCHARGE_COLD"),
    )  # fmt: skip
    return charge, discharge


def test_within_limit_bounds_only_where_the_limits_return_the_current(term):
    bounds, limits = term("within_limit_bounds"), term("row_limits")
    p = load_params("nissan-leaf-2013")
    scalars, vehicle = pack_scalars(p), pack_vehicle(p)
    taken = refused = 0
    for _ in range(300):
        c = _limit_constants(scalars, vehicle)
        for _ in range(30):
            # states at and around the tapers, the floor, full, the derating's ends
            ladders = [c[L.K_CHARGE_LADDER + 3 * i] for i in range(L.LIMIT_LADDER)] + [
                c[L.K_DISCHARGE_LADDER + 3 * i] for i in range(L.LIMIT_LADDER)
            ]
            ladders = [x for x in ladders if math.isfinite(x)]
            soc = RNG.choice(
                [c[L.K_CHARGE_TAPER], c[L.K_DISCHARGE_TAPER], c[L.K_SOC_FLOOR], 100.0,
                 RNG.uniform(0.0, 100.0), RNG.choice(ladders) if ladders else 50.0]
            )  # fmt: skip
            soc = soc * (1.0 + RNG.choice([0.0, 1e-15, -1e-15, 1e-3, -1e-3]))
            temperature = RNG.choice(
                [c[L.K_LIMIT_COLD], c[L.K_LIMIT_WARM], RNG.uniform(-30.0, 40.0)]
            ) + RNG.choice([0.0, 1e-13, -1e-13, 0.5, -0.5])
            u_oc = RNG.uniform(250.0, 420.0)
            r = RNG.choice([0.0, RNG.uniform(0.01, 0.3)])
            # currents around the limits' own currents in this state, and anywhere
            charge, discharge = _limits_at(c, soc, temperature)
            current = _current_near_limits(u_oc, r, charge, discharge, -1, 0.4)
            state = (current, u_oc, r, soc, temperature)
            if bounds(c, 1, 0, current, u_oc, r, soc, temperature):
                taken += 1
                assert step.within_limits(current, u_oc, r, charge, discharge), state
                got, feasible, flag = limits(c, 1, 0, current, False, u_oc, r, soc, temperature,
                                             False)  # fmt: skip
                assert bits(got) == bits(current) and flag == LIMIT_NONE and not feasible, state
            else:
                refused += 1
    assert taken > 2000 and refused > 2000
    # a charge limit that binds in the cold, at full, a discharge limit at the floor: refused
    p = load_params("nissan-leaf-2013")
    c = np.empty(N_CONSTANTS)
    step.run_constants(pack_scalars(p), pack_vehicle(p), c, 1, 0)
    # the Leaf: 50 kW regen, 20 % of it at and below 0 C; 86 kW discharge, 60 % cold
    assert bounds(c, 1, 0, -100.0, 360.0, 0.1, 50.0, 20.0)  # 36 kW regen, warm
    assert not bounds(c, 1, 0, -100.0, 360.0, 0.1, 50.0, -5.0)  # the same in the cold
    assert not bounds(c, 1, 0, -5.0, 360.0, 0.1, 100.0, 20.0)  # any regen at full
    assert bounds(c, 1, 0, 100.0, 360.0, 0.1, 50.0, -5.0)  # 35 kW discharge, cold
    assert not bounds(c, 1, 0, 100.0, 360.0, 0.1, c[L.K_SOC_FLOOR], -5.0)  # at the floor
    # within the charge taper (90-100 %): at 95 % the limit is half of 50 kW, the ladder's
    # level 1/2 holds there; at 96 % only its level 1/4
    assert bounds(c, 1, 0, -55.0, 360.0, 0.1, 95.0, 20.0)  # 20 kW regen
    assert not bounds(c, 1, 0, -55.0, 360.0, 0.1, 96.0, 20.0)
    assert bounds(c, 1, 0, -30.0, 360.0, 0.1, 96.0, 20.0)  # 11 kW
    assert not bounds(c, 1, 0, 10.0, 360.0, 0.1, math.nan, 20.0)
    assert not bounds(c, 1, 0, 10.0, 360.0, 0.1, 50.0, math.nan)


def test_row_without_a_resistance_skips_the_root_to_the_same_bits(term):
    """The one-run loop passes ``resistive = (battery.resistance_ohm != 0)``: at R = 0 the row
    takes Eq. 11 (``i = i_0 + P/U_oc``) without the quadratic's root and the constant-voltage
    clip. Every one of the row's results must be the resistive row's, to the bit, with and
    without the responses to temperature and load (R(T, SOC) scales R = 0 to 0), for drive,
    regen and charge demands; and with R > 0 the two rows differ (the flag is not idle)."""
    row = term("row")

    def constants(values):
        p = load_params("nissan-leaf-2013").with_values(values)
        c = np.empty(N_CONSTANTS)
        step.run_constants(pack_scalars(p), pack_vehicle(p), c, 1, 0)
        return c

    off = {"battery.resistance_ohm": 0.0}
    lean = {**off, "battery.activation_energy_J_mol": 0.0, "battery.charge_power_limit_W": 0.0,
            "battery.discharge_power_limit_W": 0.0, "battery.cutoff_voltage_V": 0.0}  # fmt: skip
    compared = 0
    for values, responsive in ((off, True), (lean, False)):
        c = constants(values)
        for _ in range(400):
            args = (
                c, 1, 0, 0, RNG.uniform(-20.0, 45.0), RNG.uniform(0.0, 100.0),
                RNG.uniform(330.0, 400.0), RNG.uniform(0.0, 10.0), RNG.uniform(0.0, 35.0),
                RNG.uniform(-3.0, 3.0), 0.0, 1.0, 0.0, RNG.choice([0.0, -30e3, 2e3]),
                RNG.uniform(-20.0, 35.0), math.nan, 1.0, 0.0, False, True,
            )  # fmt: skip
            with_root = row(*args, True, responsive, 0.0)
            without = row(*args, False, responsive, 0.0)
            assert [bits(float(x)) for x in with_root] == [bits(float(x)) for x in without], args
            compared += 1
    assert compared == 800
    c = constants({})  # the preset's R > 0: the root matters
    args = (c, 1, 0, 0, 25.0, 80.0, 380.0, 1.0, 20.0, 1.0, 0.0, 1.0, 0.0, 0.0, 20.0, math.nan,
            1.0, 0.0, False, True)  # fmt: skip
    assert row(*args, True, True, 0.0)[4] != row(*args, False, True, 0.0)[4]


def test_kept_voltage_segment_gives_interp_offset_bits(term):
    """The one-run loop keeps the voltage table's segment while ``k <= pos < k + 1``
    (``in_segment``) and interpolates in it (``interp_segment``): at every SOC of a walk that
    crosses segments both ways, reaches both ends, goes beyond them and through NaN, the value
    must be ``interp_offset``'s to the bit. A uniform table's interpolation is also checked
    against NumPy's ``interp`` (an independent implementation) where the position is exact."""
    interp, position = term("interp_offset"), term("table_position")
    segment, inside, at = term("table_segment"), term("in_segment"), term("interp_segment")
    for n in (2, 3, 21, 101):
        table = np.sort(RNG.uniform(300.0, 420.0, n))
        walk = np.concatenate([
            np.linspace(100.0, 0.0, 997), np.linspace(0.0, 100.0, 1013),
            RNG.uniform(-10.0, 110.0, 500), [100.0, 100.0 + 1e-13, -0.0, 0.0, 5e-324, math.nan,
                                              50.0, math.inf, -math.inf, 100.0 / (n - 1)],
        ])  # fmt: skip
        k, v0, v1 = math.nan, table[0], table[0]
        reloads = 0
        for soc in walk:
            pos = position(soc, n)
            if not inside(pos, k):
                k, v0, v1 = segment(table, 0, n, pos)
                reloads += 1
            got = at(pos, n - 1, k, table[0], table[-1], v0, v1)
            assert bits(got) == bits(interp(table, 0, n, soc)), (n, soc)
        assert reloads < len(walk) // 2  # the segment is kept most of the walk
        grid = np.linspace(0.0, 100.0, n)
        for soc in (0.0, 100.0, *RNG.uniform(-5.0, 105.0, 50)):
            assert interp(table, 0, n, soc) == pytest.approx(np.interp(soc, grid, table), rel=1e-14)

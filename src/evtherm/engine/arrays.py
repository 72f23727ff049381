"""Compiled passes over a run's arrays, before the loop and after it.

- :func:`motion_rows`: the speed and acceleration each row of a run is computed with, in
  the convention of the parameter set (the compiled twin of :func:`evtherm.vehicle.step_motion`,
  held equal to it by ``tests/test_output_check.py``): one pass instead of NumPy's several.
- :func:`magnitude`: the sum of the magnitudes of the rows a run wrote, the bound
  :func:`evtherm.simulate` checks its outputs by. The sum is finite and below a bound exactly
  when every entry is (a NaN or an inf anywhere makes it NaN or inf), and it is at least the
  largest entry. The kernel is compiled with reassociation allowed (any order of the sum is
  such a bound), so the pass is vectorised.

- :func:`all_zero`: whether a drive's channel (grade, wind) is 0 throughout, so that the loop
  takes it as a constant: numpy's ``count_nonzero`` of a float array costs about 0.7 ns an
  entry (an early exit on the first nonzero entry, about as much), this vectorised sum less.

- :func:`flag_spans`: the spans of consecutive rows a run flagged (a BMS limit), for its
  warnings.

- :func:`distance_rows`: a drive's distance row, the same for every run of it: the lock-step
  batch's histories take it from here instead of storing it once per run.

``*_numpy`` are the same with NumPy, for a process that runs without the compiled kernels.
"""

from __future__ import annotations

import numpy as np

from .step import distance_step, motion_row


def distance_rows(time_s, speed_row):
    """The distance of each row of a drive from its start [km], as every run of the drive
    writes it (:func:`evtherm.engine.step.distance_step` row after row, 0 at the first row):
    ``d[j+1] = d[j] + speed_row[j] (t[j+1] - t[j]) / 1000``, each increment rounded as the
    loop rounds it and summed in the loop's order (NumPy's cumulative sum is sequential), so
    the bits are the loop's. ``speed_row``: the rows' speeds in the runs' convention."""
    out = np.zeros(time_s.size)
    if time_s.size > 1:
        np.cumsum(distance_step(0.0, speed_row[:-1], np.diff(time_s)), out=out[1:])
    return out


def motion_rows(time_s, speed_mps, interval, speed_row, accel):
    """Row speed and acceleration into ``speed_row`` and ``accel`` (as long as the drive),
    :func:`evtherm.engine.step.motion_row` row by row (the one-run loop computes its rows with
    it as it goes: this pass gives them to the time series)."""
    n = speed_mps.size
    for j in range(n):
        speed_row[j], accel[j] = motion_row(time_s, speed_mps, j, n, interval)


def motion_rows_numpy(time_s, speed_mps, interval, speed_row, accel):
    """:func:`motion_rows` through :func:`evtherm.vehicle.step_motion`."""
    from ..vehicle import step_motion

    speed_row[:], accel[:] = step_motion(time_s, speed_mps, bool(interval))


def magnitude(out, rows, n):
    """``sum |out[k, j]|`` over the rows ``k`` in ``rows`` (int64 array) and ``j < n``."""
    total = 0.0
    for k in rows:
        row = out[k]
        for j in range(n):
            total += abs(row[j])
    return total


def magnitude_numpy(out, rows, n):
    """:func:`magnitude` with NumPy (a plain-Python process: no loop over the entries)."""
    return float(np.abs(out[rows, :n]).sum()) if len(rows) else 0.0


def all_zero(x):
    """True when every entry of ``x`` is 0 (a NaN is not: ``not np.count_nonzero(x)``): the
    sum of the magnitudes is 0 exactly then (NaN or inf when one is; a subnormal counts),
    a sum compiled with reassociation (vectorised), as :func:`magnitude`."""
    total = 0.0
    for j in range(x.size):
        total += abs(x[j])
    return total == 0.0


def all_zero_numpy(x):
    """:func:`all_zero` with NumPy."""
    return not np.count_nonzero(x)


def flag_spans(codes, code, limit, starts, ends):
    """The spans of consecutive rows with ``codes[j] == code``: the first ``limit`` of them as
    row indices into ``starts`` and ``ends`` (inclusive); returns how many spans there are."""
    count = 0
    inside = False
    for j in range(codes.size):
        if codes[j] == code:
            if not inside:
                if count < limit:
                    starts[count] = j
                count += 1
                inside = True
        elif inside:
            if count <= limit:
                ends[count - 1] = j - 1
            inside = False
    if inside and count <= limit:
        ends[count - 1] = codes.size - 1
    return count


def flag_spans_numpy(codes, code, limit, starts, ends):
    """:func:`flag_spans` with NumPy."""
    idx = np.flatnonzero(np.asarray(codes) == code)
    if idx.size == 0:
        return 0
    gap = np.diff(idx) > 1
    first = idx[np.concatenate(([True], gap))]
    last = idx[np.concatenate((gap, [True]))]
    shown = min(limit, first.size)
    starts[:shown] = first[:shown]
    ends[:shown] = last[:shown]
    return int(first.size)

"""Pacing to the wall clock, lateness statistics, and the chunk format of the sample log."""
from __future__ import annotations

import time

import numpy as np
import pytest

from backend.runtime.pacing import LatenessStats, Pacer
from backend.runtime.samples import (
    CHUNK_MAX_SAMPLES,
    SampleBuffer,
    columns_for,
    decode_chunk,
    encode_chunk,
    units_for,
)


def test_pacer_keeps_the_period_on_average_and_measures_lateness():
    p = Pacer(0.002)
    t0 = time.perf_counter()
    for _ in range(100):
        p.wait()
    elapsed = time.perf_counter() - t0
    # periods a stall of this VM made the pacer skip (not run back to back) are part of the time taken
    assert elapsed == pytest.approx((99 + p.overruns) * 0.002, rel=0.25), (elapsed, p.overruns)
    assert p.skips <= 2                        # a stall now and then, not a pacer that fell behind at every step
    assert p.stats.n == 100 + p.overruns and p.stats.percentile(50) < 1.0


def test_pacer_skips_ahead_after_a_stall_and_counts_the_missed_periods():
    p = Pacer(0.001, max_behind_s=0.002)
    p.wait()
    time.sleep(0.02)                       # a 20 ms stall
    late = p.wait()
    assert p.overruns >= 15 and p.skips == 1
    # back on schedule, no burst of catch-up steps: the period now starting is late by less than a period
    # (a pacer that kept the missed deadlines would start it ~19 ms late and run them back to back), and
    # the next five waits end no sooner than five periods after the deadline it set. Both are measured on
    # the pacer's own deadlines: a stall of the machine between the waits (this VM's) only moves the end later.
    assert 0.0 < late < 1.0 + 0.5, late
    d0 = p.deadline
    for _ in range(5):
        p.wait()
    assert time.perf_counter() - d0 >= 5 * 0.001 * 0.9


def test_lateness_histogram_percentiles_and_merge():
    s = LatenessStats()
    for v in [0.0] * 90 + [1.0] * 9 + [20.0]:
        s.add(v)
    assert s.percentile(50) <= 0.01 and s.percentile(95) == pytest.approx(1.01, abs=0.011)
    assert s.max_ms == 20.0 and s.percentile(100) == 20.0
    t = LatenessStats.from_dict(s.to_dict())
    t.merge(s)
    assert t.n == 200 and t.percentile(50) <= 0.01
    big = LatenessStats()
    big.add(999.0)
    assert big.percentile(99) == 999.0


def test_chunks_round_trip_and_buffer_rows():
    cols = columns_for(3, "valve_voltage")
    assert cols[:4] == ["t_s", "ref_t_s", "state", "safety"] and "q_2" in cols and "u_applied_0" in cols
    units = units_for(cols, "valve_voltage")
    assert units["q_0"] == "rad" and units["u_cmd_1"] == "V" and units["actuator_2"] == "MPa"
    assert units_for(cols, "motor_torque")["u_applied_0"] == "N m"
    buf = SampleBuffer(cols)
    rng = np.random.default_rng(0)
    want = rng.normal(size=(CHUNK_MAX_SAMPLES, len(cols)))
    want[3, 5] = np.nan
    for row in want:
        buf.row()[:] = row
    assert buf.full
    with pytest.raises(OverflowError):
        buf.row()
    rows = buf.take()
    assert buf.n == 0
    got = decode_chunk(encode_chunk(rows), len(rows), len(cols), "zlib")
    assert np.array_equal(got, want, equal_nan=True)
    with pytest.raises(ValueError):
        decode_chunk(encode_chunk(rows), len(rows) + 1, len(cols), "zlib")

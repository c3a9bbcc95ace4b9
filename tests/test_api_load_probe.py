"""The API load benchmark's `floor` probe: its bare server answers the load generator's schedule (no
PostgreSQL needed), so the machine floor quoted beside the API's figures is a real measurement."""
from __future__ import annotations

import pytest

from benchmarks import api_load


def test_floor_probe_answers_every_request_on_schedule():
    out = api_load.run(duration_s=1.0, clients=5, rate_rps=50.0, workers=1, create_share=0.2, warmup_s=0.2,
                       probe="floor")
    assert out["errors"] == 0, out["error_kinds"]
    assert out["config"]["probe"] == "floor" and out["config"]["create_share"] == 0.0
    assert out["create"] == {"n": 0}                     # a probe sends no creates
    assert 40 <= out["all"]["n"] <= 60                   # 50 req/s for 1 s, on the fixed schedule
    assert 0 < out["all"]["p50_ms"] <= out["all"]["p99_ms"] <= out["all"]["max_ms"]
    assert out["target_met"] is None                     # the target is the API's, not the probe's


def test_unknown_probe_is_refused_by_name():
    with pytest.raises(ValueError, match="probe must be one of"):
        api_load.run(duration_s=1.0, clients=1, rate_rps=1.0, workers=1, create_share=0.0, probe="nope")

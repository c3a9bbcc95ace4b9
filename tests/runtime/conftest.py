"""Fixtures of the live-session tests (on top of tests/conftest.py: app, client, therapist, make_patient ...).

- `live_client`: the `client` with the session runtime's mode factory set to the test PD mode
  (`tests.runtime.fakes`), so the runtime's machinery is tested independently of the controllers; the
  plant is the real pam3 simulation. Runs on SQLite and PostgreSQL like every `db_url` test.
- `wait_for(predicate, timeout_s)`: poll until true (returns the last value) or fail.
"""
from __future__ import annotations

import time

import pytest

from tests.runtime.fakes import FACTORIES


@pytest.fixture
def live_client(app, request):
    app.state.session_factories = dict(FACTORIES)
    return request.getfixturevalue("client")


def wait_for(predicate, timeout_s: float = 20.0, interval_s: float = 0.05, what: str = "condition"):
    deadline = time.monotonic() + timeout_s
    while True:
        value = predicate()
        if value:
            return value
        if time.monotonic() > deadline:
            pytest.fail(f"timed out after {timeout_s} s waiting for {what}")
        time.sleep(interval_s)


PASSIVE_BODY = {"device": "pam3", "mode": "passive",
                "trajectory": {"kind": "sine", "frequency_hz": 0.2, "amplitude_deg": 5, "offset_deg": 20},
                "game": {"enabled": True, "radius_m": 0.05}}

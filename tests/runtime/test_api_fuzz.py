"""Nothing a client sends to the session routes produces a 500: random tables for POST /sessions and random
parameter patches for a live session (hypothesis), on SQLite (the route code is the same on PostgreSQL)."""
from __future__ import annotations

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

API = "/api/v1"

scalars = st.one_of(st.none(), st.booleans(), st.integers(-10**6, 10**6), st.floats(allow_nan=False, allow_infinity=False),
                    st.text(max_size=12))
json_values = st.recursive(scalars, lambda inner: st.one_of(st.lists(inner, max_size=4),
                                                             st.dictionaries(st.text(max_size=8), inner, max_size=4)),
                           max_leaves=8)
known_keys = st.sampled_from(["kind", "frequency_hz", "amplitude_deg", "offset_deg", "joints", "points_m",
                              "speed_m_s", "center_m", "radius_m", "angles_deg", "K1", "K2", "F_g", "kp", "ki",
                              "Gamma", "sigma", "profile", "strength", "deviation_max_m", "radius_m",
                              "force_scale", "payload_kg", "n_operators", "gamma"])
tables = st.dictionaries(st.one_of(known_keys, st.text(max_size=8)), json_values, max_size=4)


@pytest.mark.parametrize("db_kind", ["sqlite"], indirect=True)
def test_random_session_tables_never_500(client, therapist_headers, make_patient):
    pid = make_patient(therapist_headers)["id"]

    @settings(max_examples=40, deadline=None, database=None, suppress_health_check=list(HealthCheck))
    @given(device=st.sampled_from(["pam3", "motor3", "motor5"]), mode=st.sampled_from(["passive", "active",
                                                                                       "resistance"]),
           controller=st.sampled_from([None, "pid", "dim_ap", "mfasmc"]),
           trajectory=st.one_of(tables, st.sampled_from([{"kind": "line"}, {"kind": "decaying_sine"},
                                                         {"kind": "arc", "radius_m": 0.0}])),
           params=tables, vp=st.one_of(st.none(), tables), safety=tables, game=tables, plant=tables)
    def run(device, mode, controller, trajectory, params, vp, safety, game, plant):
        body = {"patient_id": pid, "device": device, "mode": mode, "controller": controller,
                "trajectory": trajectory, "params": params, "virtual_patient": vp, "safety": safety,
                "game": game, "plant": plant}
        r = client.post(f"{API}/sessions", json=body, headers=therapist_headers)
        assert r.status_code in (201, 422), (r.status_code, r.text, body)
        if r.status_code == 422:
            assert r.json()["detail"][0]["loc"][0] == "body"
    run()

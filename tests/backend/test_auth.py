"""Login, tokens, roles and the failed-login lockout."""
from __future__ import annotations

import datetime as dt

import jwt
from sqlalchemy import select

from backend.models import AuditLog, User
from backend.security import ALGORITHM, create_access_token
from tests.conftest import TEST_PASSWORD, TEST_SECRET_KEY

TOKEN = "/api/v1/auth/token"


def login(client, username, password):
    return client.post(TOKEN, data={"username": username, "password": password})


def test_password_login_gives_a_working_expiring_token(client, therapist):
    r = login(client, "therapist1", TEST_PASSWORD)
    assert r.status_code == 200, r.text
    body = r.json()
    assert body["token_type"] == "bearer" and body["expires_in"] > 0
    claims = jwt.decode(body["access_token"], TEST_SECRET_KEY, algorithms=[ALGORITHM])
    assert claims["sub"] == str(therapist.id) and claims["exp"] > dt.datetime.now(dt.UTC).timestamp()
    me = client.get("/api/v1/users/me", headers={"Authorization": f"Bearer {body['access_token']}"})
    assert me.status_code == 200
    assert me.json()["username"] == "therapist1" and me.json()["role"] == "therapist"
    assert "password_hash" not in me.json()


def test_wrong_password_and_unknown_user_are_401_and_audited(client, app, therapist):
    assert login(client, "therapist1", "wrong-password").status_code == 401
    assert login(client, "nobody", "whatever-pass").status_code == 401
    with app.state.sessionmaker() as s:
        rows = s.scalars(select(AuditLog).where(AuditLog.action == "auth.login_failed")
                         .order_by(AuditLog.id)).all()
    assert [r.user_id for r in rows] == [therapist.id, None]
    assert rows[1].detail["username"] == "nobody"
    assert "wrong-password" not in str([r.detail for r in rows])


def test_bad_tokens_are_401(client, therapist, settings):
    for headers in ({}, {"Authorization": "Bearer not-a-jwt"}, {"Authorization": "Basic abc"}):
        r = client.get("/api/v1/users/me", headers=headers)
        assert r.status_code == 401, headers
        assert r.headers["www-authenticate"] == "Bearer"
    expired = create_access_token(therapist, settings, expires_minutes=-1)
    r = client.get("/api/v1/users/me", headers={"Authorization": f"Bearer {expired}"})
    assert r.status_code == 401 and r.json()["detail"] == "token expired"
    forged = jwt.encode({"sub": str(therapist.id), "exp": 4102444800, "typ": "access"}, "another-key-" * 4,
                        algorithm=ALGORITHM)
    assert client.get("/api/v1/users/me", headers={"Authorization": f"Bearer {forged}"}).status_code == 401


def test_deactivated_user_token_stops_working(client, app, therapist, therapist_headers, admin_headers):
    assert client.get("/api/v1/users/me", headers=therapist_headers).status_code == 200
    r = client.patch(f"/api/v1/users/{therapist.id}", json={"is_active": False}, headers=admin_headers)
    assert r.status_code == 200 and r.json()["is_active"] is False
    assert client.get("/api/v1/users/me", headers=therapist_headers).status_code == 401
    assert login(client, "therapist1", TEST_PASSWORD).status_code == 401


def test_repeated_failures_lock_the_account_and_success_resets(client, app, therapist, settings):
    n = settings.login_max_failures
    for _ in range(n):
        assert login(client, "therapist1", "wrong-password").status_code == 401
    r = login(client, "therapist1", TEST_PASSWORD)  # even the right password waits out the lock
    assert r.status_code == 429
    # The full lock, less the time the test itself took since the last failure.
    assert settings.login_lockout_s - 10 <= int(r.headers["retry-after"]) <= settings.login_lockout_s + 1
    assert "locked" in r.json()["detail"]
    with app.state.sessionmaker() as s:
        user = s.get(User, therapist.id)
        assert user.failed_login_count == n
        # The lock ends: move it into the past, then the right password works and resets the counter.
        user.locked_until = dt.datetime.now(dt.UTC) - dt.timedelta(seconds=1)
        s.commit()
        refused = s.scalars(select(AuditLog).where(AuditLog.action == "auth.login_refused")).all()
        assert len(refused) == 1 and refused[0].user_id == therapist.id
    assert login(client, "therapist1", TEST_PASSWORD).status_code == 200
    with app.state.sessionmaker() as s:
        user = s.get(User, therapist.id)
        assert user.failed_login_count == 0 and user.locked_until is None and user.last_login_at is not None


def test_lockout_grows_with_further_failures(client, app, therapist, settings):
    for _ in range(settings.login_max_failures):
        login(client, "therapist1", "wrong-password")
    with app.state.sessionmaker() as s:
        user = s.get(User, therapist.id)
        first_lock = user.locked_until
        user.locked_until = dt.datetime.now(dt.UTC) - dt.timedelta(seconds=1)
        s.commit()
    assert login(client, "therapist1", "wrong-password").status_code == 401
    with app.state.sessionmaker() as s:
        second = s.get(User, therapist.id).locked_until
    now = dt.datetime.now(dt.UTC)
    assert (second - now).total_seconds() > 1.5 * settings.login_lockout_s
    assert first_lock is not None


def test_roles_admin_routes_are_403_for_therapists(client, therapist_headers, admin_headers, admin):
    assert client.get("/api/v1/users", headers=therapist_headers).status_code == 403
    new = {"username": "newbie", "password": "long-enough-pw", "role": "therapist"}
    assert client.post("/api/v1/users", json=new, headers=therapist_headers).status_code == 403
    r = client.post("/api/v1/users", json=new, headers=admin_headers)
    assert r.status_code == 201, r.text
    assert r.json()["role"] == "therapist"
    assert client.post("/api/v1/users", json=new, headers=admin_headers).status_code == 409
    listed = client.get("/api/v1/users", headers=admin_headers).json()
    assert {u["username"] for u in listed["items"]} == {"admin1", "therapist1", "newbie"}
    assert listed["total"] == 3
    assert login(client, "newbie", "long-enough-pw").status_code == 200
    # An admin cannot lock themselves out of administration.
    r = client.patch(f"/api/v1/users/{admin.id}", json={"role": "therapist"}, headers=admin_headers)
    assert r.status_code == 409


def test_user_create_validation_names_the_field(client, admin_headers):
    cases = [
        ({"username": "x", "password": "long-enough-pw"}, "username"),
        ({"username": "okname", "password": "short"}, "password"),
        ({"username": "okname", "password": "long-enough-pw", "role": "superuser"}, "role"),
        ({"username": "okname", "password": "long-enough-pw", "is_root": True}, "is_root"),
    ]
    for body, field in cases:
        r = client.post("/api/v1/users", json=body, headers=admin_headers)
        assert r.status_code == 422, body
        assert field in [str(x) for x in r.json()["detail"][0]["loc"]], r.json()

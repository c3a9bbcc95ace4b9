"""Fixtures shared by the whole suite (every part's tests may use them).

Databases
- `db_kind`: "sqlite" or "postgres". Tests that use `db_url` (directly or through `settings`, `app`,
  `client`, ...) run once per kind. To run on one kind only:
  `@pytest.mark.parametrize("db_kind", ["sqlite"], indirect=True)`. Postgres runs carry the `postgres` marker.
- `db_url`: URL of an empty database migrated to the head, fresh for each test. SQLite: a copy of a file
  migrated once per test run. PostgreSQL: one throwaway database per test run (unique name), migrated once
  and emptied (TRUNCATE ... RESTART IDENTITY) before each test, dropped at the end.
- `create_pg_database(prefix="exo_test") -> url`: a new, empty (unmigrated) PostgreSQL database with a
  unique name, dropped at the end of the test run. For tests that need their own database (migrations,
  server subprocesses).
- `require_pg()`: skip when the PostgreSQL server on 127.0.0.1:5432 is missing - or fail with CI=true.
  `EXO_TEST_PG_URL` overrides the server (default postgresql+psycopg://postgres@127.0.0.1:5432/postgres).
- `sqlite_url(tmp_path)`: helper giving a migrated SQLite URL in a directory of your choice.

Service
- `settings`: `Settings(environment="test", database_url=db_url, secret_key=TEST_SECRET_KEY)`.
- `app`: `create_app(settings)` (engine disposed afterwards). `client`: a started `TestClient(app)`
  (lifespan entered; server exceptions are raised in the test).
- `make_user(username, role="therapist", password=TEST_PASSWORD) -> User`: a user in the app's database.
- `therapist`, `other_therapist`, `admin`: users `therapist1`, `therapist2`, `admin1` (password
  `TEST_PASSWORD`). `therapist_headers`, `other_therapist_headers`, `admin_headers`: `{"Authorization":
  "Bearer ..."}` for them. `auth_headers(user) -> dict` for any other user.
- `make_patient(headers, **fields) -> dict`: creates a patient through the API and returns its JSON.
"""

from __future__ import annotations

import os
import shutil
import uuid
from collections.abc import Callable, Iterator
from functools import lru_cache

import pytest
from sqlalchemy import create_engine, text
from sqlalchemy.engine import make_url

TEST_SECRET_KEY = "exorehab-test-secret-key-0123456789abcdef"
TEST_PASSWORD = "correct-horse-battery"
PG_ADMIN_URL = os.environ.get("EXO_TEST_PG_URL", "postgresql+psycopg://postgres@127.0.0.1:5432/postgres")
IN_CI = os.environ.get("CI", "").lower() in ("1", "true", "yes")


# --- PostgreSQL ---------------------------------------------------------------------------------------------


@lru_cache
def pg_available() -> str | None:
    """None if the server answers, else the reason it does not."""
    try:
        eng = create_engine(PG_ADMIN_URL, connect_args={"connect_timeout": 3})
        with eng.connect() as conn:
            conn.execute(text("SELECT 1"))
        eng.dispose()
        return None
    except Exception as exc:  # noqa: BLE001
        return f"{type(exc).__name__}: {exc}".splitlines()[0]


def require_pg() -> None:
    reason = pg_available()
    if reason is None:
        return
    msg = f"PostgreSQL at {make_url(PG_ADMIN_URL).render_as_string(hide_password=True)} unavailable: {reason}"
    if IN_CI:
        pytest.fail(msg + " (CI=true: PostgreSQL tests fail instead of skipping)")
    pytest.skip(msg)


_created_pg_databases: list[str] = []


def _admin_exec(sql: str) -> None:
    eng = create_engine(PG_ADMIN_URL, isolation_level="AUTOCOMMIT")
    try:
        with eng.connect() as conn:
            conn.execute(text(sql))
    finally:
        eng.dispose()


def _new_pg_database(prefix: str = "exo_test") -> str:
    require_pg()
    name = f"{prefix}_{os.getpid()}_{uuid.uuid4().hex[:8]}"
    _admin_exec(f'CREATE DATABASE "{name}"')
    _created_pg_databases.append(name)
    return make_url(PG_ADMIN_URL).set(database=name).render_as_string(hide_password=False)


@pytest.fixture(scope="session")
def create_pg_database() -> Callable[..., str]:
    """Factory: `url = create_pg_database(prefix)` - a fresh, empty database dropped at the end of the run."""
    return _new_pg_database


def pytest_sessionfinish(session, exitstatus) -> None:
    for name in _created_pg_databases:
        try:
            _admin_exec(f'DROP DATABASE IF EXISTS "{name}" WITH (FORCE)')
        except Exception:  # noqa: BLE001, S110 - best effort; the name is unique, a leftover harms nothing
            pass
    _created_pg_databases.clear()


@pytest.fixture(scope="session")
def _pg_migrated_url() -> str:
    from backend.core.db import upgrade

    url = _new_pg_database("exo_test")
    upgrade(url)
    return url


def _empty_pg(url: str) -> None:
    eng = create_engine(url)
    try:
        with eng.begin() as conn:
            conn.execute(text("SET lock_timeout = '20s'"))
            tables = (
                conn.execute(
                    text(
                        "SELECT tablename FROM pg_tables WHERE schemaname = 'public' AND tablename <> 'alembic_version'"
                    )
                )
                .scalars()
                .all()
            )
            if tables:
                names = ", ".join(f'"{t}"' for t in tables)
                conn.execute(text(f"TRUNCATE TABLE {names} RESTART IDENTITY CASCADE"))
    finally:
        eng.dispose()


# --- SQLite -------------------------------------------------------------------------------------------------


@pytest.fixture(scope="session")
def _sqlite_template(tmp_path_factory) -> str:
    from backend.core.db import upgrade

    path = tmp_path_factory.mktemp("sqlite_template") / "template.db"
    url = f"sqlite:///{path}"
    upgrade(url)
    eng = create_engine(url)
    with eng.connect() as conn:
        conn.exec_driver_sql("PRAGMA wal_checkpoint(TRUNCATE)")
    eng.dispose()
    return str(path)


@pytest.fixture
def sqlite_url(_sqlite_template) -> Callable[..., str]:
    """Factory: `sqlite_url(directory) -> url` of a migrated database file `directory/exo.db`."""

    def make(directory) -> str:
        target = os.path.join(str(directory), "exo.db")
        shutil.copyfile(_sqlite_template, target)
        return f"sqlite:///{target}"

    return make


# --- per-test database --------------------------------------------------------------------------------------


@pytest.fixture(params=["sqlite", "postgres"])
def db_kind(request) -> str:
    return request.param


@pytest.fixture
def db_url(db_kind, request, tmp_path, sqlite_url) -> str:
    if db_kind == "sqlite":
        return sqlite_url(tmp_path)
    require_pg()
    url = request.getfixturevalue("_pg_migrated_url")
    _empty_pg(url)
    return url


#: markers of the test files that take longest (a server, a browser, processes killed and restarted)
LONG_MARKERS = ("browser", "slow")


def pytest_collection_modifyitems(config, items) -> None:
    for item in items:
        callspec = getattr(item, "callspec", None)
        if callspec is not None and callspec.params.get("db_kind") == "postgres":
            item.add_marker(pytest.mark.postgres)
    # the files that hold a browser or slow test first, each file's tests kept together and in order: `make test`
    # hands files to its two processes in this order (pytest-xdist --dist loadfile), so the long ones start early
    # and the many short ones even out the end
    long_files = {item.path for item in items if any(item.get_closest_marker(m) for m in LONG_MARKERS)}
    items.sort(key=lambda item: item.path not in long_files)  # stable: the order within each group is kept


# --- the service --------------------------------------------------------------------------------------------


@pytest.fixture
def settings(db_url):
    from backend.core.config import Settings

    return Settings(environment="test", database_url=db_url, secret_key=TEST_SECRET_KEY, _env_file=None)


@pytest.fixture
def app(settings) -> Iterator:
    from backend.app import create_app

    application = create_app(settings)
    yield application
    application.state.engine.dispose()


@pytest.fixture
def client(app) -> Iterator:
    from fastapi.testclient import TestClient

    with TestClient(app) as c:
        yield c


@lru_cache
def _test_password_hash() -> str:
    from backend.core.security import hash_password

    return hash_password(TEST_PASSWORD)


@pytest.fixture
def make_user(app) -> Callable:
    from backend.core.models import User
    from backend.core.security import hash_password

    def make(username: str, role: str = "therapist", password: str = TEST_PASSWORD, **fields) -> User:
        pw_hash = _test_password_hash() if password == TEST_PASSWORD else hash_password(password)
        with app.state.sessionmaker() as s:
            user = User(username=username, role=role, password_hash=pw_hash, **fields)
            s.add(user)
            s.commit()
            return user

    return make


@pytest.fixture
def auth_headers(settings) -> Callable[..., dict]:
    from backend.core.security import create_access_token

    def headers(user) -> dict:
        return {"Authorization": f"Bearer {create_access_token(user, settings)}"}

    return headers


@pytest.fixture
def therapist(make_user):
    return make_user("therapist1", "therapist", full_name="Therapist One")


@pytest.fixture
def other_therapist(make_user):
    return make_user("therapist2", "therapist", full_name="Therapist Two")


@pytest.fixture
def admin(make_user):
    return make_user("admin1", "admin", full_name="Admin One")


@pytest.fixture
def therapist_headers(therapist, auth_headers) -> dict:
    return auth_headers(therapist)


@pytest.fixture
def other_therapist_headers(other_therapist, auth_headers) -> dict:
    return auth_headers(other_therapist)


@pytest.fixture
def admin_headers(admin, auth_headers) -> dict:
    return auth_headers(admin)


@pytest.fixture
def make_patient(client) -> Callable[..., dict]:
    counter = iter(range(1, 1_000_000))

    def make(headers: dict, **fields) -> dict:
        n = next(counter)
        body = {
            "name": f"Patient {n}",
            "record_number": f"MRN-{n:05d}",
            "upper_arm_length_mm": 310.0,
            "forearm_length_mm": 260.0,
            "body_mass_kg": 70.0,
            **fields,
        }
        r = client.post("/api/v1/patients", json=body, headers=headers)
        assert r.status_code == 201, r.text
        return r.json()

    return make

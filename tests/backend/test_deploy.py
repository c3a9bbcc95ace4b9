"""The deployment start path: scripts/start.sh run natively against the local PostgreSQL (the same sequence
the docker-compose app container runs), and the compose file itself."""

from __future__ import annotations

import os
import signal
import socket
import subprocess
import time
from pathlib import Path

import httpx
import pytest
import yaml

from backend.cli.service import DEMO_PASSWORD, DEMO_USERNAME

REPO = Path(__file__).resolve().parents[2]


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def start(env_overrides: dict, tmp_path: Path) -> tuple[subprocess.Popen, str, Path]:
    port = free_port()
    env = {k: v for k, v in os.environ.items() if not k.startswith("EXO_")}
    env.update(
        {
            "EXO_HOST": "127.0.0.1",
            "EXO_PORT": str(port),
            "EXO_BIN": str(REPO / ".venv/bin/exo"),
            **env_overrides,
        }
    )
    log = tmp_path / "server.log"
    proc = subprocess.Popen(
        ["bash", str(REPO / "scripts/start.sh")],
        cwd=tmp_path,
        env=env,
        stdout=log.open("w"),
        stderr=subprocess.STDOUT,
        start_new_session=True,
    )
    return proc, f"http://127.0.0.1:{port}", log


def wait_healthy(proc, base: str, log: Path, timeout_s: float = 60.0) -> dict:
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        if proc.poll() is not None:
            pytest.fail(f"start.sh exited with {proc.returncode}:\n{log.read_text()}")
        try:
            r = httpx.get(base + "/healthz", timeout=2)
            if r.status_code == 200:
                return r.json()
        except httpx.HTTPError:
            pass
        time.sleep(0.2)
    pytest.fail(f"no healthy /healthz within {timeout_s} s:\n{log.read_text()}")


def stop(proc) -> None:
    if proc.poll() is None:
        os.killpg(proc.pid, signal.SIGTERM)
        try:
            proc.wait(timeout=15)
        except subprocess.TimeoutExpired:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait()


@pytest.mark.postgres
def test_start_script_migrates_seeds_and_serves_on_postgres(tmp_path, create_pg_database):
    url = create_pg_database("exo_test_start")
    proc, base, log = start({"EXO_DATABASE_URL": url, "EXO_ENVIRONMENT": "development"}, tmp_path)
    try:
        health = wait_healthy(proc, base, log)
        assert (
            health["status"] == "ok" and health["database"] == "ok" and health["revision"] == health["head"]
        )
        r = httpx.post(
            base + "/api/v1/auth/token", data={"username": DEMO_USERNAME, "password": DEMO_PASSWORD}
        )
        assert r.status_code == 200, r.text
        token = r.json()["access_token"]
        patients = httpx.get(base + "/api/v1/patients", headers={"Authorization": f"Bearer {token}"}).json()
        assert patients["total"] == 1 and patients["items"][0]["record_number"] == "DEMO-0001"
    finally:
        stop(proc)
    out = log.read_text()
    assert "is up" in out and f"Demo login: {DEMO_USERNAME} / {DEMO_PASSWORD}" in out


def test_start_script_in_production_never_seeds(tmp_path):
    url = f"sqlite:///{tmp_path / 'prod.db'}"
    proc, base, log = start(
        {
            "EXO_DATABASE_URL": url,
            "EXO_ENVIRONMENT": "production",
            "EXO_SECRET_KEY": "p" * 16 + "roduction-secret-0123456789",
        },
        tmp_path,
    )
    try:
        wait_healthy(proc, base, log)
        r = httpx.post(
            base + "/api/v1/auth/token", data={"username": DEMO_USERNAME, "password": DEMO_PASSWORD}
        )
        assert r.status_code == 401
    finally:
        stop(proc)
    assert "production: no demo data seeded" in log.read_text()


def test_start_script_refuses_production_without_a_secret(tmp_path):
    url = f"sqlite:///{tmp_path / 'prod.db'}"
    proc, _, log = start({"EXO_DATABASE_URL": url, "EXO_ENVIRONMENT": "production"}, tmp_path)
    assert proc.wait(timeout=60) != 0
    assert "EXO_SECRET_KEY" in log.read_text()


def test_compose_file_runs_app_after_healthy_postgres():
    compose = yaml.safe_load((REPO / "docker-compose.yml").read_text())
    services = compose["services"]
    db, app = services["db"], services["app"]
    assert db["image"].startswith("postgres:15")
    assert "pg_isready" in " ".join(db["healthcheck"]["test"])
    assert app["depends_on"]["db"]["condition"] == "service_healthy"
    assert "scripts/start.sh" in " ".join(app["command"])
    env = app["environment"]
    assert (
        env["EXO_DATABASE_URL"].startswith("postgresql+psycopg://") and "@db:5432/" in env["EXO_DATABASE_URL"]
    )
    # Secrets are taken from the environment, never written into the file.
    assert env["EXO_SECRET_KEY"].startswith("${EXO_SECRET_KEY")
    assert db["environment"]["POSTGRES_PASSWORD"].startswith("${POSTGRES_PASSWORD")
    assert env["EXO_ENVIRONMENT"].startswith("${EXO_ENVIRONMENT:-production")
    assert "8000:8000" in app["ports"]
    assert (REPO / "scripts/start.sh").stat().st_mode & 0o111


def _exo_names_read_by_the_code() -> set[str]:
    """EXO_* names the service reads: `Settings` fields (EXO_ + the field upper-cased), the names the code and
    the start script read by hand, and those the broker's configuration takes from its environment."""
    import re

    from backend.core.config import Settings

    names = {f"EXO_{f.upper()}" for f in Settings.model_fields}
    for path in [*REPO.glob("backend/**/*.py"), REPO / "scripts" / "start.sh", REPO / "deploy" / "nats.conf"]:
        names |= set(re.findall(r"EXO_[A-Z0-9_]+", path.read_text(encoding="utf-8")))
    return names


def test_compose_services_run_real_exo_commands_with_variables_the_code_reads():
    """docker cannot run here: what the compose file hands each container is checked against the program
    instead - every `exo` command parses with the real command line, and every EXO_ variable is one the
    service reads (a misspelt one would be ignored without a word)."""
    from backend.cli import build_parser

    services = yaml.safe_load((REPO / "docker-compose.yml").read_text())["services"]
    known = _exo_names_read_by_the_code()
    exo_services = 0
    for name, svc in services.items():
        env = svc.get("environment") or {}
        unknown = sorted(k for k in env if k.startswith("EXO_") and k not in known)
        assert not unknown, f"{name}: {unknown} are read by nothing"
        cmd = svc.get("command") or []
        if cmd[:1] == ["exo"]:
            exo_services += 1
            build_parser().parse_args(cmd[1:])  # SystemExit on an unknown command or option
        elif name.startswith("app"):
            assert cmd == ["bash", "scripts/start.sh"], (name, cmd)
    assert exo_services >= 2  # the second replica and the runner
    runner = next(s for n, s in services.items() if n.startswith("runner"))
    args = build_parser().parse_args(runner["command"][1:])
    assert args.broker.startswith("nats://nats:") and runner["environment"]["EXO_BROKER_USER"] == "exo-runner"
    # every replica talks to the broker as the API user of deploy/nats.conf
    conf = (REPO / "deploy" / "nats.conf").read_text()
    for n, s in services.items():
        if n.startswith("app"):
            assert s["environment"]["EXO_BROKER_USER"] == "exo-api" and "exo-api" in conf, n

"""What the browser tests stand on: the built web app, a real `exo serve` (with its 3D view) on a database of
its own seeded by `exo demo` as on a fresh install, and Debian's Chromium driven by Playwright.

Screenshots go to `tests/artifacts/` (git-ignored).
"""

from __future__ import annotations

import atexit
import contextlib
import fcntl
import os
import re
import shutil
import signal
import socket
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import httpx
from playwright.sync_api import Error as PlaywrightError

REPO = Path(__file__).resolve().parents[2]
STATIC = REPO / "backend" / "static"
ARTIFACTS = REPO / "tests" / "artifacts"
CHROMIUM = "/usr/bin/chromium"
CHROMIUM_ARGS = [
    "--no-sandbox",
    "--disable-gpu",
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-sync",
]


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@contextlib.contextmanager
def frontend_lock():
    """Held while the web app is built or its own tests run: `make test` runs test files on two processes, and a
    build (npm ci, vite) must not run under another build or under Vitest."""
    ARTIFACTS.mkdir(parents=True, exist_ok=True)
    with open(ARTIFACTS / ".frontend.lock", "w") as f:
        fcntl.flock(f, fcntl.LOCK_EX)
        try:
            yield
        finally:
            fcntl.flock(f, fcntl.LOCK_UN)


def ensure_built() -> None:
    """The web app as `make install` builds it (scripts/build-frontend.sh, a no-op when the sources have not
    changed since the last build), so that the browser tests never run an old build of edited sources. Without
    npm an existing build is used as it is."""
    if shutil.which("npm") is None and (STATIC / "index.html").is_file():
        return
    with frontend_lock():
        subprocess.run(["bash", str(REPO / "scripts" / "build-frontend.sh")], check=True, timeout=900)


def chromium_args(viewer_port: int | None = None) -> list[str]:
    """Launch flags; the 3D view's origin gets a renderer process of its own, so that its software-rendered
    WebGL (no GPU here) does not share the page's main thread (with a GPU it would not matter)."""
    args = list(CHROMIUM_ARGS)
    if viewer_port:
        args.append(f"--isolate-origins=http://127.0.0.1:{viewer_port}")
    return args


#: (database file, username, password) of the one `exo db upgrade` + `exo demo` of this test run
_INSTALLED: list[tuple[Path, str, str]] = []


def _fresh_install(target: Path, env: dict) -> tuple[str, str]:
    """`exo db upgrade` and `exo demo` as a fresh install runs them, once per test run (into a directory of its
    own); each server then starts on a copy of that database file, as fresh as if it had run them itself. Returns
    the demo login."""
    if not _INSTALLED:
        first = Path(tempfile.mkdtemp(prefix="exo-demo-install-"))
        atexit.register(shutil.rmtree, first, True)
        env = {**env, "EXO_DATABASE_URL": f"sqlite:///{first / 'exo.db'}"}
        exo = [sys.executable, "-m", "backend.cli"]
        subprocess.run(
            [*exo, "db", "upgrade"], cwd=first, env=env, check=True, capture_output=True, timeout=120
        )
        demo = subprocess.run(
            [*exo, "demo"], cwd=first, env=env, check=True, capture_output=True, text=True, timeout=120
        )
        m = re.search(r"Demo login:\s*(\S+)\s*/\s*(\S+)", demo.stdout)
        assert m, f"`exo demo` did not print the demo login: {demo.stdout!r}"
        _INSTALLED.append((first / "exo.db", m.group(1), m.group(2)))
    db, username, password = _INSTALLED[0]
    for suffix in ("", "-wal", "-shm"):  # (exo demo has closed the database: its WAL is checkpointed, if any)
        if Path(f"{db}{suffix}").exists():
            shutil.copyfile(f"{db}{suffix}", f"{target}{suffix}")
    return username, password


class DemoServer:
    """`exo serve` on a fresh SQLite file migrated and seeded by `exo db upgrade` and `exo demo` (run once per
    test run, `_fresh_install`), as a new user starts the service."""

    def __init__(self, workdir: Path, env: dict | None = None) -> None:
        self.workdir = workdir
        self.port = free_port()
        self.viewer_port = free_port()
        self.url = f"http://127.0.0.1:{self.port}"
        self.log = workdir / "server.log"
        self.env = {k: v for k, v in os.environ.items() if not k.startswith("EXO_")}
        self.env.update(
            {
                "EXO_DATABASE_URL": f"sqlite:///{workdir / 'exo.db'}",
                "EXO_VIEWER_PORT": str(self.viewer_port),
                "PYTHONPATH": str(REPO),
                **(env or {}),
            }
        )
        exo = [sys.executable, "-m", "backend.cli"]
        self.username, self.password = _fresh_install(workdir / "exo.db", self.env)
        self.proc = subprocess.Popen(
            [*exo, "serve", "--host", "127.0.0.1", "--port", str(self.port)],
            cwd=workdir,
            env=self.env,
            stdout=self.log.open("w"),
            stderr=subprocess.STDOUT,
            start_new_session=True,
        )
        self._wait()

    def _wait(self, timeout_s: float = 90.0) -> None:
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            if self.proc.poll() is not None:
                raise RuntimeError(
                    f"exo serve exited with {self.proc.returncode}:\n{self.log.read_text()[-4000:]}"
                )
            try:
                if (
                    httpx.get(self.url + "/healthz", timeout=2).status_code == 200
                    and httpx.get(self.url + "/api/v1/viewer", timeout=2).status_code == 200
                ):
                    return
            except httpx.HTTPError:
                pass
            time.sleep(0.3)
        self.stop()
        raise RuntimeError(f"exo serve not ready within {timeout_s} s:\n{self.log.read_text()[-4000:]}")

    def token(self) -> str:
        r = httpx.post(
            self.url + "/api/v1/auth/token", data={"username": self.username, "password": self.password}
        )
        r.raise_for_status()
        return r.json()["access_token"]

    def stop(self) -> None:
        if self.proc.poll() is None:
            os.killpg(self.proc.pid, signal.SIGTERM)
            try:
                self.proc.wait(timeout=30)
            except subprocess.TimeoutExpired:
                os.killpg(self.proc.pid, signal.SIGKILL)
                self.proc.wait()


def view3d_scene(page, viewer_port: int, timeout_s: float = 60.0):
    """The live page's 3D view once its scene is built: (its frame, the text of the left shoulder's label).
    viser's page shows no text of its own (backend/viewer/server.py hides its panel): the scene tree is where
    the view's words are."""
    label = (
        "() => { const t = window.__viserSceneTree && window.__viserSceneTree.getState()['/trunk/label_left'];"
        " return t ? t.message.props.text : null; }"
    )
    page.wait_for_selector("iframe[data-testid=view3d]", timeout=timeout_s * 1000)
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        frames = [
            f
            for f in page.frames
            if f.url.startswith(f"http://127.0.0.1:{viewer_port}/") and not f.is_detached()
        ]
        if frames:
            try:
                frames[-1].wait_for_function(label, timeout=timeout_s * 1000)
                return frames[-1], frames[-1].evaluate(label)
            except PlaywrightError as exc:  # the view reloaded meanwhile (a new language): take the new frame
                if "detached" not in str(exc):
                    raise
        page.wait_for_timeout(200)
    raise AssertionError("the 3D view's frame did not load")


def shot(page, name: str, full_page: bool = True) -> Path:
    """A screenshot in tests/artifacts/. Pages with sticky bars (the live page) are taken as the screen shows
    them, scrolled to the top: a full-page capture would paint the sticky bars where the page was scrolled."""
    ARTIFACTS.mkdir(parents=True, exist_ok=True)
    path = ARTIFACTS / f"{name}.png"
    if not full_page:
        page.evaluate("window.scrollTo(0, 0)")
    page.screenshot(path=str(path), full_page=full_page)
    return path

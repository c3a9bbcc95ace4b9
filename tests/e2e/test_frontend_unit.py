"""Runs the web app's own unit tests (Vitest: API client, i18n, forms, live-page state) inside `make test`.

`make install` has run `npm ci` (scripts/build-frontend.sh); on a tree without node_modules the test installs
them from the committed lock file first.
"""

from __future__ import annotations

import shutil
import subprocess
from pathlib import Path

import pytest

from tests.e2e.harness import frontend_lock

FRONTEND = Path(__file__).resolve().parents[2] / "frontend"


@pytest.mark.skipif(
    shutil.which("npm") is None, reason="npm is not installed (node 20 + npm are needed to build the web app)"
)
def test_vitest_suite_passes():
    with frontend_lock():  # not while the other test process builds the web app
        if not (FRONTEND / "node_modules" / ".bin" / "vitest").exists():
            subprocess.run(
                ["npm", "ci", "--no-audit", "--no-fund", "--loglevel=error"],
                cwd=FRONTEND,
                check=True,
                timeout=600,
            )
        r = subprocess.run(
            ["npm", "test", "--silent"],
            cwd=FRONTEND,
            capture_output=True,
            text=True,
            timeout=300,
            check=False,
        )
    assert r.returncode == 0, f"vitest failed:\n{r.stdout[-4000:]}\n{r.stderr[-2000:]}"
    assert "passed" in r.stdout

"""Connection truth on the live page, end to end in Debian's Chromium (issue 16).

A fresh `exo serve` (SQLite, seeded by `exo demo`) runs an active session with the virtual patient; the live page
is opened on it (the 3D view put away: these tests are about the connection, not the drawing). Then:

- the browser goes offline for 3 s: the red "connection lost" banner comes within 1 s and every control but the
  e-stop is disabled; back online, the page reconnects and shows the server's own state of the session;
- an e-stop pressed while offline reads "sent, waiting for the server", then NOT confirmed, never "sent" for
  good; back online the stop the page kept sending is applied and the page says so, with the server's state;
- a main thread kept busy for longer than the server's heartbeat watchdog does not get the session paused: the
  heartbeat comes from a worker.

Screenshots go to docs/screenshots/ (live-connection-lost.png, live-estop-unconfirmed.png).
"""

from __future__ import annotations

import time

import httpx
import pytest

from tests.e2e.harness import REPO, DemoServer, ensure_built

playwright = pytest.importorskip("playwright.sync_api")

pytestmark = pytest.mark.browser

SCREENSHOTS = REPO / "docs" / "screenshots"
LIVE_TIMEOUT_MS = 60_000
#: the server's heartbeat watchdog of these tests' server (s); its default
WATCHDOG_S = 5.0


@pytest.fixture(scope="module")
def server(tmp_path_factory):
    ensure_built()
    srv = DemoServer(tmp_path_factory.mktemp("live-conn"), env={"EXO_HEARTBEAT_TIMEOUT_S": str(WATCHDOG_S)})
    yield srv
    srv.stop()


def api(server, token, method: str, path: str, **kw) -> httpx.Response:
    r = httpx.request(
        method, f"{server.url}/api/v1{path}", headers={"Authorization": f"Bearer {token}"}, timeout=30, **kw
    )
    return r


def running_session(server, token) -> int:
    """An active session with the virtual patient, started and streaming."""
    pid = api(server, token, "GET", "/patients").json()["items"][0]["id"]
    r = api(
        server,
        token,
        "POST",
        "/sessions",
        json={
            "patient_id": pid,
            "device": "motor3",
            "mode": "active",
            "trajectory": {"kind": "line"},
            "virtual_patient": {"profile": "moderate"},
        },
    )
    assert r.status_code == 201, r.text
    sid = r.json()["id"]
    r = api(server, token, "POST", f"/sessions/{sid}/start")
    assert r.status_code == 200, r.text
    return sid


def open_live(browser, server, token, sid: int):
    """The live page of session `sid`, signed in, its 3D view put away; waits for live frames."""
    context = browser.new_context(viewport={"width": 1280, "height": 800})
    context.add_init_script(
        "localStorage.setItem('exo.auth', JSON.stringify({token: %r, expires_at: null}));"
        "localStorage.setItem('exo.lang', 'en');" % token
    )
    page = context.new_page()
    page.goto(f"{server.url}/sessions/{sid}/live?view3d=0")
    page.wait_for_selector("[data-testid=connection-status][data-state=live]", timeout=LIVE_TIMEOUT_MS)
    return context, page


#: records (window.__bannerAt, performance.now()) when the connection-lost banner enters the page; returns now
WATCH_BANNER = """(() => {
  window.__bannerAt = null;
  const seen = () => {
    if (window.__bannerAt === null && document.querySelector('[data-testid=safety-banner][data-level=lost]'))
      window.__bannerAt = performance.now();
  };
  new MutationObserver(seen).observe(document.body, {subtree: true, childList: true, attributes: true});
  return performance.now();
})()"""


def conn_state(page) -> str:
    return page.get_attribute("[data-testid=connection-status]", "data-state")


def shown_state(page) -> str:
    cls = page.get_attribute(".run-status .badge", "class") or ""
    return next((c[len("state-") :] for c in cls.split() if c.startswith("state-")), "")


def server_state(server, token, sid: int) -> str:
    return api(server, token, "GET", f"/sessions/{sid}").json()["state"]


def stop_session(server, token, sid: int) -> None:
    if server_state(server, token, sid) in ("running", "paused"):
        api(server, token, "POST", f"/sessions/{sid}/stop")


# The banner is driven by a 0.1 s timer on the page that compares the newest frame's age with 0.5 s: its delay
# is 0.5 s plus one tick plus the last frame's spacing (20 ms at 50 Hz), a wall-clock figure that does not scale
# with the machine's speed. The 1 s bound leaves room for a scheduler hiccup of a loaded 2-core machine.
@pytest.mark.realtime
def test_offline_shows_connection_lost_within_1s_and_the_true_state_after(server, token, browser):
    sid = running_session(server, token)
    context, page = open_live(browser, server, token, sid)
    try:
        assert page.locator("[data-testid=pause]").is_enabled()
        page.wait_for_timeout(500)
        # the moment the banner is in the page, on the page's clock (Playwright's own polling and round trips on a
        # loaded machine add a few hundred ms that the therapist does not see)
        t_before = page.evaluate(WATCH_BANNER)
        context.set_offline(True)
        t0 = time.monotonic()
        page.wait_for_selector("[data-testid=connection-status][data-state=lost]", timeout=5000)
        seen_s = time.monotonic() - t0
        probe = page.evaluate("window.__exoConn")
        banner_at = page.evaluate("window.__bannerAt")
        delay_s = (banner_at - t_before) / 1000
        print(
            f"connection banner {delay_s * 1000:.0f} ms after going offline (page clock, from before the offline "
            f"call); last frame {probe['lastFrameAt'] - t_before:.0f} ms after that, banner "
            f"{banner_at - probe['lastFrameAt']:.0f} ms after the last frame; seen by the test after "
            f"{seen_s * 1000:.0f} ms"
        )
        assert page.get_attribute("[data-testid=safety-banner]", "data-level") == "lost"
        assert delay_s < 1.0, delay_s
        banner = page.locator("[data-testid=safety-banner]")
        assert banner.get_attribute("data-level") == "lost"
        assert "CONNECTION LOST" in banner.inner_text()
        assert "all clear" not in page.inner_text("[data-testid=live-sticky]").lower()
        # every control but the e-stop is disabled
        for sel in ("pause", "stop"):
            assert page.locator(f"[data-testid={sel}]").is_disabled(), sel
        assert page.locator("[data-testid=estop]").is_enabled()
        assert page.locator("[data-gain=K1] input.num-entry").is_disabled()
        assert page.locator("[data-testid=guidance] button[data-preset=low]").is_disabled()
        assert page.locator("#support-pct").is_disabled()
        page.wait_for_timeout(1200)
        SCREENSHOTS.mkdir(parents=True, exist_ok=True)
        page.evaluate("window.scrollTo(0, 0)")
        page.screenshot(path=str(SCREENSHOTS / "live-connection-lost.png"))
        remaining = 3.0 - (time.monotonic() - t0)
        if remaining > 0:
            page.wait_for_timeout(remaining * 1000)
        assert conn_state(page) == "lost"

        # back online: frames again, the controls back, and the state the server has (the watchdog's 5 s did
        # not pass: running)
        context.set_offline(False)
        page.wait_for_selector("[data-testid=connection-status][data-state=live]", timeout=LIVE_TIMEOUT_MS)
        truth = server_state(server, token, sid)
        page.wait_for_function(
            "s => document.querySelector('.run-status .badge').classList.contains('state-' + s)",
            arg=truth,
            timeout=10_000,
        )
        assert truth == "running"
        assert page.locator("[data-testid=pause]").is_enabled()
        assert page.get_attribute("[data-testid=safety-banner]", "data-level") != "lost"
    finally:
        stop_session(server, token, sid)
        context.close()


def test_estop_online_reads_confirmed_with_its_round_trip_and_logs_no_error(server, token, browser):
    sid = running_session(server, token)
    context, page = open_live(browser, server, token, sid)
    console: list[str] = []
    page.on("console", lambda m: m.type == "error" and console.append(m.text))
    try:
        page.click("[data-testid=estop]")
        page.wait_for_selector("[data-testid=estop-status][data-state=confirmed]", timeout=10_000)
        text = page.inner_text("[data-testid=estop-status]")
        print(f"online e-stop: {text}")
        assert text.startswith("Emergency stop confirmed (") and " ms)" in text
        page.wait_for_selector(".run-status .badge.state-estopped", timeout=10_000)
        assert server_state(server, token, sid) == "estopped"
        page.wait_for_timeout(500)
        # the stop went on the stream and its ack came: no REST call that the ended session would refuse (409)
        assert console == [], console
    finally:
        context.close()


def test_estop_pressed_offline_reads_not_confirmed(server, token, browser):
    sid = running_session(server, token)
    context, page = open_live(browser, server, token, sid)
    try:
        assert page.get_attribute("[data-testid=estop-status]", "data-state") == "idle"
        context.set_offline(True)
        page.wait_for_selector("[data-testid=connection-status][data-state=lost]", timeout=5000)
        page.click("[data-testid=estop]")
        status = page.locator("[data-testid=estop-status]")
        # at once: sent, and waiting; never a plain "sent" that looks like done
        first = status.get_attribute("data-state")
        assert first in ("sent", "unconfirmed"), first
        assert "waiting for the server" in status.inner_text() or first == "unconfirmed"
        page.wait_for_selector("[data-testid=estop-status][data-state=unconfirmed]", timeout=5000)
        text = status.inner_text()
        assert "NOT confirmed" in text and "device's own stop button" in text
        page.evaluate("window.scrollTo(0, 0)")
        page.screenshot(path=str(SCREENSHOTS / "live-estop-unconfirmed.png"))
        page.wait_for_timeout(1500)
        assert status.get_attribute("data-state") == "unconfirmed"  # still offline: still not confirmed

        # back online: the stop the page kept sending arrives; the page shows what the server has
        context.set_offline(False)
        page.wait_for_selector("[data-testid=estop-status][data-state=confirmed]", timeout=LIVE_TIMEOUT_MS)
        truth = server_state(server, token, sid)
        assert truth == "estopped"
        page.wait_for_selector(".run-status .badge.state-estopped", timeout=10_000)
        assert "confirmed" in status.inner_text().lower()
    finally:
        stop_session(server, token, sid)
        context.close()


# The page's main thread is held for 8 s, longer than the server's 5 s heartbeat watchdog: both are wall-clock
# times of their own (a busy loop that runs until performance.now() has moved 8 s, a timeout on the server's
# monotonic clock), not figures of the machine's speed. The worker's heartbeats come once a second.
@pytest.mark.realtime
def test_a_page_too_busy_to_draw_does_not_get_its_session_paused(server, token, browser):
    sid = running_session(server, token)
    context, page = open_live(browser, server, token, sid)
    try:
        assert page.evaluate("window.__exoHeartbeat.where") == "worker"
        block_s = WATCHDOG_S + 3
        page.evaluate(
            "ms => { const t = performance.now(); while (performance.now() - t < ms) {} }", block_s * 1000
        )
        events = api(server, token, "GET", f"/sessions/{sid}/events").json()["items"]
        assert not [e for e in events if e["kind"] in ("state.paused", "safety.watchdog")], [
            (e["kind"], e["message"]) for e in events if e["kind"].startswith(("state.", "safety."))
        ]
        assert server_state(server, token, sid) == "running"
        beats = page.evaluate("window.__exoHeartbeat.beats")
        assert beats >= 2, beats  # the worker filled in while the main thread was held
        page.wait_for_selector("[data-testid=connection-status][data-state=live]", timeout=10_000)
        print(f"main thread held {block_s:.0f} s: {beats} heartbeats from the worker, session still running")
    finally:
        stop_session(server, token, sid)
        context.close()


def test_a_finished_session_shows_its_final_state_on_the_session_clock(server, token, browser):
    sid = running_session(server, token)
    time.sleep(4)  # a few seconds of session time in the log
    assert api(server, token, "POST", f"/sessions/{sid}/stop").status_code == 200
    for _ in range(60):
        s = api(server, token, "GET", f"/sessions/{sid}").json()
        if s["state"] == "stopped":
            break
        time.sleep(0.5)
    context = browser.new_context(viewport={"width": 1280, "height": 800})
    context.add_init_script(
        "localStorage.setItem('exo.auth', JSON.stringify({token: %r, expires_at: null}));"
        "localStorage.setItem('exo.lang', 'en');" % token
    )
    page = context.new_page()
    try:
        page.goto(f"{server.url}/sessions/{sid}/live?view3d=0")
        page.wait_for_selector(".run-status .badge.state-stopped", timeout=LIVE_TIMEOUT_MS)
        assert conn_state(page) == "stale"
        assert "Session ended" in page.inner_text("[data-testid=connection-status]")
        page.wait_for_function(
            "() => window.__exoPlots && window.__exoPlots.draws > 0", timeout=LIVE_TIMEOUT_MS
        )
        elapsed = float(page.inner_text("[data-testid=elapsed]").split()[0])
        end_t = s["steps_run"] / 1000
        assert elapsed > 2 and abs(elapsed - end_t) < 0.5, (elapsed, end_t)
        # the events are on the same clock: none after the end
        page.wait_for_selector("[data-testid=live-events] li", timeout=LIVE_TIMEOUT_MS)
        times = [
            float(t.split()[0])
            for t in page.locator("[data-testid=live-events] li .mono").all_inner_texts()
            if t.strip()
        ]
        assert times and max(times) <= elapsed + 0.05, (times, elapsed)
        assert page.locator("[data-testid=go-review]").is_visible()
        if s.get("end_reason"):
            assert page.get_attribute("[data-testid=end-reason]", "data-reason") == s["end_reason"]
        page.evaluate("window.scrollTo(0, 0)")
        page.screenshot(path=str(SCREENSHOTS / "live-finished.png"))
    finally:
        context.close()


def test_a_session_started_elsewhere_comes_live_on_its_open_page(server, token, browser):
    """The live page of a session not started yet, then a start through the API (the headless client, another
    tab): the page takes the server's state and its stream, with no reload."""
    pid = api(server, token, "GET", "/patients").json()["items"][0]["id"]
    r = api(
        server,
        token,
        "POST",
        "/sessions",
        json={"patient_id": pid, "device": "motor3", "mode": "active", "trajectory": {"kind": "line"}},
    )
    assert r.status_code == 201, r.text
    sid = r.json()["id"]
    context = browser.new_context(viewport={"width": 1280, "height": 800})
    context.add_init_script(
        "localStorage.setItem('exo.auth', JSON.stringify({token: %r, expires_at: null}));"
        "localStorage.setItem('exo.lang', 'en');" % token
    )
    page = context.new_page()
    try:
        page.goto(f"{server.url}/sessions/{sid}/live?view3d=0")
        page.wait_for_selector(".run-status .badge.state-created", timeout=LIVE_TIMEOUT_MS)
        assert api(server, token, "POST", f"/sessions/{sid}/start").status_code == 200
        page.wait_for_selector(".run-status .badge.state-running", timeout=LIVE_TIMEOUT_MS)
        page.wait_for_selector("[data-testid=connection-status][data-state=live]", timeout=LIVE_TIMEOUT_MS)
        page.wait_for_function(
            "() => window.__exoPlots && window.__exoPlots.draws > 0", timeout=LIVE_TIMEOUT_MS
        )
    finally:
        context.close()
        stop_session(server, token, sid)

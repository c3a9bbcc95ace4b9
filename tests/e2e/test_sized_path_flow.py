"""A path sized to the patient, end to end in Debian's Chromium: a workspace assessment started from the
patient's sessions tab ("New assessment": protocol, device, virtual patient, a short time limit per movement),
pressed Start on its live page and run to its result; in a new plan, "Size to the patient's workspace" fills the
plan's trajectory with an arc inside 80 % of the measured reach and draws it over the measured workspace; the
saved plan starts a session that runs on that path.

Then the sessions tab (the assessment's row says where its results are) and the printable summary filtered to
active sessions. Screenshots: docs/screenshots/assessment-new.png, plan-sized-path.png,
sessions-with-assessment.png, summary-filtered.png."""

from __future__ import annotations

import re
import shutil

import httpx
import pytest

from tests.e2e.harness import REPO, DemoServer, ensure_built, shot

playwright = pytest.importorskip("playwright.sync_api")

pytestmark = pytest.mark.browser

TIMEOUT_MS = 90_000
SCREENSHOTS = REPO / "docs" / "screenshots"


@pytest.fixture(scope="module")
def server(tmp_path_factory):
    ensure_built()
    srv = DemoServer(tmp_path_factory.mktemp("sized-path"))
    yield srv
    srv.stop()


def keep(page, name: str) -> None:
    path = shot(page, name)
    SCREENSHOTS.mkdir(parents=True, exist_ok=True)
    shutil.copyfile(path, SCREENSHOTS / f"{name}.png")


def test_assessment_from_the_page_sizes_a_plan_whose_session_runs_on_it(server, token, browser):
    api = httpx.Client(
        base_url=f"{server.url}/api/v1", headers={"Authorization": f"Bearer {token}"}, timeout=30
    )
    pid = api.get("/patients").json()["items"][0]["id"]
    context = browser.new_context(viewport={"width": 1280, "height": 900})
    context.add_init_script(
        "localStorage.setItem('exo.auth', JSON.stringify({token: %r, expires_at: null}));"
        "localStorage.setItem('exo.lang', 'en');" % token
    )
    errors: list[str] = []
    try:
        page = context.new_page()
        page.on("pageerror", lambda e: errors.append(str(e)))
        # --- before any assessment the plan editor says there is none to size from
        page.goto(f"{server.url}/patients/{pid}/plans")
        page.click("text=New plan")
        page.select_option("form.plan-editor [data-field=device] select", "motor3")
        page.click("[data-testid=size-path]")
        err = page.wait_for_selector("[data-testid=sized-path-error]", timeout=TIMEOUT_MS)
        assert "no workspace assessment on motor3" in err.inner_text(), err.inner_text()

        # --- a workspace assessment started from the sessions tab
        page.goto(f"{server.url}/patients/{pid}/sessions")
        page.click("[data-testid=new-assessment]")
        form = page.wait_for_selector("[data-testid=new-assessment-form]")
        assert "8 directions" in form.inner_text() and "each joint in turn" in form.inner_text()
        page.check("[data-testid=new-assessment-form] input[value=workspace]")
        page.select_option("[data-testid=new-assessment-form] [data-field=device] select", "motor3")
        page.select_option(
            "[data-testid=new-assessment-form] [data-field='virtual_patient.profile'] select", "moderate"
        )
        page.fill("[data-testid=assessment-time-limit]", "0.1")  # below the valid range: said on the field
        page.click("[data-testid=new-assessment-go]")
        bad = page.wait_for_selector("[data-field='assessment_options.max_s'] .error")
        assert "0.5" in bad.inner_text() and "600" in bad.inner_text(), bad.inner_text()
        page.fill("[data-testid=assessment-time-limit]", "1.5")
        keep(page, "assessment-new")
        page.click("[data-testid=new-assessment-go]")
        page.wait_for_url(re.compile(r"/sessions/\d+/live"), timeout=TIMEOUT_MS)
        sid = int(re.search(r"/sessions/(\d+)/live", page.url).group(1))
        s = api.get(f"/sessions/{sid}").json()
        assert (s["kind"], s["protocol"], s["device"]) == ("assessment", "workspace", "motor3")
        page.wait_for_selector("[data-testid=start]:not([disabled])", timeout=TIMEOUT_MS)
        page.click("[data-testid=start]")
        page.wait_for_selector("[data-testid=assessment-instruction][data-step=reach]", timeout=TIMEOUT_MS)
        page.wait_for_selector("[data-testid=assessment-instruction][data-step=done]", timeout=TIMEOUT_MS)

        # --- the plan editor sizes an arc to 80 % of the measured reach and draws it
        page.goto(f"{server.url}/patients/{pid}/plans")
        page.click("text=New plan")
        page.wait_for_selector("form.plan-editor")
        page.select_option("form.plan-editor [data-field=device] select", "motor3")
        page.select_option("form.plan-editor [data-field=mode] select", "active")
        page.select_option("[data-testid=sized-shape]", "arc")
        assert page.input_value("[data-testid=sized-share]") == "80"
        page.click("[data-testid=size-path]")
        page.wait_for_selector("[data-testid=sized-path-figure] polyline", timeout=TIMEOUT_MS)
        summary = page.inner_text("[data-testid=sized-path-summary]")
        assert "Half circle about the centre" in summary and "within 80 % of the measured reach" in summary
        assert page.input_value("form.plan-editor [data-field='trajectory.kind'] select") == "waypoints"
        sized = api.get(
            f"/patients/{pid}/sized-path", params={"device": "motor3", "kind": "arc", "share_pct": 80}
        ).json()
        page.fill("[data-field='trajectory.speed_m_s'] input", "0.06")
        page.fill("[data-field=minutes_per_session] input", "0.5")
        page.fill("[data-field=sessions_prescribed] input", "10")
        page.evaluate("window.scrollTo(0, 0)")  # a full-page capture paints the sticky header where it was
        keep(page, "plan-sized-path")
        page.click("form.plan-editor button[type=submit]")
        page.wait_for_selector("text=Plan saved.", timeout=TIMEOUT_MS)
        plan = api.get(f"/patients/{pid}/plans").json()["items"][0]
        assert plan["trajectory"] == {**sized["trajectory"], "speed_m_s": 0.06}

        # --- a session from the plan runs on the sized path
        card = page.locator(f"article.plan-card[data-plan-id='{plan['id']}']")
        card.locator("[data-testid=start-from-plan]").click()
        page.fill("[data-testid=start-plan-form] [data-field=duration_s] input", "0.1")
        page.click("[data-testid=start-plan-go]")
        page.wait_for_url(re.compile(r"/sessions/\d+/live"), timeout=TIMEOUT_MS)
        tid = int(re.search(r"/sessions/(\d+)/live", page.url).group(1))
        t = api.get(f"/sessions/{tid}").json()
        assert t["plan_id"] == plan["id"] and t["config"]["trajectory"] == plan["trajectory"]
        page.wait_for_selector("[data-testid=start]:not([disabled])", timeout=TIMEOUT_MS)
        page.click("[data-testid=start]")
        page.wait_for_selector("[data-testid=end-reason][data-reason=completed]", timeout=TIMEOUT_MS)
        t = api.get(f"/sessions/{tid}").json()
        assert t["state"] == "stopped" and t["end_reason"] == "completed", t
        # --- back on the sessions tab: the training row has its outcomes, the assessment's says where its are
        page.goto(f"{server.url}/patients/{pid}/sessions")
        note = page.wait_for_selector(
            f"tr[data-session-id='{sid}'] [data-testid=assessment-metrics-note]", timeout=TIMEOUT_MS
        )
        assert "Progress tab" in note.inner_text()
        assert page.locator(f"tr[data-session-id='{tid}'] td.num").count() == 5
        assert page.locator(f"tr[data-session-id='{sid}'] td.num").count() == 0
        # the table is wider than the page and scrolls; each row's Review stays inside the window
        for row in (sid, tid):
            box = page.locator(f"tr[data-session-id='{row}'] .row-actions a").bounding_box()
            assert box is not None and box["x"] + box["width"] <= 1280, box
        keep(page, "sessions-with-assessment")
        # --- the printable summary of active sessions says it is filtered and lists no assessment as training
        html = api.get(f"/patients/{pid}/summary", params={"mode": "active", "tz": "UTC"}).text
        page.set_content(html)
        assert "Only the sessions in active training" in page.inner_text("[data-testid=summary-filter]")
        assert "robotic assessment" not in page.inner_text("[data-testid=summary-sessions]")
        keep(page, "summary-filtered")
        assert not errors, errors
    finally:
        context.close()
        api.close()

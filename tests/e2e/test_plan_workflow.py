"""The therapist's workflow in Debian's Chromium: a training plan -> a session from it -> the dose on record.

A fresh `exo serve` seeded by `exo demo`: sign in, create a plan of 0.5 min (the shortest the schema takes)
in the plans tab with its dose (target repetitions, sessions per week), start a session with it from the plan
card, change K1 twice (guidance presets medium, then low) and F_g once (the support slider at 30 % of the
patient's arm) on the live page, let it complete at its planned duration; the review says `completed`, shows the
plan and the dose, whose time-weighted gains are checked against the server's dose, the parameter changes on
record and the samples logged while it ran; the report opens in English and in Chinese (and is printed to PDF in
tests/artifacts/). A session the deviation
stop ended (motor5 active, K1 = 0, a hand force pushing off the path, deviation limit 50 mm, made through the
API) says `safety_stop` and the guard with its value in the history and the review.

A plan with assist-as-needed made in the editor is said in words on its card, and its session shows the
success against the band and the adapted support and guidance live.

Screenshots: docs/screenshots/plan-start.png, live-settings.png, review-dose.png, history-end-reasons.png,
plan-adaptation.png, live-adaptation.png (and tests/artifacts/).
"""

from __future__ import annotations

import re
import shutil
import time

import httpx
import pytest
from websockets.exceptions import ConnectionClosed

from exo_client.client import ExoClientError, Stream
from tests.e2e.harness import ARTIFACTS, REPO, DemoServer, ensure_built, shot

playwright = pytest.importorskip("playwright.sync_api")

pytestmark = pytest.mark.browser

SCREENSHOTS = REPO / "docs" / "screenshots"
PLAN_MIN = 0.5
TIMEOUT_MS = 60_000


@pytest.fixture(scope="module")
def server(tmp_path_factory):
    ensure_built()
    srv = DemoServer(tmp_path_factory.mktemp("plan"))
    yield srv
    srv.stop()


@pytest.fixture(scope="module")
def api(server):
    with httpx.Client(
        base_url=server.url + "/api/v1", headers={"Authorization": f"Bearer {server.token()}"}, timeout=30
    ) as c:
        yield c


def keep(page, name: str, full_page: bool = True) -> None:
    """A screenshot for the docs (docs/screenshots/) as well as the artifacts."""
    path = shot(page, name, full_page=full_page)
    SCREENSHOTS.mkdir(parents=True, exist_ok=True)
    shutil.copyfile(path, SCREENSHOTS / f"{name}.png")


def sign_in(page, server) -> None:
    page.goto(server.url + "/")
    page.fill("#signin-user", server.username)
    page.fill("#signin-pass", server.password)
    page.click("button[type=submit]")
    page.wait_for_selector("table.patients")


def choose_preset(page, name: str) -> None:
    """A guidance preset on the live page, and wait until the stream says it is in force."""
    page.click(f"[data-testid=guidance] button[data-preset={name}]")
    page.wait_for_selector(f"[data-testid=guidance][data-preset={name}]", timeout=TIMEOUT_MS)


def slide_support(page, pct: int) -> None:
    """The support slider moved to `pct` and let go (input events, then change), as a drag does; wait until the
    stream says it is in force."""
    page.eval_on_selector(
        "[data-testid=support-slider]",
        """(el, v) => {
            const set = Object.getOwnPropertyDescriptor(HTMLInputElement.prototype, 'value').set;
            set.call(el, String(v)); el.dispatchEvent(new Event('input', {bubbles: true}));
            el.dispatchEvent(new Event('change', {bubbles: true}));
        }""",
        pct,
    )
    page.wait_for_selector(f"[data-testid=support][data-support-pct='{pct}']", timeout=TIMEOUT_MS)


def in_force(events: list[dict], name: str, index: int | None = None):
    """A gain's value as a function of session time, from the events on record (state.running's params, then
    each params.changed's new value)."""
    start = next(e for e in events if e["kind"] == "state.running")
    pick = (lambda v: v[index]) if index is not None else (lambda v: v)
    steps = [(start["t_s"], pick(start["data"]["params"][name]))]
    for e in events:
        ch = (e.get("data") or {}).get("changes") or {}
        if e["kind"] == "params.changed" and name in ch and e["t_s"] is not None:
            steps.append((e["t_s"], pick(ch[name]["new"])))
    return lambda t: next(v for t0, v in reversed(steps) if t0 <= t + 1e-9)


def sample_weighted(samples: dict, value_at) -> float:
    """A gain's mean over the samples the loop logged while running (state 0), each the step it stands for."""
    t, state = samples["t_s"], samples["state"]
    running = [ti for ti, st in zip(t, state, strict=True) if st == 0]
    dt = (running[-1] - running[0]) / (len(running) - 1)
    return sum(value_at(ti) for ti in running) * dt / (len(running) * dt)


def time_weighted(events: list[dict], name: str, index: int | None = None) -> float:
    """A gain's mean over the running time from the events on record: its value at the start (state.running's
    params), then each params.changed (t_s, new), weighted by how long each value was in force until the end."""
    start = next(e for e in events if e["kind"] == "state.running")
    end = next(e for e in events if e["kind"] in ("state.stopped", "state.estopped", "state.faulted"))
    pick = (lambda v: v[index]) if index is not None else (lambda v: v)
    value, t0 = pick(start["data"]["params"][name]), start["t_s"]
    total = 0.0
    for e in events:
        ch = (e.get("data") or {}).get("changes") or {}
        if e["kind"] == "params.changed" and name in ch and e["t_s"] is not None and e["t_s"] < end["t_s"]:
            total += value * (e["t_s"] - t0)
            value, t0 = pick(ch[name]["new"]), e["t_s"]
    total += value * (end["t_s"] - t0)
    return total / (end["t_s"] - start["t_s"])


def test_a_plan_becomes_a_session_that_completes_with_its_dose_on_record(server, browser, api):
    t_start = time.monotonic()
    page = browser.new_page(viewport={"width": 1280, "height": 900})
    errors: list[str] = []
    page.on("pageerror", lambda e: errors.append(str(e)))
    sign_in(page, server)
    patient = next(p for p in api.get("/patients").json()["items"] if p["name"] == "Demo Patient")

    # --- a plan with its dose, made in the plans tab
    page.goto(f"{server.url}/patients/{patient['id']}/plans")
    page.click("text=New plan")
    page.wait_for_selector("form.plan-editor")
    page.select_option("form.plan-editor [data-field=device] select", "motor3")
    page.select_option("form.plan-editor [data-field=mode] select", "active")
    page.fill("[data-field=minutes_per_session] input", "0.1")
    page.click("form.plan-editor button[type=submit]")
    err = page.locator("[data-field=minutes_per_session] .error")
    err.wait_for()
    assert "0.5" in err.inner_text() and "240" in err.inner_text()  # the schema's range, said before sending
    page.fill("[data-field=minutes_per_session] input", str(PLAN_MIN))
    page.fill("[data-field=target_repetitions] input", "12")
    page.fill("[data-field=sessions_per_week] input", "3")
    page.fill("[data-field=sessions_prescribed] input", "10")
    page.fill("[data-field='trajectory.speed_m_s'] input", "0.05")
    page.click("form.plan-editor button[type=submit]")
    page.wait_for_selector("text=Plan saved.")
    plan = api.get(f"/patients/{patient['id']}/plans").json()["items"][0]  # newest first
    assert (plan["minutes_per_session"], plan["target_repetitions"], plan["sessions_per_week"]) == (
        0.5,
        12,
        3,
    )
    card = page.locator(f"article.plan-card[data-plan-id='{plan['id']}']")
    card.wait_for()
    text = card.inner_text()
    assert text.startswith("Plan 2: ")  # numbered per patient: the demo has plan 1
    assert "Active on the" in text and "Motor" in text
    assert "speed of the reach 50" in text and "mm/s" in text and "speed_m_s" not in text  # in words
    assert "0.5 min per session · 3 sessions a week · 12 balls per session" in text
    assert card.locator("[data-testid=plan-sessions-done]").inner_text().strip() == "0 of 10"

    # --- started from the plan card: only the simulated patient is asked; the plan gives the rest
    card.locator("[data-testid=start-from-plan]").click()
    page.wait_for_selector("[data-testid=start-plan-form]")
    assert page.input_value("[data-testid=start-plan-form] [data-field=duration_s] input") == "0.5"
    page.select_option(
        "[data-testid=start-plan-form] [data-field='virtual_patient.profile'] select", "moderate"
    )
    keep(page, "plan-start")
    page.click("[data-testid=start-plan-go]")
    page.wait_for_url(re.compile(r"/sessions/\d+/live$"))
    sid = int(re.search(r"/sessions/(\d+)/live", page.url).group(1))
    s = api.get(f"/sessions/{sid}").json()
    assert s["plan_id"] == plan["id"] and s["device"] == "motor3" and s["mode"] == "active"
    assert s["config"]["duration_s"] == pytest.approx(PLAN_MIN * 60)

    page.wait_for_selector("[data-testid=start]:not([disabled])", timeout=TIMEOUT_MS)
    page.click("[data-testid=start]")
    page.wait_for_selector(".run-status .badge.state-running", timeout=TIMEOUT_MS)
    page.wait_for_selector(
        "[data-testid=guidance][data-preset=high]", timeout=TIMEOUT_MS
    )  # K1 800: the default
    full_n = s["config"]["facts"]["arm_support_n"]
    assert full_n == pytest.approx(api.get(f"/patients/{patient['id']}/arm-support").json()["arm_support_n"])
    # --- K1 twice, F_g once, a few seconds apart, with the clinical controls: guidance presets and the support
    page.wait_for_timeout(3000)
    choose_preset(page, "medium")  # K1 400
    page.wait_for_timeout(4000)
    slide_support(page, 30)  # F_g z = 30 % of the patient's arm
    shown = page.inner_text("[data-testid=support-newtons]")
    assert (
        f"{0.3 * full_n:.1f}\u2009N upward at the hand" in shown and f"100 % = {full_n:.1f}\u2009N" in shown
    )
    keep(page, "live-settings", full_page=False)
    page.wait_for_timeout(4000)
    choose_preset(page, "low")  # K1 200

    # --- it completes by itself at the plan's 30 s
    page.wait_for_selector("[data-testid=end-reason][data-reason=completed]", timeout=TIMEOUT_MS)
    s = api.get(f"/sessions/{sid}").json()
    assert s["state"] == "stopped" and s["end_reason"] == "completed"

    # --- the review: the plan, completed, the dose
    page.click("[data-testid=go-review]")
    page.wait_for_selector("[data-testid=review-plots]", timeout=TIMEOUT_MS)
    assert page.get_attribute("[data-testid=end-reason]", "data-reason") == "completed"
    assert "Completed: the planned 0.5 min were reached" in page.inner_text("[data-testid=end-reason]")
    page.wait_for_selector("[data-testid=review-plan]")
    assert "1 of 10" in page.inner_text("[data-testid=review-plan]")
    dose_el = page.locator("[data-testid=dose]")
    dose_el.locator("tr[data-gain=K1]").wait_for(timeout=TIMEOUT_MS)
    for _ in range(40):  # the dose is stored once the log is complete
        s = api.get(f"/sessions/{sid}").json()
        if s.get("dose"):
            break
        time.sleep(0.5)
    dose = s["dose"]
    events = api.get(f"/sessions/{sid}/events").json()["items"]
    k1 = dose["gains"]["K1"]
    fgz = dose["gains"]["F_g"]
    page_k1 = float(page.get_attribute("[data-testid=dose] tr[data-gain=K1]", "data-mean"))
    page_fg = [
        float(v)
        for v in page.get_attribute("[data-testid=dose] tr[data-gain=F_g]", "data-mean")
        .strip("[]")
        .split(",")
    ]
    expect_k1 = time_weighted(events, "K1")
    expect_fgz = time_weighted(events, "F_g", 2)
    # ... and against the samples the loop logged while it ran (every 10th step: 10 ms)
    samples = api.get(f"/sessions/{sid}/samples", params={"format": "json", "decimate": 10}).json()["data"]
    from_samples_k1 = sample_weighted(samples, in_force(events, "K1"))
    from_samples_fgz = sample_weighted(samples, in_force(events, "F_g", 2))
    print(
        f"\ndose K1: page {page_k1:.3f}, API {k1['mean']:.3f}, from the events {expect_k1:.3f}; "
        f"min {k1['min']}, max {k1['max']}"
    )
    print(f"dose F_g z: page {page_fg[2]:.4f}, API {fgz['mean'][2]:.4f}, from the events {expect_fgz:.4f}")
    print(f"from the samples: K1 {from_samples_k1:.3f}, F_g z {from_samples_fgz:.4f}")
    print(
        f"running {dose['running_s']:.2f} s; balls {dose['balls_touched']} touched, {dose['balls_missed']} missed; "
        f"patient {dose['patient_work_j']} J, robot {dose['robot_work_j']} J"
    )
    assert page_k1 == pytest.approx(k1["mean"], rel=1e-9)
    assert page_fg[2] == pytest.approx(fgz["mean"][2], rel=1e-9)
    assert k1["mean"] == pytest.approx(expect_k1, abs=1.0)  # 1 N/m: the events' times are ms
    assert fgz["mean"][2] == pytest.approx(expect_fgz, abs=0.01)
    assert k1["mean"] == pytest.approx(from_samples_k1, abs=1.0)  # 10 ms samples: 600 N/m over 10 ms of 30 s
    assert fgz["mean"][2] == pytest.approx(from_samples_fgz, abs=0.01)
    assert fgz["max"][2] == pytest.approx(0.3 * full_n, abs=1e-4)
    assert (k1["min"], k1["max"]) == (200, 800) and 200 < k1["mean"] < 800
    assert dose["running_s"] == pytest.approx(PLAN_MIN * 60, abs=0.1)
    dose_text = dose_el.inner_text()
    assert "800" in page.inner_text("[data-testid=dose] tr[data-gain=K1]")  # the min-max
    assert "target 12" in dose_text and "Patient's work" in dose_text and "Active" in dose_text
    # the parameter changes on record with the old and the new value, and who
    log = page.inner_text(".events-list")
    assert "K₁ 800 → 400 (by you)" in log and "K₁ 400 → 200 (by you)" in log
    fg_new = next(e for e in events if "support_pct" in ((e.get("data") or {}).get("changes") or {}))
    assert fg_new["data"]["changes"]["support_pct"] == {"old": None, "new": 30}
    assert fg_new["data"]["changes"]["F_g"]["new"][2] == pytest.approx(0.3 * full_n, abs=1e-4)
    assert "F_g (0, 0, 0) → (0, 0, " in log and "arm-weight support — → 30 (by you)" in log
    assert "K₂" not in log  # a preset that left K2 as it was changed only K1
    keep(page, "review-dose")

    # --- the report, in English and in Chinese
    with page.expect_popup() as pop:
        page.click("[data-testid=open-report]")
    report = pop.value
    report.wait_for_load_state()
    report.wait_for_function(
        "() => document.body && document.body.innerText.length > 200", timeout=TIMEOUT_MS
    )
    body = report.inner_text("body")
    assert "Completed" in body and "planned 0.5 min" in body
    report.pdf(path=str(ARTIFACTS / "report-en.pdf"))  # printed, for a person to look at (pdftoppm)
    report.close()
    with page.expect_popup() as pop:
        page.click("[data-testid=open-report-other]")
    report = pop.value
    report.wait_for_load_state()
    report.wait_for_function(
        "() => document.body && document.body.innerText.length > 200", timeout=TIMEOUT_MS
    )
    body = report.inner_text("body")
    assert "已完成" in body
    report.pdf(path=str(ARTIFACTS / "report-zh.pdf"))
    report.close()
    assert errors == []
    page.close()
    print(f"workflow: {time.monotonic() - t_start:.1f} s")


def test_a_deviation_stop_says_safety_stop_and_the_guard_in_the_history_and_the_review(server, browser, api):
    patient = next(p for p in api.get("/patients").json()["items"] if p["name"] == "Demo Patient")
    # a session created and never started: Cancel in the history
    idle = api.post(
        "/sessions",
        json={
            "patient_id": patient["id"],
            "device": "motor3",
            "mode": "active",
            "trajectory": {"kind": "line"},
        },
    ).json()
    # the hand pushed off the path with K1 = 0 (nothing pulls it back) until the 50 mm deviation stop
    s = api.post(
        "/sessions",
        json={
            "patient_id": patient["id"],
            "device": "motor5",
            "mode": "active",
            "trajectory": {"kind": "line"},
            "params": {"K1": 0},
            "safety": {"deviation_max_m": 0.05},
        },
    ).json()
    token = api.headers["Authorization"].split()[1]
    ws_url = server.url.replace("http", "ws") + f"/api/v1/sessions/{s['id']}/stream"
    # started first, then watched, as the live page does: a stream opened on a session not yet live is told
    # it has ended (hello, end), which raced the start under load
    api.post(f"/sessions/{s['id']}/start").raise_for_status()
    with Stream(ws_url, token) as stream:
        deadline = time.monotonic() + 30
        while time.monotonic() < deadline:
            try:  # the stream closes once the session has ended
                stream.hand_force([0.0, -10.0, 0.0])
                msg = stream.recv(timeout_s=0.2)
            except (ConnectionClosed, ExoClientError):
                break
            if msg and msg.get("type") == "end":
                break
    for _ in range(40):
        s = api.get(f"/sessions/{s['id']}").json()
        if s["end_reason"]:
            break
        time.sleep(0.25)
    assert s["end_reason"] == "safety_stop" and s["end_detail"]["guard"] == "deviation_stop"
    mm = round(s["end_detail"]["deviation_m"] * 1000)

    page = browser.new_page(viewport={"width": 1280, "height": 900})
    errors: list[str] = []
    page.on("pageerror", lambda e: errors.append(str(e)))
    sign_in(page, server)
    page.goto(f"{server.url}/patients/{patient['id']}/sessions")
    row = page.locator(f"tr[data-session-id='{s['id']}']")
    row.wait_for()
    why = row.locator("[data-testid=end-reason]")
    assert why.get_attribute("data-reason") == "safety_stop"
    assert (
        why.inner_text()
        == f"Stopped by the safety supervisor: the hand left the path by {mm} mm (limit 50 mm)"
    )
    idle_row = page.locator(f"tr[data-session-id='{idle['id']}']")
    page.once("dialog", lambda d: d.accept())
    idle_row.locator("[data-testid=cancel-session]").click()
    idle_row.locator("[data-testid=end-reason][data-reason=cancelled]").wait_for()
    assert "Cancelled before it started by you" in idle_row.inner_text()
    assert api.get(f"/sessions/{idle['id']}").json()["end_reason"] == "cancelled"
    keep(page, "history-end-reasons")
    page.click("button:has-text('中文')")
    page.wait_for_function(
        f"() => document.querySelector(\"tr[data-session-id='{s['id']}'] [data-testid=end-reason]\")"
        "?.textContent.includes('被安全监控停止')"
    )
    page.click("button:has-text('English')")

    page.goto(f"{server.url}/sessions/{s['id']}/review")
    page.wait_for_selector("[data-testid=end-reason]", timeout=TIMEOUT_MS)
    assert page.get_attribute("[data-testid=end-reason]", "data-reason") == "safety_stop"
    assert f"the hand left the path by {mm} mm (limit 50 mm)" in page.inner_text("[data-testid=end-reason]")
    page.wait_for_selector("[data-testid=dose]")
    page.click("button:has-text('中文')")
    page.wait_for_function(
        "() => document.querySelector('[data-testid=end-reason]')?.textContent.includes('手部偏离路径')"
    )
    shot(page, "review-safety-stop-zh")
    page.click("button:has-text('English')")
    assert errors == []
    page.close()


def test_a_plan_with_assist_as_needed_adapts_its_session_and_shows_it_live(server, browser, api):
    """Assist-as-needed set in the plan editor as a therapist does (the time per ball asked for before saving),
    said in words on the plan card, and shown live on the session from the plan: the success over the window
    against the band, the support and guidance in force, and the changes "by adaptation" in the events."""
    page = browser.new_page(viewport={"width": 1280, "height": 900})
    errors: list[str] = []
    page.on("pageerror", lambda e: errors.append(str(e)))
    sign_in(page, server)
    patient = next(p for p in api.get("/patients").json()["items"] if p["name"] == "Demo Patient")
    page.goto(f"{server.url}/patients/{patient['id']}/plans")
    page.click("text=New plan")
    page.wait_for_selector("form.plan-editor")
    page.select_option("form.plan-editor [data-field=device] select", "motor3")
    page.select_option("form.plan-editor [data-field=mode] select", "active")
    page.fill("[data-field=minutes_per_session] input", "2")
    page.check("[data-testid=adaptation-on]")
    page.check("[data-testid=adapt-k1]")
    page.fill("[data-field='adaptation.window_balls'] input", "3")
    page.fill("[data-field='adaptation.K1_min'] input", "200")
    page.click("form.plan-editor button[type=submit]")
    err = page.locator("[data-field='game.ball_timeout_s'] .error")
    err.wait_for()  # without a time per ball no ball is ever missed: asked for before sending
    page.fill("[data-field='game.ball_timeout_s'] input", "2")
    page.locator("[data-testid=adaptation]").scroll_into_view_if_needed()
    keep(page, "plan-adaptation")
    page.click("form.plan-editor button[type=submit]")
    page.wait_for_selector("text=Plan saved.")
    plan = api.get(f"/patients/{patient['id']}/plans").json()["items"][0]
    assert plan["adaptation"] == {"adapt": ["support", "K1"], "window_balls": 3, "K1_min": 200}, plan
    assert plan["game"] == {"ball_timeout_s": 2}
    card = page.locator(f"article.plan-card[data-plan-id='{plan['id']}']")
    words = card.locator("[data-testid=plan-adaptation]").inner_text()
    assert words == (
        "Assist-as-needed: support 0–100 %, guidance K₁ 200–800 N/m; success band 70–85 % over 3 balls; "
        "2 s per ball"
    ), words

    card.locator("[data-testid=start-from-plan]").click()
    page.wait_for_selector("[data-testid=start-plan-form]")
    page.select_option(
        "[data-testid=start-plan-form] [data-field='virtual_patient.profile'] select", "moderate"
    )
    page.click("[data-testid=start-plan-go]")
    page.wait_for_url(re.compile(r"/sessions/\d+/live$"))
    sid = int(re.search(r"/sessions/(\d+)/live", page.url).group(1))
    try:
        assert api.get(f"/sessions/{sid}").json()["config"]["adaptation"] == plan["adaptation"]
        page.wait_for_selector("[data-testid=start]:not([disabled])", timeout=TIMEOUT_MS)
        page.click("[data-testid=start]")
        live = page.locator("[data-testid=adaptation-live]")
        live.wait_for(timeout=TIMEOUT_MS)
        assert "band 70–85 %" in live.inner_text()
        page.wait_for_function(
            "() => { const e = document.querySelector('[data-testid=adaptation-live]');"
            " return e && e.dataset.success !== ''; }",
            timeout=TIMEOUT_MS,
        )
        # the first step of the staircase, after a full window of balls: a change by adaptation, on the page too
        deadline = time.monotonic() + 40
        while time.monotonic() < deadline:
            events = api.get(f"/sessions/{sid}/events").json()
            events = events["items"] if isinstance(events, dict) else events
            if any(e["kind"] == "adaptation" for e in events):
                break
            time.sleep(0.5)
        step = next(e for e in events if e["kind"] == "adaptation")
        assert "over the last 3 balls" in step["message"], step
        page.wait_for_selector(
            "[data-testid=adaptation-live]:has-text('over the last 3 balls')", timeout=TIMEOUT_MS
        )  # the page draws the stream's newest frame every 0.2 s
        text = live.inner_text()
        assert re.search(r"success \d+ % over the last 3 balls", text), text
        assert "arm-weight support" in text and "K₁" in text, text
        page.wait_for_selector("[data-testid=live-events] li:has-text('adaptation')", timeout=TIMEOUT_MS)
        page.evaluate("window.scrollTo(0, 0)")
        keep(page, "live-adaptation", full_page=False)
    finally:
        api.post(f"/sessions/{sid}/stop")
    assert not errors, errors


def test_a_session_without_a_plan_takes_assist_as_needed_from_the_new_session_form(server, browser, api):
    page = browser.new_page(viewport={"width": 1280, "height": 900})
    sign_in(page, server)
    patient = next(p for p in api.get("/patients").json()["items"] if p["name"] == "Demo Patient")
    page.goto(f"{server.url}/patients/{patient['id']}/sessions")
    page.click("text=New session")
    page.select_option("form.new-session [data-field=device] select", "motor3")
    page.select_option("form.new-session [data-field=mode] select", "active")
    page.check("form.new-session [data-testid=adaptation-on]")
    page.click("text=Create and open the live page")
    page.locator("form.new-session [data-field='game.ball_timeout_s'] .error").wait_for()
    page.fill("form.new-session [data-field='game.ball_timeout_s'] input", "3")
    page.fill("form.new-session [data-field='adaptation.support_pct_max'] input", "60")
    page.click("text=Create and open the live page")
    page.wait_for_url(re.compile(r"/sessions/\d+/live$"))
    sid = int(re.search(r"/sessions/(\d+)/live", page.url).group(1))
    cfg = api.get(f"/sessions/{sid}").json()["config"]
    assert (
        cfg["adaptation"] == {"adapt": ["support"], "support_pct_max": 60}
        and cfg["game"]["ball_timeout_s"] == 3
    )
    api.post(f"/sessions/{sid}/cancel")
    page.close()

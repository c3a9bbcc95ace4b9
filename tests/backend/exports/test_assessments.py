"""Robotic assessments (rom, workspace, reaching) in the reports and in FHIR: the range summary shows each
protocol's results by date with the change from the first to the latest, in English and Chinese (on both
databases); an assessment session's own report says its protocol and result, not a training's outcomes; the
patient's FHIR bundle carries one Observation per stored result, with UCUM units, the device and the session;
no healthy-adult band is shown without a cited source."""

from __future__ import annotations

import datetime as dt
import os
import pathlib
import re

import pytest

from backend.exports import assessments, fhir, report
from tests.outcomes.fixtures import assessment_results, store_assessment_session

from .test_report_summary import summary_of, text_of

UTC = dt.UTC


@pytest.fixture
def assessed(app, therapist, make_patient, therapist_headers):
    """A reaching assessment in April (before the May range), then each protocol on 1 and 15 May 2024, the
    15 May ones further along (`better=1`), the 15 May reaching one incomplete."""
    patient = make_patient(therapist_headers, name="Zofia Wróblewska-Ng")
    pid = patient["id"]
    sm = app.state.sessionmaker
    ids: dict[str, list[int]] = {}
    april = store_assessment_session(
        sm,
        pid,
        therapist.id,
        "reaching",
        dt.datetime(2024, 4, 20, 9, 0, tzinfo=UTC),
        assessment_results("reaching", -0.5),
    )
    for day, better in ((1, 0.0), (15, 1.0)):
        for protocol in ("rom", "workspace", "reaching"):
            sid, _ = store_assessment_session(
                sm,
                pid,
                therapist.id,
                protocol,
                dt.datetime(2024, 5, day, 9, 0, tzinfo=UTC),
                assessment_results(protocol, better),
                completed=not (protocol == "reaching" and day == 15),
            )
            ids.setdefault(protocol, []).append(sid)
    return {"pid": pid, "ids": ids, "april": april[0]}


def section(page: str, testid: str) -> str:
    part = re.split(f"data-testid=[\"']{testid}[\"']", page, maxsplit=1)[1].split("</section>", 1)[0]
    return text_of("<x " + part)


def test_summary_shows_each_protocol_over_time_in_english(client, therapist_headers, assessed):
    r = client.get(
        f"/api/v1/patients/{assessed['pid']}/summary",
        params={"from": "2024-05-01", "to": "2024-05-31", "tz": "UTC", "lang": "en"},
        headers=therapist_headers,
    )
    assert r.status_code == 200, r.text
    text = section(r.text, "summary-assessments")
    assert "Robotic assessments over time" in text
    for words in assessments.PROTOCOLS.values():
        assert words[0] in text
    # ROM per joint, degrees; the change first -> latest
    assert "ROM · shoulder abduction (°)" in text and "60 70 80 15 May 2024" in text
    assert "+20 (better) +15 (better) +10 (better)" in text
    # workspace area m² and volume m³
    assert "Reachable area (horizontal) (m²) Reachable volume (m³)" in text and "0.060 0.0120" in text
    assert "+0.020 (better) +0.0040 (better)" in text
    # reaching: the medians; the April one is the baseline before the range; 15 May is incomplete
    assert "20 Apr 2024 (before the range)" in text and "15 May 2024 (incomplete)" in text
    assert "Reaction time (s)" in text and "0.470 1.85 1.55 160 22.0 −2.70" in text
    assert "0.320 1.10 1.25 310 10.0 −1.80" in text
    # reaction time from the April baseline to the latest; peak speed with no direction claimed
    assert "−0.150 (better) −0.75 (better) −0.30 (better) +150 −12.0 (better) +0.90 (better)" in text
    assert "Initial direction error (°)" in text and "SPARC (smoothness)" in text
    assert "Healthy-adult reference ranges: none shown" in text


def test_summary_in_chinese(client, therapist_headers, assessed):
    r = client.get(
        f"/api/v1/patients/{assessed['pid']}/summary",
        params={"from": "2024-05-01", "to": "2024-05-31", "tz": "UTC", "lang": "zh-CN"},
        headers=therapist_headers,
    )
    assert r.status_code == 200, r.text
    text = section(r.text, "summary-assessments")
    assert (
        "机器人评估随时间变化" in text and "主动关节活动度（ROM）" in text and "中心向外 8 目标够取" in text
    )
    assert (
        "2024-05-01" in text and "2024-05-15 （未完成）" in text and "2024-04-20 （所选时间段之前）" in text
    )
    assert "活动度 · 肩外展" in text and "+20（改善）" in text
    assert "反应时间 (s)" in text and "−0.150（改善）" in text
    assert "健康成人参考范围：未显示" in text


def test_summary_device_filter_keeps_the_devices_assessments(client, therapist_headers, assessed):
    r = client.get(
        f"/api/v1/patients/{assessed['pid']}/summary",
        params={"from": "2024-05-01", "to": "2024-05-31", "tz": "UTC", "device": "pam3"},
        headers=therapist_headers,
    )
    assert r.status_code == 200, r.text
    assert "No robotic assessment on record." in section(r.text, "summary-assessments")


def test_summary_mode_filter_says_so_and_leaves_the_assessment_sessions_out(
    client, therapist_headers, assessed
):
    url = f"/api/v1/patients/{assessed['pid']}/summary"
    q = {"from": "2024-05-01", "to": "2024-05-31", "tz": "UTC"}
    whole = client.get(url, params=q, headers=therapist_headers).text
    assert 'data-testid="summary-filter"' not in whole and "data-testid='summary-filter'" not in whole
    assert "robotic assessment" in section(whole, "summary-sessions")
    page = client.get(url, params={**q, "mode": "active"}, headers=therapist_headers)
    assert page.status_code == 200, page.text
    # the assessment sessions ran in active mode with the robot transparent: not active training
    assert "robotic assessment" not in section(page.text, "summary-sessions")
    assert "Only the sessions in active training" in text_of(page.text)
    results = section(page.text, "summary-assessments")
    assert "whatever the mode" in results and "ROM · shoulder abduction" in results
    zh = client.get(
        url, params={**q, "mode": "passive", "device": "motor3", "lang": "zh-CN"}, headers=therapist_headers
    )
    assert "仅含被动训练在 motor3 上的训练" in text_of(zh.text)


def test_progress_leaves_the_assessment_sessions_out(client, therapist_headers, assessed):
    """The training curves of the progress tab: an assessment session is not a training point."""
    r = client.get(f"/api/v1/patients/{assessed['pid']}/progress", headers=therapist_headers)
    assert r.status_code == 200, r.text
    assert r.json()["items"] == []
    listed = client.get(f"/api/v1/patients/{assessed['pid']}/sessions", headers=therapist_headers)
    assert listed.json()["total"] == 7  # they are still the patient's sessions


@pytest.mark.parametrize("lang", ["en", "zh-CN"])
def test_an_assessment_sessions_report_says_its_protocol_and_result(
    client, therapist_headers, assessed, lang
):
    sid = assessed["ids"]["reaching"][0]  # 1 May: after the April one, before 15 May
    r = client.get(
        f"/api/v1/sessions/{sid}/report", params={"lang": lang, "tz": "UTC"}, headers=therapist_headers
    )
    assert r.status_code == 200, r.text
    head = summary_of(r.text)
    result = text_of(r.text.split("data-testid='assessment-result'", 1)[1].split("</table>", 1)[0])
    if lang == "en":
        assert (
            head.startswith(" Print / save as PDF Assessment report · Session") or "Assessment report" in head
        )
        assert "Training session report" not in r.text
        assert "Protocol Centre-out reaching to 8 targets" in head
        assert "Mode assessment (active, robot transparent: no assistance)" in head
        assert "active training" not in head and "Key outcomes" not in head
        assert "Reaction time 0.420 s (IQR 0.378 s – 0.462 s)" in head
        assert "24 trials, 22 targets reached" in head
        # over time: the April one and this one, not the later one
        assert "20 Apr 2024" in head and "1 May 2024" in head and "15 May 2024" not in head
        assert "Change, first → latest −0.050 (better)" in head  # reaction time 0.47 -> 0.42 s
        assert "Healthy-adult reference ranges: none shown" in head
    else:
        assert "评估报告" in head and "训练报告" not in head
        assert "评估项目 中心向外 8 目标够取" in head and "评估（主动，机器人透明：无辅助）" in head
        assert "主要疗效指标" not in head and "反应时间 0.420 s" in head
    assert "0.420 s" in result and ("SPARC" in result)


def test_a_rom_sessions_report_lists_each_joint(client, therapist_headers, assessed):
    sid = assessed["ids"]["rom"][1]
    r = client.get(f"/api/v1/sessions/{sid}/report", params={"tz": "UTC"}, headers=therapist_headers)
    head = summary_of(r.text)
    assert "Protocol Active range of motion (ROM)" in head
    assert "ROM · shoulder abduction 80°" in head and "ROM · elbow flexion 90°" in head
    assert "Change, first → latest +20 (better)" in head  # 1 May -> 15 May


def test_a_training_sessions_report_is_unchanged():
    page = summary_of(
        report.render_session_report(
            patient={"name": "P"},
            therapist={"full_name": "T"},
            session={"id": 5, "state": "stopped", "mode": "active", "config": {}},
            metrics={"sparc": -1.8},
        )
    )
    assert "Training session report" in page and "Key outcomes" in page and "Assessment" not in page


def test_an_assessment_without_a_stored_result_says_so():
    page = summary_of(
        report.render_session_report(
            patient={"name": "P"},
            therapist={"full_name": "T"},
            session={"id": 5, "state": "faulted", "config": {"assessment": {"protocol": "workspace"}}},
            lang="en",
        )
    )
    assert "Assessment report" in page and "Protocol Reachable workspace" in page
    assert "No stored result: the session ended before the protocol gave one." in page


def observations(bundle):
    return [e["resource"] for e in bundle["entry"] if e["resource"]["resourceType"] == "Observation"]


def test_patient_fhir_carries_each_assessment(client, therapist_headers, assessed):
    r = client.get(f"/api/v1/patients/{assessed['pid']}/fhir", headers=therapist_headers)
    assert r.status_code == 200, r.text
    b = r.json()
    parsed = fhir.validate_bundle(b)
    urls = {e["fullUrl"]: e["resource"] for e in b["entry"]}
    assert len(urls) == len(b["entry"])  # each resource once
    kinds = [e.resource.__class__.__name__ for e in parsed.entry]
    assert kinds.count("Observation") == 7 and kinds.count("Procedure") == 7 and kinds.count("Device") == 1
    obs = [o for o in observations(b) if o["id"].startswith("assessment-")]
    by_protocol: dict[str, list[dict]] = {}
    for o in obs:
        by_protocol.setdefault(o["code"]["coding"][0]["code"], []).append(o)
    assert sorted(by_protocol) == ["reaching-panel", "rom-panel", "workspace-panel"]
    for o in obs:
        assert o["code"]["coding"][0]["system"] == fhir.ASSESSMENT_SYSTEM
        assert o["category"][0]["coding"][0]["code"] == "exam"
        assert urls[o["subject"]["reference"]]["resourceType"] == "Patient"
        assert urls[o["device"]["reference"]]["resourceType"] == "Device"
        proc = urls[o["partOf"][0]["reference"]]
        assert proc["resourceType"] == "Procedure" and proc["status"] == "completed"
        assert proc["performedPeriod"]["start"] == o["effectiveDateTime"]
        assert urls[o["performer"][0]["reference"]]["resourceType"] == "Practitioner"
        assert all(c["valueQuantity"]["system"] == fhir.UCUM for c in o["component"])
        assert not any("referenceRange" in c for c in o["component"])  # no cited norms
    # the session's Procedure has the fullUrl of the session's own bundle
    sid = assessed["ids"]["rom"][0]
    assert fhir._urn("session", sid) in urls
    rom = {
        c["code"]["coding"][0]["code"]: c["valueQuantity"] for c in by_protocol["rom-panel"][0]["component"]
    }
    assert rom["rom.shoulder_abduction"] == {"value": 60.0, "unit": "deg", "system": fhir.UCUM, "code": "deg"}
    ws = {
        c["code"]["coding"][0]["code"]: c["valueQuantity"]
        for c in by_protocol["workspace-panel"][1]["component"]
    }
    assert ws["workspace.area"]["value"] == pytest.approx(0.08) and ws["workspace.area"]["code"] == "m2"
    assert ws["workspace.volume"]["value"] == pytest.approx(0.016) and ws["workspace.volume"]["code"] == "m3"
    reach = by_protocol["reaching-panel"]
    assert [o["effectiveDateTime"] for o in reach] == [
        "2024-04-20T09:00:00Z",
        "2024-05-01T09:00:00Z",
        "2024-05-15T09:00:00Z",
    ]
    comps = {c["code"]["coding"][0]["code"]: c["valueQuantity"] for c in reach[1]["component"]}
    assert {k: (v["value"], v["code"]) for k, v in comps.items()} == {
        "reaching.reaction-time": (pytest.approx(0.42), "s"),
        "reaching.movement-time": (pytest.approx(1.6), "s"),
        "reaching.path-length-ratio": (pytest.approx(1.45), "1"),
        "reaching.peak-speed": (pytest.approx(0.21), "m/s"),
        "reaching.initial-direction-error": (pytest.approx(18.0), "deg"),
        "reaching.sparc": (pytest.approx(-2.4), "1"),
        "reaching.trials": (24, "{count}"),
        "reaching.targets-reached": (22, "{count}"),
    }
    assert any("did not run to its end" in n["text"] for n in reach[2]["note"])


def test_a_figure_not_measured_is_absent_and_no_band_is_invented():
    assert assessments.REFERENCE_BANDS == {}
    row = {
        "id": 4,
        "session_id": 9,
        "protocol": "workspace",
        "device": "pam3",
        "completed": False,
        "assessed_at": dt.datetime(2024, 5, 1, 9, 0, tzinfo=UTC),
        "results": {"area_m2": 0.05, "volume_m3": None},
    }
    b = fhir.patient_scales_bundle({"id": 1, "record_number": "R1", "name": "P"}, [], {}, [row])
    fhir.validate_bundle(b)
    (o,) = observations(b)
    area, volume = o["component"]
    assert area["valueQuantity"]["value"] == 0.05
    assert (
        "valueQuantity" not in volume and volume["dataAbsentReason"]["coding"][0]["code"] == "not-applicable"
    )
    assert "performer" not in o


def test_an_assessment_sessions_fhir_bundle_is_an_assessment(client, therapist_headers, assessed):
    sid = assessed["ids"]["workspace"][1]
    r = client.get(f"/api/v1/sessions/{sid}/fhir", headers=therapist_headers)
    assert r.status_code == 200, r.text
    b = r.json()
    fhir.validate_bundle(b)
    urls = {e["fullUrl"]: e["resource"] for e in b["entry"]}
    proc = urls[fhir._urn("session", sid)]
    assert proc["code"]["coding"] == [
        {
            "system": fhir.ASSESSMENT_SYSTEM,
            "code": "workspace-assessment",
            "display": "Robotic assessment: Reachable workspace",
        }
    ]
    assert "training" not in proc["code"]["text"]
    (obs,) = [o for o in observations(b) if o["id"].startswith("assessment-")]
    assert obs["partOf"] == [{"reference": fhir._urn("session", sid)}]
    assert urls[obs["device"]["reference"]]["resourceType"] == "Device"
    assert obs["effectiveDateTime"] == "2024-05-15T09:00:00Z"
    panel = next(o for o in observations(b) if o["id"].endswith("-panel"))
    assert panel["hasMember"][0]["reference"] == fhir._urn("assessment", obs["identifier"][0]["value"])
    # no training outcome beside it (a training path's tracking, the game's balls, a second "path length ratio"
    # measured another way): its duration and its dose only
    ids = {o["id"] for o in observations(b)}
    assert ids == {f"{sid}-panel", obs["id"], f"{sid}-duration-s", f"{sid}-exercise-duration", f"{sid}-dose"}
    assert {m["reference"] for m in panel["hasMember"]} == {
        e["fullUrl"]
        for e in b["entry"]
        if e["resource"]["resourceType"] == "Observation" and e["resource"]["id"] != panel["id"]
    }
    # the patient bundle names the same session and the same result alike
    pb = client.get(f"/api/v1/patients/{assessed['pid']}/fhir", headers=therapist_headers).json()
    same = {e["fullUrl"]: e["resource"] for e in pb["entry"]}
    assert same[fhir._urn("assessment", obs["identifier"][0]["value"])]["component"] == obs["component"]
    assert same[fhir._urn("session", sid)]["id"] == proc["id"]


def test_patient_fhir_stores_a_result_the_end_hook_left(
    client, app, therapist, therapist_headers, make_patient
):
    pid = make_patient(therapist_headers, name="Li Wei")["id"]
    sid, none = store_assessment_session(
        app.state.sessionmaker,
        pid,
        therapist.id,
        "rom",
        dt.datetime(2024, 6, 1, 9, 0, tzinfo=UTC),
        stored=False,
    )
    assert none is None
    b = client.get(f"/api/v1/patients/{pid}/fhir", headers=therapist_headers).json()
    fhir.validate_bundle(b)
    (obs,) = [o for o in observations(b) if o["id"].startswith("assessment-")]
    assert obs["code"]["coding"][0]["code"] == "rom-panel"
    assert obs["partOf"] == [{"reference": fhir._urn("session", sid)}]
    assert [c["valueQuantity"]["value"] for c in obs["component"]] == [60.0, 70.0, 80.0]


@pytest.mark.browser
@pytest.mark.parametrize("db_kind", ["sqlite"], indirect=True)
def test_the_assessment_tables_print_on_a4_in_both_languages(client, therapist_headers, assessed):
    """The widest table (reaching: date, session and six figures) fits the A4 page: its last column, SPARC,
    and the change row's last cell are in the printed text."""
    pypdf = pytest.importorskip("pypdf")
    import io

    from .test_report_pdf import print_pdf

    pages = []
    for lang in ("en", "zh-CN"):
        r = client.get(
            f"/api/v1/patients/{assessed['pid']}/summary",
            params={"from": "2024-05-01", "to": "2024-05-31", "tz": "UTC", "lang": lang},
            headers=therapist_headers,
        )
        assert r.status_code == 200, r.text
        pages.append(r.text)
    keep = os.environ.get("EXO_REPORT_PDF_DIR")
    for lang, pdf in zip(("en", "zh-CN"), print_pdf(pages), strict=True):
        if keep:
            (pathlib.Path(keep) / f"summary-assessments-{lang}.pdf").write_bytes(pdf)
        reader = pypdf.PdfReader(io.BytesIO(pdf))
        box = reader.pages[0].mediabox
        assert (round(float(box.width)), round(float(box.height))) == (595, 842)
        text = " ".join(" ".join(p.extract_text() for p in reader.pages).split())
        assert "SPARC" in text and "+0.90" in text, lang
        assert ("Reaction time" if lang == "en" else "反应时间") in text
    # an assessment report's per-target table (9 columns): its last column is printed
    sid = assessed["ids"]["reaching"][0]
    r = client.get(f"/api/v1/sessions/{sid}/report", params={"tz": "UTC"}, headers=therapist_headers)
    (pdf,) = print_pdf([r.text])
    if keep:
        (pathlib.Path(keep) / "assessment-report-en.pdf").write_bytes(pdf)
    text = " ".join(" ".join(p.extract_text() for p in pypdf.PdfReader(io.BytesIO(pdf)).pages).split())
    assert "Per target" in text and "−2.55" in text and "Assessment report" in text


@pytest.mark.parametrize("db_kind", ["sqlite"], indirect=True)
@pytest.mark.parametrize("lang", ["en", "zh-CN"])
def test_an_assessment_reports_appendix_has_the_detail(client, therapist_headers, assessed, lang):
    """Reaching per target, ROM per joint with the device's range, workspace reach per direction."""
    zh = lang == "zh-CN"
    texts = {}
    for protocol in ("reaching", "rom", "workspace"):
        sid = assessed["ids"][protocol][0]
        r = client.get(
            f"/api/v1/sessions/{sid}/report", params={"lang": lang, "tz": "UTC"}, headers=therapist_headers
        )
        assert r.status_code == 200, r.text
        texts[protocol] = section(r.text, "assessment-detail")
    reaching, rom, workspace = texts["reaching"], texts["rom"], texts["workspace"]
    assert ("各目标" if zh else "Per target (medians over its repetitions)") in reaching
    assert "0 0 3 / 3 0.400 1.50 1.40 200 15.0 −2.20" in reaching  # target 0 at 0°
    assert "7 315 2 / 3 0.470 1.85 1.47 270 22.0 −2.55" in reaching
    assert ("肩外展 10 70 60 −10 – 120 46%" if zh else "shoulder abduction 10 70 60 −10 – 120 46%") in rom
    assert "0° 150" in workspace and "up 100" in workspace
    assert ("占设备体积 15%" if zh else "Share of the device's volume 15%") in workspace


def test_the_summary_lists_an_assessment_session_as_an_assessment(client, therapist_headers, assessed):
    r = client.get(
        f"/api/v1/patients/{assessed['pid']}/summary",
        params={"from": "2024-05-01", "to": "2024-05-31", "tz": "UTC"},
        headers=therapist_headers,
    )
    sessions = section(r.text, "summary-sessions")
    assert "robotic assessment: Reachable workspace" in sessions and "active training" not in sessions
    overview = section(r.text, "summary-overview")
    assert "robotic assessment" in overview and "active training" not in overview
    # the training outcomes over time leave the assessment sessions out (here: no training at all)
    trends = text_of(r.text.split("summary-scales")[0].rsplit("<h2>", 1)[1])
    assert "Path RMSE" not in trends and "SPARC" not in trends

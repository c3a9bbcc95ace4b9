"""The session report prints to a clean A4 PDF in Chromium (the browser's own print path)."""
import io

import pytest

from .fixtures import store_session

CHROMIUM_ARGS = ["--no-sandbox", "--disable-gpu", "--disable-background-networking",
                 "--disable-component-update", "--disable-sync"]


@pytest.mark.browser
@pytest.mark.parametrize("db_kind", ["sqlite"], indirect=True)
def test_report_prints_to_pdf(client, app, therapist, therapist_headers, make_patient):
    pypdf = pytest.importorskip("pypdf")
    from playwright.sync_api import sync_playwright

    patient = make_patient(therapist_headers, name="Zofia Wróblewska-Ng", diagnosis="Ischaemic stroke, left MCA")
    sid = store_session(app.state.sessionmaker, patient["id"], therapist.id)
    r = client.get(f"/api/v1/sessions/{sid}/report", headers=therapist_headers)
    assert r.status_code == 200

    with sync_playwright() as p:
        browser = p.chromium.launch(executable_path="/usr/bin/chromium", args=CHROMIUM_ARGS)
        try:
            page = browser.new_page()
            page.set_content(r.text, wait_until="load")
            pdf = page.pdf(prefer_css_page_size=True, print_background=True)
        finally:
            browser.close()

    assert pdf.startswith(b"%PDF")
    reader = pypdf.PdfReader(io.BytesIO(pdf))
    assert 2 <= len(reader.pages) <= 8
    box = reader.pages[0].mediabox
    assert (round(float(box.width)), round(float(box.height))) == (595, 842)     # A4 from @page
    text = " ".join(page.extract_text() for page in reader.pages)
    assert "Zofia Wróblewska-Ng" in text and "Ischaemic stroke" in text
    assert "SPARC" in text and "Joint tracking" in text
    assert "Print / save as PDF" not in text                                      # screen-only button hidden

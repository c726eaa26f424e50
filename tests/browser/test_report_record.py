"""The record from the patient page: the device entered, the FHIR bundle exported by its button
next to the report's, and the session notes on the Sessions page."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from tests.browser.conftest import sign_in

pytestmark = pytest.mark.browser


def test_the_device_is_saved_and_the_fhir_button_downloads_the_bundle(page, server):
    sign_in(page, server, then="#/patients/1")
    p = page.page
    # the demo's sessions were uploaded with a note: the Sessions page shows it
    p.wait_for_selector("[data-testid=sessions-table]")
    assert "simulated" in p.locator("[data-testid=session-notes]").first.inner_text()
    # a serial the server refuses: its words, under the form; nothing saved
    form = p.locator("[data-testid=device-form]")
    page.expect(422, "/api/v1/patients/1")
    form.locator("select[name=device_side]").select_option("left")
    form.locator("input[name=device_serial]").fill("MP2_0042")
    form.locator("button[type=submit]").click()
    errors = p.locator("[data-testid=device-errors]")
    errors.locator(".error-item").wait_for()
    assert "device_serial" in errors.inner_text() and "U+005F LOW LINE" in errors.inner_text()
    form.locator("input[name=device_serial]").fill("MP2-0042")
    form.locator("button[type=submit]").click()
    p.wait_for_function("() => !document.querySelector('[data-testid=device-errors] .error-item')")
    p.locator(".toast", has_text="Device saved.").wait_for()
    # the button sits beside the report's and downloads the bundle
    bar = p.locator(".report-bar")
    button = bar.locator("[data-testid=fhir-link]")
    assert button.inner_text() == "Export FHIR"
    assert bar.locator("[data-testid=report-link]").count() == 1
    # the bundle is assembled in the request (both tasks' assessments): allow it the time
    with p.expect_download(timeout=90_000) as got:
        button.click()
    download = got.value
    assert download.suggested_filename == "exotune-fhir-DEMO-001.json"
    bundle = json.loads(Path(download.path()).read_text(encoding="utf-8"))
    assert (bundle["resourceType"], bundle["type"]) == ("Bundle", "collection")
    kinds = [e["resource"]["resourceType"] for e in bundle["entry"]]
    assert kinds.count("Patient") == 1 and kinds.count("DeviceRequest") == 2
    (patient,) = [
        e["resource"] for e in bundle["entry"] if e["resource"]["resourceType"] == "Patient"
    ]
    assert patient["identifier"][0]["value"] == "DEMO-001"
    (myopro,) = [
        e["resource"]
        for e in bundle["entry"]
        if e["resource"]["resourceType"] == "Device"
        and e["resource"]["deviceName"][0]["name"] == "MyoPro 2"
    ]
    assert myopro["serialNumber"] == "MP2-0042"
    assert myopro["property"][0]["valueCode"][0]["text"] == "left"
    (who,) = [
        e["resource"] for e in bundle["entry"] if e["resource"]["resourceType"] == "Practitioner"
    ]
    assert who["name"] == [{"text": "admin"}]


def test_notes_typed_with_an_upload_are_on_the_sessions_page_and_in_the_report(page, server):
    from tests.browser.data import good_csv

    sign_in(page, server, then="#/patients")
    p = page.page
    token = p.evaluate("() => sessionStorage.getItem('exotune.csrf')")
    r = p.request.post(
        f"{server.base}/api/v1/patients",
        data={"code": "P-NOTES-01"},
        headers={"X-CSRF-Token": token},
    )
    assert r.status == 201, r.text()
    pid = r.json()["id"]
    p.goto(f"{server.base}/#/patients/{pid}")
    p.wait_for_selector("form.upload")
    p.set_input_files(
        "input[type=file]",
        files=[{"name": "notes.csv", "mimeType": "text/csv", "buffer": good_csv(episodes=1)}],
    )
    p.fill("form.upload input[name=task]", "vertical")
    p.fill("form.upload textarea[name=notes]", "Cuff refitted before the second run")
    p.click("form.upload button[type=submit]")
    p.wait_for_selector(".upload-item.is-ok")
    cell = p.locator("[data-testid=sessions-table] [data-testid=session-notes]")
    cell.first.wait_for()
    assert cell.count() == 1 and cell.first.inner_text() == "Cuff refitted before the second run"
    html = p.request.get(f"{server.base}/api/v1/patients/{pid}/report?format=html", timeout=90_000)
    assert "Cuff refitted before the second run" in html.text()

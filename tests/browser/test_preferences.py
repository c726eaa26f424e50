"""The "Which felt better?" control on the "Next to record" card: after two recorded pairs
the clinician records the patient's preference (A, B or about the same, with a note), it is
stored, and the card refreshes with it counted."""

from __future__ import annotations

import pytest

from backend.ingest.writers import to_canonical_csv
from models.simulator import simulate_episodes
from tests.browser.conftest import sign_in

pytestmark = pytest.mark.browser

TASK = "vertical"
PAIRS = [(20.0, 20.0), (35.0, 35.0), (50.0, 20.0)]
SLOW = 120_000  # ms: proposals fit a surrogate on a shared machine


def card_ready(p):
    return p.wait_for_selector(
        '[data-testid=next-card][data-state="propose"], [data-testid=next-card][data-state="stop"]',
        timeout=SLOW,
    )


def test_the_card_records_which_pair_felt_better(page, server):
    w, p = page, page.page
    sign_in(w, server)
    p.wait_for_selector("[data-testid=patients-table]")
    p.fill("input[name=code]", "P-PREF-01")
    p.click("text=Create patient")
    p.wait_for_selector("[data-testid=patient-code]")
    patient_id = int(p.url.rsplit("/", 1)[1])

    # one pair recorded: nothing to compare yet
    w.expect(404, f"/api/v1/patients/{patient_id}/summary")
    w.expect(404, f"/api/v1/patients/{patient_id}/outcomes")
    eps = simulate_episodes(TASK, PAIRS, episodes_per_pair=2, duration_s=20.0, seed=7)
    p.set_input_files(
        "input[type=file]",
        files=[{"name": "fit.csv", "mimeType": "text/csv", "buffer": to_canonical_csv(eps)}],
    )
    p.fill("input[name=task]", TASK)
    p.click("form.upload button[type=submit]")
    p.wait_for_selector('.upload-item.is-ok[data-file="fit.csv"]')
    p.click(f"nav.tabs >> text=Evidence: {TASK}")
    card_ready(p)

    control = p.wait_for_selector(
        "[data-testid=preference] >> text=Which felt better?", timeout=SLOW
    )
    assert control is not None
    assert "0 preferences recorded" in p.text_content("[data-testid=preference-count]")
    options = p.eval_on_selector_all(
        "[data-testid=preference] select[name=pref-a] option", "els => els.map(e => e.value)"
    )
    assert sorted(options) == sorted(f"{b:g}/{t:g}" for b, t in PAIRS)
    # the same pair twice is refused in the form, nothing is sent
    p.select_option("[data-testid=preference] select[name=pref-a]", "20/20")
    p.select_option("[data-testid=preference] select[name=pref-b]", "20/20")
    p.click("[data-testid=preference] button[data-choice=a]")
    assert p.evaluate(
        "() => document.querySelector('[data-testid=preference] select[name=pref-b]').validity.customError"
    )

    p.select_option("[data-testid=preference] select[name=pref-b]", "35/35")
    p.fill("[data-testid=preference] input[name=pref-note]", "lighter to lift")
    p.click("[data-testid=preference] button[data-choice=b]")  # B felt better
    p.wait_for_selector(
        "text=Saved: biceps 35 / triceps 35 felt better than biceps 20 / triceps 20."
    )
    card_ready(p)
    p.wait_for_selector(
        "[data-testid=preference-count] >> text=1 preference recorded for this task", timeout=SLOW
    )
    stored = p.evaluate(
        f"() => fetch('/api/v1/patients/{patient_id}/preferences?task={TASK}', "
        "{credentials: 'same-origin'}).then(r => r.json())"
    )
    assert stored["total"] == 1
    (item,) = stored["items"]
    assert item["better"] == [35.0, 35.0] and item["worse"] == [20.0, 20.0]
    assert item["same"] is False and item["note"] == "lighter to lift"

    # "about the same"
    p.select_option("[data-testid=preference] select[name=pref-a]", "50/20")
    p.select_option("[data-testid=preference] select[name=pref-b]", "20/20")
    p.click("[data-testid=preference] button[data-choice=same]")
    p.wait_for_selector("text=felt about the same.")
    p.wait_for_selector(
        "[data-testid=preference-count] >> text=2 preferences recorded for this task", timeout=SLOW
    )
    w.shot("preference-on-the-card")

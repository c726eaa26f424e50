"""Training health in the dashboard (issues 24 and 26): a run that diverges ends failed, and
the training page says so in red, with the reason in words; no model is shown as current."""

from __future__ import annotations

import pytest

from tests.backend.training.test_limits import DIVERGING
from tests.browser.conftest import new_patient_with_file, sign_in

pytestmark = pytest.mark.browser


def _session_file() -> bytes:
    """The data of tests/backend/training/test_limits.py's diverging run: two pairs, three
    short episodes each."""
    from backend.ingest.writers import to_canonical_csv
    from models.simulator import simulate_episodes

    eps = simulate_episodes(
        ["vertical"], [(20, 25), (30, 35)], episodes_per_pair=3, duration_s=6.0, seed=0
    )
    return to_canonical_csv(eps)


def test_a_diverged_run_is_shown_failed_in_red_with_its_reason(page, server):
    w, p = page, page.page
    sign_in(w, server, then="#/patients")
    pid = new_patient_with_file(w, server, "P-HEALTH-01", "health.csv", _session_file(), "vertical")
    # settings the form does not offer (a learning rate of 1): through the API, as this tab
    started = p.evaluate(
        """async ([pid, config]) => {
          const r = await fetch(`/api/v1/patients/${pid}/models`, { method: 'POST',
            headers: { 'Content-Type': 'application/json',
                       'X-CSRF-Token': sessionStorage.getItem('exotune.csrf') },
            body: JSON.stringify({ scope: 'vertical', config }) });
          return [r.status, await r.json()]; }""",
        [pid, DIVERGING],
    )
    assert started[0] == 202, started
    job_id = started[1]["jobs"][0]["id"]
    p.goto(f"{server.base}/#/patients/{pid}/models")
    job = p.wait_for_selector(f'[data-job="{job_id}"][data-status="failed"]', timeout=300_000)
    assert job.query_selector(".badge").text_content() == "Failed"
    banner = job.query_selector(".banner-error[role=alert]")
    text = banner.text_content()
    assert "Training failed" in text and "training diverged: the loss rose from " in text
    # in red: the badge's text and the banner's ground
    red = p.evaluate(
        """(el) => { const parse = (c) => c.match(/\\d+/g).map(Number);
          const [r, g, b] = parse(getComputedStyle(el.querySelector('.badge')).color);
          const [R, G, B] = parse(getComputedStyle(el.querySelector('.banner-error')).backgroundColor);
          return r > 2 * g && r > 2 * b && R > G && R > B; }""",
        job,
    )
    assert red, "the failed run is shown in red"
    w.shot("training-failed")
    # nothing is shown as the current model
    p.goto(f"{server.base}/#/patients/{pid}/recommendations")
    card = p.wait_for_selector('[data-testid=recommendation][data-task="vertical"]')
    assert "No model trained yet" in card.text_content()
    assert card.query_selector("[data-testid=dynamic-verdict]") is None

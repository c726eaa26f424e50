"""The guard's verdict on changing thresholds during the task, in the dashboard (issue 26,
docs/adr/0027): a model trained in the test on a simulated patient whose tone rises during
the task; the "Next to record" card says the verdict in one sentence, and the policy view
says it first, opens on the episode where the change would differ most and draws the held
pair beside the change's thresholds."""

from __future__ import annotations

import re

import pytest

from tests.browser.conftest import new_patient_with_file, sign_in, start_training

pytestmark = [pytest.mark.browser, pytest.mark.slow]

BLOCK = [(b, t) for b in (20.0, 25.0, 30.0) for t in (20.0, 25.0, 30.0)]


def _session_file() -> bytes:
    from backend.ingest.writers import to_canonical_csv
    from models.simulator import simulate_episodes

    eps = simulate_episodes(
        "horizontal", BLOCK, profile="rising-spasticity", episodes_per_pair=10, seed=3
    )
    return to_canonical_csv(eps)


def _said_interval(text: str, before: str, expected: dict, tol: float) -> None:
    """``text`` says ``before`` then "M (95%: L–H", matching ``expected``'s mean and
    interval within ``tol``, with its lower end above 0."""
    m = re.search(before + r" (-?[\d.]+) \(95%: (-?[\d.]+)–(-?[\d.]+)", text)
    assert m, text
    got = [float(x) for x in m.groups()]
    assert got == pytest.approx(
        [expected["mean"], expected["ci_low"], expected["ci_high"]], abs=tol
    )
    assert got[1] > 0


def test_the_card_and_the_policy_view_say_the_trained_models_verdict(page, server):
    w, p = page, page.page
    sign_in(w, server, then="#/patients")
    pid = new_patient_with_file(w, server, "P-DYN-01", "rising.csv", _session_file(), "horizontal")

    # no model yet: the card has no verdict
    p.goto(f"{server.base}/#/patients/{pid}/task/horizontal")
    p.wait_for_selector(
        '[data-testid=next-card][data-state]:not([data-state="loading"])', timeout=120_000
    )
    assert p.query_selector("[data-testid=dynamic-verdict]") is None

    # train the task's model (small, fast settings)
    p.goto(f"{server.base}/#/patients/{pid}/models")
    job_id = start_training(p, "horizontal", max_steps=800)
    p.wait_for_selector(f'[data-job="{job_id}"][data-status="succeeded"]', timeout=300_000)

    rec = p.evaluate(
        f"""() => fetch('/api/v1/patients/{pid}/recommendations?task=horizontal')
          .then(r => r.json())"""
    )
    [item] = rec["items"]
    dyn = item["dynamic"]
    # ten episodes a pair of a patient built to need a change, a recording on which the
    # objective backs it too (seed 3; tests/models/test_guard.py, ADR 0029)
    assert dyn is not None and dyn["schedule"] and dyn["offered"] is True, dyn
    b, t = dyn["held_pair"]
    held = f"biceps {b:g} / triceps {t:g}"

    # the card: the verdict in one sentence, under the best pair
    p.goto(f"{server.base}/#/patients/{pid}/task/horizontal")
    verdict = p.wait_for_selector(
        "[data-testid=next-card] [data-testid=dynamic-verdict]", timeout=120_000
    )
    text = verdict.text_content()
    assert verdict.get_attribute("data-offered") == str(dyn["offered"]).lower()
    if dyn["offered"]:
        _said_interval(
            text,
            rf"Changing thresholds during the task is expected to do better than holding {held} by",
            dyn["gain"],
            6e-4,
        )
        # and the card's own score backs it (ADR 0029), said in the same sentence
        _said_interval(
            text, "the score the pairs are ranked by rises by", dyn["objective_gain"], 6e-3
        )
    else:
        assert (
            f"Holding {held} is as good as or better than changing thresholds during the task"
            in text
        )
    w.shot("card-verdict")
    sentence = text.replace("See it over an episode", "").strip()

    # the recommendations view: the same sentence on the task's card
    p.goto(f"{server.base}/#/patients/{pid}/recommendations")
    rec_verdict = p.wait_for_selector(
        '[data-testid=recommendation][data-task="horizontal"] [data-testid=dynamic-verdict]'
    )
    assert rec_verdict.text_content().strip() == sentence
    p.goto(f"{server.base}/#/patients/{pid}/task/horizontal")
    verdict = p.wait_for_selector(
        "[data-testid=next-card] [data-testid=dynamic-verdict]", timeout=120_000
    )

    # the policy view: the verdict first, on the episode where the change differs most
    verdict.query_selector("a").click()
    p.wait_for_selector('[data-testid=policy-plot][data-state="drawn"]', timeout=120_000)
    first = p.evaluate(
        """() => { const sec = document.querySelector('[data-testid=policy-verdict]').closest('section');
          const v = sec.querySelector('[data-testid=policy-verdict]'), plot = sec.querySelector('[data-testid=policy-plot]');
          return !!(v.compareDocumentPosition(plot) & Node.DOCUMENT_POSITION_FOLLOWING)
            && v.textContent.length > 0; }"""
    )
    assert first, "the verdict comes before the chart"
    words = p.text_content("[data-testid=policy-verdict]")
    assert ("Offered: " if dyn["offered"] else "Not offered: ") in words and held in words
    if dyn["episode_most_different"] is not None:
        assert p.input_value("select[name=episode]") == str(dyn["episode_most_different"])
        assert p.get_attribute("[data-testid=policy-plot]", "data-episode") == str(
            dyn["episode_most_different"]
        )
    lines = p.evaluate(
        """() => Object.fromEntries(document.querySelector('[data-testid=policy-plot]').data
          .filter(t => t.meta && t.meta.line).map(t => [t.meta.line, t.y]))"""
    )
    assert set(lines["Held biceps threshold"]) == {b} and set(lines["Held triceps threshold"]) == {
        t
    }
    change_b = lines["Changing: biceps threshold"]
    change_t = lines["Changing: triceps threshold"]
    start, end = dyn["schedule"][0]["pair"], dyn["schedule"][-1]["pair"]
    assert (change_b[0], change_t[0]) == tuple(start) and (change_b[-1], change_t[-1]) == tuple(end)
    assert "Model's policy (research): biceps" in lines
    w.shot("policy-verdict", docs="policy-verdict")

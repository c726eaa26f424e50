"""The fitting path a clinician walks: a new patient, no data, "Next to record" round by round,
the simulator standing in for the patient, until a recommendation appears."""

from __future__ import annotations

import re

import pytest

from backend.ingest.writers import to_canonical_csv
from models.simulator import simulate_episodes
from tests.browser.conftest import sign_in

pytestmark = pytest.mark.browser

TASK = "vertical"
ROUNDS = 4
PER_PAIR = 2  # episodes recorded at each proposed pair
SLOW = 120_000  # ms: proposals fit a surrogate on a shared machine


def proposed(p) -> list[tuple[int, int]]:
    return [
        (int(li.get_attribute("data-b")), int(li.get_attribute("data-t")))
        for li in p.query_selector_all("[data-testid=proposed-pairs] li")
    ]


def card_ready(p):
    return p.wait_for_selector(
        '[data-testid=next-card][data-state="propose"], [data-testid=next-card][data-state="stop"]',
        timeout=SLOW,
    )


def test_fitting_round_by_round_ends_with_a_recommendation(page, server):
    w, p = page, page.page
    p.context.grant_permissions(["clipboard-read", "clipboard-write"], origin=server.base)
    sign_in(w, server)
    p.wait_for_selector("[data-testid=patients-table]")
    p.fill("input[name=code]", "P-NEXT-01")
    p.click("text=Create patient")
    p.wait_for_selector("[data-testid=patient-code]")
    patient_id = int(p.url.rsplit("/", 1)[1])

    # no data yet: "Start fitting a task" asks for the label and opens its fitting view; its
    # evidence, one click away, has no summary yet: a 404 it shows as "no episodes"
    w.expect(404, f"/api/v1/patients/{patient_id}/summary")
    w.expect(404, f"/api/v1/patients/{patient_id}/outcomes")
    p.fill("[data-testid=start-fitting] input[name=fit-task]", TASK)
    p.click("[data-testid=start-fitting] button[type=submit]")
    card_ready(p)
    assert p.url.endswith(f"#/patients/{patient_id}/fitting/{TASK}")
    p.click("[data-testid=evidence-link]")
    card = card_ready(p)
    assert p.url.endswith(f"#/patients/{patient_id}/task/{TASK}")
    assert card.get_attribute("data-episodes") == "0"
    assert "No episodes of this task yet" in p.text_content("[data-testid=progress-line]")
    assert p.query_selector("[data-testid=best-so-far]") is None
    assert "No episodes of task vertical yet" in p.text_content("[data-testid=heatmap-plot]")
    first = proposed(p)
    assert len(first) == 4 and len(set(first)) == 4
    assert all(10 <= b <= 65 and 10 <= t <= 65 for b, t in first)
    assert "space-filling start" in p.text_content("[data-testid=proposed-pairs]")

    # the copy button: the clipboard holds one line per pair, in order
    p.click("[data-testid=copy-pairs]")
    p.wait_for_selector("text=The pairs are copied")
    copied = p.evaluate("() => navigator.clipboard.readText()")
    assert copied.splitlines()[1:] == [
        f"{i}. biceps {b} / triceps {t}" for i, (b, t) in enumerate(first, 1)
    ]
    # without a clipboard: the same text, selected in a box to copy by hand
    p.evaluate("() => { navigator.clipboard.writeText = () => Promise.reject(new Error('no')); }")
    p.click("[data-testid=copy-pairs]")
    box = p.wait_for_selector("[data-testid=copy-fallback]")
    assert box.input_value() == copied

    recorded = 0
    answer_pairs = first
    for rnd in range(ROUNDS):
        # record the proposed pairs (the simulator is the patient) and upload the file
        eps = simulate_episodes(
            TASK, answer_pairs, episodes_per_pair=PER_PAIR, duration_s=20.0, seed=100 + rnd
        )
        # the card's link opens the task's fitting view, whose drop zone stores on the task
        p.click("[data-testid=next-card] >> text=Upload the recorded sessions")
        p.wait_for_selector("[data-testid=fitting-upload] [data-testid=dropzone]")
        p.set_input_files(
            "input[type=file]",
            files=[
                {
                    "name": f"round-{rnd + 1}.csv",
                    "mimeType": "text/csv",
                    "buffer": to_canonical_csv(eps),
                }
            ],
        )
        ok = p.wait_for_selector(f'.upload-item.is-ok[data-file="round-{rnd + 1}.csv"]')
        assert f"{len(eps)} new episodes" in ok.text_content()
        recorded += len(eps)

        # back to the card: it counts the episodes and proposes the next round
        p.click(f"nav.tabs >> text=Evidence: {TASK}")
        card = card_ready(p)
        assert card.get_attribute("data-episodes") == str(recorded)
        progress = p.text_content("[data-testid=progress-line]")
        assert re.search(rf"\b{recorded} episodes recorded", progress), progress
        assert "score units" not in progress and "qLogNEI" not in progress  # no jargon
        best = p.wait_for_selector("[data-testid=best-so-far]")
        assert re.search(r"95% interval -?[\d.]+ to -?[\d.]+", best.text_content())
        # what stopping costs is said once, in the stop message, not again in the progress
        stop_message = p.text_content("[data-testid=stop-message]")
        if card.get_attribute("data-state") == "propose":
            assert re.search(
                r"could still gain \d+% of the difference|twice .* before setting it|once more .* before setting it",
                stop_message,
            ), stop_message
        else:
            assert re.search(
                r"You can stop recording: set biceps \d+ / triceps \d+ \(\d+ episodes", stop_message
            )
        assert "could still gain" not in progress
        answer_pairs = proposed(p)
        assert answer_pairs and all(10 <= b <= 65 and 10 <= t <= 65 for b, t in answer_pairs)
        if card.get_attribute("data-state") == "stop":
            break

    best_pair = (int(best.get_attribute("data-b")), int(best.get_attribute("data-t")))
    w.shot("next-to-record", docs="next-to-record")

    # the recommendation page shows the same pair as the card's best so far
    p.click("nav.tabs >> text=Recommendations")
    rec = p.wait_for_selector(f'[data-testid=recommendation][data-task="{TASK}"]', timeout=SLOW)
    text = rec.query_selector("[data-testid=recommended-pair]").text_content()
    assert re.fullmatch(rf"\s*Biceps\s*{best_pair[0]}\s*Triceps\s*{best_pair[1]}\s*", text), text

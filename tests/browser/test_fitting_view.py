"""The fitting view of one task (frontend/js/views/fitting.js): the "Next to record" card, a
drop zone that stores the files on this task, and the rounds so far (GET .../rounds).

The simulator stands in for the patient: the files of a round are what ``exotune simulate
--pairs B-T,... --episodes 2`` writes (``backend.demo.pair_files``, one file per pair;
``bench.fitting_screenshots.round_files``, which makes the docs' screenshots the same way).
"""

from __future__ import annotations

import re
import time

import pytest

from backend.demo import pair_files
from bench.fitting_screenshots import PROFILE, drop_files, proposed, round_files
from models.simulator import simulate_episodes
from tests.browser.conftest import ROUND_GAP_S, sign_in
from tests.browser.data import bad_csv

pytestmark = pytest.mark.browser

TASK = "vertical"
SLOW = 120_000  # ms: proposals and the rounds fit a surface each on a shared machine
MAX_ROUNDS = 10
STOP_RE = re.compile(
    r"You can stop recording: set biceps (\d+) / triceps (\d+) \((\d+) episodes recorded there\)"
)


def card_with(p, episodes: int):
    """The card once it answers for ``episodes`` recorded episodes."""
    return p.wait_for_selector(
        f'[data-testid=next-card][data-episodes="{episodes}"]:is([data-state="propose"], [data-state="stop"])',
        timeout=SLOW,
    )


def rounds_shown(p, n: int):
    return p.wait_for_selector(
        f'[data-testid=rounds-card][data-state="drawn"][data-rounds="{n}"]', timeout=SLOW
    )


def drop(p, files: list[dict]) -> None:
    drop_files(p, files, "[data-testid=fitting-upload] [data-testid=dropzone]")


def new_patient(w, server, code: str) -> int:
    """Sign in, create a patient on the patient list; its id (its page is open)."""
    sign_in(w, server)
    w.page.wait_for_selector("[data-testid=patients-table]")
    w.page.fill("input[name=code]", code)
    w.page.click("text=Create patient")
    w.page.wait_for_selector("[data-testid=patient-code]")
    return int(w.page.url.rsplit("/", 1)[1])


def test_a_fitting_from_zero_to_you_can_stop(page, server):
    """A fresh patient fitted round by round in its fitting view until the card says "You
    can stop recording". With the typical profile and seeds 200, 201, ... and the shipped
    objective (ADR 0025) the stop fires after the eighth round (2 episodes of 20 s per
    proposed pair, 4 pairs a round: 64 episodes; the stop line is 10%); the loop gives up
    after ``MAX_ROUNDS`` rounds, naming the last stop message."""
    p = page.page
    patient_id = new_patient(page, server, "P-FIT-01")

    # "Start fitting a task" opens the task's fitting view: the card, the drop zone, no rounds
    p.fill("[data-testid=start-fitting] input[name=fit-task]", TASK)
    p.click("[data-testid=start-fitting] button[type=submit]")
    card_with(p, 0)
    assert p.url.endswith(f"#/patients/{patient_id}/fitting/{TASK}")
    assert p.text_content("nav.tabs .tab.active") == f"Fitting: {TASK}"
    rounds_shown(p, 0)
    assert "No rounds yet" in p.text_content("[data-testid=rounds-card]")
    assert p.query_selector("[data-testid=fitting-upload] input[name=task]") is None  # this task

    recorded, last_upload, stop = 0, 0.0, None
    for rnd in range(MAX_ROUNDS + 1):
        card = card_with(p, recorded)
        if card.get_attribute("data-state") == "stop":
            stop = p.text_content("[data-testid=stop-message]")
            break
        if rnd == MAX_ROUNDS:
            pytest.fail(
                f"no stop after {MAX_ROUNDS} rounds; the card said: "
                + p.text_content("[data-testid=stop-message]")
            )
        pairs = proposed(p)
        assert len(pairs) == 4 and len(set(pairs)) == 4, pairs
        files = round_files(pairs, rnd)
        # the patient records the round: more than a round's gap after the last upload
        time.sleep(max(0.0, ROUND_GAP_S + 0.5 - (time.monotonic() - last_upload)))
        if rnd == 0:
            # the keyboard way (the file input), with a file that is not a session among them
            page.expect(422, f"/api/v1/patients/{patient_id}/sessions")
            p.set_input_files(
                "[data-testid=fitting-upload] input[type=file]",
                files=[*files, {"name": "notes.csv", "mimeType": "text/csv", "buffer": bad_csv()}],
            )
            bad = p.wait_for_selector('.upload-item.is-error[data-file="notes.csv"]', timeout=SLOW)
            errors = [
                e.text_content() for e in bad.query_selector_all("[data-testid=upload-errors] li")
            ]
            assert any("Row 4" in e and "biceps_effort" in e for e in errors), errors
        else:
            drop(p, files)
        for f in files:
            ok = p.wait_for_selector(f'.upload-item.is-ok[data-file="{f["name"]}"]', timeout=SLOW)
            assert "2 new episodes" in ok.text_content(), ok.text_content()
        last_upload = time.monotonic()
        recorded += 2 * len(pairs)

        # the card refreshes (its episodes), and the rounds list grew by this round
        card_with(p, recorded)
        rounds_shown(p, rnd + 1)
        items = p.query_selector_all("[data-testid=rounds-list] > li")
        assert [int(li.get_attribute("data-round")) for li in items] == list(range(rnd + 1, 0, -1))
        newest = items[0].query_selector("[data-testid=round-pairs]").text_content()
        assert newest.startswith("Recorded: "), newest
        shown = {tuple(int(x) for x in q.split("/")) for q in re.findall(r"\d+/\d+", newest)}
        assert shown == set(pairs), newest  # in upload order: two files go at once
        assert len(p.query_selector_all("[data-testid=round-point]")) == rnd + 1
        if rnd == 0:
            # reachable from the patient page as "Fitting: <task>"
            p.click("nav.tabs >> text=Sessions")
            p.wait_for_selector("[data-testid=sessions-table]")
            p.click(f"nav.tabs >> text=Fitting: {TASK}")
            rounds_shown(p, 1)

    m = STOP_RE.search(stop or "")
    assert m, stop
    b, t, n = (int(x) for x in m.groups())
    assert n >= 2
    best = p.query_selector("[data-testid=best-so-far]")
    assert (int(best.get_attribute("data-b")), int(best.get_attribute("data-t"))) == (b, t)
    recorded_pairs = {
        tuple(int(x) for x in pair.split("/"))
        for el in p.query_selector_all("[data-testid=round-pairs]")
        for pair in re.findall(r"\d+/\d+", el.text_content())
    }
    assert (b, t) in recorded_pairs
    # the newest round is the one to stop on; the plot's last point is below its stop line
    newest = p.query_selector("[data-testid=rounds-list] > li")
    assert newest.get_attribute("data-stop") == "yes"
    assert f"biceps {b} / triceps {t}" in newest.text_content()
    points = p.query_selector_all("[data-testid=round-point]")
    assert len(points) == rnd
    assert float(points[-1].get_attribute("data-value")) < float(
        points[0].get_attribute("data-value")
    )

    # the evidence is one click away
    p.click("[data-testid=evidence-link]")
    p.wait_for_selector('[data-testid=heatmap-plot][data-state="drawn"]', timeout=SLOW)


def test_an_unrecorded_best_is_to_confirm_and_never_a_stop(page, server):
    """One episode per pair on a 3 x 3 grid: whatever the surface's best pair is, it has
    fewer than 2 episodes, so the card says "to confirm" with the pair and never "You can
    stop"; the round says so too. At phone width (390 px) nothing overflows the page."""
    p = page.page
    patient_id = new_patient(page, server, "P-FIT-02")
    p.goto(f"{server.base}/#/patients/{patient_id}/fitting/{TASK}")
    card_with(p, 0)
    grid = [(b, t) for b in (20, 35, 50) for t in (15, 30, 45)]
    eps = simulate_episodes(
        TASK, grid, profile=PROFILE, episodes_per_pair=1, duration_s=20.0, seed=9
    )
    drop(
        p,
        [
            {"name": n, "mimeType": "text/csv", "buffer": d}
            for n, d, _ in pair_files(eps, grid, task=TASK, fmt="canonical", prefix="grid")
        ],
    )
    card_with(p, 9)
    rounds_shown(p, 1)
    card = p.query_selector("[data-testid=next-card]")
    assert card.get_attribute("data-state") == "propose"
    best = p.query_selector("[data-testid=best-so-far]")
    pair = (int(best.get_attribute("data-b")), int(best.get_attribute("data-t")))
    note = p.text_content("[data-testid=to-confirm]")
    assert f"biceps {pair[0]} / triceps {pair[1]}" in note and "before setting it" in note, note
    stop_message = p.text_content("[data-testid=stop-message]")
    assert "You can stop" not in stop_message and "Keep recording" in stop_message, stop_message
    # the pair to confirm is proposed first
    assert proposed(p)[0] == pair
    r1 = p.text_content("[data-testid=rounds-list] > li")
    assert "to confirm" in r1 and f"biceps {pair[0]} / triceps {pair[1]}" in r1, r1
    assert "You could stop here" not in r1

    # the same view at phone width: laid out within the page
    p.set_viewport_size({"width": 390, "height": 844})
    p.reload()
    card_with(p, 9)
    rounds_shown(p, 1)
    overflow = p.evaluate("() => document.scrollingElement.scrollWidth")
    assert overflow <= 390, f"the page is {overflow} px wide at 390 px"

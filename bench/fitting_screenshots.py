"""Screenshots of a task's fitting view for docs/screenshots/, and the round helpers the
browser tests share (the simulator standing in for the patient).

``python bench/fitting_screenshots.py [--out docs/screenshots]`` starts ``exotune serve
--demo`` on a fresh data directory (the default ``EXOTUNE_ROUND_GAP_S``, waiting as long
between rounds for the recording: a few minutes), signs in in Debian's Chromium, creates a
patient and fits its
``vertical`` task in the fitting view round by round until the card says "You can stop"
(the typical profile, seeds 200, 201, ...: five rounds), then writes

* ``fitting-view.png``: the fitting view at 1280 px, the whole page;
* ``fitting-card.png``: its "Next to record" card;
* ``fitting-phone.png``: the same view at phone width (390 px), the whole page.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))
from backend.demo import pair_files  # noqa: E402
from backend.settings import Settings  # noqa: E402
from bench.common import ADMIN_PASSWORD, ROOT, server  # noqa: E402
from models.simulator import simulate_episodes  # noqa: E402

CHROMIUM = "/usr/bin/chromium"
TASK = "vertical"
PROFILE = "typical"
SEED = 200  # round k (from 0) is simulated with seed SEED + k
GAP_S = float(Settings.model_fields["round_gap_s"].default)  # the product's own rule
MAX_ROUNDS = 8
CARD_READY = '[data-testid=next-card]:is([data-state="propose"], [data-state="stop"])'

DROP_JS = """([selector, files]) => {
  const dt = new DataTransfer();
  for (const f of files) dt.items.add(new File([f.text], f.name, { type: f.mimeType }));
  document.querySelector(selector).dispatchEvent(
    new DragEvent("drop", { dataTransfer: dt, bubbles: true, cancelable: true }));
}"""


def round_files(
    pairs: list[tuple[int, int]],
    rnd: int,
    *,
    task: str = TASK,
    profile: str = PROFILE,
    seed: int = SEED,
    episodes: int = 2,
) -> list[dict]:
    """Round ``rnd``'s files (from 0) for Playwright: one per pair, ``episodes`` of 20 s each,
    as ``exotune simulate --pairs ... --episodes 2`` writes them."""
    eps = simulate_episodes(
        task, pairs, profile=profile, episodes_per_pair=episodes, duration_s=20.0, seed=seed + rnd
    )
    return [
        {"name": name, "mimeType": "text/csv", "buffer": data}
        for name, data, _ in pair_files(
            eps, pairs, task=task, fmt="canonical", prefix=f"round{rnd + 1}"
        )
    ]


def drop_files(page, files: list[dict], selector: str = "[data-testid=dropzone]") -> None:  # noqa: ANN001
    """Drop ``files`` on the drop zone at ``selector``, as a file manager does."""
    page.evaluate(
        DROP_JS,
        [selector, [{**f, "text": f["buffer"].decode(), "buffer": None} for f in files]],
    )


def proposed(page) -> list[tuple[int, int]]:  # noqa: ANN001
    return [
        (int(li.get_attribute("data-b")), int(li.get_attribute("data-t")))
        for li in page.query_selector_all("[data-testid=proposed-pairs] li")
    ]


def fit(page, base: str) -> int:  # noqa: ANN001
    """Fit a new patient's task in the fitting view until the card says stop; the rounds."""
    page.goto(base + "/")
    page.fill("input[name=username]", "admin")
    page.fill("input[name=password]", ADMIN_PASSWORD)
    page.click("form.signin button[type=submit]")
    page.wait_for_selector("[data-testid=patients-table]")
    page.fill("input[name=code]", "P-017")
    page.click("text=Create patient")
    page.wait_for_selector("[data-testid=start-fitting]")
    page.fill("[data-testid=start-fitting] input[name=fit-task]", TASK)
    page.click("[data-testid=start-fitting] button[type=submit]")
    recorded, last = 0, 0.0
    for rnd in range(MAX_ROUNDS):
        card = page.wait_for_selector(f'{CARD_READY}[data-episodes="{recorded}"]')
        if card.get_attribute("data-state") == "stop":
            page.wait_for_selector(f'[data-testid=rounds-card][data-rounds="{rnd}"]')
            return rnd
        pairs = proposed(page)
        files = round_files(pairs, rnd)
        time.sleep(max(0.0, GAP_S + 0.5 - (time.monotonic() - last)))  # the recording
        drop_files(page, files, "[data-testid=fitting-upload] [data-testid=dropzone]")
        for f in files:
            page.wait_for_selector(f'.upload-item.is-ok[data-file="{f["name"]}"]')
        last = time.monotonic()
        recorded += 2 * len(pairs)
    raise RuntimeError(f"no stop after {MAX_ROUNDS} rounds")


def main() -> None:
    from playwright.sync_api import sync_playwright

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", type=Path, default=ROOT / "docs" / "screenshots")
    args = ap.parse_args()
    args.out.mkdir(parents=True, exist_ok=True)
    hide_toasts = (
        "() => document.getElementById('toasts')?.style.setProperty('visibility', 'hidden')"
    )
    with (
        server(demo=True) as (base, _),
        sync_playwright() as pw,
    ):
        browser = pw.chromium.launch(executable_path=CHROMIUM, args=["--no-sandbox"])
        context = browser.new_context(
            viewport={"width": 1280, "height": 900}, locale="en-GB", timezone_id="Europe/London"
        )
        page = context.new_page()
        page.set_default_timeout(180_000)
        rounds = fit(page, base)
        page.evaluate(hide_toasts)
        page.evaluate("() => window.scrollTo(0, 0)")
        page.screenshot(path=str(args.out / "fitting-view.png"), full_page=True)
        page.query_selector("[data-testid=next-card]").screenshot(
            path=str(args.out / "fitting-card.png")
        )
        page.set_viewport_size({"width": 390, "height": 844})
        page.reload()
        page.wait_for_selector(CARD_READY)
        page.wait_for_selector(f'[data-testid=rounds-card][data-rounds="{rounds}"]')
        page.evaluate(hide_toasts)
        page.screenshot(path=str(args.out / "fitting-phone.png"), full_page=True)
        browser.close()
    print(
        f"{rounds} rounds; wrote fitting-view.png, fitting-card.png, fitting-phone.png to {args.out}"
    )


if __name__ == "__main__":
    main()

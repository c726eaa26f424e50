"""The task view's traces in Chromium, drawn by Plotly (docs/adr/0021): zoom and pan per
panel, the mode bar's image download, the legend's toggles, the hover and keyboard readout,
and what a pair of few episodes draws."""

from __future__ import annotations

import re

import pytest
from playwright.sync_api import TimeoutError as PlaywrightTimeout

from tests.browser.conftest import sign_in
from tests.browser.data import good_csv
from tests.browser.test_plotly_loading import FOUR, figure

pytestmark = pytest.mark.browser

TRACES = "[data-testid=traces-plot]"


def ranges(p) -> dict:
    """Every panel's x and y axis range, as Plotly laid them out."""
    return p.evaluate(
        """() => { const L = document.querySelector('[data-testid=traces-plot]')._fullLayout;
          return Object.fromEntries(Object.keys(L).filter(k => /^[xy]axis\\d*$/.test(k))
            .map(k => [k, L[k].range.map(Number)])); }"""
    )


def drag_box(p, subplot: str) -> dict:
    return p.evaluate(
        """(s) => { const r = document.querySelector(
            `[data-testid=traces-plot] .nsewdrag[data-subplot="${s}"]`).getBoundingClientRect();
          return { x: r.left, y: r.top, w: r.width, h: r.height }; }""",
        subplot,
    )


def hover_text(p) -> str:
    p.wait_for_selector(f"{TRACES} .hoverlayer .legend")
    return p.evaluate(
        """() => [...document.querySelectorAll('[data-testid=traces-plot] .hoverlayer .legend text')]
          .map(t => t.textContent).join('\\n')"""
    )


def open_four(w, server):
    sign_in(w, server, then=f"#/patients/1/task/vertical?pairs={FOUR}")
    w.page.wait_for_selector(f'{TRACES}[data-state="drawn"][data-pairs="4"].js-plotly-plot')
    w.page.query_selector(TRACES).scroll_into_view_if_needed()


def test_a_drag_zooms_one_panel_and_a_double_click_resets_it(page, server):
    w, p = page, page.page
    open_four(w, server)
    before = ranges(p)
    assert len(before) == 8, before  # four panels, each its own x and y axis
    assert len({tuple(v) for k, v in before.items() if k.startswith("x")}) == 1  # same start
    box = drag_box(p, "x2y2")
    y = box["y"] + box["h"] * 0.5
    p.mouse.move(box["x"] + box["w"] * 0.3, y)
    p.mouse.down()
    p.mouse.move(box["x"] + box["w"] * 0.5, y + 2, steps=5)
    p.mouse.move(box["x"] + box["w"] * 0.6, y + 2, steps=5)
    p.mouse.up()
    p.wait_for_function(
        "(r) => document.querySelector('[data-testid=traces-plot]')._fullLayout.xaxis2.range[1] < r",
        arg=before["xaxis2"][1] * 0.9,
    )
    after = ranges(p)
    lo, hi = after["xaxis2"]
    span = before["xaxis2"][1] - before["xaxis2"][0]
    assert abs(lo - 0.3 * span) < 0.05 * span and abs(hi - 0.6 * span) < 0.05 * span, after
    assert {k: v for k, v in after.items() if k != "xaxis2"} == {
        k: v for k, v in before.items() if k != "xaxis2"
    }, "only the dragged panel's x axis changed"
    # pan another panel by Plotly's own call (what the mode bar's pan does): that one only
    p.evaluate(
        "() => Plotly.relayout(document.querySelector('[data-testid=traces-plot]'), {'yaxis3.range': [0, 60]})"
    )
    third = ranges(p)
    assert third["yaxis3"] == [0, 60] and third["xaxis2"] == after["xaxis2"]
    assert third["yaxis4"] == before["yaxis4"] and third["xaxis3"] == before["xaxis3"]
    # a double-click on the zoomed panel puts its range back. Plotly counts two clicks within
    # 300 ms as one double-click; on a loaded CI machine the page may handle the second too
    # late (seen once in CI, never here), so a user's second try is allowed, not a third
    reset = "(r) => document.querySelector('[data-testid=traces-plot]')._fullLayout.xaxis2.range[1] >= r"
    for attempt in (1, 2):
        p.mouse.dblclick(box["x"] + box["w"] * 0.5, y)
        try:
            p.wait_for_function(reset, arg=before["xaxis2"][1] - 1e-6, timeout=10_000)
            break
        except PlaywrightTimeout:
            if attempt == 2:
                raise
    assert ranges(p)["xaxis2"] == before["xaxis2"]


def test_the_mode_bar_downloads_the_traces_as_a_png_named_by_task_and_pairs(page, server):
    w, p = page, page.page
    open_four(w, server)
    btn = f'{TRACES} .modebar-btn[data-title="Download plot as a PNG"]'
    p.wait_for_selector(btn, state="attached")
    p.hover(TRACES)  # the mode bar shows on hover
    with p.expect_download() as info:
        p.click(btn)
    name = info.value.suggested_filename
    assert name == "traces_vertical_20-25_30-30_40-35_50-50.png", name
    assert "DEMO" not in name  # never the patient's code


def test_the_legend_hides_a_signal_and_the_bands_and_the_hover_reads_out_the_step(page, server):
    """The hover over a panel: the pair, the step under the pointer, each signal's mean with
    its 95% interval. The legend hides a signal (its means and bands) or every band, kept when
    the traces are redrawn; the keyboard reads the steps out too."""
    w, p = page, page.page
    open_four(w, server)
    box = drag_box(p, "x4y4")
    p.mouse.move(box["x"] + box["w"] * 0.3, box["y"] + box["h"] * 0.5)
    text = hover_text(p)
    assert text.startswith("biceps 50 / triceps 50 · 10 episodes"), text
    step = int(re.search(r"step (\d+)", text).group(1))
    x_max = ranges(p)["xaxis4"][1]
    assert abs(step - 0.3 * x_max) <= 0.04 * x_max, (step, x_max)
    for name in ("angle", "biceps", "triceps"):  # 10 episodes: every mean has its interval
        unit = "°" if name == "angle" else ""
        assert re.search(rf"{name} -?\d+\.\d{unit} \(95% CI -?\d+\.\d – -?\d+\.\d\)", text), text
    p.mouse.move(2, 2)

    # the legend: biceps off (its means and bands on every panel), then every band off
    p.click(f"{TRACES} .legend .traces:has-text('Biceps effort')")
    fig = figure(p)
    assert all(t["visible"] is False for t in fig["traces"] if t["signal"] == "biceps")
    assert all(t["visible"] is True for t in fig["traces"] if t["signal"] != "biceps")
    p.click(f"{TRACES} .legend .traces:has-text('95% confidence bands')")
    fig = figure(p)
    assert all(t["visible"] is False for t in fig["traces"] if t["band"])
    assert all(t["visible"] is (t["signal"] != "biceps") for t in fig["traces"] if not t["band"])
    legend = p.evaluate(
        """() => document.querySelector('[data-testid=traces-plot]').data
          .filter(t => t.meta && t.meta.legend).map(t => [t.meta.legend, t.visible])"""
    )
    assert legend == [
        ["angle", True],
        ["biceps", "legendonly"],
        ["triceps", True],
        ["bands", "legendonly"],
    ]
    # the hover no longer reads out the hidden signal
    p.mouse.move(box["x"] + box["w"] * 0.3, box["y"] + box["h"] * 0.5)
    text = hover_text(p)
    assert "angle " in text and "biceps " not in text.split("\n", 1)[1], text
    p.mouse.move(2, 2)

    # the keyboard: focus, right arrow along the steps, down to the next pair
    p.focus(TRACES)
    p.keyboard.press("ArrowRight")
    first = hover_text(p)
    assert first.startswith("biceps 20 / triceps 25"), first
    p.keyboard.press("ArrowRight")
    p.keyboard.press("ArrowDown")
    p.wait_for_function(
        """() => [...document.querySelectorAll('[data-testid=traces-plot] .hoverlayer .legend text')]
          .some(t => t.textContent.startsWith('biceps 30 / triceps 30'))"""
    )
    p.keyboard.press("Escape")

    # a redraw (normalised time) keeps what the legend hid
    p.check("input[name=align][value=normalized]")
    p.wait_for_selector(f'{TRACES}[data-align="normalized"][data-state="drawn"]')
    fig = figure(p)
    assert all(t["visible"] is False for t in fig["traces"] if t["band"] or t["signal"] == "biceps")
    assert any(t["visible"] is True for t in fig["traces"])


def test_a_pair_of_one_episode_draws_no_band_and_of_two_is_marked_few(page, server):
    w, p = page, page.page
    sign_in(w, server)
    p.wait_for_selector("[data-testid=patients-table]")
    p.fill("input[name=code]", "P-FEW-01")
    p.click("text=Create patient")
    p.wait_for_selector("[data-testid=patient-code]")
    patient_id = int(p.url.rsplit("/", 1)[1])
    files = [
        (f"few-{n}.csv", good_csv(pairs=(pair,), episodes=n, seed=n))
        for n, pair in ((1, (30, 30)), (2, (35, 35)), (3, (40, 40)))
    ]
    p.set_input_files(
        "input[type=file]",
        files=[{"name": n, "mimeType": "text/csv", "buffer": b} for n, b in files],
    )
    p.fill("input[name=task]", "vertical")
    p.click("form.upload button[type=submit]")
    for n, _ in files:
        p.wait_for_selector(f'.upload-item.is-ok[data-file="{n}"]')
    p.goto(server.base + f"/#/patients/{patient_id}/task/vertical?pairs=30-30,35-35,40-40")
    p.wait_for_selector(f'{TRACES}[data-state="drawn"][data-pairs="3"].js-plotly-plot')
    fig = figure(p)
    by = lambda pair, band: [t for t in fig["traces"] if t["pair"] == pair and t["band"] is band]  # noqa: E731
    assert by("30-30", True) == [], "one episode: no band at all"
    assert [t["points"] > 100 for t in by("30-30", False)] == [True] * 3, "its means are drawn"
    few = by("35-35", True)
    assert len(few) == 3 and all(t["few"] and t["points"] > 100 for t in few)
    assert all(t["fill"] == "rgba(140,149,159,0.18)" for t in few), "two episodes: a grey band"
    normal = by("40-40", True)
    assert len(normal) == 3 and not any(t["few"] for t in normal)
    assert len({t["fill"] for t in normal}) == 3, "three episodes: the signals' own colours"
    assert [("few episodes" in t) for t in fig["titles"]] == [True, True, False], fig["titles"]


MORE = "[data-testid=traces-more-plot]"


def test_many_pairs_draw_the_rows_in_view_first_and_the_legend_acts_on_every_figure(page, server):
    """49 pairs: the first rows are the traces' figure, the rest figures of as many rows below
    it, each drawn as it comes near the view (docs/adr/0028); the one legend hides a signal in
    every figure, drawn before or after the click, and the keyboard reads out a pair of a
    later figure."""
    w, p = page, page.page
    pairs = ",".join(f"{b}-{t}" for b in range(20, 55, 5) for t in range(20, 55, 5))
    sign_in(w, server, then=f"#/patients/1/task/vertical?pairs={pairs}")
    p.wait_for_selector(f'{TRACES}[data-state="drawn"][data-pairs="49"].js-plotly-plot')
    first = p.evaluate(
        "() => document.querySelector('[data-testid=traces-plot]').exotuneFirst.length"
    )
    states = p.eval_on_selector_all(
        MORE, "els => els.map(e => [e.dataset.state, +e.dataset.pairs])"
    )
    assert first < 49 and first + sum(n for _, n in states) == 49, (first, states)
    assert states[-1][0] == "waiting", "the last rows are not drawn before they are near the view"
    # the legend, with figures still waiting: biceps off
    p.query_selector(TRACES).scroll_into_view_if_needed()
    p.click(f"{TRACES} .legend .traces:has-text('Biceps effort')")
    figs = p.query_selector_all(MORE)
    for fig in figs:
        fig.scroll_into_view_if_needed()
        p.wait_for_function("(el) => el.dataset.state === 'drawn'", arg=fig, timeout=60_000)
    seen = p.evaluate(
        """() => [...document.querySelectorAll('[data-testid=traces-plot], [data-testid=traces-more-plot]')]
          .flatMap(el => el.data).filter(t => t.meta && t.meta.signal)
          .map(t => [t.meta.signal, t.meta.pair, t.visible])"""
    )
    assert len({pair for _, pair, _ in seen}) == 49
    assert all((v is False) == (s == "biceps") for s, _, v in seen), "hidden in every figure"
    # every figure has its own mode bar (its own image download)
    assert p.eval_on_selector_all(
        f"{MORE} .modebar-btn[data-title='Download plot as a PNG']", "els => els.length"
    ) == len(figs)
    # the keyboard: from the first pair down past the first figure's pairs
    p.focus(TRACES)
    p.keyboard.press("ArrowRight")
    for _ in range(first):
        p.keyboard.press("ArrowDown")
    b, t = (20 + 5 * (first // 7), 20 + 5 * (first % 7))
    p.wait_for_function(
        """(want) => [...document.querySelectorAll('[data-testid=traces-more-plot] .hoverlayer .legend text')]
          .some(t => t.textContent.startsWith(want))""",
        arg=f"biceps {b} / triceps {t}",
    )

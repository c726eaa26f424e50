"""Plotly in Chromium: none of it on a page without charts; the task view preloads the vendored
bundle as it opens and draws its traces with it, its heatmap without it (docs/adr/0013, 0021).
The training and policy views' use of the bundle is checked in test_dashboard's whole flow."""

from __future__ import annotations

import pytest

from tests.browser.conftest import sign_in
from tests.browser.test_static import pinned_plotly

pytestmark = pytest.mark.browser

FOUR = "20-25,30-30,40-35,50-50"


def plotly_requests(w) -> list[str]:
    return [url for _status, _method, url in w.responses if "plotly" in url.lower()]


def settled(p) -> None:
    """Wait until the page has had no network traffic for 500 ms (Playwright's networkidle)."""
    p.wait_for_load_state("networkidle")


def figure(p) -> dict:
    """The task view's traces as Plotly holds them: per trace its meta, fill colour and
    points (finite y values), and the panels' titles (annotations named "title ...")."""
    return p.evaluate(
        """() => { const el = document.querySelector('[data-testid=traces-plot]');
          return { plotly: el.classList.contains('js-plotly-plot'),
                   traces: el.data.filter(t => t.meta && t.meta.signal).map(t => ({ ...t.meta,
                     fill: t.fillcolor || null, xaxis: t.xaxis, visible: t.visible,
                     points: t.y.filter(v => typeof v === 'number' && isFinite(v)).length,
                     runs: t.meta.band ? t.y.filter(v => v === null).length : null })),
                   titles: el._fullLayout.annotations.filter(a => (a.name || '').startsWith('title '))
                     .map(a => a.text) }; }"""
    )


def test_no_plotly_before_a_view_draws_with_it_and_the_task_view_draws_its_traces_with_it(
    page, server
):
    w, p = page, page.page
    # The sign-in page, the patient list and a patient's page fetch no Plotly.
    w.expect(401, "/api/v1/auth/me")
    p.goto(server.base + "/")
    p.wait_for_selector("form.signin input[name=username]")
    settled(p)
    assert plotly_requests(w) == [] and p.evaluate("typeof window.Plotly") == "undefined"
    p.fill("input[name=username]", "admin")
    p.fill("input[name=password]", server.admin_password)
    p.click("form.signin button[type=submit]")
    p.wait_for_selector("[data-testid=patients-table]")
    settled(p)
    p.goto(server.base + "/#/patients/1")
    p.wait_for_selector("[data-testid=sessions-table]")
    settled(p)
    assert plotly_requests(w) == [], "Plotly was fetched by a page without charts"
    # The task view: the bundle preloaded as it opens, fetched once, by its content hash.
    p.goto(server.base + f"/#/patients/1/task/vertical?pairs={FOUR}")
    p.wait_for_selector('[data-testid=heatmap-plot][data-state="drawn"]')
    p.wait_for_selector('[data-testid=traces-plot][data-state="drawn"][data-pairs="4"]')
    settled(p)
    name, sha = pinned_plotly()
    bundle = f"{server.base}/static/vendor/{sha[:16]}/{name}"
    assert plotly_requests(w) == [bundle]
    assert p.evaluate(
        "[...document.querySelectorAll('link[rel=preload][as=script]')].map(l => l.href)"
    ) == [bundle]

    # The heatmap stays SVG: 49 cells with their values, no Plotly in it.
    heat = p.evaluate(
        """() => { const el = document.querySelector('[data-testid=heatmap-plot]');
          return { plotly: el.data !== undefined || !!el.querySelector('.main-svg'),
                   cells: el.querySelectorAll('svg [data-testid=heat-cell]').length,
                   cellText: el.querySelectorAll('svg .heat-cells text').length }; }"""
    )
    assert heat == {"plotly": False, "cells": 49, "cellText": 49}
    # The traces: a Plotly figure, per pair and signal a band (one filled outline: every step
    # has an interval) and a mean line, each pair on its own subplot.
    fig = figure(p)
    pairs = FOUR.split(",")
    signals = ["angle", "biceps", "triceps"]
    assert fig["plotly"]
    bands = [t for t in fig["traces"] if t["band"]]
    means = [t for t in fig["traces"] if not t["band"]]
    assert sorted((t["signal"], t["pair"]) for t in bands) == sorted(
        (s, q) for s in signals for q in pairs
    )
    assert sorted((t["signal"], t["pair"]) for t in means) == sorted(
        (s, q) for s in signals for q in pairs
    )
    assert all(t["runs"] == 1 and t["points"] > 200 for t in bands), bands
    assert all(t["points"] > 100 for t in means), "each mean is a line over the episode"
    axes = {t["pair"]: {u["xaxis"] for u in fig["traces"] if u["pair"] == t["pair"]} for t in means}
    assert sorted(a for (a,) in axes.values()) == ["x", "x2", "x3", "x4"], axes
    angle = next(t for t in bands if t["signal"] == "angle")
    assert angle["fill"].replace(" ", "").startswith("rgba(213,94,0,0.22")  # translucent
    assert [t.split(" ·")[0] for t in fig["titles"]] == [
        "biceps 20 / triceps 25",
        "biceps 30 / triceps 30",
        "biceps 40 / triceps 35",
        "biceps 50 / triceps 50",
    ]
    assert not any("few episodes" in t for t in fig["titles"]), "the demo's pairs have 10"
    # each panel's title is drawn over its own panel, none over another's
    boxes = p.evaluate(
        """() => [...document.querySelectorAll('[data-testid=traces-plot] .annotation')]
             .map(a => { const r = a.getBoundingClientRect();
                         return [r.left, r.right, Math.round(r.top)]; })"""
    )
    rows: dict[int, list] = {}
    for left, right, top in boxes:
        rows.setdefault(top, []).append((left, right))
    for row in rows.values():
        row.sort()
        assert all(a[1] <= b[0] for a, b in zip(row, row[1:], strict=False)), row


def test_the_sign_in_page_at_a_chart_address_fetches_no_plotly(page, server):
    """Signed out at a chart page's address: nothing of Plotly on the sign-in page; the task
    view it then opens fetches the bundle once and draws its traces with it."""
    w, p = page, page.page
    w.expect(401, "/api/v1/auth/me")
    p.goto(server.base + "/#/patients/1/task/vertical")
    p.wait_for_selector("form.signin input[name=username]")
    settled(p)
    assert plotly_requests(w) == []
    p.fill("input[name=username]", "admin")
    p.fill("input[name=password]", server.admin_password)
    p.click("form.signin button[type=submit]")
    p.wait_for_selector('[data-testid=heatmap-plot][data-state="drawn"]')
    p.wait_for_selector('[data-testid=traces-plot][data-state="drawn"].js-plotly-plot')
    settled(p)
    assert len(plotly_requests(w)) == 1


def test_the_heatmap_is_drawn_without_plotly(page, server):
    """The heatmap needs no chart library: with Plotly unreachable it is drawn, carries the
    recommended pair's star and is clickable, and the traces say what went wrong."""
    w, p = page, page.page
    p.route("**/static/vendor/**", lambda route: route.abort())
    w.expect_console_error("net::ERR_FAILED")  # the blocked request is the point of the test
    sign_in(w, server, then="#/patients/1/task/vertical?pairs=20-25")
    p.wait_for_selector('[data-testid=heatmap-plot][data-state="drawn"]')
    assert len(p.query_selector_all("[data-testid=heat-cell]")) == 49
    p.wait_for_selector('[data-testid=traces-plot][data-state="error"]')
    assert "The chart library could not be loaded" in p.text_content(".traces-status")
    p.wait_for_selector("[data-testid=heatmap-plot] [data-mark=recommended]")  # the view went on
    assert p.text_content("[data-testid=task-recommendation]").startswith("★ Recommended")
    p.click('[data-testid=heat-cell][data-b="30"][data-t="35"]')
    p.wait_for_function("location.hash.includes('30-35')")
    p.wait_for_selector('[data-testid=heatmap-plot] [data-selected="30-35"]')
    assert p.evaluate("typeof window.Plotly") == "undefined"

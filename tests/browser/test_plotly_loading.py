"""Plotly in Chromium: none of it before a view draws; the task view draws with the vendored partial bundle."""

from __future__ import annotations

import re

import pytest

from tests.browser.conftest import sign_in
from tests.browser.test_static import pinned_plotly

pytestmark = pytest.mark.browser


def plotly_requests(w) -> list[str]:
    return [url for _status, _method, url in w.responses if "plotly" in url.lower()]


def settled(p) -> None:
    """Wait until the page has had no network traffic for 500 ms (Playwright's networkidle)."""
    p.wait_for_load_state("networkidle")


def test_no_plotly_before_a_view_draws_and_the_task_view_draws_with_the_vendored_bundle(
    page, server
):
    w, p = page, page.page
    name, sha = pinned_plotly()
    version = re.fullmatch(r"plotly-exotune-(.+)\.min\.js", name).group(1)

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
    assert plotly_requests(w) == [], "Plotly was fetched before any view drew a chart"
    assert p.evaluate("typeof window.Plotly") == "undefined"

    # The task view loads the vendored partial bundle, once, by its content hash.
    p.goto(server.base + "/#/patients/1/task/vertical?pairs=20-25,30-30,40-35,50-50")
    p.wait_for_selector('[data-testid=heatmap-plot][data-state="drawn"]')
    p.wait_for_selector('[data-testid=traces-plot][data-state="drawn"][data-pairs="4"]')
    fetched = plotly_requests(w)
    assert len(fetched) == 1, fetched
    assert fetched[0] == f"{server.base}/static/vendor/{sha[:16]}/{name}"
    assert p.evaluate("window.Plotly.version") == version
    scripts = p.evaluate("[...document.scripts].map(s => s.src).filter(s => s.includes('plotly'))")
    assert scripts == fetched  # one script element, no second copy

    # What it drew: the 7x7 heatmap as SVG cells with their values (not a Plotly graph), and
    # per signal a band and a mean.
    heat = p.evaluate(
        """() => { const el = document.querySelector('[data-testid=heatmap-plot]');
          return { plotly: el.data !== undefined || !!el.querySelector('.main-svg'),
                   cells: el.querySelectorAll('svg [data-testid=heat-cell]').length,
                   cellText: el.querySelectorAll('svg .heat-cells text').length }; }"""
    )
    assert heat == {"plotly": False, "cells": 49, "cellText": 49}
    traces = p.evaluate(
        """() => { const el = document.querySelector('[data-testid=traces-plot]');
          const subpaths = (sel) => [...el.querySelectorAll(sel)].map(
            (e) => (e.getAttribute('d').match(/M/g) || []).length);
          return { data: el.data.filter(t => t.meta && t.meta.signal).map(t => ({
                     type: t.type, fill: t.fill || null, pairs: t.meta.pairs.length })),
                   fills: subpaths('.scatterlayer path.js-fill'),
                   lines: el.data.map((t, i) => [t, el.querySelectorAll('.scatterlayer > .trace')[i]])
                     .filter(([t]) => t.meta && t.meta.signal && !t.meta.band)
                     .map(([, g]) => g.querySelectorAll('path.js-line').length),
                   panels: el.querySelectorAll('.cartesianlayer > .subplot').length }; }"""
    )
    # one band and one mean per signal, each holding the four pairs, on one pair of axes
    assert len(traces["data"]) == 6
    assert all(t["type"] == "scatter" and t["pairs"] == 4 for t in traces["data"])
    assert sum(t["fill"] == "toself" for t in traces["data"]) == 3
    assert traces["fills"] == [4, 4, 4], "the 95% bands are drawn as filled areas, one per pair"
    assert traces["lines"] == [4, 4, 4], "the mean lines are drawn, one per pair"
    assert traces["panels"] == 1

    # Back to a page without charts and to the task view again: no second fetch.
    p.goto(server.base + "/#/patients/1")
    p.wait_for_selector("[data-testid=sessions-table]")
    p.goto(server.base + "/#/patients/1/task/vertical?pairs=20-25")
    p.wait_for_selector('[data-testid=traces-plot][data-state="drawn"][data-pairs="1"]')
    assert len(plotly_requests(w)) == 1

    # A reload at the task view's address in this signed-in tab: Plotly is preloaded while
    # the sign-in is checked, then run once from that download.
    p.reload()
    p.wait_for_selector('[data-testid=traces-plot][data-state="drawn"][data-pairs="1"]')
    preloads = p.evaluate(
        "[...document.querySelectorAll('link[rel=preload][as=script]')].map(l => l.href)"
    )
    assert preloads == fetched
    scripts = p.evaluate("[...document.scripts].map(s => s.src).filter(s => s.includes('plotly'))")
    assert scripts == fetched


def test_the_sign_in_page_at_a_task_address_fetches_no_plotly(page, server):
    """Signed out at a chart page's address: Plotly comes with the chart, after sign-in."""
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
    assert len(plotly_requests(w)) == 1


def test_the_heatmap_is_drawn_without_plotly(page, server):
    """The heatmap needs no chart library: with Plotly unreachable it is drawn and clickable,
    and the traces say what went wrong."""
    w, p = page, page.page
    p.route("**/static/vendor/**", lambda route: route.abort())
    w.expect_console_error("net::ERR_FAILED")  # the blocked request is the point of the test
    sign_in(w, server, then="#/patients/1/task/vertical?pairs=20-25")
    p.wait_for_selector('[data-testid=heatmap-plot][data-state="drawn"]')
    assert len(p.query_selector_all("[data-testid=heat-cell]")) == 49
    assert p.evaluate("typeof window.Plotly") == "undefined"
    p.wait_for_selector('[data-testid=traces-plot][data-state="error"]')
    assert "The chart library could not be loaded" in p.text_content(".traces-status")
    p.wait_for_selector("[data-testid=heatmap-plot] [data-mark=recommended]")  # the view went on
    p.click('[data-testid=heat-cell][data-b="30"][data-t="35"]')
    p.wait_for_function("location.hash.includes('30-35')")

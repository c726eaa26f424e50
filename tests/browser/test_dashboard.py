"""The clinician dashboard in Chromium: the whole flow, expiry, tablet width, escaping."""

from __future__ import annotations

import re

import pytest

from tests.browser.conftest import sign_in, start_training
from tests.browser.data import bad_csv, good_csv
from tests.browser.test_static import pinned_plotly

pytestmark = pytest.mark.browser

DEMO_TASK = "#/patients/1/task/vertical"


def plot_data(page, testid: str) -> list[dict]:
    """The traces of a Plotly graph div (the policy view's), reduced to what the assertions need."""
    return page.evaluate(
        """(id) => (document.querySelector(`[data-testid="${id}"]`).data || []).map(t => ({
            type: t.type, fill: t.fill || null, name: t.name || null, meta: t.meta || null,
            nx: (t.x || []).length, ny: (t.y || []).length,
            z: t.z || null,
            finite: (t.y || []).filter(v => typeof v === 'number' && isFinite(v)).length,
            runs: (t.y || []).reduce((r, v) => { if (v === null) { if (r.at(-1) !== 0) r.push(0); }
              else r[r.length - 1] += 1; return r; }, [0]).filter(n => n > 0) }))""",
        testid,
    )


def heat_grid(page) -> dict:
    """The task view's heatmap (SVG drawn by charts.js): its values as a grid, biceps rows
    from the lowest up and triceps columns, with the colour bar's title and the selected cells."""
    return page.evaluate(
        """() => { const el = document.querySelector('[data-testid=heatmap-plot]');
          const cells = [...el.querySelectorAll('[data-testid=heat-cell]')];
          const bs = [...new Set(cells.map(c => +c.dataset.b))].sort((a, b) => a - b);
          const ts = [...new Set(cells.map(c => +c.dataset.t))].sort((a, b) => a - b);
          const z = bs.map(b => ts.map(t => { const c = cells.find(
            c => +c.dataset.b === b && +c.dataset.t === t); return c && c.dataset.value !== ''
            ? +c.dataset.value : null; }));
          return { bs, ts, z, fills: cells.map(c => c.getAttribute('fill')),
                   bar: el.querySelector('[data-testid=heat-bar-title]').textContent,
                   selected: [...new Set([...el.querySelectorAll('[data-selected]')].map(
                     e => e.dataset.selected))],
                   marks: [...el.querySelectorAll('[data-mark]')].map(e => e.dataset.mark) }; }"""
    )


def heat_cell(page, b: int, t: int):
    return page.query_selector(
        f'[data-testid=heatmap-plot] [data-testid=heat-cell][data-b="{b}"][data-t="{t}"]'
    )


def signal_traces(page) -> tuple[list[dict], list[dict]]:
    """The traces plot's bands and means (Plotly's figure data, one trace per pair and signal,
    docs/adr/0021; over every figure drawn, docs/adr/0028), one entry per signal: the pairs it holds and the points of each unbroken
    run over all its pairs (a mean's run: its points; a band's: its steps, half its outline).
    Every point must be a finite number or a gap (null)."""
    drawn = page.evaluate(
        """() => { const out = {};
          const figs = [...document.querySelectorAll(
            '[data-testid=traces-plot], [data-testid=traces-more-plot][data-state=drawn]')];
          let bad = 0;
          for (const t of figs.flatMap(el => el.data).filter(t => t.meta && t.meta.signal)) {
            const k = t.meta.signal + '|' + t.meta.band, band = t.meta.band;
            const e = out[k] ||= { meta: { signal: t.meta.signal, band, pairs: [] }, runs: [] };
            e.meta.pairs.push(t.meta.pair);
            let n = 0;
            for (const v of [...t.y, null]) {
              if (v === null) { if (n) e.runs.push(band ? n / 2 : n); n = 0; continue; }
              if (typeof v !== 'number' || !isFinite(v)) bad += 1;
              n += 1;
            }
          }
          return { traces: Object.values(out), bad }; }"""
    )
    assert drawn["bad"] == 0, f"{drawn['bad']} points not finite"
    traces = drawn["traces"]
    return [t for t in traces if t["meta"]["band"]], [t for t in traces if not t["meta"]["band"]]


@pytest.mark.slow
def test_whole_flow(page, server):
    """Sign in, create a patient, upload, evidence, train, recommendation, mark applied."""
    w, p = page, page.page
    # 1. sign-in page, then the patient list with the signed-in user shown
    w.expect(401, "/api/v1/auth/me")
    p.goto(server.base + "/")
    p.wait_for_selector("form.signin input[name=username]")
    w.shot("01-signin", docs="signin")
    p.fill("input[name=username]", "admin")
    p.fill("input[name=password]", server.admin_password)
    p.click("form.signin button[type=submit]")
    p.wait_for_selector("[data-testid=signed-in-user]")
    assert p.text_content("[data-testid=signed-in-user]").strip() == "admin"
    p.wait_for_selector("[data-testid=patients-table]")
    assert "DEMO-001" in p.text_content("[data-testid=patients-table]")

    # 2. create a patient
    p.fill("input[name=code]", "P-FLOW-01")
    p.fill("textarea[name=notes]", "Right arm, second fitting.")
    p.click("text=Create patient")
    p.wait_for_selector("[data-testid=patient-code]")
    assert p.text_content("[data-testid=patient-code]") == "P-FLOW-01"
    assert re.search(r"#/patients/\d+$", p.url)
    patient_id = int(p.url.rsplit("/", 1)[1])

    # 3. upload one good and one malformed file at once; the errors name rows and columns
    w.expect(422, f"/api/v1/patients/{patient_id}/sessions")
    p.set_input_files(
        "input[type=file]",
        files=[
            {"name": "fitting-good.csv", "mimeType": "text/csv", "buffer": good_csv()},
            {"name": "fitting-bad.csv", "mimeType": "text/csv", "buffer": bad_csv()},
        ],
    )
    p.fill("input[name=task]", "vertical")
    p.click("form.upload button[type=submit]")
    ok = p.wait_for_selector('.upload-item.is-ok[data-file="fitting-good.csv"]')
    bad = p.wait_for_selector('.upload-item.is-error[data-file="fitting-bad.csv"]')
    assert "27 new episodes" in ok.text_content()
    assert "9 threshold pairs" in ok.text_content()
    errors = [li.text_content() for li in bad.query_selector_all("[data-testid=upload-errors] li")]
    assert any("Row 4" in e and "biceps_effort" in e for e in errors), errors
    assert any("Row 7" in e and "triceps_effort" in e for e in errors), errors
    assert bad.query_selector("progress").is_hidden()
    p.wait_for_selector("[data-testid=sessions-table] tbody tr")
    rows = p.query_selector_all("[data-testid=sessions-table] tbody tr")
    assert len(rows) == 1 and "fitting-good.csv" in rows[0].text_content()
    assert "9 pairs" in rows[0].text_content()
    w.shot("02-upload", docs="upload")

    # the same file again: a duplicate, linked to the existing session
    p.click(".upload-item.is-error >> text=Remove")
    p.click("text=Clear list")
    p.set_input_files(
        "input[type=file]",
        files=[{"name": "again.csv", "mimeType": "text/csv", "buffer": good_csv()}],
    )
    p.click("form.upload button[type=submit]")
    link = p.wait_for_selector("[data-testid=duplicate-link]")
    assert re.search(r"session \d+", link.text_content())

    # 4. the task view: heatmap over the 3x3 grid and the selected pairs' bands
    p.click("nav.tabs >> text=Evidence: vertical")
    p.wait_for_selector('[data-testid=heatmap-plot][data-state="drawn"]')
    p.wait_for_selector('[data-testid=traces-plot][data-state="drawn"]')
    z = heat_grid(p)["z"]
    assert len(z) == 3 and all(len(r) == 3 for r in z)
    assert all(isinstance(v, (int, float)) for r in z for v in r)
    bands, means = signal_traces(p)
    n_pairs = int(p.get_attribute("[data-testid=traces-plot]", "data-pairs"))
    assert n_pairs == 4
    assert len(bands) == len(means) == 3  # one band and one mean per signal, all pairs in each
    assert all(len(t["meta"]["pairs"]) == n_pairs for t in bands + means)
    assert {t["meta"]["signal"] for t in bands} == {"angle", "biceps", "triceps"}
    assert all(len(t["runs"]) == n_pairs and min(t["runs"]) > 100 for t in bands), (
        "every pair's band has a drawn outline"
    )
    assert all(t["runs"] == [200] * n_pairs for t in means), (
        "means cover every step of 10 s at 20 Hz"
    )
    # keyboard way of adding a pair: the picker
    p.select_option(".picker select >> nth=0", "50")
    p.select_option(".picker select >> nth=1", "50")
    p.click("text=Add pair")
    p.wait_for_selector('[data-testid=traces-plot][data-state="drawn"][data-pairs="5"]')
    # normalised time
    p.check("input[name=align][value=normalized]")
    p.wait_for_selector('[data-testid=traces-plot][data-align="normalized"][data-state="drawn"]')
    assert all(t["runs"] == [101] * 5 for t in signal_traces(p)[1])
    w.shot("03-task-view")

    # 5. training: start, watch the progress reach the end, the loss curve drawn
    p.click("nav.tabs >> text=Training & models")
    job_id = start_training(p, "vertical", max_steps=300)
    w.shot("04-training-started")
    p.wait_for_selector(f'[data-job="{job_id}"][data-status="succeeded"]', timeout=300_000)
    assert p.eval_on_selector(f'[data-job="{job_id}"] progress', "e => e.value") == 1
    assert p.text_content(f'[data-job="{job_id}"] .pct') == "100%"
    p.wait_for_selector(f'[data-job="{job_id}"] [data-testid=loss-plot][data-state="drawn"]')
    loss = p.evaluate(
        f"""document.querySelector('[data-job="{job_id}"] [data-testid=loss-plot]').data[0].y.length"""
    )
    assert loss >= 1
    # the task view's traces and the training curve are drawn with Plotly: the vendored
    # partial bundle, fetched once (by the task view), by its content hash
    name, sha = pinned_plotly()
    bundle = f"{server.base}/static/vendor/{sha[:16]}/{name}"
    assert [u for *_, u in w.responses if "plotly" in u.lower()] == [bundle]
    version = re.fullmatch(r"plotly-exotune-(.+)\.min\.js", name).group(1)
    assert p.evaluate("window.Plotly.version") == version
    p.wait_for_selector("[data-testid=models-table] tbody tr")
    # the model's evaluation in words; the TD error, a researcher's figure, only on hover
    cell = p.query_selector("[data-testid=models-table] [data-testid=model-evaluation]")
    assert "TD error" not in cell.text_content()
    assert re.fullmatch(
        r"orders the recorded pairs as they scored: -?[\d.]+ \(1 = the same order, 0 = no "
        r"relation\); checked on \d+ held-out episodes?",
        cell.text_content(),
    ), cell.text_content()
    assert "TD error" in (cell.get_attribute("title") or "")
    w.shot("05-training-done", docs="training")
    # at phone width the models table stacks: each cell under its column's name, no sideways page
    p.set_viewport_size({"width": 390, "height": 844})
    p.reload()
    cell = p.wait_for_selector("[data-testid=models-table] [data-testid=model-evaluation]")
    label = p.evaluate(
        """() => { const td = document.querySelector('[data-testid=models-table] td[data-label=Evaluation]');
          return [getComputedStyle(td).display, getComputedStyle(td, '::before').content]; }"""
    )
    assert label == ["block", '"Evaluation: "'], label
    assert p.evaluate("document.documentElement.scrollWidth") <= 390
    w.shot("05-training-phone")
    p.set_viewport_size({"width": 1280, "height": 800})
    p.reload()
    p.wait_for_selector("[data-testid=models-table] tbody tr")

    # 6. the recommendation card, then mark it applied
    p.click(f'[data-job="{job_id}"] >> text=See the recommendation')
    card = p.wait_for_selector('[data-testid=recommendation][data-task="vertical"]')
    pair_text = card.query_selector("[data-testid=recommended-pair]").text_content()
    assert re.search(r"Biceps\s*\d", pair_text) and re.search(r"Triceps\s*\d", pair_text)
    assert "How the model was evaluated" in card.text_content()
    assert (
        "Nothing recorded as applied"
        in card.query_selector("[data-testid=last-applied]").text_content()
    )
    card.query_selector("[data-testid=mark-applied]").click()
    p.wait_for_selector("[data-testid=last-applied] >> text=from the recommendation")
    p.wait_for_selector("[data-testid=applied-table] tbody tr")
    w.shot("06-recommendation")

    # 7. the policy view on a recorded episode
    p.click("nav.tabs >> text=Policy view")
    p.wait_for_selector('[data-testid=policy-plot][data-state="drawn"]', timeout=60_000)
    names = [t["name"] for t in plot_data(p, "policy-plot")]
    assert "Held biceps threshold" in names and "Model's policy (research): triceps" in names
    # the verdict first: three episodes a pair are too few to value a change (docs/adr/0027)
    assert "too few episodes were recorded" in p.text_content("[data-testid=policy-verdict]")
    w.shot("07-policy", docs="policy")
    # a reload at the policy view's address in this signed-in tab: Plotly is preloaded while
    # the sign-in is checked, then run once from that download
    p.reload()
    p.wait_for_selector('[data-testid=policy-plot][data-state="drawn"]', timeout=60_000)
    preloads = p.evaluate(
        "[...document.querySelectorAll('link[rel=preload][as=script]')].map(l => l.href)"
    )
    scripts = p.evaluate("[...document.scripts].map(s => s.src).filter(s => s.includes('plotly'))")
    assert preloads == scripts == [bundle]


@pytest.mark.slow
def test_demo_task_view(page, server):
    """The demo patient's evidence: 7x7 heatmap, four pairs with bands, metric switch."""
    w, p = page, page.page
    sign_in(w, server, then=DEMO_TASK)
    p.wait_for_selector('[data-testid=heatmap-plot][data-state="drawn"]')
    p.wait_for_selector('[data-testid=traces-plot][data-state="drawn"][data-pairs="4"]')
    assert "/task/vertical" in p.url, "after sign-in the user lands where they were going"
    # the star comes with the recommendation's answer, which may follow the first drawing
    p.wait_for_selector("[data-testid=heatmap-plot] [data-mark=recommended]")
    heat = heat_grid(p)
    assert heat["bs"] == heat["ts"] == [20, 25, 30, 35, 40, 45, 50]
    assert len(heat["z"]) == 7 and all(len(r) == 7 for r in heat["z"])
    assert all(v is not None for r in heat["z"] for v in r), "every recorded pair has a score"
    assert len(set(heat["fills"])) > 10, "the cells are coloured by their values"
    assert len(heat["selected"]) == 4, "the four pairs whose traces are drawn are framed"
    assert heat["marks"], "the recommended pair is marked"
    # the heatmap opens on what the recommendation ranks: the objective's score
    assert p.get_attribute("[data-testid=heatmap-plot]", "data-metric") == "score"
    assert p.input_value("select[name=metric]") == "score"
    # every outcome metric is offered once; the summary's range is the outcome range_deg
    options = p.eval_on_selector_all("select[name=metric] option", "els => els.map(e => e.value)")
    assert {"o:range_deg", "o:sparc", "o:unintended_motion", "o:effort_to_move"} <= set(options)
    assert "range_of_motion_deg" not in options and "smoothness_sparc" not in options
    assert len(options) == len(set(options))
    p.select_option("select[name=metric]", "o:range_deg")
    p.wait_for_selector(
        '[data-testid=heatmap-plot][data-metric="o:range_deg"][data-better="higher"]'
    )
    z = heat_grid(p)["z"]
    assert all(40 < v < 140 for r in z for v in r), "range of motion in degrees"
    # the brightest cell is the highest value when higher is better
    bright = p.evaluate(
        """() => { const cells = [...document.querySelectorAll('[data-testid=heat-cell]')];
          const lum = c => { const [r, g, b] = c.getAttribute('fill').match(/\\d+/g).map(Number);
                             return 0.2126 * r + 0.7152 * g + 0.0722 * b; };
          const top = cells.reduce((a, c) => lum(c) > lum(a) ? c : a);
          return [+top.dataset.value, Math.max(...cells.map(c => +c.dataset.value))]; }"""
    )
    assert bright[0] == bright[1]
    # lower is better: the scale is reversed so better is always the bright end, said in the bar
    p.select_option("select[name=metric]", "o:unintended_motion")
    p.wait_for_selector('[data-testid=heatmap-plot][data-better="lower"]')
    assert "bright = better (lower)" in heat_grid(p)["bar"]
    bright = p.evaluate(
        """() => { const cells = [...document.querySelectorAll('[data-testid=heat-cell]')];
          const lum = c => { const [r, g, b] = c.getAttribute('fill').match(/\\d+/g).map(Number);
                             return 0.2126 * r + 0.7152 * g + 0.0722 * b; };
          const top = cells.reduce((a, c) => lum(c) > lum(a) ? c : a);
          return [+top.dataset.value, Math.min(...cells.map(c => +c.dataset.value))]; }"""
    )
    assert bright[0] == bright[1], "lower is better: the lowest value is the brightest cell"
    # hovering a cell names the pair, its value with the 95% interval and its episodes
    heat_cell(p, 30, 35).hover()
    tip = p.wait_for_selector("[data-testid=heat-tip]:not([hidden])").inner_text()
    assert tip.startswith("biceps 30 / triceps 35") and "95% CI " in tip and "episodes" in tip
    p.mouse.move(5, 5)
    p.wait_for_selector("[data-testid=heat-tip][hidden]", state="attached")
    # pair panels beside the traces: every outcome metric with its interval, and a rating
    p.wait_for_selector("[data-testid=pair-panels] [data-testid=pair-panel]")
    panels = p.query_selector_all("[data-testid=pair-panel]")
    assert len(panels) == 4
    rows = panels[0].query_selector_all("tbody tr")
    assert len(rows) == 1 + len([o for o in options if o.startswith("o:")])
    assert rows[0].get_attribute("data-metric") == "score", "the objective's score comes first"
    ci = panels[0].query_selector("tr[data-metric=rom_deg] td:nth-child(3)").text_content()
    assert " – " in ci, ci
    first = panels[0].get_attribute("data-pair")
    panel = f'[data-testid=pair-panel][data-pair="{first}"]'
    p.select_option(f"{panel} select[name=rating]", "4")
    p.fill(f"{panel} input[name=note]", "smooth, no fighting")
    p.click(f"{panel} [data-testid=rate-pair]")
    p.wait_for_selector(
        f'[data-testid=pair-panel][data-pair="{first}"] [data-testid=pair-rating] >> text=Rated 4'
    )
    p.select_option("select[name=metric]", "o:range_deg")
    p.wait_for_selector('[data-testid=heatmap-plot][data-metric="o:range_deg"]')
    # a click on a heatmap cell toggles that pair
    p.query_selector("[data-testid=heatmap-plot]").scroll_into_view_if_needed()
    heat_cell(p, 50, 20).click()  # top-left: 50/20
    p.wait_for_selector('[data-testid=traces-plot][data-state="drawn"][data-pairs="5"]')
    assert "50-20" in p.url
    p.mouse.move(5, 5)  # no hover label in the screenshot
    p.wait_for_timeout(300)
    w.shot("task-view", docs="task-view")
    # all 49 pairs: small panels, drawn from an answer binned to about a point per pixel
    p.click("text=Select all 49")
    p.wait_for_selector('[data-testid=traces-plot][data-state="drawn"][data-pairs="49"]')
    # the first rows are one figure, the rest figures drawn as they come near the view: the
    # last is not drawn until the page is scrolled to it (docs/adr/0028)
    more = p.query_selector_all("[data-testid=traces-more-plot]")
    assert len(more) >= 2 and more[-1].get_attribute("data-state") == "waiting"
    for fig in more:
        fig.scroll_into_view_if_needed()
        p.wait_for_function("(el) => el.dataset.state === 'drawn'", arg=fig, timeout=60_000)
    assert (
        sum(int(f.get_attribute("data-pairs")) for f in more)
        + len(p.evaluate("() => document.querySelector('[data-testid=traces-plot]').exotuneFirst"))
        == 49
    )
    bands, means = signal_traces(p)
    assert all(len(t["runs"]) == 49 for t in bands + means), "every pair has its band and mean"
    assert all(max(t["runs"]) <= 400 for t in means), "binned: fewer points than 800 steps"
    asked = p.evaluate(
        """() => performance.getEntriesByType('resource').map(r => new URL(r.name))
            .filter(u => u.pathname.endsWith('/traces')).map(u => u.searchParams.get('points'))"""
    )
    assert asked and all(n is not None and int(n) <= 400 for n in asked), asked
    p.mouse.move(5, 5)
    p.wait_for_timeout(300)
    w.shot("task-view-49", docs="task-view-49")


def test_the_upload_asks_for_the_pair_only_without_threshold_columns(page, server):
    """The hint reads the server's alias table (GET /formats): a model-data header's
    ``Bi_cl_E_T`` counts as a threshold column, a header without one asks for the pair."""
    w, p = page, page.page
    sign_in(w, server, then="#/patients/1")
    no_pair = b"time,pose,biceps,triceps\n0,30,20,25\n0.05,31,21,25\n"
    model_data = (
        b"device_type,time,pose,Bi_cl_effort,Tr_op_effort,Bi_cl_E_T,Tr_op_E_T\nE,0,30,1,2,20,25\n"
    )
    p.set_input_files(
        "input[type=file]",
        files=[
            {"name": "no-pair.csv", "mimeType": "text/csv", "buffer": no_pair},
            {"name": "model.csv", "mimeType": "text/csv", "buffer": model_data},
        ],
    )
    asks = p.wait_for_selector(
        '.upload-item[data-file="no-pair.csv"] >> text=this file has no threshold columns'
    )
    assert asks.is_visible()
    p.wait_for_selector('.upload-item[data-file="model.csv"] >> text=thresholds are in the file')
    assert (
        p.get_attribute('.upload-item[data-file="no-pair.csv"] input[type=number]', "required")
        is not None
    )
    assert (
        p.get_attribute('.upload-item[data-file="model.csv"] input[type=number]', "required")
        is None
    )


def test_tablet_width(tablet, server):
    """768x1024: no sideways scrolling, panels stacked."""
    w, p = tablet, tablet.page
    sign_in(w, server, then=DEMO_TASK)
    p.wait_for_selector('[data-testid=traces-plot][data-state="drawn"]')
    p.wait_for_selector('[data-testid=heatmap-plot][data-state="drawn"]')
    assert p.evaluate("document.documentElement.scrollWidth") <= 768
    w.shot("task-view", docs="tablet-task-view")
    p.goto(server.base + "/#/patients/1")
    p.wait_for_selector("[data-testid=sessions-table]")
    assert p.evaluate("document.documentElement.scrollWidth") <= 768
    w.shot("sessions", docs="tablet-sessions")


def test_expired_sign_in_returns_to_the_page(page, server):
    """Any 401 sends the user to sign in, and afterwards back to where they were."""
    w, p = page, page.page
    sign_in(w, server, then="#/patients/1")
    p.wait_for_selector("[data-testid=sessions-table]")
    p.context.clear_cookies()  # the sign-in ends (as after the idle timeout)
    w.expect(401, "/api/v1/")
    p.click("nav.tabs >> text=Evidence: horizontal")
    p.wait_for_selector("form.signin input[name=username]")
    assert p.is_visible(".toast >> text=Your sign-in has expired")
    p.fill("input[name=username]", "admin")
    p.fill("input[name=password]", server.admin_password)
    p.keyboard.press("Enter")
    p.wait_for_selector('[data-testid=heatmap-plot][data-state="drawn"]')
    assert "#/patients/1/task/horizontal" in p.url


def test_wrong_password_is_shown(page, server):
    w, p = page, page.page
    w.expect(401, "/api/v1/auth/")
    p.goto(server.base + "/")
    p.fill("input[name=username]", "admin")
    p.fill("input[name=password]", "not-the-password")
    p.keyboard.press("Enter")
    alert = p.wait_for_selector("form.signin [role=alert]")
    assert "Sign-in failed" in alert.text_content()


def test_keyboard_only(page, server):
    """Sign in and reach a patient with the keyboard alone."""
    w, p = page, page.page
    w.expect(401, "/api/v1/auth/me")
    p.goto(server.base + "/")
    p.wait_for_selector("form.signin input[name=username]:focus")
    p.keyboard.type("admin")
    p.keyboard.press("Tab")
    p.keyboard.type(server.admin_password)
    p.keyboard.press("Enter")
    p.wait_for_selector("[data-testid=patients-table]")
    for _ in range(30):
        p.keyboard.press("Tab")
        if p.evaluate("document.activeElement.textContent") == "DEMO-001":
            break
    else:
        pytest.fail("the patient link is not reachable with Tab")
    p.keyboard.press("Enter")
    p.wait_for_selector("[data-testid=sessions-table]")
    assert p.url.endswith("#/patients/1")


PAYLOAD_CODE = '<img src=x onerror="window.__xss=1"><script>window.__xss=2</script>'[:64]
PAYLOAD_NOTES = (
    '<b>bold</b><script>window.__xss=3</script><img src=x onerror="window.__xss=4">&amp;'
)
PAYLOAD_FILE = "<img src=x onerror=window.__xss=5>.csv"  # no quotes: browsers send them as %22


def test_patient_text_is_rendered_as_text(page, server):
    """A code, notes and a file name holding markup are shown as the characters typed."""
    w, p = page, page.page
    sign_in(w, server)
    p.wait_for_selector("[data-testid=patients-table]")
    p.fill("input[name=code]", PAYLOAD_CODE)
    p.fill("textarea[name=notes]", PAYLOAD_NOTES)
    p.click("text=Create patient")
    p.wait_for_selector("[data-testid=patient-code]")
    assert p.text_content("[data-testid=patient-code]") == PAYLOAD_CODE.strip()
    assert p.text_content("[data-testid=patient-notes]") == PAYLOAD_NOTES
    p.set_input_files(
        "input[type=file]",
        files=[
            {
                "name": PAYLOAD_FILE,
                "mimeType": "text/csv",
                "buffer": good_csv(pairs=((30, 30),), episodes=1),
            }
        ],
    )
    p.click("form.upload button[type=submit]")
    p.wait_for_selector("[data-testid=sessions-table] tbody tr")
    assert PAYLOAD_FILE in p.text_content("[data-testid=sessions-table]")
    assert PAYLOAD_CODE.strip() in p.text_content("#crumbs")
    p.goto(server.base + "/#/patients?q=" + "img")
    p.wait_for_selector("[data-testid=patients-table]")
    assert PAYLOAD_CODE.strip() in p.text_content("[data-testid=patients-table]")
    assert (
        p.evaluate("document.querySelectorAll('main img, main script, main b, #crumbs img').length")
        == 0
    )
    assert p.evaluate("window.__xss") is None
    w.shot("escaped")


def test_training_can_be_cancelled(page, server):
    """A long job shows live progress and stops when cancelled."""
    w, p = page, page.page
    sign_in(w, server, then="#/patients/1/models")
    p.wait_for_selector("text=Train a model")
    p.check("input[name=scope][value=horizontal]")
    p.click("text=Training settings")
    p.fill("input[name=max_steps]", "40000")  # the cap: long enough to be caught running
    p.click("text=Start training")
    job = p.wait_for_selector('[data-testid=job][data-status="running"]', timeout=120_000)
    job_id = job.get_attribute("data-job")
    job.query_selector('button:text-is("Cancel")').click()
    p.wait_for_selector(f'[data-job="{job_id}"][data-status="cancelled"]', timeout=120_000)
    assert p.is_hidden(f'[data-job="{job_id}"] button:text-is("Cancel")')
    assert p.text_content(f'[data-job="{job_id}"] .badge') == "Cancelled"


FAKE_RECOMMENDATION = {
    "items": [
        {
            "task": "vertical",
            "biceps_threshold": 22.0,
            "triceps_threshold": 31.0,
            "confidence": 0.6,
            "fqe": {
                "model_id": 99,
                "value": {"mean": 0.412, "ci_low": 0.3, "ci_high": 0.5},
                "value_at": [20.0, 30.0],
                "best": {
                    "biceps_threshold": 25.0,
                    "triceps_threshold": 30.0,
                    "value": {"mean": 0.5, "ci_low": 0.4, "ci_high": 0.6},
                },
                "definition": "fitted Q evaluation with the thresholds held at the pair",
            },
            "support": {
                "nearest_recorded": [20.0, 30.0],
                "episodes_there": 0,
                "episodes_at_nearest": 10,
                "never_recorded": True,
            },
            "alternatives": [{"biceps_threshold": 20.0, "triceps_threshold": 30.0, "value": 0.31}],
            "value": 0.33,
            "definitions": {"confidence": "share of replicates that agree"},
            "evaluation": {
                "held_out": True,
                "n_episodes": 12,
                "n_transitions": 9000,
                "td_error": 0.0123,
                "average_value": 3.1,
                "rank_correlation": 0.8,
                "per_pair": [],
                "method": "Offline evaluation only: <b>no</b> new sessions.",
            },
            "model_id": 99,
            "model_scope": "combined",
            "created_at": "2026-01-20T10:00:00Z",
            "stale": True,
        }
    ]
}


def test_recommendation_card_marks_a_never_recorded_pair(page, server):
    """The card in the contract's shape: never-recorded mark, stale, evaluation in words."""
    import json

    w, p = page, page.page
    p.route(
        "**/api/v1/patients/1/recommendations*",
        lambda route: route.fulfill(
            status=200, content_type="application/json", body=json.dumps(FAKE_RECOMMENDATION)
        ),
    )
    sign_in(w, server, then="#/patients/1/recommendations")
    card = p.wait_for_selector('[data-testid=recommendation][data-task="vertical"]')
    text = card.text_content()
    assert "Never recorded" in card.query_selector("[data-testid=never-recorded]").text_content()
    assert "Nearest recorded pair: 20/30 (10 episodes)" in text
    assert "stale" in text and "60%" in text
    assert "12 held-out episodes" in text
    assert "TD error" not in text and "td error0.0123" in text  # the training's figures: details
    assert "combined over all tasks" in text
    fqe = card.query_selector("[data-testid=fqe]").text_content()
    assert "rates the nearest recorded pair 20/30 at 0.412" in fqe and "best pair is 25/30" in fqe
    assert "not used to choose it" in fqe
    p.click("text=Method, in full")
    assert p.is_visible("text=Offline evaluation only: <b>no</b> new sessions.")
    w.shot("never-recorded")


def test_sign_out(page, server):
    w, p = page, page.page
    sign_in(w, server)
    p.wait_for_selector("[data-testid=patients-table]")
    p.click("#signout")
    p.wait_for_selector("form.signin input[name=username]")
    w.expect(401, "/api/v1/")
    p.goto(server.base + "/#/patients/1")
    p.reload()
    p.wait_for_selector("form.signin input[name=username]")
    assert p.is_hidden("[data-testid=signed-in-user]")


def test_task_is_prefilled_from_a_file_name_suffix(page, server):
    """A file named ..._Push.csv pre-fills the task (for the clinician to confirm); the
    upload sends what the field holds."""
    w, p = page, page.page
    sign_in(w, server)
    p.wait_for_selector("[data-testid=patients-table]")
    p.fill("input[name=code]", "P-SUFFIX")
    p.click("text=Create patient")
    p.wait_for_selector("[data-testid=patient-code]")
    assert p.input_value("input[name=task]") == ""
    csv = good_csv(pairs=((30, 30),), episodes=1)
    p.set_input_files(
        "input[type=file]",
        files=[{"name": "P03_0412_Push.csv", "mimeType": "text/csv", "buffer": csv}],
    )
    assert p.input_value("input[name=task]") == "push"
    assert "P03_0412_Push.csv" in p.text_content("[data-testid=task-hint]")
    # the clinician's own choice is never overwritten by a later file
    p.fill("input[name=task]", "eating")
    assert p.text_content("[data-testid=task-hint]") == ""
    p.set_input_files(
        "input[type=file]",
        files=[{"name": "P03_0413_V.csv", "mimeType": "text/csv", "buffer": csv + b"\n"}],
    )
    assert p.input_value("input[name=task]") == "eating"
    p.click("form.upload button[type=submit]")
    p.wait_for_selector("[data-testid=sessions-table] tbody tr")
    assert "eating" in p.text_content("[data-testid=sessions-table]")


def test_recommendation_card_from_the_estimate(page, server):
    """The demo's card: the pair, what changes against the current setting, flags in words,
    the confidence and what it means, and the objective changed from the card."""
    w, p = page, page.page
    sign_in(w, server, then="#/patients/1/recommendations")
    sel = '[data-testid=recommendation][data-task="vertical"]'
    card = p.wait_for_selector(sel, timeout=180_000)  # the first estimate of both tasks
    rows = card.query_selector_all("[data-testid=changes] tbody tr")
    assert [r.get_attribute("data-metric") for r in rows] == [
        "effort_mean",
        "low_drive_motion",
        "range_deg",
    ]
    text = card.text_content()
    assert "No setting has been recorded as applied" in text
    from backend.recommendations.answer import CONFIDENCE_DEFINITION

    assert CONFIDENCE_DEFINITION in text  # the one sentence, as in the report and FHIR
    assert "score units" not in text
    # the objective names a metric as the card's row does
    assert re.search(r"motion not driven 0\.\d", text) and "low drive motion" not in text, text
    assert "Balanced (default)" in text and "No model trained yet" in text
    assert (
        "edge of what was recorded: record"
        in card.query_selector("[data-testid=flags]").text_content()
    )
    # the current setting: recorded by hand, then the card compares against it
    card.query_selector("details.advanced summary").click()
    card.query_selector("details.advanced input[type=number]").fill("35")
    card.query_selector_all("details.advanced input[type=number]")[1].fill("35")
    card.query_selector("details.advanced button[type=submit]").click()
    p.wait_for_selector(f"{sel} [data-testid=changes] >> text=Now (35/35)", timeout=60_000)
    changes = p.text_content(f"{sel} [data-testid=changes]")
    assert "better" in changes or "worse" in changes
    # a difference that rounds to zero has no sign or verdict (the card's own function, with
    # two values 0.04 apart: the card shows one decimal)
    assert "−0 " not in changes and "-0 " not in changes, changes
    zero = p.evaluate(
        """async () => {
            const main = document.querySelector("script[type=module]").src;
            const m = await import(new URL("./views/recommendations.js", main).href);
            const c = {name: "low_drive_motion", unit: "°/min", better: "lower"};
            return m.changeWords(c, {mean: 2.01}, {mean: 2.05}, {}, {}).textContent;
        }"""
    )
    assert zero == "0 °/min (no difference at this precision)", zero
    # who set it: the user's name, on the card and in the history, never the actor id
    last = p.text_content(f"{sel} [data-testid=last-applied]")
    assert "set manually by admin" in last and "user:" not in last, last
    p.wait_for_selector("[data-testid=applied-table] tbody tr")
    by = p.eval_on_selector_all(
        "[data-testid=applied-table] tbody tr td:last-child", "els => els.map(e => e.textContent)"
    )
    assert by == ["admin"], by
    w.shot("recommendation", docs="recommendation")
    # the objective, changed on the card: saved, then the card is recomputed with it
    p.select_option(f"{sel} [data-testid=objective-preset]", "least_effort")
    p.click(f"{sel} [data-testid=objective-save]")
    p.wait_for_selector(f"{sel} [data-testid=objective] >> text=Least effort", timeout=180_000)
    p.select_option(f"{sel} [data-testid=objective-preset]", "balanced")  # as it was
    p.click(f"{sel} [data-testid=objective-save]")
    p.wait_for_selector(
        f"{sel} [data-testid=objective] >> text=Balanced (default)", timeout=180_000
    )


def test_a_list_that_cannot_be_loaded_says_why_in_its_place(page, server):
    """The sessions card and the policy view load through one helper (ui.loadInto): a failed
    list shows the API's error where the list would be, the card keeping its heading."""
    import json

    w, p = page, page.page
    refusal = {
        "errors": [{"code": "invalid", "message": "the list is refused on purpose"}],
        "request_id": "req-test",
    }

    def refuse(route):
        if route.request.method != "GET":
            return route.fallback()
        return route.fulfill(status=422, content_type="application/json", body=json.dumps(refusal))

    p.route(re.compile(r".*/api/v1/patients/1/sessions(\?.*)?$"), refuse)
    w.expect(422, "/api/v1/patients/1/sessions")
    sign_in(w, server, then="#/patients/1")
    card = p.wait_for_selector("section[aria-labelledby=sess-h]:has(.banner-error)")
    assert card.query_selector("#sess-h").text_content() == "Sessions"
    text = card.text_content()
    assert "The sessions could not be loaded" in text
    assert "the list is refused on purpose" in text and "Request id req-test" in text
    assert card.query_selector(".loading") is None

    p.goto(server.base + "/#/patients/1/policy")
    banner = p.wait_for_selector(
        ".banner-error:has-text('The models or sessions could not be loaded')"
    )
    assert "the list is refused on purpose" in banner.text_content()
    assert p.query_selector("[data-testid=policy-plot]") is None


def test_a_message_belongs_to_the_page_it_came_from(page, server):
    """An error shown on one page is gone when another page opens (it would cover that
    page's own controls); the expired sign-in's notice survives the move to sign in."""
    w, p = page, page.page
    sign_in(w, server, then="#/patients/1/recommendations")
    sel = '[data-testid=recommendation][data-task="vertical"]'
    card = p.wait_for_selector(sel, timeout=180_000)
    card.query_selector("details.advanced summary").click()
    for box in card.query_selector_all("details.advanced input[type=number]"):
        box.fill("")  # no thresholds
    card.query_selector("details.advanced button[type=submit]").click()
    p.wait_for_selector(".toast-error >> text=Check the thresholds")
    p.click("a.brand")  # another page: the patient list
    p.wait_for_selector("[data-testid=patients-table]")
    assert p.query_selector(".toast-error") is None

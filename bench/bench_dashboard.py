"""Dashboard benchmark: the demo patient's task view in headless Chromium (Debian's).

    .venv/bin/python bench/bench_dashboard.py [--repeat N]

Starts ``exotune serve --demo`` on a free loopback port and measures, from navigation
to ``/#/patients/1/task/vertical?pairs=...``, two milestones (docs/adr/0021):

- heatmap and card visible: the heatmap drawn (SVG, ``data-state="drawn"``) and the
  recommendation's line (``task-recommendation``) filled;
- traces interactive: the selected pairs' traces drawn by Plotly (``data-state="drawn"``
  on a ``.js-plotly-plot``) with its mode bar's image download present: all of them, or
  for more than three rows of panels the first figure's (the rows at the top; the rest are
  figures drawn as they come near the view, docs/adr/0028: after the milestones of a cold
  load each is scrolled to in turn and the time to draw them all is reported too). On the
  code before 2026-12-24 (SVG traces, no Plotly: docs/adr/0014) the traces' ``data-state``
  alone, so that the same bench measures before and after;

in these cases:

- cold: a fresh browser profile (empty HTTP cache, no compiled-code cache) per run;
- warm: the same profile, third visit (HTTP cache and V8's code cache warm: Chromium
  keeps compiled code of a script from its second run on), the case of a clinician who
  used the dashboard before. Profiles are persistent ones on disk, not incognito
  contexts, which keep no code cache and would make every visit a cold one;

for four selected pairs and for all 49; the bytes transferred on a cold load (encoded
sizes as sent, with compression on) and the JavaScript the page loaded to draw the task
view (decoded sizes: what the browser parses). Then, in fresh profiles, the sign-in page
(no credentials) and the patient list and a patient's page (signed in) are opened and
left until the network is idle (500 ms without traffic): none of them may fetch Plotly.

Targets, cold: heatmap and card visible, 4 pairs at most 1.5 s; traces interactive,
4 pairs at most 2.5 s and 49 pairs at most 3.5 s; 4 pairs at most 2.5 MB transferred;
at most 1.7 MB of JavaScript for the task view; no Plotly on a page without charts.
Prints markdown tables (with the load average before and after), writes
bench/out/dashboard.json; exits with status 1 when a target is missed.

Credentials: an API key made with ``exotune apikey create``, sent as a bearer header,
so the measurement does not depend on the sign-in form.
"""

from __future__ import annotations

import argparse
import contextlib
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))
from bench.common import machine, server  # noqa: E402

CHROMIUM = os.environ.get("EXOTUNE_CHROMIUM", "/usr/bin/chromium")
ARGS = [
    "--no-sandbox",
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-gpu",
]
FOUR = ["20-25", "30-30", "40-35", "50-50"]
ALL = [f"{b}-{t}" for b in range(20, 55, 5) for t in range(20, 55, 5)]
# (heatmap and card visible, traces interactive) per selection, cold, s; None: no target
TARGETS = {"4 pairs": (1.5, 2.5), "49 pairs": (None, 3.5)}
BYTES_TARGET = 2.5e6
JS_TARGET = 1.7e6
NO_CHART_PAGES = {  # label: (hash route, signed in, selector that shows the page is there)
    "sign-in page": ("", False, "form.signin input[name=username]"),
    "patient list": ("#/patients", True, "[data-testid=patients-table]"),
    "patient page": ("#/patients/1", True, "[data-testid=sessions-table]"),
}
SCOPES = ["patients:read", "sessions:read", "models:read", "recommendations:read", "policy:read"]


def stop_leftovers(data_dir: Path) -> None:
    """End processes still running on this benchmark's data directory (the server's worker).

    A safety net: ``exotune serve``'s embedded workers are killed with it
    (``backend.training.worker._die_with_parent``), but anything they started, or a server
    that did not end, must not load the next run. Only processes whose environment names
    this run's data directory are touched.
    """
    import signal

    mine = []
    for proc in Path("/proc").iterdir():
        if not proc.name.isdigit():
            continue
        try:
            env = (proc / "environ").read_bytes().split(b"\0")
        except OSError:
            continue
        if f"EXOTUNE_DATA_DIR={data_dir}".encode() in env:
            mine.append(int(proc.name))
    for sig in (signal.SIGTERM, signal.SIGKILL):
        for pid in mine:
            with contextlib.suppress(ProcessLookupError):
                os.kill(pid, sig)
        time.sleep(2)


def api_key(data_dir: Path) -> str:
    cmd = [sys.executable, "-m", "backend.cli", "apikey", "create", "bench-dashboard"]
    for s in SCOPES:
        cmd += ["--scope", s]
    env = {**os.environ, "EXOTUNE_DATA_DIR": str(data_dir)}
    out = subprocess.run(cmd, cwd=ROOT, env=env, capture_output=True, text=True, check=True)
    for line in (out.stdout + out.stderr).splitlines():
        for word in line.split():
            if word.startswith("exk_"):
                return word
    raise RuntimeError(f"no key in: {out.stdout} {out.stderr}")


TIMELINE_JS = """() => {
  const out = {};
  // a view's first drawing (a later mark is a redraw, e.g. the heatmap's star once the
  // recommendation arrives)
  for (const m of performance.getEntriesByType('mark')) {
    const k = m.name.replace('exotune:', '');
    if (!(k in out)) out[k] = m.startTime;
  }
  for (const r of performance.getEntriesByType('resource')) {
    const key = r.name.includes('/summary') ? 'summary' : r.name.includes('/traces') ? 'traces'
      : r.name.includes('/outcomes') ? 'outcomes'
      : r.name.includes('/vendor/') && r.name.includes('plotly') ? 'plotly'
      : r.name.includes('/recommendations') ? 'recommendations'
      : r.name.includes('/auth/me') ? 'auth/me' : r.name.endsWith('/js/main.js') ? 'main.js' : null;
    if (key) { out[key + ' request'] = r.startTime; out[key + ' answer'] = r.responseEnd; }
  }
  return out;
}"""


JS_BYTES_JS = """() => performance.getEntriesByType('resource')
  .filter(r => new URL(r.name).pathname.endsWith('.js'))
  .reduce((n, r) => n + r.decodedBodySize, 0)"""
PLOTLY_FETCHES_JS = """() => performance.getEntriesByType('resource')
  .map(r => r.name).filter(n => n.toLowerCase().includes('plotly'))"""


# Per signal, bands then means: how many pairs have a drawn trace (a finite point), and how
# many pairs the traces' first figure holds (all of them before docs/adr/0028). Plotly's
# figure data (``el.data``, its ``meta``), or on the code before the SVG paths.
DRAWN_JS = """() => { const el = document.querySelector('[data-testid=traces-plot]');
  const n = el.exotuneFirst ? el.exotuneFirst.length : Number(el.dataset.pairs);
  return [n, ...[true, false].flatMap(band => ['angle', 'biceps', 'triceps'].map(signal => el.data
    ? el.data.filter(t => t.meta && t.meta.signal === signal && t.meta.band === band
        && t.y.some(v => typeof v === 'number' && isFinite(v))).length
    : [...el.querySelectorAll(`path[data-signal=${signal}][data-band=${band}]`)]
        .filter(e => /^M-?[0-9]/.test(e.getAttribute('d') || '')).length))]; }"""
# The figures after the first (docs/adr/0028), each scrolled into view in turn: seconds from
# the scroll until it is drawn, summed; 0 when there are none.
REST_JS = """async () => { const figs = [...document.querySelectorAll('[data-testid=traces-more-plot]')];
  let total = 0;
  for (const f of figs) {
    const t0 = performance.now();
    f.scrollIntoView();
    while (f.dataset.state !== 'drawn') {
      if (f.dataset.state === 'error') throw new Error('a figure could not be drawn');
      await new Promise(r => setTimeout(r, 20));
    }
    total += performance.now() - t0;
  }
  return [figs.length, total / 1000]; }"""
DOWNLOAD = '.modebar-btn[data-title="Download plot as a PNG"]'
# Run in every page before its scripts: when each milestone's element first appears (ms from
# navigation), seen by a MutationObserver as the DOM changes, so that a main thread busy with
# Plotly does not delay the reading as the benchmark's own polling would be.
MILESTONES_JS = """(() => {
  const seen = window.__exotuneSeen = {};
  const checks = {
    heatmap: '[data-testid=heatmap-plot][data-state="drawn"]',
    card: '[data-testid=task-recommendation] p',
    traces: '[data-testid=traces-plot][data-state="drawn"]',
    modebar: '[data-testid=traces-plot].js-plotly-plot DOWNLOAD',
  };
  const look = () => {
    for (const [k, sel] of Object.entries(checks)) {
      if (!(k in seen) && document.querySelector(sel)) seen[k] = performance.now();
    }
  };
  new MutationObserver(look).observe(document, { subtree: true, childList: true, attributes: true,
    attributeFilter: ['data-state'] });
})();""".replace("DOWNLOAD", DOWNLOAD)


def load(
    page,
    base: str,
    pairs: list[str],
    timeline: list | None = None,
    js: list | None = None,
    rest: list | None = None,
) -> tuple[float, float, int]:
    """Navigate and wait for the two milestones; (heatmap and card s, traces s, bytes received),
    seconds from navigation as the page saw them (``MILESTONES_JS``).

    ``timeline``: gets the page's milestones (ms from navigation: requests, answers,
    Plotly ready, summary handled, heatmap, card and traces drawn). ``js``: gets the
    decoded bytes of the JavaScript files the page loaded. ``rest``: gets the seconds the
    figures after the first took to draw, each scrolled to in turn (``REST_JS``), when there
    are any.
    """
    received = [0]
    cdp = page.context.new_cdp_session(page)
    cdp.send("Network.enable")
    cdp.on(
        "Network.loadingFinished",
        lambda e: received.__setitem__(0, received[0] + e["encodedDataLength"]),
    )
    url = f"{base}/#/patients/1/task/vertical?pairs={','.join(pairs)}"
    page.goto("about:blank")
    page.goto(url)
    page.wait_for_selector('[data-testid=heatmap-plot][data-state="drawn"]', timeout=60_000)
    page.wait_for_selector("[data-testid=task-recommendation] p", timeout=60_000)
    traces = f'[data-testid=traces-plot][data-state="drawn"][data-pairs="{len(pairs)}"]'
    page.wait_for_selector(traces, timeout=60_000)
    plotly = bool(page.evaluate(PLOTLY_FETCHES_JS))
    if plotly:  # Plotly's traces: drawn, and the mode bar there
        page.wait_for_selector(f"{traces}.js-plotly-plot {DOWNLOAD}", state="attached")
    seen = page.evaluate("window.__exotuneSeen")
    first = max(seen["heatmap"], seen["card"]) / 1000
    dt = (max(seen["traces"], seen["modebar"]) if plotly else seen["traces"]) / 1000
    first_n, *drawn = page.evaluate(DRAWN_JS)
    # a band and a mean drawn per signal and pair of the first figure (all pairs, or the rows
    # at the top of many: docs/adr/0028)
    assert 0 < first_n <= len(pairs) and drawn == [first_n] * 6, (first_n, drawn)
    if timeline is not None:
        timeline.append(page.evaluate(TIMELINE_JS))
    if js is not None:
        js.append(page.evaluate(JS_BYTES_JS))
    if rest is not None:
        n_more, seconds = page.evaluate(REST_JS)
        if n_more:
            rest.append(seconds)
    cdp.detach()
    return first, dt, received[0]


def no_chart_page(page, base: str, route: str, selector: str) -> list[str]:
    """Open a page without charts, wait until the network is idle; the Plotly URLs fetched."""
    page.goto(f"{base}/{route}")
    page.wait_for_selector(selector, timeout=60_000)
    page.wait_for_load_state("networkidle", timeout=60_000)
    return page.evaluate(PLOTLY_FETCHES_JS) + (
        ["window.Plotly"] if page.evaluate("typeof window.Plotly") != "undefined" else []
    )


def main() -> None:
    ap = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    ap.add_argument("--repeat", type=int, default=5)
    args = ap.parse_args()
    from playwright.sync_api import sync_playwright

    results: dict = {
        "machine": machine(),
        "chromium": CHROMIUM,
        "load_average_before": os.getloadavg(),
        "runs": {},
        "no_chart_pages": {},
    }
    with tempfile.TemporaryDirectory() as tmp:
        data_dir = Path(tmp) / "data"
        with server(data_dir=data_dir, demo=True) as (base, _proc), sync_playwright() as pw:
            key = api_key(data_dir)
            profiles = Path(tmp) / "profiles"

            def context(n: int | str, signed_in: bool = True):
                c = pw.chromium.launch_persistent_context(
                    profiles / str(n),
                    executable_path=CHROMIUM,
                    args=ARGS,
                    headless=True,
                    viewport={"width": 1280, "height": 800},
                    extra_http_headers={"Authorization": f"Bearer {key}"} if signed_in else {},
                )
                c.add_init_script(MILESTONES_JS)
                return c

            # One throw-away load: the server's first requests (imports, caches) are not measured.
            # Every visit is left until the network is idle before the next one starts: the
            # view's later requests (the proposals card's acquisition, the recommendation) would
            # otherwise still hold the server's CPU while the next cold load is timed.
            c = context(0)
            results["chromium_version"] = c.browser.version if c.browser else "?"
            warmup = c.pages[0] if c.pages else c.new_page()
            load(warmup, base, FOUR)
            warmup.wait_for_load_state("networkidle", timeout=120_000)
            c.close()
            n = 0
            for label, pairs in (("4 pairs", FOUR), ("49 pairs", ALL)):
                cold, cold_first, cold_bytes, warm, warm_first = [], [], [], [], []
                cold_tl, warm_tl, cold_js, cold_rest = [], [], [], []
                for _ in range(args.repeat):
                    n += 1
                    c = context(n)
                    page = c.pages[0] if c.pages else c.new_page()
                    first, dt, nbytes = load(page, base, pairs, cold_tl, cold_js, cold_rest)
                    cold_first.append(first)
                    cold.append(dt)
                    cold_bytes.append(nbytes)
                    load(page, base, pairs)
                    first, dt, _ = load(page, base, pairs, warm_tl)  # third visit: V8's code cache
                    warm_first.append(first)
                    warm.append(dt)
                    page.wait_for_load_state("networkidle", timeout=120_000)
                    c.close()
                results["runs"][label] = {
                    "cold_first_s": cold_first,
                    "cold_s": cold,
                    "warm_first_s": warm_first,
                    "warm_s": warm,
                    "cold_bytes": cold_bytes,
                    "cold_first_median_s": statistics.median(cold_first),
                    "cold_median_s": statistics.median(cold),
                    "warm_first_median_s": statistics.median(warm_first),
                    "warm_median_s": statistics.median(warm),
                    "bytes_median": statistics.median(cold_bytes),
                    "cold_js_bytes": cold_js,
                    "js_bytes_median": statistics.median(cold_js),
                    "target_first_s": TARGETS[label][0],
                    "target_s": TARGETS[label][1],
                    "cold_rest_s": cold_rest,
                    "cold_timeline_ms": cold_tl,
                    "warm_timeline_ms": warm_tl,
                }
            for label, (route, signed_in, selector) in NO_CHART_PAGES.items():
                c = context(f"no-chart-{len(results['no_chart_pages'])}", signed_in)
                page = c.pages[0] if c.pages else c.new_page()
                results["no_chart_pages"][label] = no_chart_page(page, base, route, selector)
                c.close()

        stop_leftovers(data_dir)
    results["load_average_after"] = os.getloadavg()

    out = ROOT / "bench" / "out"
    out.mkdir(parents=True, exist_ok=True)
    (out / "dashboard.json").write_text(json.dumps(results, indent=2))
    print(
        f"Dashboard task view, demo patient, Chromium {results['chromium_version']} headless, 1280x800; {results['machine']}"
    )
    la0, la1 = results["load_average_before"], results["load_average_after"]
    print(
        f"median of {args.repeat} runs; load average (1, 5, 15 min) before "
        f"{la0[0]:.2f} {la0[1]:.2f} {la0[2]:.2f}, after {la1[0]:.2f} {la1[1]:.2f} {la1[2]:.2f}\n"
    )
    missed = []

    def mark(v: float, t: float, what: str, fmt: str = "{:.2f}") -> str:
        if v <= t:
            return fmt.format(v)
        missed.append(what)
        return fmt.format(v) + " (over)"

    print(
        "| selection | heatmap and card, cold (s) | target (s) | traces interactive, cold (s) "
        "| target (s) | heatmap and card, warm (s) | traces interactive, warm (s) "
        "| bytes, cold (MB) | byte target (MB) | JavaScript to draw (MB, uncompressed) | target (MB) |"
    )
    print("| --- " * 11 + "|")
    for label, r in results["runs"].items():
        four = label == "4 pairs"
        nbytes = r["bytes_median"] / 1e6
        t_first = r["target_first_s"]
        first = (
            mark(r["cold_first_median_s"], t_first, f"{label} heatmap and card cold")
            if t_first
            else f"{r['cold_first_median_s']:.2f}"
        )
        print(
            f"| {label} | {first} | {t_first or '–'} "
            f"| {mark(r['cold_median_s'], r['target_s'], f'{label} traces cold')} | {r['target_s']} "
            f"| {r['warm_first_median_s']:.2f} | {r['warm_median_s']:.2f} "
            f"| {mark(nbytes, BYTES_TARGET / 1e6, f'{label} bytes') if four else f'{nbytes:.2f}'} "
            f"| {BYTES_TARGET / 1e6 if four else '–'} "
            f"| {mark(r['js_bytes_median'] / 1e6, JS_TARGET / 1e6, f'{label} JavaScript')} "
            f"| {JS_TARGET / 1e6} |"
        )
    for label, r in results["runs"].items():
        if r["cold_rest_s"]:
            print(
                f"\n{label}, cold: the figures after the first, each scrolled into view in turn, "
                f"drawn in {statistics.median(r['cold_rest_s']):.2f} s in all (median; "
                + ", ".join(f"{v:.2f}" for v in r["cold_rest_s"])
                + ")"
            )
    print("\nPlotly fetched by pages without charts (fresh profile, until the network is idle):\n")
    print("| page | Plotly fetched |")
    print("| --- | --- |")
    for label, fetched in results["no_chart_pages"].items():
        if fetched:
            missed.append(f"Plotly on the {label}")
        print(f"| {label} | {', '.join(fetched) + ' (over)' if fetched else 'none'} |")

    print("\nMilestones, median ms from navigation (what the time is spent on):\n")
    keys = [
        "main.js answer",
        "auth/me answer",
        "summary answer",
        "outcomes answer",
        "recommendations answer",
        "traces answer",
        "plotly answer",
        "heatmap-drawn",
        "card-drawn",
        "plotly-ready",
        "traces-drawn",
    ]
    print("| selection, visit | " + " | ".join(keys) + " |")
    print("| --- " * (len(keys) + 1) + "|")
    for label, r in results["runs"].items():
        for visit in ("cold", "warm"):
            tl = r[f"{visit}_timeline_ms"]
            cells = [
                f"{statistics.median([t[k] for t in tl if k in t]):.0f}"
                if any(k in t for t in tl)
                else "–"
                for k in keys
            ]
            print(f"| {label}, {visit} | " + " | ".join(cells) + " |")
    if missed:
        print("\nmissed: " + "; ".join(missed))
        sys.exit(1)


if __name__ == "__main__":
    main()

"""Dashboard benchmark: the demo patient's task view in headless Chromium (Debian's).

    .venv/bin/python bench/bench_dashboard.py [--repeat N]

Starts ``exotune serve --demo`` on a free loopback port and measures, from navigation
to ``/#/patients/1/task/vertical?pairs=...`` until the heatmap and the selected pairs'
traces are drawn (the plot divs' ``data-state="drawn"``, set after ``Plotly.react``
resolved):

- cold: a fresh browser profile (empty HTTP cache, no compiled-code cache) per run;
- warm: the same profile, third visit (HTTP cache and V8's code cache warm: Chromium
  keeps compiled code of a script from its second run on), the case of a clinician who
  used the dashboard before. Profiles are persistent ones on disk, not incognito
  contexts, which keep no code cache and would make every visit a cold one for Plotly;

for four selected pairs and for all 49; and the bytes transferred on a cold load
(encoded sizes as sent, with compression on). Targets: 4 pairs at most 1.5 s and
2.5 MB; 49 pairs at most 3 s. Prints a markdown table, writes bench/out/dashboard.json.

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
TARGETS = {"4 pairs": 1.5, "49 pairs": 3.0}
BYTES_TARGET = 2.5e6
SCOPES = ["patients:read", "sessions:read", "models:read", "recommendations:read", "policy:read"]


def stop_leftovers(data_dir: Path) -> None:
    """End processes still running on this benchmark's data directory (the server's worker).

    ``exotune serve`` leaves its embedded worker running when it is terminated; only
    processes whose environment names this run's data directory are touched.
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
  for (const m of performance.getEntriesByType('mark')) out[m.name.replace('exotune:', '')] = m.startTime;
  for (const r of performance.getEntriesByType('resource')) {
    const key = r.name.includes('/summary') ? 'summary' : r.name.includes('/traces') ? 'traces'
      : r.name.includes('/vendor/plotly') ? 'plotly' : null;
    if (key) { out[key + ' request'] = r.startTime; out[key + ' answer'] = r.responseEnd; }
  }
  return out;
}"""


def load(page, base: str, pairs: list[str], timeline: list | None = None) -> tuple[float, int]:
    """Navigate and wait until both plots are drawn; (seconds, bytes received).

    ``timeline``: gets the page's milestones (ms from navigation: requests, answers,
    Plotly ready, summary handled, heatmap and traces drawn).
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
    t0 = time.perf_counter()
    page.goto(url)
    page.wait_for_selector('[data-testid=heatmap-plot][data-state="drawn"]', timeout=60_000)
    page.wait_for_selector(
        f'[data-testid=traces-plot][data-state="drawn"][data-pairs="{len(pairs)}"]', timeout=60_000
    )
    dt = time.perf_counter() - t0
    n_traces = page.evaluate("document.querySelector('[data-testid=traces-plot]').data.length")
    assert n_traces == 6 * len(pairs), n_traces
    if timeline is not None:
        timeline.append(page.evaluate(TIMELINE_JS))
    cdp.detach()
    return dt, received[0]


def main() -> None:
    ap = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    ap.add_argument("--repeat", type=int, default=5)
    args = ap.parse_args()
    from playwright.sync_api import sync_playwright

    results: dict = {"machine": machine(), "chromium": CHROMIUM, "runs": {}}
    with tempfile.TemporaryDirectory() as tmp:
        data_dir = Path(tmp) / "data"
        with server(data_dir=data_dir, demo=True) as (base, _proc), sync_playwright() as pw:
            key = api_key(data_dir)
            profiles = Path(tmp) / "profiles"

            def context(n: int):
                return pw.chromium.launch_persistent_context(
                    profiles / str(n),
                    executable_path=CHROMIUM,
                    args=ARGS,
                    headless=True,
                    viewport={"width": 1280, "height": 800},
                    extra_http_headers={"Authorization": f"Bearer {key}"},
                )

            # One throw-away load: the server's first requests (imports, caches) are not measured.
            c = context(0)
            results["chromium_version"] = c.browser.version if c.browser else "?"
            load(c.pages[0] if c.pages else c.new_page(), base, FOUR)
            c.close()
            n = 0
            for label, pairs in (("4 pairs", FOUR), ("49 pairs", ALL)):
                cold, cold_bytes, warm, cold_tl, warm_tl = [], [], [], [], []
                for _ in range(args.repeat):
                    n += 1
                    c = context(n)
                    page = c.pages[0] if c.pages else c.new_page()
                    dt, nbytes = load(page, base, pairs, cold_tl)
                    cold.append(dt)
                    cold_bytes.append(nbytes)
                    load(page, base, pairs)
                    dt, _ = load(page, base, pairs, warm_tl)  # third visit: V8's code cache
                    warm.append(dt)
                    c.close()
                results["runs"][label] = {
                    "cold_s": cold,
                    "warm_s": warm,
                    "cold_bytes": cold_bytes,
                    "cold_median_s": statistics.median(cold),
                    "warm_median_s": statistics.median(warm),
                    "bytes_median": statistics.median(cold_bytes),
                    "target_s": TARGETS[label],
                    "cold_timeline_ms": cold_tl,
                    "warm_timeline_ms": warm_tl,
                }

        stop_leftovers(data_dir)

    out = ROOT / "bench" / "out"
    out.mkdir(parents=True, exist_ok=True)
    (out / "dashboard.json").write_text(json.dumps(results, indent=2))
    print(
        f"Dashboard task view, demo patient, Chromium {results['chromium_version']} headless, 1280x800; {results['machine']}"
    )
    print(f"median of {args.repeat} runs\n")
    print(
        "| selection | cold load (s) | warm load (s) | target (s) | bytes, cold (MB) | byte target (MB) |"
    )
    print("| --- | --- | --- | --- | --- | --- |")
    for label, r in results["runs"].items():
        mark = lambda v, t: f"{v:.2f}" + ("" if v <= t else " (over)")  # noqa: E731
        print(
            f"| {label} | {mark(r['cold_median_s'], r['target_s'])} | {mark(r['warm_median_s'], r['target_s'])} "
            f"| {r['target_s']} | {r['bytes_median'] / 1e6:.2f} | {BYTES_TARGET / 1e6 if label == '4 pairs' else '–'} |"
        )

    print("\nMilestones, median ms from navigation (what the time is spent on):\n")
    keys = [
        "plotly answer",
        "plotly-ready",
        "summary request",
        "summary answer",
        "traces answer",
        "traces-drawn",
        "heatmap-drawn",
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


if __name__ == "__main__":
    main()

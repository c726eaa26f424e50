// The task view, the evidence: a per-pair metric over the threshold grid, and for the
// selected pairs the angle, biceps and triceps traces with 95% bands (paper Figs. 6 and 7).

import * as api from "../api.js";
import * as charts from "../charts.js";
import { fmt, h, metricName, pairKey, plural, replace } from "../dom.js";
import { onLeave, updateQuery, viewSignal } from "../state.js";
import { empty, errorBlock, field, loading, showError } from "../ui.js";
import { nextCard } from "./next.js";
import { patientShell } from "./shell.js";

// The summary's own quantities. Range of motion and SPARC are outcome metrics (range_deg,
// sparc), listed once, from the outcomes answer with every other outcome metric.
export const METRICS = {
  score: { label: "Objective score", digits: 2, better: "higher", note: "the patient's objective for this task, which the recommendation ranks: the pair's expected score from all the episodes (neighbouring pairs share what they show), with its 95% interval, the same number the recommendation and the report show (0 is a typical patient)" },
  biceps_mean: { label: "Mean biceps effort", digits: 1, better: "lower", note: "0–100; lower means less effort for the patient" },
  triceps_mean: { label: "Mean triceps effort", digits: 1, better: "lower", note: "0–100; lower means less effort for the patient" },
  moving_share: { label: "Moving share (%)", digits: 0, scale: 100, note: "share of the time the elbow was moving" },
  episodes: { label: "Episodes", digits: 0, note: "recorded episodes per pair" },
  paper_reward_mean: { label: "Paper's reward (not the objective)", digits: 2, better: "higher", note: "the reward of the paper's offline training, which pays for effort: shown for comparison, not what exotune recommends by" },
};
const UNIT_DISPLAY = {
  share: { unit: "%", scale: 100, digits: 0 },
  deg: { unit: "°", digits: 0 },
  "deg/min": { unit: "°/min", digits: 0 },
  "1/min": { unit: "/min", digits: 1 },
  s: { unit: "s", digits: 2 },
  "1": { unit: "", digits: 2 },
  "effort units": { unit: "effort", digits: 1 },
};

/** A display entry for each metric of the outcomes registry (keyed "o:<name>"). */
export function outcomeMetrics(registry) {
  const out = {};
  for (const m of registry || []) {
    const d = UNIT_DISPLAY[m.unit] || { unit: m.unit, digits: 2 };
    const name = metricName(m.name);
    out[`o:${m.name}`] = {
      label: `${name}${d.unit ? ` (${d.unit})` : ""}`,
      digits: d.digits, scale: d.scale, better: m.direction, name: m.name,
      note: m.definition.replace(/\.$/, ""), reference: m.reference,
    };
  }
  return out;
}
const DEFAULT_METRIC = "score";
const DEFAULT_PAIRS = 4;

/**
 * The traces' width before the page is laid out, for the first request's resolution: the
 * main column less its padding and the card's, and from 1100 px on the traces' share beside
 * the pair panels (css/app.css). An estimate: too small costs one more request, not a
 * coarser drawing.
 */
function tracesWidthEstimate(main) {
  const inner = main.clientWidth - 48 - 40;
  return window.innerWidth >= 1100 ? ((inner - 13) * 1.6) / 2.6 : inner;
}

function parsePairs(text) {
  if (!text) return null;
  return text.split(",").map((s) => s.split("-").map(Number)).filter((p) => p.length === 2 && p.every(Number.isFinite));
}

export async function renderTask(main, route) {
  const task = route.params.task;
  const signal = viewSignal();
  // Everything the first drawing needs is asked for at once: the patient, the summary, the
  // outcomes, the traces of the pairs in the URL, and Plotly's bytes (downloaded, not run: its
  // script runs once the heatmap and the recommendation are painted, then draws the traces;
  // docs/adr/0021).
  charts.prefetchPlotly();
  const early = {
    summary: api.summary(route.params.patientId, task, { signal }),
    traces: null,
  };
  early.summary.catch(() => {}); // reported below, once the page frame exists
  early.outcomes = api.outcomes(route.params.patientId, task, { signal });
  early.outcomes.catch(() => {});
  // The recommendation's line is part of the first view: asked for with the rest, not after
  // the patient's frame is drawn.
  const recommendation = api.recommendations(route.params.patientId, task)
    .then((rec) => rec.items?.find((r) => r.task === task) ?? null);
  recommendation.catch(() => {}); // the star below reports a failure
  let recKnown = null; // {item}: the recommendation, once it has arrived
  recommendation.then((item) => { recKnown = { item }; }, () => {});
  const urlPairs = parsePairs(route.query.pairs);
  if (urlPairs?.length) {
    early.traces = api.traces(route.params.patientId, task, urlPairs.map(([b, t]) => `${b}-${t}`),
      route.query.align === "normalized" ? "normalized" : "step",
      charts.tracePoints(urlPairs.length, tracesWidthEstimate(main)), { signal });
    early.traces.catch(() => {});
  }
  const shell = await patientShell(main, route, `task:${task}`);
  if (!shell) return;
  const { patient, content } = shell;
  document.title = `${patient.code} · ${task} · exotune`;
  const metric = METRICS[route.query.metric] || /^o:/.test(route.query.metric || "") ? route.query.metric : DEFAULT_METRIC;
  const startAlign = route.query.align === "normalized" ? "normalized" : "step";
  const view = { metric, align: startAlign, selected: new Map(), summary: null, outcomes: null, cache: new Map(), marks: [] };
  let ALL = { ...METRICS };

  const metricSel = h("select", { name: "metric" });
  const option = ([k, m]) => h("option", { value: k, selected: k === view.metric }, m.label);
  const fillMetrics = () => replace(metricSel,
    h("optgroup", { label: "What the recommendation ranks" }, option(["score", ALL.score])),
    h("optgroup", { label: "Outcomes (what each pair did)" },
      Object.entries(ALL).filter(([k]) => k.startsWith("o:")).map(option)),
    h("optgroup", { label: "Summary" },
      Object.entries(METRICS).filter(([k]) => k !== "score").map(option)));
  fillMetrics();
  const alignBox = h("fieldset", { class: "radios" }, h("legend", {}, "Align episodes by"),
    ...[["step", "step number"], ["normalized", "normalised time"]].map(([v, label]) => h("label", {},
      h("input", { type: "radio", name: "align", value: v, checked: v === startAlign }), ` ${label}`)));
  const heatEl = h("div", { class: "plot plot-heatmap", "data-testid": "heatmap-plot", role: "img", "aria-label": "Heatmap of the selected metric over the threshold grid" });
  const metricNote = h("p", { class: "hint" });
  const picker = h("div", { class: "picker" });
  const tracesEl = h("div", { class: "plot plot-traces", "data-testid": "traces-plot" });
  const panelsEl = h("div", { class: "pair-panels", "data-testid": "pair-panels", "aria-live": "polite" });
  const tracesStatus = h("div", { class: "traces-status", "aria-live": "polite" });
  const tracesTitle = h("h2", { id: "tr-h" }, "Traces");
  const recLine = h("div", { class: "rec-line", "data-testid": "task-recommendation", "aria-live": "polite" });

  replace(content,
    nextCard(patient, task, { recommendation }),
    h("div", { class: "evidence" },
      h("section", { class: "card heat-card", "aria-labelledby": "hm-h" },
        h("div", { class: "section-head" }, h("h2", { id: "hm-h" }, `Threshold grid: ${task}`),
          h("div", { class: "controls" }, field("Metric", metricSel))),
        metricNote,
        heatEl,
        h("p", { class: "hint" }, "Click cells to compare their traces below (click again to remove). ★ marks the recommended pair."),
        recLine,
        picker),
      h("section", { class: "card traces-card", "aria-labelledby": "tr-h" },
        h("div", { class: "section-head" }, tracesTitle, alignBox),
        h("p", { class: "hint" }, "Solid lines: mean over the pair's episodes; shaded: 95% confidence interval (none where fewer than two episodes cover a step; grey for a pair of fewer than three episodes, marked \"few episodes\"). Red: motor angle (°); blue: biceps effort; purple: triceps effort (0–100). Drag to zoom into a panel, double-click to reset it; the camera icon saves the traces as an image."),
        tracesStatus,
        // (the traces' figures after the first, for many pairs, go after tracesEl in its box)
        h("div", { class: "traces-with-panels" }, h("div", { class: "traces-figures" }, tracesEl), panelsEl))));
  heatEl.append(loading("Loading the summary…"));

  let timer = null;
  let inflight = null;
  // The first traces drawing waits for the grid and the recommendation's line to be painted:
  // running Plotly's script takes the main thread for a while (docs/adr/0021).
  let paintedFirst;
  const firstPaint = new Promise((r) => { paintedFirst = r; });
  const drawTraces = async () => {
    const want = [...view.selected.values()].sort((a, b) => a[0] - b[0] || a[1] - b[1]);
    tracesTitle.textContent = `Traces: ${plural(want.length, "selected pair")}`;
    if (!want.length) {
      charts.purge(tracesEl);
      tracesEl.dataset.state = "empty";
      replace(tracesStatus, empty("Select one or more cells of the grid to see their traces."));
      return;
    }
    // The cache holds each pair's traces at the finest resolution fetched so far; a pair is
    // fetched (again) when it has fewer points than its panel now needs.
    const align = view.align;
    const cacheKey = (k) => `${align}|${k}`;
    const width = tracesEl.clientWidth;
    const points = charts.tracePoints(want.length, width || 900);
    const fine = (p) => p && p.step.length >= Math.min(p.steps, points);
    const keep = (p) => {
      const k = cacheKey(pairKey(p.biceps_threshold, p.triceps_threshold));
      if (!(view.cache.get(k)?.step.length >= p.step.length)) view.cache.set(k, p);
    };
    const missing = () => want.filter(([b, t]) => !fine(view.cache.get(cacheKey(pairKey(b, t)))));
    if (missing().length) {
      inflight?.abort();
      inflight = new AbortController();
      const abort = inflight;
      signal.addEventListener("abort", () => abort.abort(), { once: true });
      tracesEl.dataset.state = "loading";
      replace(tracesStatus, loading(`Loading traces of ${plural(missing().length, "pair")}…`));
      try {
        const pending = early.traces && align === (route.query.align === "normalized" ? "normalized" : "step") ? early.traces : null;
        early.traces = null; // used once, for the first drawing
        if (pending) (await pending).pairs.forEach(keep);
        const still = missing();
        if (still.length) {
          const answer = await api.traces(patient.id, task, still.map(([b, t]) => `${b}-${t}`), align, points, { signal: abort.signal });
          answer.pairs.forEach(keep);
        }
      } catch (err) {
        if (err.name === "AbortError") return;
        replace(tracesStatus, errorBlock("The traces could not be loaded", err));
        tracesEl.dataset.state = "error";
        return;
      }
    }
    const shown = want.map(([b, t]) => view.cache.get(cacheKey(pairKey(b, t)))).filter(Boolean);
    if (!shown.length) { // only pairs never recorded (an old address): nothing to draw
      charts.purge(tracesEl);
      tracesEl.dataset.state = "empty";
      replace(tracesStatus, empty("None of the selected pairs has been recorded."));
      return;
    }
    await firstPaint;
    if (signal.aborted) return;
    replace(tracesStatus);
    try {
      await charts.traces(tracesEl, { pairs: shown }, { align, task });
    } catch (err) {
      // said here, and the rest of the view (heatmap, picker, recommendation) goes on
      // without the traces
      replace(tracesStatus, errorBlock("The traces could not be drawn", err));
      tracesEl.dataset.state = "error";
      return;
    }
    tracesEl.dataset.state = "drawn";
    drawnWidth = width; // read before the data was awaited: no second layout here
    performance.mark("exotune:traces-drawn");
    tracesEl.dataset.pairs = String(shown.length);
    tracesEl.dataset.align = align;
  };
  // Plotly resizes the traces with their box; they are redrawn (new columns, finer points) when
  // the box's width changes by more than a tenth, as a window is resized or a tablet turned.
  let drawnWidth = 0;
  const resized = new ResizeObserver(() => {
    const w = tracesEl.clientWidth;
    if (drawnWidth && w && Math.abs(w - drawnWidth) > 0.1 * drawnWidth) scheduleTraces();
  });
  resized.observe(tracesEl);
  const scheduleTraces = () => {
    clearTimeout(timer);
    timer = setTimeout(() => drawTraces().catch((err) => showError("The traces could not be drawn", err)), 120);
  };
  onLeave(() => {
    clearTimeout(timer);
    inflight?.abort();
    resized.disconnect();
    charts.purge(tracesEl);
  });

  // Pairs named in the URL are drawn while the summary is still being computed.
  let firstTraces = Promise.resolve();
  if (urlPairs?.length) {
    for (const [b, t] of urlPairs) view.selected.set(pairKey(b, t), [b, t]);
    firstTraces = drawTraces();
  }


  let summary;
  try {
    summary = await early.summary;
    performance.mark("exotune:summary");
  } catch (err) {
    paintedFirst(); // no grid to wait for
    if (err.name === "AbortError") return;
    // A task with no episodes yet (a fitting just started from the card above) has no summary.
    replace(heatEl, err.status === 404
      ? empty(`No episodes of task ${task} yet: record the pairs proposed above, then upload them.`)
      : errorBlock("The summary could not be loaded", err));
    return;
  }
  view.summary = summary;
  const pairs = summary.pairs;
  try {
    view.outcomes = await early.outcomes;
  } catch (err) {
    if (err.name === "AbortError") return;
    showError("The outcome metrics could not be loaded", err);
    view.outcomes = { metrics: [], pairs: [] };
  }
  ALL = { ...outcomeMetrics(view.outcomes.metrics), ...METRICS };
  const preset = view.outcomes.objective?.preset;
  if (preset) ALL.score = { ...METRICS.score, label: `Objective score (${preset.replaceAll("_", " ")})` };
  if (!ALL[view.metric]) view.metric = DEFAULT_METRIC;
  fillMetrics();
  const attachOutcomes = () => {
    const byPair = new Map(view.outcomes.pairs.map((o) => [`${pairKey(o.biceps_threshold, o.triceps_threshold)}|${o.biceps_gain}|${o.triceps_gain}`, o]));
    for (const p of pairs) p.outcome = byPair.get(`${pairKey(p.biceps_threshold, p.triceps_threshold)}|${p.biceps_gain}|${p.triceps_gain}`) || null;
  };
  attachOutcomes();
  // Outcome metrics ("o:<name>") and the objective's score come from the outcomes answer,
  // with intervals; the rest from the summary.
  const fromOutcomes = (p, key) => (key === "score" ? p?.outcome?.score : p?.outcome?.metrics?.[ALL[key].name]);
  const hasInterval = (key) => key.startsWith("o:") || key === "score";
  const valueOf = (p, key = view.metric) => (hasInterval(key) ? fromOutcomes(p, key)?.mean : p?.[key]);
  const intervalOf = (p, key = view.metric) => {
    const m = hasInterval(key) ? fromOutcomes(p, key) : null;
    return m ? [m.ci_low, m.ci_high] : null;
  };

  if (!pairs.length) {
    paintedFirst();
    replace(heatEl, empty(`No episodes of task ${task} yet.`));
    return;
  }
  const known = new Map(pairs.map((p) => [pairKey(p.biceps_threshold, p.triceps_threshold), p]));
  if (urlPairs) {
    const before = view.selected.size;
    for (const k of [...view.selected.keys()]) if (!known.has(k)) view.selected.delete(k);
    if (view.selected.size !== before) scheduleTraces(); // pairs of the URL that were never recorded
  } else {
    [...pairs].sort((a, b) => (valueOf(b, "score") ?? -Infinity) - (valueOf(a, "score") ?? -Infinity))
      .slice(0, DEFAULT_PAIRS).sort((a, b) => a.biceps_threshold - b.biceps_threshold || a.triceps_threshold - b.triceps_threshold)
      .forEach((p) => view.selected.set(pairKey(p.biceps_threshold, p.triceps_threshold), [p.biceps_threshold, p.triceps_threshold]));
  }

  const drawHeat = async () => {
    const m = ALL[view.metric];
    const side = m.better ? ` ${m.better === "lower" ? "Lower" : "Higher"} is better: the brighter colours are better.` : "";
    const ref = m.reference ? ` Reference: ${m.reference}` : "";
    metricNote.textContent = `${m.label}: ${m.note}.${side}${ref}`;
    heatEl.querySelector(":scope > .loading")?.remove();
    await charts.heatmap(heatEl, pairs, {
      metric: view.metric, label: m.label, digits: m.digits, scale: m.scale, better: m.better,
      value: (p) => valueOf(p), interval: hasInterval(view.metric) ? (p) => intervalOf(p) : null,
      selected: new Set(view.selected.keys()), marks: view.marks, onToggle: toggle,
    });
    heatEl.dataset.state = "drawn";
    performance.mark("exotune:heatmap-drawn");
    heatEl.dataset.metric = view.metric;
  };

  const syncUrl = () => updateQuery({
    pairs: [...view.selected.values()].map(([b, t]) => `${b}-${t}`).join(","),
    metric: view.metric === DEFAULT_METRIC ? "" : view.metric,
    align: view.align === "step" ? "" : view.align,
  });

  function toggle(b, t) {
    const k = pairKey(b, t);
    if (!known.has(k)) return;
    if (view.selected.has(k)) view.selected.delete(k);
    else view.selected.set(k, [b, t]);
    selectionChanged();
  }
  function selectionChanged() {
    syncUrl();
    drawPicker();
    drawPanels();
    drawHeat().catch((err) => showError("The heatmap could not be drawn", err));
    scheduleTraces();
  }

  // The keyboard way to choose pairs (the heatmap's cells take a click or a touch).
  const bs = [...new Set(pairs.map((p) => p.biceps_threshold))].sort((a, b) => a - b);
  const ts = [...new Set(pairs.map((p) => p.triceps_threshold))].sort((a, b) => a - b);
  const bSel = h("select", { "aria-label": "Biceps threshold of the pair to add" }, bs.map((b) => h("option", { value: b }, `biceps ${b}`)));
  const tSel = h("select", { "aria-label": "Triceps threshold of the pair to add" }, ts.map((t) => h("option", { value: t }, `triceps ${t}`)));
  const add = h("button", { type: "button", class: "btn btn-small" }, "Add pair");
  const all = h("button", { type: "button", class: "btn btn-small" }, `Select all ${pairs.length}`);
  const none = h("button", { type: "button", class: "btn btn-small" }, "Clear");
  const chips = h("ul", { class: "chips", "aria-label": "Selected pairs", "data-testid": "selected-pairs" });
  add.addEventListener("click", () => {
    const b = Number(bSel.value), t = Number(tSel.value);
    if (!known.has(pairKey(b, t))) {
      showError("This pair was not recorded", { errors: [{ message: `No episodes of ${task} at biceps ${b} / triceps ${t}.` }] });
      return;
    }
    if (!view.selected.has(pairKey(b, t))) toggle(b, t);
  });
  all.addEventListener("click", () => {
    for (const p of pairs) view.selected.set(pairKey(p.biceps_threshold, p.triceps_threshold), [p.biceps_threshold, p.triceps_threshold]);
    selectionChanged();
  });
  none.addEventListener("click", () => {
    view.selected.clear();
    selectionChanged();
  });
  function drawPicker() {
    const sorted = [...view.selected.values()].sort((a, b) => a[0] - b[0] || a[1] - b[1]);
    replace(chips, sorted.length > 12
      ? h("li", { class: "muted small" }, `${sorted.length} pairs selected`)
      : sorted.map(([b, t]) => {
        const p = known.get(pairKey(b, t));
        const x = h("button", { type: "button", class: "chip-x", "aria-label": `Remove biceps ${b} / triceps ${t}` }, "×");
        x.addEventListener("click", () => toggle(b, t));
        const v = valueOf(p);
        return h("li", { class: "chip" }, `${b}/${t}`, h("span", { class: "muted small" }, ` ${v === null || v === undefined ? "–" : fmt(v * (ALL[view.metric].scale || 1), ALL[view.metric].digits)}`), x);
      }));
  }
  replace(picker, h("div", { class: "picker-row" }, bSel, tSel, add, all, none), chips);

  // One panel per selected pair, beside the traces: every outcome metric with its interval,
  // and the clinician's rating of the pair.
  const outcomeKeys = Object.keys(ALL).filter((k) => k.startsWith("o:"));
  const num = (v, m) => (v === null || v === undefined ? "–" : fmt(v * (m.scale || 1), m.digits));
  function pairPanel(p) {
    const o = p.outcome;
    const label = `${p.biceps_threshold}/${p.triceps_threshold}`;
    const rating = o?.rating;
    const rated = h("p", { class: "small", "data-testid": "pair-rating" }, rating?.count
      ? `Rated ${fmt(rating.mean, 1)} of 5 (${plural(rating.count, "rating")})` : "Not rated yet");
    const rows = ["score", ...outcomeKeys].map((k) => {
      const m = ALL[k], iv = fromOutcomes(p, k);
      const ci = iv && iv.ci_low !== null && iv.ci_high !== null ? `${num(iv.ci_low, m)} – ${num(iv.ci_high, m)}` : "–";
      const dirs = iv?.flexion ? `${num(iv.flexion.mean, m)} / ${num(iv.extension?.mean, m)}` : "";
      return h("tr", { dataset: { metric: m.name || k } },
        h("th", { scope: "row", title: m.note }, m.label, h("span", { class: "muted small" }, m.better === "lower" ? " ↓" : " ↑")),
        h("td", { class: "num" }, num(iv?.mean, m)), h("td", { class: "num muted" }, ci), h("td", { class: "num muted small" }, dirs));
    });
    const stars = h("select", { name: "rating", "aria-label": `Rating of ${label}, 1 to 5` },
      [5, 4, 3, 2, 1].map((v) => h("option", { value: v }, `${v} ★`)));
    const note = h("input", { type: "text", name: "note", maxlength: 500, placeholder: "Note (optional)", "aria-label": `Note on ${label}` });
    const rate = h("button", { type: "submit", class: "btn btn-small", "data-testid": "rate-pair" }, "Rate pair");
    const form = h("form", { class: "rate-form" }, h("span", { class: "small" }, "Did it do what you wanted?"), stars, note, rate);
    form.addEventListener("submit", async (ev) => {
      ev.preventDefault();
      rate.disabled = true;
      try {
        await api.ratePair(patient.id, {
          task, biceps_threshold: p.biceps_threshold, triceps_threshold: p.triceps_threshold,
          rating: Number(stars.value), note: note.value.trim() || null,
        });
        view.outcomes = await api.outcomes(patient.id, task, { signal });
        attachOutcomes();
        drawPanels();
      } catch (err) {
        if (err.name !== "AbortError") showError("The rating could not be saved", err);
      } finally {
        rate.disabled = false;
      }
    });
    return h("section", { class: "pair-panel", "data-testid": "pair-panel", dataset: { pair: `${p.biceps_threshold}-${p.triceps_threshold}` } },
      h("h3", {}, `Biceps ${p.biceps_threshold} / triceps ${p.triceps_threshold}`, h("span", { class: "muted small" }, ` · ${plural(p.episodes, "episode")}`)),
      rated,
      h("table", { class: "metrics-table" },
        h("thead", {}, h("tr", {}, h("th", { scope: "col" }, "Metric"), h("th", { scope: "col" }, "Mean"), h("th", { scope: "col" }, "95% CI"), h("th", { scope: "col" }, "Flex / ext"))),
        h("tbody", {}, rows)),
      form);
  }
  function drawPanels() {
    const sel = [...view.selected.values()].sort((a, b) => a[0] - b[0] || a[1] - b[1]).slice(0, 12);
    replace(panelsEl, sel.length
      ? sel.map(([b, t]) => known.get(pairKey(b, t))).filter(Boolean).map(pairPanel)
      : empty("Select pairs to see what each did."));
  }

  metricSel.addEventListener("change", () => {
    view.metric = metricSel.value;
    syncUrl();
    drawPicker();
    drawHeat().catch((err) => showError("The heatmap could not be drawn", err));
  });
  alignBox.addEventListener("change", (e) => {
    if (e.target.name !== "align") return;
    view.align = e.target.value;
    syncUrl();
    scheduleTraces();
  });

  // The grid and the recommendation's line first (the star in the grid's first drawing when
  // the recommendation came before the summary); the picker's chips and the pair panels
  // (beside the traces, below the grid) after the browser has painted them (a frame, or 100 ms
  // in a background tab).
  const showCard = (item) => {
    replace(recLine, h("p", {}, h("strong", {}, `★ Recommended: biceps ${fmt(item.biceps_threshold, 1)} / triceps ${fmt(item.triceps_threshold, 1)}`),
      typeof item.confidence === "number" ? ` — ${Math.round(item.confidence * 100)}% chance it is within a small margin of the best. ` : " ",
      h("a", { href: `#/patients/${patient.id}/recommendations` }, "What changes for the patient")),
    (item.messages || []).length ? h("ul", { class: "rec-flags" }, item.messages.map((m) => h("li", {}, `⚠ ${m.charAt(0).toUpperCase()}${m.slice(1)}.`))) : null);
    performance.mark("exotune:card-drawn");
  };
  const starOf = (item) => (bs.includes(item.biceps_threshold) && ts.includes(item.triceps_threshold)
    ? [{ b: item.biceps_threshold, t: item.triceps_threshold, label: "recommended" }] : []);
  const recFirst = recKnown?.item ?? null;
  if (recFirst) view.marks = starOf(recFirst);
  const heatDrawn = drawHeat();
  heatDrawn.catch(() => {}); // reported by the await below, not as an unhandled rejection meanwhile
  if (recFirst) showCard(recFirst);
  const painted = () => Promise.race([new Promise((r) => { requestAnimationFrame(() => setTimeout(r, 0)); }),
    new Promise((r) => { setTimeout(r, 100); })]);
  const cardShown = recKnown ? Promise.resolve() : recommendation.then((item) => {
    if (!item || signal.aborted) return;
    view.marks = starOf(item);
    showCard(item);
    if (view.marks.length) drawHeat();
  }).catch((err) => {
    if (err.status !== 404 && err.name !== "AbortError") showError("The recommendation could not be loaded", err);
  });
  await painted();
  if (signal.aborted) return;
  drawPicker();
  drawPanels();
  // Then the traces: once the grid and the recommendation's line are painted, or 1 s after the
  // grid when the recommendation is still being computed (a first estimate can take seconds).
  heatDrawn.catch(() => {}).then(() => Promise.race([cardShown, new Promise((r) => { setTimeout(r, 1000); })]))
    .then(painted).then(paintedFirst);
  await Promise.all([heatDrawn, urlPairs ? firstTraces : drawTraces()]);
  syncUrl();
}

// The one module that draws charts. The task view's heatmap is SVG drawn here (docs/adr/0013);
// its traces, the training curves and the policy view are drawn with exotune's partial Plotly.js
// bundle (scatter; vendored in frontend/vendor/), loaded when one of those views first draws
// (the task view preloads it as it opens, docs/adr/0021): no other page fetches it.
// Colours: Okabe-Ito, safe for colour-blind readers; heatmaps in viridis.

export const COLORS = {
  angle: "#D55E00", // vermillion
  biceps: "#0072B2", // blue
  triceps: "#CC79A7", // reddish purple
  other: "#009E73", // bluish green
  ink: "#1b1f24",
};
const BAND_ALPHA = 0.22;
const SIGNALS = [
  { key: "angle", name: "Motor angle (°)", short: "angle", unit: "°" },
  { key: "biceps", name: "Biceps effort", short: "biceps", unit: "" },
  { key: "triceps", name: "Triceps effort", short: "triceps", unit: "" },
];
const FONT = { family: "system-ui, -apple-system, 'Segoe UI', Roboto, sans-serif", size: 13, color: COLORS.ink };
const CONFIG = {
  displaylogo: false,
  responsive: true,
  modeBarButtonsToRemove: ["select2d", "lasso2d", "autoScale2d", "toggleSpikelines"],
  toImageButtonOptions: { format: "png", scale: 2 },
};

let plotlyPromise = null;
const plotlySrc = () => document.querySelector('meta[name="exotune-plotly"]')?.content;

/**
 * Start downloading Plotly without running it (a `preload` link), for an address that opens
 * a view with charts: the bytes arrive while the sign-in is checked, and `loadPlotly` then
 * runs them from the cache. A page without charts never calls this.
 */
export function prefetchPlotly() {
  const src = plotlySrc();
  if (window.Plotly || plotlyPromise || !src || document.querySelector(`link[rel=preload][href="${src}"]`)) return;
  document.head.append(Object.assign(document.createElement("link"), { rel: "preload", as: "script", href: src }));
}
/**
 * Plotly, loaded once by a script element (not an inline script: the CSP is script-src
 * 'self') from the content-hashed URL in index.html. Views with charts call it as they open,
 * so the library loads while their data is fetched.
 */
export function loadPlotly() {
  if (window.Plotly) return Promise.resolve(window.Plotly);
  if (!plotlyPromise) {
    plotlyPromise = new Promise((resolve, reject) => {
      const s = document.createElement("script");
      s.src = plotlySrc();
      s.async = true;
      s.addEventListener("load", () => {
        performance.mark("exotune:plotly-ready");
        resolve(window.Plotly);
      });
      s.addEventListener("error", () => {
        plotlyPromise = null;
        reject(new Error("The chart library could not be loaded; reload the page."));
      });
      document.head.append(s);
    });
  }
  return plotlyPromise;
}

function rgba(hex, alpha) {
  const n = parseInt(hex.slice(1), 16);
  return `rgba(${(n >> 16) & 255},${(n >> 8) & 255},${n & 255},${alpha})`;
}

/** Empty a plot element: a Plotly graph is purged (its listeners and state), an SVG one cleared. */
export function purge(el) {
  if (!el) return;
  dropMore(el);
  if (window.Plotly && el._fullLayout) window.Plotly.purge(el);
  legendBound.delete(el);
  el.replaceChildren();
}

// --- heatmap over the threshold grid ----------------------------------------------------------
//
// Drawn as SVG by this module, not by Plotly: 49 rectangles with their values, a colour bar and
// the marks need none of Plotly's machinery, and the heatmap then appears as soon as its data
// arrives instead of after the library is fetched, run and its heatmap code compiled, about
// 0.3 s of a cold first view (docs/adr/0013). The same viridis table as the report's figures.

const SVG_NS = "http://www.w3.org/2000/svg";
const VIRIDIS = ["#440154", "#472d7b", "#3b528b", "#2c728e", "#21918c", "#28ae80", "#5ec962", "#addc30", "#fde725"];
const VIRIDIS_RGB = VIRIDIS.map((c) => [1, 3, 5].map((i) => parseInt(c.slice(i, i + 2), 16)));
const HEAT = { l: 70, r: 96, t: 10, b: 56, gap: 2, bar: 14, empty: "#e9ecef" };

/** The viridis colour at u in [0, 1], as [r, g, b] 0..255 (interpolated between the table's points). */
export function viridis(u) {
  const x = Math.min(Math.max(Number.isFinite(u) ? u : 0, 0), 1) * (VIRIDIS.length - 1);
  const i = Math.min(Math.floor(x), VIRIDIS.length - 2);
  return VIRIDIS_RGB[i].map((c, k) => Math.round(c + (x - i) * (VIRIDIS_RGB[i + 1][k] - c)));
}

function svgEl(tag, attrs = {}, text) {
  const el = document.createElementNS(SVG_NS, tag);
  for (const [k, v] of Object.entries(attrs)) if (v !== null && v !== undefined) el.setAttribute(k, String(v));
  if (text !== undefined) el.textContent = String(text);
  return el;
}

/** A chart's hover label (hidden until shown): a `div.chart-tip` for `setTip`. */
function chartTip(testid) {
  const tip = document.createElement("div");
  tip.className = "chart-tip";
  tip.hidden = true;
  tip.dataset.testid = testid;
  return tip;
}
/** Show the label with these lines. */
function setTip(tip, lines) {
  tip.replaceChildren(...lines.flatMap((line, k) => (k ? [document.createElement("br"), line] : [line])));
  tip.hidden = false;
}

/** Ticks between lo and hi at a step of 1, 2 or 5 x 10^k, never finer than `digits` can write. */
function niceTicks(lo, hi, count, digits) {
  if (!(hi > lo)) return [lo];
  const raw = Math.max((hi - lo) / Math.max(1, count), 10 ** -digits);
  const p = 10 ** Math.floor(Math.log10(raw));
  const step = [1, 2, 5, 10].map((m) => m * p).find((m) => m >= raw);
  const out = [];
  for (let v = Math.ceil(lo / step) * step; v <= hi + step * 1e-9; v += step) out.push(Number(v.toPrecision(12)));
  return out;
}

function star(cx, cy, r) {
  const pts = [];
  for (let k = 0; k < 10; k++) {
    const a = -Math.PI / 2 + (k * Math.PI) / 5, rr = k % 2 ? r * 0.45 : r;
    pts.push(`${(cx + rr * Math.cos(a)).toFixed(1)},${(cy + rr * Math.sin(a)).toFixed(1)}`);
  }
  return pts.join(" ");
}

/**
 * Draw `metric` of the pairs over the biceps x triceps grid (biceps up the side, lowest at the
 * bottom; triceps along the bottom), a cell's value written in it, its interval and episodes on
 * hover. opts: {label, scale (multiply values), digits, better: "higher" | "lower" | null (which
 * end is better: always drawn bright, said in the colour bar), value(pair), interval(pair) ->
 * [lo, hi] | null, selected: Set of "b-t", marks: [{b, t, label}], onToggle(b, t)}.
 * Each cell is a `rect[data-testid=heat-cell]` with data-b, data-t and data-value.
 */
export async function heatmap(el, pairs, opts) {
  const bs = [...new Set(pairs.map((p) => p.biceps_threshold))].sort((a, b) => a - b);
  const ts = [...new Set(pairs.map((p) => p.triceps_threshold))].sort((a, b) => a - b);
  const byKey = new Map(pairs.map((p) => [`${p.biceps_threshold}-${p.triceps_threshold}`, p]));
  const scale = opts.scale ?? 1;
  const digits = opts.digits ?? 1;
  const value = typeof opts.value === "function" ? opts.value : (p) => p?.[opts.metric];
  const scaled = (v) => (v === null || v === undefined || !Number.isFinite(v) ? null : v * scale);
  // (a value that rounds to zero is written 0, not -0.00)
  const num = (v) => (v === null ? "–" : (Math.abs(v) < 0.5 * 10 ** -digits ? 0 : v).toFixed(digits));
  const finite = pairs.map((p) => scaled(value(p))).filter((v) => v !== null);
  const zMin = finite.length ? Math.min(...finite) : 0, zMax = finite.length ? Math.max(...finite) : 1;
  const better = opts.better === "lower" || opts.better === "higher" ? opts.better : null;
  // Viridis runs dark (low) to bright (high): reversed when lower is better.
  const colourOf = (v) => {
    const u = zMax > zMin ? (v - zMin) / (zMax - zMin) : 0.5;
    return viridis(better === "lower" ? 1 - u : u);
  };

  const width = Math.max(360, el.clientWidth || 760);
  const height = Math.max(300, Math.min(460, bs.length * 52 + 80));
  const g = HEAT;
  const plotW = width - g.l - g.r, plotH = height - g.t - g.b;
  const cw = plotW / Math.max(ts.length, 1), ch = plotH / Math.max(bs.length, 1);
  const cx = (i) => g.l + (i + 0.5) * cw, cy = (j) => g.t + plotH - (j + 0.5) * ch; // j = 0: lowest biceps
  const fontPx = bs.length > 9 ? 9 : 12;

  const svg = svgEl("svg", { viewBox: `0 0 ${width} ${height}`, width: "100%", class: "heat", "font-size": 13 });
  svg.append(svgEl("rect", { x: g.l, y: g.t, width: plotW, height: plotH, fill: g.empty }));
  const cells = svgEl("g", { class: "heat-cells" });
  bs.forEach((b, j) => ts.forEach((t, i) => {
    const p = byKey.get(`${b}-${t}`);
    if (!p) return;
    const v = scaled(value(p));
    const x = cx(i) - cw / 2 + g.gap / 2, y = cy(j) - ch / 2 + g.gap / 2;
    const rgb = v === null ? null : colourOf(v);
    cells.append(svgEl("rect", {
      x: x.toFixed(1), y: y.toFixed(1), width: (cw - g.gap).toFixed(1), height: (ch - g.gap).toFixed(1),
      fill: rgb ? `rgb(${rgb.join(",")})` : g.empty, "data-testid": "heat-cell",
      "data-b": b, "data-t": t, "data-value": v === null ? "" : v,
    }));
    if (v !== null) {
      // dark text on the bright end, white on the dark end (relative luminance)
      const lum = (0.2126 * rgb[0] + 0.7152 * rgb[1] + 0.0722 * rgb[2]) / 255;
      cells.append(svgEl("text", { x: cx(i).toFixed(1), y: (cy(j) + fontPx * 0.35).toFixed(1), "text-anchor": "middle",
        "font-size": fontPx, fill: lum > 0.5 ? "#1b1f24" : "#ffffff", "pointer-events": "none" }, num(v)));
    }
  }));
  svg.append(cells);

  // Selected cells: a white frame with a black one inside, visible on every colour.
  for (const key of opts.selected) {
    const [b, t] = key.split("-").map(Number);
    const i = ts.indexOf(t), j = bs.indexOf(b);
    if (i < 0 || j < 0) continue;
    for (const [stroke, sw] of [["#ffffff", 5], ["#000000", 2]]) {
      svg.append(svgEl("rect", { x: (cx(i) - cw * 0.42).toFixed(1), y: (cy(j) - ch * 0.42).toFixed(1),
        width: (cw * 0.84).toFixed(1), height: (ch * 0.84).toFixed(1), fill: "none", stroke, "stroke-width": sw,
        "pointer-events": "none", "data-selected": key }));
    }
  }
  for (const m of opts.marks || []) {
    const i = ts.indexOf(m.t), j = bs.indexOf(m.b);
    if (i < 0 || j < 0) continue;
    // in the cell's upper right corner, clear of its value
    const mark = svgEl("polygon", { points: star(cx(i) + cw * 0.3, cy(j) - ch * 0.22, Math.min(8, ch * 0.2)), fill: "#ffffff", stroke: "#000000",
      "stroke-width": 1.5, "data-mark": m.label, "pointer-events": "none" });
    svg.append(mark);
  }

  // Axes: the thresholds under and beside the cells, and their titles.
  const axes = svgEl("g", { fill: FONT.color, "font-family": FONT.family });
  ts.forEach((t, i) => axes.append(svgEl("text", { x: cx(i).toFixed(1), y: g.t + plotH + 18, "text-anchor": "middle" }, t)));
  bs.forEach((b, j) => axes.append(svgEl("text", { x: g.l - 8, y: (cy(j) + 4).toFixed(1), "text-anchor": "end" }, b)));
  axes.append(svgEl("text", { x: g.l + plotW / 2, y: height - 12, "text-anchor": "middle", "font-size": 14 }, "Triceps threshold"));
  axes.append(svgEl("text", { x: 18, y: g.t + plotH / 2, "text-anchor": "middle", "font-size": 14,
    transform: `rotate(-90 18 ${g.t + plotH / 2})` }, "Biceps threshold"));

  // The colour bar: values up, colours as in the cells (the better end bright), its title beside.
  const barX = width - g.r + 18, gradId = `heat-grad-${el.dataset.testid || "plot"}`;
  const grad = svgEl("linearGradient", { id: gradId, x1: 0, y1: 1, x2: 0, y2: 0 });
  const n = VIRIDIS.length - 1; // from the bar's foot (the lowest value) up
  VIRIDIS.forEach((_, k) => grad.append(svgEl("stop", { offset: k / n, "stop-color": VIRIDIS[better === "lower" ? n - k : k] })));
  const defs = svgEl("defs");
  defs.append(grad);
  svg.append(defs);
  axes.append(svgEl("rect", { x: barX, y: g.t, width: g.bar, height: plotH, fill: `url(#${gradId})` }));
  if (finite.length) {
    for (const v of niceTicks(zMin, zMax, Math.max(2, Math.floor(plotH / 45)), digits)) {
      const y = zMax > zMin ? g.t + plotH - ((v - zMin) / (zMax - zMin)) * plotH : g.t + plotH / 2;
      axes.append(svgEl("text", { x: barX + g.bar + 4, y: (y + 4).toFixed(1), "font-size": 11 }, num(v)));
    }
  }
  const barTitle = [opts.label, better ? `bright = better (${better})` : null].filter(Boolean);
  const titleX = width - 14;
  const title = svgEl("text", { x: titleX, y: g.t + plotH / 2, "text-anchor": "middle", "font-size": 12,
    transform: `rotate(-90 ${titleX} ${g.t + plotH / 2})`, "data-testid": "heat-bar-title" });
  barTitle.forEach((line, k) => title.append(svgEl("tspan", { x: titleX, dy: k ? "1.2em" : `${-0.6 * (barTitle.length - 1)}em` }, line)));
  axes.append(title);
  svg.append(axes);

  // Hover: the pair, its value with the interval, its episodes.
  const tip = chartTip("heat-tip");
  el.replaceChildren(svg, tip);
  const cellAt = (ev) => (ev.target instanceof SVGRectElement && ev.target.dataset.testid === "heat-cell" ? ev.target : null);
  svg.addEventListener("pointermove", (ev) => {
    const c = cellAt(ev);
    if (!c) { tip.hidden = true; return; }
    const p = byKey.get(`${c.dataset.b}-${c.dataset.t}`);
    const v = c.dataset.value === "" ? null : Number(c.dataset.value);
    const iv = opts.interval ? opts.interval(p) : null;
    const lines = [`biceps ${c.dataset.b} / triceps ${c.dataset.t}`, `${opts.label}: ${num(v)}`];
    if (opts.interval) {
      lines.push(iv && iv[0] !== null && iv[1] !== null ? `95% CI ${num(scaled(iv[0]))} – ${num(scaled(iv[1]))}`
        : "no interval (fewer than two episodes)");
    }
    lines.push(`${p?.episodes ?? 0} episodes`);
    for (const m of opts.marks || []) if (`${m.b}-${m.t}` === `${c.dataset.b}-${c.dataset.t}`) lines.push(`★ ${m.label}`);
    setTip(tip, lines);
    const box = el.getBoundingClientRect();
    // beside the pointer, kept inside the grid's box (above the pointer near its foot)
    const x = ev.clientX - box.left, y = ev.clientY - box.top;
    tip.style.left = `${Math.max(0, Math.min(x + 14, box.width - tip.offsetWidth - 4))}px`;
    tip.style.top = `${y + 14 + tip.offsetHeight <= box.height ? y + 14 : Math.max(0, y - 14 - tip.offsetHeight)}px`;
  });
  svg.addEventListener("pointerleave", () => { tip.hidden = true; });
  svg.addEventListener("click", (ev) => {
    const c = cellAt(ev);
    if (c) opts.onToggle?.(Number(c.dataset.b), Number(c.dataset.t));
  });
  el.dataset.better = better || "";
}

// --- a fitting's rounds ------------------------------------------------------------------------

const ROUNDS_GEOMETRY = { l: 46, r: 14, t: 14, b: 38, height: 190 };

/**
 * What more recording could still gain after each round of a fitting (the stop rule's
 * `expected_regret`, as a share of the difference between the best pair and a middling one),
 * one point per round joined by a line, and the stop line at `stopAt`: SVG, drawn at once.
 * Each point is a `circle[data-testid=round-point]` with data-round and data-value (the
 * share); hovering it says the round, the share and the best pair after it. A round without
 * the quantity (no pair inside the bounds) has no point.
 */
export function roundsPlot(el, rounds, { stopAt }) {
  const g = ROUNDS_GEOMETRY;
  const width = Math.max(280, el.clientWidth || 480), height = g.height;
  const plotW = width - g.l - g.r, plotH = height - g.t - g.b;
  const pts = rounds.filter((r) => Number.isFinite(r.expected_regret));
  const yMax = Math.max(2 * stopAt, ...pts.map((r) => r.expected_regret)) * 1.08;
  const n = Math.max(rounds.length, 1);
  const x = (k) => g.l + (n === 1 ? plotW / 2 : ((k - 1) / (n - 1)) * plotW); // k: round, from 1
  const y = (v) => g.t + plotH - (v / yMax) * plotH;
  const pct = (v) => `${Math.round(v * 100)}%`;
  const svg = svgEl("svg", { viewBox: `0 0 ${width} ${height}`, width: "100%", class: "rounds-svg", "font-size": 11,
    "font-family": FONT.family, role: "img", "aria-label": "What more recording could still gain, after each round" });
  const axes = svgEl("g", { fill: FONT.color });
  for (const v of niceTicks(0, yMax * 100, 4, 0)) {
    axes.append(svgEl("line", { x1: g.l, x2: g.l + plotW, y1: y(v / 100).toFixed(1), y2: y(v / 100).toFixed(1), stroke: "#e9ecef" }));
    axes.append(svgEl("text", { x: g.l - 6, y: (y(v / 100) + 4).toFixed(1), "text-anchor": "end" }, `${v}%`));
  }
  const step = Math.max(1, Math.ceil(n / Math.max(1, Math.floor(plotW / 34)))); // round labels that fit
  for (const r of rounds) {
    if ((r.round - 1) % step === 0 || r.round === n) {
      axes.append(svgEl("text", { x: x(r.round).toFixed(1), y: g.t + plotH + 16, "text-anchor": "middle" }, r.round));
    }
  }
  axes.append(svgEl("text", { x: g.l + plotW / 2, y: height - 4, "text-anchor": "middle", "font-size": 12 }, "Round"));
  svg.append(axes);
  const ys = y(stopAt).toFixed(1);
  svg.append(svgEl("line", { x1: g.l, x2: g.l + plotW, y1: ys, y2: ys, stroke: COLORS.other, "stroke-width": 1.5,
    "stroke-dasharray": "5 4", "data-testid": "rounds-stop-line" }));
  // the label at the left end, where the line (the first rounds) is usually well above it
  svg.append(svgEl("text", { x: g.l + 4, y: (Number(ys) + 14).toFixed(1), "text-anchor": "start", fill: "#00704f" },
    `stop below ${pct(stopAt)}`));
  if (pts.length > 1) {
    svg.append(svgEl("polyline", { points: pts.map((r) => `${x(r.round).toFixed(1)},${y(r.expected_regret).toFixed(1)}`).join(" "),
      fill: "none", stroke: COLORS.biceps, "stroke-width": 2 }));
  }
  for (const r of pts) {
    svg.append(svgEl("circle", { cx: x(r.round).toFixed(1), cy: y(r.expected_regret).toFixed(1), r: 5,
      fill: r.stop ? COLORS.other : COLORS.biceps, stroke: "#ffffff", "stroke-width": 1.5,
      "data-testid": "round-point", "data-round": r.round, "data-value": r.expected_regret }));
  }
  const tip = chartTip("rounds-tip");
  el.replaceChildren(svg, tip);
  svg.addEventListener("pointermove", (ev) => {
    const c = ev.target instanceof SVGCircleElement ? ev.target : null;
    if (!c) { tip.hidden = true; return; }
    const r = rounds.find((q) => String(q.round) === c.dataset.round);
    const best = r.best_so_far;
    setTip(tip, [`Round ${r.round}: could still gain ${pct(r.expected_regret)}`,
      best ? `best so far biceps ${best.biceps_threshold} / triceps ${best.triceps_threshold}` : "no best pair inside the bounds",
      r.stop ? "the stop rule fired" : "keep recording"]);
    const box = el.getBoundingClientRect();
    tip.style.left = `${Math.max(0, Math.min(ev.clientX - box.left + 12, box.width - tip.offsetWidth - 4))}px`;
    tip.style.top = `${Math.max(0, ev.clientY - box.top - tip.offsetHeight - 8)}px`;
  });
  svg.addEventListener("pointerleave", () => { tip.hidden = true; });
}

// --- traces with 95% bands, one panel per pair (the paper's Figures 6 and 7) ------------------
//
// Drawn with Plotly (the partial bundle, loaded on the view's first Plotly chart): one subplot
// per pair, each with its own x and y axes (`xaxis{n}`/`yaxis{n}` domains), so a box zoom, a pan
// or a double-click reset acts on one panel only; the mode bar's image download names the task
// and the pairs. Per pair and signal a band trace (fill "toself", one closed outline per run of
// steps with an interval; none for a pair of fewer than two episodes) and a mean trace, with
// `meta` {signal, band, pair, few}; four legend entries (the signals and the bands) hide and
// show them, kept across redraws; the unified hover reads out the step's means with their 95%
// intervals. A pair of fewer than three episodes is marked "few episodes" and its band is grey:
// an interval from two episodes fills the panel and would mislead. SVG until 2026-12-24; Plotly
// again for zoom, pan and download (docs/adr/0021, which supersedes 0014's traces decision).

// (tMore: the top margin of a figure after the first, which has no legend)
const TRACE_GEOMETRY = { l: 52, r: 12, t: 34, tMore: 8, b: 44, titlePx: 22, gapPx: 26, gapXPx: 18 };
const FEW_EPISODES = 3; // fewer: the pair is marked, its band grey
const FEW_BAND = "rgba(140,149,159,0.18)";
const BAND_KEY = "bands";

export function traceGrid(n, width) {
  const maxCols = Math.max(1, Math.floor(width / 150));
  const cols = Math.max(1, Math.min(maxCols, Math.ceil(Math.sqrt(n)), n));
  return { cols, rows: Math.ceil(n / cols) };
}

/**
 * Points per pair to ask the traces answer for, drawing `n` pairs `width` px wide: about one
 * per pixel of a panel, rounded up to 100, 200, 400, 800... so that an estimate of the width
 * made before the page is laid out asks for what the drawing then needs.
 */
export function tracePoints(n, width) {
  const g = TRACE_GEOMETRY;
  const { cols } = traceGrid(n, width);
  const inner = (width - g.l - g.r) / cols - g.gapXPx;
  return 100 * 2 ** Math.max(0, Math.ceil(Math.log2(inner / 100)));
}

function niceStep(span, count) {
  const raw = span / Math.max(1, count);
  const p = 10 ** Math.floor(Math.log10(raw));
  return [1, 2, 2.5, 5, 10].map((m) => m * p).find((s) => s >= raw);
}

/** The image download's file name: the task and the pairs (no patient), safe in a file name. */
export function tracesFileName(task, pairs) {
  const safe = (s) => String(s).replace(/[^A-Za-z0-9_-]+/g, "_").replace(/^_+|_+$/g, "") || "task";
  const keys = pairs.map((p) => `${p.biceps_threshold}-${p.triceps_threshold}`);
  return `traces_${safe(task)}_${keys.length <= 8 ? keys.join("_") : `${keys.length}-pairs`}`;
}

// What the legend has hidden, per plot element (signals and "bands"): kept across redraws.
const hiddenLayers = new WeakMap();
// The plot elements whose legend handlers are bound (Plotly's purge drops them) and those whose
// keyboard handler is (an element's own listener, kept).
const legendBound = new WeakSet();
const keysBound = new WeakSet();

/** Whether trace `t` (its meta) is shown with these entries hidden. */
function shownWith(meta, hidden) {
  if (meta.legend) return hidden.has(meta.legend) ? "legendonly" : true;
  return !hidden.has(meta.signal) && !(meta.band && hidden.has(BAND_KEY));
}

// Rows of panels per figure. A selection of more rows is drawn as further figures below the
// first, each when it comes within a screen of the viewport: Plotly's work is per subplot, so
// the panels in view are ready after a few of them, not after all 49 (docs/adr/0028).
export const FIGURE_ROWS = 3;
// The figures after the first, per plot element: {box, figures: [{el, offset, pairs, drawn}], observer}.
const moreFigures = new WeakMap();

/** Remove the figures drawn after `el`'s (purged), and stop watching their placeholders. */
function dropMore(el) {
  const more = moreFigures.get(el);
  if (!more) return;
  more.observer?.disconnect();
  for (const f of more.figures) if (window.Plotly && f.el._fullLayout) window.Plotly.purge(f.el);
  more.box.remove();
  moreFigures.delete(el);
}

/** Every figure of `el`'s traces, drawn or not: [{el, offset, pairs, draw()}]. */
function figuresOf(el) {
  return [{ el, offset: 0, pairs: el.exotuneFirst || [] }, ...(moreFigures.get(el)?.figures || [])];
}

/**
 * Draw the traces answer: angle, biceps and triceps mean with 95% band, one subplot per pair.
 * opts: {align: "step" | "normalized", task (for the image download's file name)}. The first
 * FIGURE_ROWS rows of panels are `el`'s figure (with the legend); further rows follow in
 * figures of as many rows each, in a box after `el` (`data-testid=traces-more`), drawn as they
 * come near the viewport (`data-state` "waiting", then "drawn"). The legend acts on all of them.
 */
export async function traces(el, answer, { align, task = "" }) {
  const pairs = answer.pairs;
  const g = TRACE_GEOMETRY;
  if (!pairs.length) { purge(el); return; }
  const Plotly = await loadPlotly();
  const width = Math.max(240, el.clientWidth || 900);
  const { cols } = traceGrid(pairs.length, width);
  const plotW = width - g.l - g.r;
  const panelW = plotW / cols, innerW = panelW - g.gapXPx;
  const panelH = Math.max(150, Math.min(300, panelW * 0.62));
  const rowPx = panelH + g.titlePx + g.gapPx;
  // Shared starting ranges, over every figure: every step recorded, and the means and the
  // physical range (angle 0-135 deg, efforts 0-100); a band wider than that (few episodes) is
  // cut at the panel's edge rather than squashing every mean line. Each panel then zooms on
  // its own.
  let xMax = align === "normalized" ? 100 : 1, lo = 0, hi = 100;
  for (const p of pairs) {
    if (p.step.length) xMax = Math.max(xMax, p.step[p.step.length - 1]);
    for (const s of SIGNALS) {
      for (const v of p[s.key].mean) {
        if (v === null) continue;
        if (v < lo) lo = v;
        if (v > hi) hi = v;
      }
    }
  }
  // (whole steps in step mode: a tick between two steps would be labelled with a rounded one)
  const nice = niceStep(xMax, Math.max(2, Math.floor(innerW / 70)));
  const shape = {
    align, task, cols, plotW, panelW, innerW, panelH, rowPx, xMax,
    yLo: Math.min(-5, lo - 5), yHi: Math.max(hi + 10, 140),
    xStep: align === "normalized" || Number.isInteger(nice) ? nice : nice < 1 ? 1 : 2,
  };
  const hidden = hiddenLayers.get(el) || new Set();
  hiddenLayers.set(el, hidden);

  const per = cols * FIGURE_ROWS;
  dropMore(el);
  el.exotuneFirst = pairs.slice(0, per);
  el.exotunePairs = pairs;
  const names = pairs.map((p) => `${p.biceps_threshold}/${p.triceps_threshold}`).join(", ");
  el.setAttribute("role", "img");
  el.tabIndex = 0;
  el.setAttribute("aria-label", `Angle and effort traces, mean and 95% confidence interval per step, of the pairs ${names}. `
    + "Arrow keys read out the values step by step; up and down change the pair.");
  await drawFigure(Plotly, el, el.exotuneFirst, shape, hidden, true);
  if (!legendBound.has(el)) bindLegend(el, Plotly);
  if (!keysBound.has(el)) bindKeys(el, Plotly);
  if (pairs.length <= per) return;

  // The rows after the first figure's: a placeholder of each figure's height, drawn near the viewport.
  const box = document.createElement("div");
  box.className = "traces-more";
  box.dataset.testid = "traces-more";
  const more = { box, figures: [], observer: null };
  for (let offset = per; offset < pairs.length; offset += per) {
    const part = pairs.slice(offset, offset + per);
    const fig = document.createElement("div");
    fig.className = "plot plot-traces-more";
    fig.dataset.testid = "traces-more-plot";
    fig.dataset.state = "waiting";
    fig.dataset.pairs = String(part.length);
    fig.style.minHeight = `${figureHeight(part.length, shape, false)}px`;
    const f = { el: fig, offset, pairs: part, drawing: null };
    f.draw = () => {
      f.drawing ||= drawFigure(Plotly, fig, part, shape, hidden, false).then(() => {
        fig.dataset.state = "drawn";
        performance.mark("exotune:traces-more-drawn");
      });
      return f.drawing;
    };
    more.figures.push(f);
    box.append(fig);
  }
  el.after(box);
  moreFigures.set(el, more);
  // One figure at a time, in order down the page, as each comes within a screen of the view.
  let queue = Promise.resolve();
  more.observer = new IntersectionObserver((entries) => {
    for (const e of entries) {
      if (!e.isIntersecting) continue;
      more.observer.unobserve(e.target);
      const f = more.figures.find((x) => x.el === e.target);
      queue = queue.then(() => (moreFigures.get(el) === more ? f.draw() : null)).catch(() => {
        f.el.dataset.state = "error";
      });
    }
  }, { rootMargin: "100% 0px" });
  for (const f of more.figures) more.observer.observe(f.el);
}

function figureHeight(n, shape, first) {
  const g = TRACE_GEOMETRY;
  const rows = Math.ceil(n / shape.cols);
  return (first ? g.t : g.tMore) + rows * shape.rowPx - g.gapPx + g.b;
}

/** One figure of the traces: `pairs` as subplots, in `shape`'s grid; the legend on the first. */
async function drawFigure(Plotly, el, pairs, shape, hidden, first) {
  const g = TRACE_GEOMETRY;
  const { align, cols, plotW, panelW, innerW, panelH, rowPx, xMax, yLo, yHi, xStep } = shape;
  const rows = Math.ceil(pairs.length / cols);
  const plotH = rows * rowPx - g.gapPx;
  const top0 = first ? g.t : g.tMore;
  const num = (v) => (v === null || v === undefined ? "–" : v.toFixed(1));
  const few = (p) => p.episodes < FEW_EPISODES;
  const label = (p) => (panelW >= 260
    ? `biceps ${p.biceps_threshold} / triceps ${p.triceps_threshold} · ${p.episodes} episodes${few(p) ? " · few episodes" : ""}`
    : `${p.biceps_threshold} / ${p.triceps_threshold} (n=${p.episodes}${few(p) ? ", few" : ""})`);
  const stepTitle = align === "normalized" ? "%{x:.0f}% of the episode" : "step %{x:.0f}";

  const layout = {
    font: { ...FONT, size: 11 },
    height: figureHeight(pairs.length, shape, first),
    margin: { l: g.l, r: g.r, t: top0, b: g.b, autoexpand: false },
    hovermode: "x unified",
    hoverlabel: { namelength: -1, font: { size: 12 } },
    showlegend: first,
    legend: { orientation: "h", x: 0, xanchor: "left", y: 1, yanchor: "bottom", yref: "paper", font: { size: 12 },
      itemclick: "toggle", itemdoubleclick: false },
    paper_bgcolor: "rgba(0,0,0,0)",
    plot_bgcolor: "rgba(0,0,0,0)",
    // a user's zoom is kept across redraws of the same pairs and alignment
    uirevision: `${align}|${pairs.map((p) => `${p.biceps_threshold}-${p.triceps_threshold}`).join(",")}`,
    annotations: [
      { xref: "paper", yref: "paper", x: 0.5, y: 0, yshift: -26, yanchor: "top", showarrow: false, font: { size: 12 },
        text: align === "normalized" ? "Normalised time (% of episode)" : "Step number" },
      { xref: "paper", yref: "paper", x: 0, xshift: -38, y: 0.5, textangle: -90, showarrow: false, font: { size: 11 },
        text: "Angle (°) · effort (0–100)" },
    ],
  };
  const data = [];
  pairs.forEach((p, i) => {
    const n = i ? String(i + 1) : "";
    const r = Math.floor(i / cols), c = i % cols;
    const x0 = (c * panelW + g.gapXPx / 2) / plotW, x1 = (c * panelW + g.gapXPx / 2 + innerW) / plotW;
    const top = r * rowPx + g.titlePx, y1 = 1 - top / plotH, y0 = 1 - (top + panelH) / plotH;
    const axis = { showline: true, mirror: true, linecolor: "#9aa4ad", gridcolor: "#eceff2", zeroline: false,
      ticks: "", tickfont: { size: 11, color: "#57606a" } };
    layout[`xaxis${n}`] = { ...axis, domain: [x0, x1], anchor: `y${n}`, range: [0, xMax], dtick: xStep,
      showticklabels: i + cols >= pairs.length,
      unifiedhovertitle: { text: `biceps ${p.biceps_threshold} / triceps ${p.triceps_threshold} · ${p.episodes} episodes<br>${stepTitle}` } };
    layout[`yaxis${n}`] = { ...axis, domain: [y0, y1], anchor: `x${n}`, range: [yLo, yHi], dtick: 50, showticklabels: c === 0 };
    layout.annotations.push({ xref: "paper", yref: "paper", x: (x0 + x1) / 2, xanchor: "center", y: y1, yanchor: "bottom", yshift: 2,
      showarrow: false, font: { size: 12, color: few(p) ? "#57606a" : COLORS.ink }, text: label(p),
      name: `title ${p.biceps_threshold}-${p.triceps_threshold}` });
    const key = `${p.biceps_threshold}-${p.triceps_threshold}`;
    const on = { xaxis: `x${n}`, yaxis: `y${n}`, type: "scatter", mode: "lines", showlegend: false };
    // Bands from two episodes on (a single episode has no interval), one closed outline per run
    // of steps where the interval exists, the runs separated by gaps.
    if (p.episodes >= 2) {
      for (const s of SIGNALS) {
        const b = p[s.key], x = [], y = [];
        for (let k = 0; k < p.step.length;) {
          if (b.lo[k] === null || b.hi[k] === null) { k++; continue; }
          let j = k;
          while (j < p.step.length && b.lo[j] !== null && b.hi[j] !== null) j++;
          for (let q = k; q < j; q++) { x.push(p.step[q]); y.push(b.hi[q]); }
          for (let q = j - 1; q >= k; q--) { x.push(p.step[q]); y.push(b.lo[q]); }
          x.push(null); y.push(null);
          k = j;
        }
        const meta = { signal: s.key, band: true, pair: key, few: few(p) };
        data.push({ ...on, x, y, fill: "toself", fillcolor: few(p) ? FEW_BAND : rgba(COLORS[s.key], BAND_ALPHA),
          line: { width: 0 }, hoverinfo: "skip", name: `${s.name}: 95% CI`, meta, visible: shownWith(meta, hidden) });
      }
    }
    for (const s of SIGNALS) {
      const b = p[s.key];
      const ci = b.mean.map((m, k) => (m !== null && b.lo[k] !== null && b.hi[k] !== null
        ? ` (95% CI ${num(b.lo[k])} – ${num(b.hi[k])})` : ""));
      const meta = { signal: s.key, band: false, pair: key, few: few(p) };
      data.push({ ...on, x: p.step, y: b.mean, connectgaps: false, line: { color: COLORS[s.key], width: 1.8 },
        name: s.name, text: ci, hovertemplate: `${s.short} %{y:.1f}${s.unit}%{text}<extra></extra>`,
        meta, visible: shownWith(meta, hidden) });
    }
  });
  if (first) {
    // The legend: one entry per signal and one for the bands, traces without data of their own;
    // a click hides or shows every panel's traces of the entry (a signal: its means and bands),
    // in every figure of the traces.
    for (const s of SIGNALS) {
      const meta = { legend: s.key };
      data.push({ type: "scatter", mode: "lines", x: [null], y: [null], name: s.name, line: { color: COLORS[s.key], width: 2.5 },
        hoverinfo: "skip", meta, visible: shownWith(meta, hidden) });
    }
    const bandMeta = { legend: BAND_KEY };
    data.push({ type: "scatter", mode: "lines", x: [null], y: [null], name: "95% confidence bands", fill: "toself",
      fillcolor: rgba("#8c959f", 0.35), line: { width: 0 }, hoverinfo: "skip", meta: bandMeta, visible: shownWith(bandMeta, hidden) });
  }
  await Plotly.react(el, data, layout, { ...CONFIG, toImageButtonOptions: { ...CONFIG.toImageButtonOptions, filename: tracesFileName(shape.task, pairs) } });
}

/** The legend's entries hide and show every panel's traces of the entry (a signal: its means and bands). */
function bindLegend(el, Plotly) {
  legendBound.add(el);
  el.on("plotly_legendclick", (ev) => {
    const k = ev.data[ev.curveNumber]?.meta?.legend;
    if (!k) return false;
    const h = hiddenLayers.get(el);
    if (h.has(k)) h.delete(k); else h.add(k);
    for (const f of figuresOf(el)) {
      if (f.el._fullLayout) Plotly.restyle(f.el, { visible: f.el.data.map((t) => shownWith(t.meta, h)) });
    }
    return false; // handled here: Plotly's own toggle would hide the entry's empty trace only
  });
  el.on("plotly_legenddoubleclick", () => false);
}

function bindKeys(el, Plotly) {
  keysBound.add(el);
  // Keyboard: focus the traces, then arrows move the readout along the steps (with Shift, a
  // tenth of the episode at a time) and up and down to the previous and next pair, into the
  // figures below the first (drawn first if they are not yet).
  let at = null;
  let shownIn = null; // the figure whose panel the readout is in
  el.addEventListener("keydown", async (ev) => {
    const ps = el.exotunePairs || [];
    if (!el._fullLayout) return; // purged: nothing drawn
    if (ev.key === "Escape") { if (shownIn?._fullLayout) Plotly.Fx.unhover(shownIn); at = null; return; }
    if (!["ArrowLeft", "ArrowRight", "ArrowUp", "ArrowDown"].includes(ev.key)) return;
    let i = at && at.i < ps.length ? at.i : 0, k = at ? at.k : -1;
    const len = (j) => ps[j].step.length;
    const by = ev.shiftKey ? Math.max(1, Math.round(len(i) / 10)) : 1;
    if (ev.key === "ArrowRight") k = Math.min(len(i) - 1, k + by);
    else if (ev.key === "ArrowLeft") k = Math.max(0, k - by);
    else {
      const j = i + (ev.key === "ArrowDown" ? 1 : -1);
      if (j < 0 || j >= ps.length) return;
      k = Math.min(len(j) - 1, Math.round((Math.max(0, k) / Math.max(1, len(i) - 1)) * (len(j) - 1)));
      i = j;
    }
    if (!len(i)) return;
    ev.preventDefault();
    at = { i, k: Math.max(0, k) };
    const want = at;
    const f = figuresOf(el).findLast((x) => x.offset <= i);
    if (f.draw) await f.draw();
    if (at !== want || !f.el._fullLayout) return; // another key came meanwhile
    if (shownIn && shownIn !== f.el && shownIn._fullLayout) Plotly.Fx.unhover(shownIn);
    shownIn = f.el;
    const local = i - f.offset, n = local ? String(local + 1) : "";
    Plotly.Fx.hover(f.el, { xval: ps[i].step[at.k] }, `x${n}y${n}`);
  });
  el.addEventListener("blur", () => { at = null; if (shownIn?._fullLayout) Plotly.Fx.unhover(shownIn); });
}

// --- training loss ------------------------------------------------------------------------------

export async function lossCurve(el, points, { key = "losses/td" } = {}) {
  const Plotly = await loadPlotly();
  const data = [{
    type: "scatter", mode: points.length > 1 ? "lines" : "markers", name: key,
    x: points.map((p) => p.step), y: points.map((p) => p.value),
    line: { color: COLORS.biceps, width: 2 }, marker: { color: COLORS.biceps, size: 6 },
    hovertemplate: `step %{x}<br>${key} %{y:.4g}<extra></extra>`,
  }];
  const positive = points.every((p) => p.value > 0);
  const layout = {
    font: { ...FONT, size: 11 },
    height: 170,
    margin: { l: 56, r: 8, t: 8, b: 36 },
    xaxis: { title: { text: "Training step", standoff: 2 }, zeroline: false, rangemode: "tozero" },
    yaxis: { title: { text: "TD loss" }, type: positive && points.length > 2 ? "log" : "linear", zeroline: false },
    paper_bgcolor: "rgba(0,0,0,0)",
    showlegend: false,
  };
  await Plotly.react(el, data, layout, { ...CONFIG, displayModeBar: false });
}

// --- the dynamic policy over a recorded episode --------------------------------------------------

/**
 * Top: motor angle. Bottom: recorded efforts and, per step, the thresholds of `lines`:
 * `held` (the pair held, [b, t]: dotted), `change` (the thresholds the change the guard
 * valued sets, [[b, t], ...] or null: dashed) and `policy` (the model's own policy, [[b, t],
 * ...]: thin, for research).
 */
export async function policyChart(el, samples, { held, change, policy }) {
  const Plotly = await loadPlotly();
  const t = samples.time_s.slice(0, policy.length);
  const line = (name, color, y, style, width = 2.2) => ({
    type: "scatter", mode: "lines", name, x: t, y, xaxis: "x", yaxis: "y2",
    line: { color, width, dash: style }, meta: { line: name },
    hovertemplate: `${name} %{y:.1f}<extra></extra>`,
  });
  const data = [
    { type: "scatter", mode: "lines", name: "Motor angle (°)", x: t, y: samples.angle_deg.slice(0, t.length),
      line: { color: COLORS.angle, width: 1.8 }, hovertemplate: "angle %{y:.1f}°<extra></extra>" },
    { type: "scatter", mode: "lines", name: "Biceps effort", x: t, y: samples.biceps_effort.slice(0, t.length),
      xaxis: "x", yaxis: "y2", line: { color: COLORS.biceps, width: 1.2 }, opacity: 0.75,
      hovertemplate: "biceps effort %{y:.1f}<extra></extra>" },
    { type: "scatter", mode: "lines", name: "Triceps effort", x: t, y: samples.triceps_effort.slice(0, t.length),
      xaxis: "x", yaxis: "y2", line: { color: COLORS.triceps, width: 1.2 }, opacity: 0.75,
      hovertemplate: "triceps effort %{y:.1f}<extra></extra>" },
    line("Held biceps threshold", "#56B4E9", t.map(() => held[0]), "dot"),
    line("Held triceps threshold", "#E69F00", t.map(() => held[1]), "dot"),
  ];
  if (change) {
    data.push(line("Changing: biceps threshold", "#004b75", change.slice(0, t.length).map((p) => p[0]), "dash"));
    data.push(line("Changing: triceps threshold", "#8e3d6e", change.slice(0, t.length).map((p) => p[1]), "dash"));
  }
  data.push(line("Model's policy (research): biceps", "#004b75", policy.map((p) => p[0]), "solid", 0.9));
  data.push(line("Model's policy (research): triceps", "#8e3d6e", policy.map((p) => p[1]), "solid", 0.9));
  const layout = {
    font: FONT,
    height: 560,
    margin: { l: 64, r: 12, t: 64, b: 56 },
    hovermode: "x unified",
    legend: { orientation: "h", x: 0, y: 1.02, yanchor: "bottom", yref: "paper" },
    xaxis: { title: { text: "Time (s)" }, anchor: "y2", zeroline: false },
    yaxis: { title: { text: "Angle (°)" }, domain: [0.58, 1], zeroline: false },
    yaxis2: { title: { text: "Effort / threshold (0–100)" }, domain: [0, 0.52], zeroline: false },
    paper_bgcolor: "rgba(0,0,0,0)",
  };
  await Plotly.react(el, data, layout, CONFIG);
}

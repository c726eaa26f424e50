// The one module that draws charts. The task view's heatmap and traces are SVG drawn here
// (docs/adr/0013, 0014); the training curves and the policy view are drawn with exotune's
// partial Plotly.js bundle (scatter; vendored in frontend/vendor/), loaded when one of those
// views first draws: no other page fetches it.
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
  if (window.Plotly && el._fullLayout) window.Plotly.purge(el);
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

// --- traces with 95% bands, one panel per pair (the paper's Figures 6 and 7) ------------------
//
// Drawn as SVG by this module, like the heatmap: per pair a panel with, per signal, the band as
// a filled outline and the mean as a line, a legend that hides and shows a signal or the bands,
// and a hover readout of the three means with their intervals at the step under the pointer.
// Plotly drew them until 2026-12-22: on a cold first view its script run and its first drawing
// (mostly compiling its code on the main thread) were about 1.2 s of the 2.5 s the view took on
// a two-core machine (docs/adr/0014).

const TRACE_GEOMETRY = { l: 52, r: 12, t: 4, b: 44, titlePx: 22, gapPx: 26, gapXPx: 18 };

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

const clamp = (v, lo, hi) => (v === null ? null : Math.min(hi, Math.max(lo, v)));
const stepText = (x, align) => (align === "normalized" ? `${Math.round(x)}% of the episode` : `step ${Math.round(x)}`);
/** The index of the step nearest to x in an ascending array. */
function nearest(steps, x) {
  let lo = 0, hi = steps.length - 1;
  while (hi - lo > 1) {
    const mid = (lo + hi) >> 1;
    if (steps[mid] < x) lo = mid; else hi = mid;
  }
  return Math.abs(steps[hi] - x) < Math.abs(steps[lo] - x) ? hi : lo;
}
// What the legend has hidden, per plot element: kept across redraws of the same plot.
const hiddenLayers = new WeakMap();

/**
 * Draw the traces answer: angle, biceps and triceps mean with 95% band per pair panel. Each
 * signal's bands are `path[data-signal][data-band=true]` and its means `path[data-band=false]`,
 * one per pair (`data-pair` "b-t"), with `data-runs`: the number of points of each unbroken run.
 */
export async function traces(el, answer, { align }) {
  const pairs = answer.pairs;
  const g = TRACE_GEOMETRY;
  if (!pairs.length) { el.replaceChildren(); return; }
  const width = Math.max(240, el.clientWidth || 900);
  const { cols, rows } = traceGrid(pairs.length, width);
  const plotW = width - g.l - g.r;
  const panelW = plotW / cols, innerW = panelW - g.gapXPx;
  const panelH = Math.max(150, Math.min(300, panelW * 0.62));
  const rowPx = panelH + g.titlePx + g.gapPx;
  const height = g.t + rows * rowPx - g.gapPx + g.b;
  // Shared ranges: every step recorded, and the means and the physical range (angle 0-135 deg,
  // efforts 0-100); a band wider than that (few episodes) is cut at the panel's edge rather
  // than squashing every mean line.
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
  const yLo = Math.min(-5, lo - 5), yHi = Math.max(hi + 10, 140);
  const panel = (i) => {
    const r = Math.floor(i / cols), c = i % cols;
    const x0 = g.l + c * panelW + g.gapXPx / 2, y0 = g.t + r * rowPx + g.titlePx;
    return { x0, y0, X: (x) => x0 + (x / xMax) * innerW, Y: (v) => y0 + panelH - ((clamp(v, yLo, yHi) - yLo) / (yHi - yLo)) * panelH };
  };
  // (whole steps in step mode: a tick between two steps would be labelled with a rounded one;
  // niceStep's only fractions are below 1 and 2.5)
  const nice = niceStep(xMax, Math.max(2, Math.floor(innerW / 70)));
  const xStep = align === "normalized" || Number.isInteger(nice) ? nice : nice < 1 ? 1 : 2;
  const yTicks = [];
  for (let v = Math.ceil(yLo / 50) * 50; v <= yHi; v += 50) yTicks.push(v);
  const f1 = (v) => v.toFixed(1);

  const label = (p) => (panelW >= 260 ? `bi-th ${p.biceps_threshold}, tri-th ${p.triceps_threshold} · ${p.episodes} episodes`
    : `${p.biceps_threshold} / ${p.triceps_threshold} (n=${p.episodes})`);
  const names = pairs.map((p) => `${p.biceps_threshold}/${p.triceps_threshold}`).join(", ");
  const svg = svgEl("svg", { viewBox: `0 0 ${width} ${height}`, width: "100%", class: "traces", "font-size": 11,
    "font-family": FONT.family, role: "img", tabindex: 0,
    "aria-label": `Angle and effort traces, mean and 95% confidence interval per step, of the pairs ${names}. `
      + "Arrow keys read out the values step by step; up and down change the pair." });
  const grid = [], frames = [], text = svgEl("g", { fill: "#57606a" });
  const layers = Object.fromEntries(SIGNALS.map((s) => [s.key, {
    band: svgEl("g", { "data-layer": `${s.key}-band`, fill: rgba(COLORS[s.key], BAND_ALPHA), stroke: "none" }),
    mean: svgEl("g", { "data-layer": s.key, fill: "none", stroke: COLORS[s.key], "stroke-width": 1.8, "stroke-linejoin": "round", "stroke-linecap": "round" }),
  }]));
  pairs.forEach((p, i) => {
    const { x0, y0, X, Y } = panel(i);
    const key = `${p.biceps_threshold}-${p.triceps_threshold}`;
    const x1 = x0 + innerW, y1 = y0 + panelH;
    frames.push(`M${f1(x0)},${f1(y0)}H${f1(x1)}V${f1(y1)}H${f1(x0)}Z`);
    for (let x = xStep; x < xMax; x += xStep) grid.push(`M${f1(X(x))},${f1(y0)}V${f1(y1)}`);
    for (const v of yTicks) grid.push(`M${f1(x0)},${f1(Y(v))}H${f1(x1)}`);
    text.append(svgEl("text", { x: f1((x0 + x1) / 2), y: f1(y0 - 6), "text-anchor": "middle", "font-size": 12, fill: COLORS.ink,
      "data-testid": "trace-title" }, label(p)));
    if (i + cols >= pairs.length) {
      for (let x = 0; x <= xMax + 1e-9; x += xStep) {
        text.append(svgEl("text", { x: f1(X(x)), y: f1(y1 + 14), "text-anchor": "middle" }, Math.round(x)));
      }
    }
    if (i % cols === 0) {
      for (const v of yTicks) text.append(svgEl("text", { x: f1(x0 - 4), y: f1(Y(v) + 4), "text-anchor": "end" }, v));
    }
    for (const s of SIGNALS) {
      const b = p[s.key];
      // the mean as a line broken where it is missing; the band as closed outlines, one per
      // run of steps where it exists
      const runs = [];
      let d = "", n = 0;
      for (let k = 0; k < p.step.length; k++) {
        if (b.mean[k] === null) { if (n) runs.push(n); if (n === 1) d += "h0"; n = 0; continue; }
        d += `${n ? "L" : "M"}${f1(X(p.step[k]))},${f1(Y(b.mean[k]))}`;
        n++;
      }
      if (n) runs.push(n);
      if (n === 1) d += "h0"; // a lone point: a dot (round caps), not nothing
      layers[s.key].mean.append(svgEl("path", { d, "data-signal": s.key, "data-band": "false", "data-pair": key, "data-runs": runs.join(",") }));
      let bd = "";
      const bandRuns = [];
      for (let k = 0; k < p.step.length;) {
        if (b.lo[k] === null || b.hi[k] === null) { k++; continue; }
        let j = k;
        while (j < p.step.length && b.lo[j] !== null && b.hi[j] !== null) j++;
        for (let q = k; q < j; q++) bd += `${q === k ? "M" : "L"}${f1(X(p.step[q]))},${f1(Y(b.hi[q]))}`;
        for (let q = j - 1; q >= k; q--) bd += `L${f1(X(p.step[q]))},${f1(Y(b.lo[q]))}`;
        bd += "Z";
        bandRuns.push(j - k);
        k = j;
      }
      layers[s.key].band.append(svgEl("path", { d: bd, "data-signal": s.key, "data-band": "true", "data-pair": key, "data-runs": bandRuns.join(",") }));
    }
  });
  svg.append(
    svgEl("path", { d: grid.join(""), stroke: "#eceff2", fill: "none" }),
    ...SIGNALS.map((s) => layers[s.key].band),
    ...SIGNALS.map((s) => layers[s.key].mean),
    svgEl("path", { d: frames.join(""), stroke: "#9aa4ad", fill: "none" }),
    text,
    svgEl("text", { x: g.l + plotW / 2, y: height - 8, "text-anchor": "middle", "font-size": 12, fill: COLORS.ink },
      align === "normalized" ? "Normalised time (% of episode)" : "Step number"),
    svgEl("text", { x: 14, y: g.t + (height - g.t - g.b) / 2, "text-anchor": "middle", "font-size": 11, fill: COLORS.ink,
      transform: `rotate(-90 14 ${g.t + (height - g.t - g.b) / 2})` }, "Angle (°) · effort (0–100)"),
  );
  // The pointer's step: a rule across its panel and a dot on each mean.
  const cursor = svgEl("g", { "pointer-events": "none", display: "none" });
  const rule = svgEl("line", { stroke: "#57606a", "stroke-width": 1, "stroke-dasharray": "3 3" });
  const dots = Object.fromEntries(SIGNALS.map((s) => [s.key, svgEl("circle", { r: 3.5, fill: COLORS[s.key], stroke: "#fff", "stroke-width": 1 })]));
  cursor.append(rule, ...Object.values(dots));
  svg.append(cursor);

  // The legend: a signal or the bands hidden and shown by a button (kept across redraws).
  const hidden = hiddenLayers.get(el) || new Set();
  hiddenLayers.set(el, hidden);
  const apply = () => {
    for (const s of SIGNALS) {
      layers[s.key].mean.style.display = hidden.has(s.key) ? "none" : "";
      layers[s.key].band.style.display = hidden.has(s.key) || hidden.has("bands") ? "none" : "";
    }
  };
  const legend = document.createElement("div");
  legend.className = "trace-legend";
  legend.setAttribute("role", "group");
  legend.setAttribute("aria-label", "Show or hide");
  const entries = [...SIGNALS.map((s) => [s.key, s.name, COLORS[s.key]]), ["bands", "95% confidence bands", "#8c959f"]];
  for (const [k, name, colour] of entries) {
    const btn = document.createElement("button");
    btn.type = "button";
    btn.className = "trace-key";
    btn.dataset.layer = k;
    btn.setAttribute("aria-pressed", String(!hidden.has(k)));
    const swatch = document.createElement("span");
    swatch.className = k === "bands" ? "swatch swatch-band" : "swatch";
    swatch.style.setProperty("--c", colour);
    btn.append(swatch, name);
    btn.addEventListener("click", () => {
      if (hidden.has(k)) hidden.delete(k); else hidden.add(k);
      btn.setAttribute("aria-pressed", String(!hidden.has(k)));
      apply();
    });
    legend.append(btn);
  }
  apply();

  const tip = chartTip("trace-tip");
  tip.setAttribute("role", "status");
  const box = document.createElement("div");
  box.className = "trace-box";
  box.append(svg, tip);
  el.replaceChildren(legend, box);
  const num = (v, d = 1) => (v === null || v === undefined ? "–" : v.toFixed(d));
  const hide = () => { tip.hidden = true; cursor.setAttribute("display", "none"); at = null; };
  // The readout of pair i at its step index k: the rule, a dot on each mean shown, the label.
  let at = null;
  const show = (i, k) => {
    const p = pairs[i], P = panel(i);
    at = { i, k };
    const px = P.X(p.step[k]);
    rule.setAttribute("x1", f1(px)); rule.setAttribute("x2", f1(px));
    rule.setAttribute("y1", f1(P.y0)); rule.setAttribute("y2", f1(P.y0 + panelH));
    const lines = [`biceps ${p.biceps_threshold} / triceps ${p.triceps_threshold} · ${p.episodes} episodes`, stepText(p.step[k], align)];
    for (const s of SIGNALS) {
      const b = p[s.key], m = b.mean[k];
      const dot = dots[s.key];
      dot.setAttribute("visibility", m === null || hidden.has(s.key) ? "hidden" : "visible");
      if (m !== null) { dot.setAttribute("cx", f1(px)); dot.setAttribute("cy", f1(P.Y(m))); }
      if (hidden.has(s.key)) continue; // what the legend hid is not read out either
      const ci = b.lo[k] !== null && b.hi[k] !== null ? ` (95% CI ${num(b.lo[k])} – ${num(b.hi[k])})` : "";
      lines.push(`${s.short} ${num(m)}${s.unit}${m === null ? "" : ci}`);
    }
    cursor.removeAttribute("display");
    setTip(tip, lines);
    // beside the rule at the panel's top, clear of the dots: right of it, or left near the edge
    const m = svg.getScreenCTM(), bb = box.getBoundingClientRect();
    const rx = m.a * px + m.e - bb.left, top = m.d * P.y0 + m.f - bb.top + 4;
    tip.style.left = `${rx + 10 + tip.offsetWidth <= bb.width ? rx + 10 : Math.max(0, rx - 10 - tip.offsetWidth)}px`;
    tip.style.top = `${top}px`;
  };
  // Pointer (a mouse moving, a pen or a finger touching): the pair under it, the nearest step.
  const pointAt = (ev) => {
    const q = new DOMPoint(ev.clientX, ev.clientY).matrixTransform(svg.getScreenCTM().inverse());
    const c = Math.floor((q.x - g.l) / panelW), row = Math.floor((q.y - g.t) / rowPx), i = row * cols + c;
    if (c < 0 || c >= cols || row < 0 || i >= pairs.length) { hide(); return; }
    const p = pairs[i], P = panel(i);
    const x = ((q.x - P.x0) / innerW) * xMax;
    const last = p.step[p.step.length - 1];
    const half = p.step.length > 1 ? (last - p.step[0]) / (p.step.length - 1) / 2 : xMax / 100;
    // outside the frame, or past the end of a pair shorter than the longest one
    if (!p.step.length || q.x < P.x0 - 4 || q.x > P.x0 + innerW + 4 || q.y < P.y0 || q.y > P.y0 + panelH
      || x > last + half) { hide(); return; }
    show(i, nearest(p.step, x));
  };
  svg.addEventListener("pointermove", pointAt);
  svg.addEventListener("pointerdown", pointAt);
  svg.addEventListener("pointerleave", (ev) => { if (ev.pointerType !== "touch") hide(); });
  // Keyboard: focus the traces, then arrows move along the steps (with Shift, a tenth of the
  // episode at a time) and up and down to the previous and next pair; Escape hides the readout.
  const firstWith = (i, dir) => {
    for (let j = i; j >= 0 && j < pairs.length; j += dir) if (pairs[j].step.length) return j;
    return null;
  };
  svg.addEventListener("focus", () => {
    const i = firstWith(0, 1);
    if (i !== null && !at) show(i, 0);
  });
  svg.addEventListener("blur", hide);
  svg.addEventListener("keydown", (ev) => {
    if (ev.key === "Escape") { hide(); return; }
    const cur = at ?? (firstWith(0, 1) === null ? null : { i: firstWith(0, 1), k: 0 });
    if (!cur) return;
    const n = pairs[cur.i].step.length;
    const by = ev.shiftKey ? Math.max(1, Math.round(n / 10)) : 1;
    let { i, k } = cur;
    if (ev.key === "ArrowRight") k = Math.min(n - 1, k + by);
    else if (ev.key === "ArrowLeft") k = Math.max(0, k - by);
    else if (ev.key === "ArrowDown" || ev.key === "ArrowUp") {
      const j = firstWith(i + (ev.key === "ArrowDown" ? 1 : -1), ev.key === "ArrowDown" ? 1 : -1);
      if (j === null) return;
      k = Math.min(pairs[j].step.length - 1, Math.round((k / Math.max(1, n - 1)) * (pairs[j].step.length - 1)));
      i = j;
    } else return;
    ev.preventDefault();
    show(i, k);
  });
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
 * Top: motor angle. Bottom: recorded efforts, the thresholds the policy would have set at
 * each step, and the thresholds that were set during the recording.
 */
export async function policyChart(el, samples, thresholds, recorded) {
  const Plotly = await loadPlotly();
  const t = samples.time_s.slice(0, thresholds.length);
  const dash = (name, color, y, style) => ({
    type: "scatter", mode: "lines", name, x: t, y, xaxis: "x", yaxis: "y2",
    line: { color, width: 2.2, dash: style },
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
    dash("Policy biceps threshold", "#004b75", thresholds.map((p) => p[0]), "dash"),
    dash("Policy triceps threshold", "#8e3d6e", thresholds.map((p) => p[1]), "dashdot"),
  ];
  if (recorded) {
    data.push(dash("Recorded biceps threshold", "#56B4E9", t.map(() => recorded[0]), "dot"));
    data.push(dash("Recorded triceps threshold", "#E69F00", t.map(() => recorded[1]), "dot"));
  }
  const layout = {
    font: FONT,
    height: 520,
    margin: { l: 64, r: 12, t: 40, b: 56 },
    hovermode: "x unified",
    legend: { orientation: "h", x: 0, y: 1.02, yanchor: "bottom", yref: "paper" },
    xaxis: { title: { text: "Time (s)" }, anchor: "y2", zeroline: false },
    yaxis: { title: { text: "Angle (°)" }, domain: [0.58, 1], zeroline: false },
    yaxis2: { title: { text: "Effort / threshold (0–100)" }, domain: [0, 0.52], zeroline: false },
    paper_bgcolor: "rgba(0,0,0,0)",
  };
  await Plotly.react(el, data, layout, CONFIG);
}

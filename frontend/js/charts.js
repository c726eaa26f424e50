// The one module that draws charts, with exotune's partial Plotly.js bundle (scatter, heatmap; vendored in
// frontend/vendor/), loaded when a view first draws: no page without a chart fetches it.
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

export function purge(el) {
  if (window.Plotly && el) window.Plotly.purge(el);
}

// --- heatmap over the threshold grid ----------------------------------------------------------

/**
 * Draw `metric` of the pairs over the biceps x triceps grid.
 * opts: {label, scale (multiply values), digits, better: "higher" | "lower" | null (which end
 * is better: it is always drawn bright, said in the colour bar), interval(pair) -> [lo, hi] |
 * null (shown on hover), selected: Set of "b-t", marks: [{b, t, label}], onToggle(b, t)}.
 */
export async function heatmap(el, pairs, opts) {
  const Plotly = await loadPlotly();
  const bs = [...new Set(pairs.map((p) => p.biceps_threshold))].sort((a, b) => a - b);
  const ts = [...new Set(pairs.map((p) => p.triceps_threshold))].sort((a, b) => a - b);
  const byKey = new Map(pairs.map((p) => [`${p.biceps_threshold}-${p.triceps_threshold}`, p]));
  const scale = opts.scale ?? 1;
  const value = typeof opts.value === "function" ? opts.value : (p) => p?.[opts.metric];
  const z = bs.map((b) => ts.map((t) => {
    const v = value(byKey.get(`${b}-${t}`));
    return v === null || v === undefined ? null : v * scale;
  }));
  const digits = opts.digits ?? 1;
  const num = (v) => (v === null || v === undefined || !Number.isFinite(v) ? "–" : (v * scale).toFixed(digits));
  // customdata per cell: [episodes, "95% CI lo – hi" or "no interval (one episode)"]
  const custom = bs.map((b) => ts.map((t) => {
    const p = byKey.get(`${b}-${t}`);
    const iv = p && opts.interval ? opts.interval(p) : null;
    const ci = iv && iv[0] !== null && iv[1] !== null ? `95% CI ${num(iv[0])} – ${num(iv[1])}` : "no interval (fewer than two episodes)";
    return [p?.episodes ?? 0, opts.interval ? ci : ""];
  }));
  const x = ts.map(String);
  const y = bs.map(String);
  // Viridis runs dark (low) to bright (high): reversed when lower is better, so the better
  // end is always bright.
  const better = opts.better === "lower" || opts.better === "higher" ? opts.better : null;
  const barTitle = better ? `${opts.label}<br>bright = better (${better === "lower" ? "lower" : "higher"})` : opts.label;
  const data = [{
    type: "heatmap",
    name: opts.label,
    x, y, z,
    customdata: custom,
    colorscale: "Viridis",
    reversescale: better === "lower",
    xgap: 2,
    ygap: 2,
    hoverongaps: false,
    texttemplate: `%{z:.${digits}f}`,
    textfont: { size: bs.length > 9 ? 9 : 12 },
    hovertemplate: `biceps %{y} / triceps %{x}<br>${opts.label}: %{z:.${digits}f}<br>%{customdata[1]}<br>%{customdata[0]} episodes<extra></extra>`,
    colorbar: { title: { text: barTitle, side: "right" }, thickness: 14, outlinewidth: 0 },
  }];
  // Selected cells: a white frame with a black one inside, visible on every colour.
  const shapes = [];
  for (const p of pairs) {
    if (!opts.selected.has(`${p.biceps_threshold}-${p.triceps_threshold}`)) continue;
    const i = ts.indexOf(p.triceps_threshold), j = bs.indexOf(p.biceps_threshold);
    for (const [color, width, pad] of [["#ffffff", 5, 0.42], ["#000000", 2, 0.42]]) {
      shapes.push({ type: "rect", xref: "x", yref: "y", x0: i - pad, x1: i + pad, y0: j - pad, y1: j + pad,
        line: { color, width }, fillcolor: "rgba(0,0,0,0)", layer: "above" });
    }
  }
  for (const m of opts.marks || []) {
    data.push({
      type: "scatter", mode: "markers+text", name: m.label, showlegend: false,
      x: [String(m.t)], y: [String(m.b)], text: ["★"], textposition: "top right",
      textfont: { size: 16, color: "#ffffff" },
      marker: { symbol: "star", size: 14, color: "#ffffff", line: { width: 1.5, color: "#000" } },
      hovertemplate: `${m.label}: biceps %{y} / triceps %{x}<extra></extra>`,
    });
  }
  const layout = {
    font: FONT,
    margin: { l: 70, r: 10, t: 10, b: 56 },
    height: Math.max(300, Math.min(460, bs.length * 52 + 80)),
    xaxis: { title: { text: "Triceps threshold" }, type: "category", fixedrange: true, range: [-0.5, ts.length - 0.5] },
    yaxis: { title: { text: "Biceps threshold" }, type: "category", fixedrange: true, range: [-0.5, bs.length - 0.5] },
    plot_bgcolor: "#e9ecef",
    paper_bgcolor: "rgba(0,0,0,0)",
    shapes,
  };
  await Plotly.react(el, data, layout, { ...CONFIG, displayModeBar: false });
  if (!el.dataset.clickBound) {
    el.dataset.clickBound = "1";
    el.on("plotly_click", (ev) => {
      const p = ev.points?.[0];
      if (!p || p.x === undefined || p.y === undefined) return;
      el._exotuneToggle?.(Number(p.y), Number(p.x));
    });
  }
  el._exotuneToggle = opts.onToggle; // rebound on every draw: the latest handler wins
  el.dataset.better = better || "";
}

// --- traces with 95% bands, one panel per pair (the paper's Figures 6 and 7) ------------------
//
// The panels share one pair of axes, each panel offset to its place in the grid, so that the
// figure has the same few traces (per signal a band and a mean, holding every pair, one pair
// after another) whatever the number of pairs. Plotly's drawing time grows with subplots and
// traces: 49 subplots of six traces each took about a second (docs/adr/0009).

const TRACE_GEOMETRY = { l: 64, r: 12, t: 40, b: 60, titlePx: 22, gapPx: 26, gapXPx: 18 };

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

/** Draw the traces answer: angle, biceps and triceps mean with 95% band per pair panel. */
export async function traces(el, answer, { align }) {
  const Plotly = await loadPlotly();
  const pairs = answer.pairs;
  const g = TRACE_GEOMETRY;
  const width = el.clientWidth || 900;
  const { cols, rows } = traceGrid(pairs.length, width);
  const plotW = width - g.l - g.r;
  const panelW = plotW / cols, innerW = panelW - g.gapXPx;
  const panelH = Math.max(150, Math.min(300, panelW * 0.62));
  const rowPx = panelH + g.titlePx + g.gapPx;
  const height = rows * rowPx + 90;
  const plotH = height - g.t - g.b;
  // Shared ranges: every step recorded (as one x axis for all panels did), and the means and
  // the physical range (angle 0-135 deg, efforts 0-100); a band wider than that (few episodes)
  // is cut at the panel's edge rather than squashing every mean line.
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
  // Data units per pixel, and each panel's origin (its x = 0 and its y = yLo) in axis units.
  const ux = xMax / innerW, uy = (yHi - yLo) / panelH;
  const origin = (i) => {
    const r = Math.floor(i / cols), c = i % cols;
    return [ux * (c * panelW + g.gapXPx / 2), uy * (plotH - r * rowPx - g.titlePx - panelH)];
  };
  const xStep = niceStep(xMax, Math.max(2, Math.floor(innerW / 70)));
  const yTicks = [];
  for (let v = Math.ceil(yLo / 50) * 50; v <= yHi; v += 50) yTicks.push(v);

  const label = (p) => (panelW >= 260 ? `bi-th ${p.biceps_threshold}, tri-th ${p.triceps_threshold} · ${p.episodes} episodes`
    : `${p.biceps_threshold} / ${p.triceps_threshold} (n=${p.episodes})`);
  const band = Object.fromEntries(SIGNALS.map((s) => [s.key, { x: [], y: [] }]));
  const mean = Object.fromEntries(SIGNALS.map((s) => [s.key, { x: [], y: [] }]));
  const hover = [];
  const grid = { x: [], y: [] }, frame = { x: [], y: [] };
  // Titles and tick labels as text traces: Plotly measures every axis tick label one by
  // one (a layout each), which for a dozen rows of panels took longer than the curves.
  const titles = { x: [], y: [], text: [] }, xTicks = { x: [], y: [], text: [] }, yLabels = { x: [], y: [], text: [] };
  const seg = (t, x0, y0, x1, y1) => { t.x.push(x0, x1, null); t.y.push(y0, y1, null); };
  pairs.forEach((p, i) => {
    const [ox, oy] = origin(i);
    const X = (x) => ox + x, Y = (v) => (v === null ? null : oy + clamp(v, yLo, yHi) - yLo);
    const name = `biceps ${p.biceps_threshold} / triceps ${p.triceps_threshold}`;
    for (const s of SIGNALS) {
      const b = p[s.key], m = mean[s.key], bd = band[s.key];
      for (let k = 0; k < p.step.length; k++) { m.x.push(X(p.step[k])); m.y.push(Y(b.mean[k])); }
      m.x.push(null); m.y.push(null);
      // the band as closed polygons, one per run of steps where it exists
      let k = 0;
      while (k < p.step.length) {
        if (b.lo[k] === null || b.hi[k] === null) { k++; continue; }
        let j = k;
        while (j < p.step.length && b.lo[j] !== null && b.hi[j] !== null) j++;
        for (let q = k; q < j; q++) { bd.x.push(X(p.step[q])); bd.y.push(Y(b.hi[q])); }
        for (let q = j - 1; q >= k; q--) { bd.x.push(X(p.step[q])); bd.y.push(Y(b.lo[q])); }
        bd.x.push(null); bd.y.push(null);
        k = j;
      }
    }
    const num = (v, d = 1) => (v === null ? "–" : v.toFixed(d));
    for (let k = 0; k < p.step.length; k++) {
      hover.push(`${name}<br>${stepText(p.step[k], align)}<br>angle ${num(p.angle.mean[k])}°`
        + `<br>biceps ${num(p.biceps.mean[k])} · triceps ${num(p.triceps.mean[k])}`);
    }
    hover.push(null);
    // frame, grid lines, title; tick labels under the lowest panel of each column
    const x1 = X(xMax), y0 = oy, y1 = oy + (yHi - yLo);
    frame.x.push(ox, x1, x1, ox, ox, null);
    frame.y.push(y0, y0, y1, y1, y0, null);
    for (let x = xStep; x < xMax; x += xStep) seg(grid, X(x), y0, X(x), y1);
    for (const v of yTicks) seg(grid, ox, Y(v), x1, Y(v));
    titles.x.push((ox + x1) / 2); titles.y.push(y1); titles.text.push(label(p));
    if (i + cols >= pairs.length) {
      for (let x = 0; x <= xMax + 1e-9; x += xStep) { xTicks.x.push(X(x)); xTicks.y.push(y0); xTicks.text.push(String(Math.round(x))); }
    }
    if (i % cols === 0) {
      for (const v of yTicks) { yLabels.x.push(ox - 4 * ux); yLabels.y.push(Y(v)); yLabels.text.push(String(v)); }
    }
  });
  const meta = (signal, isBand) => ({ signal, band: isBand, pairs: pairs.map((p) => [p.biceps_threshold, p.triceps_threshold]) });
  const plain = { type: "scatter", hoverinfo: "skip", showlegend: false, cliponaxis: false };
  const data = [
    { ...plain, mode: "lines", x: grid.x, y: grid.y, line: { color: "#eceff2", width: 1 } },
    ...SIGNALS.map((s) => ({
      type: "scatter", mode: "lines", x: band[s.key].x, y: band[s.key].y,
      fill: "toself", fillcolor: rgba(COLORS[s.key], BAND_ALPHA), line: { width: 0 },
      hoverinfo: "skip", name: `${s.name}: 95% CI`, legendgroup: `${s.key}-band`, meta: meta(s.key, true),
    })),
    ...SIGNALS.map((s) => ({
      type: "scatter", mode: "lines", x: mean[s.key].x, y: mean[s.key].y,
      line: { color: COLORS[s.key], width: 1.8 }, connectgaps: false, name: s.name, legendgroup: s.key,
      text: hover, hovertemplate: "%{text}<extra></extra>", meta: meta(s.key, false),
    })),
    { ...plain, mode: "lines", x: frame.x, y: frame.y, line: { color: "#9aa4ad", width: 1 } },
    { ...plain, mode: "text", x: titles.x, y: titles.y, text: titles.text, textposition: "top center", textfont: { size: 12, color: COLORS.ink } },
    { ...plain, mode: "text", x: xTicks.x, y: xTicks.y, text: xTicks.text, textposition: "bottom center", textfont: { size: 11, color: "#57606a" } },
    { ...plain, mode: "text", x: yLabels.x, y: yLabels.y, text: yLabels.text, textposition: "middle left", textfont: { size: 11, color: "#57606a" } },
  ];
  const layout = {
    font: FONT,
    height,
    margin: { l: g.l, r: g.r, t: g.t, b: g.b },
    hovermode: "closest",
    hoverlabel: { namelength: -1 },
    showlegend: true,
    legend: { orientation: "h", x: 0, y: 1, yanchor: "bottom", yref: "paper", xanchor: "left", font: { size: 12 } },
    paper_bgcolor: "rgba(0,0,0,0)",
    plot_bgcolor: "rgba(0,0,0,0)",
    xaxis: { range: [0, ux * plotW], showgrid: false, zeroline: false, showticklabels: false, ticks: "",
      title: { text: align === "normalized" ? "Normalised time (% of episode)" : "Step number", standoff: 16, font: { size: 12 } } },
    yaxis: { range: [0, uy * plotH], showgrid: false, zeroline: false, showticklabels: false, ticks: "",
      title: { text: "Angle (°) · effort (0–100)", standoff: 30, font: { size: 11 } } },
  };
  await Plotly.react(el, data, layout, CONFIG);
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

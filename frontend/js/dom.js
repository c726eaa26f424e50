// DOM helpers. Everything that came from the API is inserted as text: strings become
// text nodes, never markup: the dashboard never parses strings as HTML.

/**
 * h("button", {class: "btn", onclick: fn}, "Save") -> an element.
 * Attributes: `class`, `text`, `on<event>` (listeners), `dataset`, booleans, others
 * via setAttribute. Children: nodes, strings (as text), arrays, null/false (skipped).
 */
export function h(tag, attrs = {}, ...children) {
  const el = document.createElement(tag);
  for (const [key, value] of Object.entries(attrs || {})) {
    if (value === null || value === undefined || value === false) continue;
    if (key === "class") el.className = value;
    else if (key === "text") el.textContent = String(value);
    else if (key === "dataset") Object.assign(el.dataset, value);
    else if (key.startsWith("on") && typeof value === "function") {
      el.addEventListener(key.slice(2), value);
    } else if (key === "value" && "value" in el) el.value = value;
    else if (value === true) el.setAttribute(key, "");
    else el.setAttribute(key, String(value));
  }
  append(el, children);
  return el;
}

export function append(el, children) {
  for (const child of children.flat(Infinity)) {
    if (child === null || child === undefined || child === false) continue;
    el.append(child instanceof Node ? child : document.createTextNode(String(child)));
  }
  return el;
}

/** Replace an element's children. */
export function replace(el, ...children) {
  el.replaceChildren();
  return append(el, children);
}

let uid = 0;
/** A page-unique id for label/aria wiring. */
export function newId(prefix = "id") {
  uid += 1;
  return `${prefix}-${uid}`;
}

// --- formatting -----------------------------------------------------------------------------

const FORMATS = new Map(); // one Intl.NumberFormat per option set: making one per call is slow

export function fmt(value, digits = 1) {
  if (value === null || value === undefined || Number.isNaN(value)) return "–";
  if (typeof value !== "number") return String(value);
  const min = Number.isInteger(value) ? 0 : Math.min(digits, 3);
  const key = `${min}|${digits}`;
  if (!FORMATS.has(key)) {
    FORMATS.set(key, new Intl.NumberFormat("en-GB", { minimumFractionDigits: min, maximumFractionDigits: digits }));
  }
  return FORMATS.get(key).format(value);
}

/** A threshold pair as clinicians say it: "biceps 20 / triceps 25". */
export function pairText(b, t) {
  return `biceps ${fmt(b, 1)} / triceps ${fmt(t, 1)}`;
}

/**
 * The guard's verdict on changing thresholds during the task (a recommendation's `dynamic`,
 * docs/adr/0027 and 0029: offered, it says both gains) in one sentence; null without a trained model's verdict. Not offered with a
 * valued change: holding the pair is as good or better; nothing valued: the reason, which
 * says why (too few episodes).
 */
export function dynamicSentence(d) {
  if (!d) return null;
  const held = d.held_pair ? pairText(d.held_pair[0], d.held_pair[1]) : "the recommended pair";
  const g = d.gain;
  if (d.offered && g) {
    const og = d.objective_gain;
    const score = og
      ? `; the score the pairs are ranked by rises by ${fmt(og.mean, 2)} (95%: ${fmt(og.ci_low, 2)}–${fmt(og.ci_high, 2)})`
      : "";
    return `Changing thresholds during the task is expected to do better than holding ${held} by ${fmt(g.mean, 3)} `
      + `(95%: ${fmt(g.ci_low, 3)}–${fmt(g.ci_high, 3)}, in average clinical reward per step)${score}.`;
  }
  if (g) return `Holding ${held} is as good as or better than changing thresholds during the task.`;
  return d.reason;
}

export function pairKey(b, t) {
  return `${+b}-${+t}`;
}

export function fmtDate(value) {
  if (!value) return "–";
  const d = new Date(value);
  if (Number.isNaN(d.getTime())) return String(value);
  if (/^\d{4}-\d{2}-\d{2}$/.test(value)) {
    return d.toLocaleDateString("en-GB", { year: "numeric", month: "short", day: "numeric", timeZone: "UTC" });
  }
  return d.toLocaleString("en-GB", {
    year: "numeric", month: "short", day: "numeric", hour: "2-digit", minute: "2-digit",
  });
}

export function fmtBytes(n) {
  if (n < 1024) return `${n} B`;
  if (n < 1024 * 1024) return `${(n / 1024).toFixed(1)} kB`;
  return `${(n / 1024 / 1024).toFixed(1)} MB`;
}

export function plural(n, one, many = `${one}s`) {
  return `${fmt(n, 0)} ${n === 1 ? one : many}`;
}

// The outcome metrics' names in the dashboard's words: one table for every view.
/** Display names where the registry's own name does not read well. */
const NAMES = {
  rom_deg: "ROM per movement", range_deg: "Range of motion", sparc: "Smoothness (SPARC)",
  cocontraction: "Co-contraction", onset_latency_s: "Onset latency", speed_peaks: "Speed peaks per movement",
  low_drive_motion: "Motion not driven", effort_mean: "Mean effort",
};

/** A metric's display name: "Motion not driven" for low_drive_motion, "Path per min" for path_per_min. */
export function metricName(name) {
  if (NAMES[name]) return NAMES[name];
  const plain = name.replaceAll("_", " ");
  return `${plain[0].toUpperCase()}${plain.slice(1)}`;
}

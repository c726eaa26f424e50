// One recommendation card per task: the pair, what changes for the patient against the current
// setting, the flags in words, the confidence and what it means, the objective (changeable),
// data support, alternatives, the newest model with its evaluation, and "mark as applied".

import * as api from "../api.js";
import { dynamicSentence, fmt, fmtDate, h, metricName, plural, replace } from "../dom.js";
import { viewSignal } from "../state.js";
import { confirmationBlock, empty, field, loadInto, setBusy, showError, toast } from "../ui.js";
import { patientShell } from "./shell.js";

/** The outcome measures the card compares, in the clinician's words (``models/outcomes.py``). */
const CHANGES = [
  { name: "effort_mean", label: metricName("effort_mean"), unit: "effort units", better: "lower", hint: "mean biceps + triceps effort over the episode" },
  // low_drive_motion, not unintended_motion: it ranks pairs by the motion the person did not
  // drive as the simulator's truth does (docs/design/outcomes.md), where unintended_motion
  // misses what noise triggers above the resting band (and reads 0 at most pairs of the demo)
  { name: "low_drive_motion", label: metricName("low_drive_motion"), unit: "°/min", better: "lower", hint: "movement while the muscle moving the arm that way was barely active" },
  { name: "range_deg", label: metricName("range_deg"), unit: "°", better: "higher", hint: "largest minus smallest elbow angle" },
];
const PRESET_WORDS = {
  balanced: "Balanced (default)",
  least_effort: "Least effort",
  least_unintended_motion: "Least unintended motion",
  largest_range: "Largest range",
  custom: "Custom weights",
};

export async function renderRecommendations(main, route) {
  const shell = await patientShell(main, route, "recommendations");
  if (!shell) return;
  const { patient, content } = shell;
  const loaded = await loadInto(content, () => Promise.all([api.recommendations(patient.id), api.listApplied(patient.id)]),
    { text: "Loading recommendations…", failure: "The recommendations could not be loaded" });
  if (!loaded || viewSignal().aborted) return;
  const [recs, applied] = loaded;
  const history = h("section", { class: "card", "aria-labelledby": "ap-h" });
  const appliedList = applied.items || [];
  const redrawHistory = () => drawHistory(history, appliedList);
  const refresh = () => renderRecommendations(main, route);
  const cards = recs.items.map((r) => recommendationCard(patient, r, appliedList, redrawHistory, refresh));
  const withoutModel = (patient.tasks || []).filter((t) => !recs.items.some((r) => r.task === t));
  replace(content,
    cards.length ? h("div", { class: "rec-grid" }, cards)
      : h("section", { class: "card" }, empty("No recommendation yet: upload sessions first.",
        h("a", { href: `#/patients/${patient.id}/sessions`, class: "btn btn-primary" }, "Go to sessions"))),
    withoutModel.length && cards.length
      ? h("p", { class: "muted" }, `No usable episodes of ${withoutModel.join(", ")} yet.`)
      : null,
    history);
  redrawHistory();
}

function pair(b, t) {
  return h("span", { class: "pair" },
    h("span", { class: "pair-b" }, h("span", { class: "pair-label" }, "Biceps"), " ", fmt(b, 1)),
    h("span", { class: "pair-t" }, h("span", { class: "pair-label" }, "Triceps"), " ", fmt(t, 1)));
}

/** The stored evaluation, in plain words. */
function evaluationWords(ev) {
  if (!ev || !Object.keys(ev).length) return [h("p", { class: "muted" }, "This model has no stored evaluation.")];
  const out = [];
  const sentences = [];
  if (ev.held_out === true) sentences.push(`Checked on ${plural(ev.n_episodes ?? 0, "held-out episode")} the model never trained on${ev.n_transitions ? ` (${fmt(ev.n_transitions, 0)} transitions)` : ""}.`);
  else if (ev.held_out === false) sentences.push("There were too few episodes to hold any out, so these scores use the training episodes and are optimistic.");
  if (typeof ev.rank_correlation === "number") sentences.push(`Across the recorded pairs, the model ranks pairs like the observed rewards do with a rank correlation of ${fmt(ev.rank_correlation, 2)} (1 = the same order).`);
  out.push(h("p", {}, sentences.join(" ") || "See the method below."));
  // the training's own figures (TD error, average value, ...) are for the details below
  const extras = Object.entries(ev).filter(([k, v]) => !["held_out", "n_episodes", "n_transitions", "rank_correlation", "method", "per_pair"].includes(k)
    && (typeof v === "number" || typeof v === "string" || typeof v === "boolean"));
  if (ev.method || extras.length || ev.per_pair?.length) {
    out.push(h("details", { class: "method" }, h("summary", {}, "Method, in full, and the check per recorded pair"),
      ev.method ? h("p", {}, String(ev.method)) : null,
      extras.length ? h("dl", { class: "kv" }, extras.flatMap(([k, v]) => [h("dt", {}, k.replace(/_/g, " ")), h("dd", {}, typeof v === "number" ? fmt(v, 4) : String(v))])) : null,
      ev.per_pair?.length ? h("div", { class: "table-wrap" }, h("table", { class: "table table-compact" },
        h("caption", {}, "Per recorded pair: the model's predicted mean reward against the observed one"),
        h("thead", {}, h("tr", {}, ["Pair", "Episodes", "Predicted", "Observed"].map((c) => h("th", { scope: "col" }, c)))),
        h("tbody", {}, ev.per_pair.map((p) => h("tr", {},
          h("td", {}, `${fmt(p.biceps_threshold, 1)}/${fmt(p.triceps_threshold, 1)}`), h("td", { class: "num" }, String(p.n_episodes ?? "–")),
          h("td", { class: "num" }, fmt(p.predicted_mean_reward, 3)), h("td", { class: "num" }, fmt(p.observed_mean_reward, 3))))))) : null));
  }
  return out;
}

/** Fewer episodes than this: an interval is shown greyed, with "few episodes". */
const FEW_EPISODES = 3;

/**
 * "42.1 (95%: 38.0–46.2)", or the mean alone with fewer than two episodes; from fewer than
 * FEW_EPISODES episodes the interval is greyed and says so (two episodes give wide ones).
 */
function withInterval(m, digits = 1, episodes = null, noInterval = " (one episode: no interval)") {
  if (!m || typeof m.mean !== "number") return h("span", { class: "muted" }, "not measured");
  const few = typeof episodes === "number" && episodes < FEW_EPISODES;
  return h("span", {}, h("strong", {}, fmt(m.mean, digits)),
    typeof m.ci_low === "number" && typeof m.ci_high === "number"
      ? h("span", { class: few ? "muted small few-episodes" : "muted small", title: few ? "an interval from so few episodes is rough" : null },
        ` (95%: ${fmt(m.ci_low, digits)}–${fmt(m.ci_high, digits)}${few ? "; few episodes" : ""})`)
      : (noInterval ? h("span", { class: "muted small" }, noInterval) : null));
}

const samePlace = (a, b) => Array.isArray(a) && Array.isArray(b) && a[0] === b[0] && a[1] === b[1];

/**
 * The change from the current setting to the recommended pair, in words. "No change" is
 * said only of the same pair: two pairs measured at one recorded pair (both borrowing its
 * numbers) cannot be told apart, and the words say so.
 */
export function changeWords(c, now, next, cur, pred) {
  if (typeof now?.mean !== "number" || typeof next?.mean !== "number") return h("span", { class: "muted" }, "–");
  if (samePlace(cur?.measured_at, pred?.measured_at))
    return h("span", { class: "muted" }, `not told apart: both measured at ${fmt(pred.measured_at[0], 1)}/${fmt(pred.measured_at[1], 1)}`);
  const d = next.mean - now.mean;
  const unrecorded = [cur, pred].some((x) => x?.source === "nearest_recorded");
  // a difference that rounds to zero at the shown digit has no sign and no verdict
  if (Math.round(Math.abs(d) * 10) === 0)
    return h("span", { class: "muted" }, `0 ${c.unit} (no difference at this precision)`);
  const better = c.better === "lower" ? d < 0 : d > 0;
  const separated = [now.ci_low, now.ci_high, next.ci_low, next.ci_high].every((v) => typeof v === "number")
    && (next.ci_high < now.ci_low || next.ci_low > now.ci_high);
  return h("span", { class: better ? "change-better" : "change-worse" },
    `${d > 0 ? "+" : "−"}${fmt(Math.abs(d), 1)} ${c.unit} (${better ? "better" : "worse"})`,
    h("span", { class: "muted small" }, (separated ? ", clearly" : ", within the uncertainty") + (unrecorded ? "; one pair never recorded: its numbers are its nearest recorded pair's" : "")));
}

function changesTable(r) {
  const pred = r.predicted, cur = r.current;
  if (!pred) return h("p", { class: "muted" }, "No outcome measures for this pair.");
  const samePair = cur && cur.biceps_threshold === r.biceps_threshold && cur.triceps_threshold === r.triceps_threshold;
  return h("div", { "data-testid": "changes" },
    h("div", { class: "table-wrap" }, h("table", { class: "table table-compact rec-changes" },
      h("thead", {}, h("tr", {},
        h("th", { scope: "col" }, "Measure"),
        h("th", { scope: "col" }, cur ? `Now (${fmt(cur.biceps_threshold, 1)}/${fmt(cur.triceps_threshold, 1)})` : "Now"),
        h("th", { scope: "col" }, `Recommended (${fmt(r.biceps_threshold, 1)}/${fmt(r.triceps_threshold, 1)})`),
        h("th", { scope: "col" }, "Change"))),
      h("tbody", {}, CHANGES.map((c) => h("tr", { "data-metric": c.name },
        h("th", { scope: "row" }, c.label, h("span", { class: "hint" }, `${c.unit}, ${c.better} is better: ${c.hint}`)),
        h("td", {}, cur ? withInterval(cur.metrics?.[c.name], 1, cur.episodes) : h("span", { class: "muted" }, "–")),
        h("td", {}, withInterval(pred.metrics?.[c.name], 1, pred.episodes)),
        h("td", {}, cur && !samePair ? changeWords(c, cur.metrics?.[c.name], pred.metrics?.[c.name], cur, pred)
          : h("span", { class: "muted" }, samePair ? "no change" : "–"))))))),
    h("p", { class: "hint" }, `Recommended: ${pred.label}.`,
      cur ? (samePair ? ` It is the setting applied now (since ${fmtDate(cur.applied_at)}): nothing changes.` : ` Now: the pair applied on ${fmtDate(cur.applied_at)}, ${cur.label}.`)
        : " No setting has been recorded as applied for this task yet, so there is nothing to compare with.",
      " Intervals: 95% over the pair's episodes."));
}

function confidenceBlock(r) {
  const conf = typeof r.confidence === "number" ? Math.max(0, Math.min(1, r.confidence)) : null;
  if (conf === null) return h("p", { class: "muted" }, "not computed");
  const pct = Math.round(conf * 100);
  const words = r.estimator === "surrogate"
    ? r.definitions?.confidence || ""
    : r.definitions?.confidence || "";
  return h("div", { "data-testid": "confidence" },
    h("p", {}, h("meter", { min: 0, max: 1, value: conf, "aria-label": "confidence" }), ` ${pct}%`),
    h("p", { class: "hint" }, words,
      typeof r.p_best === "number" ? ` Chance that it is the single best pair: ${Math.round(r.p_best * 100)}%.` : "",
      r.gap && r.runner_up ? ` Against the runner-up (${fmt(r.runner_up[0], 1)}/${fmt(r.runner_up[1], 1)}) its expected score is higher by ${fmt(r.gap.mean, 2)} (95%: ${fmt(r.gap.ci_low, 2)} to ${fmt(r.gap.ci_high, 2)}).` : ""));
}

/** The objective the pair was chosen by, with a way to change it (PUT objective, then refresh). */
function objectiveBlock(patient, r, refresh) {
  const box = h("div", { class: "rec-objective", "data-testid": "objective" });
  const obj = r.objective;
  if (!obj) {
    replace(box, h("h4", {}, "Objective"), h("p", { class: "muted" }, "This recommendation came from a model's reward (legacy), not from the clinical objective."));
    return box;
  }
  const words = (w) => Object.entries(w || {}).sort((a, b) => b[1] - a[1])
    .map(([k, v]) => `${metricName(k).toLowerCase()} ${Math.round(v * 100) / 100}`).join(", ");
  const weights = words(obj.weights);
  // the patient's own sensors (pressure, annotations) enter where the logs carry them
  const sensors = words(obj.sensor_weights);
  const select = h("select", { name: "preset", "data-testid": "objective-preset" },
    Object.entries(PRESET_WORDS).filter(([k]) => k !== "custom" || obj.preset === "custom")
      .map(([k, label]) => h("option", { value: k, selected: k === obj.preset }, label)));
  const save = h("button", { type: "submit", class: "btn btn-small", "data-testid": "objective-save" }, "Save and recompute");
  const form = h("form", { class: "field-row" }, field("What matters most", select), h("div", { class: "field" }, save));
  form.addEventListener("submit", async (e) => {
    e.preventDefault();
    if (select.value === "custom") return;
    setBusy(save, true, "Saving…");
    try {
      // keep the stored bounds: a preset change is not a change of the threshold range
      const stored = await api.getObjective(patient.id, r.task);
      await api.putObjective(patient.id, { task: r.task, preset: select.value, bounds: stored.bounds });
      toast(`Objective for ${r.task}: ${PRESET_WORDS[select.value]}. Recomputed.`, { kind: "success" });
      refresh();
    } catch (err) {
      showError("The objective could not be saved", err);
      setBusy(save, false);
    }
  });
  replace(box, h("h4", {}, "Objective"),
    h("p", {}, h("strong", {}, PRESET_WORDS[obj.preset] || obj.preset), h("span", { class: "muted small" }, ` weighs ${weights}`),
      sensors ? h("span", { class: "muted small", "data-testid": "objective-sensors" }, `; where the logs carry pressure sensors or annotations, also ${sensors}`) : null),
    form);
  return box;
}

function fqeBlock(r) {
  if (!r.fqe) return null;
  const f = r.fqe;
  return h("details", { class: "method", "data-testid": "fqe" }, h("summary", {}, "The trained model's own estimate (research)"),
    h("p", {}, `Model #${f.model_id} rates ${f.value_at[0] === r.biceps_threshold && f.value_at[1] === r.triceps_threshold ? "this pair" : `the nearest recorded pair ${fmt(f.value_at[0], 1)}/${fmt(f.value_at[1], 1)}`} at `,
      withInterval(f.value, 3, null, ""), ` on its own reward scale; its own best pair is ${fmt(f.best.biceps_threshold, 1)}/${fmt(f.best.triceps_threshold, 1)} (`, withInterval(f.best.value, 3, null, ""), "). It is shown beside the recommendation, not used to choose it."),
    h("p", { class: "hint" }, `Method: ${f.definition}.`));
}

function recommendationCard(patient, r, appliedList, onApplied, refresh) {
  const s = r.support || {};
  const last = h("div", { class: "last-applied", "data-testid": "last-applied" });
  const drawLast = () => {
    const a = appliedList.find((x) => x.task === r.task);
    replace(last, h("h4", {}, "Applied most recently"),
      a ? h("p", {}, pair(a.biceps_threshold, a.triceps_threshold),
        h("span", { class: "muted small" }, ` on ${fmtDate(a.created_at)}, ${a.source === "recommendation" ? `from the recommendation${a.model_id ? ` of model #${a.model_id}` : ""}` : "set manually"}${a.applied_by_name ? ` by ${a.applied_by_name}` : ""}`))
        : h("p", { class: "muted" }, "Nothing recorded as applied for this task yet."));
  };
  drawLast();
  const record = async (button, body) => {
    setBusy(button, true, "Saving…");
    try {
      const row = await api.markApplied(patient.id, body);
      appliedList.unshift(row);
      drawLast();
      onApplied();
      toast(`Recorded: ${r.task} set to biceps ${fmt(body.biceps_threshold, 1)} / triceps ${fmt(body.triceps_threshold, 1)}.`, { kind: "success" });
      refresh();
    } catch (err) {
      showError("The setting could not be recorded", err);
    } finally {
      setBusy(button, false);
    }
  };
  const apply = h("button", { type: "button", class: "btn btn-primary", "data-testid": "mark-applied" }, "Mark as applied");
  apply.addEventListener("click", () => record(apply, {
    task: r.task, biceps_threshold: r.biceps_threshold, triceps_threshold: r.triceps_threshold,
    source: "recommendation", model_id: r.model_id,
  }));
  const mb = h("input", { type: "number", min: 0, max: 100, step: "any", class: "num-input", value: r.biceps_threshold });
  const mt = h("input", { type: "number", min: 0, max: 100, step: "any", class: "num-input", value: r.triceps_threshold });
  const manual = h("button", { type: "submit", class: "btn btn-small" }, "Record");
  const manualForm = h("form", { class: "field-row" }, field("Biceps", mb), field("Triceps", mt), h("div", { class: "field" }, manual));
  manualForm.addEventListener("submit", (e) => {
    e.preventDefault();
    const b = Number(mb.value), t = Number(mt.value);
    if (!mb.value || !mt.value || !(b >= 0 && b <= 100 && t >= 0 && t <= 100)) {
      showError("Check the thresholds", { errors: [{ message: "Both thresholds are needed, between 0 and 100." }] });
      return;
    }
    record(manual, { task: r.task, biceps_threshold: b, triceps_threshold: t, source: "manual" });
  });
  const messages = r.messages || [];
  return h("article", { class: "card rec-card", "data-task": r.task, "data-testid": "recommendation" },
    h("div", { class: "rec-head" }, h("h2", {}, `Task: ${r.task}`),
      r.stale ? h("span", { class: "badge status-stale", title: "The patient's data changed since the newest model was trained" }, "model stale: the data changed since training") : null),
    h("p", { class: "rec-pair", "data-testid": "recommended-pair" }, pair(r.biceps_threshold, r.triceps_threshold)),
    confirmationBlock(r.confirmation),
    r.dynamic ? h("p", { class: r.dynamic.offered ? "dynamic-verdict offered" : "dynamic-verdict", "data-testid": "dynamic-verdict",
      dataset: { offered: String(r.dynamic.offered) } }, dynamicSentence(r.dynamic)) : null,
    messages.length ? h("ul", { class: "rec-flags", "data-testid": "flags" }, messages.map((m) => h("li", {}, `⚠ ${m.charAt(0).toUpperCase()}${m.slice(1)}.`))) : null,
    h("h4", {}, "What changes for the patient"),
    changesTable(r),
    h("div", { class: "rec-facts" },
      h("div", {}, h("h4", {}, "Confidence"), confidenceBlock(r)),
      h("div", {}, h("h4", {}, "Data support"),
        s.never_recorded
          ? h("p", { class: "support-warn", "data-testid": "never-recorded" }, h("strong", {}, "⚠ Never recorded. "),
            "No episode was recorded at this pair; its value is estimated from the neighbouring pairs.",
            s.nearest_recorded ? ` Nearest recorded pair: ${fmt(s.nearest_recorded[0], 1)}/${fmt(s.nearest_recorded[1], 1)}${s.episodes_at_nearest ? ` (${plural(s.episodes_at_nearest, "episode")})` : ""}.` : "")
          : h("p", {}, h("strong", {}, "✓ Recorded: "), `${plural(s.episodes_there ?? 0, "episode")} at this pair.`))),
    objectiveBlock(patient, r, refresh),
    h("div", {}, h("h4", {}, "Alternatives"),
      r.alternatives?.length ? h("ol", { class: "alts" }, r.alternatives.map((a) => h("li", {},
        `biceps ${fmt(a.biceps_threshold, 1)} / triceps ${fmt(a.triceps_threshold, 1)}`,
        a.score ? h("span", { class: "muted small" }, ` expected score ${fmt(a.score.mean, 2)} (95% interval ${fmt(a.score.ci_low, 2)} to ${fmt(a.score.ci_high, 2)})`)
          : typeof a.value === "number" ? h("span", { class: "muted small" }, ` expected score ${fmt(a.value, 2)}`) : null)))
        : h("p", { class: "muted" }, "none")),
    r.method ? h("details", { class: "method" }, h("summary", {}, "How this pair was chosen"), h("p", {}, r.method)) : null,
    fqeBlock(r),
    h("div", {}, h("h4", {}, "Model"),
      r.model_id == null
        ? h("p", { class: "muted" }, "No model trained yet: the recommendation needs none. ", h("a", { href: `#/patients/${patient.id}/models` }, "Train one"), " for the dynamic policy.")
        : h("p", {}, `Newest model #${r.model_id} (${r.model_scope === "combined" ? "combined over all tasks" : `task ${r.task}`}). `,
          h("a", { href: `#/patients/${patient.id}/policy?model=${r.model_id}&task=${encodeURIComponent(r.task)}` }, "See its dynamic policy"))),
    r.model_id == null ? null : h("div", { class: "evaluation" }, h("h4", {}, "How the model was evaluated"), evaluationWords(r.evaluation)),
    last,
    h("div", { class: "actions" }, apply),
    h("details", { class: "advanced" }, h("summary", {}, "Record a different setting"), manualForm));
}

function drawHistory(box, list) {
  replace(box, h("h2", { id: "ap-h" }, "Settings applied to the device"),
    list.length ? h("div", { class: "table-wrap" }, h("table", { class: "table", "data-testid": "applied-table" },
      h("thead", {}, h("tr", {}, ["When", "Task", "Biceps", "Triceps", "Source", "By"].map((c) => h("th", { scope: "col" }, c)))),
      h("tbody", {}, list.map((a) => h("tr", {},
        h("td", {}, fmtDate(a.created_at)), h("td", {}, a.task), h("td", { class: "num" }, fmt(a.biceps_threshold, 1)),
        h("td", { class: "num" }, fmt(a.triceps_threshold, 1)),
        h("td", {}, a.source === "recommendation" ? `recommendation${a.model_id ? ` (model #${a.model_id})` : ""}` : "manual"),
        h("td", {}, a.applied_by_name || "–"))))))
      : empty("Nothing recorded as applied yet."));
}

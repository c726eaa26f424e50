// One recommendation card per task: the pair, confidence, data support, alternatives, model,
// how it was evaluated, the pair applied most recently, and "mark as applied".

import * as api from "../api.js";
import { fmt, fmtDate, h, plural, replace } from "../dom.js";
import { viewSignal } from "../state.js";
import { empty, errorBlock, field, loading, setBusy, showError, toast } from "../ui.js";
import { patientShell } from "./shell.js";

export async function renderRecommendations(main, route) {
  const shell = await patientShell(main, route, "recommendations");
  if (!shell) return;
  const { patient, content } = shell;
  replace(content, loading("Loading recommendations…"));
  let recs, applied;
  try {
    [recs, applied] = await Promise.all([api.recommendations(patient.id), api.listApplied(patient.id)]);
  } catch (err) {
    if (err.status === 401) return;
    replace(content, errorBlock("The recommendations could not be loaded", err));
    return;
  }
  if (viewSignal().aborted) return;
  const history = h("section", { class: "card", "aria-labelledby": "ap-h" });
  const appliedList = applied.items || [];
  const redrawHistory = () => drawHistory(history, appliedList);
  const cards = recs.items.map((r) => recommendationCard(patient, r, appliedList, redrawHistory));
  const withoutModel = (patient.tasks || []).filter((t) => !recs.items.some((r) => r.task === t));
  replace(content,
    cards.length ? h("div", { class: "rec-grid" }, cards)
      : h("section", { class: "card" }, empty("No recommendation yet: train a model first.",
        h("a", { href: `#/patients/${patient.id}/models`, class: "btn btn-primary" }, "Go to training"))),
    withoutModel.length && cards.length
      ? h("p", { class: "muted" }, `No model covers ${withoutModel.join(", ")} yet. `, h("a", { href: `#/patients/${patient.id}/models` }, "Train one."))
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
  if (typeof ev.td_error === "number") sentences.push(`TD error ${fmt(ev.td_error, 4)}: how far the model's values are from its own one-step predictions (lower is more self-consistent).`);
  if (typeof ev.average_value === "number") sentences.push(`Average value ${fmt(ev.average_value, 3)}.`);
  if (typeof ev.rank_correlation === "number") sentences.push(`Across the recorded pairs, the model ranks pairs like the observed rewards do with a rank correlation of ${fmt(ev.rank_correlation, 2)} (1 = the same order).`);
  out.push(h("p", {}, sentences.join(" ") || "See the method below."));
  const extras = Object.entries(ev).filter(([k, v]) => !["held_out", "n_episodes", "n_transitions", "td_error", "average_value", "rank_correlation", "method", "per_pair"].includes(k)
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

function recommendationCard(patient, r, appliedList, onApplied) {
  const s = r.support || {};
  const last = h("div", { class: "last-applied", "data-testid": "last-applied" });
  const drawLast = () => {
    const a = appliedList.find((x) => x.task === r.task);
    replace(last, h("h4", {}, "Applied most recently"),
      a ? h("p", {}, pair(a.biceps_threshold, a.triceps_threshold),
        h("span", { class: "muted small" }, ` on ${fmtDate(a.created_at)}, ${a.source === "recommendation" ? `from the recommendation${a.model_id ? ` of model #${a.model_id}` : ""}` : "set manually"}${a.applied_by ? ` by ${a.applied_by}` : ""}`))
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
  const conf = typeof r.confidence === "number" ? Math.max(0, Math.min(1, r.confidence)) : null;
  return h("article", { class: "card rec-card", "data-task": r.task, "data-testid": "recommendation" },
    h("div", { class: "rec-head" }, h("h2", {}, `Task: ${r.task}`),
      r.stale ? h("span", { class: "badge status-stale", title: "The patient's data changed since this model was trained" }, "stale: the data changed since training") : null),
    h("p", { class: "rec-pair", "data-testid": "recommended-pair" }, pair(r.biceps_threshold, r.triceps_threshold)),
    h("div", { class: "rec-facts" },
      h("div", {}, h("h4", {}, "Confidence"),
        conf === null ? h("p", { class: "muted" }, "not computed")
          : h("p", {}, h("meter", { min: 0, max: 1, value: conf, "aria-label": "confidence" }), ` ${Math.round(conf * 100)}%`),
        r.definitions?.confidence ? h("p", { class: "hint" }, r.definitions.confidence) : null),
      h("div", {}, h("h4", {}, "Data support"),
        s.never_recorded
          ? h("p", { class: "support-warn", "data-testid": "never-recorded" }, h("strong", {}, "⚠ Never recorded. "),
            "No episode was recorded at this pair; its value is interpolated by the model.",
            s.nearest_recorded ? ` Nearest recorded pair: ${fmt(s.nearest_recorded[0], 1)}/${fmt(s.nearest_recorded[1], 1)}${s.episodes_at_nearest ? ` (${plural(s.episodes_at_nearest, "episode")})` : ""}.` : "")
          : h("p", {}, h("strong", {}, "✓ Recorded: "), `${plural(s.episodes_there ?? 0, "episode")} at this pair.`))),
    h("div", {}, h("h4", {}, "Alternatives"),
      r.alternatives?.length ? h("ol", { class: "alts" }, r.alternatives.map((a) => h("li", {},
        `biceps ${fmt(a.biceps_threshold, 1)} / triceps ${fmt(a.triceps_threshold, 1)}`,
        typeof a.value === "number" ? h("span", { class: "muted small" }, ` value ${fmt(a.value, 3)}`) : null)))
        : h("p", { class: "muted" }, "none")),
    h("div", {}, h("h4", {}, "Model"),
      h("p", {}, `Model #${r.model_id} (${r.model_scope === "combined" ? "combined over all tasks" : `task ${r.task}`}), trained ${fmtDate(r.created_at)}. `,
        h("a", { href: `#/patients/${patient.id}/policy?model=${r.model_id}&task=${encodeURIComponent(r.task)}` }, "See its dynamic policy"))),
    h("div", { class: "evaluation" }, h("h4", {}, "How it was evaluated"), evaluationWords(r.evaluation)),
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
        h("td", {}, a.applied_by || "–"))))))
      : empty("Nothing recorded as applied yet."));
}

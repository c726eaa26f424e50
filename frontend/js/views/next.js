// "Next to record": the threshold pairs to record next for a task, the best so far with its
// interval, a progress line and the stop message (POST /patients/{id}/proposals), and a
// button that copies the pairs for the device. Also the "Start fitting a task" entry of the
// patient page, for a task with no data yet.

import * as api from "../api.js";
import { dynamicSentence, fmt, h, newId, pairText, plural, replace } from "../dom.js";
import { navigate } from "../state.js";
import { confirmationBlock, errorBlock, field, loading, showError, toast } from "../ui.js";
import { preferenceControl } from "./preference.js";

const DEFAULT_COUNT = 4;

/** The pairs as one line per pair, the way they are typed into the device app. */
export function pairsText(task, answer) {
  return [`${task}: threshold pairs to record next`,
    ...answer.proposals.map((p, i) => `${i + 1}. biceps ${p.biceps_threshold} / triceps ${p.triceps_threshold}`)].join("\n");
}

async function copyText(text, fallbackBox) {
  try {
    if (!navigator.clipboard?.writeText) throw new Error("no clipboard");
    await navigator.clipboard.writeText(text);
    toast("The pairs are copied: paste them where you set up the device.", { kind: "success" });
  } catch {
    // No clipboard (plain http, or permission refused): the text, selected, to copy by hand.
    const area = h("textarea", { class: "copy-fallback", rows: text.split("\n").length, readonly: true, "aria-label": "The pairs to copy", "data-testid": "copy-fallback" }, text);
    replace(fallbackBox, h("p", { class: "hint" }, "Copying is not available here: select the text and copy it."), area);
    area.focus();
    area.select();
  }
}

/**
 * The card for `task` of `patient`. `recommendation`: a promise of the trained model's
 * recommendation item for the task (or null), to mark it when it is older than the data.
 * `upload`: the element to upload the recorded files with on the same page (the fitting
 * view's drop zone), else the card links to the task's fitting view. The card asks again on
 * an `exotune:refresh` event, and sends `exotune:answer` (detail: the answer) once drawn.
 */
export function nextCard(patient, task, { recommendation = Promise.resolve(null), upload = null } = {}) {
  const body = h("div", { class: "next-body", "aria-live": "polite" });
  const count = h("select", { name: "count", "aria-label": "How many pairs to propose" },
    [1, 2, 3, 4, 5, 6, 8, 10].map((n) => h("option", { value: n, selected: n === DEFAULT_COUNT }, String(n))));
  const refresh = h("button", { type: "button", class: "btn btn-small" }, "Propose again");
  const card = h("section", { class: "card next-card", "aria-labelledby": "next-h", "data-testid": "next-card" },
    h("div", { class: "section-head" }, h("h2", { id: "next-h" }, `Next to record: ${task}`),
      h("div", { class: "controls" }, field("Pairs", count), refresh)),
    body);

  const load = async () => {
    card.dataset.state = "loading";
    replace(body, loading("Working out what to record next…"));
    let answer;
    try {
      answer = await api.propose(patient.id, { task, count: Number(count.value) });
    } catch (err) {
      if (err.name === "AbortError") return;
      card.dataset.state = "error";
      replace(body, errorBlock("The proposals could not be worked out", err));
      return;
    }
    draw(answer);
    card.dataset.state = answer.stop ? "stop" : "propose";
    card.dataset.episodes = String(answer.episodes_recorded);
    card.dispatchEvent(new CustomEvent("exotune:answer", { detail: answer }));
    recommendation.then((rec) => {
      if (rec?.stale) body.prepend(h("p", { class: "banner status-stale", "data-testid": "rec-stale" },
        `The newest trained model (model ${rec.model_id}) is older than the data: train again to update its evaluation.`));
      // the trained model's verdict on changing thresholds during the task, under the best pair
      if (rec?.dynamic) {
        const verdict = h("p", { class: rec.dynamic.offered ? "dynamic-verdict offered" : "dynamic-verdict", "data-testid": "dynamic-verdict",
          dataset: { offered: String(rec.dynamic.offered) } }, dynamicSentence(rec.dynamic), " ",
        h("a", { href: `#/patients/${patient.id}/policy?model=${rec.dynamic.model_id}&task=${encodeURIComponent(task)}` }, "See it over an episode"));
        const best = body.querySelector("[data-testid=best-so-far]");
        if (best) best.after(verdict); else body.prepend(verdict);
      }
    }).catch(() => {});
  };

  const draw = (a) => {
    const best = a.best_so_far;
    const fallback = h("div", { class: "copy-box" });
    const copy = h("button", { type: "button", class: "btn btn-primary", "data-testid": "copy-pairs" }, "Copy the pairs for the device");
    copy.addEventListener("click", () => copyText(pairsText(task, a), fallback));
    const progress = a.episodes_recorded === 0
      ? "No episodes of this task yet: record the pairs below to start."
      : `${plural(a.episodes_recorded, "episode")} recorded` +
        (a.episodes_outside_bounds ? ` (${a.episodes_outside_bounds} outside the thresholds allowed: they count, nothing is proposed there)` : "") +
        "."; // what stopping costs is said once, in the stop message above
    replace(body,
      best
        ? h("div", { class: "next-best", "data-testid": "best-so-far", dataset: { b: best.biceps_threshold, t: best.triceps_threshold } },
          h("p", { class: "next-label" }, a.stop ? "Recommended pair" : "Best so far"),
          h("p", { class: "next-pair" }, pairText(best.biceps_threshold, best.triceps_threshold)),
          h("p", { class: "muted small" }, `score ${fmt(best.score.mean, 2)} (95% interval ${fmt(best.score.ci_low, 2)} to ${fmt(best.score.ci_high, 2)}; higher is better, 0 is a typical patient)`),
          confirmationBlock(a.confirmation))
        : null,
      h("p", { class: a.stop ? "banner next-stop" : "next-reason", "data-testid": "stop-message", role: a.stop ? "status" : null },
        a.stop ? h("strong", {}, "You can stop recording: ") : h("strong", {}, "Keep recording: "),
        a.stop ? a.stop_reason : a.stop_reason.replace(/^keep recording: /, "")),
      h("p", { class: "hint", "data-testid": "progress-line" }, progress),
      a.messages.length ? h("ul", { class: "rec-flags", "data-testid": "next-flags" },
        a.messages.map((m) => h("li", {}, `⚠ ${m.charAt(0).toUpperCase()}${m.slice(1)}.`))) : null,
      h("h3", {}, a.stop ? "If you record more anyway" : "Record these pairs next"),
      h("ol", { class: "next-pairs", "data-testid": "proposed-pairs" },
        a.proposals.map((p) => h("li", { class: "next-item", dataset: { b: p.biceps_threshold, t: p.triceps_threshold } },
          h("strong", {}, pairText(p.biceps_threshold, p.triceps_threshold)),
          h("span", { class: "muted small" }, ` ${p.why}`)))),
      h("div", { class: "actions" }, copy, upload
        ? h("button", { type: "button", class: "btn", onclick: () => {
          upload.scrollIntoView({ block: "start" });
          upload.querySelector("input[type=file]")?.focus();
        } }, "Upload the recorded sessions below")
        : h("a", { class: "btn", href: `#/patients/${patient.id}/fitting/${encodeURIComponent(task)}` }, "Upload the recorded sessions")),
      fallback,
      preferenceControl(patient, task, a, () => load().catch((err) => showError("The proposals could not be worked out", err))),
      h("p", { class: "hint" },
        `Thresholds allowed: biceps ${a.bounds.biceps[0]}–${a.bounds.biceps[1]}, triceps ${a.bounds.triceps[0]}–${a.bounds.triceps[1]}` +
        (a.bounds_source === "default" ? " (the default range)" : a.bounds_source === "objective" ? " (set with the objective)" : "") +
        `; objective: ${a.objective.replaceAll("_", " ")}.`),
      h("details", { class: "method" }, h("summary", {}, "How these pairs were chosen"),
        h("p", {}, a.method === "qLogNEI"
          ? "Each episode was scored by the objective, a smooth surface over (biceps, triceps) was fitted to the scores, and the pairs that could most improve on the best pair so far were chosen together (Bayesian optimisation, the qLogNEI acquisition); a pair to confirm comes first."
          : "The first pairs are spread evenly over the thresholds allowed (a space-filling start), before the recorded scores guide the choice.")));
  };

  refresh.addEventListener("click", () => load().catch((err) => showError("The proposals could not be worked out", err)));
  count.addEventListener("change", () => load().catch((err) => showError("The proposals could not be worked out", err)));
  card.addEventListener("exotune:refresh", () => load().catch((err) => showError("The proposals could not be worked out", err)));
  load().catch((err) => showError("The proposals could not be worked out", err));
  return card;
}

/** "Start fitting a task" on the patient page: asks for the task label, opens its fitting view. */
export function startFittingCard(patient) {
  const input = h("input", { name: "fit-task", list: newId("fit-tasks"), maxlength: 64, autocomplete: "off", required: true, placeholder: "e.g. vertical" });
  const options = h("datalist", { id: input.getAttribute("list") },
    [...new Set(["vertical", "horizontal", ...(patient.tasks || [])])].map((t) => h("option", { value: t })));
  const go = h("button", { type: "submit", class: "btn btn-primary" }, "Propose pairs to record");
  const form = h("form", { class: "inline-form", "data-testid": "start-fitting" },
    field("Task", input, "the task the patient will practise; it may have no sessions yet"), options, go);
  form.addEventListener("submit", (e) => {
    e.preventDefault();
    const task = input.value.trim();
    if (!task) {
      input.setCustomValidity("Give the task label");
      input.reportValidity();
      return;
    }
    navigate(`/patients/${patient.id}/fitting/${encodeURIComponent(task)}`);
  });
  input.addEventListener("input", () => input.setCustomValidity(""));
  return h("section", { class: "card", "aria-labelledby": "fit-h" },
    h("h2", { id: "fit-h" }, "Start fitting a task"),
    h("p", { class: "hint" }, "exotune proposes which threshold pairs to record, round by round, and says when more recording will not change the answer."),
    form);
}

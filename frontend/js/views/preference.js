// "Which felt better?": after two recorded pairs of a task, the clinician records which of
// two pairs the patient preferred, or that they felt about the same, with an optional note
// (POST /patients/{id}/preferences). The pairs to compare are the proposals' `compare`
// when they ask for one, else the two best recorded pairs; either can be changed to any
// recorded pair. A saved answer refreshes the card (the recommendation counts it).

import * as api from "../api.js";
import { fmt, h, pairText, plural, replace } from "../dom.js";
import { field, showError, toast } from "../ui.js";

const key = (p) => `${p[0]}/${p[1]}`;

function pairSelect(name, label, pairs, chosen) {
  return h("select", { name, "aria-label": label },
    pairs.map((p) => h("option", { value: key(p), selected: key(p) === key(chosen) }, pairText(p[0], p[1]))));
}

/**
 * The control for `task` of `patient`, given the proposals answer `answer`; `onSaved` runs
 * after a preference is stored. Empty until the task has two recorded pairs.
 */
export function preferenceControl(patient, task, answer, onSaved) {
  const box = h("div", { class: "preference", "data-testid": "preference" });
  if (!answer.episodes_recorded) return box;
  Promise.all([api.outcomes(patient.id, task), api.listPreferences(patient.id, task, { limit: 1 })])
    .then(([outcomes, prefs]) => {
      const scored = outcomes.pairs
        .map((p) => ({ pair: [p.biceps_threshold, p.triceps_threshold], score: p.score?.mean ?? -Infinity }))
        .sort((x, y) => y.score - x.score);
      if (scored.length < 2) return;
      const pairs = scored.map((s) => s.pair);
      const ask = answer.compare;
      const a = pairSelect("pref-a", "Pair A", pairs, ask ? ask.a : pairs[0]);
      const b = pairSelect("pref-b", "Pair B", pairs, ask ? ask.b : pairs[1]);
      const note = h("input", { name: "pref-note", maxlength: 10000, autocomplete: "off", placeholder: "optional, e.g. what the patient said" });
      const buttons = [
        ["a", "A felt better"],
        ["b", "B felt better"],
        ["same", "About the same"],
      ].map(([choice, text]) => h("button", { type: "button", class: "btn btn-small", "data-choice": choice }, text));
      const save = async (choice) => {
        const pa = a.value.split("/").map(Number);
        const pb = b.value.split("/").map(Number);
        if (key(pa) === key(pb)) {
          b.setCustomValidity("Choose two different pairs");
          b.reportValidity();
          return;
        }
        const [better, worse] = choice === "b" ? [pb, pa] : [pa, pb];
        buttons.forEach((x) => { x.disabled = true; });
        try {
          await api.prefer(patient.id, { task, better, worse, same: choice === "same", note: note.value.trim() || null });
        } catch (err) {
          buttons.forEach((x) => { x.disabled = false; });
          showError("The preference could not be saved", err);
          return;
        }
        toast(choice === "same"
          ? `Saved: ${pairText(...pa)} and ${pairText(...pb)} felt about the same.`
          : `Saved: ${pairText(...better)} felt better than ${pairText(...worse)}.`, { kind: "success" });
        onSaved();
      };
      buttons.forEach((x) => x.addEventListener("click", () => save(x.dataset.choice)));
      b.addEventListener("change", () => b.setCustomValidity(""));
      replace(box,
        h("h3", {}, "Which felt better?"),
        h("p", { class: "hint", "data-testid": "preference-why" }, ask
          ? `Ask the patient: ${ask.why}.`
          : "Ask the patient which of two recorded pairs felt better: the answer counts in the recommendation."),
        h("div", { class: "inline-form" }, field("A", a), field("B", b)),
        field("Note", note),
        h("div", { class: "actions" }, ...buttons),
        h("p", { class: "muted small", "data-testid": "preference-count" },
          `${plural(prefs.total, "preference")} recorded for this task` +
          (scored[0].score > -Infinity ? `; best recorded score ${fmt(scored[0].score, 2)}.` : ".")));
    })
    .catch((err) => showError("The pairs to compare could not be loaded", err));
  return box;
}

// The policy view: the trained model's verdict on changing thresholds during the task first
// (docs/adr/0027), then on a recorded episode (by default the one where the change valued
// would differ most from the held pair) the held pair beside the thresholds the change sets,
// and the model's own state-dependent policy, answered for research use.

import * as api from "../api.js";
import * as charts from "../charts.js";
import { dynamicSentence, fmt, fmtDate, h, pairText, replace } from "../dom.js";
import { onLeave, updateQuery, viewSignal } from "../state.js";
import { empty, errorBlock, field, loadInto, loading, showError } from "../ui.js";
import { patientShell } from "./shell.js";

const MAX_STATES = 10000;

export async function renderPolicy(main, route) {
  const shell = await patientShell(main, route, "policy");
  if (!shell) return;
  const { patient, content } = shell;
  const signal = viewSignal();
  const loaded = await loadInto(content, () => Promise.all([api.listModels(patient.id), api.listSessions(patient.id),
    api.recommendations(patient.id).catch(() => ({ items: [] }))]),
  { text: "Loading models and sessions…", failure: "The models or sessions could not be loaded" });
  if (!loaded || signal.aborted) return;
  const [models, sessions, recs] = loaded;
  if (!models.items.length) {
    replace(content, h("section", { class: "card" }, empty("No trained model yet: the policy view needs one.",
      h("a", { href: `#/patients/${patient.id}/models`, class: "btn btn-primary" }, "Go to training"))));
    return;
  }
  const episodes = sessions.items.flatMap((s) => s.episodes.map((e) => ({ ...e, session: s })));
  const modelSel = h("select", { name: "model" }, models.items.map((m) => h("option", { value: m.id },
    `#${m.id} ${m.scope === "combined" ? "combined" : m.scope}, ${fmtDate(m.created_at)}${m.stale ? " (stale)" : ""}`)));
  const epSel = h("select", { name: "episode" });
  const plot = h("div", { class: "plot plot-policy", "data-testid": "policy-plot" });
  const status = h("div", { "aria-live": "polite" });
  const info = h("p", { class: "hint" });
  const verdict = h("div", { class: "policy-verdict", "data-testid": "policy-verdict", "aria-live": "polite" });
  replace(content, h("section", { class: "card", "aria-labelledby": "pol-h" },
    h("h2", { id: "pol-h" }, "Changing thresholds during the task"),
    verdict,
    h("div", { class: "field-row" }, field("Model", modelSel), field("Episode", epSel)),
    h("p", { class: "hint" }, "On a recorded episode: dotted lines, the pair held; dashed lines, the thresholds the best change found would set (one change at most every 2 s, by at most 5 units, as a device and a person can follow); thin lines, the model's own policy, which sets the thresholds from the state (angle, biceps and triceps effort) at each step and is shown for research. The recorded movement itself would have differed under other thresholds."),
    info, status, plot));
  onLeave(() => charts.purge(plot));

  const recOf = (task) => (recs.items || []).find((r) => r.task === task) || null;
  const model = () => models.items.find((m) => String(m.id) === modelSel.value);
  const fillEpisodes = (keep) => {
    const m = model();
    const tasks = m.task ? [m.task] : (m.tasks || []);
    const list = episodes.filter((e) => !tasks.length || tasks.includes(e.task));
    replace(epSel, list.map((e) => h("option", { value: e.id },
      `${e.task}, ${fmt(e.biceps_threshold, 1)}/${fmt(e.triceps_threshold, 1)}, episode ${e.index + 1} of session ${e.session.id} (${fmt(e.duration_s, 0)} s)`)));
    if (keep && list.some((e) => String(e.id) === String(keep))) epSel.value = String(keep);
    return list.length;
  };
  if (route.query.model && models.items.some((m) => String(m.id) === route.query.model)) modelSel.value = route.query.model;
  // The task whose verdict is shown: the model's, or for a combined model the address's (else its first).
  const taskOf = (m) => m.task || (m.tasks || []).find((t) => t === route.query.task) || (m.tasks || [])[0] || null;
  /** The verdict for the selected model and task: the recommendations' when from this model. */
  const verdictOf = (m) => {
    const d = recOf(taskOf(m))?.dynamic;
    return d && d.model_id === m.id ? d : null;
  };
  const showVerdict = (d, m) => {
    const task = taskOf(m);
    replace(verdict, d
      ? h("p", { class: d.offered ? "dynamic-verdict offered" : "dynamic-verdict", dataset: { offered: String(d.offered) } },
        h("strong", {}, d.offered ? "Offered: " : "Not offered: "), dynamicSentence(d))
      : h("p", { class: "muted" }, `Model #${m.id} has no verdict on changing thresholds during ${task ? `task ${task}` : "the task"} (trained before the guard, or not the newest model): its policy is shown for research only.`));
    verdict.dataset.offered = d ? String(d.offered) : "";
  };

  let seq = 0;
  const draw = async () => {
    const my = ++seq;
    const m = model();
    const ep = episodes.find((e) => String(e.id) === epSel.value);
    updateQuery({ model: m.id, episode: ep?.id ?? "" });
    if (!ep) {
      charts.purge(plot);
      replace(status, empty("This model's task has no recorded episode to show."));
      return;
    }
    replace(status, loading("Asking the policy…"));
    try {
      const samples = await api.episodeSamples(ep.id);
      // At most 10,000 states per request: longer episodes are thinned evenly.
      const n = samples.time_s.length;
      const k = Math.max(1, Math.ceil(n / MAX_STATES));
      const pick = (arr) => arr.filter((_, i) => i % k === 0);
      const s = { time_s: pick(samples.time_s), angle_deg: pick(samples.angle_deg), biceps_effort: pick(samples.biceps_effort), triceps_effort: pick(samples.triceps_effort) };
      const clamp = (v, lo, hi) => Math.min(hi, Math.max(lo, v));
      const states = s.time_s.map((_, i) => [clamp(s.angle_deg[i], -5, 140), clamp(s.biceps_effort[i], 0, 100), clamp(s.triceps_effort[i], 0, 100)]);
      // the states' interval: the dwell counts on it (median step of the samples sent)
      const steps = s.time_s.slice(1).map((t, i) => t - s.time_s[i]).sort((a, b) => a - b);
      const dt = steps.length ? steps[Math.floor(steps.length / 2)] : 0;
      const limits = dt > 0 && dt <= 10 ? { dt_s: dt, ...(dt > 2 ? { min_dwell_s: dt } : {}) } : {};
      const answer = await api.policy(m.id, states, m.task ? undefined : ep.task, limits);
      if (my !== seq || signal.aborted) return;
      replace(status);
      const d = answer.dynamic;
      if (d) showVerdict(d, m);
      const th = answer.thresholds;
      const mean = (j) => th.reduce((a, p) => a + p[j], 0) / Math.max(th.length, 1);
      const held = d?.held_pair || [ep.biceps_threshold, ep.triceps_threshold];
      info.textContent = `Episode recorded with ${pairText(ep.biceps_threshold, ep.triceps_threshold)}`
        + `${d?.episode_most_different === ep.id ? " (where the change would differ most from the pair held)" : ""}; `
        + `${th.length} steps${k > 1 ? ` (every ${k}th sample)` : ""}. `
        + `Held pair: ${pairText(held[0], held[1])}. The model's own policy changes the pair ${answer.changes} times, averaging ${pairText(mean(0), mean(1))}.`;
      await charts.policyChart(plot, s, { held, change: answer.schedule_thresholds, policy: th });
      plot.dataset.state = "drawn";
      plot.dataset.episode = String(ep.id);
    } catch (err) {
      if (err.name === "AbortError" || my !== seq) return;
      replace(status, errorBlock("The policy could not be shown", err));
    }
  };
  modelSel.addEventListener("change", () => {
    fillEpisodes(verdictOf(model())?.episode_most_different ?? null);
    showVerdict(verdictOf(model()), model());
    draw().catch((err) => showError("The policy could not be drawn", err));
  });
  epSel.addEventListener("change", () => draw().catch((err) => showError("The policy could not be drawn", err)));
  showVerdict(verdictOf(model()), model());
  fillEpisodes(route.query.episode || verdictOf(model())?.episode_most_different);
  await draw();
}

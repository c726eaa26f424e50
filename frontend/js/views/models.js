// Training and models: start training, live progress and loss per job, cancel, model list.

import * as api from "../api.js";
import * as charts from "../charts.js";
import { fmt, fmtDate, h, plural, replace } from "../dom.js";
import { onLeave, viewSignal } from "../state.js";
import { empty, errorBlock, field, loadInto, loading, setBusy, showError, toast } from "../ui.js";
import { patientShell } from "./shell.js";

const POLL_MS = 1000;
const FINAL = new Set(["succeeded", "failed", "cancelled"]);
const STATUS_TEXT = {
  queued: "Queued: waiting for a worker",
  running: "Training",
  succeeded: "Finished",
  failed: "Failed",
  cancelled: "Cancelled",
};
const LOSS_KEY = "losses/td";

/** The loss series of a job: its `metrics.series` (empty until training reports a step). */
export function lossPoints(job) {
  return (job.metrics?.series || []).filter((p) => typeof p[LOSS_KEY] === "number")
    .map((p) => ({ step: p.step, value: p[LOSS_KEY] }));
}

export async function renderModels(main, route) {
  const shell = await patientShell(main, route, "models");
  if (!shell) return;
  const { patient, content } = shell;
  const signal = viewSignal();
  const jobsBox = h("div", { class: "jobs", "aria-live": "polite", "data-testid": "jobs" });
  const modelsBox = h("section", { class: "card", "aria-labelledby": "ml-h" });
  const cards = new Map(); // job id -> {el, poll, points}
  let stopped = false;
  onLeave(() => {
    stopped = true;
    for (const c of cards.values()) {
      clearTimeout(c.timer);
      charts.purge(c.lossEl);
    }
  });

  const reloadModels = () => loadModels(modelsBox, patient);

  const trackJob = (job) => {
    let card = cards.get(job.id);
    if (!card) {
      card = jobCard(job, patient);
      cards.set(job.id, card);
      jobsBox.prepend(card.el);
      jobsBox.querySelector(".empty")?.remove();
    }
    updateCard(card, job);
    if (!FINAL.has(job.status)) schedule(card, job.id);
  };
  const schedule = (card, id) => {
    clearTimeout(card.timer);
    card.timer = setTimeout(async () => {
      if (stopped) return;
      try {
        const job = await api.getJob(id, { signal });
        if (stopped) return;
        updateCard(card, job);
        if (FINAL.has(job.status)) {
          if (job.status === "succeeded") toast(`Training of ${job.scope} finished.`, { kind: "success" });
          if (job.status === "failed") toast(`Training of ${job.scope} failed.`, { kind: "error", errors: [{ message: job.error || "no reason given" }] });
          reloadModels();
        } else schedule(card, id);
      } catch (err) {
        if (err.name === "AbortError" || err.status === 401) return;
        showError(`The status of job ${id} could not be read; retrying`, err);
        card.timer = setTimeout(() => schedule(card, id), POLL_MS * 4);
      }
    }, POLL_MS);
  };

  replace(content,
    trainForm(patient, (created) => {
      for (const j of created) trackJob({ progress: 0, metrics: {}, ...j });
      jobsBox.querySelector(".job")?.scrollIntoView({ block: "nearest" });
    }),
    h("section", { class: "card", "aria-labelledby": "jobs-h" }, h("h2", { id: "jobs-h" }, "Training jobs"), jobsBox),
    modelsBox);

  jobsBox.append(loading("Loading jobs…"));
  try {
    const page = await api.listJobs(patient.id);
    replace(jobsBox);
    if (!page.items.length) jobsBox.append(empty("No training yet. Start one above."));
    for (const j of [...page.items].reverse()) trackJob(j);
  } catch (err) {
    replace(jobsBox, errorBlock("The jobs could not be loaded", err));
  }
  await reloadModels();
}

function trainForm(patient, onStarted) {
  const tasks = patient.tasks || [];
  const scopes = [...tasks.map((t) => [t, `Task ${t}`]),
    ...(tasks.length >= 2 ? [["combined", "Combined model (all tasks)"]] : []),
    ...(tasks.length ? [["all", tasks.length >= 2 ? "All: one per task and the combined one" : "All"]] : [])];
  const choice = h("fieldset", { class: "radios" }, h("legend", {}, "Train"),
    scopes.map(([v, label], i) => h("label", {}, h("input", { type: "radio", name: "scope", value: v, checked: i === 0 }), ` ${label}`)));
  const steps = h("input", { type: "number", name: "max_steps", min: 1, max: 1000000, step: 1, placeholder: "20000", class: "num-input" });
  const reps = h("input", { type: "number", name: "replicates", min: 1, max: 20, step: 1, placeholder: "5", class: "num-input" });
  const submit = h("button", { type: "submit", class: "btn btn-primary", disabled: !scopes.length }, "Start training");
  const problems = h("div", { "aria-live": "assertive" });
  const form = h("form", { class: "card", "aria-labelledby": "tr-h", novalidate: true },
    h("h2", { id: "tr-h" }, "Train a model"),
    scopes.length ? choice : empty("Upload sessions first: a model learns from a patient's recorded episodes."),
    h("details", { class: "advanced" }, h("summary", {}, "Training settings"),
      h("div", { class: "field-row" },
        field("Gradient steps at most", steps, "Default 20,000; training stops earlier once the recommendation settles."),
        field("Replicates", reps, "Independently trained copies; their agreement is the confidence. Default 5."))),
    problems,
    h("div", { class: "actions" }, submit));
  form.addEventListener("submit", async (e) => {
    e.preventDefault();
    replace(problems);
    const scope = form.querySelector('input[name="scope"]:checked')?.value;
    if (!scope) return;
    const config = {};
    if (steps.value) config.max_steps = Number(steps.value);
    if (reps.value) config.replicates = Number(reps.value);
    setBusy(submit, true, "Starting…");
    try {
      const answer = await api.startTraining(patient.id, scope, config);
      toast(`${plural(answer.jobs.length, "training job")} queued.`, { kind: "success" });
      onStarted(answer.jobs);
    } catch (err) {
      if (err.status !== 401) replace(problems, errorBlock("Training could not be started", err));
    } finally {
      setBusy(submit, false);
    }
  });
  return form;
}

function jobCard(job, patient) {
  const bar = h("progress", { max: 1, value: 0, "aria-label": `Progress of job ${job.id}` });
  const pct = h("span", { class: "pct" });
  const status = h("span", { class: "badge" });
  const detail = h("p", { class: "muted small" });
  const error = h("div");
  const lossEl = h("div", { class: "plot plot-loss", "data-testid": "loss-plot" });
  const cancel = h("button", { type: "button", class: "btn btn-small" }, "Cancel");
  const link = h("p");
  const el = h("article", { class: "job", "data-job": job.id, "data-testid": "job" },
    h("div", { class: "job-head" },
      h("h3", {}, `Job ${job.id}: ${job.scope === "combined" ? "combined model" : `task ${job.scope}`}`), status, cancel),
    h("div", { class: "progress-row" }, bar, pct),
    detail, error, lossEl, link);
  const card = { el, bar, pct, status, detail, error, lossEl, cancel, link, points: [], timer: null, job, patientId: patient.id };
  cancel.addEventListener("click", async () => {
    setBusy(cancel, true, "Cancelling…");
    try {
      const j = await api.cancelJob(card.job.id);
      updateCard(card, j);
      toast(`Job ${card.job.id}: cancellation requested.`);
    } catch (err) {
      showError(`Job ${card.job.id} could not be cancelled`, err);
      setBusy(cancel, false);
    }
  });
  return card;
}

function updateCard(card, job) {
  card.job = { ...card.job, ...job };
  job = card.job;
  const p = Math.max(0, Math.min(1, job.progress ?? 0));
  card.bar.value = job.status === "succeeded" ? 1 : p;
  card.pct.textContent = `${Math.round((job.status === "succeeded" ? 1 : p) * 100)}%`;
  card.status.textContent = job.cancel_requested && !FINAL.has(job.status) ? "Cancelling" : STATUS_TEXT[job.status] || job.status;
  card.status.className = `badge status-${job.status}`;
  card.el.dataset.status = job.status;
  const bits = [];
  if (job.steps_done !== undefined && job.max_steps) bits.push(`step ${fmt(job.steps_done, 0)} of at most ${fmt(job.max_steps, 0)}`);
  if (job.created_at) bits.push(`queued ${fmtDate(job.created_at)}${job.requested_by_name ? ` by ${job.requested_by_name}` : ""}`);
  if (job.finished_at) bits.push(`finished ${fmtDate(job.finished_at)}`);
  card.detail.textContent = bits.join(" · ");
  card.cancel.hidden = FINAL.has(job.status) || job.cancel_requested;
  // a failed job's reason (e.g. "training diverged: the loss rose from 0.8 to 23,686") in red;
  // a cancelled one's reason, when it has one, in plain text
  replace(card.error, job.status === "failed" && job.error
    ? h("div", { class: "banner banner-error", role: "alert" }, h("p", { class: "banner-title" }, "Training failed"), h("p", {}, job.error))
    : job.status === "cancelled" && job.error ? h("p", { class: "muted small" }, `Cancelled: ${job.error}`) : null);
  replace(card.link, job.model_id ? h("a", { href: `#/patients/${card.patientId}/recommendations`, class: "btn btn-small" }, `See the recommendation of model ${job.model_id}`) : null);
  card.points = lossPoints(job);
  if (card.points.length) {
    card.lossEl.querySelector(":scope > p")?.remove();
    charts.lossCurve(card.lossEl, card.points).then(() => {
      card.lossEl.dataset.state = "drawn";
    }).catch((err) => showError("The loss curve could not be drawn", err));
  } else if (!FINAL.has(job.status)) {
    replace(card.lossEl, h("p", { class: "muted small" }, job.status === "queued" ? "The loss curve appears when training starts." : "Waiting for the first loss value…"));
  }
}

/** The model's evaluation in words (the TD error, a researcher's figure, on hover only). */
function evalSummary(ev) {
  if (!ev || !Object.keys(ev).length) return "–";
  const rank = typeof ev.rank_correlation === "number"
    ? `orders the recorded pairs as they scored: ${fmt(ev.rank_correlation, 2)} (1 = the same order, 0 = no relation)`
    : null;
  const on = ev.held_out === true ? `checked on ${plural(ev.n_episodes ?? 0, "held-out episode")}`
    : ev.held_out === false ? "checked on its training episodes" : null;
  const words = [rank, on].filter(Boolean).join("; ");
  const td = typeof ev.td_error === "number" ? `${ev.held_out ? "held-out" : "training"} TD error ${fmt(ev.td_error, 4)}` : "";
  return h("span", { title: td, "data-testid": "model-evaluation" }, words || "see the recommendation's details");
}

async function loadModels(box, patient) {
  const head = h("h2", { id: "ml-h" }, "Models");
  const page = await loadInto(box, () => api.listModels(patient.id), { head, text: "Loading models…", failure: "The models could not be loaded" });
  if (!page) return;
  if (!page.items.length) {
    replace(box, head, empty("No trained model yet."));
    return;
  }
  const rows = page.items.map((m) => {
    const recs = Object.entries(m.recommendation || {}).map(([task, r]) => `${task}: ${fmt(r.biceps_threshold, 1)}/${fmt(r.triceps_threshold, 1)}`);
    // data-label: at phone width a row's cells stack, each under its column's name (app.css)
    return h("tr", { "data-model": m.id },
      h("td", { dataset: { label: "Model" } }, `#${m.id}`),
      h("td", { dataset: { label: "Trained" } }, fmtDate(m.created_at)),
      h("td", { dataset: { label: "Scope" } }, m.scope === "combined" ? `combined (${(m.tasks || []).join(", ")})` : m.scope),
      h("td", { dataset: { label: "Data" } }, m.stale
        ? h("span", { class: "badge status-stale", title: "The patient's data changed since this model was trained" }, "stale: data changed")
        : h("span", { class: "badge status-succeeded" }, "current")),
      h("td", { dataset: { label: "Recommends" } }, recs.join("; ") || "–"),
      h("td", { dataset: { label: "Evaluation" } }, evalSummary(m.evaluation)),
      h("td", { class: "actions-cell" },
        h("a", { class: "btn btn-quiet btn-small", href: `#/patients/${patient.id}/policy?model=${m.id}` }, "Policy view"),
        h("a", { class: "btn btn-quiet btn-small", href: api.modelDownloadUrl(m.id), download: `model-${m.id}` }, "Download")));
  });
  replace(box, h("h2", { id: "ml-h" }, "Models ", h("span", { class: "muted small" }, `(${page.total})`)),
    h("div", { class: "table-wrap" }, h("table", { class: "table table-stack", "data-testid": "models-table" },
      h("thead", {}, h("tr", {}, ["Model", "Trained", "Scope", "Data", "Recommends (biceps/triceps)", "Evaluation", ""].map((c) => h("th", { scope: "col" }, c)))),
      h("tbody", {}, rows))));
}

// The fitting view of one task: what to record next (the "Next to record" card), a drop zone
// that stores the recorded files on this task, and the rounds so far (GET .../rounds: the
// pairs each round recorded, the best so far after it, and what more recording could still
// gain, falling towards the stop line). The evidence (heatmap and traces) is one click away.

import * as api from "../api.js";
import * as charts from "../charts.js";
import { fmtDate, h, pairText, plural, replace } from "../dom.js";
import { viewSignal } from "../state.js";
import { empty, errorBlock, loading } from "../ui.js";
import { nextCard } from "./next.js";
import { uploadPanel } from "./patient.js";
import { patientShell } from "./shell.js";

const pct = (v) => `${Math.round(v * 100)}%`;

function roundItem(r) {
  const best = r.best_so_far;
  const pairs = r.pairs.map((p) => `${p.biceps_threshold}/${p.triceps_threshold}` + (p.episodes === 1 ? " (1 episode)" : ""));
  return h("li", { class: "round-item", dataset: { round: r.round, stop: r.stop ? "yes" : "no" } },
    h("p", { class: "round-head" }, h("strong", {}, `Round ${r.round}`),
      h("span", { class: "muted small" }, ` · ${plural(r.pairs.length, "pair")}, ${plural(r.episodes, "episode")} · uploaded ${fmtDate(r.ended_at)}`)),
    h("p", { class: "small round-pairs", "data-testid": "round-pairs" }, `Recorded: ${pairs.join(", ")}`),
    h("p", { class: "small", "data-testid": "round-best" }, best
      ? [`Best so far after it: ${pairText(best.biceps_threshold, best.triceps_threshold)} `,
        h("span", { class: best.confirmed ? "muted" : "warn-text" }, best.confirmed
          ? `(${plural(best.episodes, "episode")} there)`
          : `(to confirm: ${best.episodes ? plural(best.episodes, "episode") : "never recorded"} there)`)]
      : r.stop_reason),
    h("p", { class: r.stop ? "small round-stop" : "small muted" }, r.stop
      ? "You could stop here."
      : Number.isFinite(r.expected_regret) ? `More recording could still gain ${pct(r.expected_regret)}.` : null));
}

function roundsCard(patient, task) {
  const plot = h("div", { class: "plot rounds-plot", "data-testid": "rounds-plot" });
  const list = h("ol", { class: "rounds-list", "data-testid": "rounds-list", reversed: true });
  const status = h("div", { "aria-live": "polite" });
  const card = h("section", { class: "card rounds-card", "aria-labelledby": "rounds-h", "data-testid": "rounds-card" },
    h("h2", { id: "rounds-h" }, "Rounds so far"),
    status, plot, list);
  let inflight = null;
  const load = async () => {
    inflight?.abort();
    const mine = new AbortController();
    inflight = mine;
    viewSignal().addEventListener("abort", () => mine.abort(), { once: true });
    card.dataset.state = "loading";
    if (!list.childElementCount) replace(status, loading("Reading the rounds…"));
    let answer;
    try {
      answer = await api.rounds(patient.id, task, { signal: mine.signal });
    } catch (err) {
      if (err.name === "AbortError") return;
      card.dataset.state = "error";
      replace(status, errorBlock("The rounds could not be read", err));
      return;
    }
    const rounds = answer.rounds;
    card.dataset.state = "drawn";
    card.dataset.rounds = String(rounds.length);
    if (!rounds.length) {
      replace(status, empty("No rounds yet: record the pairs proposed above, then drop the files on the box above."));
      replace(plot);
      replace(list);
      return;
    }
    replace(status, h("p", { class: "hint" },
      `A round is the files of ${task} uploaded together (at most ${plural(Math.round(answer.round_gap_s), "second")} apart). ` +
      "The line shows what more recording could still gain after each round, as a share of the difference between the best pair and a middling one: " +
      `the card says "You can stop" once it is below ${pct(answer.stop_regret)} on a pair recorded at least twice (or once the best pair is 90% sure).`));
    charts.roundsPlot(plot, rounds, { stopAt: answer.stop_regret });
    replace(list, [...rounds].reverse().map(roundItem)); // the newest first
  };
  return { card, load };
}

export async function renderFitting(main, route) {
  const task = route.params.task;
  const shell = await patientShell(main, route, `fitting:${task}`);
  if (!shell) return;
  const { patient, content, refresh } = shell;
  document.title = `${patient.code} · fitting ${task} · exotune`;
  const rounds = roundsCard(patient, task);
  let card = null;
  const drop = uploadPanel(patient, async () => {
    card.dispatchEvent(new Event("exotune:refresh")); // the rounds follow the card's answer
    await refresh();
  }, { task, auto: true });
  drop.dataset.testid = "fitting-upload";
  card = nextCard(patient, task, { upload: drop });
  // the rounds are read once the card has its answer: the last round is that answer, kept
  card.addEventListener("exotune:answer", () => { rounds.load(); });
  const evidence = h("section", { class: "card", "aria-labelledby": "ev-h" },
    h("h2", { id: "ev-h" }, "The evidence"),
    h("p", { class: "hint" }, "Every recorded pair on the threshold grid, and the angle and effort traces of the pairs you choose."),
    h("a", { class: "btn", href: `#/patients/${patient.id}/task/${encodeURIComponent(task)}`, "data-testid": "evidence-link" },
      `Open the evidence: ${task}`));
  replace(content, card, drop, rounds.card, evidence);
}

// The frame of every patient page: code, notes, counts and the tabs.

import * as api from "../api.js";
import { h, plural, replace } from "../dom.js";
import { state } from "../state.js";
import { errorBlock, loading } from "../ui.js";

/** Render the patient frame into `main`; resolves {patient, content} or null on failure. */
export async function patientShell(main, route, active) {
  const id = route.params.patientId;
  replace(main, loading("Loading the patient…"));
  let patient;
  try {
    patient = await api.getPatient(id);
  } catch (err) {
    if (err.status === 401) return null;
    replace(main, errorBlock(err.status === 404 ? "This patient does not exist (or you may not see it)." : "The patient could not be loaded", err),
      h("p", {}, h("a", { href: "#/patients" }, "Back to the patient list")));
    return null;
  }
  state.patient = patient;
  window.dispatchEvent(new Event("exotune:crumbs"));
  document.title = `${patient.code} · exotune`;
  const head = h("div", { class: "patient-head" });
  const nav = h("nav", { class: "tabs", "aria-label": "Patient sections" });
  const content = h("div", { class: "tab-content" });
  const draw = (p) => {
    replace(head,
      h("div", {},
        h("h1", { class: "code", "data-testid": "patient-code" }, p.code),
        p.notes ? h("p", { class: "patient-notes", "data-testid": "patient-notes" }, p.notes) : null),
      h("p", { class: "muted" },
        `${plural(p.sessions, "session")} · ${plural(p.episodes, "episode")}`,
        p.tasks?.length ? ` · tasks: ${p.tasks.join(", ")}` : ""));
    const tabs = [
      ["sessions", `#/patients/${id}`, "Sessions"],
      // each task's fitting (and one being started, with no data yet), then its evidence
      ...[...new Set([...(p.tasks || []), ...(active.startsWith("fitting:") ? [active.slice(8)] : [])])]
        .map((t) => [`fitting:${t}`, `#/patients/${id}/fitting/${encodeURIComponent(t)}`, `Fitting: ${t}`]),
      ...(p.tasks || []).map((t) => [`task:${t}`, `#/patients/${id}/task/${encodeURIComponent(t)}`, `Evidence: ${t}`]),
      ["models", `#/patients/${id}/models`, "Training & models"],
      ["recommendations", `#/patients/${id}/recommendations`, "Recommendations"],
      ["policy", `#/patients/${id}/policy`, "Policy view"],
    ];
    replace(nav, tabs.map(([key, href, label]) =>
      h("a", { href, class: key === active ? "tab active" : "tab", "aria-current": key === active ? "page" : null }, label)));
  };
  draw(patient);
  replace(main, head, nav, content);
  /** Re-read the patient (after an upload or a delete) and redraw its head and tabs. */
  const refresh = async () => {
    try {
      const p = await api.getPatient(id);
      state.patient = p;
      draw(p);
      return p;
    } catch {
      return null; // the page keeps what it shows; the action's own result was reported
    }
  };
  return { patient, content, refresh };
}

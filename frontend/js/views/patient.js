// A patient's sessions: upload in the browser (several files, progress per file) and the
// sessions table with export and delete.

import * as api from "../api.js";
import { fmtBytes, fmtDate, h, newId, pairKey, plural, replace } from "../dom.js";
import { viewSignal } from "../state.js";
import { confirmDialog, empty, errorItems, field, loadInto, setBusy, showError, toast } from "../ui.js";
import { startFittingCard } from "./next.js";
import { patientShell } from "./shell.js";

// Names compared as the server compares them: without case, spaces, underscores or quotes.
const normalize = (name) => name.trim().toLowerCase().replace(/[\s_"'\ufeff]/g, "");
// The threshold columns' names, from the server's one alias table (GET /formats), asked once.
// Only a hint: the server decides, and says so if a pair is missing.
let thresholdNames = null;
function thresholdAliases() {
  thresholdNames ??= api.getFormats().then((f) => new Set(
    [...f.columns.biceps_threshold, ...f.columns.triceps_threshold].map(normalize)));
  thresholdNames.catch(() => { thresholdNames = null; }); // asked again next time
  return thresholdNames;
}
const CONCURRENCY = 2;
// One lab names the task by a file-name suffix (e.g. "P03_0412_V.csv"). The dashboard
// pre-fills the task from it for the clinician to confirm; the API never guesses.
const TASK_SUFFIXES = [["_LeftFootRightEye", "left_foot_right_eye"], ["_RightFootLeftEye", "right_foot_left_eye"],
  ["_Eating", "eating"], ["_Push", "push"], ["_V", "vertical"], ["_H", "horizontal"]];

export function taskFromFileName(name) {
  const stem = name.replace(/\.[^.]*$/, "");
  const hit = TASK_SUFFIXES.find(([suffix]) => stem.toLowerCase().endsWith(suffix.toLowerCase()));
  return hit ? hit[1] : null;
}

export async function renderPatient(main, route) {
  const shell = await patientShell(main, route, "sessions");
  if (!shell) return;
  const { patient, content, refresh } = shell;
  const tableBox = h("section", { class: "card", "aria-labelledby": "sess-h" });
  const reloadSessions = () => loadSessions(tableBox, patient, route.query.session, async () => {
    await refresh();
  });
  replace(content, reportBar(patient), deviceCard(patient, refresh), startFittingCard(patient), uploadPanel(patient, async () => {
    await reloadSessions();
    await refresh();
  }), tableBox);
  await reloadSessions();
}

// The fitting report opens as its own page (server-rendered; printable, with its PDF).
function reportBar(patient) {
  return h("div", { class: "actions report-bar" },
    h("a", { href: api.reportUrl(patient.id, "html"), class: "btn btn-primary", target: "_blank", rel: "noopener", "data-testid": "report-link" }, "Report"),
    h("a", { href: api.reportUrl(patient.id), class: "btn btn-quiet", target: "_blank", rel: "noopener", "data-testid": "report-pdf-link" }, "PDF"),
    h("a", { href: api.fhirUrl(patient.id), class: "btn btn-quiet", download: `exotune-fhir-${patient.code}.json`, "data-testid": "fhir-link",
      title: "The patient's record as a FHIR R4B Bundle (JSON), for the clinic's record system" }, "Export FHIR"));
}

// The patient's MyoPro: the arm it is fitted to and its serial number (shown in the report).
function deviceCard(patient, refresh) {
  const side = h("select", { name: "device_side" },
    h("option", { value: "" }, "not recorded"), h("option", { value: "right" }, "right"), h("option", { value: "left" }, "left"));
  side.value = patient.device_side || "";
  // the server checks the serial (its rule is in the API schema) and says what is wrong
  const serial = h("input", { name: "device_serial", maxlength: 40, autocomplete: "off", value: patient.device_serial || "" });
  const save = h("button", { type: "submit", class: "btn" }, "Save device");
  const problems = h("div", { "data-testid": "device-errors" });
  const form = h("form", { class: "card device", "aria-labelledby": "dev-h", "data-testid": "device-form", novalidate: true },
    h("h2", { id: "dev-h" }, "Device"),
    h("div", { class: "field-row" },
      field("Arm it is fitted to", side),
      field("Serial number", serial, "As printed on the MyoPro; in the fitting report and the FHIR export.")),
    problems,
    h("div", { class: "actions" }, save));
  form.addEventListener("submit", async (e) => {
    e.preventDefault();
    replace(problems);
    setBusy(save, true, "Saving…");
    try {
      const p = await api.updatePatient(patient.id, { device_side: side.value || null, device_serial: serial.value.trim() || null });
      Object.assign(patient, p);
      serial.value = p.device_serial || "";
      toast("Device saved.", { kind: "success" });
      await refresh();
    } catch (err) {
      if (err.status === 401) return;
      replace(problems, h("div", { class: "banner banner-error", role: "alert" },
        h("p", { class: "banner-title" }, "Not saved:"), h("ul", { class: "error-list" }, errorItems(err.errors))));
    } finally {
      setBusy(save, false);
    }
  });
  return form;
}

// --- upload --------------------------------------------------------------------------------

async function sniffThresholds(file) {
  try {
    const head = await file.slice(0, 8192).text();
    const line = head.split(/\r?\n/).find((l) => l.trim() && !l.trim().startsWith("#"));
    if (!line) return "unknown";
    // the older logging library separates the header's names with spaces
    const cols = line.split(/[,;\t]/.test(line) ? /[,;\t]/ : / +/).map(normalize);
    if (!cols.some((c) => /[a-z]{3}/.test(c)) || /^[eh]$/.test(cols[0])) return "unknown"; // no header: raw log
    const names = await thresholdAliases();
    return cols.some((c) => names.has(c)) ? "yes" : "no";
  } catch {
    return "unknown";
  }
}

/**
 * The upload card: files dropped or chosen, each uploaded with its progress and result (the
 * API's problems named under the file). `onUploaded()` runs when a batch stored a file.
 * Options: `task`, a fixed task (the fitting view: no task field, every file lands on it), and
 * `auto`, upload as soon as files are added (a file without threshold columns waits for its
 * pair and the Upload button).
 */
export function uploadPanel(patient, onUploaded, { task: fixedTask = null, auto = false } = {}) {
  const input = h("input", { type: "file", multiple: true, accept: ".csv,.txt,.log,text/csv,text/plain", id: newId("files"), class: "file-input" });
  const task = h("input", { name: "task", list: "task-options", maxlength: 64, autocomplete: "off", value: fixedTask ?? (patient.tasks?.length === 1 ? patient.tasks[0] : "") });
  const options = h("datalist", { id: "task-options" }, (patient.tasks || []).map((t) => h("option", { value: t })));
  const recorded = h("input", { type: "date", name: "recorded_at" });
  const side = h("select", { name: "device_side" },
    h("option", { value: "" }, "not given"), h("option", { value: "right" }, "right"), h("option", { value: "left" }, "left"));
  const notes = h("textarea", { name: "notes", rows: 2, maxlength: 10000 });
  const list = h("ul", { class: "upload-list", "aria-live": "polite", "data-testid": "upload-list" });
  const start = h("button", { type: "submit", class: "btn btn-primary", disabled: true, hidden: auto }, "Upload");
  const clear = h("button", { type: "button", class: "btn", hidden: true }, "Clear list");
  const drop = h("div", { class: "dropzone", "data-testid": "dropzone" },
    h("p", {}, h("strong", {}, "Drop session files here"), " or ",
      h("label", { for: input.id, class: "btn btn-small" }, "choose files"), input),
    h("p", { class: "hint" }, "CSV files: canonical, research model-data logs or raw stream logs. Several at once.",
      fixedTask ? ` They are stored as task ${fixedTask} of ${patient.code}${auto ? ", as soon as they are dropped" : ""}.` : ""));
  let pending = []; // {file, row, b, t, state}

  const updateButton = () => {
    const waiting = pending.filter((p) => p.state === "ready").length;
    start.disabled = waiting === 0;
    start.hidden = auto && waiting === 0; // uploading on drop: the button is for a file held back
    start.textContent = waiting ? `Upload ${plural(waiting, "file")}` : "Upload";
    clear.hidden = !pending.length;
  };

  const taskHint = h("span", { "data-testid": "task-hint" });
  task.addEventListener("input", () => { taskHint.textContent = ""; });
  const addFiles = async (files) => {
    if (auto) { // a new batch: the list shows its files (and any earlier one still to fix)
      for (const p of pending.filter((q) => q.state === "done")) p.row.remove();
      pending = pending.filter((q) => q.state !== "done");
    }
    const checked = [], added = [];
    for (const file of files) {
      const suggested = fixedTask ? null : taskFromFileName(file.name);
      if (suggested && !task.value.trim()) {
        task.value = suggested;
        taskHint.textContent = ` Filled in from the file name ${file.name}: check it before uploading.`;
      }
      const b = h("input", { type: "number", min: 0, max: 100, step: "any", class: "num-input", "aria-label": `Biceps threshold for ${file.name}` });
      const t = h("input", { type: "number", min: 0, max: 100, step: "any", class: "num-input", "aria-label": `Triceps threshold for ${file.name}` });
      const status = h("div", { class: "upload-status" });
      const bar = h("progress", { max: 1, value: 0, "aria-label": `Upload progress of ${file.name}` });
      const remove = h("button", { type: "button", class: "btn btn-quiet btn-small", "aria-label": `Remove ${file.name} from the list` }, "Remove");
      const sniff = h("span", { class: "hint" }, "checking columns…");
      const pairBox = h("div", { class: "pair-inputs" }, h("span", {}, "Pair:"), "biceps ", b, " triceps ", t, sniff);
      const row = h("li", { class: "upload-item", dataset: { file: file.name } },
        h("div", { class: "upload-line" },
          h("span", { class: "file-name" }, file.name), h("span", { class: "muted small" }, fmtBytes(file.size)), remove),
        pairBox, bar, status);
      const item = { file, row, b, t, bar, status, pairBox, remove, state: "ready" };
      remove.addEventListener("click", () => {
        pending = pending.filter((p) => p !== item);
        row.remove();
        updateButton();
      });
      pending.push(item);
      added.push(item);
      list.append(row);
      checked.push(sniffThresholds(file).then((found) => {
        if (found === "yes") sniff.textContent = "thresholds are in the file; leave empty";
        else if (found === "no") {
          sniff.textContent = "this file has no threshold columns: give the pair it was recorded with";
          sniff.classList.add("warn-text");
          b.required = true;
          t.required = true;
        } else sniff.textContent = "only needed when the file has no thresholds";
      }));
    }
    updateButton();
    if (!auto) return;
    await Promise.all(checked);
    // only the files just added: one that failed stays for its pair or a fix, sent by the button
    const ready = added.filter((p) => p.state === "ready" && !(p.b.required || p.t.required));
    if (ready.length) await uploadAll(ready);
  };

  input.addEventListener("change", () => {
    addFiles([...input.files]);
    input.value = "";
  });
  for (const ev of ["dragenter", "dragover"]) {
    drop.addEventListener(ev, (e) => {
      e.preventDefault();
      drop.classList.add("dragging");
    });
  }
  for (const ev of ["dragleave", "drop"]) drop.addEventListener(ev, () => drop.classList.remove("dragging"));
  drop.addEventListener("drop", (e) => {
    e.preventDefault();
    if (e.dataTransfer?.files?.length) addFiles([...e.dataTransfer.files]);
  });
  clear.addEventListener("click", () => {
    pending = pending.filter((p) => p.state === "uploading" || p.state === "queued");
    replace(list, pending.map((p) => p.row));
    updateButton();
  });

  const uploadOne = async (item) => {
    item.state = "uploading";
    item.remove.hidden = true;
    item.row.classList.add("uploading");
    replace(item.status, h("span", { class: "muted" }, "uploading…"));
    const fields = {
      task: task.value.trim(),
      biceps_threshold: item.b.value,
      triceps_threshold: item.t.value,
      recorded_at: recorded.value,
      device_side: side.value,
      notes: notes.value.trim(),
    };
    try {
      const { status, body } = await api.uploadSession(patient.id, item.file, fields, (f) => {
        item.bar.value = f;
        if (f >= 1) replace(item.status, h("span", { class: "muted" }, "checking and storing…"));
      });
      item.bar.value = 1;
      item.state = "done";
      item.pairBox.hidden = true;
      if (body?.duplicate) {
        item.row.classList.add("is-duplicate");
        const s = body.session;
        replace(item.status, h("p", { class: "result-dup", role: "status" },
          `Already uploaded: this patient has this ${body.same === "recording" ? "recording (from another file)" : "file"} as `,
          h("a", { href: `#/patients/${patient.id}?session=${s.id}`, "data-testid": "duplicate-link" }, `session ${s.id}`),
          ` (${s.file_name || "no file name"}, uploaded ${fmtDate(s.created_at)}). Nothing new was stored.`));
      } else if (status === 201) {
        item.row.classList.add("is-ok");
        replace(item.status, sessionResult(body));
      }
      return true;
    } catch (err) {
      item.state = "failed";
      item.row.classList.add("is-error");
      item.bar.hidden = true;
      if (err.status === 401) {
        replace(item.status, h("p", { class: "warn-text" }, "Not uploaded: your sign-in expired."));
        return false;
      }
      const title = err.status === 413 ? "Too large: not stored." : err.status === 422
        ? `Not stored: ${plural(err.errors.length, "problem")} in this file.` : "The upload failed: nothing was stored.";
      replace(item.status, h("div", { class: "banner banner-error", role: "alert" },
        h("p", { class: "banner-title" }, title),
        h("ul", { class: "error-list", "data-testid": "upload-errors" }, errorItems(err.errors))));
      // A failed file can be fixed (pair, task) and sent again.
      item.state = err.status === 422 ? "ready" : "failed";
      if (item.state === "ready") {
        item.remove.hidden = false;
        item.pairBox.hidden = false;
        item.row.classList.remove("uploading");
      }
      return false;
    }
  };

  const form = h("form", { class: "card upload", "aria-labelledby": "up-h", novalidate: true },
    h("h2", { id: "up-h" }, fixedTask ? `Upload this round's files: ${fixedTask}` : "Upload sessions"),
    drop,
    h("div", { class: "field-row" },
      fixedTask ? null : field("Task", task, h("span", {}, "Needed unless the file has a task column, e.g. vertical.", taskHint)),
      fixedTask ? null : options,
      field("Recorded on", recorded),
      field("Device side", side)),
    field("Notes (optional)", notes, "With every file of this upload; shown in the fitting report. No names or other identifying details."),
    list,
    h("div", { class: "actions" }, clear, start));
  form.addEventListener("submit", async (e) => {
    e.preventDefault();
    const queue = pending.filter((p) => p.state === "ready");
    const missing = queue.filter((p) => (p.b.required || p.t.required) && (!p.b.value || !p.t.value));
    if (missing.length) {
      toast(`Give the threshold pair for ${missing.map((m) => m.file.name).join(", ")}: the file has no threshold columns.`, { kind: "warning" });
      missing[0].b.focus();
      return;
    }
    await uploadAll(queue);
  });
  /** Upload `queue` (ready items), two at a time; then the batch's outcome in a message. */
  async function uploadAll(queue) {
    for (const item of queue) item.state = "queued"; // not sent twice by a second drop
    start.disabled = true;
    let ok = 0;
    const work = [...queue];
    const runner = async () => {
      while (work.length) {
        const item = work.shift();
        if (await uploadOne(item)) ok += 1;
      }
    };
    await Promise.all(Array.from({ length: Math.min(CONCURRENCY, queue.length) }, runner));
    updateButton();
    if (ok) await onUploaded();
    const failed = queue.length - ok;
    if (failed) toast(`${plural(failed, "file")} not stored: see the problems listed under ${failed === 1 ? "it" : "them"}.`, { kind: "error", timeout: 8000 });
    else toast(`${plural(ok, "file")} uploaded.`, { kind: "success" });
  }
  return form;
}

function sessionResult(s) {
  const pairs = new Set(s.episodes.map((e) => pairKey(e.biceps_threshold, e.triceps_threshold)));
  const flagged = s.episodes.filter((e) => e.flags?.length).length;
  return h("div", { class: "result-ok", role: "status" },
    h("p", {}, h("strong", {}, "Stored"), ` as session ${s.id}: ${plural(s.episodes.length, "new episode")}`,
      `, ${plural(pairs.size, "threshold pair")}`, flagged ? `, ${flagged} flagged (not trained on)` : "",
      ` (${s.format}).`),
    s.warnings?.length ? h("div", { class: "warnings" },
      h("p", { class: "warn-text" }, `${plural(s.warnings.length, "warning")}:`),
      h("ul", { class: "error-list" }, errorItems(s.warnings))) : h("p", { class: "muted small" }, "No warnings."));
}

// --- sessions table --------------------------------------------------------------------------

function pairsSummary(episodes) {
  const pairs = [...new Set(episodes.map((e) => `${e.biceps_threshold}/${e.triceps_threshold}`))];
  if (pairs.length <= 3) return pairs.join(", ");
  return `${pairs.length} pairs (${pairs[0]} … ${pairs[pairs.length - 1]})`;
}

async function loadSessions(box, patient, highlight, onChanged) {
  const head = h("h2", { id: "sess-h" }, "Sessions");
  const page = await loadInto(box, () => api.listSessions(patient.id), { head, text: "Loading sessions…", failure: "The sessions could not be loaded" });
  if (!page || viewSignal().aborted) return;
  if (!page.items.length) {
    replace(box, head, empty("No sessions yet. Upload the first session file above."));
    return;
  }
  const rows = page.items.map((s) => {
    const tasks = s.task || [...new Set(s.episodes.map((e) => e.task))].join(", ") || "–";
    const flagged = s.episodes.filter((e) => e.flags?.length).length;
    const del = h("button", { type: "button", class: "btn btn-quiet btn-small btn-danger-text", "aria-label": `Delete session ${s.id}` }, "Delete");
    del.addEventListener("click", async () => {
      const yes = await confirmDialog(`Delete session ${s.id}?`,
        `This removes the file ${s.file_name || ""} and its ${s.episodes.length} episodes. Models trained on it become stale.`);
      if (!yes) return;
      try {
        await api.deleteSession(s.id);
        toast(`Session ${s.id} deleted.`, { kind: "success" });
        await loadSessions(box, patient, null, onChanged);
        await onChanged();
      } catch (err) {
        showError(`Session ${s.id} could not be deleted`, err);
      }
    });
    const warn = s.warnings?.length
      ? h("details", { class: "warn-details" }, h("summary", {}, plural(s.warnings.length, "warning")),
        h("ul", { class: "error-list" }, errorItems(s.warnings)))
      : h("span", { class: "muted" }, "none");
    return h("tr", { id: `session-${s.id}`, class: String(s.id) === String(highlight) ? "highlight" : null },
      h("td", {}, s.recorded_at ? fmtDate(s.recorded_at) : h("span", { class: "muted", title: "No recording date was given with the upload" }, `uploaded ${fmtDate(s.created_at)}`)),
      h("td", {}, tasks),
      h("td", { class: "num" }, String(s.episodes.length), flagged ? h("span", { class: "muted small" }, ` (${flagged} flagged)`) : null),
      h("td", {}, pairsSummary(s.episodes)),
      h("td", {}, warn),
      h("td", { class: "notes-cell", "data-testid": "session-notes" }, s.notes || ""),
      h("td", { class: "file-cell" }, h("span", { class: "file-name" }, s.file_name || "–"),
        h("span", { class: "muted small" }, ` ${s.format}, ${fmtBytes(s.file_size)}`)),
      h("td", { class: "actions-cell" },
        h("a", { href: api.exportUrl(s.id), class: "btn btn-quiet btn-small", download: `session-${s.id}.csv`, "aria-label": `Export session ${s.id} as CSV` }, "Export"),
        del));
  });
  replace(box,
    h("h2", { id: "sess-h" }, "Sessions ", h("span", { class: "muted small" }, `(${page.total})`)),
    h("div", { class: "table-wrap" },
      h("table", { class: "table", "data-testid": "sessions-table" },
        h("thead", {}, h("tr", {}, ["Recorded", "Task", "Episodes", "Threshold pairs", "Warnings", "Notes", "File", ""].map((c) =>
          h("th", { scope: "col", class: c === "Episodes" ? "num" : null }, c)))),
        h("tbody", {}, rows))),
    page.total > page.items.length ? h("p", { class: "muted small" }, `The newest ${page.items.length} of ${page.total} sessions are shown.`) : null);
  if (highlight) document.getElementById(`session-${highlight}`)?.scrollIntoView({ block: "center" });
}

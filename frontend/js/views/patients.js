// The patient list: search by code, and a form to create a patient.

import * as api from "../api.js";
import { fmtDate, h, plural, replace } from "../dom.js";
import { navigate, onLeave, updateQuery, viewSignal } from "../state.js";
import { empty, errorBlock, field, loading, pageHeader, setBusy, showError, toast } from "../ui.js";

const PAGE = 50;

export async function renderPatients(main, route) {
  const search = h("input", {
    type: "search", name: "q", placeholder: "Search by code", value: route.query.q || "",
    "aria-label": "Search patients by code", maxlength: 64,
  });
  const listBox = h("div", { class: "card", "aria-live": "polite" });
  replace(main,
    pageHeader("Patients"),
    h("div", { class: "two-col" },
      h("section", { "aria-labelledby": "plist-h" },
        h("div", { class: "section-head" }, h("h2", { id: "plist-h" }, "All patients"), search),
        listBox),
      createForm()));

  let timer = null;
  let shown = 0;
  const load = async (append = false) => {
    const q = search.value.trim();
    if (!append) replace(listBox, loading("Loading patients…"));
    try {
      const page = await api.listPatients({ q, limit: PAGE, offset: append ? shown : 0 });
      if (viewSignal().aborted) return;
      if (!append) {
        shown = 0;
        replace(listBox);
      }
      listBox.querySelector(".more")?.remove();
      if (!page.items.length && !append) {
        replace(listBox, empty(q ? `No patient code contains “${q}”.` : "No patients yet. Create the first one with the form."));
        return;
      }
      let tbody = listBox.querySelector("tbody");
      if (!tbody) {
        tbody = h("tbody");
        listBox.append(h("table", { class: "table", "data-testid": "patients-table" },
          h("caption", { class: "sr-only" }, "Patients"),
          h("thead", {}, h("tr", {},
            h("th", { scope: "col" }, "Code"), h("th", { scope: "col" }, "Notes"),
            h("th", { scope: "col", class: "num" }, "Sessions"), h("th", { scope: "col", class: "num" }, "Episodes"),
            h("th", { scope: "col" }, "Tasks"), h("th", { scope: "col" }, "Created"))),
          tbody));
      }
      for (const p of page.items) {
        tbody.append(h("tr", {},
          h("th", { scope: "row" }, h("a", { href: `#/patients/${p.id}`, class: "code" }, p.code)),
          h("td", { class: "notes-cell" }, p.notes || ""),
          h("td", { class: "num" }, String(p.sessions)),
          h("td", { class: "num" }, String(p.episodes)),
          h("td", {}, (p.tasks || []).join(", ") || "–"),
          h("td", {}, fmtDate(p.created_at))));
      }
      shown += page.items.length;
      const total = h("p", { class: "muted small" }, `${plural(page.total, "patient")}${page.total > shown ? `, ${shown} shown` : ""}`);
      listBox.querySelector(".total")?.remove();
      total.classList.add("total");
      listBox.append(total);
      if (page.total > shown) {
        const more = h("button", { type: "button", class: "btn more" }, "Show more");
        more.addEventListener("click", () => load(true));
        listBox.append(more);
      }
    } catch (err) {
      replace(listBox, errorBlock("The patient list could not be loaded", err));
    }
  };
  search.addEventListener("input", () => {
    clearTimeout(timer);
    timer = setTimeout(() => {
      updateQuery({ q: search.value.trim() });
      load();
    }, 250);
  });
  onLeave(() => clearTimeout(timer));
  await load();
}

function createForm() {
  const code = h("input", { name: "code", required: true, maxlength: 64, autocomplete: "off", spellcheck: "false" });
  const notes = h("textarea", { name: "notes", rows: 3, maxlength: 10000 });
  const submit = h("button", { type: "submit", class: "btn btn-primary" }, "Create patient");
  const problems = h("div", { "aria-live": "assertive" });
  const form = h("form", { class: "card", "aria-labelledby": "pnew-h", novalidate: true },
    h("h2", { id: "pnew-h" }, "New patient"),
    field("Patient code", code, "A pseudonymous code, e.g. P-017. Never a name."),
    field("Notes (optional)", notes, "No names or other identifying details."),
    problems,
    h("div", { class: "actions" }, submit));
  form.addEventListener("submit", async (e) => {
    e.preventDefault();
    replace(problems);
    if (!code.value.trim()) {
      replace(problems, errorBlock("Enter a patient code.", { errors: [] }));
      code.focus();
      return;
    }
    setBusy(submit, true, "Creating…");
    try {
      const p = await api.createPatient(code.value.trim(), notes.value.trim());
      toast(`Patient ${p.code} created.`, { kind: "success" });
      navigate(`/patients/${p.id}`);
    } catch (err) {
      if (err.status === 401) return;
      replace(problems, errorBlock(err.status === 409 ? "This code is already taken" : "The patient could not be created", err));
      if (err.status >= 500 || err.status === 0) showError("The patient could not be created", err);
    } finally {
      setBusy(submit, false);
    }
  });
  return h("section", {}, form);
}

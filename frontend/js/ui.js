// Shared pieces of the page: toasts, error lists, loading and empty states, dialogs.

import { fmt, h, pairText, plural, replace } from "./dom.js";

/** "Row 12, column biceps_effort: message" lines of an API error list. */
export function errorItems(errors) {
  return errors.map((e) => {
    const where = [];
    if (e.row !== null && e.row !== undefined) where.push(`row ${e.row}`);
    if (e.column) where.push(`column ${e.column}`);
    const message = e.message || e.code || "error";
    // The server's messages often name the row already ("Row 4, biceps_effort: ..."): then the
    // place is only set in bold, not repeated.
    const m = where.length ? message.match(/^(row \d+(?:, [\w ]+?)?):\s*/i) : null;
    if (m && e.row !== null && e.row !== undefined && m[1].toLowerCase().startsWith(`row ${e.row}`)) {
      return h("li", { class: "error-item", dataset: { code: e.code || "" } },
        h("strong", { class: "error-where" }, `${m[1]}: `), message.slice(m[0].length));
    }
    return h("li", { class: "error-item", dataset: { code: e.code || "" } },
      where.length ? h("strong", { class: "error-where" }, capitalise(where.join(", ")) + ": ") : null,
      message);
  });
}

function capitalise(s) {
  return s.charAt(0).toUpperCase() + s.slice(1);
}

/** An inline error block (role=alert) for a failed action. */
export function errorBlock(title, err) {
  const errors = err?.errors || [{ message: String(err?.message || err) }];
  return h("div", { class: "banner banner-error", role: "alert" },
    h("p", { class: "banner-title" }, title),
    h("ul", { class: "error-list" }, errorItems(errors)),
    err?.requestId ? h("p", { class: "muted small" }, `Request id ${err.requestId}`) : null);
}

const MAX_TOASTS = 4;

/**
 * A message in the corner; errors stay until dismissed or the page is left, others fade
 * after a while. A message belongs to the page it was shown on (`clearPageToasts` removes
 * it when another page opens) unless `keep` is set (e.g. "Signed out." before the
 * sign-in page opens).
 */
export function toast(message, { kind = "info", errors = null, requestId = null, timeout, keep = false } = {}) {
  const box = document.getElementById("toasts");
  if (!box) return;
  const close = h("button", { type: "button", class: "toast-close", "aria-label": "Dismiss message" }, "×");
  const el = h("div", { class: `toast toast-${kind}`, role: kind === "error" ? "alert" : "status", dataset: { page: keep ? NEXT_PAGE : pageOf() } },
    h("div", { class: "toast-body" },
      h("p", { class: "toast-title" }, message),
      errors && errors.length ? h("ul", { class: "error-list" }, errorItems(errors)) : null,
      requestId ? h("p", { class: "muted small" }, `Request id ${requestId}`) : null),
    close);
  close.addEventListener("click", () => el.remove());
  box.prepend(el); // column-reverse: the newest is nearest the corner
  while (box.children.length > MAX_TOASTS) box.lastElementChild.remove();
  const ms = timeout ?? (kind === "error" ? 0 : 5000);
  if (ms) setTimeout(() => el.remove(), ms);
}

const NEXT_PAGE = "(next)";
/** The page a message belongs to: the address without its query (a selection, a metric). */
const pageOf = () => location.hash.split("?")[0] || "#/";

/**
 * Remove the messages of pages other than the one now open. A message shown with `keep`
 * belongs to the page opened next (it is shown just before navigating there).
 */
export function clearPageToasts() {
  const box = document.getElementById("toasts");
  if (!box) return;
  const here = pageOf();
  for (const el of [...box.children]) {
    if (el.dataset.page === NEXT_PAGE) el.dataset.page = here;
    else if (el.dataset.page !== here) el.remove();
  }
}

/** Show an ApiError (or anything thrown) as an error toast. */
export function showError(title, err) {
  if (err?.name === "AbortError") return;
  if (err?.status === 401) return; // the sign-in page takes over
  toast(title, { kind: "error", errors: err?.errors || [{ message: String(err?.message || err) }], requestId: err?.requestId });
}

export function loading(text = "Loading…") {
  return h("p", { class: "loading", role: "status" }, h("span", { class: "spinner", "aria-hidden": "true" }), text);
}

/**
 * What a view or a card loads before it can draw: `loading(text)` in `box` (after `head`, e.g.
 * the card's heading, if given), then `load()`'s answer; null when it failed, after showing
 * `errorBlock(failure, err)` in its place (nothing for a 401: the sign-in page takes over).
 */
export async function loadInto(box, load, { text, failure, head = null }) {
  replace(box, head, loading(text));
  try {
    return await load();
  } catch (err) {
    if (err?.status !== 401) replace(box, head, errorBlock(failure, err));
    return null;
  }
}

export function empty(text, ...extra) {
  return h("div", { class: "empty" }, h("p", {}, text), ...extra);
}

/** A modal confirmation (native <dialog>, keyboard-accessible); resolves true or false. */
export function confirmDialog(title, body, { confirm = "Delete", danger = true } = {}) {
  return new Promise((resolve) => {
    const ok = h("button", { type: "button", class: danger ? "btn btn-danger" : "btn btn-primary" }, confirm);
    const cancel = h("button", { type: "button", class: "btn" }, "Cancel");
    const dlg = h("dialog", { class: "dialog", "aria-labelledby": "dlg-title" },
      h("h2", { id: "dlg-title" }, title),
      h("p", {}, body),
      h("div", { class: "actions" }, cancel, ok));
    document.body.append(dlg);
    const done = (v) => {
      dlg.close();
      dlg.remove();
      resolve(v);
    };
    ok.addEventListener("click", () => done(true));
    cancel.addEventListener("click", () => done(false));
    dlg.addEventListener("cancel", (e) => {
      e.preventDefault();
      done(false);
    });
    dlg.showModal();
    cancel.focus();
  });
}

/** A labelled form field; returns {row, input}. */
export function field(label, input, hint) {
  const id = input.id || `f-${Math.random().toString(36).slice(2, 9)}`;
  input.id = id;
  const hintEl = hint ? h("span", { class: "hint", id: `${id}-hint` }, hint) : null;
  if (hintEl) input.setAttribute("aria-describedby", hintEl.id);
  return h("div", { class: "field" }, h("label", { for: id }, label), input, hintEl);
}

/** Page title + the document title. */
export function pageHeader(title, ...extra) {
  document.title = `${title} · exotune`;
  return h("div", { class: "page-header" }, h("h1", {}, title), ...extra);
}

export function setBusy(button, busy, busyText) {
  if (busy) {
    button.dataset.label = button.textContent;
    button.textContent = busyText || "Working…";
    button.disabled = true;
  } else {
    button.textContent = button.dataset.label || button.textContent;
    button.disabled = false;
  }
}

export { replace };

/**
 * Whether the pair can be set as it is (``confirmation`` of a recommendation or of the
 * proposals' best so far): nothing when it is confirmed, else "to confirm: record it"
 * with the best recorded pair and its interval beside it.
 */
export function confirmationBlock(c) {
  if (!c || c.status !== "to_confirm") return null;
  const best = c.best_recorded;
  const what = c.message.replace(/^to confirm: /, "");
  return h("div", { class: "support-warn", "data-testid": "to-confirm", role: "note" },
    h("strong", {}, "⚠ To confirm. "),
    `${what.charAt(0).toUpperCase()}${what.slice(1)}.`,
    best
      ? h("p", { class: "small", "data-testid": "best-recorded" },
        `Best pair recorded so far: ${pairText(best.biceps_threshold, best.triceps_threshold)}, ` +
        `${plural(best.episodes, "episode")}, score ${fmt(best.score.mean, 2)} ` +
        `(95% interval ${fmt(best.score.ci_low, 2)} to ${fmt(best.score.ci_high, 2)}).`)
      : null);
}

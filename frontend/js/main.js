// Boot: sign-in state, the router and the top bar. Views live in ./views/.

import * as api from "./api.js";
import { prefetchPlotly } from "./charts.js";
import { h, replace } from "./dom.js";
import { leaveView, navigate, parseHash, rememberReturn, state, takeReturn } from "./state.js";
import { clearPageToasts, showError, toast } from "./ui.js";
import { renderSignIn } from "./views/signin.js";
import { renderPatients } from "./views/patients.js";
import { renderPatient } from "./views/patient.js";
import { renderTask } from "./views/task.js";
import { renderFitting } from "./views/fitting.js";
import { renderModels } from "./views/models.js";
import { renderRecommendations } from "./views/recommendations.js";
import { renderPolicy } from "./views/policy.js";

const VIEWS = {
  signin: renderSignIn,
  patients: renderPatients,
  patient: renderPatient,
  task: renderTask,
  fitting: renderFitting,
  models: renderModels,
  recommendations: renderRecommendations,
  policy: renderPolicy,
};

const main = document.getElementById("main");
// Views that always draw a Plotly chart: their address is enough to start fetching Plotly.
const CHART_VIEWS = new Set(["policy", "task"]); // the task view draws its traces with Plotly

// Nothing fails only in the console: unexpected errors are shown too.
window.addEventListener("error", (e) => {
  if (e.error) showError("Something went wrong on this page", e.error);
});
window.addEventListener("unhandledrejection", (e) => showError("Something went wrong on this page", e.reason));

let expiredNotice = false;
api.setUnauthorizedHandler(() => {
  // Any 401: remember where the user was, and send them to sign in.
  if (state.route.name === "signin") return;
  rememberReturn(location.hash);
  state.user = null;
  api.forgetSignIn();
  showUser();
  if (!expiredNotice) {
    expiredNotice = true;
    toast("Your sign-in has expired. Sign in again to continue where you were.", { kind: "warning", keep: true });
  }
  navigate("/signin");
});

function showUser() {
  const u = state.user; // the answer of GET /auth/me, or null
  document.getElementById("user").hidden = !u;
  if (!u) return;
  replace(document.getElementById("user-name"), h("span", { class: "user-icon", "aria-hidden": "true" }, "●"), " ",
    h("span", { "data-testid": "signed-in-user" }, u.name),
    u.role ? h("span", { class: "badge" }, u.role) : null);
  document.getElementById("signout").title = `Signed in as ${u.name}${u.role ? ` (${u.role})` : ""}`;
}

// Views announce changes the top bar shows (no view imports this module).
window.addEventListener("exotune:signed-in", (e) => {
  state.user = e.detail;
  expiredNotice = false;
  showUser();
  location.hash = takeReturn();
});
window.addEventListener("exotune:crumbs", () => crumbs(state.route));

async function ensureUser() {
  if (state.user) return true;
  try {
    state.user = await api.me();
  } catch (err) {
    if (err.status !== 401) showError("Could not check your sign-in", err);
    state.user = null;
  }
  showUser();
  return !!state.user;
}

function crumbs(current) {
  const nav = document.getElementById("crumbs");
  const items = [];
  if (current.name !== "signin") items.push(h("a", { href: "#/patients" }, "Patients"));
  if (current.params.patientId) {
    const label = state.patient?.id === current.params.patientId ? state.patient.code : `Patient ${current.params.patientId}`;
    items.push(h("a", { href: `#/patients/${current.params.patientId}` }, label));
  }
  replace(nav, items.flatMap((el, i) => (i ? [h("span", { class: "sep", "aria-hidden": "true" }, "›"), el] : [el])));
}

async function route() {
  leaveView();
  clearPageToasts(); // a message belongs to the page it came from
  const r = parseHash();
  state.route = r;
  if (r.name !== "signin") {
    // A tab that holds a sign-in (its CSRF token) and opens at a chart view's address (a
    // reload, a bookmark) downloads Plotly while the sign-in is checked; a signed-out tab
    // never fetches it on the sign-in page.
    if (CHART_VIEWS.has(r.name) && !state.user && api.csrfToken()) prefetchPlotly();
    const signedIn = await ensureUser();
    if (!signedIn) {
      rememberReturn(location.hash);
      navigate("/signin");
      return;
    }
  } else if (state.user) {
    // Already signed in: the sign-in page would only confuse.
    location.hash = "#/patients";
    return;
  }
  if (r.params.patientId && state.patient?.id !== r.params.patientId) state.patient = null;
  crumbs(r);
  const view = VIEWS[r.name];
  main.setAttribute("aria-busy", "true");
  try {
    if (!view) {
      replace(main, h("h1", {}, "Page not found"), h("p", {}, h("a", { href: "#/patients" }, "Go to the patient list")));
      return;
    }
    await view(main, r);
  } catch (err) {
    showError("This page could not be shown", err);
  } finally {
    main.removeAttribute("aria-busy");
    crumbs(state.route);
  }
}

document.getElementById("signout").addEventListener("click", async () => {
  try {
    await api.logout();
  } catch (err) {
    if (err.status !== 401) showError("Sign-out failed", err);
  }
  state.user = null;
  showUser();
  toast("Signed out.", { keep: true });
  navigate("/signin");
});

// Focus moves to the new page's heading for keyboard and screen-reader users (unless the
// page put it somewhere itself, like the sign-in form's first field).
window.addEventListener("hashchange", async () => {
  const before = state.route.path;
  await route();
  const h1 = main.querySelector("h1");
  if (state.route.path === before || !h1 || main.contains(document.activeElement)) return;
  h1.setAttribute("tabindex", "-1");
  h1.focus({ preventScroll: true });
});

route();

// Page state: the signed-in user, the route (hash), and what a view leaves behind.
// Routes: #/signin, #/patients, #/patients/1, #/patients/1/task/vertical?pairs=20-25&align=step,
// #/patients/1/fitting/vertical,
// #/patients/1/models, #/patients/1/recommendations, #/patients/1/policy?model=3&episode=12

const RETURN_KEY = "exotune.returnTo";

export const state = {
  user: null, // the answer of GET /auth/me; null when not signed in
  route: { name: "patients", params: {}, query: {} },
  patient: null, // the patient of the current page, for the breadcrumb
};

const PATTERNS = [
  ["signin", /^\/signin$/],
  ["patients", /^\/(?:patients)?$/],
  ["patient", /^\/patients\/(\d+)$/],
  ["task", /^\/patients\/(\d+)\/task\/([^/]+)$/],
  ["fitting", /^\/patients\/(\d+)\/fitting\/([^/]+)$/],
  ["models", /^\/patients\/(\d+)\/models$/],
  ["recommendations", /^\/patients\/(\d+)\/recommendations$/],
  ["policy", /^\/patients\/(\d+)\/policy$/],
];

export function parseHash(hash = location.hash) {
  const raw = hash.replace(/^#/, "") || "/patients";
  const [path, qs = ""] = raw.split("?");
  const query = Object.fromEntries(new URLSearchParams(qs));
  for (const [name, re] of PATTERNS) {
    const m = path.match(re);
    if (m) {
      const params = {};
      if (m[1]) params.patientId = Number(m[1]);
      if (m[2]) params.task = decodeURIComponent(m[2]);
      return { name, params, query, path };
    }
  }
  return { name: "notfound", params: {}, query, path };
}

export function hashFor(path, query = {}) {
  const qs = new URLSearchParams(Object.entries(query).filter(([, v]) => v !== null && v !== undefined && v !== ""));
  const s = qs.toString();
  return `#${path}${s ? `?${s}` : ""}`;
}

export function navigate(path, query) {
  const next = hashFor(path, query);
  if (location.hash === next) window.dispatchEvent(new HashChangeEvent("hashchange"));
  else location.hash = next;
}

/** Change the query of the current route without re-rendering (selection, metric...). */
export function updateQuery(patch) {
  const route = parseHash();
  const query = { ...route.query, ...patch };
  history.replaceState(null, "", hashFor(route.path, query));
  state.route = parseHash();
}

// After an expired sign-in, the user comes back to where they were.
export function rememberReturn(hash) {
  if (!hash || hash.startsWith("#/signin")) return;
  try {
    sessionStorage.setItem(RETURN_KEY, hash);
  } catch {
    /* storage disabled: they land on the patient list */
  }
}
export function takeReturn() {
  try {
    const v = sessionStorage.getItem(RETURN_KEY);
    sessionStorage.removeItem(RETURN_KEY);
    return v && v.startsWith("#/") && !v.startsWith("#/signin") ? v : "#/patients";
  } catch {
    return "#/patients";
  }
}

// What a view started (pollers, listeners, in-flight requests) is stopped when it is left.
let leaving = [];
let controller = new AbortController();
export function onLeave(fn) {
  leaving.push(fn);
}
/** An AbortSignal that fires when the current view is left. */
export function viewSignal() {
  return controller.signal;
}
export function leaveView() {
  controller.abort();
  controller = new AbortController();
  const fns = leaving;
  leaving = [];
  for (const fn of fns) {
    try {
      fn();
    } catch (err) {
      console.warn("cleanup failed", err);
    }
  }
}

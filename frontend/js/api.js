// The one module that talks to the server, and only to the documented /api/v1 endpoints
// (docs/design/api.md). Errors arrive as ApiError with the API's error list.

const BASE = "/api/v1";
const CSRF_KEY = "exotune.csrf";
const UNSAFE = new Set(["POST", "PUT", "PATCH", "DELETE"]);

/** An error answer (or a network failure, status 0) with the API's `errors` list. */
export class ApiError extends Error {
  constructor(status, errors, requestId = null) {
    super(errors.map((e) => e.message).join("; ") || `HTTP ${status}`);
    this.name = "ApiError";
    this.status = status;
    this.errors = errors;
    this.requestId = requestId;
  }
}

let onUnauthorized = () => {};
/** Called with the ApiError whenever a request other than sign-in answers 401. */
export function setUnauthorizedHandler(fn) {
  onUnauthorized = fn;
}

// The CSRF token lives in sessionStorage (per tab, gone with the tab), never in a cookie.
export function csrfToken() {
  try {
    return sessionStorage.getItem(CSRF_KEY);
  } catch {
    return null;
  }
}
function setCsrf(token) {
  try {
    if (token) sessionStorage.setItem(CSRF_KEY, token);
    else sessionStorage.removeItem(CSRF_KEY);
  } catch {
    /* storage disabled: the token is lost on reload, the user signs in again */
  }
}

function url(path, query) {
  const u = new URL(BASE + path, location.origin);
  for (const [k, v] of Object.entries(query || {})) {
    if (v !== null && v !== undefined && v !== "") u.searchParams.set(k, v);
  }
  return u.pathname + u.search;
}

async function errorFrom(res) {
  let body = null;
  try {
    body = await res.json();
  } catch {
    /* not JSON (a proxy's page): fall through */
  }
  const errors = Array.isArray(body?.errors) && body.errors.length
    ? body.errors
    : [{ code: `http_${res.status}`, message: `The server answered ${res.status} ${res.statusText}` }];
  return new ApiError(res.status, errors, body?.request_id ?? res.headers.get("x-request-id"));
}

/** fetch + JSON + the error shape; 204 gives null. */
export async function request(method, path, { query, json, signal, auth = true } = {}) {
  const headers = { Accept: "application/json" };
  if (json !== undefined) headers["Content-Type"] = "application/json";
  const token = csrfToken();
  if (UNSAFE.has(method) && token) headers["X-CSRF-Token"] = token;
  let res;
  try {
    res = await fetch(url(path, query), {
      method,
      headers,
      body: json === undefined ? undefined : JSON.stringify(json),
      credentials: "same-origin",
      signal,
    });
  } catch (err) {
    if (err.name === "AbortError") throw err;
    throw new ApiError(0, [{ code: "network", message: "The server cannot be reached. Check the connection and try again." }]);
  }
  if (!res.ok) {
    const err = await errorFrom(res);
    if (res.status === 401 && auth) onUnauthorized(err);
    throw err;
  }
  if (res.status === 204) return null;
  const type = res.headers.get("content-type") || "";
  return type.includes("json") ? res.json() : res.text();
}

const get = (path, query, opts = {}) => request("GET", path, { query, ...opts });
const post = (path, json, opts = {}) => request("POST", path, { json, ...opts });
const del = (path) => request("DELETE", path);

// --- sign-in ---------------------------------------------------------------------------------

export async function login(username, password) {
  const body = await post("/auth/login", { username, password }, { auth: false });
  setCsrf(body?.csrf_token);
  return body;
}
export async function logout() {
  try {
    await post("/auth/logout", undefined, { auth: false });
  } finally {
    setCsrf(null);
  }
}
export async function me() {
  const body = await get("/auth/me", undefined, { auth: false });
  if (body?.csrf_token) setCsrf(body.csrf_token); // a new tab recovers its token
  return body;
}
export function forgetSignIn() {
  setCsrf(null);
}

// --- patients and sessions -------------------------------------------------------------------

export const getFormats = () => get("/formats");

export const listPatients = ({ q, limit = 50, offset = 0 } = {}) => get("/patients", { q, limit, offset });
export const createPatient = (code, notes) => post("/patients", { code, notes: notes || null });
export const getPatient = (id) => get(`/patients/${id}`);
/** Change the fields of `body` only (code, notes, device_side, device_serial; null clears). */
export const updatePatient = (id, body) => request("PATCH", `/patients/${id}`, { json: body });
export const deletePatient = (id) => del(`/patients/${id}`);
export const listTasks = (id) => get(`/patients/${id}/tasks`);
export const listSessions = (id, { limit = 200, offset = 0 } = {}) =>
  get(`/patients/${id}/sessions`, { limit, offset });
export const deleteSession = (id) => del(`/sessions/${id}`);
export const exportUrl = (id) => `${BASE}/sessions/${id}/export`;
export const episodeSamples = (id) => get(`/episodes/${id}/samples`);

/**
 * Upload one file with XMLHttpRequest, for upload progress. Resolves with
 * {status, body}: 201 a new session, 200 {duplicate: true, session}. Rejects with ApiError.
 */
export function uploadSession(patientId, file, fields, onProgress) {
  return new Promise((resolve, reject) => {
    const form = new FormData();
    for (const [k, v] of Object.entries(fields)) {
      if (v !== null && v !== undefined && v !== "") form.append(k, v);
    }
    form.append("file", file, file.name);
    const xhr = new XMLHttpRequest();
    xhr.open("POST", url(`/patients/${patientId}/sessions`));
    xhr.setRequestHeader("Accept", "application/json");
    const token = csrfToken();
    if (token) xhr.setRequestHeader("X-CSRF-Token", token);
    xhr.upload.addEventListener("progress", (e) => {
      if (e.lengthComputable) onProgress(e.loaded / e.total);
    });
    xhr.addEventListener("load", () => {
      let body = null;
      try {
        body = JSON.parse(xhr.responseText);
      } catch {
        /* handled below */
      }
      if (xhr.status >= 200 && xhr.status < 300) {
        resolve({ status: xhr.status, body });
        return;
      }
      const errors = Array.isArray(body?.errors) && body.errors.length
        ? body.errors
        : [{ code: `http_${xhr.status}`, message: `The server answered ${xhr.status}` }];
      const err = new ApiError(xhr.status, errors, body?.request_id ?? null);
      if (xhr.status === 401) onUnauthorized(err);
      reject(err);
    });
    xhr.addEventListener("error", () =>
      reject(new ApiError(0, [{ code: "network", message: `${file.name}: the upload was interrupted (connection lost or refused).` }])));
    xhr.addEventListener("abort", () =>
      reject(new ApiError(0, [{ code: "aborted", message: `${file.name}: upload cancelled.` }])));
    xhr.send(form);
  });
}

// --- evidence ---------------------------------------------------------------------------------

export const summary = (id, task, opts) => get(`/patients/${id}/summary`, { task }, opts);
export const outcomes = (id, task, opts) => get(`/patients/${id}/outcomes`, { task }, opts);
export const ratePair = (id, body) => post(`/patients/${id}/ratings`, body);
/** body: {task, better: [b, t], worse: [b, t], same?, note?}: which recorded pair felt better. */
export const prefer = (id, body) => post(`/patients/${id}/preferences`, body);
export const listPreferences = (id, task, { limit = 50 } = {}) => get(`/patients/${id}/preferences`, { task, limit });
/** Traces of `pairs`, at most `points` points per pair (binned by the server). */
export const traces = (id, task, pairs, align, points, opts) =>
  get(`/patients/${id}/traces`, { task, pairs: pairs.join(","), align, points }, opts);

// --- training, models, recommendations ------------------------------------------------------

export const startTraining = (id, scope, config = {}) => post(`/patients/${id}/models`, { scope, config });
export const getJob = (id, opts) => get(`/jobs/${id}`, undefined, opts);
export const listJobs = (id) => get(`/patients/${id}/jobs`, { limit: 20 });
export const cancelJob = (id) => post(`/jobs/${id}/cancel`);
export const modelDownloadUrl = (id) => `${BASE}/models/${id}/download`;
export const listModels = (id) => get(`/patients/${id}/models`, { limit: 50 });
export const recommendations = (id, task) => get(`/patients/${id}/recommendations`, { task });
export const getObjective = (id, task) => get(`/patients/${id}/objective`, { task });
export const putObjective = (id, body) => request("PUT", `/patients/${id}/objective`, { json: body });
export const listApplied = (id) => get(`/patients/${id}/applied`, { limit: 50 });
export const markApplied = (id, body) => post(`/patients/${id}/applied`, body);
/** The fitting report's address (a page of its own, opened by a link): PDF, or ``format=html``. */
export const reportUrl = (id, format) =>
  `${BASE}/patients/${encodeURIComponent(id)}/report${format ? `?format=${encodeURIComponent(format)}` : ""}`;
/** The patient as a FHIR R4B Bundle (JSON), downloaded by a link. */
export const fhirUrl = (id) => `${BASE}/patients/${encodeURIComponent(id)}/fhir`;
export const policy = (modelId, states, task, limits = {}) => post(`/models/${modelId}/policy`, { states, task, ...limits });
/** body: {task, count, bounds?, seed?}: the next pairs to record, the best so far, stop or not. */
export const propose = (id, body) => post(`/patients/${id}/proposals`, body);
/** The fitting's rounds for a task: pairs recorded per round, best so far and stop rule after each. */
export const rounds = (id, task, opts) => get(`/patients/${id}/rounds`, { task }, opts);

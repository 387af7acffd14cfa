// The HTTP side of the page: one fetch wrapper, one error type, the endpoints the page uses.
//
// Every call is same-origin and carries the HttpOnly session cookie set by POST /api/auth/login
// (credentials: "same-origin"); the page never sees or stores the token itself.

/** One error type for everything that can go wrong with a call (CONTRACT.md: errors are
 *  JSON {"detail": ...}). `status` is 0 when the robot could not be reached at all. */
export class ApiError extends Error {
  constructor(status, message, detail = null, retryAfterS = null) {
    super(message);
    this.name = "ApiError";
    this.status = status;
    this.detail = detail;
    this.retryAfterS = retryAfterS;
  }
  get unreachable() { return this.status === 0; }
  get unauthorized() { return this.status === 401; }
}

/** Turn any `detail` shape into one readable line: a string, {line, field, message},
 *  or FastAPI's 422 list [{loc, msg}]. The CSV line number always leads when present. */
export function describeDetail(detail) {
  if (detail == null) return "";
  if (typeof detail === "string") return detail;
  if (Array.isArray(detail)) return detail.map(describeDetail).join("; ");
  if (typeof detail === "object") {
    const where = [];
    if (detail.line != null) where.push(`line ${detail.line}`);
    if (detail.field) where.push(String(detail.field));
    if (Array.isArray(detail.loc)) where.push(detail.loc.filter((p) => p !== "body").join("."));
    const msg = detail.message ?? detail.msg ?? detail.error ?? JSON.stringify(detail);
    return where.length ? `${where.join(", ")}: ${msg}` : String(msg);
  }
  return String(detail);
}

async function request(method, path, { json, form, signal } = {}) {
  const init = { method, credentials: "same-origin", headers: { Accept: "application/json" }, signal };
  if (json !== undefined) {
    init.headers["Content-Type"] = "application/json";
    init.body = JSON.stringify(json);
  } else if (form !== undefined) {
    init.body = form; // the browser sets the multipart boundary
  }
  let resp;
  try {
    resp = await fetch(path, init);
  } catch (err) {
    if (err && err.name === "AbortError") throw err;
    throw new ApiError(0, "Cannot reach the robot (network error)");
  }
  const type = resp.headers.get("Content-Type") || "";
  let body = null;
  if (type.includes("application/json")) {
    try { body = await resp.json(); } catch { body = null; }
  }
  if (resp.ok) return body;
  // A page served without the API (plain file server, proxy error page) answers HTML: that is
  // "the robot's API is not there", not a bad request.
  if (body === null && (resp.status === 404 || resp.status >= 500)) {
    throw new ApiError(0, `Cannot reach the robot's API (HTTP ${resp.status})`);
  }
  const detail = body && "detail" in body ? body.detail : body;
  const retry = Number(resp.headers.get("Retry-After"));
  throw new ApiError(resp.status, describeDetail(detail) || `HTTP ${resp.status}`, detail,
    Number.isFinite(retry) && retry > 0 ? retry : null);
}

const get = (p, o) => request("GET", p, o);
const post = (p, json) => request("POST", p, { json: json ?? {} });
const del = (p) => request("DELETE", p);

function missionForm(file, name) {
  const form = new FormData();
  form.append("file", file, file.name);
  if (name) form.append("name", name);
  return form;
}

export const api = {
  // auth
  login: (token) => post("/api/auth/login", { token }),
  me: () => get("/api/auth/me"),
  logout: () => post("/api/auth/logout"),
  // access (operators): browser logins and tokens
  sessions: () => get("/api/auth/sessions"),
  endSession: (id) => del(`/api/auth/sessions/${encodeURIComponent(id)}`),
  tokens: () => get("/api/tokens"),
  createToken: (role, label) => post("/api/tokens", { role, label }),
  revokeToken: (id) => del(`/api/tokens/${encodeURIComponent(id)}`),
  // status
  status: () => get("/api/status"),
  // missions
  missions: () => get("/api/missions"),
  mission: (id) => get(`/api/missions/${encodeURIComponent(id)}`),
  validateMission: (file, name) => request("POST", "/api/missions/validate", { form: missionForm(file, name) }),
  uploadMission: (file, name) => request("POST", "/api/missions", { form: missionForm(file, name) }),
  createMission: (name, waypoints) => post("/api/missions", { name, waypoints }),
  deleteMission: (id) => del(`/api/missions/${encodeURIComponent(id)}`),
  start: (missionId, controller) => post(`/api/missions/${encodeURIComponent(missionId)}/start`, { controller }),
  // runs
  runs: () => get("/api/runs"),
  run: (id) => get(`/api/runs/${encodeURIComponent(id)}`),
  trace: (id) => get(`/api/runs/${encodeURIComponent(id)}/trace`),
  pause: (id) => post(`/api/runs/${encodeURIComponent(id)}/pause`),
  resume: (id) => post(`/api/runs/${encodeURIComponent(id)}/resume`),
  abort: (id) => post(`/api/runs/${encodeURIComponent(id)}/abort`),
  logUrl: (id, ext) => `/api/runs/${encodeURIComponent(id)}/log.${ext}`,
  // commissioning
  commissioning: () => get("/api/commissioning"),
  saveCheck: (check, passed, readings) => post("/api/commissioning", { check, passed, readings }),
  // simulation only
  simPose: (x, y, psi) => post("/api/sim/pose", { x, y, psi }),
  simFaults: (faults) => post("/api/sim/faults", faults),
};

/** ws:// or wss:// URL for a path on this origin (same host, so the cookie goes along). */
export function wsUrl(path) {
  const scheme = location.protocol === "https:" ? "wss:" : "ws:";
  return `${scheme}//${location.host}${path}`;
}

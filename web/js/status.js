// The live status: WS /api/ws/status (pushed at the control rate), reconnect with backoff, a
// staleness watchdog, the status bar and the "connection lost" banner.
//
// On a phone at the end of a vine row the link drops; the page must say so loudly instead of
// showing the last numbers as if they were live.

import { api, wsUrl } from "./api.js";
import { $, gate } from "./ui.js";
import { fixQualityName, RTK_FIXED } from "./geom.js";
import { LIMITS } from "./limits.js";

const { BACKOFF_MIN_MS, BACKOFF_MAX_MS } = LIMITS;
const STALE_MS = LIMITS.STALE_MS;  // 20 missed pushes at 10 Hz: treat the link as lost
const WS_UNAUTHORIZED = new Set([1008, 4401, 4403]);

export const ACTIVE_STATES = new Set(["waiting", "aligning", "tracking", "holding"]);
export const RESUMABLE_STATES = new Set(["paused", "interrupted"]);

const STATE_TEXT = {
  idle: "IDLE", waiting: "WAITING", aligning: "ALIGNING", tracking: "TRACKING", holding: "HOLDING",
  paused: "PAUSED", interrupted: "INTERRUPTED", finished: "FINISHED", aborted: "ABORTED",
};

export function startStatus(ctx) {
  let ws = null;
  let attempt = 0;
  let lastMsgAt = 0;
  let retryAt = 0;
  let retryTimer = null;
  let stopped = false;

  const setConnected = (on) => {
    if (ctx.connected === on) return;
    ctx.connected = on;
    ctx.emit("connection", on);
    render(ctx);
  };

  const onStatus = (s) => {
    ctx.status = s;
    lastMsgAt = performance.now();
    setConnected(true);
    render(ctx);
    ctx.emit("status", s);
  };

  const schedule = () => {
    if (stopped) return;
    const delay = Math.min(BACKOFF_MAX_MS, BACKOFF_MIN_MS * 2 ** attempt) * (0.8 + 0.4 * Math.random());
    attempt += 1;
    retryAt = performance.now() + delay;
    clearTimeout(retryTimer);
    retryTimer = setTimeout(connect, delay);
    renderBanner();
  };

  function connect() {
    clearTimeout(retryTimer);
    retryAt = 0;
    if (ws) { try { ws.close(); } catch { /* already gone */ } }
    let sock;
    try {
      sock = new WebSocket(wsUrl("/api/ws/status"));
    } catch {
      schedule();
      return;
    }
    ws = sock;
    sock.onopen = () => { attempt = 0; renderBanner(); };
    sock.onmessage = (ev) => {
      let s;
      try { s = JSON.parse(ev.data); } catch { return; }
      if (s && typeof s === "object" && s.state) onStatus(s);
    };
    sock.onclose = (ev) => {
      if (ws !== sock) return;
      ws = null;
      setConnected(false);
      if (WS_UNAUTHORIZED.has(ev.code)) { ctx.emit("unauthorized"); return; }
      // a refused handshake looks like any other drop (1006): ask once whether the session ended
      if (attempt === 2) api.me().catch((err) => { if (err.unauthorized) { stopped = true; ctx.emit("unauthorized"); } });
      schedule();
    };
    sock.onerror = () => { /* onclose follows and reconnects */ };
  }

  function renderBanner() {
    const banner = $("#conn-banner");
    const lost = !ctx.connected && !stopped;
    banner.hidden = !lost;
    document.body.classList.toggle("conn-lost", lost);
    if (!lost) return;
    const waitS = retryAt ? Math.max(0, Math.ceil((retryAt - performance.now()) / 1000)) : 0;
    $("#conn-retry-text").textContent = ws && ws.readyState === WebSocket.CONNECTING
      ? "Connecting…"
      : retryAt ? `Reconnecting in ${waitS} s (attempt ${attempt}).` : "Connecting…";
  }

  // staleness watchdog + banner countdown
  setInterval(() => {
    if (ctx.connected && performance.now() - lastMsgAt > STALE_MS) {
      setConnected(false);
      if (ws) { const s = ws; ws = null; try { s.close(); } catch { /* gone */ } }
      schedule();
    }
    renderBanner();
  }, 500);

  $("#conn-retry").addEventListener("click", () => { attempt = 0; connect(); });
  // phones suspend background tabs: reconnect at once when the page comes back
  document.addEventListener("visibilitychange", () => {
    if (!document.hidden && !ctx.connected) { attempt = 0; connect(); }
  });

  // one HTTP read first so the page shows something before the socket is up
  api.status().then((s) => { if (s && s.state && !ctx.status) { ctx.status = s; render(ctx); ctx.emit("status", s); } })
    .catch(() => {});
  connect();
  renderBanner();
  return { reconnect() { stopped = false; attempt = 0; connect(); }, stop() { stopped = true; if (ws) ws.close(); } };
}

/** "segment k of n" text; k = 0 is the approach to the first waypoint (CONTRACT.md Sec. 3). */
export function segmentText(s) {
  if (!s || s.segment_count == null || s.run_id == null) return "—";
  if (s.segment_index === 0) return `approach · 0 of ${s.segment_count}`;
  if (s.segment_index == null) return `${s.segments_done ?? 0} of ${s.segment_count} done`;
  return `${s.segment_index} of ${s.segment_count}`;
}

export function eyText(eY) {
  if (eY == null || !Number.isFinite(eY)) return "—";
  const cm = eY * 100;
  const side = Math.abs(cm) < 0.05 ? "" : cm > 0 ? " L" : " R";
  return `${cm >= 0 ? "+" : "−"}${Math.abs(cm).toFixed(1)} cm${side}`;
}

const SOURCE_TEXT = { single: "IMU", dual: "dual" }; // heading source: HWT905 IMU (single GNSS) or dual antenna

function setCell(id, text, tone) {
  const el = $(id);
  el.textContent = text;
  if (tone) el.dataset.tone = tone; else delete el.dataset.tone;
}

/** Fill the status bar from ctx.status; values are greyed (class "stale") when not live. */
export function render(ctx) {
  const s = ctx.status;
  const bar = $("#statusbar");
  bar.classList.toggle("stale", !ctx.connected);
  if (!s) return;
  const state = $("#status-state");
  state.textContent = STATE_TEXT[s.state] || String(s.state).toUpperCase();
  state.dataset.state = s.state;
  setCell("#status-segment", segmentText(s));
  const loc = s.localization || {};
  const q = loc.fix_quality;
  const age = Number.isFinite(loc.age_s) ? ` · ${loc.age_s.toFixed(1)} s` : "";
  setCell("#status-fix", `${fixQualityName(q)}${age}`, q === RTK_FIXED ? "good" : q == null ? null : q === 5 ? "warn" : "bad");
  const src = SOURCE_TEXT[loc.source] || loc.source || "—";
  setCell("#status-heading", `${src} · ${loc.valid ? "valid" : "INVALID"}`, loc.valid ? "good" : "bad");
  const cmd = s.command || {};
  setCell("#status-source", cmd.source || "—", cmd.source === "safety" ? "warn" : cmd.source === "keyboard" ? "info" : null);
  const eY = s.errors ? s.errors.e_y : null;
  setCell("#status-ey", eyText(eY), eY == null ? null : Math.abs(eY) > LIMITS.EY_WARN_M ? "warn" : null);
  const reasons = $("#status-reasons");
  const why = !loc.valid && Array.isArray(loc.reasons) && loc.reasons.length ? loc.reasons.join(", ") : "";
  reasons.textContent = why ? `Localization invalid: ${why}` : "";
  reasons.hidden = !why;
  const badge = $("#mode-badge");
  badge.textContent = s.mode === "sim" ? "SIMULATION" : s.mode === "hardware" ? "HARDWARE" : "";
  badge.dataset.mode = s.mode || "";
  badge.hidden = !s.mode;
}

/** Why an action that moves the robot is not allowed right now ("" when it is). */
export function moveBlocker(ctx, { needLocalization = true } = {}) {
  if (!ctx.isOperator) return "Viewer role: you can watch but not move the robot.";
  if (!ctx.connected) return "No live connection to the robot.";
  const loc = ctx.status && ctx.status.localization;
  if (needLocalization && !(loc && loc.valid)) {
    const r = loc && Array.isArray(loc.reasons) && loc.reasons.length ? ` (${loc.reasons.join(", ")})` : "";
    return `No valid localization${r}.`;
  }
  return "";
}

export { gate };

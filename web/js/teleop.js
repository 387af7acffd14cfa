// Teleoperation with a dead-man: an on-screen hold-to-drive pad and WASD / arrow keys.
//
// While something is held the page sends {"v","w"} on WS /api/ws/teleop several times per
// keyboard timeout (10 Hz at the default 0.5 s; the contract asks >= 5 Hz; see limits.js). On
// release, blur, a hidden page, pointercancel, leaving the tab or a dropped link it sends one zero
// and stops sending, so the mux's timeout is a second line of defence, not the first. A link that drops mid-drive is
// not silently re-used: the operator must release and press again.

import { wsUrl } from "./api.js";
import { $ } from "./ui.js";
import { moveBlocker } from "./status.js";
import { LIMITS, teleopPeriodMs } from "./limits.js";

const IDLE_CLOSE_MS = LIMITS.TELEOP_IDLE_CLOSE_MS;
const DEADZONE = LIMITS.TELEOP_DEADZONE;
const W_PER_V = LIMITS.TELEOP_W_PER_V;
const W_MIN_RADPS = LIMITS.TELEOP_W_MIN_RADPS;
const LEASE_CLOSE_CODE = 4409;
const KEYS = {
  w: "fwd", arrowup: "fwd", s: "back", arrowdown: "back",
  a: "left", arrowleft: "left", d: "right", arrowright: "right",
};

export function initTeleop(ctx) {
  const pad = $("#teleop-pad");
  const knob = $("#teleop-knob");
  const speed = $("#teleop-speed");
  let ws = null;
  let sendTimer = null;
  let idleTimer = null;
  let pointer = null;            // {id, nx, ny} in [-1, 1], screen axes
  const keys = new Set();
  let cmd = { v: 0, w: 0 };
  let link = "closed";
  let leaseTimeoutS = null;      // safety.mux.keyboard_timeout_s as the lease message says

  // the slider's range comes from the constants block, not from the markup
  speed.min = String(LIMITS.TELEOP_SPEED_MIN_MPS);
  speed.max = String(LIMITS.TELEOP_SPEED_MAX_MPS);
  speed.step = String(LIMITS.TELEOP_SPEED_STEP_MPS);
  speed.value = String(LIMITS.TELEOP_SPEED_DEFAULT_MPS);

  const vMax = () => Number(speed.value);
  const wMax = () => Math.max(W_MIN_RADPS, W_PER_V * vMax());
  const blocked = () => moveBlocker(ctx, { needLocalization: false });
  const teleopVisible = () => location.hash === "#teleop" && !$("#app").hidden;

  function compute() {
    if (pointer) {
      const r = Math.hypot(pointer.nx, pointer.ny);
      if (r < DEADZONE) return { v: 0, w: 0 };
      return { v: round(-pointer.ny * vMax()), w: round(-pointer.nx * wMax()) };
    }
    const f = (k) => (keys.has(k) ? 1 : 0);
    return { v: round((f("fwd") - f("back")) * vMax()), w: round((f("left") - f("right")) * wMax()) };
  }
  const round = (x) => Math.round(x * 1000) / 1000 + 0; // +0 turns -0 into 0
  const holding = () => Boolean(pointer) || keys.size > 0;

  function send(c) {
    if (ws && ws.readyState === WebSocket.OPEN) ws.send(JSON.stringify({ v: c.v, w: c.w }));
  }

  function ensureSocket() {
    if (ws && (ws.readyState === WebSocket.OPEN || ws.readyState === WebSocket.CONNECTING)) return;
    const sock = new WebSocket(wsUrl("/api/ws/teleop"));
    ws = sock;
    link = "connecting";
    sock.onopen = () => { if (ws === sock) { link = "open"; if (holding()) send(cmd); render(); } };
    sock.onmessage = (ev) => {
      let msg;
      try { msg = JSON.parse(ev.data); } catch { return; }
      if (msg && msg.error) { refuse(String(msg.error)); return; }
      if (msg && msg.lease === "granted" && Number.isFinite(msg.timeout_s)) {
        leaseTimeoutS = msg.timeout_s;
        if (sendTimer) restartSending();
      }
    };
    sock.onclose = (ev) => {
      if (ws !== sock) return;
      ws = null;
      link = "closed";
      if (ev.code === LEASE_CLOSE_CODE) refuse(ev.reason || "teleop lease held by another operator");
      else if (ev.code === 1008 || ev.code === 4401 || ev.code === 4403) refuse("not authorised to drive (log in as an operator)");
      else if (holding()) note("Teleop link closed while driving: stopped. Release and press again.");
      drop();
    };
    sock.onerror = () => {};
  }

  function refuse(message) {
    if (ws) { const s = ws; ws = null; link = "closed"; try { s.close(); } catch { /* gone */ } }
    const box = $("#teleop-refused");
    const lease = /lease/i.test(message);
    box.textContent = `Teleop refused: ${message}. ` + (lease
      ? "Another operator is driving; your commands are not reaching the robot. Try again when they release."
      : "Your commands are not reaching the robot.");
    box.hidden = false;
    drop();
  }
  const note = (t) => { $("#teleop-note").textContent = t; };

  function begin() {
    $("#teleop-refused").hidden = true;
    note("");
    clearTimeout(idleTimer);
    ensureSocket();
    cmd = compute();
    send(cmd);
    if (!sendTimer) restartSending();
    render();
  }

  /** (Re)arm the periodic send: several commands per keyboard timeout, which runs on the robot's
   *  clock (at --sim-rate K it is K times shorter in wall time). */
  function restartSending() {
    if (sendTimer) clearInterval(sendTimer);
    const period = teleopPeriodMs(leaseTimeoutS, ctx.status && ctx.status.sim_rate);
    sendTimer = setInterval(() => { cmd = compute(); send(cmd); render(); }, period);
  }

  /** Dead-man release: one zero, stop sending, give the lease back later. */
  function release() {
    if (sendTimer) { clearInterval(sendTimer); sendTimer = null; }
    cmd = { v: 0, w: 0 };
    send(cmd);
    clearTimeout(idleTimer);
    idleTimer = setTimeout(() => { if (!holding() && ws) { const s = ws; ws = null; link = "closed"; s.close(1000, "idle"); render(); } }, IDLE_CLOSE_MS);
    render();
  }

  /** Forget every held input (used by all the dead-man paths). */
  function drop() {
    const was = holding() || sendTimer;
    if (pointer) { try { pad.releasePointerCapture(pointer.id); } catch { /* not captured */ } }
    pointer = null;
    keys.clear();
    if (was) release(); else render();
  }

  // ---- pad
  const at = (ev) => {
    const r = pad.getBoundingClientRect();
    const nx = Math.max(-1, Math.min(1, ((ev.clientX - r.left) / r.width) * 2 - 1));
    const ny = Math.max(-1, Math.min(1, ((ev.clientY - r.top) / r.height) * 2 - 1));
    return { nx, ny };
  };
  pad.addEventListener("pointerdown", (ev) => {
    ev.preventDefault();
    if (blocked() || pointer) return;
    pointer = { id: ev.pointerId, ...at(ev) };
    try { pad.setPointerCapture(ev.pointerId); } catch { /* synthetic events */ }
    begin();
  });
  pad.addEventListener("pointermove", (ev) => {
    if (!pointer || ev.pointerId !== pointer.id) return;
    Object.assign(pointer, at(ev));
    cmd = compute();
    render();
  });
  for (const type of ["pointerup", "pointercancel", "lostpointercapture"]) {
    pad.addEventListener(type, (ev) => { if (pointer && ev.pointerId === pointer.id) { pointer = null; if (!holding()) release(); } });
  }
  pad.addEventListener("contextmenu", (ev) => ev.preventDefault()); // long press on phones

  // ---- keys (only while the Drive tab is shown, never while typing in a field)
  window.addEventListener("keydown", (ev) => {
    if (!teleopVisible() || /^(INPUT|SELECT|TEXTAREA)$/.test(ev.target.tagName)) return;
    if (ev.key === " ") { ev.preventDefault(); drop(); return; } // space: stop at once
    const k = KEYS[(ev.key || "").toLowerCase()];
    if (!k) return;
    ev.preventDefault();
    if (ev.repeat || keys.has(k) || blocked()) return;
    keys.add(k);
    begin();
  });
  window.addEventListener("keyup", (ev) => {
    const k = KEYS[(ev.key || "").toLowerCase()];
    if (!k || !keys.has(k)) return;
    keys.delete(k);
    if (!holding()) release();
  });

  // ---- every other way a hand can leave the controls
  window.addEventListener("blur", drop);
  window.addEventListener("pagehide", drop);
  document.addEventListener("visibilitychange", () => { if (document.hidden) drop(); });
  window.addEventListener("hashchange", () => { if (!teleopVisible()) drop(); });
  ctx.on("connection", (on) => { if (!on) drop(); render(); });
  ctx.on("role", render);
  ctx.on("status", () => { if (holding() && blocked()) drop(); renderStatus(); });
  speed.addEventListener("input", render);

  function renderStatus() {
    const src = ctx.status && ctx.status.command ? ctx.status.command.source : null;
    $("#teleop-winner").textContent = src ? `Command source now: ${src}${src === "keyboard" ? " (you or another operator are driving)" : ""}` : "";
  }

  function render() {
    const why = blocked();
    pad.classList.toggle("disabled", Boolean(why));
    pad.setAttribute("aria-disabled", why ? "true" : "false");
    const reason = $("#reason-teleop");
    reason.textContent = why;
    reason.hidden = !why;
    pad.classList.toggle("active", holding());
    if (pointer) {
      knob.style.left = `${50 + pointer.nx * 50}%`;
      knob.style.top = `${50 + pointer.ny * 50}%`;
    } else {
      knob.style.left = "50%";
      knob.style.top = "50%";
    }
    $("#teleop-speed-out").textContent = `${vMax().toFixed(1)} m/s · turn ${wMax().toFixed(2)} rad/s`;
    $("#teleop-readout").textContent = holding()
      ? `DRIVING · v = ${cmd.v.toFixed(2)} m/s · ω = ${cmd.w.toFixed(2)} rad/s · link ${link}`
      : `Released: stopped · link ${link}`;
    $("#teleop-readout").dataset.tone = holding() ? "info" : "";
    renderStatus();
  }

  $("#teleop-stop").addEventListener("click", drop);
  render();
  return { release: drop };
}

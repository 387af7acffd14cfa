// Commissioning: the paper's geometric checks ("Implementation and Reuse Guidance") walked
// through before the first autonomous run, each with live readouts and a pass/fail mark,
// stored with a timestamp (POST /api/commissioning) and summarised next to the start button.
//
//   yaw_left         yaw increases when the robot is turned left by hand (eq. imu-yaw / dual-yaw sign)
//   heading_forward  the heading points along the robot's forward direction (alpha_b, ANT1/ANT2 order)
//   datum_fixed      the session datum stays fixed
//   ey_sign          on a short test line, e_y > 0 with the robot on its left, < 0 on its right (eq. cte)

import { api } from "./api.js";
import { $, $$, gate, toast, busy, fmtTime } from "./ui.js";
import { wrapRad, deg, rad, crossTrack, circularMean, courseYaw } from "./geom.js";
import { eyText } from "./status.js";
import { LIMITS } from "./limits.js";

// Acceptance limits of the checks (limits.js; stored in each result's readings so a record is auditable).
const { YAW_MIN_TURN_DEG, FORWARD_MIN_M, HEADING_TOL_DEG, DATUM_WATCH_S, LINE_MIN_M, EY_MIN_M,
  SIM_OFFSET_M, SIM_FORWARD_M, SIM_TURN_DEG } = LIMITS;

export const CHECKS = [
  { name: "yaw_left", title: "yaw sign" },
  { name: "heading_forward", title: "heading forward" },
  { name: "datum_fixed", title: "datum fixed" },
  { name: "ey_sign", title: "e_y sign" },
];

/** Latest stored result per check from any reasonable answer shape of GET /api/commissioning. */
export function normalizeResults(answer) {
  const out = {};
  const take = (name, r) => {
    if (!name || !r) return;
    const at = r.at ?? r.timestamp ?? r.created_at ?? r.recorded_at ?? r.t ?? null;
    const prev = out[name];
    if (!prev || !prev.at || !at || String(at) >= String(prev.at)) {
      out[name] = { passed: Boolean(r.passed), readings: r.readings || {}, at };
    }
  };
  let list = answer;
  if (answer && !Array.isArray(answer)) list = answer.results ?? answer.checks ?? answer;
  if (Array.isArray(list)) for (const r of list) take(r.check ?? r.name, r);
  else if (list && typeof list === "object") for (const [k, r] of Object.entries(list)) take(k, r);
  return out;
}

/** One line for the run panel: passed count, failures, the oldest timestamp. */
export function commissioningSummary(results) {
  const done = CHECKS.filter((c) => results[c.name]);
  const failed = done.filter((c) => !results[c.name].passed);
  const missing = CHECKS.filter((c) => !results[c.name]);
  const passed = done.length - failed.length;
  const times = done.map((c) => results[c.name].at).filter(Boolean).sort();
  let tone = "good";
  let text = `Commissioning: ${passed}/${CHECKS.length} passed`;
  if (failed.length) { tone = "bad"; text += ` · FAILED: ${failed.map((c) => c.title).join(", ")}`; }
  if (missing.length) { if (tone === "good") tone = "warn"; text += ` · not done: ${missing.map((c) => c.title).join(", ")}`; }
  if (times.length) {
    const [first, last] = [fmtTime(times[0]), fmtTime(times[times.length - 1])];
    text += ` · ${first}${last !== first ? ` – ${last}` : ""}`;
  }
  return { text, tone, allPassed: passed === CHECKS.length, passed, total: CHECKS.length };
}

export async function loadCommissioning(ctx) {
  try {
    ctx.commissioning = normalizeResults(await api.commissioning());
  } catch (err) {
    if (err.unauthorized) throw err;
    ctx.commissioning = ctx.commissioning || {};
  }
  ctx.emit("commissioning", ctx.commissioning);
  return ctx.commissioning;
}

// ------------------------------------------------------------------ live state per check

const st = {
  yaw_left: {},
  heading_forward: {},
  datum_fixed: {},
  ey_sign: {},
};

const pose = (s) => (s && s.pose ? s.pose : {});
const xy = (s) => [pose(s).x, pose(s).y];
const finite = (...v) => v.every(Number.isFinite);
const valid = (s) => Boolean(s && s.localization && s.localization.valid);
const source = (s) => (s && s.localization ? s.localization.source : null);
const datumKey = (d) => (d == null ? null : JSON.stringify(d));

export function initCommissioning(ctx) {
  // the step texts quote the limits: fill them from the constants block
  for (const el of $$("[data-limit]")) {
    const v = LIMITS[el.dataset.limit];
    if (Number.isFinite(v)) el.textContent = String(v);
  }
  const on = (id, fn) => $(id).addEventListener("click", (ev) => busy(ev.currentTarget, () => fn(ctx)));

  on("#cm-yaw_left-begin", (c) => { st.yaw_left = { psi0: pose(c.status).psi }; });
  on("#cm-yaw_left-finish", (c) => {
    if (!Number.isFinite(st.yaw_left.psi0)) return undefined;
    const psi1 = pose(c.status).psi;
    const d = wrapRad(psi1 - st.yaw_left.psi0);
    const passed = deg(d) >= YAW_MIN_TURN_DEG;
    let note = passed ? "Yaw increased on a left turn." : deg(d) <= -YAW_MIN_TURN_DEG
      ? "Yaw DECREASED on a left turn: the yaw sign is reversed (single: localization.single.yaw_sign; dual: the heading conversion)."
      : `Turn not seen (|Δψ| < ${YAW_MIN_TURN_DEG}°): turn further, or the heading is not updating.`;
    st.yaw_left = {};
    return record(c, "yaw_left", passed, note, {
      psi_start_rad: psi1 - d, psi_end_rad: psi1, dpsi_deg: deg(d), min_turn_deg: YAW_MIN_TURN_DEG, source: source(c.status) });
  });

  on("#cm-heading_forward-begin", (c) => { st.heading_forward = { p0: xy(c.status), samples: [] }; });
  on("#cm-heading_forward-finish", (c) => {
    const h = st.heading_forward;
    if (!h.p0) return undefined;
    const p1 = xy(c.status);
    const dist = Math.hypot(p1[0] - h.p0[0], p1[1] - h.p0[1]);
    const course = courseYaw(h.p0, p1);
    const mean = circularMean(h.samples);
    const diffDeg = deg(wrapRad(course - mean));
    const passed = Math.abs(diffDeg) <= HEADING_TOL_DEG;
    const a = Math.abs(diffDeg);
    const note = passed ? "Heading agrees with the direction of travel."
      : a > 150 ? "Heading is reversed (about 180°): ANT1 and ANT2 swapped, or the robot drove backwards."
      : a > 60 && a < 120 ? "Heading is off by about 90°: check alpha_b (ANT2 must be on the left, alpha_b = −90°) or the IMU yaw offset."
      : "Heading disagrees with the direction of travel: check the mounting offset (delta_chi / yaw offset).";
    st.heading_forward = {};
    return record(c, "heading_forward", passed, note, {
      distance_m: dist, course_rad: course, heading_mean_rad: mean, disagreement_deg: diffDeg,
      samples: h.samples.length, tolerance_deg: HEADING_TOL_DEG, source: source(c.status) });
  });

  on("#cm-datum_fixed-begin", (c) => {
    st.datum_fixed = { datum0: c.status.datum, key0: datumKey(c.status.datum), t0: performance.now(), p0: xy(c.status), spread_m: 0 };
  });

  on("#cm-ey_sign-mark-start", (c) => { st.ey_sign = { p0: xy(c.status) }; });
  on("#cm-ey_sign-mark-end", (c) => { if (st.ey_sign.p0) st.ey_sign.p1 = xy(c.status); });
  on("#cm-ey_sign-left", (c) => { if (st.ey_sign.p1) st.ey_sign.left = testEy(c.status); });
  on("#cm-ey_sign-right", (c) => {
    const e = st.ey_sign;
    if (!e.p1 || !Number.isFinite(e.left)) return undefined;
    e.right = testEy(c.status);
    const okL = e.left > EY_MIN_M;
    const okR = e.right < -EY_MIN_M;
    const passed = okL && okR;
    const note = passed ? "e_y is positive on the left and negative on the right."
      : e.left < -EY_MIN_M && e.right > EY_MIN_M ? "e_y sign is REVERSED: left reads negative, right positive (frame or eq. cte sign)."
      : `Each side must read at least ${EY_MIN_M * 100} cm off the line with the right sign: left ${eyText(e.left)}, right ${eyText(e.right)}.`;
    const readings = { line_start: e.p0, line_end: e.p1, e_y_left_m: e.left, e_y_right_m: e.right, min_offset_m: EY_MIN_M };
    st.ey_sign = {};
    return record(c, "ey_sign", passed, note, readings);
  });
  for (const id of ["#cm-yaw_left-reset", "#cm-heading_forward-reset", "#cm-datum_fixed-reset", "#cm-ey_sign-reset"]) {
    $(id).addEventListener("click", (ev) => { st[ev.currentTarget.dataset.check] = {}; render(ctx); });
  }

  // simulation helpers: move the simulated robot as an operator would by hand
  on("#cm-sim-turn-left", (c) => { const p = pose(c.status); return api.simPose(p.x, p.y, wrapRad(p.psi + rad(SIM_TURN_DEG))); });
  on("#cm-sim-forward", (c) => {
    const p = pose(c.status);
    return api.simPose(p.x + SIM_FORWARD_M * Math.cos(p.psi), p.y + SIM_FORWARD_M * Math.sin(p.psi), p.psi);
  });
  on("#cm-sim-left", (c) => simBeside(c, +1));
  on("#cm-sim-right", (c) => simBeside(c, -1));

  ctx.on("status", (s) => { sample(ctx, s); render(ctx); });
  ctx.on("connection", () => render(ctx));
  ctx.on("role", () => render(ctx));
  ctx.on("commissioning", () => render(ctx));
  render(ctx);
}

function testEy(s) {
  const e = st.ey_sign;
  if (!e.p0 || !e.p1) return NaN;
  return crossTrack(e.p0, e.p1, xy(s));
}

function simBeside(ctx, side) {
  const { p0, p1 } = st.ey_sign;
  const L = Math.hypot(p1[0] - p0[0], p1[1] - p0[1]);
  const nx = -(p1[1] - p0[1]) / L; // left normal of the directed line
  const ny = (p1[0] - p0[0]) / L;
  const mx = (p0[0] + p1[0]) / 2;
  const my = (p0[1] + p1[1]) / 2;
  return api.simPose(mx + side * SIM_OFFSET_M * nx, my + side * SIM_OFFSET_M * ny, courseYaw(p0, p1));
}

/** Per status push: collect heading samples, watch the datum. */
function sample(ctx, s) {
  const h = st.heading_forward;
  if (h.samples && valid(s) && Number.isFinite(pose(s).psi)) h.samples.push(pose(s).psi);
  const d = st.datum_fixed;
  if (d.t0 && !d.done) {
    const p = xy(s);
    if (finite(...p, ...d.p0)) d.spread_m = Math.max(d.spread_m, Math.hypot(p[0] - d.p0[0], p[1] - d.p0[1]));
    const elapsed = (performance.now() - d.t0) / 1000;
    if (datumKey(s.datum) !== d.key0) {
      d.done = true;
      record(ctx, "datum_fixed", false, "The datum CHANGED during the watch (a restart creates a new datum; in the field it must not move).",
        { datum_start: d.datum0, datum_end: s.datum, watched_s: elapsed, position_spread_m: d.spread_m });
    } else if (elapsed >= DATUM_WATCH_S) {
      d.done = true;
      record(ctx, "datum_fixed", true, "The datum stayed fixed.",
        { datum: d.datum0, watched_s: elapsed, position_spread_m: d.spread_m });
    }
  }
}

async function record(ctx, check, passed, note, readings) {
  const local = { passed, readings: { ...readings, note }, at: new Date().toISOString(), unsaved: true };
  ctx.commissioning = { ...ctx.commissioning, [check]: local };
  if (check === "datum_fixed") st.datum_fixed = {};
  render(ctx);
  try {
    await api.saveCheck(check, passed, local.readings);
    local.unsaved = false;
    await loadCommissioning(ctx);
    // keep the local record if the stored list could not be read back
    if (!ctx.commissioning[check]) ctx.commissioning = { ...ctx.commissioning, [check]: local };
    toast(`${passed ? "PASS" : "FAIL"} — ${note}`, passed ? "ok" : "error");
  } catch (err) {
    toast(`Result not stored: ${err.message}`, "error");
  }
  ctx.emit("commissioning", ctx.commissioning);
}

// ------------------------------------------------------------------ rendering

function resultLine(ctx, check) {
  const el = $(`#cm-${check}-result`);
  const r = ctx.commissioning[check];
  const card = $(`#check-${check}`);
  if (!r) {
    el.textContent = "Not done yet.";
    card.dataset.result = "none";
    return;
  }
  card.dataset.result = r.passed ? "pass" : "fail";
  const note = r.readings && r.readings.note ? ` — ${r.readings.note}` : "";
  el.textContent = `${r.passed ? "✔ PASS" : "✘ FAIL"} · ${fmtTime(r.at)}${r.unsaved ? " (not stored)" : ""}${note}`;
}

function blocker(ctx, { needValid = true } = {}) {
  if (!ctx.isOperator) return "Viewer role: only an operator records commissioning results.";
  if (!ctx.connected || !ctx.status) return "No live connection to the robot.";
  if (needValid && !valid(ctx.status)) return "No valid localization: wait for RTK fixed and a valid heading.";
  return "";
}

function render(ctx) {
  const s = ctx.status;
  const p = pose(s);
  for (const c of CHECKS) resultLine(ctx, c.name);
  const sum = commissioningSummary(ctx.commissioning || {});
  $("#commissioning-summary-top").textContent = sum.text;
  $("#commissioning-summary-top").dataset.tone = sum.tone;
  document.body.dataset.mode = (s && s.mode) || "";

  // yaw_left
  const y = st.yaw_left;
  const base = blocker(ctx);
  $("#cm-yaw_left-live").textContent = Number.isFinite(p.psi)
    ? `ψ = ${deg(p.psi).toFixed(1)}° (ENU, counter-clockwise from east)` +
      (Number.isFinite(y.psi0) ? ` · Δψ since start = ${deg(wrapRad(p.psi - y.psi0)) >= 0 ? "+" : ""}${deg(wrapRad(p.psi - y.psi0)).toFixed(1)}°` : "")
    : "ψ: —";
  gateCard("#cm-yaw_left-reason", [["#cm-yaw_left-begin", base],
    ["#cm-yaw_left-finish", base || (Number.isFinite(y.psi0) ? "" : "Next: record the start yaw.")]]);

  // heading_forward
  const hf = st.heading_forward;
  let hfText = Number.isFinite(p.psi) ? `heading ψ = ${deg(p.psi).toFixed(1)}° · source ${source(s) || "—"}` : "heading: —";
  if (hf.p0 && finite(p.x, p.y)) {
    const dist = Math.hypot(p.x - hf.p0[0], p.y - hf.p0[1]);
    hfText += ` · driven ${dist.toFixed(2)} m`;
    if (dist > 0.3 && hf.samples.length) {
      const diff = deg(wrapRad(courseYaw(hf.p0, [p.x, p.y]) - circularMean(hf.samples)));
      hfText += ` · course − heading = ${diff.toFixed(1)}°`;
    }
  }
  $("#cm-heading_forward-live").textContent = hfText;
  let hfWhy = base || (hf.p0 ? "" : "Next: record the start point.");
  if (!hfWhy && finite(p.x, p.y) && Math.hypot(p.x - hf.p0[0], p.y - hf.p0[1]) < FORWARD_MIN_M) hfWhy = `Drive forward at least ${FORWARD_MIN_M} m.`;
  gateCard("#cm-heading_forward-reason", [["#cm-heading_forward-begin", base], ["#cm-heading_forward-finish", hfWhy]]);

  // datum_fixed
  const d = st.datum_fixed;
  const dtext = s && s.datum ? fmtDatum(s.datum) : "no datum yet (waiting for the first RTK-fixed fix)";
  const watching = d.t0 && !d.done ? ` · watching ${Math.min(DATUM_WATCH_S, (performance.now() - d.t0) / 1000).toFixed(0)} / ${DATUM_WATCH_S} s · position spread ${(d.spread_m * 100).toFixed(1)} cm` : "";
  $("#cm-datum_fixed-live").textContent = `datum: ${dtext}${watching}`;
  gate($("#cm-datum_fixed-begin"), $("#cm-datum_fixed-reason"),
    blocker(ctx, { needValid: false }) || (s && s.datum ? "" : "No datum yet.") || (d.t0 ? "Watching…" : ""));

  // ey_sign
  const e = st.ey_sign;
  let eText = "test line: not marked";
  if (e.p0 && !e.p1 && finite(p.x, p.y)) eText = `line start marked · driven ${Math.hypot(p.x - e.p0[0], p.y - e.p0[1]).toFixed(2)} m`;
  if (e.p0 && e.p1) eText = `e_y to the test line = ${eyText(testEy(s))}${Number.isFinite(e.left) ? ` · left reading ${eyText(e.left)}` : ""}`;
  const serverEy = s && s.run_id != null && s.errors && Number.isFinite(s.errors.e_y) ? ` · server e_y (active run) ${eyText(s.errors.e_y)}` : "";
  $("#cm-ey_sign-live").textContent = eText + serverEy;
  let endWhy = base || (e.p0 ? "" : "Next: mark the line start.");
  if (!endWhy && finite(p.x, p.y) && Math.hypot(p.x - e.p0[0], p.y - e.p0[1]) < LINE_MIN_M) endWhy = `Drive forward at least ${LINE_MIN_M} m.`;
  gateCard("#cm-ey_sign-reason", [["#cm-ey_sign-mark-start", base], ["#cm-ey_sign-mark-end", endWhy],
    ["#cm-ey_sign-left", base || (e.p1 ? "" : "Then put the robot left of the line and record it.")],
    ["#cm-ey_sign-right", base || (Number.isFinite(e.left) ? "" : "Then the right side.")]]);
  const simWhy = blocker(ctx, { needValid: false }) || (finite(p.x, p.y, p.psi) ? "" : "No pose.");
  for (const id of ["#cm-sim-turn-left", "#cm-sim-forward"]) gate($(id), null, simWhy);
  for (const id of ["#cm-sim-left", "#cm-sim-right"]) gate($(id), null, simWhy || (e.p1 ? "" : "Mark the test line first."));
}

/** Gate the step buttons of one card; its reason line shows the first thing in the way. */
function gateCard(reasonId, steps) {
  for (const [id, why] of steps) gate($(id), null, why);
  const first = steps.map(([, why]) => why).find(Boolean) || "";
  const el = $(reasonId);
  el.textContent = first;
  el.hidden = !first;
}

function fmtDatum(dt) {
  if (typeof dt !== "object") return String(dt);
  const lat = dt.lat ?? dt.lat_deg;
  const lon = dt.lon ?? dt.lon_deg;
  const hgt = dt.h ?? dt.h_m ?? dt.alt;
  if (Number.isFinite(lat) && Number.isFinite(lon)) return `${lat.toFixed(8)}, ${lon.toFixed(8)}${Number.isFinite(hgt) ? `, h ${hgt.toFixed(2)} m` : ""}`;
  return JSON.stringify(dt);
}


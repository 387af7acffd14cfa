// The run panel: choose a mission and a controller, start / pause / resume / abort, the live
// map (mission over measured position), the commissioning summary and the 3-D view link.
//
// Two phases. No run to control: the set-up (mission, controller, Start, commissioning) is the
// top card. A run active, paused or interrupted: the run controls (Pause or Resume as the big
// primary button, Abort beside it) sit right under the status bar and the set-up collapses to one
// line below them, so Pause is reachable on a phone without scrolling.
//
// Start versus resume stays unmistakable: while a run is paused or interrupted the primary
// button reads "Resume segment k of n" and Start, inside the collapsed set-up, becomes a
// secondary "Start over" behind a confirmation that says it abandons the paused run.

import { api } from "./api.js";
import { $, h, gate, toast, busy, confirmDialog } from "./ui.js";
import { ACTIVE_STATES, RESUMABLE_STATES, moveBlocker, segmentText } from "./status.js";
import { commissioningSummary } from "./commissioning.js";
import { drawPlanar, missionLayers, classLegend, legend, ROBOT_COLOR } from "./plot.js";
import { LIMITS } from "./limits.js";

let selectedId = null;
let lastPhase = null; // "run" | "setup": the set-up card is opened/closed only when this changes
const detailCache = new Map(); // mission id -> mission with waypoints

export function initControls(ctx) {
  const sel = $("#mission-select");
  sel.addEventListener("change", () => { selectedId = sel.value || null; drawMap(ctx); update(ctx); });
  ctx.on("missions", () => fillMissions(ctx));
  ctx.on("select-mission", (id) => { selectedId = String(id); fillMissions(ctx); drawMap(ctx); update(ctx); });
  ctx.on("status", () => { update(ctx); drawMapThrottled(ctx); });
  ctx.on("connection", () => update(ctx));
  ctx.on("role", () => update(ctx));
  ctx.on("commissioning", () => update(ctx));
  window.addEventListener("resize", () => drawMap(ctx));

  $("#btn-start").addEventListener("click", (ev) => busy(ev.currentTarget, () => onStart(ctx)));
  $("#btn-resume").addEventListener("click", (ev) => busy(ev.currentTarget, async () => {
    const run = await api.resume(ctx.status.run_id);
    toast(`Run ${run && run.id != null ? `#${run.id} ` : ""}resumed.`, "ok");
  }));
  // pause and abort: no confirmation, they make the robot stop
  $("#btn-pause").addEventListener("click", (ev) => busy(ev.currentTarget, async () => {
    await api.pause(ctx.status.run_id);
    toast("Run paused.", "ok");
  }));
  $("#btn-abort").addEventListener("click", (ev) => busy(ev.currentTarget, async () => {
    await api.abort(ctx.status.run_id);
    toast("Run aborted.", "ok");
  }));
  update(ctx);
}

function fillMissions(ctx) {
  const sel = $("#mission-select");
  const ids = ctx.missions.map((m) => String(m.id));
  if (selectedId && !ids.includes(selectedId)) selectedId = null;
  if (!selectedId && ctx.status && ctx.status.mission_id != null && ids.includes(String(ctx.status.mission_id))) selectedId = String(ctx.status.mission_id);
  if (!selectedId && ids.length) selectedId = ids[0];
  sel.replaceChildren(
    ...(ids.length ? [] : [h("option", { value: "" }, "— no missions —")]),
    ...ctx.missions.map((m) => h("option", { value: m.id, selected: String(m.id) === selectedId },
      `${m.name || `mission ${m.id}`}${Number.isFinite(m.length_m) ? ` · ${m.length_m.toFixed(0)} m` : ""}`)));
  drawMap(ctx);
  update(ctx);
}

async function missionDetail(id) {
  if (detailCache.has(id)) return detailCache.get(id);
  const m = await api.mission(id);
  detailCache.set(id, m);
  return m;
}

let lastDraw = 0;
function drawMapThrottled(ctx) {
  const now = performance.now();
  if (now - lastDraw < LIMITS.MAP_REDRAW_MS) return; // 4 Hz is plenty for a map
  lastDraw = now;
  drawMap(ctx);
}

async function drawMap(ctx) {
  const canvas = $("#run-map");
  if (!canvas || canvas.offsetParent === null) return; // hidden tab
  // the mission of an active run wins over the selection
  const s = ctx.status;
  const id = s && s.mission_id != null && s.run_id != null ? String(s.mission_id) : selectedId;
  let m = id ? ctx.missions.find((x) => String(x.id) === id) : null;
  if (m && !m.waypoints) {
    try { m = await missionDetail(m.id); } catch { m = null; }
  }
  const { layers, markers, toLocal } = missionLayers(m ? m.waypoints : [], m ? m.segments : []);
  const p = s && s.pose;
  const items = m ? classLegend(m.segments) : [];
  if (p && Number.isFinite(p.lat) && Number.isFinite(p.lon)) {
    const [x, y] = toLocal ? toLocal(p.lat, p.lon) : [0, 0];
    markers.push({ x, y, psi: p.psi, shape: "robot", color: ROBOT_COLOR, label: "robot" });
    items.push({ label: "robot (measured position, arrow = heading)", color: ROBOT_COLOR });
  }
  drawPlanar(canvas, layers, markers, { emptyText: "no mission selected" });
  legend($("#run-map-legend"), items);
}

function update(ctx) {
  const s = ctx.status || {};
  const state = s.state;
  const active = ACTIVE_STATES.has(state);
  const resumable = RESUMABLE_STATES.has(state);
  const hasRun = s.run_id != null;
  const startBtn = $("#btn-start");
  const resumeBtn = $("#btn-resume");
  setPhase(ctx, active || resumable ? "run" : "setup");

  // primary / secondary roles: Pause while moving, Resume while paused; Start is secondary then
  $("#pause-block").hidden = resumable;
  $("#run-buttons").dataset.primary = resumable ? "resume" : "pause";
  $("#run-controls").dataset.state = state || "";
  resumeBtn.hidden = !resumable;
  $("#resume-block").hidden = !resumable;
  $("#resume-note").hidden = !resumable;
  startBtn.classList.toggle("primary", !resumable);
  startBtn.classList.toggle("secondary", resumable);
  startBtn.textContent = resumable ? "Start over from the beginning…" : "Start mission";
  $("#run-setup-title").textContent = resumable ? "Start over / change mission" : "Mission & controller";
  if (resumable) {
    const n = s.segment_count;
    const k = (s.segments_done ?? 0) + 1;
    resumeBtn.textContent = n != null ? `Resume segment ${Math.min(k, n)} of ${n}` : "Resume run";
    $("#resume-note").textContent = state === "interrupted"
      ? "The run was interrupted by a restart. The robot stays still until you resume; it rejoins the first segment not yet completed from where it stands."
      : "The run is paused. Resume continues it; completed segments are not driven again.";
  }

  const move = moveBlocker(ctx);
  const noMission = selectedId ? "" : "Choose a mission first (upload one on the Missions tab).";
  gate(startBtn, $("#reason-start"), (moveBlocker(ctx, { needLocalization: false }) || (active ? "A run is active: pause or abort it first." : "") || noMission || move));
  gate(resumeBtn, $("#reason-resume"), resumable ? move : "No paused or interrupted run.");
  const ctl = moveBlocker(ctx, { needLocalization: false });
  gate($("#btn-pause"), $("#reason-pause"), ctl || (active ? "" : "No active run to pause."));
  gate($("#btn-abort"), $("#reason-abort"), ctl || (active || resumable ? "" : "No run to abort."));
  $("#controller-select").disabled = !ctx.isOperator;

  // run line
  $("#run-info").textContent = hasRun
    ? `Run #${s.run_id} · mission ${missionName(ctx, s.mission_id)} · segment ${segmentText(s)} · ${s.segments_done ?? 0} done`
    : "No run active.";

  // commissioning next to the start button, and as a short mark on the collapsed set-up line
  const sum = commissioningSummary(ctx.commissioning || {});
  const cs = $("#commissioning-summary");
  cs.textContent = sum.text;
  cs.dataset.tone = sum.tone;
  const chip = $("#run-setup-checks");
  chip.textContent = `checks ${sum.passed}/${sum.total}`;
  chip.dataset.tone = sum.tone;

  // Viser 3-D view on the same host
  const port = s.viewer_port ?? (s.viewer && s.viewer.port) ?? LIMITS.VIEWER_PORT_DEFAULT;
  const link = $("#viser-link");
  if (port) {
    link.href = `${location.protocol}//${location.hostname}:${port}/`;
    link.hidden = false;
    $("#viser-off").hidden = true;
  } else {
    link.hidden = true;
    $("#viser-off").hidden = false;
  }
}

/** Open the set-up when a run ends, collapse it when one begins (not on every status push, so an
 *  operator who opens it during a run keeps it open). Entering a run scrolls the Run tab to the
 *  top: the Start button the operator just tapped is gone and Pause must be in view. */
function setPhase(ctx, phase) {
  if (phase === lastPhase) return;
  const first = lastPhase === null;
  lastPhase = phase;
  const setup = $("#run-setup");
  setup.dataset.phase = phase;
  setup.open = phase === "setup";
  $("#run-controls").hidden = phase !== "run";
  if (!first && phase === "run" && !$("#panel-run").hidden) window.scrollTo(0, 0);
}

function missionName(ctx, id) {
  const m = ctx.missions.find((x) => String(x.id) === String(id));
  return m ? `"${m.name}"` : `#${id}`;
}

async function onStart(ctx) {
  const s = ctx.status || {};
  const controller = $("#controller-select").value;
  const name = missionName(ctx, selectedId);
  if (RESUMABLE_STATES.has(s.state)) {
    const ok = await confirmDialog("Start over?",
      `Run #${s.run_id} is ${s.state} with ${s.segments_done ?? 0} of ${s.segment_count ?? "?"} segments done. ` +
      `Starting over ABORTS that run and drives mission ${name} from its first waypoint. To continue instead, use "Resume".`,
      "Abort it and start over");
    if (!ok) return;
    await api.abort(s.run_id);
  } else {
    const sum = commissioningSummary(ctx.commissioning || {});
    if (!sum.allPassed) {
      const ok = await confirmDialog("Commissioning not complete",
        `${sum.text}. The paper's geometric checks should pass before autonomous runs. Start anyway?`, "Start anyway");
      if (!ok) return;
    }
  }
  const run = await api.start(selectedId, controller);
  toast(`Run ${run && run.id != null ? `#${run.id} ` : ""}started: mission ${name}, controller ${controller}.`, "ok");
}

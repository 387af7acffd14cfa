// Record a route: drive with teleop, tap "Add current position" at each waypoint, save as a
// mission (JSON POST /api/missions {"name", "waypoints"}).
//
// Unlike the reference logger, which writes the last fix whatever its age or quality, a point
// is only taken from a live, navigation-valid, RTK-fixed position. Points survive a page reload
// (localStorage) because a phone in a field reloads pages.

import { api } from "./api.js";
import { $, h, gate, toast, busy, confirmDialog } from "./ui.js";
import { localEN, RTK_FIXED } from "./geom.js";
import { loadMissions } from "./missions.js";
import { drawPlanar, legend, ROBOT_COLOR, START_COLOR } from "./plot.js";

const STORE_KEY = "rownav.recorded-route";
const MAX_FIX_AGE_S = 1.0;        // a position older than this is not "current"
const MIN_POINT_SPACING_M = 0.30; // = goal radius r_g: a shorter segment completes on arrival

let points = load();

function load() {
  try {
    const v = JSON.parse(localStorage.getItem(STORE_KEY) || "[]");
    return Array.isArray(v) ? v.filter((p) => Number.isFinite(p.lat) && Number.isFinite(p.lon)) : [];
  } catch { return []; }
}
function store() {
  try { localStorage.setItem(STORE_KEY, JSON.stringify(points)); } catch { /* private mode */ }
}

function spacing(a, b) {
  const [e, n] = localEN(a.lat, a.lon, b.lat, b.lon);
  return Math.hypot(e, n);
}

/** Why the current position cannot be added ("" when it can). */
function addBlocker(ctx) {
  if (!ctx.connected || !ctx.status) return "No live connection to the robot.";
  const s = ctx.status;
  const loc = s.localization || {};
  const p = s.pose || {};
  if (!loc.valid) return "Localization is not valid: no point taken.";
  if (loc.fix_quality !== RTK_FIXED) return "Not RTK fixed: a waypoint needs an RTK-fixed position.";
  if (!(Number.isFinite(loc.age_s) && loc.age_s <= MAX_FIX_AGE_S)) return `The position is older than ${MAX_FIX_AGE_S} s.`;
  if (!Number.isFinite(p.lat) || !Number.isFinite(p.lon)) return "No position in the status.";
  if (points.length && spacing(points[points.length - 1], p) < MIN_POINT_SPACING_M) {
    return `Too close to the previous point (under ${MIN_POINT_SPACING_M} m): drive on first.`;
  }
  return "";
}

export function initRecord(ctx) {
  $("#record-add").addEventListener("click", () => {
    const why = addBlocker(ctx);
    if (why) { toast(why, "error"); return; }
    const p = ctx.status.pose;
    points.push({ lat: p.lat, lon: p.lon });
    store();
    toast(`Point ${points.length} added.`, "ok");
    render(ctx);
  });
  $("#record-undo").addEventListener("click", () => { points.pop(); store(); render(ctx); });
  $("#record-clear").addEventListener("click", async () => {
    if (!(await confirmDialog("Clear the recorded points?", `${points.length} points will be discarded.`, "Clear"))) return;
    points = [];
    store();
    render(ctx);
  });
  $("#record-save").addEventListener("click", (ev) => busy(ev.currentTarget, async () => {
    const name = $("#record-name").value.trim() || defaultName();
    const mission = await api.createMission(name, points);
    toast(`Mission "${mission.name ?? name}" saved with ${points.length} waypoints.`, "ok");
    points = [];
    store();
    $("#record-name").value = "";
    await loadMissions(ctx);
    ctx.emit("select-mission", mission.id);
    render(ctx);
  }));
  $("#record-name").addEventListener("input", () => render(ctx));
  let last = 0;
  ctx.on("status", () => {
    const now = performance.now();
    if (now - last > 250) { last = now; render(ctx); }
  });
  ctx.on("connection", () => render(ctx));
  ctx.on("role", () => render(ctx));
  window.addEventListener("resize", () => render(ctx));
  render(ctx);
}

function defaultName() {
  const d = new Date();
  const pad = (n) => String(n).padStart(2, "0");
  return `route ${d.getFullYear()}-${pad(d.getMonth() + 1)}-${pad(d.getDate())} ${pad(d.getHours())}:${pad(d.getMinutes())}`;
}

function render(ctx) {
  gate($("#record-add"), $("#reason-record"), addBlocker(ctx));
  gate($("#record-undo"), null, points.length ? "" : "No points.");
  gate($("#record-clear"), null, points.length ? "" : "No points.");
  const saveWhy = !ctx.isOperator ? "Viewer role: only an operator can save missions."
    : points.length < 2 ? "Add at least two points (one segment)." : "";
  gate($("#record-save"), $("#reason-record-save"), saveWhy);
  $("#record-count").textContent = `${points.length} point${points.length === 1 ? "" : "s"}`;
  $("#record-points").replaceChildren(...points.map((p, i) => h("li", {},
    `${p.lat.toFixed(8)}, ${p.lon.toFixed(8)}`,
    i ? h("span", { class: "muted" }, ` · ${spacing(points[i - 1], p).toFixed(1)} m`) : null)));

  const canvas = $("#record-map");
  if (canvas.offsetParent === null) return;
  const s = ctx.status;
  const ref = points[0] || (s && s.pose && Number.isFinite(s.pose.lat) ? s.pose : null);
  if (!ref) { drawPlanar(canvas, [], [], { emptyText: "no position yet", height: 200 }); return; }
  const loc = (p) => localEN(ref.lat, ref.lon, p.lat, p.lon);
  const pts = points.map(loc);
  // no class colours here: a recorded route has no segment classes until it is saved
  const markers = pts.map(([x, y], i) => ({ x, y, shape: "dot", color: START_COLOR, label: String(i + 1) }));
  if (s && s.pose && Number.isFinite(s.pose.lat)) {
    const [x, y] = loc(s.pose);
    markers.push({ x, y, psi: s.pose.psi, shape: "robot", color: ROBOT_COLOR, label: "robot" });
  }
  drawPlanar(canvas, [{ points: pts, color: START_COLOR, width: 3, dash: [] }], markers, { height: 200 });
  legend($("#record-legend"), [
    { label: "recorded route", color: START_COLOR },
    { label: "robot (arrow = heading)", color: ROBOT_COLOR },
  ]);
}

// Run history: the list, one run's metrics (paper eq. evaluation-metrics: MAE, RMSE, P95, max,
// over the valid post-acquisition samples), its plots (e_y along the route; trajectory over the
// path) and the log downloads (CSV, MCAP).

import { api } from "./api.js";
import { $, h, busy, fmtTime, toast } from "./ui.js";
import { drawPlanar, eyChart, legend, CLASS_STYLE, TRAIL_COLOR, START_COLOR } from "./plot.js";

let current = null; // {run, trace}

export function initRuns(ctx) {
  $("#runs-refresh").addEventListener("click", (ev) => busy(ev.currentTarget, () => loadRuns(ctx)));
  $("#run-close").addEventListener("click", () => { current = null; $("#run-detail").hidden = true; });
  window.addEventListener("resize", () => { if (current) drawPlots(current); });
  // a run that just ended has new metrics: refresh the list when the state changes
  let lastState = null;
  ctx.on("status", (s) => {
    if (lastState && s.state !== lastState && !$("#panel-runs").hidden) loadRuns(ctx).catch(() => {});
    lastState = s.state;
  });
  window.addEventListener("hashchange", () => { if (location.hash === "#runs") loadRuns(ctx).catch(() => {}); });
}

export async function loadRuns(ctx) {
  const answer = await api.runs();
  const runs = (Array.isArray(answer) ? answer : (answer && answer.runs) || []).slice();
  runs.sort((a, b) => (Number(b.id) || 0) - (Number(a.id) || 0));
  const ul = $("#run-list");
  if (!runs.length) {
    ul.replaceChildren(h("li", { class: "empty" }, "No runs yet."));
    return runs;
  }
  ul.replaceChildren(...runs.map((r) => {
    const m = r.metrics || {};
    const mission = ctx.missions.find((x) => String(x.id) === String(r.mission_id));
    const btn = h("button", { type: "button", class: "run-item", "data-run-id": r.id, "data-testid": `run-${r.id}` },
      h("span", { class: "run-title" }, `#${r.id} · ${mission ? mission.name : `mission ${r.mission_id}`}`),
      h("span", { class: "run-sub" },
        h("span", { class: "state-chip", "data-state": r.state }, String(r.state || "?").toUpperCase()),
        ` ${r.controller || "?"} · ${r.localization || "?"} · ${fmtTime(r.started_at)}`,
        Number.isFinite(m.mae) ? ` · MAE ${mm(m.mae)}` : ""));
    btn.addEventListener("click", () => busy(btn, () => openRun(ctx, r.id)));
    return h("li", {}, btn);
  }));
  return runs;
}

const mm = (m) => (Number.isFinite(m) ? `${(m * 1000).toFixed(1)} mm` : "—");

async function openRun(ctx, id) {
  const run = await api.run(id);
  let trace = null;
  try { trace = await api.trace(id); } catch (err) { toast(`No trace for run #${id}: ${err.message}`, "error"); }
  current = { run, trace };
  $("#run-detail").hidden = false;
  $("#run-detail-title").textContent = `Run #${run.id}`;
  const m = run.metrics || {};
  const rows = [
    ["Mission", (ctx.missions.find((x) => String(x.id) === String(run.mission_id)) || {}).name || run.mission_id],
    ["Controller · localization", `${run.controller || "?"} · ${run.localization || "?"}`],
    ["State", String(run.state || "?").toUpperCase()],
    ["Segments done", run.segments_done ?? "—"],
    ["Started · ended", `${fmtTime(run.started_at)} · ${fmtTime(run.ended_at)}`],
    ["MAE", mm(m.mae)],
    ["RMSE", mm(m.rmse)],
    ["P95 |e_y|", mm(m.p95)],
    ["Max |e_y|", mm(m.max)],
    ["Samples (valid, post-acquisition)", m.n ?? "—"],
    ["Evaluated distance", Number.isFinite(m.evaluated_m) ? `${m.evaluated_m.toFixed(1)} m` : "—"],
    ["Completed", m.completed == null ? "—" : m.completed ? "yes" : "no"],
  ];
  if (!run.metrics) rows.push(["Metrics", "not available (run never acquired the line, or still running)"]);
  $("#run-metrics").replaceChildren(...rows.map(([k, v]) => h("tr", {}, h("th", { scope: "row" }, k), h("td", {}, String(v)))));
  const csv = $("#download-csv");
  const mcap = $("#download-mcap");
  csv.href = api.logUrl(run.id, "csv");
  csv.setAttribute("download", `run-${run.id}.csv`);
  mcap.href = api.logUrl(run.id, "mcap");
  mcap.setAttribute("download", `run-${run.id}.mcap`);
  drawPlots(current);
  $("#run-detail").scrollIntoView({ block: "start", behavior: "smooth" });
}

function drawPlots({ trace }) {
  const t = trace || {};
  eyChart($("#plot-ey"), t.along || [], t.e_y || []);
  const path = (t.path || []).filter((p) => Array.isArray(p) && p.length >= 2);
  const traj = (t.x || []).map((x, i) => [x, (t.y || [])[i]]);
  // the path as the 3-D view draws an unknown class (grey, dashed); the trajectory in its trail colour
  const pathStyle = { color: CLASS_STYLE.other.color, width: 6, dash: [8, 5], cap: "butt" };
  const trajStyle = { color: TRAIL_COLOR, width: 2, dash: [], cap: "round" };
  drawPlanar($("#plot-traj"), [{ ...pathStyle, points: path }, { ...trajStyle, points: traj }],
    path.length ? [{ x: path[0][0], y: path[0][1], shape: "start", color: START_COLOR, label: "start" }] : [],
    { emptyText: "no trajectory recorded", height: 300 });
  legend($("#plot-traj-legend"), [
    { ...pathStyle, label: "path (waypoint segments)" },
    { ...trajStyle, label: "recorded trajectory" },
  ]);
}

// Drawing: an equal-aspect planar plot on a <canvas> (mission previews, the live map, the
// trajectory over the path) and the e_y-along-the-route chart (uPlot, vendored, no CDN).
//
// Every layer carries a line style as well as a colour and appears in the legend as text, so
// nothing is told by colour alone.

import { localEN } from "./geom.js";

/** Segment classes of eq. (hybrid), each with a colour *and* a line pattern (solid / dashed /
 *  dotted), so colour is never the only cue. The colours are the 3-D view's, so the two views
 *  agree: app/viewer_scene.py CLASS_COLORS pid (47, 158, 68) green, pp (28, 126, 214) blue,
 *  nmpc (232, 89, 12) orange, UNKNOWN_COLOR (134, 142, 150) grey. `cap` "round" with a near-zero
 *  dash draws dots; "butt" keeps a dash's gaps as wide as asked. */
export const CLASS_STYLE = {
  pid: { color: "#2f9e44", width: 4, dash: [], cap: "round", label: "PID segment (long row)", short: "PID" },
  pp: { color: "#1c7ed6", width: 4, dash: [12, 7], cap: "butt", label: "PP segment (medium)", short: "PP" },
  nmpc: { color: "#e8590c", width: 4, dash: [0.5, 8], cap: "round", label: "NMPC segment (short / turn)", short: "NMPC" },
  other: { color: "#868e96", width: 3, dash: [6, 4], cap: "butt", label: "segment", short: "—" },
};
/** The law that drives a segment under the hybrid: the mission file's `controller` for it when
 *  it names one of the three laws (it replaces the run's controller there), else the segment's
 *  class (eq. hybrid). `fromFile` says which. */
export function segmentLaw(seg) {
  const named = seg && typeof seg.controller === "string" ? seg.controller.toLowerCase() : null;
  if (named && named !== "hybrid" && CLASS_STYLE[named]) return { law: named, fromFile: true };
  return { law: seg && CLASS_STYLE[seg.class] ? seg.class : "other", fromFile: false };
}

/** The 3-D view's trail colour (app/viewer_scene.py TRAIL_COLOR (174, 62, 201)): a driven path. */
export const TRAIL_COLOR = "#ae3ec9";
export const ROBOT_COLOR = "#6a1b9a";   // the robot marker (arrow), darker than the trail
export const START_COLOR = "#15202b";   // start / end markers carry no class colour
export const END_COLOR = "#b00020";

function fitCanvas(canvas, heightPx) {
  const dpr = window.devicePixelRatio || 1;
  const cssW = Math.max(200, Math.floor(canvas.clientWidth || canvas.parentElement.clientWidth || 320));
  const cssH = heightPx || Math.floor(canvas.clientHeight) || 240;
  canvas.width = Math.round(cssW * dpr);
  canvas.height = Math.round(cssH * dpr);
  const ctx = canvas.getContext("2d");
  ctx.setTransform(dpr, 0, 0, dpr, 0, 0);
  return { ctx, w: cssW, h: cssH };
}

function niceStep(span) {
  const raw = span / 4;
  const p = 10 ** Math.floor(Math.log10(raw || 1));
  for (const m of [1, 2, 5, 10]) if (m * p >= raw) return m * p;
  return 10 * p;
}

/**
 * Draw polylines and markers in metres (x east, y north) with equal scale on both axes.
 * layers: [{points: [[x, y], ...], color, width, dash, label}]
 * markers: [{x, y, psi?, label, color, shape: "dot"|"robot"|"start"|"end"}]
 */
export function drawPlanar(canvas, layers, markers = [], { emptyText = "nothing to draw", height } = {}) {
  const { ctx, w, h } = fitCanvas(canvas, height);
  ctx.clearRect(0, 0, w, h);
  ctx.fillStyle = "#ffffff";
  ctx.fillRect(0, 0, w, h);
  const pts = [];
  for (const l of layers) for (const p of l.points) if (Number.isFinite(p[0]) && Number.isFinite(p[1])) pts.push(p);
  for (const m of markers) if (Number.isFinite(m.x) && Number.isFinite(m.y)) pts.push([m.x, m.y]);
  if (!pts.length) {
    ctx.fillStyle = "#444";
    ctx.font = "15px system-ui, sans-serif";
    ctx.textAlign = "center";
    ctx.fillText(emptyText, w / 2, h / 2);
    return;
  }
  let [minX, minY, maxX, maxY] = [Infinity, Infinity, -Infinity, -Infinity];
  for (const [x, y] of pts) {
    minX = Math.min(minX, x); maxX = Math.max(maxX, x);
    minY = Math.min(minY, y); maxY = Math.max(maxY, y);
  }
  // equal metres per pixel on both axes; at least 2 m across so a single point is not a blow-up
  const pad = 18;
  const scale = Math.min((w - 2 * pad) / Math.max(maxX - minX, 2), (h - 2 * pad) / Math.max(maxY - minY, 2));
  const cx = (minX + maxX) / 2;
  const cy = (minY + maxY) / 2;
  const X = (x) => w / 2 + (x - cx) * scale;
  const Y = (y) => h / 2 - (y - cy) * scale;

  // grid + scale bar (metres) so distances can be read off a phone screen
  const step = niceStep(Math.max((w - 2 * pad) / scale, (h - 2 * pad) / scale));
  ctx.strokeStyle = "#e6e6e6";
  ctx.lineWidth = 1;
  ctx.setLineDash([]);
  const x0 = Math.floor((cx - w / 2 / scale) / step) * step;
  for (let x = x0; X(x) < w; x += step) { ctx.beginPath(); ctx.moveTo(X(x), 0); ctx.lineTo(X(x), h); ctx.stroke(); }
  const y0 = Math.floor((cy - h / 2 / scale) / step) * step;
  for (let y = y0; Y(y) > 0; y += step) { ctx.beginPath(); ctx.moveTo(0, Y(y)); ctx.lineTo(w, Y(y)); ctx.stroke(); }
  ctx.strokeStyle = "#222";
  ctx.lineWidth = 2;
  ctx.beginPath(); ctx.moveTo(pad, h - 10); ctx.lineTo(pad + step * scale, h - 10); ctx.stroke();
  ctx.fillStyle = "#222";
  ctx.font = "12px system-ui, sans-serif";
  ctx.textAlign = "left";
  ctx.fillText(`${step} m`, pad + step * scale + 6, h - 6);
  ctx.textAlign = "right";
  ctx.fillText("N ↑", w - 6, 14);

  for (const l of layers) {
    if (l.points.length < 1) continue;
    ctx.strokeStyle = l.color;
    ctx.lineWidth = l.width || 2;
    ctx.setLineDash(l.dash || []);
    ctx.lineJoin = "round";
    ctx.lineCap = l.cap || "round";
    ctx.beginPath();
    l.points.forEach(([x, y], i) => (i ? ctx.lineTo(X(x), Y(y)) : ctx.moveTo(X(x), Y(y))));
    ctx.stroke();
  }
  ctx.setLineDash([]);
  for (const m of markers) drawMarker(ctx, X(m.x), Y(m.y), m);
}

function drawMarker(ctx, px, py, m) {
  ctx.fillStyle = m.color || "#111";
  ctx.strokeStyle = "#fff";
  ctx.lineWidth = 2;
  if (m.shape === "robot" && Number.isFinite(m.psi)) {
    // triangle pointing along psi (ENU yaw: screen y is flipped)
    const r = 11;
    const a = -m.psi;
    ctx.beginPath();
    ctx.moveTo(px + r * Math.cos(a), py + r * Math.sin(a));
    ctx.lineTo(px + r * 0.7 * Math.cos(a + 2.5), py + r * 0.7 * Math.sin(a + 2.5));
    ctx.lineTo(px + r * 0.7 * Math.cos(a - 2.5), py + r * 0.7 * Math.sin(a - 2.5));
    ctx.closePath();
    ctx.fill(); ctx.stroke();
  } else if (m.shape === "end") {
    ctx.fillRect(px - 6, py - 6, 12, 12);
    ctx.strokeRect(px - 6, py - 6, 12, 12);
  } else {
    ctx.beginPath();
    ctx.arc(px, py, m.shape === "start" ? 7 : 4, 0, 2 * Math.PI);
    ctx.fill(); ctx.stroke();
  }
  if (m.label) {
    ctx.fillStyle = "#111";
    ctx.font = "bold 12px system-ui, sans-serif";
    ctx.textAlign = "left";
    ctx.fillText(m.label, px + 9, py - 8);
  }
}

/** A line sample drawn exactly as the plots draw it ({color, dash, cap}): for legends and tables. */
export function swatch(style, widthPx = 36) {
  const dpr = window.devicePixelRatio || 1;
  const sw = document.createElement("canvas");
  sw.width = Math.round(widthPx * dpr); sw.height = Math.round(12 * dpr);
  sw.style.width = `${widthPx}px`;
  sw.className = "swatch"; sw.setAttribute("aria-hidden", "true");
  sw.dataset.color = style.color;
  const c = sw.getContext("2d");
  c.setTransform(dpr, 0, 0, dpr, 0, 0);
  c.strokeStyle = style.color; c.lineWidth = 3.5; c.setLineDash(style.dash || []);
  c.lineCap = style.cap || "butt";
  c.beginPath(); c.moveTo(3, 6); c.lineTo(widthPx - 3, 6); c.stroke();
  return sw;
}

/** Legend as real text next to a plot: [{label, color, dash, cap}] -> <ul> with drawn swatches. */
export function legend(listEl, items) {
  listEl.replaceChildren(...items.map((it) => {
    const li = document.createElement("li");
    li.append(swatch(it), document.createTextNode(" " + it.label));
    return li;
  }));
}

/**
 * A mission in local metres about its first waypoint, one layer per segment styled by class.
 * Returns {layers, markers, toLocal} so callers can add the robot in the same frame.
 */
export function missionLayers(waypoints, segments = []) {
  if (!waypoints || !waypoints.length) return { layers: [], markers: [], toLocal: null };
  const { lat: lat0, lon: lon0 } = waypoints[0];
  const toLocal = (lat, lon) => localEN(lat0, lon0, lat, lon);
  const pts = waypoints.map((p) => toLocal(p.lat, p.lon));
  const layers = [];
  for (let i = 0; i + 1 < pts.length; i++) {
    const { law } = segmentLaw(segments[i]);
    layers.push({ ...CLASS_STYLE[law], points: [pts[i], pts[i + 1]], cls: law });
  }
  const markers = [{ x: pts[0][0], y: pts[0][1], shape: "start", color: START_COLOR, label: "start" }];
  if (pts.length > 1) {
    const e = pts[pts.length - 1];
    markers.push({ x: e[0], y: e[1], shape: "end", color: END_COLOR, label: "end" });
  }
  if (pts.length === 1) layers.push({ ...CLASS_STYLE.other, points: [pts[0]] });
  return { layers, markers, toLocal };
}

/** Legend entries for the laws present in a mission: by class, and "set in the mission file"
 *  for segments whose file names their controller. */
export function classLegend(segments = []) {
  const seen = new Set(segments.map((s) => { const { law, fromFile } = segmentLaw(s); return fromFile ? `${law}:file` : law; }));
  const out = [];
  for (const c of ["pid", "pp", "nmpc", "other"]) {
    if (seen.has(c)) out.push(CLASS_STYLE[c]);
    if (seen.has(`${c}:file`)) out.push({ ...CLASS_STYLE[c], label: `${CLASS_STYLE[c].short} segment (set in the mission file)` });
  }
  return out;
}

/** e_y (cm) along the route (m) with uPlot; replaces any chart already in `el`. */
export function eyChart(el, along, eY) {
  if (el._uplot) { el._uplot.destroy(); el._uplot = null; }
  el.replaceChildren();
  if (typeof window.uPlot !== "function") {
    el.textContent = "Chart library missing (web/vendor/uPlot.iife.min.js).";
    return null;
  }
  // sort by arc length: pauses and in-place turns repeat an along value
  const idx = along.map((_, i) => i).filter((i) => Number.isFinite(along[i]) && Number.isFinite(eY[i]));
  idx.sort((a, b) => along[a] - along[b]);
  const xs = idx.map((i) => along[i]);
  const ys = idx.map((i) => eY[i] * 100);
  if (!xs.length) { el.textContent = "No samples."; return null; }
  const width = Math.max(260, el.clientWidth || 320);
  const opts = {
    width,
    height: 220,
    legend: { show: true },
    cursor: { drag: { x: true, y: false } },
    scales: { x: { time: false } },
    axes: [
      { label: "along the route (m)", size: 40 },
      { label: "e_y (cm, + left)", size: 56 },
    ],
    series: [
      { label: "along (m)" },
      { label: "e_y (cm)", stroke: "#1f5fbf", width: 1.5, value: (u, v) => (v == null ? "—" : v.toFixed(1)) },
    ],
  };
  el._uplot = new window.uPlot(opts, [xs, ys], el);
  return el._uplot;
}

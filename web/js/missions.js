// Missions: the list, and upload with a validation preview before anything is stored
// (POST /api/missions/validate stores nothing; only "Save mission" calls POST /api/missions).

import { api, describeDetail } from "./api.js";
import { $, h, gate, toast, busy, confirmDialog } from "./ui.js";
import { drawPlanar, missionLayers, classLegend, legend, swatch, segmentLaw, CLASS_STYLE } from "./plot.js";

let preview = null; // last validation answer for the chosen file, or null

export function initMissions(ctx) {
  const fileInput = $("#mission-file");
  const nameInput = $("#mission-name");
  const saveBtn = $("#save-mission");

  fileInput.addEventListener("change", () => {
    const file = fileInput.files && fileInput.files[0];
    // fill the name from the file unless the operator typed one
    if (file && (!nameInput.value || nameInput.value === nameInput.dataset.auto)) {
      nameInput.value = file.name.replace(/\.[^.]+$/, "");
      nameInput.dataset.auto = nameInput.value;
    }
    validate(ctx);
  });
  saveBtn.addEventListener("click", () => busy(saveBtn, () => save(ctx)));
  $("#missions-refresh").addEventListener("click", (ev) => busy(ev.currentTarget, () => loadMissions(ctx)));
  window.addEventListener("resize", () => { if (preview) drawPreview(preview); });
  ctx.on("role", () => gateSave(ctx));
  ctx.on("missions", () => renderList(ctx));
  gateSave(ctx);
}

export async function loadMissions(ctx) {
  const list = await api.missions();
  ctx.missions = Array.isArray(list) ? list : (list && list.missions) || [];
  ctx.emit("missions", ctx.missions);
  return ctx.missions;
}

function gateSave(ctx) {
  let reason = "";
  if (!ctx.isOperator) reason = "Viewer role: only an operator can add missions.";
  else if (!fileChosen()) reason = "Choose a mission file first.";
  else if (!preview) reason = "Waiting for the validation preview.";
  else if (preview.errors && preview.errors.length) reason = "Fix the errors listed above, then choose the file again.";
  gate($("#save-mission"), $("#reason-save"), reason);
}

const fileChosen = () => Boolean($("#mission-file").files && $("#mission-file").files[0]);

async function validate(ctx) {
  preview = null;
  const file = $("#mission-file").files[0];
  const box = $("#preview");
  const errList = $("#preview-errors");
  errList.replaceChildren();
  $("#preview-summary").textContent = file ? "Checking the file…" : "";
  $("#preview-notes").replaceChildren();
  $("#preview-segments").replaceChildren();
  box.dataset.result = "pending";
  gateSave(ctx);
  if (!file) { box.hidden = true; return; }
  box.hidden = false;
  try {
    const res = await api.validateMission(file, $("#mission-name").value.trim());
    const errors = res.errors || [];
    if (res.valid === false && !errors.length) errors.push({ message: "the file was not accepted" });
    preview = { waypoints: res.waypoints || [], segments: res.segments || [], length_m: res.length_m,
      errors, notes: res.notes || [] };
  } catch (err) {
    // a 4xx: {"detail": {"message", "line", "field", "errors": [...]}} or {"detail": "..."}
    const d = err.detail && typeof err.detail === "object" && !Array.isArray(err.detail) ? err.detail : null;
    let errors;
    if (d && Array.isArray(d.errors) && d.errors.length) errors = d.errors;
    else if (d) errors = [{ line: d.line, field: d.field, message: d.message ?? describeDetail(d) }];
    else errors = [{ message: err.message }];
    preview = { waypoints: [], segments: [], length_m: null, errors, notes: [] };
  }
  renderPreview(preview);
  gateSave(ctx);
}

function renderPreview(p) {
  const box = $("#preview");
  const errList = $("#preview-errors");
  box.dataset.result = p.errors.length ? "invalid" : "valid";
  errList.replaceChildren(...p.errors.map((e) => h("li", { class: "error-item" },
    e.line != null ? h("strong", {}, `Line ${e.line}`) : null,
    e.line != null ? (e.field ? ` (${e.field}): ` : ": ") : e.field ? `${e.field}: ` : "",
    e.message || "invalid")));
  const n = p.segments.length;
  const counts = {};
  for (const s of p.segments) { const { law } = segmentLaw(s); counts[law] = (counts[law] || 0) + 1; }
  const parts = Object.entries(counts).map(([c, k]) => `${k} ${c.toUpperCase()}`);
  $("#preview-summary").textContent = p.errors.length
    ? `Not valid: ${p.errors.length} error${p.errors.length > 1 ? "s" : ""}. Nothing was stored.`
    : `Valid: ${p.waypoints.length} waypoints, ${n} segment${n === 1 ? "" : "s"}` +
      `${Number.isFinite(p.length_m) ? `, ${p.length_m.toFixed(1)} m` : ""}${parts.length ? ` (${parts.join(", ")})` : ""}. Not saved yet.`;
  $("#preview-notes").replaceChildren(...(p.notes || []).map((n) => h("li", {}, n)));
  $("#preview-segments").replaceChildren(...p.segments.map((s, i) => h("tr", {},
    h("td", {}, String(i + 1)), h("td", {}, Number.isFinite(s.length_m) ? s.length_m.toFixed(2) : "—"),
    classCell(s))));
  $("#preview-table").hidden = !p.segments.length;
  drawPreview(p);
}

/** The class cell: the same line sample as the map and the legend, then the class name in ink
 *  (the class colours are too light for small text on white). */
function classCell(seg) {
  const { law, fromFile } = segmentLaw(seg);
  const style = CLASS_STYLE[law] || CLASS_STYLE.other;
  return h("td", { "data-class": law, "data-from-file": fromFile ? "1" : null }, swatch(style, 28), " ",
    law === "other" ? "—" : law.toUpperCase(), fromFile ? h("span", { class: "muted" }, " · set in file") : null);
}

function drawPreview(p) {
  const { layers, markers } = missionLayers(p.waypoints, p.segments);
  drawPlanar($("#preview-map"), layers, markers, { emptyText: p.errors.length ? "no valid waypoints" : "no waypoints" });
  legend($("#preview-legend"), classLegend(p.segments));
}

async function save(ctx) {
  const file = $("#mission-file").files[0];
  if (!file || !preview || preview.errors.length) return;
  const mission = await api.uploadMission(file, $("#mission-name").value.trim());
  toast(`Mission "${mission.name ?? mission.id}" saved (${(mission.segments || []).length} segments).`, "ok");
  $("#mission-file").value = "";
  $("#mission-name").value = "";
  preview = null;
  $("#preview").hidden = true;
  gateSave(ctx);
  await loadMissions(ctx);
  ctx.emit("select-mission", mission.id);
}

function renderList(ctx) {
  const ul = $("#mission-list");
  if (!ctx.missions.length) {
    ul.replaceChildren(h("li", { class: "empty" }, "No missions yet: upload a waypoint file or record a route."));
    return;
  }
  ul.replaceChildren(...ctx.missions.map((m) => {
    const del = h("button", { type: "button", class: "btn danger small", "data-testid": `mission-delete-${m.id}` }, "Delete");
    if (!ctx.isOperator) { del.disabled = true; del.title = "Viewer role"; }
    del.addEventListener("click", async () => {
      const ok = await confirmDialog("Delete mission?", `"${m.name}" and its waypoints will be removed. Run history stays.`, "Delete");
      if (!ok) return;
      await busy(del, async () => {
        await api.deleteMission(m.id);
        toast(`Mission "${m.name}" deleted.`, "ok");
        await loadMissions(ctx);
      });
    });
    const use = h("button", { type: "button", class: "btn small", "data-testid": `mission-use-${m.id}` }, "Use");
    use.addEventListener("click", () => { ctx.emit("select-mission", m.id); location.hash = "#run"; });
    const segs = (m.segments || []).length;
    return h("li", { class: "mission-item", "data-mission-id": m.id },
      h("div", { class: "mission-text" },
        h("strong", {}, m.name || `mission ${m.id}`),
        h("span", { class: "muted" }, `${segs} segment${segs === 1 ? "" : "s"}${Number.isFinite(m.length_m) ? ` · ${m.length_m.toFixed(1)} m` : ""}`)),
      h("div", { class: "mission-actions" }, use, del));
  }));
}

// Simulation panel (only when status.mode == "sim"): inject the faults of SIM.md and put the
// simulated robot somewhere (POST /api/sim/faults, POST /api/sim/pose).

import { api } from "./api.js";
import { $, gate, toast, busy } from "./ui.js";
import { deg, rad } from "./geom.js";

export function initSim(ctx) {
  $("#sim-apply-faults").addEventListener("click", (ev) => busy(ev.currentTarget, async () => {
    const faults = {
      gnss: $("#fault-gnss").value, heading: $("#fault-heading").value,
      imu: $("#fault-imu").value, bridge: $("#fault-bridge").value,
    };
    await api.simFaults(faults);
    toast(`Faults applied: ${Object.entries(faults).map(([k, v]) => `${k} ${v}`).join(", ")}.`, "ok");
  }));
  $("#sim-clear-faults").addEventListener("click", (ev) => busy(ev.currentTarget, async () => {
    for (const id of ["#fault-gnss", "#fault-heading", "#fault-imu", "#fault-bridge"]) $(id).value = "ok";
    await api.simFaults({ gnss: "ok", heading: "ok", imu: "ok", bridge: "ok" });
    toast("All faults cleared.", "ok");
  }));
  $("#sim-pose-current").addEventListener("click", () => {
    const p = (ctx.status && ctx.status.pose) || {};
    if (Number.isFinite(p.x)) $("#sim-x").value = p.x.toFixed(2);
    if (Number.isFinite(p.y)) $("#sim-y").value = p.y.toFixed(2);
    if (Number.isFinite(p.psi)) $("#sim-psi").value = deg(p.psi).toFixed(1);
  });
  $("#sim-set-pose").addEventListener("click", (ev) => busy(ev.currentTarget, async () => {
    const x = Number($("#sim-x").value);
    const y = Number($("#sim-y").value);
    const psiDeg = Number($("#sim-psi").value);
    if (![x, y, psiDeg].every(Number.isFinite) || [$("#sim-x"), $("#sim-y"), $("#sim-psi")].some((el) => el.value === "")) {
      throw new Error("Pose needs numbers for x, y (m) and yaw (degrees).");
    }
    await api.simPose(x, y, rad(psiDeg));
    toast(`Simulated robot placed at x ${x} m, y ${y} m, yaw ${psiDeg}°.`, "ok");
  }));
  const render = () => {
    const sim = ctx.status && ctx.status.mode === "sim";
    $("#tab-sim").hidden = !sim;
    const why = !ctx.isOperator ? "Viewer role: only an operator changes the simulation." : !ctx.connected ? "No live connection." : "";
    for (const id of ["#sim-apply-faults", "#sim-clear-faults", "#sim-set-pose"]) gate($(id), $("#reason-sim"), why);
    if (ctx.status && !sim && location.hash === "#sim") location.hash = "#run";
  };
  ctx.on("status", render);
  ctx.on("connection", render);
  ctx.on("role", render);
  render();
}

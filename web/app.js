// rownav page entry: decide which screen to show (cannot reach the robot / log in / the app),
// wire the tabs, start the modules. No build step: the browser loads these ES modules as they are.

import { api } from "./js/api.js";
import { $, $$, createContext, toast } from "./js/ui.js";
import { startStatus } from "./js/status.js";
import { initMissions, loadMissions } from "./js/missions.js";
import { initControls } from "./js/controls.js";
import { initTeleop } from "./js/teleop.js";
import { initRecord } from "./js/record.js";
import { initRuns, loadRuns } from "./js/runs.js";
import { initCommissioning, loadCommissioning } from "./js/commissioning.js";
import { initSim } from "./js/sim.js";
import { initAccess } from "./js/access.js";

const TABS = ["run", "missions", "teleop", "runs", "commissioning", "sim"];
// panels without a tab button: Access opens from the footer, for operators only
const PANELS = [...TABS, "access"];
const UNREACHABLE_RETRY_MAX_MS = 15000;

const ctx = createContext();
let started = false;
let statusLink = null;
let unreachableTimer = null;
let unreachableDelay = 1000;

function show(screen) {
  $("#screen-unreachable").hidden = screen !== "unreachable";
  $("#screen-login").hidden = screen !== "login";
  $("#app").hidden = screen !== "app";
  document.body.dataset.screen = screen;
}

// ---------------------------------------------------------------- tabs (location.hash)

function currentTab() {
  const t = location.hash.replace(/^#/, "");
  if (t === "access" && !ctx.isOperator) return "run";
  return PANELS.includes(t) ? t : "run";
}

function showTab() {
  const tab = currentTab();
  for (const t of PANELS) {
    const panel = $(`#panel-${t}`);
    const btn = $(`#tab-${t}`) || $(`#${t}-open`);
    panel.hidden = t !== tab;
    if (btn.classList.contains("tab")) btn.setAttribute("aria-selected", String(t === tab));
    else btn.setAttribute("aria-current", t === tab ? "page" : "false");
    btn.classList.toggle("current", t === tab);
  }
  window.scrollTo(0, 0);
  // canvases drawn while hidden have no size: let modules redraw
  window.dispatchEvent(new Event("resize"));
}

// ---------------------------------------------------------------- boot and login

async function boot() {
  clearTimeout(unreachableTimer);
  let me;
  try {
    me = await api.me();
  } catch (err) {
    if (err.unauthorized) { showLogin(); return; }
    showUnreachable(err);
    return;
  }
  unreachableDelay = 1000;
  await enter(me && me.role ? me.role : "viewer");
}

function showUnreachable(err) {
  show("unreachable");
  $("#unreachable-detail").textContent = err && err.message ? err.message : "No answer.";
  const wait = unreachableDelay;
  unreachableDelay = Math.min(UNREACHABLE_RETRY_MAX_MS, unreachableDelay * 2);
  $("#unreachable-retry-text").textContent = `Trying again in ${Math.round(wait / 1000)} s.`;
  unreachableTimer = setTimeout(boot, wait);
}

function showLogin(message = "") {
  show("login");
  $("#login-error").textContent = message;
  $("#login-error").hidden = !message;
  setTimeout(() => $("#login-token").focus(), 0);
}

async function onLogin(ev) {
  ev.preventDefault();
  const token = $("#login-token").value.trim();
  const btn = $("#login-submit");
  if (!token) { showLogin("Enter the access token printed by the robot at first start."); return; }
  btn.disabled = true;
  try {
    const res = await api.login(token);
    $("#login-token").value = "";
    await enter(res && res.role ? res.role : "viewer");
  } catch (err) {
    if (err.status === 429) showLogin(`Too many failed attempts. Wait ${err.retryAfterS ?? "a minute"}${err.retryAfterS ? " s" : ""} and try again.`);
    else if (err.unreachable) showLogin("Cannot reach the robot. Check the Wi-Fi and try again.");
    else if (err.status === 401 || err.status === 403) showLogin("That token was not accepted.");
    else showLogin(err.message);
  } finally {
    btn.disabled = false;
  }
}

async function enter(role) {
  ctx.role = role;
  show("app");
  $("#whoami").textContent = role === "operator" ? "operator" : "viewer (watch only)";
  document.body.dataset.role = role;
  if (!started) {
    started = true;
    initMissions(ctx);
    initControls(ctx);
    initTeleop(ctx);
    initRecord(ctx);
    initRuns(ctx);
    initCommissioning(ctx);
    initSim(ctx);
    initAccess(ctx, { signedOut: leave });
    statusLink = startStatus(ctx);
  } else if (statusLink) {
    statusLink.reconnect();
  }
  ctx.emit("role", role);
  showTab();
  const loads = [loadMissions(ctx), loadCommissioning(ctx), loadRuns(ctx)];
  const results = await Promise.allSettled(loads);
  const failed = results.find((r) => r.status === "rejected");
  if (failed) {
    if (failed.reason && failed.reason.unauthorized) { showLogin("Your session ended: log in again."); return; }
    toast(failed.reason ? failed.reason.message : "Loading failed.", "error");
  }
}

async function onLogout() {
  try { await api.logout(); } catch { /* the cookie is gone either way */ }
  leave();
}

/** This browser's login has ended: start again from a clean page (the login screen). */
function leave() {
  ctx.role = null;
  if (statusLink) statusLink.stop();
  location.hash = "";
  location.reload();
}

// ---------------------------------------------------------------- wiring

$("#login-form").addEventListener("submit", onLogin);
$("#unreachable-retry").addEventListener("click", () => { unreachableDelay = 1000; boot(); });
$("#logout").addEventListener("click", onLogout);
window.addEventListener("hashchange", showTab);
for (const t of TABS) $(`#tab-${t}`).addEventListener("click", () => { location.hash = `#${t}`; });
$$("[data-goto]").forEach((el) => el.addEventListener("click", () => { location.hash = `#${el.dataset.goto}`; }));
ctx.on("unauthorized", () => showLogin("Your session ended: log in again."));

boot();

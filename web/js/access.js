// Access (operators only, opened from the footer): the browsers logged in with a token
// (GET/DELETE /api/auth/sessions) and the tokens themselves (GET/POST/DELETE /api/tokens).
// A phone lost or lent in the field is logged out from here without revoking the token the
// scripts use; a colleague gets a viewer token without curl. The plaintext of a new token exists
// only in the POST answer: it is shown once and dropped from the page when the panel is left.

import { api } from "./api.js";
import { $, h, busy, confirmDialog, fmtTime, toast } from "./ui.js";

let sessions = [];     // last GET /api/auth/sessions
let loadSeq = 0;       // a slow answer never overwrites a newer one

const shown = (ctx) => ctx.isOperator && location.hash === "#access" && !$("#app").hidden;

/** `signedOut()` takes the page back to the login screen (this browser's login just ended). */
export function initAccess(ctx, { signedOut }) {
  ctx.on("role", (role) => {
    $("#access-open").hidden = role !== "operator";
    if (role !== "operator") { clearLists(); hideNewToken(); }
    else if (shown(ctx)) refresh(ctx, signedOut);
  });
  $("#access-open").addEventListener("click", () => { location.hash = "#access"; });
  window.addEventListener("hashchange", () => {
    if (shown(ctx)) refresh(ctx, signedOut);
    else hideNewToken(); // the plaintext does not linger on a phone that is put down
  });
  const reload = (ev) => busy(ev.currentTarget, () => refresh(ctx, signedOut));
  $("#sessions-refresh").addEventListener("click", reload);
  $("#tokens-refresh").addEventListener("click", reload);
  $("#token-form").addEventListener("submit", (ev) => {
    ev.preventDefault();
    act(ctx, signedOut, $("#token-create"), $("#tokens-msg"), "Creating the token", () => createToken());
  });
  $("#token-copy").addEventListener("click", copyToken);
  $("#token-done").addEventListener("click", hideNewToken);
}

// ---------------------------------------------------------------- loading

/** Reload both lists; a failure is shown in its card (and a 401 returns to the login screen). */
async function refresh(ctx, signedOut) {
  const seq = ++loadSeq;
  const [s, t] = await Promise.allSettled([api.sessions(), api.tokens()]);
  if (seq !== loadSeq) return;
  if ([s, t].some((r) => r.status === "rejected" && r.reason && r.reason.unauthorized)) {
    ctx.emit("unauthorized");
    return;
  }
  if (s.status === "fulfilled") {
    sessions = Array.isArray(s.value) ? s.value : [];
    renderSessions(ctx, signedOut);
  } else {
    note($("#sessions-msg"), `Could not load the logged-in browsers: ${s.reason.message}`, "load");
  }
  if (t.status === "fulfilled") renderTokens(ctx, signedOut, Array.isArray(t.value) ? t.value : []);
  else note($("#tokens-msg"), `Could not load the tokens: ${t.reason.message}`, "load");
}

function clearLists() {
  sessions = [];
  $("#session-list").replaceChildren();
  $("#token-list").replaceChildren();
  note($("#sessions-msg"), "");
  note($("#tokens-msg"), "");
}

/** The card's alert line: the message, or hidden when empty. An action's message stays until
 *  the next action; a load failure ("load") goes with the next load that works. */
function note(el, text, kind = "action") {
  el.textContent = text || "";
  el.hidden = !text;
  el.dataset.kind = kind;
}

function clearLoadError(el) {
  if (el.dataset.kind === "load") note(el, "");
}

/** Run one action from a button: its error goes to the card's alert line and the toast, a 401
 *  back to the login screen; both lists are reloaded afterwards, whether it worked or not.
 *  `fn` resolves to "left" when this browser's own login ended (nothing left to reload). */
async function act(ctx, signedOut, button, msgEl, what, fn) {
  note(msgEl, "");
  let outcome;
  await busy(button, async () => {
    try {
      outcome = await fn();
    } catch (err) {
      if (err && err.unauthorized) { outcome = "unauthorized"; ctx.emit("unauthorized"); return; }
      const text = explain(err, what);
      note(msgEl, text);
      throw new Error(text); // busy() shows it as the error toast too
    }
  });
  if (outcome === "unauthorized") return;
  if (outcome === "left") { signedOut(); return; }
  await refresh(ctx, signedOut);
}

function explain(err, what) {
  const msg = err && err.message ? err.message : String(err);
  if (err && err.status === 409) return `${what} was refused by the robot: ${msg}.`;
  if (err && err.status === 404) return `${what}: ${msg} (already gone; the list is reloaded).`;
  return `${what} failed: ${msg}`;
}

/** One list row of either card: the name with its role and (when it is this browser's) a
 *  "this …" tag, muted detail lines, and the row's one action button. */
function accessRow(attrs, name, role, current, lines, button) {
  return h("li", { class: "access-item", ...attrs, "data-current": current ? "1" : null },
    h("div", { class: "access-text" },
      h("strong", {}, name,
        h("span", { class: "tag", "data-role": role }, role),
        current ? h("span", { class: "tag", "data-testid": current[0] }, current[1]) : null),
      ...lines.map((line) => h("span", { class: "muted" }, line))),
    h("div", { class: "access-actions" }, button));
}

// ---------------------------------------------------------------- logged-in browsers

function renderSessions(ctx, signedOut) {
  const ul = $("#session-list");
  clearLoadError($("#sessions-msg"));
  if (!sessions.length) {
    ul.replaceChildren(h("li", { class: "empty" }, "No browser is logged in."));
    return;
  }
  ul.replaceChildren(...sessions.map((s) => {
    const end = h("button", { type: "button", class: "btn danger small", "data-testid": `session-end-${s.id}` }, "Log out");
    end.addEventListener("click", () => endSession(ctx, signedOut, s, end));
    return accessRow({ "data-session-id": s.id, "data-testid": `session-${s.id}` },
      tokenName(s.label, s.token_id), s.role, s.current ? ["this-browser", "this browser"] : null,
      [`${shortAgent(s.user_agent)} · ${s.client || "unknown address"}`,
        `logged in ${fmtTime(s.created_at)} · last used ${fmtTime(s.last_used || s.created_at)}`], end);
  }));
}

async function endSession(ctx, signedOut, s, button) {
  const ok = s.current
    ? await confirmDialog("Log out this browser?", "This page goes back to the login screen.", "Log out")
    : await confirmDialog("Log out that browser?",
      `${shortAgent(s.user_agent)} at ${s.client || "an unknown address"}, logged in with "${tokenName(s.label, s.token_id)}". ` +
      "Its next request is refused; the token stays valid.", "Log out");
  if (!ok) return;
  await act(ctx, signedOut, button, $("#sessions-msg"), "Logging out that browser", async () => {
    await api.endSession(s.id);
    if (s.current) return "left";
    toast(`Logged out ${shortAgent(s.user_agent)} at ${s.client || "unknown address"}.`, "ok");
    return "done";
  });
}

// ---------------------------------------------------------------- tokens

function renderTokens(ctx, signedOut, tokens) {
  const ul = $("#token-list");
  clearLoadError($("#tokens-msg"));
  if (!tokens.length) {
    ul.replaceChildren(h("li", { class: "empty" }, "No tokens."));
    return;
  }
  ul.replaceChildren(...tokens.map((t) => {
    const revoke = h("button", { type: "button", class: "btn danger small", "data-testid": `token-revoke-${t.id}` }, "Revoke");
    revoke.addEventListener("click", () => revokeToken(ctx, signedOut, t, revoke));
    return accessRow({ "data-token-id": t.id, "data-testid": `token-${t.id}` },
      tokenName(t.label, t.id), t.role, t.current ? ["this-token", "this token"] : null,
      [`created ${fmtTime(t.created_at)} · last used ${t.last_used ? fmtTime(t.last_used) : "never"}`], revoke);
  }));
}

async function revokeToken(ctx, signedOut, t, button) {
  const n = sessions.filter((s) => s.token_id === t.id).length;
  const logins = n ? ` and ${n} browser login${n === 1 ? "" : "s"} made with it end${n === 1 ? "s" : ""}` : "";
  const mine = t.current ? " This browser is logged in with it: this page goes back to the login screen." : "";
  const ok = await confirmDialog("Revoke token?",
    `"${tokenName(t.label, t.id)}" (${t.role}) stops working at once${logins}.${mine}`, "Revoke");
  if (!ok) return;
  await act(ctx, signedOut, button, $("#tokens-msg"), `Revoking "${tokenName(t.label, t.id)}"`, async () => {
    await api.revokeToken(t.id);
    if (t.current) return "left";
    toast(`Token "${tokenName(t.label, t.id)}" revoked.`, "ok");
    return "done";
  });
}

async function createToken() {
  const role = $("#token-role").value === "operator" ? "operator" : "viewer";
  const label = $("#token-label").value.trim();
  const made = await api.createToken(role, label);
  $("#token-label").value = "";
  $("#token-role").value = "viewer";
  $("#token-new-title").textContent = `New ${made.role} token "${tokenName(made.label, made.id)}"`;
  const field = $("#token-new-value");
  field.value = made.token;
  $("#token-new").hidden = false;
  field.focus();
  field.select();
  toast(`Token "${tokenName(made.label, made.id)}" created: copy it now.`, "ok");
  return "done";
}

async function copyToken() {
  const field = $("#token-new-value");
  let copied = false;
  // the Clipboard API exists only in a secure context; the robot is usually served over plain HTTP
  if (navigator.clipboard && window.isSecureContext) {
    try { await navigator.clipboard.writeText(field.value); copied = true; } catch { copied = false; }
  }
  if (!copied) {
    field.focus();
    field.select();
    try { copied = document.execCommand("copy"); } catch { copied = false; }
  }
  if (copied) toast("Token copied.", "ok");
  else toast("This browser would not copy: the token is selected, copy it by hand.", "error");
}

function hideNewToken() {
  $("#token-new-value").value = "";
  $("#token-new").hidden = true;
}

// ---------------------------------------------------------------- text

const tokenName = (label, id) => (label && label.trim() ? label : `token ${id} (no label)`);

const BROWSERS = [
  [/EdgA?\/|EdgiOS\//, "Edge"], [/OPR\/|Opera/, "Opera"], [/SamsungBrowser\//, "Samsung Internet"],
  [/Firefox\/|FxiOS\//, "Firefox"], [/HeadlessChrome\//, "Headless Chrome"], [/Chrome\/|CriOS\//, "Chrome"],
  [/Version\/.*Safari\//, "Safari"],
];
const SYSTEMS = [
  [/Android/, "Android"], [/iPhone|iPad|iPod/, "iOS"], [/CrOS/, "ChromeOS"], [/Windows/, "Windows"],
  [/Macintosh|Mac OS X/, "macOS"], [/Linux/, "Linux"],
];
const AGENT_CHARS = 40;

/** "Chrome on Android" from a user-agent string; anything else (curl, scripts) truncated. */
export function shortAgent(ua) {
  if (!ua) return "unknown browser";
  const browser = BROWSERS.find(([re]) => re.test(ua));
  const system = SYSTEMS.find(([re]) => re.test(ua));
  if (browser) return system ? `${browser[1]} on ${system[1]}` : browser[1];
  return ua.length > AGENT_CHARS ? `${ua.slice(0, AGENT_CHARS - 1)}…` : ua;
}

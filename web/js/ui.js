// Small DOM helpers shared by the page's modules: lookup, element building, the app bus,
// "disabled with a reason", the confirmation dialog and the toast line.

export const $ = (sel, root = document) => root.querySelector(sel);
export const $$ = (sel, root = document) => Array.from(root.querySelectorAll(sel));

/** h("li", {class: "x", "data-id": 3}, "text", child) — attributes, then children. */
export function h(tag, attrs = {}, ...children) {
  const node = document.createElement(tag);
  for (const [k, v] of Object.entries(attrs || {})) {
    if (v == null || v === false) continue;
    if (k === "class") node.className = v;
    else if (k.startsWith("on") && typeof v === "function") node.addEventListener(k.slice(2), v);
    else node.setAttribute(k, v === true ? "" : String(v));
  }
  for (const c of children.flat()) {
    if (c == null || c === false) continue;
    node.append(c instanceof Node ? c : document.createTextNode(String(c)));
  }
  return node;
}

/** The page's shared context: who is logged in, the latest status, and a tiny event bus. */
export function createContext() {
  const handlers = new Map();
  return {
    role: null,          // "operator" | "viewer"
    status: null,        // latest status object (CONTRACT.md Sec. 2)
    connected: false,    // status websocket is live and fresh
    commissioning: {},   // check name -> {passed, readings, at}
    missions: [],
    on(evt, fn) {
      if (!handlers.has(evt)) handlers.set(evt, new Set());
      handlers.get(evt).add(fn);
      return () => handlers.get(evt).delete(fn);
    },
    emit(evt, data) {
      for (const fn of handlers.get(evt) || []) {
        try { fn(data); } catch (err) { console.error(`handler for ${evt} failed`, err); }
      }
    },
    get isOperator() { return this.role === "operator"; },
  };
}

/** Enable a button, or disable it and say why in its reason line (no hover-only tooltips:
 *  on a phone the reason must be visible text). `reason` null/"" enables. */
export function gate(button, reasonEl, reason) {
  button.dataset.gated = reason ? "1" : "";
  if (button.getAttribute("aria-busy") !== "true") button.disabled = Boolean(reason);
  if (reason) button.setAttribute("aria-describedby", reasonEl ? reasonEl.id : "");
  else button.removeAttribute("aria-describedby");
  if (reasonEl) {
    reasonEl.textContent = reason || "";
    reasonEl.hidden = !reason;
  }
}

/** In-page confirmation (a <dialog>, large buttons, testable ids) -> Promise<boolean>. */
export function confirmDialog(title, message, okLabel = "Yes") {
  const dlg = $("#confirm-dialog");
  $("#confirm-title").textContent = title;
  $("#confirm-message").textContent = message;
  $("#confirm-ok").textContent = okLabel;
  return new Promise((resolve) => {
    const done = (answer) => {
      dlg.removeEventListener("close", onClose);
      if (dlg.open) dlg.close();
      resolve(answer);
    };
    const onClose = () => done(dlg.returnValue === "ok");
    dlg.addEventListener("close", onClose);
    dlg.returnValue = "";
    if (typeof dlg.showModal === "function") dlg.showModal();
    else resolve(window.confirm(`${title}\n\n${message}`));
  });
}

let toastTimer = null;
/** One line of feedback at the bottom of the screen; kind "ok" | "error" | "info". */
export function toast(message, kind = "info") {
  const box = $("#toast");
  box.textContent = message;
  box.dataset.kind = kind;
  box.hidden = false;
  clearTimeout(toastTimer);
  toastTimer = setTimeout(() => { box.hidden = true; }, kind === "error" ? 8000 : 4000);
}

/** Run an async action from a button: disable it meanwhile, report errors as a toast. */
export async function busy(button, fn) {
  const was = button.disabled;
  if (button.getAttribute("aria-busy") === "true") return undefined; // no double submit
  button.disabled = true;
  button.setAttribute("aria-busy", "true");
  try {
    return await fn();
  } catch (err) {
    toast(err && err.message ? err.message : String(err), "error");
    return undefined;
  } finally {
    button.removeAttribute("aria-busy");
    // a gate() during the action knows better than the state before it
    button.disabled = "gated" in button.dataset ? button.dataset.gated === "1" : was;
  }
}

/** Local time as "YYYY-MM-DD HH:MM" (24 h, the same on every phone, unlike toLocaleString). */
export function fmtTime(iso) {
  if (!iso) return "—";
  const d = typeof iso === "number" ? new Date(iso * 1000) : new Date(iso);
  if (Number.isNaN(d.getTime())) return String(iso);
  const p = (n) => String(n).padStart(2, "0");
  return `${d.getFullYear()}-${p(d.getMonth() + 1)}-${p(d.getDate())} ${p(d.getHours())}:${p(d.getMinutes())}`;
}

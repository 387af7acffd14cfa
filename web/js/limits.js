// Every number the page itself decides, in one block (no DOM, importable in Node).
//
// The server does not publish its configuration: GET /api/status and WS /api/ws/status carry no
// config section (app/runtime/snapshot.py, app/api/status.py; the static extras are only
// `sim_rate` and `viewer_port`), so the values that mirror nav/config.py are copied here with the
// field they follow; keep them equal to its defaults (tests/web/test_web_limits.py checks that).
// The few config values the server does send are read where they arrive, with these as fallback:
//   status.viewer_port               -> the 3-D view link          (fallback VIEWER_PORT_DEFAULT)
//   status.sim_rate                  -> teleop send period, sim clock
//   teleop lease {"timeout_s", ...}  -> teleop send period         (fallback KEYBOARD_TIMEOUT_S)

export const LIMITS = Object.freeze({
  // ---- teleop (web/js/teleop.js); the robot's own limits are the bridge clamps,
  //      safety.bridge.v_clamp_mps / w_clamp_radps (2.0 m/s, 1.5 rad/s): the page stays below them
  TELEOP_SPEED_MIN_MPS: 0.1,       // speed slider range and step (page-only choice)
  TELEOP_SPEED_MAX_MPS: 1.0,
  TELEOP_SPEED_STEP_MPS: 0.1,
  TELEOP_SPEED_DEFAULT_MPS: 0.5,
  TELEOP_W_PER_V: 1.0,             // turn-rate limit = this * speed limit (rad/s per m/s) ...
  TELEOP_W_MIN_RADPS: 0.3,         // ... but at least this, so slow driving can still turn
  TELEOP_DEADZONE: 0.12,           // fraction of the pad radius that means "nothing"
  KEYBOARD_TIMEOUT_S: 0.5,         // = safety.mux.keyboard_timeout_s (the lease message sends the live value)
  TELEOP_SENDS_PER_TIMEOUT: 5,     // send this many commands per keyboard timeout (10 Hz at 0.5 s)
  TELEOP_SEND_PERIOD_MAX_MS: 100,  // ... and at least 10 Hz (CONTRACT.md: >= 5 Hz)
  TELEOP_SEND_PERIOD_MIN_MS: 10,   // floor when the simulation runs faster than real time
  TELEOP_IDLE_CLOSE_MS: 5000,      // give the teleop lease back this long after the last release

  // ---- commissioning acceptance limits (web/js/commissioning.js); stored with each result
  YAW_MIN_TURN_DEG: 20,            // a hand turn must show at least this much, with the right sign
  FORWARD_MIN_M: 2.0,              // drive at least this far for a usable course over ground
  HEADING_TOL_DEG: 10,             // = localization.heading_check.max_disagreement_deg
  DATUM_WATCH_S: 30,               // watch the datum this long
  LINE_MIN_M: 2.0,                 // e_y test line at least this long
  EY_MIN_M: 0.10,                  // the robot must stand clearly off the line for the sign test
  SIM_OFFSET_M: 0.5,               // simulation helpers: how far left/right to place the robot,
  SIM_FORWARD_M: 3.0,              // how far to move it forward,
  SIM_TURN_DEG: 90,                // how far to turn it left

  // ---- status bar and link (web/js/status.js, web/js/controls.js)
  EY_WARN_M: 0.20,                 // = evaluation.envelope_m: |e_y| beyond it is marked
  STALE_MS: 2000,                  // no status push this long: the link counts as lost
  BACKOFF_MIN_MS: 500,             // status reconnect backoff
  BACKOFF_MAX_MS: 10000,
  MAP_REDRAW_MS: 250,              // live map at 4 Hz
  VIEWER_PORT_DEFAULT: 8080,       // = server.viewer_port, when the status does not say
});

/** Teleop send period (ms) from the live keyboard timeout (s) and the simulation rate. */
export function teleopPeriodMs(timeoutS, simRate) {
  const t = Number.isFinite(timeoutS) && timeoutS > 0 ? timeoutS : LIMITS.KEYBOARD_TIMEOUT_S;
  const rate = Math.max(1, Number(simRate) || 1);
  const wall = Math.min(LIMITS.TELEOP_SEND_PERIOD_MAX_MS, (t * 1000) / LIMITS.TELEOP_SENDS_PER_TIMEOUT);
  return Math.max(LIMITS.TELEOP_SEND_PERIOD_MIN_MS, wall / rate);
}

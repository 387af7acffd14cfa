// Pure geometry for the page (no DOM): angle wrap, the paper's signed cross-track error for the
// commissioning test line, and a local east/north approximation used only for drawing.
// The robot's own navigation never uses these: the server projects with pyproj (eq. projection).

const TWO_PI = 2 * Math.PI;
const EARTH_RADIUS_M = 6371008.8; // mean Earth radius; drawing-only approximation

/** Wrap to [-pi, pi), as nav/geo.py wrap(). */
export function wrapRad(a) {
  let w = ((a + Math.PI) % TWO_PI + TWO_PI) % TWO_PI - Math.PI;
  if (w >= Math.PI) w = -Math.PI;
  return w;
}

export const deg = (rad) => (rad * 180) / Math.PI;
export const rad = (d) => (d * Math.PI) / 180;

/** Eq. (cte): signed cross-track error of p against the directed line p0 -> p1, positive on the
 *  left of travel. Points are [x, y] in the ENU map frame (x east, y north). */
export function crossTrack(p0, p1, p) {
  const dx = p1[0] - p0[0];
  const dy = p1[1] - p0[1];
  const L = Math.hypot(dx, dy);
  if (!(L > 0)) return NaN;
  const s = ((p[0] - p0[0]) * dx + (p[1] - p0[1]) * dy) / (L * L);
  const xh = p0[0] + s * dx;
  const yh = p0[1] + s * dy;
  return (dx * (p[1] - yh) - dy * (p[0] - xh)) / L;
}

/** Circular mean of angles in radians (NaN for an empty list). */
export function circularMean(angles) {
  if (!angles.length) return NaN;
  let s = 0;
  let c = 0;
  for (const a of angles) { s += Math.sin(a); c += Math.cos(a); }
  return Math.atan2(s, c);
}

/** Course over ground of the displacement p0 -> p1 as ENU yaw (0 east, counter-clockwise). */
export function courseYaw(p0, p1) {
  return Math.atan2(p1[1] - p0[1], p1[0] - p0[0]);
}

/** Local east/north metres of (lat, lon) about (lat0, lon0): equirectangular, for drawing only. */
export function localEN(lat0, lon0, lat, lon) {
  const east = rad(lon - lon0) * Math.cos(rad(lat0)) * EARTH_RADIUS_M;
  const north = rad(lat - lat0) * EARTH_RADIUS_M;
  return [east, north];
}

/** GGA fix quality as words (NMEA 0183 GGA field 6). */
export function fixQualityName(q) {
  const names = { 0: "no fix", 1: "GPS", 2: "DGPS", 3: "PPS", 4: "RTK fixed", 5: "RTK float", 6: "dead reckoning", 7: "manual", 8: "simulation" };
  if (q == null) return "—";
  return names[q] ?? `quality ${q}`;
}

export const RTK_FIXED = 4;

"""A run's trace for the page's plots: e_y along the route, the trajectory over the path.

Positions in the run log are in the ENU frame of the session datum of the process that recorded
them (eq. projection; a restart sets a new datum at its first fix). The trace puts every sample
and the path into the run's *first* datum frame: provenance ``datum`` for the start, and one
``resumes`` entry (``t``, ``datum``) per restart; samples from ``t`` on are converted with pyproj
(TM of that datum -> geographic -> TM of the first). At most :data:`MAX_POINTS` samples are
returned (evenly thinned, the last kept).
"""

from __future__ import annotations

import math

import numpy as np
from pyproj import Transformer

from nav.geo import GeoPoint, Projection

MAX_POINTS = 5000


def _tm(d: dict) -> str:
    return (f"+proj=tmerc +lat_0={float(d['lat'])!r} +lon_0={float(d['lon'])!r} +k_0=1 "
            "+x_0=0 +y_0=0 +ellps=WGS84 +units=m +no_defs")


def _num(v) -> float:
    return math.nan if v is None else float(v)


def _list(arr: np.ndarray) -> list:
    return [None if not math.isfinite(v) else float(v) for v in arr]


def run_trace(rows: list[dict], waypoints: list[tuple[float, float]], provenance: dict) -> dict:
    if len(rows) > MAX_POINTS:
        idx = np.unique(np.r_[np.linspace(0, len(rows) - 1, MAX_POINTS).astype(int), len(rows) - 1])
        rows = [rows[i] for i in idx]
    n = len(rows)
    t = np.fromiter((_num(r.get("t")) for r in rows), float, n)
    x = np.fromiter((_num(r.get("x")) for r in rows), float, n)
    y = np.fromiter((_num(r.get("y")) for r in rows), float, n)
    sessions = [(0.0, provenance.get("datum"))]
    for r in provenance.get("resumes") or []:
        if isinstance(r, dict) and r.get("datum"):
            sessions.append((float(r.get("t") or 0.0), r["datum"]))
    first = next((d for _t, d in sessions if d), None)
    if first is not None:
        for k, (t_from, d) in enumerate(sessions):
            if not d or d == first:
                continue
            t_to = sessions[k + 1][0] if k + 1 < len(sessions) else math.inf
            sel = (t >= t_from) & (t < t_to) & np.isfinite(x) & np.isfinite(y)
            if sel.any():
                tf = Transformer.from_crs(_tm(d), _tm(first), always_xy=True)
                x2, y2 = tf.transform(x[sel], y[sel])
                x[sel], y[sel] = x2, y2
    path: list[list[float]] = []
    if waypoints:
        origin = first or {"lat": waypoints[0][0], "lon": waypoints[0][1], "h": 0.0}
        proj = Projection(GeoPoint(float(origin["lat"]), float(origin["lon"]), float(origin.get("h") or 0.0)))
        pts = list(waypoints)
        wz = provenance.get("waypoint_zero")
        if isinstance(wz, (list, tuple)) and len(wz) == 2:
            pts = [(float(wz[0]), float(wz[1]))] + pts
        path = [list(proj.to_enu(lat, lon)) for lat, lon in pts]
    return {
        "t": _list(t),
        "along": _list(np.fromiter((_num(r.get("along")) for r in rows), float, n)),
        "e_y": _list(np.fromiter((_num(r.get("e_y")) for r in rows), float, n)),
        "x": _list(x),
        "y": _list(y),
        "segment": [int(r.get("segment") or 0) for r in rows],
        "path": path,
    }

"""Mission export: the waypoint CSV (CONTRACT.md Sec. 2) and GeoJSON; both re-import exactly.

Floats are written with ``repr`` (the shortest text that reads back to the same double), so an
export/import round trip reproduces every coordinate bit for bit. ``speed``/``controller``
columns appear only when some waypoint has them.
"""

from __future__ import annotations

import csv
import io
from typing import Sequence

from app.importers.common import Waypoint


def _opt(value: object) -> str:
    if value is None:
        return ""
    return repr(value) if isinstance(value, float) else str(value)


def to_csv(waypoints: Sequence[Waypoint]) -> str:
    has_speed = any(w.speed_mps is not None for w in waypoints)
    has_ctrl = any(w.controller is not None for w in waypoints)
    header = ["latitude", "longitude"] + (["speed"] if has_speed else []) + (["controller"] if has_ctrl else [])
    buf = io.StringIO()
    writer = csv.writer(buf, lineterminator="\n")
    writer.writerow(header)
    for w in waypoints:
        row = [repr(float(w.lat_deg)), repr(float(w.lon_deg))]
        if has_speed:
            row.append(_opt(w.speed_mps))
        if has_ctrl:
            row.append(_opt(w.controller))
        writer.writerow(row)
    return buf.getvalue()


def to_geojson(name: str, waypoints: Sequence[Waypoint]) -> dict:
    """A FeatureCollection with one LineString (a Point for a one-waypoint mission)."""
    coords = [[float(w.lon_deg), float(w.lat_deg)] for w in waypoints]
    props: dict = {"name": name}
    if len(coords) == 1:
        geometry = {"type": "Point", "coordinates": coords[0]}
        w = waypoints[0]
        if w.speed_mps is not None:
            props["speed"] = w.speed_mps
        if w.controller is not None:
            props["controller"] = w.controller
    else:
        geometry = {"type": "LineString", "coordinates": coords}
        if any(w.speed_mps is not None for w in waypoints):
            props["speeds"] = [w.speed_mps for w in waypoints]
        if any(w.controller is not None for w in waypoints):
            props["controllers"] = [w.controller for w in waypoints]
    return {"type": "FeatureCollection", "name": name,
            "features": [{"type": "Feature", "properties": props, "geometry": geometry}]}

"""GeoJSON routes (RFC 7946): positions are ``[longitude, latitude(, altitude)]``.

Accepted: a FeatureCollection (features in order), one Feature, or a bare geometry. Point,
MultiPoint and LineString geometries contribute their positions in order; several features are
concatenated in document order (as togeojson writes a multi-placemark KML). Any other geometry
(Polygon: an area, not a path) is an error naming the feature index.

Per-waypoint options: a Point feature's ``properties.speed`` / ``properties.controller``; a
LineString/MultiPoint feature's ``properties.speeds`` / ``properties.controllers`` lists, one
entry per position (what :mod:`app.importers.export` writes, so export/import round-trips).
"""

from __future__ import annotations

from typing import Any

from app.importers.common import ImportLimits, ParsedMission, RawPoint, check_size, load_json, validate_points
from app.importers.errors import MissionFormatError

GEOMETRIES = ("Point", "MultiPoint", "LineString", "MultiLineString", "Polygon", "MultiPolygon", "GeometryCollection")
ROUTE_GEOMETRIES = ("Point", "MultiPoint", "LineString")


def looks_like_geojson(doc: object) -> bool:
    return isinstance(doc, dict) and doc.get("type") in ("FeatureCollection", "Feature", *GEOMETRIES)


def parse_geojson(data: bytes, limits: ImportLimits) -> ParsedMission:
    check_size(data, limits)
    return geojson_from_doc(load_json(data), limits)


def _features(doc: Any) -> list[tuple[str, Any]]:
    if not looks_like_geojson(doc):
        raise MissionFormatError("not GeoJSON: expected a FeatureCollection, a Feature or a geometry", field="type")
    kind = doc["type"]
    if kind == "FeatureCollection":
        feats = doc.get("features")
        if not isinstance(feats, list):
            raise MissionFormatError("expected a list", field="features")
        return [(f"features[{i}]", f) for i, f in enumerate(feats)]
    if kind == "Feature":
        return [("feature", doc)]
    return [("", {"type": "Feature", "geometry": doc, "properties": None})]  # bare geometry: paths from its root


def _position(pos: Any, path: str, speed: Any, controller: Any, props_path: str) -> RawPoint:
    if not isinstance(pos, list) or len(pos) < 2:
        raise MissionFormatError("expected a position [longitude, latitude]", field=path)
    return RawPoint(lon=pos[0], lat=pos[1], speed=speed, controller=controller,
                    lat_field=f"{path}[1]", lon_field=f"{path}[0]",
                    speed_field=props_path.format("speed"), controller_field=props_path.format("controller"))


def _list_prop(props: dict, key: str, n: int, path: str) -> list | None:
    value = props.get(key)
    if value is None:
        return None
    if not isinstance(value, list) or len(value) != n:
        raise MissionFormatError(f"expected a list of {n} entries, one per position", field=f"{path}.properties.{key}")
    return value


def geojson_from_doc(doc: Any, limits: ImportLimits) -> ParsedMission:
    raw: list[RawPoint] = []
    for path, feat in _features(doc):
        if not isinstance(feat, dict) or feat.get("type") != "Feature":
            raise MissionFormatError("expected a Feature", field=path)
        geom = feat.get("geometry")
        props = feat.get("properties") if isinstance(feat.get("properties"), dict) else {}
        gpath = f"{path}.geometry" if path else ""
        if not isinstance(geom, dict):
            raise MissionFormatError("feature without a geometry", field=gpath)
        gtype = geom.get("type")
        coords = geom.get("coordinates")
        cpath = f"{gpath}.coordinates" if gpath else "coordinates"
        if gtype not in ROUTE_GEOMETRIES:
            raise MissionFormatError(f"{str(gtype)[:40]} is not a route; use LineString, MultiPoint or Point features",
                                     field=gpath or "type")
        if gtype == "Point":
            raw.append(_position(coords, cpath, props.get("speed"), props.get("controller"), path + ".properties.{}"))
            continue
        if not isinstance(coords, list):
            raise MissionFormatError("expected a list of positions", field=cpath)
        speeds = _list_prop(props, "speeds", len(coords), path)
        controllers = _list_prop(props, "controllers", len(coords), path)
        raw.extend(
            _position(pos, f"{cpath}[{j}]", speeds[j] if speeds else None, controllers[j] if controllers else None,
                      f"{path}.properties.{{}}s[{j}]")
            for j, pos in enumerate(coords))
    if not raw:
        raise MissionFormatError("no waypoints: the document has no Point, MultiPoint or LineString positions")
    name = doc.get("name") if isinstance(doc.get("name"), str) else None
    if name is None and isinstance(doc.get("features"), list) and doc["features"]:
        first = doc["features"][0]
        props = first.get("properties") if isinstance(first, dict) else None
        if isinstance(props, dict) and isinstance(props.get("name"), str):
            name = props["name"]
    return ParsedMission("geojson", validate_points(raw, limits), name=name)

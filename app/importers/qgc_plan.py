"""QGroundControl ``.plan`` files (JSON, ``"fileType": "Plan"``).

``mission.items`` in order: a ``SimpleItem`` with command NAV_WAYPOINT (16) is a waypoint at
``params[4]`` (latitude) and ``params[5]`` (longitude); other simple items (takeoff, speed
changes, RTL, loiter) are ignored with a note. A ``ComplexItem`` (survey, corridor scan,
structure scan) describes transects QGroundControl computes itself; rownav cannot expand them
faithfully, so the item is an error naming it (export it as waypoints from QGroundControl).
``plannedHomePosition`` and geofences are not waypoints.
"""

from __future__ import annotations

from app.importers.common import ImportLimits, ParsedMission, RawPoint, check_size, load_json, validate_points
from app.importers.errors import MissionFormatError
from app.importers.mavlink import GLOBAL_FRAMES, NAV_WAYPOINT, command_name


def looks_like_plan(doc: object) -> bool:
    return isinstance(doc, dict) and doc.get("fileType") == "Plan"


def _int_field(item: dict, key: str, path: str) -> int:
    value = item.get(key)
    if isinstance(value, bool) or not isinstance(value, int):
        raise MissionFormatError(f"expected an integer {key}, got {value!r}"[:120], field=f"{path}.{key}")
    return value


def parse_plan(data: bytes, limits: ImportLimits) -> ParsedMission:
    check_size(data, limits)
    return plan_from_doc(load_json(data), limits)


def plan_from_doc(doc: object, limits: ImportLimits) -> ParsedMission:
    if not looks_like_plan(doc):
        raise MissionFormatError("not a QGroundControl plan (\"fileType\": \"Plan\" missing)", field="fileType")
    mission = doc.get("mission")  # type: ignore[union-attr]
    if not isinstance(mission, dict) or not isinstance(mission.get("items"), list):
        raise MissionFormatError("expected a list of mission items", field="mission.items")
    raw: list[RawPoint] = []
    notes: list[str] = []
    for i, item in enumerate(mission["items"]):
        path = f"mission.items[{i}]"
        if not isinstance(item, dict):
            raise MissionFormatError("expected an object", field=path)
        kind = item.get("type")
        if kind == "ComplexItem":
            what = item.get("complexItemType", "complex item")
            raise MissionFormatError(
                f"ComplexItem {what!r} (generated transects) is not supported; "
                "export the mission as plain waypoints from QGroundControl", field=path)
        if kind != "SimpleItem":
            raise MissionFormatError(f"unknown item type {kind!r}"[:120], field=f"{path}.type")
        cmd = _int_field(item, "command", path)
        if cmd != NAV_WAYPOINT:
            notes.append(f"{path}: {command_name(cmd)} ignored (only NAV_WAYPOINT items are waypoints)")
            continue
        frame = _int_field(item, "frame", path)
        if frame not in GLOBAL_FRAMES:
            raise MissionFormatError(f"frame {frame} is not a global (latitude/longitude) frame", field=f"{path}.frame")
        params = item.get("params")
        if not isinstance(params, list) or len(params) < 6:
            raise MissionFormatError("expected 7 params", field=f"{path}.params")
        raw.append(RawPoint(lat=params[4], lon=params[5],
                            lat_field=f"{path}.params[4]", lon_field=f"{path}.params[5]"))
    if "plannedHomePosition" in mission:
        notes.append("mission.plannedHomePosition is the vehicle's home, not a waypoint")
    if not raw:
        raise MissionFormatError("no NAV_WAYPOINT items: the plan has no waypoints", field="mission.items")
    return ParsedMission("qgc_plan", validate_points(raw, limits), notes=tuple(notes))

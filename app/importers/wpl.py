"""Mission Planner / ArduPilot ``QGC WPL 110`` waypoint files (``.waypoints``, ``.txt``).

Line 1 is ``QGC WPL 110``; then one item a line, tab-separated (spaces accepted):
``seq current frame command p1 p2 p3 p4 lat lon alt autocontinue``. Item 0 is the home position
written by Mission Planner and is skipped as home. NAV_WAYPOINT (16) items become waypoints in
file order; every other command (DO_CHANGE_SPEED, RTL, fences, ...) is ignored with a note, so
the preview tells the operator what was dropped.
"""

from __future__ import annotations

from app.importers.common import (ImportLimits, ParsedMission, RawPoint, check_size, decode_text, parse_number,
                                  validate_points)
from app.importers.errors import MissionFormatError
from app.importers.mavlink import GLOBAL_FRAMES, NAV_WAYPOINT, command_name

SIGNATURE = "QGC WPL"
_FIELDS = 12


def looks_like_wpl(text: str) -> bool:
    return text.lstrip().upper().startswith(SIGNATURE)


def _int(value: str, line: int, field: str) -> int:
    number = parse_number(value)
    if isinstance(number, str):
        raise MissionFormatError(number, line=line, field=field)
    if number != int(number):
        raise MissionFormatError(f"expected an integer, got {value!r}", line=line, field=field)
    return int(number)


def parse_wpl(data: bytes, limits: ImportLimits) -> ParsedMission:
    check_size(data, limits)
    lines = decode_text(data).splitlines()
    first = next((i for i, ln in enumerate(lines) if ln.strip()), None)
    if first is None:
        raise MissionFormatError("empty file", line=1)
    head = lines[first].strip().split()
    if len(head) < 3 or " ".join(head[:2]).upper() != SIGNATURE:
        raise MissionFormatError("expected the header 'QGC WPL 110'", line=first + 1)
    if head[2] != "110":
        raise MissionFormatError(f"unsupported WPL version {head[2]!r}; rownav reads 110", line=first + 1)
    raw: list[RawPoint] = []
    notes: list[str] = []
    home_seen = False
    for n, text in enumerate(lines[first + 1:], start=first + 2):
        if not text.strip():
            continue
        cols = text.split()
        if len(cols) != _FIELDS:
            raise MissionFormatError(f"{len(cols)} fields, a WPL item has {_FIELDS}", line=n)
        seq = _int(cols[0], n, "seq")
        frame = _int(cols[2], n, "frame")
        cmd = _int(cols[3], n, "command")
        if not home_seen and seq == 0:
            home_seen = True
            notes.append(f"line {n}: item 0 is the home position, skipped")
            continue
        if cmd != NAV_WAYPOINT:
            notes.append(f"line {n}: {command_name(cmd)} ignored (only NAV_WAYPOINT items are waypoints)")
            continue
        if frame not in GLOBAL_FRAMES:
            raise MissionFormatError(f"frame {frame} is not a global (latitude/longitude) frame", line=n, field="frame")
        raw.append(RawPoint(lat=cols[8], lon=cols[9], line=n))
    if not raw:
        raise MissionFormatError("no NAV_WAYPOINT items: the file has no waypoints", line=first + 1)
    return ParsedMission("wpl", validate_points(raw, limits), notes=tuple(notes))

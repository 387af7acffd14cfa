"""The waypoint CSV of CONTRACT.md Sec. 2 (the reference follower's format, notes Sec. 9.2).

A header row names the columns: ``latitude,longitude`` or ``lat,lon`` (case-insensitive, spaces
around names and values ignored, so ``LAT, LON`` exports such as gpsd/hazer logs work), plus
optional ``speed`` (m/s) and ``controller`` (pp|pid|nmpc|hybrid) per waypoint; other columns are
ignored. One waypoint a row in travel order; blank lines are skipped. The delimiter is ``,``
(``;`` or a tab when the header has no comma: spreadsheet exports).

Unlike the reference follower (which silently skips short rows), a row whose field count differs
from the header's is an error naming its line: a silently dropped waypoint changes the route.
"""

from __future__ import annotations

import csv
import io

from app.importers.common import (MAX_PROBLEMS, ImportLimits, ParsedMission, RawPoint, check_size, decode_text,
                                  validate_points)
from app.importers.errors import MissionFormatError, Problem

LAT_NAMES = ("latitude", "lat")
LON_NAMES = ("longitude", "lon", "lng")
SPEED_NAMES = ("speed", "speed_mps")
CONTROLLER_NAMES = ("controller",)


def _delimiter(header_line: str) -> str:
    if "," in header_line:
        return ","
    for d in (";", "\t"):
        if d in header_line:
            return d
    return ","


def _find(names: list[str], wanted: tuple[str, ...], line: int) -> int | None:
    hits = [i for i, n in enumerate(names) if n in wanted]
    if len(hits) > 1:
        raise MissionFormatError(f"column {names[hits[0]]!r} appears more than once in the header", line=line)
    return hits[0] if hits else None


def parse_csv(data: bytes, limits: ImportLimits) -> ParsedMission:
    check_size(data, limits)
    text = decode_text(data)
    lines = text.splitlines()
    first = next((i for i, ln in enumerate(lines) if ln.strip()), None)
    if first is None:
        raise MissionFormatError("empty file: no header and no waypoints", line=1)
    reader = csv.reader(io.StringIO(text, newline=""), delimiter=_delimiter(lines[first]), skipinitialspace=True)
    header: list[str] | None = None
    header_line = 0
    idx: dict[str, int | None] = {}
    raw: list[RawPoint] = []
    problems: list[Problem] = []
    try:
        for row in reader:
            line = reader.line_num
            if not row or all(not c.strip() for c in row):
                continue
            if header is None:
                header = [c.strip().lower() for c in row]
                header_line = line
                idx = {
                    "lat": _find(header, LAT_NAMES, line),
                    "lon": _find(header, LON_NAMES, line),
                    "speed": _find(header, SPEED_NAMES, line),
                    "controller": _find(header, CONTROLLER_NAMES, line),
                }
                if idx["lat"] is None or idx["lon"] is None:
                    shown = ",".join(c.strip() for c in row)[:60]
                    raise MissionFormatError(
                        f"expected a header naming the columns latitude,longitude (or lat,lon); got {shown!r}",
                        line=line)
                continue
            if len(row) != len(header):
                problems.append(Problem(f"{len(row)} fields, the header (line {header_line}) has {len(header)}", line))
                if len(problems) >= MAX_PROBLEMS:
                    break
                continue
            cols = [c.strip() for c in row]
            raw.append(RawPoint(
                lat=cols[idx["lat"]], lon=cols[idx["lon"]],
                speed=cols[idx["speed"]] if idx["speed"] is not None else None,
                controller=cols[idx["controller"]] if idx["controller"] is not None else None,
                line=line,
                lat_field=header[idx["lat"]], lon_field=header[idx["lon"]],
                speed_field=header[idx["speed"]] if idx["speed"] is not None else "speed",
                controller_field="controller",
            ))
    except csv.Error as exc:
        raise MissionFormatError(f"malformed CSV: {exc}", line=reader.line_num) from None
    if not raw and not problems:
        raise MissionFormatError("no waypoints after the header", line=header_line)
    return ParsedMission("csv", validate_points(raw, limits, problems))

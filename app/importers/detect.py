"""Choosing the importer: unambiguous content first, then the file name's extension, then CSV.

Content signatures are stronger evidence than a name (``mission.txt`` may be WPL or CSV;
``route.json`` may be a plan or GeoJSON): ``QGC WPL`` → WPL; ``<?xml``/``<kml`` → KML; a JSON
object with ``"fileType": "Plan"`` → QGroundControl plan, with a GeoJSON ``"type"`` → GeoJSON.
A file that matches no signature (e.g. a KML with junk before the XML declaration) goes to the
parser its extension names, which reports the exact problem; anything else is read as CSV.
"""

from __future__ import annotations

import json
from pathlib import PurePath
from typing import Callable

from app.importers.common import ImportLimits, ParsedMission, check_size, decode_text
from app.importers.csv_import import parse_csv
from app.importers.errors import MissionFormatError
from app.importers.geojson import looks_like_geojson, parse_geojson
from app.importers.kml import looks_like_kml, parse_kml
from app.importers.qgc_plan import looks_like_plan, parse_plan
from app.importers.wpl import looks_like_wpl, parse_wpl

Parser = Callable[[bytes, ImportLimits], ParsedMission]
PARSERS: dict[str, Parser] = {
    "csv": parse_csv, "wpl": parse_wpl, "qgc_plan": parse_plan, "geojson": parse_geojson, "kml": parse_kml,
}
EXTENSIONS = {
    ".csv": "csv", ".waypoints": "wpl", ".mission": "wpl", ".plan": "qgc_plan",
    ".geojson": "geojson", ".json": "geojson", ".kml": "kml",
}
UNSUPPORTED = {".kmz": "KMZ is a zip archive: unzip it and upload the doc.kml inside",
               ".gpx": "GPX is not supported: convert it to CSV, GeoJSON or KML"}


def _sniff(text: str) -> str | None:
    head = text.lstrip()
    if looks_like_wpl(head):
        return "wpl"
    if looks_like_kml(head):
        return "kml"
    if head.startswith("{"):
        try:
            doc = json.loads(text)
        except (ValueError, RecursionError):
            return None
        if looks_like_plan(doc):
            return "qgc_plan"
        if looks_like_geojson(doc):
            return "geojson"
    return None


def detect_format(data: bytes, filename: str | None = None) -> str:
    """The format name (a key of :data:`PARSERS`) for these bytes and this file name."""
    suffix = PurePath(filename).suffix.lower() if filename else ""
    if suffix in UNSUPPORTED:
        raise MissionFormatError(UNSUPPORTED[suffix], kind="unsupported")
    if data.startswith(b"PK\x03\x04"):
        raise MissionFormatError("a zip archive, not a mission file (a KMZ? unzip it first)", kind="unsupported")
    try:
        sniffed = _sniff(decode_text(data))
    except MissionFormatError:
        sniffed = None  # the chosen parser reports the decoding problem with its line
    return sniffed or EXTENSIONS.get(suffix, "csv")


def parse_mission(data: bytes, filename: str | None, limits: ImportLimits) -> ParsedMission:
    """Parse an uploaded mission file of any supported format; raises MissionFormatError."""
    check_size(data, limits)
    if not data.strip():
        raise MissionFormatError("empty file: no waypoints", line=1)
    return PARSERS[detect_format(data, filename)](data, limits)

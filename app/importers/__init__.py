"""Mission import and export: CSV, Mission Planner WPL, QGroundControl .plan, GeoJSON, KML.

One entry point, :func:`parse_mission` (format chosen by :mod:`.detect`), one error type,
:class:`MissionFormatError` (``line``/``field``/``message``, all problems in ``problems``), and
one set of rules for every format's waypoints (:mod:`.common`).
"""

from app.importers.common import ImportLimits, ParsedMission, RawPoint, Waypoint, validate_points
from app.importers.detect import PARSERS, detect_format, parse_mission
from app.importers.errors import MissionFormatError, Problem
from app.importers.export import to_csv, to_geojson
from app.importers.preview import SegmentInfo, segment_infos, segment_lengths_m

__all__ = [
    "ImportLimits", "MissionFormatError", "PARSERS", "ParsedMission", "Problem", "RawPoint", "SegmentInfo",
    "Waypoint", "detect_format", "parse_mission", "segment_infos", "segment_lengths_m", "to_csv", "to_geojson",
    "validate_points",
]

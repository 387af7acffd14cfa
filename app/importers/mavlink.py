"""The few MAVLink mission facts the WPL and .plan importers need (MAVLink common.xml)."""

from __future__ import annotations

NAV_WAYPOINT = 16
COMMAND_NAMES = {
    16: "NAV_WAYPOINT", 17: "NAV_LOITER_UNLIM", 18: "NAV_LOITER_TURNS", 19: "NAV_LOITER_TIME",
    20: "NAV_RETURN_TO_LAUNCH", 21: "NAV_LAND", 22: "NAV_TAKEOFF", 82: "NAV_SPLINE_WAYPOINT",
    112: "CONDITION_DELAY", 177: "DO_JUMP", 178: "DO_CHANGE_SPEED", 179: "DO_SET_HOME",
    183: "DO_SET_SERVO", 201: "DO_SET_ROI", 206: "DO_SET_CAM_TRIGG_DIST", 216: "DO_SPRAYER",
    5000: "NAV_FENCE_RETURN_POINT", 5001: "NAV_FENCE_POLYGON_VERTEX_INCLUSION",
    5002: "NAV_FENCE_POLYGON_VERTEX_EXCLUSION", 5003: "NAV_FENCE_CIRCLE_INCLUSION",
    5004: "NAV_FENCE_CIRCLE_EXCLUSION", 5100: "NAV_RALLY_POINT",
}
# MAV_FRAME values whose x/y are latitude/longitude in degrees (0 GLOBAL, 3 GLOBAL_RELATIVE_ALT,
# 5/6 the _INT variants, 10/11 terrain); local frames (1 LOCAL_NED, ...) carry metres instead.
GLOBAL_FRAMES = frozenset({0, 3, 5, 6, 10, 11})


def command_name(cmd: int) -> str:
    return COMMAND_NAMES.get(cmd, f"command {cmd}")

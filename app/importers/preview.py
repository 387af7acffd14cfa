"""Segment lengths and hybrid classes of a waypoint list (the web page's validation preview).

Lengths are measured in the ENU plane of the datum-centred transverse Mercator projection
(eq. projection) centred at the mission's first waypoint, as the follower would see them with a
datum there; at field scale this equals the geodesic length to well under a millimetre.
Classes are eq. (hybrid) through ``nav.path.segment_class``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Sequence

from nav.config import Hybrid
from nav.geo import GeoPoint, Projection
from nav.path import SegmentClass, segment_class


@dataclass(frozen=True, slots=True)
class SegmentInfo:
    length_m: float
    segment_class: SegmentClass


def segment_lengths_m(latlon_deg: Sequence[tuple[float, float]]) -> list[float]:
    """Length of each target segment i -> i+1 (CONTRACT.md Sec. 3: n waypoints, n-1 segments)."""
    if len(latlon_deg) < 2:
        return []
    proj = Projection(GeoPoint(latlon_deg[0][0], latlon_deg[0][1]))
    xy = [proj.to_enu(lat, lon) for lat, lon in latlon_deg]
    return [math.hypot(x1 - x0, y1 - y0) for (x0, y0), (x1, y1) in zip(xy[:-1], xy[1:])]


def segment_infos(latlon_deg: Sequence[tuple[float, float]], hybrid: Hybrid) -> list[SegmentInfo]:
    return [SegmentInfo(L, segment_class(L, hybrid)) for L in segment_lengths_m(latlon_deg)]

"""Geographic conventions: datum, the datum-centred transverse Mercator projection, headings.

Paper Sec. "Coordinate and Localization Conventions": eqs. (heading-conversion) and (projection).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from pyproj import Geod, Transformer

TWO_PI = 2.0 * math.pi
WGS84 = Geod(ellps="WGS84")


def wrap(angle_rad: float) -> float:
    """Wrap an angle to [-pi, pi): ``((a + pi) mod 2pi) - pi``."""
    wrapped = (angle_rad + math.pi) % TWO_PI - math.pi
    # Just below -pi the float mod rounds up to 2pi and would give +pi; keep the range half-open.
    return -math.pi if wrapped >= math.pi else wrapped


def heading_to_yaw(chi_rad: float) -> float:
    """Eq. (heading-conversion): psi = wrap(pi/2 - chi); chi clockwise from true north."""
    return wrap(math.pi / 2.0 - chi_rad)


def yaw_to_heading(psi_rad: float) -> float:
    """Inverse of :func:`heading_to_yaw`, as a compass heading in [0, 2pi)."""
    chi = (math.pi / 2.0 - psi_rad) % TWO_PI
    return 0.0 if chi >= TWO_PI else chi  # a tiny negative argument rounds up to 2pi


@dataclass(frozen=True, slots=True)
class GeoPoint:
    lat_deg: float
    lon_deg: float
    h_m: float = 0.0


class Projection:
    """Eq. (projection): TM centred at the datum, k0 = 1, E0 = N0 = 0, WGS-84 (through pyproj).

    One instance per session datum; every waypoint and every fix goes through the same one.
    """

    __slots__ = ("_datum", "_fwd", "_inv")

    def __init__(self, datum: GeoPoint):
        self._datum = datum
        crs = (
            f"+proj=tmerc +lat_0={datum.lat_deg!r} +lon_0={datum.lon_deg!r} +k_0=1 "
            "+x_0=0 +y_0=0 +ellps=WGS84 +units=m +no_defs"
        )
        self._fwd = Transformer.from_crs("EPSG:4326", crs, always_xy=True)
        self._inv = Transformer.from_crs(crs, "EPSG:4326", always_xy=True)

    @property
    def datum(self) -> GeoPoint:
        """Read-only: the transformers were built for this datum."""
        return self._datum

    def to_enu(self, lat_deg: float, lon_deg: float) -> tuple[float, float]:
        x, y = self._fwd.transform(lon_deg, lat_deg)
        return float(x), float(y)

    def to_geo(self, x_m: float, y_m: float) -> tuple[float, float]:
        lon, lat = self._inv.transform(x_m, y_m)
        return float(lat), float(lon)


class SessionDatum:
    """The session datum: set once by the first accepted RTK-fixed fix (or surveyed), immutable.

    ``offer`` returns True only the first time; later offers are ignored so a quality change or a
    reconnection can never translate the waypoints during motion.
    """

    __slots__ = ("_datum", "_projection")

    def __init__(self, surveyed: GeoPoint | None = None):
        self._datum: GeoPoint | None = None
        self._projection: Projection | None = None
        if surveyed is not None:
            self.offer(surveyed)

    def offer(self, point: GeoPoint) -> bool:
        if self._datum is not None:
            return False
        self._datum = point
        self._projection = Projection(point)
        return True

    @property
    def datum(self) -> GeoPoint | None:
        return self._datum

    @property
    def projection(self) -> Projection | None:
        return self._projection

    @property
    def is_set(self) -> bool:
        return self._datum is not None


def forward_geodesic(lat_deg: float, lon_deg: float, azimuth_deg: float, dist_m: float) -> tuple[float, float]:
    """WGS-84 forward geodesic (used for the dual-antenna midpoint)."""
    lon2, lat2, _ = WGS84.fwd(lon_deg, lat_deg, azimuth_deg, dist_m)
    return float(lat2), float(lon2)

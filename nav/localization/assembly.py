"""State-assembly pieces both front ends share (paper Secs. "Datum Initialization and Local
Reference Frame", "Geographic-to-Planar Transformation").

The session datum (first accepted fix, or surveyed), the projection of an accepted point into the
``map`` frame by eq. (projection), and the parts of ``status()`` that do not depend on the branch.
"""

from __future__ import annotations

from nav.config import Config
from nav.geo import GeoPoint, SessionDatum
from nav.localization.heading_check import HeadingCourseCheck
from nav.messages import Gga


def datum_from_config(cfg: Config) -> SessionDatum:
    """A SessionDatum: surveyed from config, or empty until the first accepted fix."""
    d = cfg.localization.datum
    if d.mode == "surveyed":
        return SessionDatum(GeoPoint(d.lat_deg, d.lon_deg, d.h_m))
    return SessionDatum()


def datum_status(datum: SessionDatum) -> dict | None:
    p = datum.datum
    return None if p is None else {"lat": p.lat_deg, "lon": p.lon_deg, "h": p.h_m}


def accept_point(datum: SessionDatum, point: GeoPoint) -> tuple[float, float, float]:
    """``(x_m, y_m, z_m)`` of an accepted point: eq. (projection) in the session datum's frame.

    The first accepted point becomes the datum (``SessionDatum.offer`` ignores every later one);
    ``z_m`` is the height above the datum.
    """
    if not datum.is_set:
        datum.offer(point)
    x_m, y_m = datum.projection.to_enu(point.lat_deg, point.lon_deg)
    return x_m, y_m, point.h_m - datum.datum.h_m


def gga_status(gga: Gga | None, t_s: float) -> dict:
    """The GGA fields of a front end's status at ``t_s`` (all None before the first GGA)."""
    if gga is None:
        return {"fix_quality": None, "sats": None, "hdop": None, "diff_age_s": None, "age_s": None}
    return {
        "fix_quality": gga.quality,
        "sats": gga.sats,
        "hdop": gga.hdop,
        "diff_age_s": gga.diff_age_s,
        "age_s": t_s - gga.t_s,
    }


def common_status(datum: SessionDatum, check: HeadingCourseCheck, counts: dict) -> dict:
    """The closing fields of a front end's status: datum, heading check and message counts."""
    return {"datum": datum_status(datum), "heading_check": check.status(), "counts": dict(counts)}

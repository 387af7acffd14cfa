"""What every mission format shares: the waypoint values, the limits, the validation rules.

The CSV rules of CONTRACT.md Sec. 2 apply to the waypoints of every format: numbers that are
finite, latitude in [-90, 90], longitude in [-180, 180], optional per-waypoint speed
0 < speed <= the bridge clamp (``safety.bridge.v_clamp_mps``: a faster request could never be
driven) and controller (one of the configured names), at least one waypoint, and no consecutive
pair closer than ``server.min_segment_m`` (a zero-length segment has no direction, so
eqs. cte and heading-error are undefined on it).
"""

from __future__ import annotations

import math
import re
import typing
from dataclasses import dataclass
from typing import Any, Sequence

import numpy as np

from app.importers.errors import MissionFormatError, Problem
from nav.config import Config, Control
from nav.geo import WGS84

MAX_PROBLEMS = 20  # enough to fix a file in one pass; bounded so a bad 5 MB file stays cheap
_NUMBER = re.compile(r"[+-]?(\d+(\.\d*)?|\.\d+)([eE][+-]?\d+)?")
_NONFINITE = {"nan", "+nan", "-nan", "inf", "+inf", "-inf", "infinity", "+infinity", "-infinity"}


@dataclass(frozen=True, slots=True)
class Waypoint:
    """One validated waypoint, WGS-84 degrees; ``line`` is where it came from (if known)."""

    lat_deg: float
    lon_deg: float
    speed_mps: float | None = None
    controller: str | None = None
    line: int | None = None


@dataclass(frozen=True, slots=True)
class ParsedMission:
    format: str  # csv | wpl | qgc_plan | geojson | kml | json
    waypoints: tuple[Waypoint, ...]
    name: str | None = None
    notes: tuple[str, ...] = ()


@dataclass(frozen=True, slots=True)
class ImportLimits:
    max_bytes: int
    max_speed_mps: float
    min_segment_m: float
    controllers: tuple[str, ...]

    @classmethod
    def from_config(cls, cfg: Config) -> "ImportLimits":
        names = typing.get_args(Control.model_fields["default_controller"].annotation)
        return cls(
            max_bytes=cfg.server.max_upload_bytes,
            max_speed_mps=cfg.safety.bridge.v_clamp_mps,
            min_segment_m=cfg.server.min_segment_m,
            controllers=tuple(names),
        )


@dataclass(frozen=True, slots=True)
class RawPoint:
    """A waypoint as read from a file, before validation; fields name its source columns/paths."""

    lat: Any
    lon: Any
    speed: Any = None
    controller: Any = None
    line: int | None = None
    lat_field: str = "latitude"
    lon_field: str = "longitude"
    speed_field: str = "speed"
    controller_field: str = "controller"


def check_size(data: bytes, limits: ImportLimits) -> None:
    if len(data) > limits.max_bytes:
        raise MissionFormatError(
            f"file is {len(data)} bytes, over the limit of {limits.max_bytes} bytes (server.max_upload_bytes)",
            kind="too_large",
        )


def _line_of(data: bytes, offset: int) -> int:
    return data.count(b"\n", 0, offset) + 1


def decode_text(data: bytes) -> str:
    """UTF-8 (a BOM is dropped) or BOM-marked UTF-16; the error names the line of the bad byte."""
    if data.startswith((b"\xff\xfe", b"\xfe\xff")):
        try:
            return data.decode("utf-16")
        except UnicodeDecodeError as exc:
            raise MissionFormatError(f"not valid UTF-16 text: {exc.reason}") from None
    try:
        text = data.decode("utf-8-sig")
    except UnicodeDecodeError as exc:
        raise MissionFormatError(
            f"not UTF-8 text: byte 0x{data[exc.start]:02x} cannot be decoded", line=_line_of(data, exc.start)
        ) from None
    nul = text.find("\x00")
    if nul >= 0:
        raise MissionFormatError("binary data (NUL byte), not a text file", line=text.count("\n", 0, nul) + 1)
    return text


def parse_number(value: Any) -> float | str:
    """A float, or the text of the problem (so callers attach line and field)."""
    if isinstance(value, bool):
        return f"expected a number, got {str(value).lower()}"
    if isinstance(value, (int, float)):
        number = float(value)
    elif isinstance(value, str):
        text = value.strip()
        if not text:
            return "empty, expected a number"
        if text.lower() in _NONFINITE:
            return f"not a finite number: {text!r}"
        if not _NUMBER.fullmatch(text):
            return f"not a number: {text[:40]!r}"
        number = float(text)
    elif value is None:
        return "missing, expected a number"
    else:
        return f"expected a number, got {type(value).__name__}"
    if not math.isfinite(number):
        return f"not a finite number: {value!r}"
    return number


def _blank(value: Any) -> bool:
    return value is None or (isinstance(value, str) and not value.strip())


def _checked_number(raw: Any, line: int | None, field: str | None, in_range, range_text: str,
                    problems: list[Problem]) -> float | None:
    """``raw`` parsed as a number and checked by ``in_range``; a problem is recorded otherwise."""
    value = parse_number(raw)
    if isinstance(value, str):
        problems.append(Problem(value, line, field))
        return None
    if not in_range(value):
        problems.append(Problem(range_text.format(value=value), line, field))
        return None
    return value


def _validate_one(p: RawPoint, limits: ImportLimits, problems: list[Problem]) -> Waypoint | None:
    n_before = len(problems)
    lat = _checked_number(p.lat, p.line, p.lat_field, lambda v: -90.0 <= v <= 90.0,
                          "latitude {value!r} outside [-90, 90]", problems)
    lon = _checked_number(p.lon, p.line, p.lon_field, lambda v: -180.0 <= v <= 180.0,
                          "longitude {value!r} outside [-180, 180]", problems)
    speed = None
    if not _blank(p.speed):
        vmax = limits.max_speed_mps
        speed = _checked_number(p.speed, p.line, p.speed_field, lambda v: 0.0 < v <= vmax,
                                "speed {value!r} m/s outside (0, %s]" % vmax, problems)
    ok = len(problems) == n_before
    controller = None
    if not _blank(p.controller):
        if not isinstance(p.controller, str) or p.controller.strip().lower() not in limits.controllers:
            known = ", ".join(limits.controllers)
            problems.append(Problem(f"unknown controller {p.controller!r}; known: {known}", p.line, p.controller_field))
            ok = False
        else:
            controller = p.controller.strip().lower()
    if not ok:
        return None
    return Waypoint(lat, lon, speed, controller, p.line)


def validate_points(raw: Sequence[RawPoint], limits: ImportLimits,
                    problems: list[Problem] | None = None) -> tuple[Waypoint, ...]:
    """Apply the shared rules; raise one :class:`MissionFormatError` listing every problem found.

    ``problems`` may carry the format parser's own findings (e.g. CSV field counts) so that one
    error reports them together, in file order.
    """
    found: list[Problem] = list(problems or [])
    points: list[Waypoint | None] = [_validate_one(p, limits, found) for p in raw]
    good = [w for w in points if w is not None]
    if len(good) == len(points) and len(good) >= 2:
        lats = np.array([w.lat_deg for w in good])
        lons = np.array([w.lon_deg for w in good])
        _, _, dist_m = WGS84.inv(lons[:-1], lats[:-1], lons[1:], lats[1:])
        for i in np.flatnonzero(np.asarray(dist_m) < limits.min_segment_m):
            prev, cur = good[i], good[i + 1]
            where = f"line {prev.line}" if prev.line is not None else f"waypoint {i}"
            found.append(Problem(
                f"same position as the previous waypoint ({where}): a zero-length segment", cur.line,
                raw[i + 1].lat_field))
    if not raw and not found:
        found.append(Problem("no waypoints"))
    if found:
        found.sort(key=lambda pr: (pr.line is None, pr.line or 0))
        raise MissionFormatError.from_problems(found[:MAX_PROBLEMS])
    return tuple(good)  # type: ignore[arg-type]


def load_json(data: bytes) -> Any:
    """Parse a JSON document; syntax errors name their line (NaN/Infinity fail validation later)."""
    import json

    text = decode_text(data)
    try:
        return json.loads(text)
    except json.JSONDecodeError as exc:
        raise MissionFormatError(f"not valid JSON: {exc.msg} (column {exc.colno})", line=exc.lineno) from None
    except RecursionError:
        raise MissionFormatError("JSON nested too deeply") from None

"""Public models of the missions API (CONTRACT.md Sec. 2 mission object)."""

from __future__ import annotations

from datetime import datetime
from typing import Literal

from pydantic import BaseModel, ConfigDict, Field

from nav.config import Control

MAX_ID = 2**63 - 1  # SQLite INTEGER; larger path ids are a 422, not an overflow
ControllerName = Control.model_fields["default_controller"].annotation  # Literal["pp","pid","nmpc","hybrid"]


class WaypointOut(BaseModel):
    lat: float
    lon: float
    speed: float | None = None
    controller: str | None = None


class SegmentOut(BaseModel):
    """Target segment i -> i+1: its length and eq. (hybrid) class, and the mission file's values
    for it (those of waypoint i+1, the one it ends at; see ``nav.segment_values``)."""

    model_config = ConfigDict(populate_by_name=True)
    length_m: float
    class_: Literal["nmpc", "pp", "pid"] = Field(alias="class")
    controller: ControllerName | None = Field(  # type: ignore[valid-type]
        None, description="set in the mission file for this segment: it replaces the run's controller here "
                          "(hybrid: the class decides); null: the run's controller")
    speed: float | None = Field(None, description="m/s, set in the mission file: replaces v_ref on this segment")


def segments_out(lengths_m, classes, speeds, controllers) -> list[SegmentOut]:
    """Target segments from their lengths and classes and the per-waypoint values w1..wn (the
    values of w_{i+1} go with target segment i, 1-based)."""
    return [SegmentOut(length_m=L, class_=c, speed=speeds[i + 1], controller=controllers[i + 1])
            for i, (L, c) in enumerate(zip(lengths_m, classes))]


class ProblemOut(BaseModel):
    line: int | None = None
    field: str | None = None
    message: str


class MissionOut(BaseModel):
    id: int
    name: str
    created_at: datetime
    source_format: str
    source_name: str | None = None
    file_hash: str
    waypoints: list[WaypointOut]
    segments: list[SegmentOut]
    segment_count: int
    length_m: float
    notes: list[str] = Field(default_factory=list, description="importer notes (only when created)")


class MissionPreview(BaseModel):
    """``POST /api/missions/validate``: what would be stored, or why not (nothing is stored)."""

    valid: bool
    format: str | None = None
    name: str | None = None
    waypoints: list[WaypointOut] = Field(default_factory=list)
    segments: list[SegmentOut] = Field(default_factory=list)
    segment_count: int = 0
    length_m: float = 0.0
    errors: list[ProblemOut] = Field(default_factory=list)
    notes: list[str] = Field(default_factory=list)


class WaypointIn(BaseModel):
    model_config = ConfigDict(extra="forbid")
    lat: float = Field(ge=-90, le=90, allow_inf_nan=False)
    lon: float = Field(ge=-180, le=180, allow_inf_nan=False)
    speed: float | None = Field(None, gt=0, allow_inf_nan=False, description="m/s, at most the bridge clamp")
    controller: ControllerName | None = None  # type: ignore[valid-type]


class MissionIn(BaseModel):
    """JSON mission (e.g. a route recorded by driving): waypoints in travel order."""

    model_config = ConfigDict(extra="forbid")
    name: str | None = Field(None, max_length=200)
    waypoints: list[WaypointIn] = Field(min_length=1)

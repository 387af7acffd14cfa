"""What the mission follower (``nav.follower``) speaks: its phases, its per-cycle result and
events, and the error for an action it cannot accept."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Literal

Phase = Literal["idle", "waiting", "aligning", "tracking", "holding", "paused", "finished", "aborted"]
DRIVING: tuple[str, ...] = ("aligning", "tracking")
NO_CONTROLLER = "none"


class FollowerError(ValueError):
    """An operator action or a mission that the follower cannot accept in its current phase."""


@dataclass(frozen=True, slots=True)
class FollowerEvent:
    kind: Literal["transition", "segment_complete"]
    t_s: float
    from_phase: str | None = None
    to_phase: str | None = None
    reason: str = ""
    index: int | None = None
    segments_done: int | None = None


@dataclass(frozen=True, slots=True)
class FollowerResult:
    v_mps: float
    w_radps: float
    phase: Phase
    controller: str  # active law: "alignment_turn", the controller name (hybrid: the constituent), "none"
    segment: int  # mission segment index, 0 for connectors
    segments_done: int
    segment_count: int  # target segments n - 1
    e_y_m: float
    e_psi_rad: float
    along_m: float
    reason: str = ""  # why the robot is held / paused / aborted
    diagnostics: dict = field(default_factory=dict)
    events: tuple[FollowerEvent, ...] = ()

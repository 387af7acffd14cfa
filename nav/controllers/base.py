"""The one controller interface shared by all four modes (DESIGN.md: Controller).

A controller is configured from its config section, keeps its own memory, and is asked for a
command with :meth:`Controller.compute`. It never publishes, locks or reads a clock: time and the
last applied command arrive in :class:`ControlInput`. The hybrid is a dispatcher over the others.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol, runtime_checkable

from nav.path import Segment, SegmentErrors
from nav.types import ControlOutput, State


@dataclass(frozen=True, slots=True)
class ControlInput:
    state: State
    segment: Segment
    errors: SegmentErrors  # of ``state`` against ``segment`` (nav.path.segment_errors)
    v_d_mps: float  # the scheduled speed (nav.schedule.scheduled_speed)
    dt_s: float  # time since the previous compute on this segment (T_c nominally)
    last_cmd: tuple[float, float] = (0.0, 0.0)  # last applied (v, w): NMPC's (v_-1, w_-1)


@runtime_checkable
class Controller(Protocol):
    name: str

    def reset(self) -> None:
        """Forget memory (integrals, warm starts); called at every segment start."""

    def compute(self, inp: ControlInput) -> ControlOutput:
        """Return (v, w) and diagnostics for one control cycle."""


class ControllerError(ValueError):
    """Unknown controller name or an invalid controller configuration."""

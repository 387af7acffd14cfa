"""The software safety monitor as a command source (paper Sec. "Safety, Arbitration, and
Operational Behavior").

"A separate monitor refreshes a zero-velocity command while localization is invalid, rather than
publishing a one-shot stop that can age out of the command multiplexer." So
:meth:`SafetyMonitor.command` is called every control cycle and, while the state is missing,
invalid or stale, returns a zero :class:`~nav.types.Command` stamped *at that cycle's time* with
source ``"safety"`` and the safety priority (200): the stop never ages out of the mux, and it
pre-empts navigation (10) and the default source (20) while the keyboard (255) can still
supersede it for supervised recovery (it is not an emergency stop). When localization is valid
the monitor emits nothing and its last stop times out in the mux like any other source.

:func:`state_problems` is the one freshness/validity rule shared with the follower (which rejects
a state older than ``max_state_age_s`` = 0.25 s) and the pipeline's ``valid`` log column.
"""

from __future__ import annotations

import math

from nav.config import CommonControl, Mux
from nav.types import Command, State

SAFETY_SOURCE = "safety"


def state_problems(state: State | None, t_s: float, max_age_s: float) -> tuple[str, ...]:
    """Why ``state`` cannot be used at time ``t_s``; empty when it is valid and fresh.

    Names: ``no_state`` (none yet), the front end's own gate names (``state.reasons``) or
    ``invalid_state`` when it gave none, ``nonfinite_state`` (NaN/inf pose), ``stale_state``
    (older than ``max_age_s``) and ``future_state`` (stamped more than ``max_age_s`` ahead of
    the clock: a clock mix-up is as untrustworthy as an old state).
    """
    if state is None:
        return ("no_state",)
    problems: list[str] = []
    if not state.valid:
        problems.extend(state.reasons or ("invalid_state",))
    if not (math.isfinite(state.x_m) and math.isfinite(state.y_m) and math.isfinite(state.psi_rad)):
        problems.append("nonfinite_state")
    age_s = t_s - state.t_s
    if not (age_s <= max_age_s):  # also catches a NaN stamp
        problems.append("stale_state")
    elif age_s < -max_age_s:
        problems.append("future_state")
    return tuple(problems)


class SafetyMonitor:
    """Zero command at the safety priority, refreshed every cycle while localization is unusable."""

    __slots__ = ("_max_age_s", "_priority")

    def __init__(self, common: CommonControl, mux: Mux):
        self._max_age_s = common.max_state_age_s
        self._priority = mux.safety_priority

    def reasons(self, state: State | None, t_s: float) -> tuple[str, ...]:
        return state_problems(state, t_s, self._max_age_s)

    def command(self, state: State | None, t_s: float) -> Command | None:
        """A fresh zero stop stamped ``t_s`` while the state is unusable; ``None`` when it is fine."""
        if not self.reasons(state, t_s):
            return None
        return Command(0.0, 0.0, source=SAFETY_SOURCE, priority=self._priority, stamp_s=t_s)

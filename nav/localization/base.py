"""The front-end interface both localization branches implement.

A front end is fed decoded messages (nav.messages) in arrival order and is asked for the state at
a time ``t_s``. It owns the session datum's first-fix initialization (through nav.geo.SessionDatum)
and never sees bytes, ports or clocks.
"""

from __future__ import annotations

from typing import Protocol

from nav.geo import SessionDatum
from nav.messages import SensorMessage
from nav.types import State


class FrontEnd(Protocol):
    source: str  # "single" | "dual"
    datum: SessionDatum

    def feed(self, msg: SensorMessage) -> None:
        """Take one decoded message (any type; irrelevant ones are ignored)."""

    def state(self, t_s: float) -> State | None:
        """The latest assembled state (valid or not, with reasons), or None before any fix.

        An invalid state carries the names of the gates that failed in ``reasons``.
        """

    def status(self, t_s: float) -> dict:
        """Diagnostics for the status page: fix quality, ages, gate results."""

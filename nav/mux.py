"""Command arbitration: a pure function of the sources and the time (DESIGN.md: Command source).

Paper Sec. "Safety, Arbitration, and Operational Behavior": priorities keyboard teleoperation
255, software safety stop 200, default command 20, autonomous navigation 10, and a command
timeout of 0.5-1.0 s per source (config ``safety.mux``). As in twist_mux, the winner is the
highest-priority source whose latest command is fresh; there is no lock topic. Unlike
twist_mux, which forwards nothing when every input has timed out (notes Sec. 8.2), the result
here is always a command: zero with ``source="none"`` when no source is fresh, so the caller
sends a stop rather than silence.

A command is fresh when ``|t_s - stamp_s| <= timeout`` of its source (a stamp far in the future
is a clock mix-up and is refused like an old one) and its ``v``/``w`` are finite numbers. The
priority is taken from the configuration by source name, never from the command itself, so a
source cannot promote itself.
"""

from __future__ import annotations

import math
from dataclasses import replace
from typing import Iterable, Mapping

from nav.config import Mux
from nav.types import Command

SOURCES: tuple[str, ...] = ("keyboard", "safety", "default", "navigation")
NONE_SOURCE = "none"


class MuxError(ValueError):
    """A command from a source the mux does not know."""


def _check(source: str) -> None:
    if source not in SOURCES:
        raise MuxError(f"unknown command source {source!r}; known sources: {', '.join(SOURCES)}")


def priority(source: str, mux_cfg: Mux) -> int:
    _check(source)
    return int(getattr(mux_cfg, f"{source}_priority"))


def timeout_s(source: str, mux_cfg: Mux) -> float:
    _check(source)
    return float(getattr(mux_cfg, f"{source}_timeout_s"))


def is_fresh(cmd: Command, t_s: float, mux_cfg: Mux) -> bool:
    if not (math.isfinite(cmd.v_mps) and math.isfinite(cmd.w_radps)):
        return False
    return abs(t_s - cmd.stamp_s) <= timeout_s(cmd.source, mux_cfg)


def arbitrate(
    commands: Mapping[str, Command | None] | Iterable[Command | None], t_s: float, mux_cfg: Mux
) -> Command:
    """The winning command at time ``t_s``.

    ``commands`` is either a mapping ``source -> Command | None`` (the key names the source and
    overrides ``Command.source``) or an iterable of commands carrying their ``source``. The result
    carries the winner's ``source``, its configured ``priority`` and its ``stamp_s``; with no fresh
    source it is ``Command(0, 0, source="none", priority=0, stamp_s=t_s)``.
    """
    if isinstance(commands, Mapping):
        items = [(src, cmd) for src, cmd in commands.items() if cmd is not None]
    else:
        items = [(cmd.source, cmd) for cmd in commands if cmd is not None]
    best: Command | None = None
    for src, cmd in items:
        prio = priority(src, mux_cfg)
        if cmd.source != src or cmd.priority != prio:
            cmd = replace(cmd, source=src, priority=prio)
        if not is_fresh(cmd, t_s, mux_cfg):
            continue
        if best is None or prio > best.priority:
            best = cmd
    if best is None:
        return Command(0.0, 0.0, source=NONE_SOURCE, priority=0, stamp_s=t_s)
    return best

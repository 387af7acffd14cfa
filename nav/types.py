"""Small immutable values that cross the core's interfaces (DESIGN.md: interfaces worth keeping small)."""

from __future__ import annotations

from dataclasses import dataclass, field


@dataclass(frozen=True, slots=True)
class State:
    """One robot state in the ENU ``map`` frame.

    ``t_s`` is the time the state refers to (the position epoch), on the caller's clock.
    ``valid`` is False when a quality gate failed; ``reasons`` names the failed gates.
    """

    x_m: float
    y_m: float
    psi_rad: float
    t_s: float
    valid: bool = True
    reasons: tuple[str, ...] = ()
    z_m: float = 0.0


@dataclass(frozen=True, slots=True)
class Command:
    """A velocity command from one source (DESIGN.md: ``(v, w, source, priority, stamp)``)."""

    v_mps: float
    w_radps: float
    source: str = "none"
    priority: int = 0
    stamp_s: float = 0.0


ZERO = Command(0.0, 0.0)


@dataclass(frozen=True, slots=True)
class ControlOutput:
    """What a controller returns: the command and a small dict of diagnostics."""

    v_mps: float
    w_radps: float
    diagnostics: dict = field(default_factory=dict)

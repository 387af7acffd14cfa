"""Controllers chosen by name from configuration (DESIGN.md: as Nav2's plugins, tested bare).

``make_controller(name, control)`` builds one of :data:`CONTROLLER_NAMES` from the ``control``
config section; an unknown name is a :class:`ControllerError` listing the known ones. The NMPC
module (scipy SLSQP) is imported lazily, only when "nmpc" or "hybrid" is asked for.
"""

from __future__ import annotations

from nav.config import Control
from nav.controllers.alignment import AlignmentController
from nav.controllers.base import Controller, ControllerError
from nav.controllers.hybrid import HybridController
from nav.controllers.pid import PIDController
from nav.controllers.pure_pursuit import PurePursuitController

CONTROLLER_NAMES: tuple[str, ...] = ("pp", "pid", "nmpc", "hybrid")


def _make_nmpc(control: Control) -> Controller:
    try:
        from nav.controllers.nmpc import NMPCController
    except ImportError as exc:  # the module is another engineer's; say what is missing
        raise ControllerError(f"controller 'nmpc' is unavailable: {exc}") from exc
    return NMPCController(control.nmpc, control.common)


def make_controller(name: str, control: Control) -> Controller:
    """A fresh controller instance (own memory) for ``name`` in :data:`CONTROLLER_NAMES`."""
    if name == "pp":
        return PurePursuitController(control.pp, control.common)
    if name == "pid":
        return PIDController(control.pid, control.common)
    if name == "nmpc":
        return _make_nmpc(control)
    if name == "hybrid":
        return HybridController(
            control.hybrid,
            nmpc=_make_nmpc(control),
            pp=PurePursuitController(control.pp, control.common),
            pid=PIDController(control.pid, control.common),
        )
    raise ControllerError(f"unknown controller {name!r}; known controllers: {', '.join(CONTROLLER_NAMES)}")


def make_alignment(control: Control) -> AlignmentController:
    """The in-place alignment turn used before forward motion on every segment."""
    return AlignmentController(control.alignment, control.common)

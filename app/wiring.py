"""The navigation core built from a Config, the same for ``rownav serve`` and ``rownav sim-eval``.

DESIGN.md "One pipeline, two clocks": both modes run the same front end (chosen by
``localization.source``), the same :class:`nav.pipeline.Pipeline` (follower, safety monitor,
mux) and the same bridge logic (clamps, watchdog); only the clock and the byte transport differ.
"""

from __future__ import annotations

from dataclasses import dataclass

from drivers.bridge import Bridge
from nav.config import Config
from nav.localization.base import FrontEnd
from nav.localization.factory import make_front_end
from nav.pipeline import Pipeline


@dataclass(frozen=True)
class Core:
    front_end: FrontEnd
    pipeline: Pipeline
    bridge: Bridge


def build_core(cfg: Config) -> Core:
    front_end = make_front_end(cfg)
    return Core(front_end, Pipeline(cfg, front_end), Bridge(cfg.safety.bridge))

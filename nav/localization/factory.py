"""The front end chosen by configuration (``localization.source``): one of two, never both."""

from __future__ import annotations

from nav.config import Config
from nav.localization.base import FrontEnd
from nav.localization.dual import DualFrontEnd
from nav.localization.single import SingleFrontEnd

FRONT_ENDS = {"single": SingleFrontEnd, "dual": DualFrontEnd}


def make_front_end(cfg: Config) -> FrontEnd:
    """``SingleFrontEnd`` or ``DualFrontEnd`` by ``cfg.localization.source``."""
    source = cfg.localization.source
    try:
        cls = FRONT_ENDS[source]
    except KeyError:
        raise ValueError(f"unknown localization.source {source!r}; known: {', '.join(sorted(FRONT_ENDS))}") from None
    return cls(cfg)

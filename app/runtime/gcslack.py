"""The cyclic garbage collector, run by the control thread in the slack after its cycle.

Why (``rownav bench loop``): CPython's collector runs in whichever thread happens to allocate
past the threshold and holds the GIL for the whole pass. Under HTTP load (a 10,000-waypoint
upload keeps ~10^5 objects alive) a full pass took 20-100 ms, and whenever it fell just before a
deadline the control cycle started that much late. Here the automatic collector is switched off
(``gc.disable``) and the control thread collects right after its cycle has written the command
and published the status, with most of the period still ahead: a pass then delays nothing that
is due. :meth:`GcSlack.after_cycle` keeps CPython's own rule (collect generation 0 once more
than ``threshold0`` new container objects are alive; generation 1 every ``threshold1``
generation-0 passes; generation 2 every ``threshold2`` generation-1 passes), only moved in time,
and skips a pass when less than ``min_slack_s`` is left before the next deadline (it is then
done after a later cycle). Everything reference counting frees is freed at once as before;
only cyclic garbage waits, at most a few cycles.

``install`` / ``uninstall`` are counted (several loops in one process, as in tests): the
collector is re-enabled when the last loop stops, so a stopped loop never leaves the process
without a collector.
"""

from __future__ import annotations

import gc
import threading

_lock = threading.Lock()
_installed = 0


class GcSlack:
    def __init__(self, min_slack_s: float):
        self.min_slack_s = float(min_slack_s)
        self.active = False
        self.threshold = gc.get_threshold()
        self.passes = [0, 0, 0]
        self.deferred = 0

    def install(self) -> None:
        global _installed
        if self.active:
            return
        with _lock:
            if _installed == 0:
                self.threshold = gc.get_threshold()
                gc.disable()
            _installed += 1
        self.active = True

    def uninstall(self) -> None:
        global _installed
        if not self.active:
            return
        self.active = False
        with _lock:
            _installed -= 1
            if _installed == 0:
                gc.enable()

    def due(self) -> int | None:
        """The generation CPython would collect now (None: nothing due)."""
        counts, limits = gc.get_count(), self.threshold
        if limits[0] <= 0 or counts[0] <= limits[0]:
            return None
        for gen in (2, 1):
            if counts[gen] > limits[gen]:
                return gen
        return 0

    def after_cycle(self, slack_s: float) -> int | None:
        """Collect what is due if ``slack_s`` (time to the next deadline) allows; the generation."""
        if not self.active:
            return None
        gen = self.due()
        if gen is None:
            return None
        if slack_s < self.min_slack_s:
            self.deferred += 1
            return None
        gc.collect(gen)
        self.passes[gen] += 1
        return gen

    def stats(self) -> dict:
        return {"scheduled": self.active, "passes": list(self.passes), "deferred": self.deferred,
                "threshold": list(self.threshold)}

"""The cyclic garbage collector under ``rownav serve``: start-up heap frozen, passes run by the
control thread in the slack after its cycle.

Why (``rownav bench loop``): CPython's collector runs in whichever thread happens to allocate
past the threshold and holds the GIL for the whole pass. Under the bench's HTTP load a full pass
over the unfrozen heap took 45-160 ms (10 in 20 s) and the younger ones up to 10 ms, and whenever
one fell just before a deadline the control cycle started that much late. :func:`freeze_heap`
takes the start-up objects out of every pass. Here the automatic collector is switched off
(``gc.disable``) and the control thread collects right after its cycle has written the command
and published the status, with most of the period still ahead: a pass then delays nothing that
is due. :meth:`GcSlack.after_cycle` keeps CPython's own rule (collect generation 0 once more
than ``threshold0`` new container objects are alive; generation 1 every ``threshold1``
generation-0 passes; generation 2 every ``threshold2`` generation-1 passes -- CPython also puts
a full pass off while few objects survived since the last one, a count Python cannot see, so
here full passes are a little more frequent, over the frozen heap that costs a few ms), only
moved in time, and skips a pass when less than ``min_slack_s`` is left before the next deadline
(it is then done after a later cycle; after ``MAX_DEFERRED`` skips in a row it is done anyway, so
a loop that is always late still collects). Everything reference counting frees is freed at
once as before; only cyclic garbage waits, at most a few cycles.

``install`` / ``uninstall`` are counted (several loops in one process, as in tests): the
collector is re-enabled when the last loop stops, so a stopped loop never leaves the process
without a collector.
"""

from __future__ import annotations

import gc
import threading

_lock = threading.Lock()
_installed = 0
MAX_DEFERRED = 10  # passes put off in a row (no slack) before one is made regardless


class GcSlack:
    def __init__(self, min_slack_s: float):
        self.min_slack_s = float(min_slack_s)
        self.active = False
        self.threshold = gc.get_threshold()
        self.passes = [0, 0, 0]
        self.deferred = 0
        self._deferred_run = 0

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
        if slack_s < self.min_slack_s and self._deferred_run < MAX_DEFERRED:
            self.deferred += 1
            self._deferred_run += 1
            return None
        self._deferred_run = 0
        gc.collect(gen)
        self.passes[gen] += 1
        return gen

    def stats(self) -> dict:
        return {"scheduled": self.active, "passes": list(self.passes), "deferred": self.deferred,
                "threshold": list(self.threshold)}


def freeze_heap() -> None:
    """Move every object alive now (modules, the app, the runtime) out of the cyclic collector's
    reach (``gc.freeze``), after one last full collection.

    Why (``rownav bench loop``): a full (generation 2) collection walks the whole heap (~140,000
    objects: FastAPI, SQLAlchemy, pydantic, numpy/scipy, pyproj, the simulator) holding the GIL,
    in whichever thread triggered it: 10 such passes in a 20 s bench, up to 160 ms each, every
    one a stop of the control loop. These start-up objects live as long as the process; frozen,
    a pass only walks what was allocated since. Reference counting still frees everything as
    before; only cycles among frozen objects are never collected (start-up leaves none that
    matter). With the passes themselves moved into the control cycle's slack
    (:class:`GcSlack`) this is ``Runtime(tune_gc=True)``, which ``rownav serve`` asks
    for; tests, which build many runtimes in one process, do not.
    """
    gc.collect()
    gc.freeze()

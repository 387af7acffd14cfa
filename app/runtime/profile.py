"""Per-cycle timing of the control loop: where a cycle's wall time goes (issue 4 "make bench").

Each cycle the loop marks the end of its phases (``drain``, ``actions``, ``step``, ``bridge``,
``runs``, ``publish``) with :meth:`CycleProfile.mark`; the profile keeps, per phase, the wall
milliseconds in a sliding window, plus for the whole cycle:

* ``work`` -- wall time from the wake-up to the end of the last phase;
* ``cpu`` -- this thread's CPU time over the same stretch (``time.thread_time``);
* ``off_cpu`` = work - cpu: the time the loop thread was runnable but not running -- waiting to
  get the GIL back after a call that released it (lock, queue, ``os.write``, pyserial, pyproj),
  blocked in a write, or preempted by the OS. Under HTTP load this is the GIL convoy;
* ``wake_late`` -- how late the cycle started after its deadline (clock ms, the rate keeper's lag):
  a thread woken from its sleep must win the GIL before it runs a line.

``percentiles()`` gives p50/p99/max per series; ``periods_ms`` (the rate keeper's) make the
``GET /api/debug/loop`` answer that ``rownav bench loop`` prefers over sampling ``/api/status``.
Cost: two ``perf_counter`` and one ``thread_time`` reads per mark, well under 10 us a cycle.
"""

from __future__ import annotations

import gc
import threading
import time
from collections import deque

from app.runtime.clock import percentile

PHASES = ("drain", "actions", "step", "bridge", "runs", "publish")
_TOTALS = ("work", "cpu", "off_cpu", "wake_late")


class CycleProfile:
    def __init__(self, window: int = 600):
        self._series: dict[str, deque[float]] = {k: deque(maxlen=window) for k in PHASES + _TOTALS}
        self._lock = threading.Lock()  # readers (HTTP threads) copy while the loop appends
        self._t0 = self._last = 0.0
        self._cpu0 = 0.0
        self._cycle: dict[str, float] = {}
        self._recent: deque[dict] = deque(maxlen=window)

    def begin(self, wake_late_ms: float) -> None:
        self._t0 = self._last = time.perf_counter()
        self._cpu0 = time.thread_time()
        self._cycle = {"wake_late": wake_late_ms, "at_s": self._t0}

    def mark(self, phase: str) -> None:
        now = time.perf_counter()
        self._cycle[phase] = (now - self._last) * 1000.0
        self._last = now

    def end(self) -> None:
        work_ms = (self._last - self._t0) * 1000.0
        cpu_ms = (time.thread_time() - self._cpu0) * 1000.0
        c = self._cycle
        c["work"], c["cpu"], c["off_cpu"] = work_ms, cpu_ms, max(0.0, work_ms - cpu_ms)
        with self._lock:
            for key in _TOTALS + PHASES:
                if key in c:
                    self._series[key].append(c[key])
            self._recent.append(c)

    def recent(self, n: int) -> list[dict]:
        """The last ``n`` cycles' timings (ms), oldest first."""
        with self._lock:
            return list(self._recent)[-n:] if n > 0 else []

    def percentiles(self) -> dict:
        """``{series: {"p50", "p99", "max"}}`` in milliseconds over the window."""
        with self._lock:
            copies = {k: list(v) for k, v in self._series.items()}
        return {k: {"p50": percentile(v, 50), "p99": percentile(v, 99), "max": max(v) if v else None}
                for k, v in copies.items()}


class GcPauses:
    """Durations of the cyclic garbage collector's passes (``gc.callbacks``), per generation.

    A collection runs in whichever thread triggered it and holds the GIL throughout: a full
    (generation 2) pass over the server's heap stops every thread, the control loop included.
    """

    def __init__(self, window: int = 600):
        self._pauses: dict[int, deque[float]] = {g: deque(maxlen=window) for g in range(3)}
        self.counts = [0, 0, 0]
        self._t0: float | None = None
        self.installed = False

    def install(self) -> None:
        if not self.installed:
            gc.callbacks.append(self._callback)
            self.installed = True

    def uninstall(self) -> None:
        if self.installed:
            try:
                gc.callbacks.remove(self._callback)
            except ValueError:
                pass
            self.installed = False

    def _callback(self, phase: str, info: dict) -> None:
        if phase == "start":
            self._t0 = time.perf_counter()
        elif self._t0 is not None:
            gen = info.get("generation", 2)
            self._pauses[gen].append((time.perf_counter() - self._t0) * 1000.0)
            self.counts[gen] += 1
            self._t0 = None

    def stats(self) -> dict:
        out = {}
        for gen, q in self._pauses.items():
            v = list(q)
            out[f"gen{gen}"] = {"count": self.counts[gen], "p50": percentile(v, 50), "max": max(v) if v else None}
        out["frozen"] = gc.get_freeze_count()
        out["threshold"] = list(gc.get_threshold())
        return out

"""A manual clock for the runtime's tests (the ``app.runtime.clock.Clock`` protocol): ``now()``
is ``t``; ``wait(dt)`` is the sleep, and jumps ``t`` forward by ``dt`` at once."""

from __future__ import annotations


class StepClock:
    def __init__(self, rate: float = 1.0, t0_s: float = 0.0):
        self.rate = rate  # clock seconds per wall second
        self.t = t0_s

    def now(self) -> float:
        return self.t

    def wait(self, dt, stop=None) -> bool:
        self.t += dt
        return False

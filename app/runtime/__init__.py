"""The appliance runtime: the control loop in its own thread, devices or the simulated world,
runs, teleop, status and run records (issue 4). Routes talk to :class:`Runtime` only.

Modules: ``clock`` (monotonic / scaled clocks, rate keeper), ``devices`` (device threads, bridge),
``simworld`` (the simulated world behind pseudo-terminals), ``simstate`` (the simulated pose across
restarts), ``loop`` (the control thread), ``runs`` (run bookkeeping inside it), ``snapshot``
(the status object), ``recorder`` (the database and log-file writer thread), ``runlog`` (CSV and
MCAP files), ``service`` (the Runtime object), ``profile`` (per-cycle timings, collector pauses),
``gcslack`` (the garbage collector run in the control cycle's slack).
"""

from app.runtime.service import Runtime, RuntimeConflict, run_public

__all__ = ["Runtime", "RuntimeConflict", "run_public"]

"""Real-time scheduling for the threads the robot feels: the 10 Hz control loop (and the bridge).

On Linux ``sched_setscheduler(0, ...)`` acts on the calling *thread*, so each thread that wants a
fixed priority calls :func:`make_realtime` itself, first thing. ``SCHED_FIFO`` at a modest
priority (``server.loop_rt_priority``, 10 by default; ROS 2's real-time guides use the same
policy for control threads) lets the loop preempt the HTTP workers, the recorder, the 3-D view
and any other process on the Pi the moment its deadline comes, instead of queueing behind them
for a CFS time slice. The loop sleeps ~99 % of each period, so it cannot starve anyone; the
kernel's RT throttling (95 % by default) is a second fence.

It needs ``CAP_SYS_NICE`` or an ``RLIMIT_RTPRIO`` >= the priority (systemd: ``LimitRTPRIO=20``;
Docker: ``--cap-add SYS_NICE``). Without either the thread keeps ordinary scheduling: that is
logged once and shown in the status (``loop.sched``), never fatal -- the appliance works, only
with more jitter. ``priority = 0`` asks for ordinary scheduling.
"""

from __future__ import annotations

import logging
import os

log = logging.getLogger("rownav.rtsched")

ORDINARY = "SCHED_OTHER"


def make_realtime(priority: int, what: str) -> str:
    """Put the calling thread on ``SCHED_FIFO`` at ``priority`` (1..99); ``0``: leave it alone.

    Returns the policy now in effect, as shown in the status: ``"SCHED_FIFO:10"`` or
    ``"SCHED_OTHER"`` (with the reason it was refused, e.g. ``"SCHED_OTHER (not permitted)"``).
    """
    if priority <= 0:
        return ORDINARY
    setter = getattr(os, "sched_setscheduler", None)
    if setter is None or not hasattr(os, "SCHED_FIFO"):
        return f"{ORDINARY} (no SCHED_FIFO on this system)"
    try:
        setter(0, os.SCHED_FIFO, os.sched_param(priority))
    except PermissionError:
        log.warning("%s: SCHED_FIFO %d not permitted (needs CAP_SYS_NICE or LimitRTPRIO); ordinary "
                    "scheduling, expect more period jitter", what, priority)
        return f"{ORDINARY} (not permitted)"
    except OSError as exc:
        log.warning("%s: SCHED_FIFO %d refused: %s; ordinary scheduling", what, priority, exc)
        return f"{ORDINARY} ({exc.strerror or exc})"
    return f"SCHED_FIFO:{priority}"

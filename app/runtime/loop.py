"""The control thread: one ``nav.pipeline.Pipeline.step`` per 10 Hz cycle on the runtime clock.

Each cycle, in this order (nothing here blocks on I/O except the bridge's serial write):

1. drain the decoded messages (device readers, Feather feedback) into the front end, in arrival
   order; drain the recorder's segment-commit confirmations;
2. apply the queued operator actions (start / pause / resume / abort): the follower is touched by
   this thread only; each action is answered through its future (the API waits a bounded time;
   an action that waited past its deadline is dropped unanswered-as-applied, never applied late);
3. ``Pipeline.step(t, teleop, default)`` (front end -> follower -> safety monitor -> mux), with
   the keyboard (255) and default (20) commands as the service last set them;
4. the mux winner to the bridge (clamps, watchdog) which writes the line;
5. run bookkeeping (:mod:`app.runtime.runs`): every transition is an event with its reason, every
   completed segment a commit request; the cycle's record goes to the recorder queue;
6. publish the immutable status snapshot (serialised later, by its first reader);
7. under ``rownav serve``, run the cyclic garbage collector if a pass is due, in the slack
   before the next deadline (:mod:`app.runtime.gcslack`).

Each phase is timed (:mod:`app.runtime.profile`, ``GET /api/debug/loop``): wall time per phase,
the thread's CPU time, and how late the cycle started.

Any exception inside a cycle is counted and logged, the cycle's command becomes a zero on the
bridge, and the loop goes on (DESIGN.md "any doubt ends in a zero").
"""

from __future__ import annotations

import logging
import threading
import time
from concurrent.futures import Future
from queue import Empty, SimpleQueue
from typing import Any, Callable

from app.runtime.clock import Clock, RateKeeper
from app.runtime.gcslack import GcSlack
from app.runtime.profile import CycleProfile, GcPauses
from app.runtime.rtsched import ORDINARY, make_realtime
from app.runtime.runs import RunBook
from app.runtime.snapshot import Snapshot, datum_block, empty_snapshot, localization_block, make_snapshot, pose_block
from drivers.streams import DecodeErrorRecord
from nav.config import Config
from nav.pipeline import Pipeline
from nav.types import Command

log = logging.getLogger("rownav.loop")
SLOW_STATUS_WALL_S = 0.5  # devices / recorder / ntrip blocks are refreshed at most this often
MIN_GC_SLACK = 0.5  # a collector pass only with at least this share of the period left (a full one took ~50 ms)


class ActionError(Exception):
    """An operator action the loop refuses; ``status`` is the HTTP status the API answers."""

    def __init__(self, status: int, detail: str):
        super().__init__(detail)
        self.status = status
        self.detail = detail


class ControlLoop:
    def __init__(self, cfg: Config, clock: Clock, pipeline: Pipeline, bridge, inbox: SimpleQueue, recorder,
                 *, mode: str, world=None, extra_status: Callable[[float], dict] | None = None,
                 static_status: dict | None = None, gc_in_slack: bool = False):
        self.cfg = cfg
        self.clock = clock
        self.pipeline = pipeline
        self.front_end = pipeline.front_end
        self.bridge = bridge
        self.inbox = inbox
        self.mode = mode
        self.world = world
        self.extra_status = extra_status
        self.static_status = dict(static_status or {})
        self.rate = RateKeeper(clock, cfg.control.common.period_s)
        self.profile = CycleProfile()
        self.gc_pauses = GcPauses()
        # rownav serve: the cyclic collector runs here, after a cycle (app.runtime.gcslack)
        self.gc_slack = GcSlack(MIN_GC_SLACK * cfg.control.common.period_s / clock.rate) if gc_in_slack else None
        self.actions: SimpleQueue = SimpleQueue()
        self.confirmations: SimpleQueue = SimpleQueue()
        self.runs = RunBook(cfg, pipeline, recorder, world)
        self.teleop: Command | None = None  # set by the service (atomic reference swaps)
        self.default: Command | None = None
        self.teleop_holder: str | None = None
        self._snapshot = empty_snapshot(mode)
        self._seq = 0
        self._slow: dict = {}
        self._slow_at = 0.0
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self.sched = ORDINARY  # the control thread's scheduling policy, once it runs (app.runtime.rtsched)
        self.cycle_errors = 0
        self.decode_errors = 0
        self.messages = 0
        self.last_error = ""

    # ------------------------------------------------------------------ thread control

    def start(self) -> None:
        self.gc_pauses.install()
        if self.gc_slack is not None:
            self.gc_slack.install()
        self._thread = threading.Thread(target=self._run, name="rownav-control", daemon=True)
        self._thread.start()

    def stop(self, timeout_s: float = 2.0) -> None:
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout_s)
        if self.gc_slack is not None:
            self.gc_slack.uninstall()
        self.gc_pauses.uninstall()

    @property
    def snapshot(self) -> Snapshot:
        return self._snapshot

    def submit(self, name: str, timeout_wall_s: float, **payload: Any) -> Future:
        """Queue an operator action; the future gets the loop's answer (or ActionError)."""
        fut: Future = Future()
        self.actions.put((name, payload, fut, time.monotonic() + timeout_wall_s))
        return fut

    def on_commit(self, run_id: int, segments_done: int, token: int) -> None:
        """Recorder thread: a segment commit is in the database."""
        self.confirmations.put((run_id, segments_done, token))

    # ------------------------------------------------------------------ the loop

    def _run(self) -> None:
        self.sched = make_realtime(self.cfg.server.loop_rt_priority, "control loop")
        while True:
            t = self.rate.wait(self._stop)
            if t is None:
                return
            try:
                self.cycle(t)
            except Exception as exc:  # noqa: BLE001 - the loop must survive; the robot must stop
                self.cycle_errors += 1
                self.last_error = f"{type(exc).__name__}: {exc}"
                log.exception("control cycle failed")
                try:
                    self.bridge.send(0.0, 0.0, t)
                except Exception:  # noqa: BLE001
                    log.exception("zero command after a failed cycle")
            if self.gc_slack is not None:
                self.gc_slack.after_cycle(self.rate.slack_wall_s())

    def cycle(self, t: float) -> None:
        prof = self.profile
        prof.begin(self.rate.lag_ms)
        self._drain_inbox()
        while True:
            try:
                run_id, done, token = self.confirmations.get_nowait()
            except Empty:
                break
            self.runs.confirmed(run_id, done, token)
        prof.mark("drain")
        self._actions(t)
        prof.mark("actions")
        teleop, default = self.teleop, self.default  # one read: the status shows what was arbitrated
        cyc = self.pipeline.step(t, teleop, default)
        prof.mark("step")
        cmd = cyc.command
        self.bridge.send(cmd.v_mps, cmd.w_radps, t)
        prof.mark("bridge")
        self.runs.after_step(cyc, t)
        prof.mark("runs")
        self._publish(cyc, t, teleop, default)
        prof.mark("publish")
        prof.end()

    def _drain_inbox(self) -> None:
        feed = self.front_end.feed
        while True:
            try:
                item = self.inbox.get_nowait()
            except Empty:
                return
            if isinstance(item, DecodeErrorRecord):
                self.decode_errors += 1
                continue
            self.messages += 1
            try:
                feed(item)
            except Exception as exc:  # noqa: BLE001 - a front-end bug must not stop the loop
                self.cycle_errors += 1
                self.last_error = f"front end feed: {type(exc).__name__}: {exc}"

    def _actions(self, t: float) -> None:
        now_wall = time.monotonic()
        while True:
            try:
                name, payload, fut, deadline = self.actions.get_nowait()
            except Empty:
                return
            if now_wall > deadline or not fut.set_running_or_notify_cancel():
                if not fut.done():
                    fut.set_exception(ActionError(503, f"{name}: the control loop answered too late; nothing was done"))
                continue
            try:
                fut.set_result(self.runs.action(name, t, **payload))
            except ActionError as exc:
                fut.set_exception(exc)
            except Exception as exc:  # noqa: BLE001 - report, never crash the loop
                log.exception("action %s failed", name)
                fut.set_exception(ActionError(500, f"{name} failed: {type(exc).__name__}: {exc}"))

    # ------------------------------------------------------------------ status

    def _publish(self, cyc, t: float, teleop: Command | None, default: Command | None) -> None:
        fe = self.front_end
        state = cyc.state
        problems = self.pipeline.monitor.reasons(state, t)
        projection = fe.datum.projection if fe.datum.is_set else None
        res = cyc.follower
        cmd = cyc.command
        now_wall = time.monotonic()
        if now_wall - self._slow_at >= SLOW_STATUS_WALL_S or not self._slow:
            self._slow_at = now_wall
            self._slow = self.extra_status(t) if self.extra_status is not None else {}
        bridge = self.bridge.status(t)
        feedback = {k: bridge.get(k) for k in ("chassis_state", "measured_v", "measured_w", "feedback_age_s")}
        data = {
            "mode": self.mode,
            **self.runs.status_fields(),
            "pose": pose_block(state, projection),
            "errors": {"e_y": None if res is None else res.e_y_m, "e_psi": None if res is None else res.e_psi_rad},
            "localization": localization_block(fe, problems, t),
            "command": {"v": cmd.v_mps, "w": cmd.w_radps, "source": cmd.source},
            "navigation": None if res is None else {"v": res.v_mps, "w": res.w_radps, "phase": res.phase,
                                                    "controller": res.controller},
            "datum": datum_block(fe),
            "loop": {**self.rate.stats(), "sched": self.sched, "bridge_sched": getattr(self.bridge, "sched", None),
                     "cycle_errors": self.cycle_errors, "messages": self.messages,
                     "decode_errors": self.decode_errors, "last_error": self.last_error,
                     "clock_skipped_s": getattr(self.clock, "skipped_s", 0.0),
                     "clock_skips": getattr(self.clock, "skips", 0)},
            "bridge": bridge,
            "feather": feedback,
            "teleop": {"held": self.teleop_holder is not None, "stamp_s": None if teleop is None else teleop.stamp_s},
            "default_command": None if default is None else {
                "v": default.v_mps, "w": default.w_radps, "stamp_s": default.stamp_s},
            "t_s": t,
            **self.static_status,
            **self._slow,
        }
        if self.world is not None:
            data["sim"] = self.runs.sim_status(projection)
        self._seq += 1
        self._snapshot = make_snapshot(self._seq, t, data)

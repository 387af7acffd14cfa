"""``rownav serve --sim``: the simulated world in its own thread, behind pseudo-terminals.

The world (:class:`app.simbytes.SimBytes`: plant, receivers, IMU, Feather firmware) runs on the
runtime's scaled clock and speaks real bytes into one pseudo-terminal per device (``os.openpty``).
The appliance opens the slave ends through pyserial exactly as it opens ``/dev/ttyUSB0`` on the
robot: the real device readers, decoders, configuration sequences and the real bridge are in the
loop. What the host writes (Feather command lines, UM982 commands, HWT905 configuration frames)
is read from the masters and handed to the world with its arrival time.

The thread wakes when the host writes (select on the masters) and at least every
``sim.world_step_s`` of simulated time (>= 100 Hz); the plant itself integrates on its fixed
grid (``sim.plant.rate_hz``) whatever the wake-up pattern, and the Feather firmware's CAN ticks
are honoured inside ``SimBytes.advance_until``. A device whose host does not read loses the bytes
that do not fit the pty buffer (counted), as a UART would.

Everything that touches the world runs in this thread: API calls (faults, pose) are queued as
functions and answered through futures; truth is published as immutable tuples.
"""

from __future__ import annotations

import collections
import errno
import logging
import os
import select
import threading
import time
import tty
from concurrent.futures import Future
from dataclasses import dataclass
from queue import Empty, SimpleQueue
from typing import Callable

from app.runtime.clock import Clock
from app.runtime.simstate import PoseStore, SavedPose
from app.simbytes import SimBytes
from drivers.errors import DecodeError
from drivers.feather import decode_command
from nav.config import Config

log = logging.getLogger("rownav.simworld")
_HISTORY = 400  # truth samples kept for interpolation (>= 2 s at the world step)
STUCK_READER_WALL_S = 2.0  # wall s: a chunk unread this long no longer holds the clock back (dead reader)
# ports whose reader paces the clock (the Feather's feedback, read by the bridge thread, does not)
PACED_PORTS = ("gnss", "imu", "um982")


@dataclass(frozen=True, slots=True)
class Truth:
    """The simulated chassis reference point at world time ``t_s`` (sim-world ENU frame)."""

    t_s: float
    x_m: float
    y_m: float
    psi_rad: float
    v_mps: float
    w_radps: float
    chassis_state: str


class _Pty:
    def __init__(self, port: str):
        self.port = port
        self.master, self.slave = os.openpty()
        tty.setraw(self.slave)  # no echo, no line discipline, before anyone opens it
        os.set_blocking(self.master, False)
        self.path = os.ttyname(self.slave)
        self.bytes_out = 0
        self.dropped_out = 0
        self.bytes_in = 0
        self.paced = False  # a host reader's byte count paces the clock (SimWorld.pace_by): keep _unread
        self._unread: collections.deque[tuple[float, int]] = collections.deque()  # (chunk time, bytes_out after it)

    def forget_unread(self) -> None:
        self._unread.clear()

    def oldest_unread_s(self, consumed: int) -> float | None:
        """World time of the oldest chunk not yet read, given the bytes the host's reader has read
        from the slave so far (None: all read). The reader's own count is exact; the kernel's
        FIONREAD is not (bytes still in the pty's flip buffer are missing from it)."""
        q = self._unread
        while q and q[0][1] <= consumed:
            q.popleft()
        return q[0][0] if q else None

    def write(self, data: bytes, t_s: float | None = None) -> None:
        try:
            n = os.write(self.master, data)
        except BlockingIOError:
            n = 0
        except OSError as exc:
            if exc.errno not in (errno.EIO, errno.EAGAIN):
                raise
            n = 0
        self.bytes_out += n
        self.dropped_out += len(data) - n
        if n and t_s is not None and self.paced:  # trimmed by oldest_unread_s at every pacing step
            self._unread.append((t_s, self.bytes_out))

    def read(self) -> bytes:
        try:
            data = os.read(self.master, 4096)
        except (BlockingIOError, InterruptedError):
            return b""
        except OSError as exc:
            if exc.errno == errno.EIO:  # no slave open at the moment
                return b""
            raise
        self.bytes_in += len(data)
        return data

    def close(self) -> None:
        for fd in (self.master, self.slave):
            try:
                os.close(fd)
            except OSError:
                pass


class _FeatherTap:
    """What the host's bridge wrote to the Feather, parsed (for status and the e2e latency test)."""

    def __init__(self) -> None:
        self._buf = b""
        self.v_mps = 0.0
        self.w_radps = 0.0
        self.t_s: float | None = None
        self.zero_since_s: float | None = None
        self.lines = 0

    def feed(self, data: bytes, t_s: float) -> None:
        *lines, self._buf = (self._buf + data).split(b"\n")
        self._buf = self._buf[-256:]
        for line in lines:
            try:
                v, w = decode_command(line)
            except DecodeError:
                continue
            self.lines += 1
            zero = v == 0.0 and w == 0.0
            if zero and self.zero_since_s is None:
                self.zero_since_s = t_s
            elif not zero:
                self.zero_since_s = None
            self.v_mps, self.w_radps, self.t_s = v, w, t_s

    def status(self) -> dict:
        return {"v": self.v_mps, "w": self.w_radps, "t_s": self.t_s, "zero_since_s": self.zero_since_s,
                "lines": self.lines}


class SimWorld:
    """The world thread. ``slave_path(port)`` is what the device readers open."""

    def __init__(self, cfg: Config, clock: Clock, pose_store: PoseStore | None = None, seed: int | None = None):
        self.cfg = cfg
        self.clock = clock
        self.sb = SimBytes(cfg, seed=seed)
        self.world = self.sb.world
        self.pose_store = pose_store
        self.restored = False
        saved = pose_store.load() if pose_store is not None else None
        if saved is not None:
            self.world.set_pose_geo(saved.lat_deg, saved.lon_deg, saved.psi_rad)
            self.restored = True
        self.ptys = {port: _Pty(port) for port in self.world.ports}
        self._by_fd = {p.master: p for p in self.ptys.values()}
        self._calls: SimpleQueue = SimpleQueue()
        self._history: collections.deque[tuple[float, float, float]] = collections.deque(maxlen=_HISTORY)
        self._t_offset_s = clock.now()  # world time 0 = the clock at construction
        self._truth = self._read_truth()
        self._last_emit_s: dict[str, float] = {}
        self.feather = _FeatherTap()
        # paced port -> (open generation, bytes read) of its host reader (SimWorld.pace_by)
        self._readers: dict[str, Callable[[], tuple[int, int]]] = {}
        self._pace_base: dict[str, tuple[int, int]] = {}  # port -> (generation, bytes_out - read at that open)
        self._held: dict[str, tuple[float, float]] = {}  # port -> (oldest unread chunk's time, wall time first seen)
        self._next_save_s = 0.0
        self.errors = 0
        self.last_error = ""

    # ------------------------------------------------------------------ API (any thread)

    def slave_path(self, port: str) -> str:
        return self.ptys[port].path

    def pace_by(self, port: str, read_count: Callable[[], tuple[int, int]]) -> None:
        """Let the host reader of ``port`` hold the clock back while it has not read what the world
        wrote (``_pace_time``); ``read_count()`` is its transport's ``(generation, bytes_in)``,
        with generation -1 while its port is closed (lost, reopening): a closed port holds nothing.
        Only for the receiver ports and a clock that can be paced; any other port keeps no record
        of unread bytes."""
        if port in PACED_PORTS and port in self.ptys and hasattr(self.clock, "pace"):
            self._readers[port] = read_count
            self.ptys[port].paced = True

    def call(self, fn: Callable[[SimBytes], object]) -> Future:
        """Run ``fn(simbytes)`` in the world thread at its next wake-up; the result via the future."""
        fut: Future = Future()
        self._calls.put((fn, fut))
        return fut

    def world_time(self, t_clock_s: float) -> float:
        return t_clock_s - self._t_offset_s

    def clock_time(self, t_world_s: float) -> float:
        return t_world_s + self._t_offset_s

    @property
    def truth(self) -> Truth:
        return self._truth

    def truth_xy_at(self, t_clock_s: float) -> tuple[float, float] | None:
        """Sim-world (x, y) at clock time ``t_clock_s``, linear between the thread's samples."""
        hist = list(self._history)
        if not hist:
            return None
        t = self.world_time(t_clock_s)
        if t <= hist[0][0]:
            return hist[0][1], hist[0][2]
        for (t0, x0, y0), (t1, x1, y1) in zip(reversed(hist[:-1]), reversed(hist[1:])):
            if t0 <= t <= t1:
                a = 0.0 if t1 <= t0 else (t - t0) / (t1 - t0)
                return x0 + a * (x1 - x0), y0 + a * (y1 - y0)
        return hist[-1][1], hist[-1][2]

    def status(self) -> dict:
        tr = self._truth
        return {
            "t_s": self.clock_time(tr.t_s),
            "faults": self.sb.faults.manual.as_dict(),
            "truth_world": {"x": tr.x_m, "y": tr.y_m, "psi": tr.psi_rad, "v": tr.v_mps, "w": tr.w_radps,
                            "chassis_state": tr.chassis_state},
            "feather_rx": self._tap_status(),
            "last_emit_s": {p: self.clock_time(t) for p, t in self._last_emit_s.items()},
            "ports": {p.port: {"path": p.path, "bytes_out": p.bytes_out, "dropped_out": p.dropped_out,
                               "bytes_in": p.bytes_in} for p in self.ptys.values()},
            "restored_pose": self.restored,
            "pose_saves": 0 if self.pose_store is None else self.pose_store.saves,
            "errors": self.errors,
        }

    def _tap_status(self) -> dict:
        st = self.feather.status()
        for key in ("t_s", "zero_since_s"):
            if st[key] is not None:
                st[key] = self.clock_time(st[key])
        return st

    # ------------------------------------------------------------------ the thread

    def _read_truth(self) -> Truth:
        tp = self.world.truth()
        return Truth(tp.t_s, tp.x_m, tp.y_m, tp.psi_rad, tp.v_mps, tp.w_radps, tp.chassis_state)

    def _run_calls(self) -> None:
        while True:
            try:
                fn, fut = self._calls.get_nowait()
            except Empty:
                return
            if not fut.set_running_or_notify_cancel():
                continue
            try:
                fut.set_result(fn(self.sb))
            except Exception as exc:  # noqa: BLE001 - the caller gets it through the future
                fut.set_exception(exc)
        # (pose changes show up in the next truth sample)

    def step(self, t_clock_s: float) -> None:
        """One wake-up: calls, host bytes, world advance, bytes out, truth, pose save."""
        t = self.world_time(t_clock_s)
        self._run_calls()
        self._observe_opens()  # before this step's writes: they are after any open seen here
        for chunk in self.sb.advance_until(max(t, self.sb.t_s)):
            self.ptys[chunk.port].write(chunk.data, chunk.t_s)
            self._last_emit_s[chunk.port] = chunk.t_s
        for p in self.ptys.values():
            data = p.read()
            if data:
                self.sb.write(p.port, data, self.sb.t_s)
                if p.port == "feather":
                    self.feather.feed(data, self.sb.t_s)
        truth = self._read_truth()
        self._truth = truth
        pace = getattr(self.clock, "pace", None)
        if pace is not None:
            pace(self.clock_time(self._pace_time()))
        self._history.append((truth.t_s, truth.x_m, truth.y_m))
        if self.pose_store is not None and truth.t_s >= self._next_save_s:
            self._next_save_s = truth.t_s + self.cfg.sim.pose_save_period_s
            self.save_pose()

    def _observe_opens(self) -> None:
        """At a reader's new open ``generation``, count what the world has written so far as
        consumed (pyserial's open emptied the input buffer) and forget the unread chunks."""
        for port, probe in self._readers.items():
            p = self.ptys[port]
            generation, read = probe()
            base = self._pace_base.get(port)
            if base is None or base[0] != generation:
                self._pace_base[port] = (generation, p.bytes_out - read)
                p.forget_unread()

    def _pace_time(self) -> float:
        """How far the clock may count the world as done: its own time, held back to the oldest
        chunk a device reader has not read yet (a starved reader would otherwise see its bytes
        arrive late and the loop stale data).

        Three things must not freeze the simulation (the clock never runs ``sim.max_clock_lead_s``
        past this time, so a hold that never ends stops everyone's time for good):
        - a (re)open: pyserial empties the input buffer when it opens a port, so what the world
          wrote before the reader's open is never read. At each new open ``generation`` the bytes
          written so far count as consumed, and the record of unread chunks starts afresh
          (``_observe_opens``, before each step's writes);
        - a reader whose port is closed (lost, waiting out its reopen back-off, which runs on this
          very clock) holds nothing;
        - a dead reader: a chunk left unread for ``STUCK_READER_WALL_S`` of wall time no longer
          holds the clock (the robot then stops for stale localization, as on the robot).
        """
        now = self.sb.t_s
        t = now
        wall = time.monotonic()
        for port, probe in self._readers.items():
            base = self._pace_base.get(port)
            if base is None or base[0] < 0:
                continue  # its reader's port is closed: time passes, as on the robot
            oldest = self.ptys[port].oldest_unread_s(probe()[1] + base[1])
            if oldest is None:
                self._held.pop(port, None)
                continue
            held = self._held.get(port)
            if held is None or held[0] != oldest:
                held = (oldest, wall)
                self._held[port] = held
            if wall - held[1] < STUCK_READER_WALL_S:
                t = min(t, oldest)
        return t

    def save_pose(self) -> None:
        if self.pose_store is None:
            return
        tr = self._truth
        lat, lon = self.world.projection.to_geo(tr.x_m, tr.y_m)
        self.pose_store.save(SavedPose(lat, lon, tr.psi_rad, tr.t_s))

    def run(self, stop: threading.Event) -> None:
        step_s = self.cfg.sim.world_step_s
        fds = list(self._by_fd)
        try:
            while not stop.is_set():
                try:
                    self.step(self.clock.now())
                except Exception as exc:  # noqa: BLE001 - keep the world alive, report it
                    self.errors += 1
                    self.last_error = f"{type(exc).__name__}: {exc}"
                    log.exception("sim world step failed")
                try:
                    select.select(fds, [], [], step_s / self.clock.rate)
                except (OSError, ValueError):
                    stop.wait(step_s / self.clock.rate)
        finally:
            self.save_pose()

    def close(self) -> None:
        for p in self.ptys.values():
            p.close()

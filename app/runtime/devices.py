"""The appliance's devices and their threads: hardware ports, or the simulated world behind ptys.

One thread per device reader (``drivers.device``): it reads its port, decodes with the real stream
decoder, stamps every message with the runtime clock at arrival and puts it on one inbox queue
that the control loop drains each cycle. Hardware: the ports named in ``receivers.*`` for the
configured front end (Reach RS3 + HWT905, or UM982), plus the NTRIP client thread for the dual
set-up when ``ntrip.enabled``. Simulation: the same readers open the slave ends of the simulated
world's pseudo-terminals (:mod:`app.runtime.simworld`), whose thread is started here too.

The Feather bridge (:class:`BridgeIO`): the control loop hands it each cycle's command and it
writes the line at once (the one I/O the control thread does, without waiting for it to drain); its own
thread reads the Feather's feedback as it arrives and polls the bridge every
``safety.bridge.watchdog_check_s`` when the loop has not, so a stalled control thread still ends
in zero lines after ``safety.bridge.watchdog_s`` (0.6 s, paper Sec. Safety), with the Feather's
0.75 s firmware watchdog behind it. Feedback lines go to the same inbox (the front ends' heading
check uses the measured speed). At shutdown the bridge writes its final zero.
"""

from __future__ import annotations

import logging
import threading
from queue import SimpleQueue
from typing import Callable

from app.runtime.clock import Clock
from app.runtime.rtsched import ORDINARY, make_realtime
from app.runtime.simstate import PoseStore
from drivers import device as devmod
from drivers.bridge import Bridge, BridgeRunner
from drivers.feather import FeatherDecoder
from drivers.transport import SerialTransport
from nav.config import Config

log = logging.getLogger("rownav.devices")
READER_WAIT_S = 0.02  # wall: a reader sleeps in select at most this long between passes


class BridgeIO:
    """The bridge runner with one lock around every tick + write + read, used by two threads.

    The control thread's :meth:`send` only writes the line (the transport is built with
    ``drain=False``: no ``tcdrain`` after the write) and reads nothing. Each system call lets go
    of the GIL, and under HTTP load each one cost the control thread up to a GIL switch interval
    or more to get it back (``rownav bench loop``: bridge phase p99 15-90 ms, with a read and a
    drain in it). The Feather's feedback is read by the bridge thread
    (:meth:`watchdog`), which sleeps in ``select`` on the port until bytes arrive and stamps them
    at arrival; it also polls the bridge when the loop has not for a check period.
    """

    def __init__(self, runner: BridgeRunner, clock: Clock, check_s: float, rt_priority: int = 0):
        self.runner = runner
        self.clock = clock
        self.check_s = check_s
        self.rt_priority = rt_priority  # the bridge thread's SCHED_FIFO priority (the control loop's)
        self.sched = ORDINARY
        self._lock = threading.Lock()
        self._last_poll_s: float | None = None
        self.watchdog_polls = 0
        self.closed = False

    def send(self, v_mps: float, w_radps: float, t_s: float) -> bytes:
        """Offer this cycle's command and write what the bridge says now (clamped line or zero)."""
        with self._lock:
            if self.closed:
                return b""
            self.runner.submit(v_mps, w_radps, t_s)
            out = self.runner.poll(t_s, read_feedback=False)
            self._last_poll_s = t_s
            return out

    def watchdog(self, stop: threading.Event) -> None:
        """The bridge thread: read feedback as it arrives; poll when the control loop has not for
        a check period (the loop may be stalled). Sleeps in ``select`` on the port (at most one
        check period, wall), so a silent Feather still gets its watchdog checks on time."""
        # the loop's priority: it shares the lock with the loop's send (no priority inversion)
        self.sched = make_realtime(self.rt_priority, "bridge thread")
        transport = self.runner.transport
        while not stop.is_set():
            transport.wait_readable(self.check_s / self.clock.rate)
            if stop.is_set() or not self.watchdog_step(self.clock.now()):
                return

    def watchdog_step(self, now: float) -> bool:
        """One pass at ``now``: read the feedback waiting, and poll the bridge if nobody did for
        ``check_s``; False once closed."""
        with self._lock:
            if self.closed:
                return False
            self.runner.read_feedback(now)
            if self._last_poll_s is None or now - self._last_poll_s >= self.check_s - 1e-6:
                self.runner.poll(now, read_feedback=False)
                self._last_poll_s = now
                self.watchdog_polls += 1
            return True

    def close(self) -> None:
        """The final zero line (orderly shutdown), then the port is closed."""
        with self._lock:
            if self.closed:
                return
            self.closed = True
            self.runner.shutdown()

    def status(self, t_s: float) -> dict:
        st = self.runner.status(t_s)
        st["watchdog_polls"] = self.watchdog_polls
        st["port"] = getattr(self.runner.transport, "url", getattr(self.runner.transport, "name", ""))
        return st


class Devices:
    """Readers, optional NTRIP client, the bridge and (in simulation) the world, with threads."""

    def __init__(self, cfg: Config, clock: Clock, readers: list, bridge: BridgeIO, inbox: SimpleQueue,
                 ntrip=None, world=None):
        self.cfg = cfg
        self.clock = clock
        self.readers = readers
        self.bridge = bridge
        self.inbox = inbox
        self.ntrip = ntrip
        self.world = world
        self._stop = threading.Event()
        self._bridge_stop = threading.Event()
        self._threads: list[threading.Thread] = []

    @property
    def mode(self) -> str:
        return "sim" if self.world is not None else "hardware"

    def _thread(self, name: str, target: Callable, *args) -> None:
        th = threading.Thread(target=target, args=args, name=f"rownav-{name}", daemon=True)
        th.start()
        self._threads.append(th)

    def start(self) -> None:
        now = self.clock.now
        if self.world is not None:
            self._thread("sim-world", self.world.run, self._stop)
        for reader in self.readers:
            self._thread(f"dev-{reader.name}", reader.run, self._stop, self.inbox.put, now, READER_WAIT_S)
        if self.ntrip is not None:
            self._thread("ntrip", self.ntrip.run, self._stop, now)
        self._thread("bridge-watchdog", self.bridge.watchdog, self._bridge_stop)

    def stop(self, timeout_s: float = 2.0) -> None:
        """Final zero on the bridge first (the loop has stopped), then readers, NTRIP, world."""
        self._bridge_stop.set()
        self.bridge.close()
        self._stop.set()
        for th in self._threads:
            th.join(timeout_s)
        if self.ntrip is not None:
            self.ntrip.close()
        if self.world is not None:
            self.world.close()

    def status(self, t_s: float) -> dict:
        out = {"devices": {r.name: _safe(r.status, t_s) for r in self.readers}}
        out["ntrip"] = _safe(self.ntrip.status, t_s) if self.ntrip is not None else {"enabled": False}
        return out

    def ports(self) -> dict:
        """Port URL and baud of every device (provenance)."""
        out = {}
        for r in self.readers:
            tr = r.transport
            out[r.name] = {"url": getattr(tr, "url", tr.name), "baud": getattr(tr, "baud", None)}
        tr = self.bridge.runner.transport
        out["feather"] = {"url": getattr(tr, "url", tr.name), "baud": getattr(tr, "baud", None)}
        return out


def _safe(fn, *args) -> dict:
    try:
        return fn(*args)
    except Exception as exc:  # noqa: BLE001 - status must never take the loop down
        return {"error": f"{type(exc).__name__}: {exc}"}


def _serial(port_cfg, url: str | None, clock: Clock, name: str, **kw) -> SerialTransport:
    return SerialTransport(url or port_cfg.url, port_cfg.baud, reopen_backoff_min_s=port_cfg.reopen_backoff_min_s,
                           reopen_backoff_max_s=port_cfg.reopen_backoff_max_s, clock=clock.now, name=name, **kw)


def build_devices(cfg: Config, clock: Clock, *, sim: bool, pose_store: PoseStore | None = None,
                  seed: int | None = None) -> Devices:
    """Devices for ``cfg.localization.source``: hardware ports, or ptys of a new simulated world."""
    inbox: SimpleQueue = SimpleQueue()
    world = None
    url: Callable[[str], str | None] = lambda _port: None  # noqa: E731 - hardware: the configured URL
    if sim:
        from app.runtime.simworld import SimWorld

        world = SimWorld(cfg, clock, pose_store, seed)
        url = world.slave_path
    rc = cfg.receivers
    readers = []
    ntrip = None
    if cfg.localization.source == "single":
        readers.append(devmod.rs3_device(cfg, clock=clock.now, transport=_serial(rc.gnss, url("gnss"), clock, "gnss")))
        readers.append(devmod.hwt905_device(cfg, clock=clock.now, transport=_serial(rc.imu, url("imu"), clock, "imu")))
    else:
        um982 = devmod.um982_device(cfg, clock=clock.now, transport=_serial(rc.um982, url("um982"), clock, "um982"))
        readers.append(um982)
        if cfg.ntrip.enabled and not sim:
            from drivers.ntrip import NtripClient

            ntrip = NtripClient(cfg.ntrip, um982.write_corrections, um982.latest_gga_sentence)
    if world is not None:  # the world paces its clock by what each reader has read
        for reader in readers:
            world.pace_by(reader.name, lambda tr=reader.transport: (tr.generation if tr.connected else -1, tr.bytes_in))
    b = cfg.safety.bridge
    # the control thread writes the command line: one non-blocking write, never a wait (BridgeIO)
    feather = _serial(rc.feather, url("feather"), clock, "feather", drain=False)
    runner = BridgeRunner(Bridge(b), feather, FeatherDecoder(), on_feedback=inbox.put)
    return Devices(cfg, clock, readers, BridgeIO(runner, clock, b.watchdog_check_s, cfg.server.loop_rt_priority), inbox, ntrip, world)

"""Device readers: a transport + a stream decoder -> ``nav.messages`` with host arrival times.

One reader per port (Reach RS3 NMEA, HWT905 binary, UM982 NMEA + Unicore). ``poll(t_s)`` does
one non-blocking pass -- write what is due (start-up configuration, queued RTCM corrections),
read what is waiting, decode it with the arrival time ``t_s`` -- and returns messages and
``DecodeErrorRecord``s; it never raises. ``run(stop_event, sink, clock)`` loops it for the app's
device thread, sleeping in the transport until bytes arrive. No thread is started here.

On every (re)open of the port (``transport.generation`` changes) the decoder is replaced
(a line cut by the loss must not glue onto new bytes) and the start-up configuration, if
any, is sent again: UM982 commands from ``drivers.unicore.startup_commands`` one at a time,
each waiting for the receiver's ``$command,...,response: OK`` reply up to
``receivers.config_reply_timeout_s`` (a reply the receiver may omit is optional; a missing
required reply or a rejection marks the configuration failed and SAVECONFIG is skipped); HWT905
unlock/rate/save frames 0.1 s apart (no replies on that protocol).
"""

from __future__ import annotations

import collections
import logging
import threading
import time
from dataclasses import dataclass
from typing import Callable

from drivers import hwt905, nmea, unicore
from drivers.errors import ConfigureError, TransportError
from drivers.streams import DecodeErrorRecord, make_decoder
from drivers.transport import SerialTransport
from nav.messages import Gga

log = logging.getLogger(__name__)

HWT905_GAP_S = 0.1  # the sensor needs ~0.1 s after each configuration write (notes §4.2)
UM982_GAP_S = 0.03  # pause after each Unicore command (notes §2.2)
READ_BYTES = 4096


@dataclass(frozen=True)
class ConfigStep:
    """One start-up write. ``reply``: None (no reply on this protocol) or the Unicore command whose
    reply is awaited; ``required``: silence is a failure; ``save``: skipped after a failure."""

    data: bytes
    label: str
    reply: unicore.UnicoreCommand | None = None
    required: bool = False
    save: bool = False
    gap_s: float = 0.0


class ConfigSequence:
    """Sends steps one at a time on the caller's clock; fed the decoded items to see replies."""

    def __init__(self, steps: list[ConfigStep], reply_timeout_s: float):
        self.steps = list(steps)
        self.reply_timeout_s = reply_timeout_s
        self._i = 0
        self._sent_t_s: float | None = None
        self._not_before_t_s = 0.0
        self.failed: list[str] = []
        self.notes: list[str] = []

    @property
    def done(self) -> bool:
        return self._i >= len(self.steps)

    @property
    def state(self) -> str:
        if not self.done:
            return f"configuring ({self._i}/{len(self.steps)})"
        return "failed: " + "; ".join(self.failed) if self.failed else "configured"

    def on_items(self, items: list) -> None:
        if self.done or self._sent_t_s is None:
            return
        step = self.steps[self._i]
        if step.reply is None:
            return
        for item in items:
            if not isinstance(item, unicore.CommandReply):
                continue
            try:
                verdict = unicore.check_reply(item, step.reply)
            except ConfigureError as exc:
                self.failed.append(str(exc))
                self._advance(item.t_s, step)
                return
            if verdict:
                self._advance(item.t_s, step)
                return

    def _advance(self, t_s: float, step: ConfigStep) -> None:
        self._i += 1
        self._sent_t_s = None
        self._not_before_t_s = t_s + step.gap_s

    def due_write(self, t_s: float) -> bytes | None:
        """The next bytes to send now, if any; handles reply time-outs."""
        while not self.done:
            step = self.steps[self._i]
            if self._sent_t_s is not None:
                waiting_reply = step.reply is not None and t_s - self._sent_t_s < self.reply_timeout_s
                if waiting_reply or (step.reply is None and t_s < self._not_before_t_s):
                    return None
                if step.reply is not None:  # timed out
                    if step.required:
                        self.failed.append(f"no reply to {step.label!r} within {self.reply_timeout_s} s")
                    else:
                        self.notes.append(f"no reply to {step.label!r} (optional)")
                    self._advance(t_s, step)
                else:
                    self._i += 1
                    self._sent_t_s = None
                continue
            if t_s < self._not_before_t_s:
                return None
            if step.save and self.failed:
                self.notes.append(f"skipped {step.label!r} after a failure")
                self._i += 1
                continue
            self._sent_t_s = t_s
            if step.reply is None:
                self._not_before_t_s = t_s + step.gap_s
            return step.data
        return None


class DeviceReader:
    """``make_decoder()`` returns a fresh stream decoder (``feed(data, t_s) -> list``);
    ``make_config()`` a fresh :class:`ConfigSequence` or None."""

    def __init__(
        self,
        name: str,
        transport,
        make_decoder: Callable[[], object],
        make_config: Callable[[], ConfigSequence | None] | None = None,
    ):
        self.name = name
        self.transport = transport
        self._make_decoder = make_decoder
        self._make_config = make_config
        self.decoder = make_decoder()
        self.config: ConfigSequence | None = None
        self._generation = None
        self.bytes_in = 0
        self.messages = 0
        self.errors = 0
        self.transport_errors = 0
        self.last_message_t_s: float | None = None
        self.last_error = ""

    def __repr__(self) -> str:
        return f"{type(self).__name__}({self.name!r}, {self.transport!r})"

    # ------------------------------------------------------------------ one pass

    def poll(self, t_s: float) -> list:
        """Write what is due, read what is waiting, decode it at ``t_s``. Never raises."""
        try:
            data = self.transport.read(READ_BYTES)
        except TransportError as exc:
            self._transport_error(exc)
            return []
        self._on_open_check(t_s)
        self._write_due(t_s)
        if not data:
            return []
        self.bytes_in += len(data)
        items = self.decoder.feed(data, t_s)
        if self.config is not None:
            self.config.on_items(items)
            self._write_due(t_s)
        out = []
        for item in items:
            if isinstance(item, DecodeErrorRecord):
                self.errors += 1
                self.last_error = item.error
                out.append(item)
            elif isinstance(item, unicore.CommandReply):
                continue  # consumed by the configuration sequence
            else:
                self.messages += 1
                self.last_message_t_s = t_s
                self._on_message(item)
                out.append(item)
        return out

    def _on_open_check(self, t_s: float) -> None:
        gen = getattr(self.transport, "generation", None)
        if not self.transport.connected or gen == self._generation:
            return
        self._generation = gen
        self.decoder = self._make_decoder()
        self.config = self._make_config() if self._make_config is not None else None
        log.info("%s: port open (generation %s)%s", self.name, gen, ", configuring" if self.config else "")

    def _write_due(self, t_s: float) -> None:
        if self.config is None or not self.transport.connected:
            return
        data = self.config.due_write(t_s)
        if data:
            self._write(data)
        if self.config.done and self.config.failed:
            if self.last_error != self.config.state:
                log.warning("%s: %s", self.name, self.config.state)
                self.last_error = self.config.state

    def _write(self, data: bytes) -> bool:
        try:
            self.transport.write(data)
        except TransportError as exc:
            self._transport_error(exc)
            return False
        return True

    def _transport_error(self, exc: TransportError) -> None:
        self.transport_errors += 1
        self.last_error = str(exc)
        log.warning("%s: %s", self.name, exc)

    def _on_message(self, msg) -> None:
        """Hook for subclasses (the UM982 keeps the latest GGA)."""

    # ------------------------------------------------------------------ loop, status

    def run(self, stop_event: threading.Event, sink: Callable[[object], None], clock: Callable[[], float] = time.monotonic,
            wait_s: float = 0.02) -> None:
        """Poll until ``stop_event``; each message (and error record) goes to ``sink``."""
        try:
            while not stop_event.is_set():
                for item in self.poll(clock()):
                    sink(item)
                self.transport.wait_readable(wait_s)
        finally:
            self.transport.close()

    def status(self, t_s: float) -> dict:
        age = None if self.last_message_t_s is None else t_s - self.last_message_t_s
        return {
            "name": self.name,
            "connected": self.transport.connected,
            "bytes": self.bytes_in,
            "messages": self.messages,
            "errors": self.errors,
            "transport_errors": self.transport_errors,
            "last_message_age_s": age,
            "last_error": self.last_error,
            "config": None if self.config is None else self.config.state,
            "transport": self.transport.status(),
        }


class Um982Device(DeviceReader):
    """The UM982 port, both directions: logs in, commands and RTCM corrections out.

    ``write_corrections(frame)`` may be called from the NTRIP thread; frames wait in a queue
    bounded at ``ntrip.rtcm_queue_max_bytes`` that ``poll`` drains before reading. When full,
    the oldest frames are dropped (newer corrections are worth more) and counted -- never silently;
    while the port is down every queued frame is dropped (and counted) at each poll.
    """

    def __init__(self, name, transport, make_decoder, make_config=None, *, queue_max_bytes: int = 65536):
        super().__init__(name, transport, make_decoder, make_config)
        self._queue: collections.deque[bytes] = collections.deque()
        self._queue_bytes = 0
        self._queue_lock = threading.Lock()
        self.queue_max_bytes = queue_max_bytes
        self.rtcm_written_bytes = 0
        self.rtcm_dropped_frames = 0
        self.rtcm_dropped_bytes = 0
        self._latest_gga: Gga | None = None

    def write_corrections(self, frame: bytes) -> None:
        with self._queue_lock:
            self._queue.append(bytes(frame))
            self._queue_bytes += len(frame)
            while self._queue_bytes > self.queue_max_bytes and self._queue:
                old = self._queue.popleft()
                self._queue_bytes -= len(old)
                self.rtcm_dropped_frames += 1
                self.rtcm_dropped_bytes += len(old)

    def _drain_corrections(self) -> None:
        if not self.transport.connected:
            # corrections are worth something for a second or two: a port that is down (unplugged,
            # reopening) drops them, counted, instead of handing the receiver a stale backlog
            # ahead of its start-up commands when it comes back
            with self._queue_lock:
                if self._queue:
                    self.rtcm_dropped_frames += len(self._queue)
                    self.rtcm_dropped_bytes += self._queue_bytes
                    self._queue.clear()
                    self._queue_bytes = 0
            return
        with self._queue_lock:
            batch = b"".join(self._queue)
            self._queue.clear()
            self._queue_bytes = 0
        if batch:
            if self._write(batch):
                self.rtcm_written_bytes += len(batch)
            else:
                self.rtcm_dropped_bytes += len(batch)

    def poll(self, t_s: float) -> list:
        self._drain_corrections()
        return super().poll(t_s)

    def _on_message(self, msg) -> None:
        if isinstance(msg, Gga):
            self._latest_gga = msg

    def latest_gga_sentence(self) -> bytes | None:
        """The newest GGA with a position, re-encoded, for the NTRIP caster (VRS mountpoints)."""
        g = self._latest_gga
        if g is None or g.quality == 0:
            return None
        return nmea.encode_gga(g)

    def status(self, t_s: float) -> dict:
        st = super().status(t_s)
        with self._queue_lock:
            queued = self._queue_bytes
        st.update({"rtcm_written_bytes": self.rtcm_written_bytes, "rtcm_queued_bytes": queued,
                   "rtcm_dropped_frames": self.rtcm_dropped_frames, "rtcm_dropped_bytes": self.rtcm_dropped_bytes})
        return st


# ---------------------------------------------------------------- factories (one per device)


def um982_config(cfg) -> ConfigSequence:
    cmds = unicore.startup_commands(cfg.localization.dual, cfg.receivers.gnss_period_s)
    steps = [ConfigStep(c.encode(), c.text, reply=c, required=c.reply_required, save=c.text == "SAVECONFIG",
                        gap_s=UM982_GAP_S) for c in cmds]
    return ConfigSequence(steps, cfg.receivers.config_reply_timeout_s)


def hwt905_config(cfg) -> ConfigSequence:
    frames = hwt905.configure_frames(cfg.receivers.imu_rate_hz, save=True)
    steps = [ConfigStep(f, f.hex(" "), save=(f == hwt905.SAVE), gap_s=HWT905_GAP_S) for f in frames]
    return ConfigSequence(steps, cfg.receivers.config_reply_timeout_s)


def rs3_device(cfg, *, clock=time.monotonic, transport=None) -> DeviceReader:
    """Emlid Reach RS3: NMEA GGA at 10 Hz, nothing to configure."""
    t = transport or SerialTransport.from_config(cfg.receivers.gnss, clock=clock, name="gnss")
    return DeviceReader("gnss", t, lambda: make_decoder("nmea"))


def hwt905_device(cfg, *, clock=time.monotonic, transport=None) -> DeviceReader:
    """WitMotion HWT905: 0x55 frames; rate set (and saved) on open when configure_on_start."""
    t = transport or SerialTransport.from_config(cfg.receivers.imu, clock=clock, name="imu")
    make_cfg = (lambda: hwt905_config(cfg)) if cfg.receivers.configure_on_start else None
    return DeviceReader("imu", t, lambda: make_decoder("hwt905"), make_cfg)


def um982_device(cfg, *, clock=time.monotonic, transport=None) -> Um982Device:
    """Unicore UM982: GGA + UNIHEADINGA; start-up commands on open when configure_on_start."""
    t = transport or SerialTransport.from_config(cfg.receivers.um982, clock=clock, name="um982")
    make_cfg = (lambda: um982_config(cfg)) if cfg.receivers.configure_on_start else None
    return Um982Device("um982", t, lambda: make_decoder("um982"), make_cfg,
                       queue_max_bytes=cfg.ntrip.rtcm_queue_max_bytes)

"""The simulator's byte level: ``nav.sim.world.SimWorld`` behind the real protocols.

SIM.md: the simulator stops below the byte level. :class:`SimBytes` turns the world's messages
into the byte streams the devices really send, with the real encoders (``drivers.nmea``,
``drivers.unicore``, ``drivers.hwt905``), and takes the bytes the host really writes:

====================  ==============================================  ===========================
port                  device -> host                                   host -> device
====================  ==============================================  ===========================
``gnss`` (RS3)        ``$GNGGA`` sentences                             ignored
``um982``             ``$GNGGA`` (ANT1) + ``#UNIHEADINGA`` per epoch    command lines, answered
                                                                       ``$command,...,response: OK``;
                                                                       RTCM bytes absorbed
``imu`` (HWT905)      0x51 / 0x52 / 0x53 frames                        configuration frames (counted)
``feather``           the firmware's console: ``fb,<STATE>,<v>,<w>``   ``v,w\\n`` command lines
====================  ==============================================  ===========================

The Feather M4 is the real firmware core (``drivers/firmware/rownav_fw.py``) on the virtual clock:
its serial parser, clamps and 0.75 s watchdog sit between the command lines and the chassis; at
every CAN tick (``safety.bridge.can_rate_hz``) it sends its RPDO1 frame (trunc mm/s, mrad/s) to
the chassis and turns the chassis' TPDO1 report into the feedback line. A valid command line is
also handed to the chassis at once (the plant's 40 ms latency is the whole serial + CAN delay of
SIM.md, so the wait for the next tick is not added on top).

Faults at this level: ``garbage`` bursts (``garbage_burst_bytes`` random bytes from a seeded
generator, every ``garbage_period_s``, inserted at a random offset of the port's next chunk, so a
burst may corrupt a message, which the decoders' checksums must then reject) and ``bridge`` drop (command lines and
feedback lost in both directions; the firmware's watchdog then stops the chassis).

One object serves both clocks: ``rownav sim-eval`` calls :meth:`advance_until` on a virtual clock
and hands the chunks straight to the decoders (:meth:`decode_until` does that with the real
``drivers.streams`` decoders); ``rownav serve --sim`` writes the chunks into pseudo-terminals or
loop transports at the wall-clock rate and passes what the host writes to :meth:`write`.
"""

from __future__ import annotations

import heapq
import math
import struct
from dataclasses import dataclass

import numpy as np
from pyrtcm.rtcmhelpers import calc_crc24q

from drivers import hwt905, nmea, rtcm, unicore
from drivers.errors import DriverError
from drivers.feather import decode_feedback
from drivers.firmware import rownav_fw
from drivers.streams import DecodeErrorRecord, make_decoder
from nav.config import Config
from nav.messages import FeatherFeedback, Gga, UniHeading
from nav.sim.faults import Faults
from nav.sim.plant import STATE_CODES
from nav.sim.world import SimWorld

PORT_FORMATS = {"gnss": "nmea", "um982": "um982", "imu": "hwt905"}
_RPDO = struct.Struct("<Bhh")
_MAX_HOST_LINE = 256  # host -> receiver command lines are short; longer is noise


@dataclass(frozen=True, slots=True)
class Chunk:
    """Bytes leaving a simulated device at ``t_s`` on ``port``."""

    t_s: float
    port: str
    data: bytes


def _ms(t_s: float) -> int:
    return int(round(t_s * 1000.0))


class FeatherSim:
    """The Feather M4 CAN board: the firmware core between the serial line and the chassis."""

    def __init__(self, world: SimWorld):
        self.world = world
        self.fw = rownav_fw.Firmware(0)
        self.frames_to_chassis = 0

    def serial_in(self, data: bytes, t_s: float) -> list[str]:
        ok_before = self.fw.lines_ok
        lines = self.fw.feed_serial(data, _ms(t_s))
        if self.fw.lines_ok != ok_before:
            # what the next RPDO1 frame will carry (trunc to mm/s, mrad/s), handed over now
            v = rownav_fw.to_int16_milli(self.fw.v_mps) / 1000.0
            w = rownav_fw.to_int16_milli(self.fw.w_radps) / 1000.0
            self.world.command(v, w, t_s)
        return lines

    def can_tick(self, report: FeatherFeedback, t_s: float) -> list[str]:
        """One CAN period: the firmware's update (watchdog, RPDO1 -> chassis), then the TPDO1 report."""
        now = _ms(t_s)
        frames, lines = self.fw.update(now)
        for msg_id, payload in frames:
            if msg_id == rownav_fw.RPDO1_ID:
                _, speed, rate = _RPDO.unpack_from(payload)
                self.world.command(speed / 1000.0, rate / 1000.0, t_s)
                self.frames_to_chassis += 1
        tpdo = rownav_fw.pack_rpdo1(report.v_mps, report.w_radps, state_req=STATE_CODES[report.chassis_state])
        return lines + self.fw.on_can(rownav_fw.TPDO1_ID, tpdo, now)


class _FeedbackLines:
    """Host-side line decoder for the Feather console (drivers.feather.decode_feedback per line)."""

    def __init__(self) -> None:
        self._buf = b""
        self._at = 0

    def feed(self, data: bytes, t_s: float) -> list:
        out: list = []
        buf = self._buf + data
        *lines, self._buf = buf.split(b"\n")
        for line in lines:
            at = self._at
            self._at += len(line) + 1
            try:
                fb = decode_feedback(line, t_s)
            except DriverError as exc:
                out.append(DecodeErrorRecord(t_s, at, str(exc)))
                continue
            except Exception as exc:  # never raise out of a decoder (as drivers.streams)
                out.append(DecodeErrorRecord(t_s, at, f"internal decoder error: {type(exc).__name__}: {exc}"))
                continue
            if fb is not None:
                out.append(fb)
        if len(self._buf) > _MAX_HOST_LINE:
            self._at += len(self._buf)
            self._buf = b""
        return out


class _Um982Input:
    """What the host writes to the UM982: command lines, and RTCM corrections (NTRIP) on the same
    port. Whole RTCM frames (0xD3, length, CRC-24Q) are absorbed, as the receiver does; the
    remaining printable ASCII forms the command lines."""

    def __init__(self) -> None:
        self._buf = bytearray()
        self._line = bytearray()
        self.rtcm_frames = 0

    def feed(self, data: bytes) -> list[str]:
        buf = self._buf
        buf += data
        out: list[str] = []
        pos, n = 0, len(buf)
        while pos < n:
            b = buf[pos]
            if b == rtcm.PREAMBLE:
                if pos + rtcm.HEADER_LEN > n:
                    break  # wait for the header
                total = rtcm.frame_length(bytes(buf[pos : pos + rtcm.HEADER_LEN]))
                if total is not None:
                    if pos + total > n:
                        break  # wait for the rest of the frame
                    if calc_crc24q(bytes(buf[pos : pos + total])) == 0:
                        self.rtcm_frames += 1
                        pos += total
                        continue
            elif b == 0x0A:
                line = self._line.decode("ascii").strip()
                self._line.clear()
                if line:
                    out.append(line)
            elif 0x20 <= b < 0x7F and len(self._line) < _MAX_HOST_LINE:
                self._line.append(b)
            pos += 1
        del buf[:pos]
        return out


class SimBytes:
    """A SimWorld whose devices speak bytes. Ports: ``gnss``, ``imu``, ``um982``, ``feather``."""

    def __init__(self, cfg: Config, seed: int | None = None, ports=None, faults: Faults | None = None, world: SimWorld | None = None):
        self.cfg = cfg
        self.world = world if world is not None else SimWorld(cfg, seed, ports, faults)
        self.faults = self.world.faults
        s = cfg.sim.sensors
        self._leap_s = s.gps_utc_leap_s
        self._garbage_bytes = s.garbage_burst_bytes
        self._garbage_period_s = s.garbage_period_s
        self._garbage_next_s: dict[str, float] = {}
        seq = np.random.SeedSequence([self.world.seed, 0x5EED])
        self._rng = np.random.default_rng(seq)
        self.feather = FeatherSim(self.world)
        self._tick_s = 1.0 / cfg.safety.bridge.can_rate_hz
        self._out: list[tuple[float, int, Chunk]] = []
        self._seq = 0
        self._um982_in = _Um982Input()
        self._decoders: dict[str, object] = {}
        self.stats = {"bytes_out": {}, "bytes_in": {}, "garbage_bursts": 0, "dropped_in": 0, "dropped_out": 0, "imu_config_frames": 0, "rtcm_frames_in": 0}

    @property
    def t_s(self) -> float:
        return self.world.t_s

    # ------------------------------------------------------------------ device -> host

    def advance(self, dt_s: float) -> list[Chunk]:
        return self.advance_until(self.world.t_s + dt_s)

    def advance_until(self, t_s: float) -> list[Chunk]:
        """Run the world to ``t_s``; the chunks of bytes due by then, in time order."""
        world = self.world
        feather = "feather" in world.ports
        while True:
            # stop at every CAN tick so the firmware's frames reach the chassis on time
            t_next = t_s
            if feather:
                n = math.floor(world.t_s / self._tick_s + 1e-9) + 1
                t_next = min(t_s, n * self._tick_s)
            self._encode(world.advance_until(t_next))
            if t_next >= t_s:
                break
        out = []
        while self._out and self._out[0][0] <= t_s + 1e-9:
            out.append(heapq.heappop(self._out)[2])
        return out

    def _encode(self, emissions) -> None:
        group: list = []
        for em in emissions:
            if group and (em.t_s != group[0].t_s or em.port != group[0].port):
                self._flush(group)
                group = []
            group.append(em)
        if group:
            self._flush(group)

    def _flush(self, group: list) -> None:
        t_s, port = group[0].t_s, group[0].port
        if port == "feather":
            lines = []
            for em in group:
                lines += self.feather.can_tick(em.msg, t_s)
            if self.faults.active(t_s).bridge == "drop":
                self.stats["dropped_out"] += len(lines)
                return
            data = b"".join(line.encode("ascii", "replace") + b"\r\n" for line in lines)
        elif port == "imu":
            data = b"".join(hwt905.encode(em.msg) for em in group)
        else:
            parts = []
            for em in group:
                if isinstance(em.msg, Gga):
                    parts.append(nmea.encode_gga(em.msg, talker="GN"))
                elif isinstance(em.msg, UniHeading):
                    parts.append(unicore.encode_uniheading(em.msg, leap_s=self._leap_s))
            data = b"".join(parts)
        if data:
            self._push(t_s, port, data)

    def _push(self, t_s: float, port: str, data: bytes) -> None:
        if self.faults.active(t_s).garbage_on(port) and t_s >= self._garbage_next_s.get(port, -math.inf):
            cut = int(self._rng.integers(0, len(data) + 1))  # anywhere: a burst can hit a message
            data = data[:cut] + self._rng.bytes(self._garbage_bytes) + data[cut:]
            self._garbage_next_s[port] = t_s + self._garbage_period_s
            self.stats["garbage_bursts"] += 1
        self._seq += 1
        self.stats["bytes_out"][port] = self.stats["bytes_out"].get(port, 0) + len(data)
        heapq.heappush(self._out, (t_s, self._seq, Chunk(t_s, port, data)))

    # ------------------------------------------------------------------ host -> device

    def write(self, port: str, data: bytes, t_s: float | None = None) -> None:
        """Bytes the host writes to a device port at ``t_s`` (default: the world's time)."""
        if port not in ("gnss", "imu", "um982", "feather"):
            raise ValueError(f"unknown sim port {port!r}")
        t = self.world.t_s if t_s is None else t_s
        self.stats["bytes_in"][port] = self.stats["bytes_in"].get(port, 0) + len(data)
        if port == "feather":
            if self.faults.active(t).bridge == "drop":
                self.stats["dropped_in"] += len(data)
                return
            lines = self.feather.serial_in(bytes(data), t)
            if lines and self.faults.active(t).bridge != "drop":
                self._push(t, "feather", b"".join(x.encode("ascii", "replace") + b"\r\n" for x in lines))
        elif port == "um982":
            for text in self._um982_in.feed(bytes(data)):
                self._push(t, "um982", unicore.encode_reply(text))
            self.stats["rtcm_frames_in"] = self._um982_in.rtcm_frames
        elif port == "imu":
            self.stats["imu_config_frames"] += bytes(data).count(b"\xff\xaa")

    # ------------------------------------------------------------------ in-memory hand-off

    def decoder(self, port: str):
        """The host-side decoder of a port (real ``drivers.streams`` decoders; one per port)."""
        dec = self._decoders.get(port)
        if dec is None:
            dec = _FeedbackLines() if port == "feather" else make_decoder(PORT_FORMATS[port])
            self._decoders[port] = dec
        return dec

    def decode_until(self, t_s: float) -> list[tuple[str, object]]:
        """:meth:`advance_until`, with every chunk fed to its port's decoder at its time.

        Returns ``(port, item)`` in time order; items are decoded messages (``nav.messages``
        values, ``drivers.unicore.CommandReply``) and ``DecodeErrorRecord`` for rejected bytes.
        """
        out = []
        for chunk in self.advance_until(t_s):
            for item in self.decoder(chunk.port).feed(chunk.data, chunk.t_s):
                out.append((chunk.port, item))
        return out

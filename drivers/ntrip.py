"""NTRIP client for the UM982 branch: caster -> CRC-checked RTCM3 frames -> receiver port.

Why not pygnssutils' GNSSNTRIPClient (read in .venv, v1.3.1): it starts its own thread; it
fails on headerless casters (``int(status[1])`` of RTCM bytes); the body bytes that arrive with
the response head are dropped; its retry count grows over the process lifetime (never reset
after a good stream); credentials sit in its settings dict. What we need is small, so it is
written here on the wire helpers of ``drivers.ntrip_http`` and the framer of ``drivers.rtcm``.

Behaviour (notes §3, with each [HAZARD] fixed):
- NTRIP v1 (``ICY 200 OK``), v2 (HTTP/1.1, ``Ntrip-Version: Ntrip/2.0``, chunked transfer
  decoded) and headerless casters; the version is the configured one, never flipped on retry;
- TLS only when ``ntrip.tls`` says so (certificate and host name verified), never guessed
  from the port;
- reconnect with exponential back-off ``backoff_min_s`` .. ``backoff_max_s`` that returns to
  the minimum once a connection has delivered a CRC-valid frame (a "successful stream");
- a stream silent for ``data_timeout_s`` is dropped and reconnected;
- every frame is CRC-24Q checked before ``write_rtcm(frame)`` is called; rejected bytes are
  counted, never forwarded; the client keeps no queue of its own (the receiver writer owns
  the queue and counts what it drops, see drivers.device.Um982Device.write_corrections);
- the latest GGA (``gga_source()``, supplied by the caller) goes to the caster every
  ``gga_upload_period_s`` (0 disables) -- needed by VRS/network mountpoints;
- credentials from config or ``ROWNAV_NTRIP_USER`` / ``ROWNAV_NTRIP_PASSWORD`` (the environment
  wins when set, so secrets can stay out of files); never in a log, repr or status.

No thread is started here: ``step(t_s, wait_s)`` does one bounded piece of work and
``run(stop_event, clock)`` loops it for the app's NTRIP thread.
"""

from __future__ import annotations

import collections
import logging
import os
import select
import socket
import ssl
import threading
import time
from typing import Callable, Mapping

from drivers.errors import NtripError
from drivers.ntrip_http import (
    ChunkedDecoder,
    Credentials,
    build_request,
    check_response,
    gga_line,
    parse_response_head,
)
from drivers.rtcm import RtcmFramer
from drivers.transport import Backoff

log = logging.getLogger(__name__)

ENV_USER = "ROWNAV_NTRIP_USER"
ENV_PASSWORD = "ROWNAV_NTRIP_PASSWORD"
RATE_WINDOW_S = 5.0
RECV_BYTES = 4096


def resolve_credentials(cfg, env: Mapping[str, str] | None = None) -> Credentials:
    """Config values, overridden by the environment variables when those are set and non-empty."""
    env = os.environ if env is None else env
    return Credentials(env.get(ENV_USER) or cfg.username, env.get(ENV_PASSWORD) or cfg.password)


class NtripClient:
    """``cfg`` is the ``ntrip`` config section; ``write_rtcm(frame)`` receives whole CRC-valid frames."""

    def __init__(
        self,
        cfg,
        write_rtcm: Callable[[bytes], None],
        gga_source: Callable[[], bytes | str | None] | None = None,
        *,
        env: Mapping[str, str] | None = None,
        ssl_context: ssl.SSLContext | None = None,
    ):
        if not cfg.host or not cfg.mountpoint:
            raise ValueError("ntrip.host and ntrip.mountpoint must be set")
        self.cfg = cfg
        self._write_rtcm = write_rtcm
        self._gga_source = gga_source
        self._credentials = resolve_credentials(cfg, env)
        self._ssl_context = ssl_context
        self._backoff = Backoff(cfg.backoff_min_s, cfg.backoff_max_s)
        self._sock: socket.socket | None = None
        self._state = "idle"  # idle | handshake | streaming | backoff | stopped
        self._next_attempt_t_s: float | None = None
        self._head_buf = b""
        self._deadline_t_s = 0.0
        self._dechunk: ChunkedDecoder | None = None
        self._framer = RtcmFramer()
        self._good_stream = False
        self._last_rx_t_s: float | None = None
        self._last_gga_t_s: float | None = None
        self._rx_window: collections.deque[tuple[float, int]] = collections.deque()
        self.status_line = ""
        self.last_error = ""
        self.last_error_kind = ""
        self.connects = 0
        self.failures = 0
        self.bytes_rx = 0
        self.frames = 0
        self.frame_bytes = 0
        self.rejected_bytes_total = 0
        self.gga_sent = 0
        self.write_errors = 0
        self.last_frame_t_s: float | None = None

    def __repr__(self) -> str:
        c = self.cfg
        return f"NtripClient({c.host}:{c.port}/{c.mountpoint}, v{c.version}, tls={c.tls}, state={self._state})"

    @property
    def connected(self) -> bool:
        return self._state == "streaming"

    # ------------------------------------------------------------------ one step

    def step(self, t_s: float, wait_s: float = 0.0) -> None:
        """Connect when due, finish the handshake, or move stream bytes; waits up to ``wait_s``."""
        if self._state == "stopped":
            return
        if self._sock is None:
            if self._next_attempt_t_s is None or t_s >= self._next_attempt_t_s:
                self._connect(t_s)
            return
        try:
            data = self._recv(wait_s)
            if data is None:  # nothing yet
                self._check_timeouts(t_s)
            elif self._state == "handshake":
                self._on_handshake_bytes(data, t_s)
            else:
                self._on_stream_bytes(data, t_s)
            if self._state == "streaming":
                self._maybe_send_gga(t_s)
        except (NtripError, OSError) as exc:
            self._fail(exc, t_s)

    def _connect(self, t_s: float) -> None:
        cfg = self.cfg
        try:
            sock = socket.create_connection((cfg.host, cfg.port), timeout=cfg.socket_timeout_s)
            if cfg.tls:
                ctx = self._ssl_context or ssl.create_default_context()
                sock = ctx.wrap_socket(sock, server_hostname=cfg.host)
            gga = self._latest_gga()
            sock.sendall(build_request(cfg.host, cfg.port, cfg.mountpoint, cfg.version, self._credentials, gga))
        except (OSError, ValueError) as exc:  # ssl.SSLError is an OSError
            self._sock = None
            self._fail(exc, t_s)
            return
        if gga is not None:
            self._last_gga_t_s = t_s
            self.gga_sent += 1
        self._sock = sock
        self._state = "handshake"
        self._head_buf = b""
        self._deadline_t_s = t_s + cfg.socket_timeout_s
        self._dechunk = None
        self._framer = RtcmFramer()
        self._good_stream = False
        self._last_rx_t_s = t_s

    def _recv(self, wait_s: float) -> bytes | None:
        sock = self._sock
        pending = isinstance(sock, ssl.SSLSocket) and sock.pending() > 0
        if not pending:
            ready, _, _ = select.select([sock], [], [], max(0.0, wait_s))
            if not ready:
                return None
        data = sock.recv(RECV_BYTES)
        if not data:
            raise NtripError("caster closed the connection", "closed")
        return data

    def _check_timeouts(self, t_s: float) -> None:
        if self._state == "handshake" and t_s > self._deadline_t_s:
            raise NtripError(f"no response head within {self.cfg.socket_timeout_s} s", "timeout")
        if self._state == "streaming" and self._last_rx_t_s is not None and t_s - self._last_rx_t_s > self.cfg.data_timeout_s:
            raise NtripError(f"no data for {self.cfg.data_timeout_s} s", "timeout")

    def _on_handshake_bytes(self, data: bytes, t_s: float) -> None:
        self._head_buf += data
        head = parse_response_head(self._head_buf)
        if head is None:
            self._check_timeouts(t_s)
            return
        check_response(head, self.cfg.mountpoint)
        self.status_line = head.status_line
        self._dechunk = ChunkedDecoder() if head.chunked else None
        self._head_buf = b""
        self._state = "streaming"
        self.connects += 1
        log.info("NTRIP %s:%s/%s streaming (%s, %s)", self.cfg.host, self.cfg.port, self.cfg.mountpoint,
                 "TLS" if self.cfg.tls else "TCP", head.status_line)
        if head.body:
            self._on_stream_bytes(head.body, t_s)

    def _on_stream_bytes(self, data: bytes, t_s: float) -> None:
        self._last_rx_t_s = t_s
        self.bytes_rx += len(data)
        self._rx_window.append((t_s, len(data)))
        while t_s - self._rx_window[0][0] > RATE_WINDOW_S:
            self._rx_window.popleft()
        payload = data
        if self._dechunk is not None:
            payload = self._dechunk.feed(data)
        before = self._framer.rejected_bytes
        frames = self._framer.feed(payload)
        self.rejected_bytes_total += self._framer.rejected_bytes - before
        for frame in frames:
            self.frames += 1
            self.frame_bytes += len(frame.raw)
            self.last_frame_t_s = t_s
            try:
                self._write_rtcm(frame.raw)
            except Exception as exc:  # the writer's failure must not end the stream
                self.write_errors += 1
                self.last_error = f"RTCM writer failed: {type(exc).__name__}: {exc}"
        if frames and not self._good_stream:
            self._good_stream = True
            self._backoff.reset()  # a successful stream: the next drop reconnects at the minimum
        if self._dechunk is not None and self._dechunk.finished:
            raise NtripError("caster ended the chunked stream", "closed")

    def _latest_gga(self) -> bytes | None:
        if self._gga_source is None or self.cfg.gga_upload_period_s <= 0:
            return None
        try:
            sentence = self._gga_source()
            return gga_line(sentence) if sentence else None
        except ValueError as exc:
            self.last_error = f"GGA for upload refused: {exc}"
            return None

    def _maybe_send_gga(self, t_s: float) -> None:
        period = self.cfg.gga_upload_period_s
        if period <= 0 or self._gga_source is None:
            return
        if self._last_gga_t_s is not None and t_s - self._last_gga_t_s < period:
            return
        gga = self._latest_gga()
        if gga is None:
            return
        self._sock.sendall(gga)
        self._last_gga_t_s = t_s
        self.gga_sent += 1

    def _fail(self, exc: BaseException, t_s: float) -> None:
        kind = getattr(exc, "kind", type(exc).__name__)
        self.last_error = f"{self.cfg.host}:{self.cfg.port}/{self.cfg.mountpoint}: {exc}"
        self.last_error_kind = kind
        self.failures += 1
        self._drop_socket()
        delay = self._backoff.next_delay()
        self._next_attempt_t_s = t_s + delay
        self._state = "backoff"
        log.warning("NTRIP %s (%s); retry in %.1f s", self.last_error, kind, delay)

    def _drop_socket(self) -> None:
        sock, self._sock = self._sock, None
        if sock is not None:
            try:
                sock.close()
            except OSError:
                pass

    # ------------------------------------------------------------------ loop, status

    def run(self, stop_event: threading.Event, clock: Callable[[], float] = time.monotonic, wait_s: float = 0.1) -> None:
        """Step until ``stop_event`` is set, then close. For the app's NTRIP thread."""
        try:
            while not stop_event.is_set():
                self.step(clock(), wait_s)
                if self._sock is None and not stop_event.is_set():
                    due = self._next_attempt_t_s
                    stop_event.wait(wait_s if due is None else min(wait_s, max(0.0, due - clock())))
        finally:
            self.close()

    def close(self) -> None:
        self._drop_socket()
        self._state = "stopped"

    def bytes_per_s(self, t_s: float) -> float:
        # Read-only (status may come from another thread); the stream step prunes the window.
        return sum(n for t, n in list(self._rx_window) if t_s - t <= RATE_WINDOW_S) / RATE_WINDOW_S

    def status(self, t_s: float) -> dict:
        """Counters for the status page. No credentials: only whether they are set."""
        retry_in = None
        if self._sock is None and self._next_attempt_t_s is not None and self._state != "stopped":
            retry_in = max(0.0, self._next_attempt_t_s - t_s)
        return {
            "host": self.cfg.host,
            "port": self.cfg.port,
            "mountpoint": self.cfg.mountpoint,
            "version": self.cfg.version,
            "tls": self.cfg.tls,
            "credentials_set": self._credentials.present,
            "state": self._state,
            "connected": self.connected,
            "status_line": self.status_line,
            "last_error": self.last_error,
            "last_error_kind": self.last_error_kind,
            "connects": self.connects,
            "failures": self.failures,
            "backoff_s": self._backoff.current_s,
            "retry_in_s": retry_in,
            "bytes_rx": self.bytes_rx,
            "bytes_per_s": self.bytes_per_s(t_s),
            "frames": self.frames,
            "rejected_bytes": self.rejected_bytes_total,
            "gga_sent": self.gga_sent,
            "write_errors": self.write_errors,
            "correction_age_s": None if self.last_frame_t_s is None else t_s - self.last_frame_t_s,
        }

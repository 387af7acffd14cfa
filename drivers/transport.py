"""Byte transports: pyserial URLs (device path, ``socket://host:port``, ``loop://``, pty slaves).

One job: move bytes, and survive a lost port. A transport never parses.

- ``read(max_bytes)`` never blocks; ``wait_readable(timeout_s)`` is the one place that may
  block (select on the port's file descriptor where it has one), so a device loop can sleep
  until bytes arrive instead of polling on a fixed nap.
- A lost port (unplugged USB, closed pty master, refused socket) is closed at once, reports
  ``connected=False`` and is reopened on the transport's clock with an exponential back-off
  between ``reopen_backoff_min_s`` and ``reopen_backoff_max_s`` (config ``receivers.*``). The
  back-off returns to its minimum only after the reopened port has moved bytes, so a port that
  opens and fails at once is not hammered at the minimum period.
- pyserial's ``SerialException`` and ``OSError`` are translated here, once, into
  :class:`drivers.errors.TransportError`. It is raised on the transition connected -> lost
  (``read``/``write``) and by ``write`` while disconnected (the caller learns its bytes were not
  sent); ``read`` while disconnected just returns ``b""``.
- ``generation`` counts successful opens, so a device notices a (re)open and re-sends its
  start-up configuration without callbacks.

No threads are started here (DESIGN.md floors): the app runs each device loop in its own thread.
:class:`MockTransport` is the test double, built from plain bytes and functions.
"""

from __future__ import annotations

import collections
import os
import select
import time
from typing import Callable, Protocol, runtime_checkable

import serial

from drivers.errors import TransportError
from nav.config import SerialPort

Clock = Callable[[], float]
# one source of truth for the back-off limits: the defaults of the config schema
_BACKOFF_MIN_S = SerialPort.model_fields["reopen_backoff_min_s"].default
_BACKOFF_MAX_S = SerialPort.model_fields["reopen_backoff_max_s"].default
_MIN_IDLE_WAIT_S = 0.001  # wall: the shortest nap of wait_readable on a disconnected port


@runtime_checkable
class Transport(Protocol):
    """What device readers, the bridge runner and the NTRIP writer rely on."""

    name: str
    generation: int

    @property
    def connected(self) -> bool: ...

    def open(self) -> None: ...

    def read(self, max_bytes: int = 4096) -> bytes: ...

    def write(self, data: bytes) -> None: ...

    def wait_readable(self, timeout_s: float) -> bool: ...

    def close(self) -> None: ...

    def status(self) -> dict: ...


class Backoff:
    """Exponential back-off: min, 2*min, 4*min ... capped at max; ``reset()`` returns to min."""

    def __init__(self, min_s: float, max_s: float):
        if min_s <= 0 or max_s < min_s:
            raise ValueError(f"back-off needs 0 < min_s <= max_s (got {min_s}, {max_s})")
        self.min_s = min_s
        self.max_s = max_s
        self.current_s = min_s

    def next_delay(self) -> float:
        """The delay to wait now; the following one doubles (up to max)."""
        delay = self.current_s
        self.current_s = min(self.current_s * 2.0, self.max_s)
        return delay

    def reset(self) -> None:
        self.current_s = self.min_s


class SerialTransport:
    """A pyserial URL with reopen-on-loss. ``clock`` is the monotonic clock used for back-off."""

    def __init__(
        self,
        url: str,
        baud: int = 115200,
        *,
        reopen_backoff_min_s: float = _BACKOFF_MIN_S,
        reopen_backoff_max_s: float = _BACKOFF_MAX_S,
        write_timeout_s: float = 0.5,
        clock: Clock = time.monotonic,
        name: str | None = None,
        drain: bool = True,
    ):
        self.url = url
        self.baud = baud
        self.name = name or url
        self.write_timeout_s = write_timeout_s
        # drain: write() also waits until the bytes have left (flush = tcdrain). A caller that must
        # not wait (the control thread's command line) passes drain=False: the kernel sends them.
        self.drain = drain
        self._clock = clock
        self._backoff = Backoff(reopen_backoff_min_s, reopen_backoff_max_s)
        self._port: serial.SerialBase | None = None
        self._closed = False  # close() called: never reopen
        self._next_open_t_s: float | None = None  # None: try at the next call
        self._moved_since_open = False
        self.generation = 0
        self.losses = 0
        self.open_failures = 0
        self.bytes_in = 0
        self.bytes_out = 0
        self.last_error = ""

    @classmethod
    def from_config(cls, port_cfg, *, clock: Clock = time.monotonic, name: str | None = None) -> "SerialTransport":
        """Build from a ``nav.config.SerialPort`` section."""
        return cls(
            port_cfg.url,
            port_cfg.baud,
            reopen_backoff_min_s=port_cfg.reopen_backoff_min_s,
            reopen_backoff_max_s=port_cfg.reopen_backoff_max_s,
            clock=clock,
            name=name,
        )

    def __repr__(self) -> str:
        return f"SerialTransport({self.url!r}, baud={self.baud}, connected={self.connected})"

    @property
    def connected(self) -> bool:
        return self._port is not None

    # ------------------------------------------------------------------ open / loss

    def open(self) -> None:
        """Open now (also after close()); raises TransportError naming the URL on failure."""
        self._closed = False
        if self._port is not None:
            return
        try:
            port = serial.serial_for_url(
                self.url, baudrate=self.baud, timeout=0, write_timeout=self.write_timeout_s
            )
        except (serial.SerialException, OSError, ValueError) as exc:
            self.open_failures += 1
            self.last_error = f"cannot open {self.url}: {exc}"
            self._next_open_t_s = self._clock() + self._backoff.next_delay()
            raise TransportError(self.last_error) from None
        self._port = port
        self._moved_since_open = False
        self._next_open_t_s = None
        self.generation += 1

    def maintain(self) -> bool:
        """Reopen a lost port if its back-off has elapsed; never raises. Returns ``connected``."""
        if self._port is not None or self._closed:
            return self._port is not None
        if self._next_open_t_s is not None and self._clock() < self._next_open_t_s:
            return False
        try:
            self.open()
        except TransportError:
            return False
        return True

    def _lost(self, what: str, exc: BaseException) -> TransportError:
        self.losses += 1
        self.last_error = f"{self.url}: {what} failed: {exc}"
        self._drop_port()
        self._next_open_t_s = self._clock() + self._backoff.next_delay()
        return TransportError(self.last_error)

    def _drop_port(self) -> None:
        port, self._port = self._port, None
        if port is not None:
            try:
                port.close()
            except (serial.SerialException, OSError):
                pass  # the port is already gone; nothing more to release

    def _moved(self) -> None:
        if not self._moved_since_open:
            self._moved_since_open = True
            self._backoff.reset()  # the reopened port works: start the next loss at the minimum

    # ------------------------------------------------------------------ I/O

    def read(self, max_bytes: int = 4096) -> bytes:
        """Whatever is waiting, up to ``max_bytes``; ``b""`` when nothing is or while disconnected."""
        if not self.maintain():
            return b""
        try:
            data = self._port.read(max_bytes)
        except (serial.SerialException, OSError) as exc:
            raise self._lost("read", exc) from None
        if data:
            self.bytes_in += len(data)
            self._moved()
        return bytes(data)

    def write(self, data: bytes) -> None:
        """Write all of ``data``; TransportError if disconnected or the write fails/times out."""
        if not self.maintain():
            raise TransportError(f"{self.url}: not connected ({self.last_error or 'not opened'})")
        try:
            fd = self._fileno()
            if fd is None:  # loop://, socket:// ...: pyserial's own write
                n = self._port.write(data)
            else:
                n = self._write_fd(fd, data)
            if self.drain:
                self._port.flush()
        except (serial.SerialTimeoutException, TimeoutError) as exc:
            raise self._lost("write (timeout)", exc) from None
        except (serial.SerialException, OSError) as exc:
            raise self._lost("write", exc) from None
        if n is not None and n != len(data):
            raise self._lost("write", OSError(f"short write {n}/{len(data)} bytes"))
        self.bytes_out += len(data)
        self._moved()

    def _fileno(self) -> int | None:
        try:
            return self._port.fileno()
        except (AttributeError, NotImplementedError, serial.SerialException, OSError, ValueError):
            return None

    def _write_fd(self, fd: int, data: bytes) -> int:
        """All of ``data`` into the (non-blocking) port descriptor, waiting for room at most
        ``write_timeout_s``; TimeoutError only when bytes are still left at that deadline.

        Not pyserial's timed write: it checks its deadline *after* each successful ``os.write``,
        so a thread descheduled for the timeout (a loaded machine) got "Write timeout" for bytes
        that had all been accepted, and the port was dropped as lost for nothing."""
        deadline = time.monotonic() + self.write_timeout_s
        view = memoryview(data)
        while view:
            try:
                n = os.write(fd, view)
            except BlockingIOError:
                n = 0
            view = view[n:]
            if not view:
                break
            left = deadline - time.monotonic()
            if left <= 0:
                raise TimeoutError(f"{len(view)} of {len(data)} bytes not taken within {self.write_timeout_s:g} s")
            select.select([], [fd], [], left)
        return len(data)

    def wait_readable(self, timeout_s: float) -> bool:
        """Block up to ``timeout_s`` until bytes may be read (or a reopen may be due)."""
        if timeout_s <= 0:
            return self.connected
        port = self._port
        if port is None:
            # Disconnected: sleep until the next reopen attempt, at most timeout_s, and never
            # less than 1 ms: a caller looping on this (a SCHED_FIFO bridge thread) must not spin
            # while a reopen is due but not made (the transport's clock may stand still).
            wait_s = timeout_s
            if self._next_open_t_s is not None:
                wait_s = min(timeout_s, max(0.0, self._next_open_t_s - self._clock()))
            time.sleep(max(wait_s, min(timeout_s, _MIN_IDLE_WAIT_S)))
            return False
        try:
            if port.in_waiting:
                return True
            fd = port.fileno()
        except (AttributeError, NotImplementedError, serial.SerialException, OSError, ValueError):
            fd = None  # loop:// and friends have no descriptor; nap instead
        if fd is None:
            time.sleep(min(timeout_s, 0.005))
            return True
        try:
            ready, _, _ = select.select([fd], [], [], timeout_s)
        except (OSError, ValueError):
            return True  # let the next read report the loss through TransportError
        return bool(ready)

    def close(self) -> None:
        """Close for good (no reopen until ``open()`` is called again)."""
        self._closed = True
        self._drop_port()

    def status(self) -> dict:
        retry_in_s = None
        if self._port is None and self._next_open_t_s is not None and not self._closed:
            retry_in_s = max(0.0, self._next_open_t_s - self._clock())
        return {
            "url": self.url,
            "connected": self.connected,
            "generation": self.generation,
            "losses": self.losses,
            "open_failures": self.open_failures,
            "bytes_in": self.bytes_in,
            "bytes_out": self.bytes_out,
            "last_error": self.last_error,
            "retry_in_s": retry_in_s,
            "backoff_s": self._backoff.current_s,
        }


class MockTransport:
    """Test double: reads come from queued chunks (``feed``) or a ``read_fn(max_bytes)``;
    writes go to ``written`` (and ``write_fn`` when given). ``lose()`` / ``restore()`` simulate a
    lost and returned port; reads/writes then behave like :class:`SerialTransport`."""

    def __init__(
        self,
        chunks: list[bytes] | None = None,
        *,
        read_fn: Callable[[int], bytes] | None = None,
        write_fn: Callable[[bytes], None] | None = None,
        name: str = "mock",
        connected: bool = True,
    ):
        self.name = name
        self._chunks: collections.deque[bytes] = collections.deque(chunks or [])
        self._read_fn = read_fn
        self._write_fn = write_fn
        self._up = connected
        self._open = connected
        self._pending_error: str | None = None
        self.generation = 1 if connected else 0
        self.written: list[bytes] = []
        self.bytes_in = 0
        self.bytes_out = 0
        self.losses = 0
        self.last_error = ""

    @property
    def connected(self) -> bool:
        return self._open

    def feed(self, data: bytes) -> None:
        self._chunks.append(bytes(data))

    def lose(self, error: str = "port vanished") -> None:
        """The port goes away; the next read/write raises TransportError once."""
        self._up = False
        self._pending_error = error

    def restore(self) -> None:
        """The port comes back; the next read/write reopens it (``generation`` + 1)."""
        self._up = True

    def open(self) -> None:
        if not self._up:
            raise TransportError(f"{self.name}: cannot open: {self._pending_error or 'down'}")
        if not self._open:
            self._open = True
            self.generation += 1

    def _check(self) -> bool:
        if self._open and not self._up:
            self._open = False
            self.losses += 1
            self.last_error = f"{self.name}: {self._pending_error}"
            raise TransportError(self.last_error)
        if not self._open and self._up:
            self.open()
        return self._open

    def read(self, max_bytes: int = 4096) -> bytes:
        if not self._check():
            return b""
        if self._read_fn is not None:
            data = bytes(self._read_fn(max_bytes))
        elif self._chunks:
            data = self._chunks.popleft()
            if len(data) > max_bytes:
                self._chunks.appendleft(data[max_bytes:])
                data = data[:max_bytes]
        else:
            data = b""
        self.bytes_in += len(data)
        return data

    def write(self, data: bytes) -> None:
        if not self._check():
            raise TransportError(f"{self.name}: not connected")
        self.written.append(bytes(data))
        self.bytes_out += len(data)
        if self._write_fn is not None:
            self._write_fn(bytes(data))

    def wait_readable(self, timeout_s: float) -> bool:
        return bool(self._chunks) or self._read_fn is not None

    def close(self) -> None:
        self._open = False

    def status(self) -> dict:
        return {"url": self.name, "connected": self.connected, "generation": self.generation,
                "losses": self.losses, "bytes_in": self.bytes_in, "bytes_out": self.bytes_out,
                "last_error": self.last_error}


def transport_from_config(port_cfg, *, clock: Clock = time.monotonic, name: str | None = None) -> SerialTransport:
    """The hardware transport for one ``receivers.<port>`` section."""
    return SerialTransport.from_config(port_cfg, clock=clock, name=name)

"""The host serial bridge: clamps, the 0.6 s watchdog, the final zero (paper Sec. Safety).

"The serial bridge clamps commands to 2.0 m/s and 1.5 rad/s and writes zero if no valid output
arrives for 0.6 s; the watchdog is evaluated every 0.1 s. The bridge also attempts a final zero
command during orderly shutdown." All four numbers come from ``safety.bridge``.

:class:`Bridge` is the logic on an explicit clock (no I/O): ``submit(v, w, t_s)`` offers a
command, ``tick(t_s)`` returns the bytes to write now, ``close()`` the final zero. Departures
from the reference bridge (notes §7.8 #1, #2, §8.3), deliberately:

- commands are clamped (the reference does not clamp anywhere);
- NaN/inf commands are refused and counted; they neither change the command nor refresh the
  watchdog (the time of the last *valid* command is kept);
- while stale, a zero line is written at every watchdog check, not once: a single zero can be
  lost on the wire, and the Feather's own 0.75 s watchdog then keeps the chassis stopped only
  as long as the link is up. Before the first valid command the bridge is stale, so it writes
  zeros from the start.

:class:`BridgeRunner` owns a transport and a feedback decoder and drives the bridge with
``poll(t_s)`` / ``run(stop_event, clock)``; it starts no thread (the app does).
"""

from __future__ import annotations

import math
import threading
import time
from typing import Callable

from drivers.errors import TransportError
from drivers.feather import ZERO_COMMAND, encode_command
from nav.messages import FeatherFeedback


def _clamp(x: float, limit: float) -> float:
    return max(-limit, min(limit, x))


class Bridge:
    """Clamp + watchdog state machine. ``cfg`` is a ``nav.config.Bridge`` section."""

    def __init__(self, cfg):
        self.cfg = cfg
        self._v_mps = 0.0
        self._w_radps = 0.0
        self._last_valid_t_s: float | None = None
        self._pending = False  # a valid command arrived since the last write
        self._last_check_t_s: float | None = None
        self._closed = False
        self.accepted = 0
        self.rejected_nonfinite = 0
        self.clamped = 0
        self.zeros_written = 0
        self.lines_written = 0
        self.stale = True

    # ------------------------------------------------------------------ input

    def submit(self, v_mps: float, w_radps: float, t_s: float) -> bool:
        """Offer a command; False (and counted) when it is not finite or the bridge is closed."""
        if self._closed:
            return False
        try:
            v, w = float(v_mps), float(w_radps)
        except (TypeError, ValueError):
            self.rejected_nonfinite += 1
            return False
        if not (math.isfinite(v) and math.isfinite(w)):
            self.rejected_nonfinite += 1
            return False
        cv = _clamp(v, self.cfg.v_clamp_mps)
        cw = _clamp(w, self.cfg.w_clamp_radps)
        if cv != v or cw != w:
            self.clamped += 1
        self._v_mps, self._w_radps = cv, cw
        self._last_valid_t_s = t_s
        self._pending = True
        self.accepted += 1
        return True

    # ------------------------------------------------------------------ output

    def is_stale(self, t_s: float) -> bool:
        """No valid command for longer than the watchdog (or none ever)."""
        # 1e-9: an age of exactly watchdog_s (0.6 s) on float clocks is not yet stale
        return self._last_valid_t_s is None or (t_s - self._last_valid_t_s) > self.cfg.watchdog_s + 1e-9

    def tick(self, t_s: float) -> bytes:
        """Bytes to write now: the newest valid command once, or a zero at each stale check."""
        if self._closed:
            return b""
        check_due = self._last_check_t_s is None or (t_s - self._last_check_t_s) >= self.cfg.watchdog_check_s - 1e-9
        if check_due:
            self._last_check_t_s = t_s
            self.stale = self.is_stale(t_s)
            if self.stale:
                self._pending = False
                self._v_mps = self._w_radps = 0.0  # a late valid command must be re-sent, not replayed
                return self._emit(ZERO_COMMAND, zero=True)
        if self._pending:
            self._pending = False
            self.stale = False
            return self._emit(encode_command(self._v_mps, self._w_radps))
        return b""

    def _emit(self, line: bytes, zero: bool = False) -> bytes:
        self.lines_written += 1
        if zero:
            self.zeros_written += 1
        return line

    def close(self) -> bytes:
        """The final zero for an orderly shutdown; later submits are refused."""
        self._closed = True
        self._pending = False
        self._v_mps = self._w_radps = 0.0
        return self._emit(ZERO_COMMAND, zero=True)

    @property
    def command(self) -> tuple[float, float]:
        """The (clamped) command currently held; zero while stale."""
        return self._v_mps, self._w_radps

    def status(self, t_s: float) -> dict:
        age = None if self._last_valid_t_s is None else t_s - self._last_valid_t_s
        return {
            "v": self._v_mps,
            "w": self._w_radps,
            "stale": self.is_stale(t_s),
            "command_age_s": age,
            "accepted": self.accepted,
            "rejected_nonfinite": self.rejected_nonfinite,
            "clamped": self.clamped,
            "lines_written": self.lines_written,
            "zeros_written": self.zeros_written,
            "closed": self._closed,
        }


class BridgeRunner:
    """The bridge plus its port: writes command lines, reads Feather feedback.

    ``submit`` may be called from another thread (the control loop); ``poll``/``run`` from the
    bridge's own thread. ``decoder`` is an object with ``feed(data, t_s) -> list`` that yields
    FeatherFeedback values (drivers.feather.FeatherDecoder); ``on_feedback`` receives them.
    """

    def __init__(self, bridge: Bridge, transport, decoder=None, on_feedback: Callable[[FeatherFeedback], None] | None = None):
        self.bridge = bridge
        self.transport = transport
        self.decoder = decoder
        self.on_feedback = on_feedback
        self._lock = threading.Lock()
        self.latest_feedback: FeatherFeedback | None = None
        self.write_errors = 0
        self.feedback_lines = 0
        self.last_error = ""

    def submit(self, v_mps: float, w_radps: float, t_s: float) -> bool:
        with self._lock:
            return self.bridge.submit(v_mps, w_radps, t_s)

    def poll(self, t_s: float, read_feedback: bool = True) -> bytes:
        """One pass: write what the bridge says (returns it), then drain feedback (unless another
        thread reads it with :meth:`read_feedback`)."""
        with self._lock:
            out = self.bridge.tick(t_s)
        if out:
            try:
                self.transport.write(out)
            except TransportError as exc:
                self.write_errors += 1
                self.last_error = str(exc)
        if read_feedback:
            self._read_feedback(t_s)
        return out

    def read_feedback(self, t_s: float) -> None:
        """Read and decode what the Feather has sent (stamped ``t_s``); never blocks."""
        self._read_feedback(t_s)

    def _read_feedback(self, t_s: float) -> None:
        try:
            data = self.transport.read(4096)
        except TransportError as exc:
            self.last_error = str(exc)
            return
        if not data or self.decoder is None:
            return
        for item in self.decoder.feed(data, t_s):
            if isinstance(item, FeatherFeedback):
                self.feedback_lines += 1
                self.latest_feedback = item
                if self.on_feedback is not None:
                    self.on_feedback(item)

    def shutdown(self) -> bytes:
        """Write the final zero (best effort) and close the port."""
        with self._lock:
            out = self.bridge.close()
        try:
            self.transport.write(out)
        except TransportError as exc:
            self.write_errors += 1
            self.last_error = str(exc)
        self.transport.close()
        return out

    def run(self, stop_event: threading.Event, clock: Callable[[], float] = time.monotonic, period_s: float = 0.01) -> None:
        """Loop ``poll`` until ``stop_event`` is set, then ``shutdown``. For the app's thread."""
        try:
            while not stop_event.is_set():
                self.poll(clock())
                self.transport.wait_readable(period_s)
        finally:
            self.shutdown()

    def status(self, t_s: float) -> dict:
        with self._lock:
            st = self.bridge.status(t_s)
        fb = self.latest_feedback
        st.update({
            "connected": self.transport.connected,
            "write_errors": self.write_errors,
            "last_error": self.last_error,
            "feedback_lines": self.feedback_lines,
            "chassis_state": None if fb is None else fb.chassis_state,
            "feedback_age_s": None if fb is None else t_s - fb.t_s,
            "measured_v": None if fb is None else fb.v_mps,
            "measured_w": None if fb is None else fb.w_radps,
        })
        return st

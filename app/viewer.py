"""The Viser 3-D view of ``rownav serve`` (CONTRACT.md Sec. 1, ``--viewer-port``).

``start_viewer(port, snapshot_provider, host="127.0.0.1", *, cfg=None)`` returns at once with a
:class:`ViewerHandle`; calling the handle stops the view (it is the "stop function"). One daemon
thread of the viewer's own creates the ``viser.ViserServer`` (so a slow or failing bind never
blocks the caller), then polls ``snapshot_provider()`` at ``server.viewer_poll_hz`` (10 Hz) on
absolute deadlines and applies each snapshot to the scene (:mod:`app.viewer_scene`).

The view must never affect the robot: it only reads snapshots, it offers no control, and any
exception in the provider or in a scene update is logged (each distinct error once with its
traceback, repeats counted and summarised) and the thread goes on with the next poll.
"""

from __future__ import annotations

import logging
import threading
import time
from typing import Any, Callable

from nav.config import Config

log = logging.getLogger("rownav.viewer")
_STOP_JOIN_S = 1.0  # stop(): wait this long for the poll thread before stopping the server anyway
_ERROR_SUMMARY_S = 30.0  # repeated errors: one summary line at most this often


class _ErrorLog:
    """Log each distinct error once with its traceback, then count repeats and summarise them."""

    def __init__(self, clock: Callable[[], float]) -> None:
        self.clock = clock
        self.seen: set[tuple[str, str]] = set()
        self.count = 0
        self.repeats = 0
        self.last_summary_s = clock()

    def report(self, exc: BaseException) -> None:
        self.count += 1
        key = (type(exc).__name__, str(exc))
        if key not in self.seen and len(self.seen) < 100:
            self.seen.add(key)
            log.error("3-D view: update failed (%s: %s); the view goes on", key[0], key[1], exc_info=exc)
            return
        self.repeats += 1
        now = self.clock()
        if now - self.last_summary_s >= _ERROR_SUMMARY_S:
            log.warning("3-D view: %d more update errors in the last %.0f s", self.repeats, now - self.last_summary_s)
            self.repeats, self.last_summary_s = 0, now


class ViewerHandle:
    """A running 3-D view. Call it (or :meth:`stop`) to stop; attributes are for logs and tests.

    ``ready`` is set once the server is bound (``port`` then holds the bound port, which differs
    from the requested one for port 0, or when viser moved on from a busy port) or its start
    failed (``failed`` set, ``port`` None). ``updates`` counts applied snapshots, ``errors`` the
    failed polls. ``scene`` is the :class:`app.viewer_scene.ViewerScene` (its node handles).
    """

    def __init__(self, port: int, provider: Callable[[], dict], host: str, cfg: Config,
                 clock: Callable[[], float]) -> None:
        self.requested_port = port
        self.host = host
        self.cfg = cfg
        self.provider = provider
        self.clock = clock
        self.port: int | None = None
        self.server: Any = None
        self.scene: Any = None
        self.ready = threading.Event()
        self.failed = False
        self.updates = 0
        self._errors = _ErrorLog(clock)
        self._stop = threading.Event()
        self._server_lock = threading.Lock()
        self._server_stopped = False
        self.thread = threading.Thread(target=self._run, name="rownav-viewer", daemon=True)

    @property
    def errors(self) -> int:
        return self._errors.count

    def alive(self) -> bool:
        return self.thread.is_alive()

    def __call__(self) -> None:
        self.stop()

    def stop(self) -> None:
        """Stop polling and the server; returns within about a second even if a poll hangs."""
        self._stop.set()
        if self.thread.is_alive() and threading.current_thread() is not self.thread:
            self.thread.join(timeout=_STOP_JOIN_S)
        self._stop_server()

    # ------------------------------------------------------------ thread

    def _stop_server(self) -> None:
        with self._server_lock:
            if self.server is None or self._server_stopped:
                return
            self._server_stopped = True
            server = self.server
        try:
            server.stop()
        except Exception as exc:  # noqa: BLE001 - a failing shutdown must not propagate
            log.warning("3-D view: stopping the server: %s: %s", type(exc).__name__, exc)

    def _start_server(self) -> bool:
        import viser

        from app.viewer_scene import ViewerScene

        try:
            server = viser.ViserServer(host=self.host, port=self.requested_port, label="rownav", verbose=False)
        except Exception as exc:  # noqa: BLE001 - no view, but the robot goes on
            log.error("3-D view: cannot start on %s:%s: %s: %s", self.host, self.requested_port,
                      type(exc).__name__, exc)
            return False
        with self._server_lock:
            self.server = server
        self.port = server.get_port()
        if self._stop.is_set():
            return False
        try:
            self.scene = ViewerScene(server, self.cfg)
        except Exception as exc:  # noqa: BLE001
            log.error("3-D view: cannot build the scene: %s: %s", type(exc).__name__, exc, exc_info=exc)
            return False
        log.info("3-D view on http://%s:%d", self.host, self.port)
        return True

    def _run(self) -> None:
        try:
            ok = self._start_server()
            if not ok and not self._stop.is_set():
                self.failed = True
            self.ready.set()
            if ok:
                self._poll()
        except BaseException as exc:  # noqa: BLE001 - the last line of defence; never raise into the process
            log.error("3-D view: thread ended: %s: %s", type(exc).__name__, exc, exc_info=exc)
            self.failed = True
            self.ready.set()
        finally:
            self._stop_server()

    def _poll(self) -> None:
        period_s = 1.0 / self.cfg.server.viewer_poll_hz
        next_s = self.clock()
        while not self._stop.is_set():
            try:
                snapshot = self.provider()
                if self._stop.is_set():  # stopped while the provider ran: the server may be gone
                    break
                self.scene.update(snapshot, self.clock())
                self.updates += 1
            except Exception as exc:  # noqa: BLE001 - see module docstring
                self._errors.report(exc)
            next_s += period_s
            now = self.clock()
            if next_s < now:  # fell behind (slow provider or client): skip, do not burst
                next_s = now
            self._stop.wait(next_s - now)


def start_viewer(port: int, snapshot_provider: Callable[[], dict], host: str = "127.0.0.1", *,
                 cfg: Config | None = None, clock: Callable[[], float] = time.monotonic) -> ViewerHandle:
    """Start the 3-D view on ``host:port`` (0: any free port) and return its stop function.

    ``snapshot_provider()`` returns the runtime's latest status snapshot (CONTRACT.md Sec. 2 plus
    ``"route"``); it is called from the viewer's thread only and must not block for long.
    """
    handle = ViewerHandle(int(port), snapshot_provider, host, cfg or Config(), clock)
    handle.thread.start()
    return handle

"""``GET /api/status`` and ``WS /api/ws/status`` (CONTRACT.md Sec. 2).

Both serve the control loop's latest immutable snapshot (:mod:`app.runtime.snapshot`) as its
JSON, serialised once per cycle by the first reader and shared: no copy, no lock, no waiting on
the loop. ``GET /api/status`` is answered on the event loop; only its token lookup goes to a
worker thread, at most ``_AUTH_THREADS`` at once (why: :func:`_status_viewer`). The websocket
pushes each new snapshot at the control rate (one per cycle; a slow client gets the newest,
never a backlog). Without a running control loop the status says so (``state`` idle,
``localization.valid`` false, reason ``control_loop_not_running``) instead of failing.

``GET /api/debug/loop`` (any token; not in the contract, for ``rownav bench loop``): the loop's
measured periods, per-phase timings of its cycles and the garbage collector's passes.
"""

from __future__ import annotations

import asyncio
import sys
from typing import Any

import anyio
from anyio.lowlevel import RunVar
from fastapi import APIRouter, Depends, Query, Request, Response, WebSocket, WebSocketDisconnect
from pydantic import BaseModel, ConfigDict

from app.api.deps import RuntimeDep, ViewerDep
from app.auth import Principal, require_viewer, ws_require_viewer
from app.runtime.snapshot import EMPTY_STATUS, make_snapshot

router = APIRouter(tags=["status"])
_OFFLINE = make_snapshot(0, 0.0, {**EMPTY_STATUS, "localization": {
    **EMPTY_STATUS["localization"], "reasons": ["control_loop_not_running"]}})
_OFFLINE_PERIOD_S = 1.0
_AUTH_THREADS = 2  # token lookups for GET /api/status at once (SQLite, a few ms each)
_AUTH_LIMITER: RunVar[anyio.CapacityLimiter] = RunVar("rownav_status_auth_limiter")


class StatusOut(BaseModel):
    """The status object; the contract's keys, plus extensions (bridge, feather, ntrip, sim, ...)."""

    model_config = ConfigDict(extra="allow")
    mode: str | None
    state: str
    mission_id: int | None
    run_id: int | None
    segment_index: int | None
    segments_done: int | None
    segment_count: int | None
    pose: dict
    errors: dict
    localization: dict
    command: dict
    datum: dict | None
    loop: dict


def _live(runtime: Any) -> bool:
    return runtime is not None and getattr(runtime, "started", False)


async def _status_viewer(request: Request) -> Principal:
    """``require_viewer`` (same 401/429 answers) in at most ``_AUTH_THREADS`` worker threads.

    Why not the app-wide thread pool (40 threads): the status is polled by every page and every
    client at the control rate; 50 pollers kept ~40 pool threads runnable, each waiting its turn
    for the GIL, and the control thread waited behind all of them at every wake-up (tens of ms;
    ``rownav bench loop``). The token lookup touches SQLite, so it stays off the event loop.
    """
    return await anyio.to_thread.run_sync(require_viewer, request, limiter=_auth_limiter())


def _auth_limiter() -> anyio.CapacityLimiter:
    """One limiter per event loop (as anyio keeps its default one): tests run several loops."""
    try:
        return _AUTH_LIMITER.get()
    except LookupError:
        limiter = anyio.CapacityLimiter(_AUTH_THREADS)
        _AUTH_LIMITER.set(limiter)
        return limiter


@router.get("/api/status", response_class=Response, responses={200: {"model": StatusOut}})
async def get_status(request: Request, _user: Principal = Depends(_status_viewer)) -> Response:
    """The latest snapshot's JSON bytes, answered on the event loop (no thread hop, no encoding)."""
    runtime = request.app.state.runtime
    body = runtime.status_body() if _live(runtime) else _OFFLINE.body
    return Response(body, media_type="application/json")


@router.get("/api/debug/loop")
def get_debug_loop(runtime: RuntimeDep, _user: ViewerDep, cycles: int = Query(0, ge=0, le=600)) -> dict:
    """The control loop's measured periods (clock ms, the rate keeper's window, oldest first) and
    per-phase timings of its cycles (``app.runtime.profile``): what ``rownav bench loop`` reads;
    ``?cycles=N`` adds the last N cycles' timings one by one."""
    if not _live(runtime):
        return {"running": False, "periods_ms": [], "phases_ms": {}}
    loop = runtime.loop
    return {"running": True, "periods_ms": loop.rate.periods_ms(), "phases_ms": loop.profile.percentiles(),
            "switch_interval_s": sys.getswitchinterval(), "cycles": loop.profile.recent(cycles),
            "gc_ms": loop.gc_pauses.stats(),
            "gc_slack": None if loop.gc_slack is None else loop.gc_slack.stats()}


@router.websocket("/api/ws/status")
async def ws_status(websocket: WebSocket, _user: Principal = Depends(ws_require_viewer)) -> None:
    runtime = websocket.app.state.runtime
    await websocket.accept()
    last = -1
    try:
        while True:
            if _live(runtime):
                snap, period = runtime.loop.snapshot, runtime.status_period_wall_s
            else:
                snap, period = _OFFLINE, _OFFLINE_PERIOD_S
            if snap.seq != last or not _live(runtime):
                await websocket.send_text(snap.json)
                last = snap.seq
            await asyncio.sleep(period)
    except (WebSocketDisconnect, RuntimeError, OSError):
        return
    except Exception as exc:  # noqa: BLE001 - websockets' ConnectionClosed and friends: the client left
        if "close" in type(exc).__name__.lower() or "disconnect" in type(exc).__name__.lower():
            return
        raise

"""``GET /api/status`` and ``WS /api/ws/status`` (CONTRACT.md Sec. 2).

Both serve the control loop's latest immutable snapshot (:mod:`app.runtime.snapshot`) as the JSON
text the loop already built: no copy, no lock, no waiting on the loop. The websocket pushes each
new snapshot at the control rate (one per cycle; a slow client gets the newest, never a backlog).
Without a running control loop the status says so (``state`` idle, ``localization.valid`` false,
reason ``control_loop_not_running``) instead of failing.
"""

from __future__ import annotations

import asyncio
from typing import Any

from fastapi import APIRouter, Depends, Response, WebSocket, WebSocketDisconnect
from pydantic import BaseModel, ConfigDict

from app.api.deps import RuntimeDep, ViewerDep
from app.auth import Principal, ws_require_viewer
from app.runtime.snapshot import EMPTY_STATUS, make_snapshot

router = APIRouter(tags=["status"])
_OFFLINE = make_snapshot(0, 0.0, {**EMPTY_STATUS, "localization": {
    **EMPTY_STATUS["localization"], "reasons": ["control_loop_not_running"]}})
_OFFLINE_PERIOD_S = 1.0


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


@router.get("/api/status", response_class=Response, responses={200: {"model": StatusOut}})
def get_status(runtime: RuntimeDep, _user: ViewerDep) -> Response:
    text = runtime.status_json() if _live(runtime) else _OFFLINE.json
    return Response(text, media_type="application/json")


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

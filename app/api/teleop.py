"""``WS /api/ws/teleop``: keyboard teleoperation (priority 255, timeout 0.5 s; paper Sec. Safety).

Operators only (``?token=``, the header or the login cookie; others are refused with close code
1008). **One operator holds the teleop lease at a time**: the first connection takes it and keeps
it until it disconnects; a second one gets ``{"error": "teleop lease held by another operator"}``
and close code 4409. While holding it the client sends ``{"v": m/s, "w": rad/s}`` at >= 5 Hz
(each message is stamped on the runtime clock and is fresh for ``safety.mux.keyboard_timeout_s``:
at ``--sim-rate K`` that is K times shorter in wall time). A malformed message is answered with
``{"error": ...}`` and ignored; the connection stays. When messages stop, the keyboard source
times out in the mux and the next source (navigation, default) drives again.
"""

from __future__ import annotations

import json
import uuid

from fastapi import APIRouter, Depends, WebSocket, WebSocketDisconnect

from app.api.runtime_calls import NO_RUNTIME
from app.auth import Principal, ws_require_operator
from app.runtime import RuntimeConflict

router = APIRouter(tags=["teleop"])
LEASE_HELD = "teleop lease held by another operator"
LEASE_CLOSE_CODE = 4409
MAX_MESSAGE_CHARS = 1024


def _parse(text: str) -> tuple[float, float]:
    if len(text) > MAX_MESSAGE_CHARS:
        raise ValueError(f"message longer than {MAX_MESSAGE_CHARS} characters")
    try:
        msg = json.loads(text)
    except ValueError:
        raise ValueError('expected JSON {"v": <m/s>, "w": <rad/s>}') from None
    if not isinstance(msg, dict) or "v" not in msg or "w" not in msg:
        raise ValueError('expected JSON {"v": <m/s>, "w": <rad/s>}')
    return msg["v"], msg["w"]


@router.websocket("/api/ws/teleop")
async def ws_teleop(websocket: WebSocket, user: Principal = Depends(ws_require_operator)) -> None:
    runtime = websocket.app.state.runtime
    await websocket.accept()
    if runtime is None or not getattr(runtime, "started", False):
        await websocket.send_json({"error": NO_RUNTIME})
        await websocket.close(code=1011, reason="control loop not running")
        return
    owner = f"{user.token_id}:{uuid.uuid4().hex}"
    if not runtime.teleop_acquire(owner):
        await websocket.send_json({"error": LEASE_HELD})
        await websocket.close(code=LEASE_CLOSE_CODE, reason=LEASE_HELD)
        return
    try:
        await websocket.send_json({"lease": "granted", "timeout_s": runtime.cfg.safety.mux.keyboard_timeout_s,
                                   "sim_rate": runtime.sim_rate})
        while True:
            message = await websocket.receive()
            if message["type"] == "websocket.disconnect":
                return
            text = message.get("text")
            if text is None and message.get("bytes") is not None:
                text = message["bytes"].decode("utf-8", "replace")
            try:
                v, w = _parse(text or "")
                runtime.teleop_command(owner, v, w)
            except (ValueError, RuntimeConflict) as exc:
                await websocket.send_json({"error": str(getattr(exc, "detail", exc))})
    except (WebSocketDisconnect, RuntimeError, OSError):
        return
    finally:
        runtime.teleop_release(owner)

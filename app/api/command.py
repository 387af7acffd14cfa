"""``POST /api/command {"v", "w"}``: the default command source (priority 20, operators only).

Stamped on the runtime clock and fresh for ``safety.mux.default_timeout_s`` (1.0 s), so a client
keeps sending it to keep it; it pre-empts navigation (10) and is pre-empted by the safety stop
(200) and the keyboard (255). Values beyond the bridge clamps are refused (422).
"""

from __future__ import annotations

from fastapi import APIRouter
from pydantic import BaseModel, ConfigDict, Field

from app.api import runtime_calls as rc
from app.api.deps import OperatorDep, RuntimeDep

router = APIRouter(tags=["command"])


class CommandIn(BaseModel):
    model_config = ConfigDict(extra="forbid")
    v: float = Field(allow_inf_nan=False, description="m/s")
    w: float = Field(allow_inf_nan=False, description="rad/s")


class CommandOut(BaseModel):
    v: float
    w: float
    source: str
    priority: int
    timeout_s: float


@router.post("/api/command", responses=rc.responses(409, 422))
def post_command(body: CommandIn, runtime: RuntimeDep, _user: OperatorDep) -> CommandOut:
    return rc.call(rc.need(runtime).set_default_command, body.v, body.w)

"""Simulation only: ``POST /api/sim/faults`` and ``POST /api/sim/pose`` (CONTRACT.md Sec. 2, SIM.md).

On hardware (or without the control loop) both answer 409 with a detail saying so. Faults are the
simulator's manual switches (``nav.sim.faults``); they hold until changed. The answer carries the
simulation time ``t_s`` (the runtime clock, as in the status) at which the world applied them.
The pose is in the map frame of the status' ``pose`` (the session datum's ENU) once a datum
exists, else in the simulated world's own frame; the robot is put there at rest.
"""

from __future__ import annotations

from typing import Literal

from fastapi import APIRouter
from pydantic import BaseModel, ConfigDict, Field

from app.api import runtime_calls as rc
from app.api.deps import OperatorDep, RuntimeDep

router = APIRouter(prefix="/api/sim", tags=["simulation"])
_LIMIT_M = 100_000.0


class FaultsIn(BaseModel):
    model_config = ConfigDict(extra="forbid")
    gnss: Literal["ok", "drop", "float"] | None = None
    heading: Literal["ok", "drop", "bad"] | None = None
    imu: Literal["ok", "drop"] | None = None
    bridge: Literal["ok", "drop"] | None = None
    baseline: Literal["ok", "wrong"] | None = None
    diff_age: Literal["ok", "stale"] | None = None
    imu_yaw: Literal["ok", "jump"] | None = None
    garbage: Literal["ok", "gnss", "imu", "um982", "feather", "all"] | None = None


class FaultsOut(BaseModel):
    faults: dict[str, str]
    t_s: float


class PoseIn(BaseModel):
    model_config = ConfigDict(extra="forbid")
    x: float = Field(allow_inf_nan=False, ge=-_LIMIT_M, le=_LIMIT_M, description="m, east")
    y: float = Field(allow_inf_nan=False, ge=-_LIMIT_M, le=_LIMIT_M, description="m, north")
    psi: float = Field(allow_inf_nan=False, ge=-100.0, le=100.0, description="rad, ENU yaw")


class PoseOut(BaseModel):
    x: float
    y: float
    psi: float
    lat: float
    lon: float
    frame: str
    t_s: float


@router.post("/faults", responses=rc.responses(409, 422))
def set_faults(body: FaultsIn, runtime: RuntimeDep, _user: OperatorDep) -> FaultsOut:
    return rc.call(rc.need(runtime).sim_faults, body.model_dump(exclude_none=True))


@router.post("/pose", responses=rc.responses(409))
def set_pose(body: PoseIn, runtime: RuntimeDep, _user: OperatorDep) -> PoseOut:
    return rc.call(rc.need(runtime).sim_pose, body.x, body.y, body.psi)

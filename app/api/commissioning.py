"""``GET/POST /api/commissioning``: the geometric checks recorded before autonomous runs.

The paper ("Implementation and Reuse Guidance") asks to verify the IMU/antenna geometry, the sign
of a known rotation, a fixed datum and the signed e_y convention before tuning or driving. The
page guides the operator through them; each result ``{"check", "passed", "readings"}`` is stored
with a timestamp and the operator token's label. GET lists every record, oldest first (the page
takes the newest per check), with ``latest`` the newest per check name.
"""

from __future__ import annotations

import json
from datetime import datetime

from fastapi import APIRouter, HTTPException, status
from pydantic import BaseModel, ConfigDict, Field
from sqlalchemy import select

from app.api.deps import OperatorDep, SessionDep, ViewerDep
from app.models import CommissioningCheck

router = APIRouter(prefix="/api/commissioning", tags=["commissioning"])
MAX_READINGS_CHARS = 16_384
MAX_RECORDS = 1000


class CheckIn(BaseModel):
    model_config = ConfigDict(extra="forbid")
    check: str = Field(min_length=1, max_length=40, pattern=r"^[a-z0-9_]+$", description="e.g. yaw_left, ey_sign")
    passed: bool
    readings: dict = Field(default_factory=dict, description="what was measured (JSON object)")


class CheckOut(BaseModel):
    id: int
    check: str
    passed: bool
    readings: dict
    at: datetime
    by: str


class CheckList(BaseModel):
    results: list[CheckOut]
    latest: dict[str, CheckOut]


def _out(row: CommissioningCheck) -> CheckOut:
    return CheckOut(id=row.id, check=row.check_name, passed=row.passed, readings=row.readings or {},
                    at=row.recorded_at, by=row.recorded_by)


@router.get("")
def list_checks(session: SessionDep, _user: ViewerDep) -> CheckList:
    rows = list(session.scalars(select(CommissioningCheck).order_by(CommissioningCheck.id.desc()).limit(MAX_RECORDS)))
    results = [_out(r) for r in reversed(rows)]
    latest: dict[str, CheckOut] = {}
    for r in results:
        latest[r.check] = r
    return CheckList(results=results, latest=latest)


@router.post("", status_code=status.HTTP_201_CREATED, responses={422: {"description": "bad check"}})
def record_check(body: CheckIn, session: SessionDep, user: OperatorDep) -> CheckOut:
    try:
        text = json.dumps(body.readings, allow_nan=False)
    except ValueError:
        raise HTTPException(422, detail="readings must be JSON without NaN or infinity") from None
    if len(text) > MAX_READINGS_CHARS:
        raise HTTPException(422, detail=f"readings longer than {MAX_READINGS_CHARS} characters as JSON")
    row = CommissioningCheck(check_name=body.check, passed=body.passed, readings=body.readings, recorded_by=user.label)
    session.add(row)
    session.commit()
    session.refresh(row)
    return _out(row)

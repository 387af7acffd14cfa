"""``GET /api/health``: the only route that needs no token."""

from __future__ import annotations

from fastapi import APIRouter
from pydantic import BaseModel

from app.version import VERSION

router = APIRouter(prefix="/api", tags=["health"])


class Health(BaseModel):
    status: str
    version: str


@router.get("/health")
def health() -> Health:
    return Health(status="ok", version=VERSION)

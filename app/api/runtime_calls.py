"""Shared by the runtime's routes: the runtime dependency and its errors as HTTP answers.

Without a runtime (``create_app`` without one, as in tests of the HTTP layer) the control-loop
routes answer 409 "the control loop is not running" (a state conflict, never a 5xx); routes that
only read the database work as usual.
"""

from __future__ import annotations

from typing import Any, Callable, TypeVar

from fastapi import HTTPException, status

from app.runtime import RuntimeConflict

T = TypeVar("T")
NO_RUNTIME = "the control loop is not running (start the appliance with `rownav serve`)"


def need(runtime: Any) -> Any:
    if runtime is None or not getattr(runtime, "started", False):
        raise HTTPException(status.HTTP_409_CONFLICT, detail=NO_RUNTIME)
    return runtime


def call(fn: Callable[..., T], *args: Any, **kw: Any) -> T:
    """Run a runtime call; RuntimeConflict becomes the HTTP error it names."""
    try:
        return fn(*args, **kw)
    except RuntimeConflict as exc:
        raise HTTPException(exc.status, detail=exc.detail) from None


def responses(*codes: int) -> dict:
    text = {404: "no such run or mission", 409: "refused in the current state (the detail says why)",
            422: "bad value", 503: "the control loop did not answer in time"}
    return {c: {"description": text.get(c, "")} for c in codes}

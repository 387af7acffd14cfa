"""Typed dependencies for route handlers: DB session, configuration, principal, runtime.

Handlers declare what they need (``session: SessionDep``, ``user: OperatorDep``) and only
validate, authorize, delegate and return a public model (FastAPI full-stack template style).
"""

from __future__ import annotations

from typing import Annotated, Any, Iterator

from fastapi import Depends, Request
from sqlmodel import Session

from app.auth import Principal, require_operator, require_viewer
from nav.config import Config


def get_session(request: Request) -> Iterator[Session]:
    with request.app.state.sessions() as session:
        yield session


def get_config(request: Request) -> Config:
    return request.app.state.cfg


def get_runtime(request: Request) -> Any:
    return request.app.state.runtime


SessionDep = Annotated[Session, Depends(get_session)]
ConfigDep = Annotated[Config, Depends(get_config)]
RuntimeDep = Annotated[Any, Depends(get_runtime)]
ViewerDep = Annotated[Principal, Depends(require_viewer)]
OperatorDep = Annotated[Principal, Depends(require_operator)]

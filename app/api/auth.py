"""Browser login: ``POST /api/auth/login``, ``POST /api/auth/logout``, ``GET /api/auth/me``, and the
operators' view of the logins: ``GET /api/auth/sessions``, ``DELETE /api/auth/sessions/{id}``.

Login exchanges a token for a server-side login session (:mod:`app.auth`): an HttpOnly,
SameSite=Strict cookie holding a random session secret, never the token (the page's JavaScript
never holds either; other sites cannot send the cookie; the cookie is useless as a bearer token).
The session lives ``server.session_cookie_max_age_s``, acts with its token's current role, and
ends at logout (its row is deleted, so a copied cookie gets 401), when its token is revoked, or
when an operator deletes it (a phone lost in the field, without revoking the token the scripts
use). Logging in again from the same browser replaces its previous session.

Failed logins are rate-limited per client address (``server.login_max_failures`` per
``server.login_window_s``, 429 + Retry-After); a success does not clear the count, so a valid
token cannot be used to launder guesses.
"""

from __future__ import annotations

from datetime import datetime
from typing import Annotated

from fastapi import APIRouter, HTTPException, Path, Request, Response, status
from pydantic import BaseModel, Field
from sqlalchemy import select

from app.api.deps import ConfigDep, OperatorDep, SessionDep, ViewerDep
from app.api.schemas import MAX_ID
from app.auth import (COOKIE_NAME, Role, client_key, create_login_session, end_login_session, lookup,
                      too_many)
from app.models import LoginSession, Token, utcnow

router = APIRouter(prefix="/api/auth", tags=["auth"])


class LoginIn(BaseModel):
    token: str = Field(min_length=1, max_length=512)


class Identity(BaseModel):
    role: Role
    label: str
    token_id: int
    session_id: int | None = Field(None, description="the login session (null when not via the cookie)")


class LoginSessionOut(BaseModel):
    id: int
    token_id: int
    label: str = Field(description="label of the token the login was made with")
    role: Role
    created_at: datetime
    expires_at: datetime
    last_used: datetime | None
    client: str = Field(description="client address at login")
    user_agent: str
    current: bool = Field(description="the session making this request")


def _clear_cookie(response: Response) -> None:
    response.delete_cookie(COOKIE_NAME, path="/", httponly=True, samesite="strict")


@router.post("/login", responses={401: {"description": "invalid token"}, 429: {"description": "rate-limited"}})
def login(body: LoginIn, request: Request, response: Response, cfg: ConfigDep) -> Identity:
    limiter = request.app.state.login_limiter
    key = client_key(request)
    if (retry := limiter.retry_after_s(key)) is not None:
        raise too_many(retry)
    token = body.token.strip()
    row = lookup(request.app.state.sessions, token) if token else None
    if row is None:
        limiter.record_failure(key)
        raise HTTPException(status.HTTP_401_UNAUTHORIZED, detail="invalid or revoked token",
                            headers={"WWW-Authenticate": "Bearer"})
    max_age_s = cfg.server.session_cookie_max_age_s
    session, secret = create_login_session(request.app.state.sessions, row.id, max_age_s, key,  # type: ignore[arg-type]
                                           request.headers.get("user-agent", ""),
                                           replaces=request.cookies.get(COOKIE_NAME) or None)
    response.set_cookie(COOKIE_NAME, secret, max_age=max_age_s, path="/",
                        httponly=True, samesite="strict", secure=request.url.scheme == "https")
    return Identity(role=row.role, label=row.label, token_id=row.id, session_id=session.id)  # type: ignore[arg-type]


@router.post("/logout", status_code=status.HTTP_204_NO_CONTENT)
def logout(request: Request, response: Response) -> None:
    """Ends this browser's login session and clears the cookie; needs no token (logging out can
    never be refused; an unknown or expired cookie is simply cleared)."""
    secret = request.cookies.get(COOKIE_NAME)
    if secret:
        end_login_session(request.app.state.sessions, secret)
    _clear_cookie(response)


@router.get("/me")
def me(user: ViewerDep) -> Identity:
    return Identity(role=user.role, label=user.label, token_id=user.token_id, session_id=user.session_id)


@router.get("/sessions")
def list_sessions(session: SessionDep, user: OperatorDep) -> list[LoginSessionOut]:
    """The login sessions that are still valid, oldest first."""
    rows = session.execute(select(LoginSession, Token).join(Token, Token.id == LoginSession.token_id)
                           .where(LoginSession.expires_at > utcnow()).order_by(LoginSession.id))
    return [LoginSessionOut(id=s.id, token_id=t.id, label=t.label, role=t.role,  # type: ignore[arg-type]
                            created_at=s.created_at, expires_at=s.expires_at, last_used=s.last_used,
                            client=s.client, user_agent=s.user_agent, current=s.id == user.session_id)
            for s, t in rows]


@router.delete("/sessions/{session_id}", status_code=status.HTTP_204_NO_CONTENT,
               responses={404: {"description": "no such login session"}})
def delete_session(session_id: Annotated[int, Path(ge=1, le=MAX_ID)], response: Response, session: SessionDep,
                   user: OperatorDep) -> None:
    """Ends a login session (that browser's next request gets 401); the token stays valid."""
    row = session.get(LoginSession, session_id)
    if row is None:
        raise HTTPException(status.HTTP_404_NOT_FOUND, detail=f"no login session {session_id}")
    session.delete(row)
    session.commit()
    if session_id == user.session_id:
        _clear_cookie(response)

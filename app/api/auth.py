"""Browser login: ``POST /api/auth/login``, ``POST /api/auth/logout``, ``GET /api/auth/me``.

Login exchanges a token for an HttpOnly, SameSite=Strict cookie (the page's JavaScript never
holds the token; other sites cannot send the cookie). Failed logins are rate-limited per client
address (``server.login_max_failures`` per ``server.login_window_s``, 429 + Retry-After); a
success does not clear the count, so a valid token cannot be used to launder guesses.
"""

from __future__ import annotations

from fastapi import APIRouter, HTTPException, Request, Response, status
from pydantic import BaseModel, Field

from app.api.deps import ConfigDep, ViewerDep
from app.auth import COOKIE_NAME, Role, client_key, lookup, too_many

router = APIRouter(prefix="/api/auth", tags=["auth"])


class LoginIn(BaseModel):
    token: str = Field(min_length=1, max_length=512)


class Identity(BaseModel):
    role: Role
    label: str
    token_id: int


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
    response.set_cookie(COOKIE_NAME, token, max_age=cfg.server.session_cookie_max_age_s, path="/",
                        httponly=True, samesite="strict", secure=request.url.scheme == "https")
    return Identity(role=row.role, label=row.label, token_id=row.id)  # type: ignore[arg-type]


@router.post("/logout", status_code=status.HTTP_204_NO_CONTENT)
def logout(response: Response) -> None:
    """Clears the login cookie; needs no token (logging out can never be refused)."""
    response.delete_cookie(COOKIE_NAME, path="/", httponly=True, samesite="strict")


@router.get("/me")
def me(user: ViewerDep) -> Identity:
    return Identity(role=user.role, label=user.label, token_id=user.token_id)

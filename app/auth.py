"""Bearer-token authentication (CONTRACT.md Sec. 2): roles, hashing, login sessions, rate limit.

- Roles: a **viewer** watches (every GET, the status websocket); an **operator** may also move
  the robot or change data (every other method, teleop). ``require_viewer`` /
  ``require_operator`` are the FastAPI dependencies; ``ws_require_viewer`` /
  ``ws_require_operator`` the websocket ones (``?token=``, the header, or the login cookie).
- Login sessions: the browser logs in with a token and gets a cookie holding a *session secret*
  (``secrets.token_urlsafe(32)``, stored only as its sha256 in ``login_sessions``), never the
  token. The header and ``?token=`` accept tokens only; the cookie accepts session secrets only.
  A session is valid while its row exists, has not expired (``server.session_cookie_max_age_s``
  after login) and its token still exists; it acts with the token's *current* role and label.
  Logout deletes the row, so a copied cookie dies with it; revoking a token, or a change of
  ``ROWNAV_TOKEN`` (the env token's hash replaced or removed), deletes that token's sessions.
  Expired rows are purged at each login.
- Tokens are ``secrets.token_urlsafe(32)`` (256 random bits) and stored only as their sha256.
  A slow salted KDF exists to protect *guessable* passwords; a 256-bit random token cannot be
  guessed or found in a precomputed table, so one unsalted sha256 is as strong and lets the
  lookup be one indexed query. ``ROWNAV_TOKEN`` is chosen by a person and may be weak: off the
  loopback interface one shorter than ``server.min_token_chars`` is refused.
- Failed attempts (a wrong token at login, in the header or in ``?token=``) are counted per
  client address; past ``server.login_max_failures`` within ``server.login_window_s`` every
  attempt from that address gets 429 with ``Retry-After`` *before* the token is checked, so a
  blocked client learns nothing. A stale, unknown or expired login cookie does not count (the
  page just re-logs in; the secret is 256 random bits, so the cookie is no guessing channel).
"""

from __future__ import annotations

import hashlib
import math
import secrets
import sys
import threading
import time
from collections import deque
from dataclasses import dataclass
from datetime import datetime, timedelta
from typing import Callable, Literal

from fastapi import HTTPException, Request, WebSocket, WebSocketException, status
from sqlalchemy import delete, func, select
from sqlalchemy.orm import Session, sessionmaker

from app.models import LoginSession, Token, utcnow

Role = Literal["viewer", "operator"]
COOKIE_NAME = "rownav_session"
ENV_VAR = "ROWNAV_TOKEN"
ENV_LABEL = "from ROWNAV_TOKEN"
INITIAL_LABEL = "generated at first start"
_LAST_USED_RESOLUTION = timedelta(seconds=60)  # at most one last_used write per token/session a minute
CLIENT_CHARS = 100  # login_sessions.client
USER_AGENT_CHARS = 200  # login_sessions.user_agent
_LOOPBACK = {"127.0.0.1", "::1", "localhost"}
WS_POLICY_VIOLATION = 1008


def hash_token(token: str) -> str:
    return hashlib.sha256(token.encode("utf-8")).hexdigest()


def generate_token() -> str:
    return secrets.token_urlsafe(32)


@dataclass(frozen=True, slots=True)
class Principal:
    token_id: int
    role: Role
    label: str
    via: Literal["header", "cookie", "query"]
    session_id: int | None = None  # the login session (via == "cookie" only)

    @property
    def is_operator(self) -> bool:
        return self.role == "operator"


class AuthSetupError(ValueError):
    """The operator token cannot be set up safely (message says why)."""


def ensure_operator_token(sessions: sessionmaker[Session], env_token: str | None, host: str,
                          min_chars: int) -> str | None:
    """Make sure an operator can log in; return a newly generated token (print it once) or None.

    ``ROWNAV_TOKEN`` set: its hash is the one env-sourced operator token (replaced when the
    variable changes). Unset: a previous env token is removed, and when no operator token remains
    one is generated. Replacing or removing the env token's hash deletes its login sessions.
    """
    env_token = (env_token or "").strip() or None
    if env_token is not None and len(env_token) < min_chars:
        msg = f"{ENV_VAR} is shorter than {min_chars} characters (server.min_token_chars)"
        if host not in _LOOPBACK:
            raise AuthSetupError(f"{msg}; refused while serving on {host}")
        print(f"rownav: warning: {msg}; acceptable only on the loopback interface", file=sys.stderr)
    with sessions() as s, s.begin():
        env_row = s.scalars(select(Token).where(Token.label == ENV_LABEL)).first()
        if env_token is not None:
            digest = hash_token(env_token)
            clash = s.scalars(select(Token).where(Token.hash == digest)).first()
            if clash is not None and clash is not env_row:
                clash.role = "operator"
                if env_row is not None:
                    delete_token_sessions(s, env_row.id)
                    s.delete(env_row)
            elif env_row is None:
                s.add(Token(hash=digest, role="operator", label=ENV_LABEL))
            else:
                if env_row.hash != digest:  # a new secret: logins made with the old one end
                    delete_token_sessions(s, env_row.id)
                env_row.hash, env_row.role = digest, "operator"
            return None
        if env_row is not None:
            delete_token_sessions(s, env_row.id)
            s.delete(env_row)
            s.flush()
        operators = s.scalar(select(func.count()).select_from(Token).where(Token.role == "operator"))
        if operators:
            return None
        token = generate_token()
        s.add(Token(hash=hash_token(token), role="operator", label=INITIAL_LABEL))
        return token


def create_token(sessions: sessionmaker[Session], role: Role, label: str) -> tuple[Token, str]:
    token = generate_token()
    with sessions() as s, s.begin():
        row = Token(hash=hash_token(token), role=role, label=label)
        s.add(row)
    return row, token


def lookup(sessions: sessionmaker[Session], token: str) -> Token | None:
    """The token's row (and a throttled ``last_used`` update), or None."""
    digest = hash_token(token)
    with sessions() as s:
        row = s.scalars(select(Token).where(Token.hash == digest)).first()
        if row is None:
            return None
        now = utcnow()
        if row.last_used is None or now - row.last_used > _LAST_USED_RESOLUTION:
            row.last_used = now
            s.commit()
        return row


# ---------------------------------------------------------------- login sessions


def delete_token_sessions(s: Session, token_id: int | None) -> int:
    """Delete every login session made with ``token_id`` inside ``s``'s transaction; the count.

    Explicit, so revocation does not depend on ``PRAGMA foreign_keys`` (ON DELETE CASCADE).
    """
    if token_id is None:
        return 0
    return s.execute(delete(LoginSession).where(LoginSession.token_id == token_id)).rowcount


def create_login_session(sessions: sessionmaker[Session], token_id: int, lifetime_s: float, client: str,
                         user_agent: str, replaces: str | None = None) -> tuple[LoginSession, str]:
    """A new session for ``token_id`` and its secret (the cookie value; only its hash is stored).

    Purges expired sessions, and the session whose secret is ``replaces`` (the browser's previous
    cookie, overwritten by this login), in the same transaction.
    """
    secret = secrets.token_urlsafe(32)
    now = utcnow()
    with sessions() as s, s.begin():
        s.execute(delete(LoginSession).where(LoginSession.expires_at <= now))
        if replaces:
            s.execute(delete(LoginSession).where(LoginSession.hash == hash_token(replaces)))
        row = LoginSession(hash=hash_token(secret), token_id=token_id, created_at=now,
                           expires_at=now + timedelta(seconds=lifetime_s),
                           client=client[:CLIENT_CHARS], user_agent=user_agent[:USER_AGENT_CHARS])
        s.add(row)
    return row, secret


def lookup_login_session(sessions: sessionmaker[Session], secret: str,
                         now: datetime | None = None) -> tuple[LoginSession, Token] | None:
    """The session and its token for a cookie secret (throttled ``last_used`` on both), or None
    when the secret is unknown, the session expired or its token is gone."""
    now = now or utcnow()
    with sessions() as s:
        found = s.execute(select(LoginSession, Token).join(Token, Token.id == LoginSession.token_id)
                          .where(LoginSession.hash == hash_token(secret))).first()
        if found is None:
            return None
        row, token = found
        if row.expires_at <= now:
            return None
        dirty = False
        for used in (row, token):  # the token list's last_used also counts its browser logins
            if used.last_used is None or now - used.last_used > _LAST_USED_RESOLUTION:
                used.last_used = now
                dirty = True
        if dirty:
            s.commit()
        return row, token


def end_login_session(sessions: sessionmaker[Session], secret: str) -> bool:
    """Delete the session whose secret is ``secret`` (logout); True when there was one."""
    with sessions() as s, s.begin():
        return bool(s.execute(delete(LoginSession).where(LoginSession.hash == hash_token(secret))).rowcount)


# ---------------------------------------------------------------- rate limit


class LoginLimiter:
    """Failed-attempt counter per client address over a sliding window (thread-safe)."""

    def __init__(self, max_failures: int, window_s: float, clock: Callable[[], float] = time.monotonic):
        self.max_failures = max_failures
        self.window_s = window_s
        self.clock = clock
        self._failures: dict[str, deque[float]] = {}
        self._lock = threading.Lock()

    def _prune(self, key: str, now: float) -> deque[float]:
        q = self._failures.setdefault(key, deque())
        while q and now - q[0] >= self.window_s:
            q.popleft()
        return q

    def retry_after_s(self, key: str) -> int | None:
        """Seconds until ``key`` may try again, or None when it is not blocked."""
        with self._lock:
            now = self.clock()
            q = self._prune(key, now)
            if len(q) < self.max_failures:
                if not q:
                    self._failures.pop(key, None)
                return None
            return max(1, math.ceil(q[-self.max_failures] + self.window_s - now))

    def record_failure(self, key: str) -> None:
        with self._lock:
            self._prune(key, self.clock()).append(self.clock())

    def reset(self, key: str) -> None:
        with self._lock:
            self._failures.pop(key, None)


def client_key(conn: Request | WebSocket) -> str:
    return conn.client.host if conn.client else "unknown"


def too_many(retry_s: int) -> HTTPException:
    return HTTPException(status.HTTP_429_TOO_MANY_REQUESTS,
                         detail=f"too many failed attempts from this address; retry in {retry_s} s",
                         headers={"Retry-After": str(retry_s)})


# ---------------------------------------------------------------- dependencies


def _bearer(header: str | None) -> str | None:
    if not header:
        return None
    scheme, _, value = header.partition(" ")
    if scheme.lower() != "bearer":
        return None
    return value.strip() or None


def _authenticate(conn: Request | WebSocket, allow_query: bool) -> Principal | str:
    """A principal, or the reason for 401 (raises 429 when the address is blocked)."""
    state = conn.app.state
    limiter: LoginLimiter = state.login_limiter
    token, via = _bearer(conn.headers.get("authorization")), "header"
    if token is None and allow_query:
        token, via = conn.query_params.get("token") or None, "query"
    if token is None:
        secret = conn.cookies.get(COOKIE_NAME) or None
        if secret is None:
            return "missing bearer token (Authorization: Bearer <token>) or login cookie"
        # a session secret, never a token; not counted as a failure (see the module docstring)
        found = lookup_login_session(state.sessions, secret)
        if found is None:
            return "login session expired or ended; log in again"
        session, row = found
        return Principal(row.id, row.role, row.label, "cookie", session.id)  # type: ignore[arg-type]
    key = client_key(conn)
    if (retry := limiter.retry_after_s(key)) is not None:
        raise too_many(retry)
    row = lookup(state.sessions, token)
    if row is None:
        limiter.record_failure(key)
        return "invalid or revoked token"
    return Principal(row.id, row.role, row.label, via)  # type: ignore[arg-type]


def _unauthorized(reason: str) -> HTTPException:
    return HTTPException(status.HTTP_401_UNAUTHORIZED, detail=reason, headers={"WWW-Authenticate": "Bearer"})


def require_viewer(request: Request) -> Principal:
    """Any valid token (viewer or operator); 401 otherwise."""
    result = _authenticate(request, allow_query=False)
    if isinstance(result, str):
        raise _unauthorized(result)
    return result


def require_operator(request: Request) -> Principal:
    """An operator token; 401 without a valid token, 403 for a viewer."""
    principal = require_viewer(request)
    if not principal.is_operator:
        raise HTTPException(status.HTTP_403_FORBIDDEN, detail="operator role required (this token is a viewer)")
    return principal


def _ws(websocket: WebSocket, operator: bool) -> Principal:
    try:
        result = _authenticate(websocket, allow_query=True)
    except HTTPException as exc:
        raise WebSocketException(WS_POLICY_VIOLATION, reason=str(exc.detail)) from None
    if isinstance(result, str):
        raise WebSocketException(WS_POLICY_VIOLATION, reason=result)
    if operator and not result.is_operator:
        raise WebSocketException(WS_POLICY_VIOLATION, reason="operator role required")
    return result


def ws_require_viewer(websocket: WebSocket) -> Principal:
    """Websocket dependency: ``?token=``, the Authorization header or the cookie; closes 1008."""
    return _ws(websocket, operator=False)


def ws_require_operator(websocket: WebSocket) -> Principal:
    return _ws(websocket, operator=True)

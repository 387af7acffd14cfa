"""The app factory: routers, the static page, JSON errors, migrations and the token at start.

``create_app(cfg, db_path, runtime=None)`` returns a FastAPI app with:

- ``app.state``: ``cfg``, ``db_path``, ``engine``, ``sessions`` (session factory), ``runtime``
  (the control-loop object, or None), ``login_limiter``;
- the routers of :mod:`app.api`; more can be added after creation with ``app.include_router``
  (the web page is served as the router's *fallback*, not as a mount at ``/``, so a route added
  later is never shadowed by the static files);
- a lifespan that applies the migrations, makes sure an operator token exists (a generated one is
  printed once), marks runs left active by a previous process ``interrupted`` (CONTRACT.md
  Sec. 3), then calls ``runtime.start()`` and at shutdown ``runtime.stop()`` when present;
- errors always JSON ``{"detail": ...}``: FastAPI's 422 list (with non-finite inputs made JSON
  safe), 503 while the database is locked, and a bare 500 without traceback for anything else.
"""

from __future__ import annotations

import logging
import math
import os
from contextlib import asynccontextmanager
from pathlib import Path
from typing import Any

from fastapi import FastAPI, HTTPException, Request
from fastapi.encoders import jsonable_encoder
from fastapi.exceptions import RequestValidationError
from fastapi.responses import JSONResponse
from sqlalchemy import func, select
from sqlalchemy.exc import OperationalError
from starlette.concurrency import run_in_threadpool
from starlette.staticfiles import StaticFiles

from app import auth
from app.api import auth as auth_routes
from app.api import health, missions, tokens
from app.api import command, commissioning, runs, sim, status, teleop
from app.db import make_engine, session_factory, upgrade
from app.models import ACTIVE_RUN_STATES, Run, RunEvent, RunSample
from app.version import VERSION
from nav.config import Config

log = logging.getLogger("rownav.server")
WEB_DIR = Path(__file__).resolve().parents[1] / "web"
_MULTIPART_SLACK_BYTES = 64 * 1024  # boundaries, part headers and the name field around the file


def prepare_database(cfg: Config, db_path: str | Path, sessions: Any, announce: bool = True) -> str | None:
    """Migrate, ensure the operator token, interrupt stale runs; return a new token (or None).

    Idempotent: ``rownav serve`` calls it before the server starts (to print the token before
    uvicorn's log) and the lifespan calls it again.
    """
    upgrade(db_path, busy_timeout_s=cfg.server.db_busy_timeout_s)
    token = auth.ensure_operator_token(sessions, os.environ.get(auth.ENV_VAR), cfg.server.host,
                                       cfg.server.min_token_chars)
    if token is not None and announce:
        print(f"rownav: operator login token (shown once, stored hashed): {token}", flush=True)
    interrupt_stale_runs(sessions)
    return token


def interrupt_stale_runs(sessions: Any) -> list[int]:
    """Runs still active in the database belong to a process that stopped: mark them interrupted."""
    stale = ACTIVE_RUN_STATES - {"interrupted"}
    with sessions() as s, s.begin():
        runs = list(s.scalars(select(Run).where(Run.state.in_(stale))))
        for run in runs:
            # on the run log's time axis: where its rows and events stopped
            t_s = max([t for t in (s.scalar(select(func.max(RunSample.t)).where(RunSample.run_id == run.id)),
                                   s.scalar(select(func.max(RunEvent.t)).where(RunEvent.run_id == run.id)))
                       if t is not None], default=0.0)
            s.add(RunEvent(run_id=run.id, t=t_s, from_state=run.state, to_state="interrupted",
                           reason="process_restart"))
            run.state = "interrupted"
        return [r.id for r in runs]


def _json_safe(value: Any) -> Any:
    if isinstance(value, float) and not math.isfinite(value):
        return str(value)
    if isinstance(value, dict):
        return {k: _json_safe(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_json_safe(v) for v in value]
    if isinstance(value, (bytes, bytearray)):
        return value[:200].decode("utf-8", "replace")
    return value


async def _validation_error(_request: Request, exc: RequestValidationError) -> JSONResponse:
    """FastAPI's default 422 body (the list naming each field), made safe for NaN/inf inputs."""
    return JSONResponse(status_code=422, content={"detail": _json_safe(jsonable_encoder(exc.errors()))})


async def _db_busy(_request: Request, exc: OperationalError) -> JSONResponse:
    if "locked" in str(exc.orig).lower() or "busy" in str(exc.orig).lower():
        return JSONResponse(status_code=503, content={"detail": "database busy, retry"}, headers={"Retry-After": "1"})
    log.error("database error: %s", exc.orig)
    return JSONResponse(status_code=500, content={"detail": "internal server error (database)"})


async def _unexpected(_request: Request, exc: Exception) -> JSONResponse:
    log.error("unhandled %s: %s", type(exc).__name__, exc, exc_info=exc)
    return JSONResponse(status_code=500, content={"detail": "internal server error"})


class BodyLimit:
    """Refuse request bodies over ``max_bytes`` with a JSON 413 (Starlette's own limit answers in
    plain text): by Content-Length before reading, and while streaming for chunked uploads."""

    def __init__(self, app: Any, max_bytes: int):
        self.app, self.max_bytes = app, max_bytes

    async def __call__(self, scope, receive, send):  # noqa: ANN001, ANN204 - ASGI
        if scope["type"] != "http":
            return await self.app(scope, receive, send)
        detail = f"request body over {self.max_bytes} bytes (server.max_upload_bytes plus form overhead)"
        length = dict(scope.get("headers") or []).get(b"content-length", b"")
        if length.isdigit() and int(length) > self.max_bytes:
            return await JSONResponse({"detail": detail}, status_code=413)(scope, receive, send)
        total = 0

        async def limited():  # noqa: ANN202
            nonlocal total
            message = await receive()
            if message["type"] == "http.request":
                total += len(message.get("body", b""))
                if total > self.max_bytes:
                    raise HTTPException(413, detail=detail)
            return message

        await self.app(scope, limited, send)


def _install_web(app: FastAPI, web_dir: Path) -> None:
    """Serve ``web/`` (``index.html`` at ``/``) for paths no route matched (outside ``/api``)."""
    if not web_dir.is_dir():
        return
    static = StaticFiles(directory=web_dir, html=True)
    not_found = app.router.default

    async def fallback(scope, receive, send):  # noqa: ANN001, ANN202 - ASGI
        if scope["type"] == "http" and not scope["path"].startswith("/api/"):
            await static(scope, receive, send)
        else:
            await not_found(scope, receive, send)

    app.router.default = fallback


def create_app(cfg: Config, db_path: str, runtime: Any = None, *, web_dir: Path | None = None) -> FastAPI:
    engine = make_engine(db_path, cfg.server.db_busy_timeout_s)
    sessions = session_factory(engine)

    @asynccontextmanager
    async def lifespan(app: FastAPI):  # noqa: ANN202
        await run_in_threadpool(prepare_database, cfg, db_path, sessions)
        rt = app.state.runtime
        if rt is not None and hasattr(rt, "start"):
            rt.start()
        try:
            yield
        finally:
            if rt is not None and hasattr(rt, "stop"):
                rt.stop()
            engine.dispose()

    app = FastAPI(title="rownav", version=VERSION, lifespan=lifespan,
                  description="RTK-GNSS row navigation appliance. Every route except GET /api/health needs "
                              "`Authorization: Bearer <token>` (or the login cookie).")
    app.state.cfg = cfg
    app.state.db_path = str(db_path)
    app.state.engine = engine
    app.state.sessions = sessions
    app.state.runtime = runtime
    app.state.login_limiter = auth.LoginLimiter(cfg.server.login_max_failures, cfg.server.login_window_s)
    app.add_exception_handler(RequestValidationError, _validation_error)
    app.add_exception_handler(OperationalError, _db_busy)
    app.add_exception_handler(Exception, _unexpected)
    app.add_middleware(BodyLimit, max_bytes=cfg.server.max_upload_bytes + _MULTIPART_SLACK_BYTES)
    for module in (health, auth_routes, tokens, missions, runs, status, teleop, command, sim, commissioning):
        app.include_router(module.router)
    _install_web(app, web_dir or WEB_DIR)
    return app

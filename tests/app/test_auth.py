"""Authentication and roles (CONTRACT.md Sec. 2), through the real app on a temporary database.

The 401/403 checks enumerate the app's own routes, so every route added later is covered
without editing this file; the only exemptions are the public ones listed in PUBLIC.
"""

from __future__ import annotations

import hashlib
import re
import sqlite3

import pytest
from fastapi import Depends, WebSocket
from fastapi.routing import APIRoute, APIWebSocketRoute
from fastapi.testclient import TestClient
from starlette.websockets import WebSocketDisconnect

from app.auth import COOKIE_NAME, AuthSetupError, Principal, ensure_operator_token, ws_require_viewer
from app.server import create_app
from nav.config import Config

OPERATOR = "operator-token-for-tests-0123456789"
PUBLIC = {("GET", "/api/health"), ("POST", "/api/auth/login"), ("POST", "/api/auth/logout")}
MUTATING = {"POST", "PUT", "PATCH", "DELETE"}


def make_client(tmp_path, monkeypatch, env_token: str | None = OPERATOR, cfg: Config | None = None):
    if env_token is None:
        monkeypatch.delenv("ROWNAV_TOKEN", raising=False)
    else:
        monkeypatch.setenv("ROWNAV_TOKEN", env_token)
    app = create_app(cfg or Config(), str(tmp_path / "auth.db"))
    return app, TestClient(app)


def bearer(token: str) -> dict:
    return {"Authorization": f"Bearer {token}"}


@pytest.fixture
def client(tmp_path, monkeypatch):
    app, c = make_client(tmp_path, monkeypatch)
    with c:
        yield c


def viewer_token(client: TestClient) -> str:
    r = client.post("/api/tokens", json={"role": "viewer", "label": "laptop"}, headers=bearer(OPERATOR))
    assert r.status_code == 201, r.text
    return r.json()["token"]


def concrete(path: str) -> str:
    return re.sub(r"\{[^}]+\}", "1", path)


def all_routes(app):
    """(original route, full path) for every route, included routers flattened."""
    try:
        from fastapi.routing import iter_route_contexts  # FastAPI >= 0.16x includes routers lazily
    except ImportError:
        return [(r, r.path) for r in app.routes]
    return [(ctx.original_route, ctx.path) for ctx in iter_route_contexts(app.routes)]


def http_routes(app):
    for route, path in all_routes(app):
        if isinstance(route, APIRoute):
            for method in sorted(route.methods - {"HEAD"}):
                if (method, path) not in PUBLIC:
                    yield method, path


def test_every_protected_route_needs_a_token(client):
    routes = list(http_routes(client.app))
    assert ("POST", "/api/missions") in routes and ("DELETE", "/api/tokens/{token_id}") in routes
    for method, path in routes:
        for headers in ({}, bearer("not-a-real-token"), {"Authorization": "Basic b3A6b3A="}):
            client.app.state.login_limiter.reset("testclient")
            r = client.request(method, concrete(path), headers=headers)
            assert r.status_code == 401, (method, path, headers, r.text)
            assert r.json()["detail"], (method, path)
            assert r.headers["www-authenticate"] == "Bearer"


def test_a_viewer_may_watch_but_not_change_anything(client):
    token = viewer_token(client)
    for method, path in http_routes(client.app):
        r = client.request(method, concrete(path), headers=bearer(token))
        if method in MUTATING:
            assert r.status_code == 403, (method, path, r.text)
            assert "operator" in r.json()["detail"]
        else:
            assert r.status_code != 401, (method, path)
    assert client.get("/api/missions", headers=bearer(token)).status_code == 200


def test_every_websocket_needs_a_token(client):
    app = client.app

    @app.websocket("/api/ws/test-echo")
    async def echo(websocket: WebSocket, user: Principal = Depends(ws_require_viewer)):
        await websocket.accept()
        await websocket.send_json({"role": user.role})
        await websocket.close()

    ws_paths = [path for r, path in all_routes(app) if isinstance(r, APIWebSocketRoute)]
    assert "/api/ws/test-echo" in ws_paths
    for path in ws_paths:
        with pytest.raises(WebSocketDisconnect) as info:
            with client.websocket_connect(concrete(path)) as ws:
                ws.receive_json()
        assert info.value.code == 1008, path
    with client.websocket_connect(f"/api/ws/test-echo?token={OPERATOR}") as ws:
        assert ws.receive_json() == {"role": "operator"}


def test_login_cookie(client):
    r = client.post("/api/auth/login", json={"token": OPERATOR})
    assert r.status_code == 200 and r.json()["role"] == "operator"
    cookie = r.headers["set-cookie"]
    assert cookie.startswith(f"{COOKIE_NAME}=") and "HttpOnly" in cookie and "SameSite=strict" in cookie
    assert client.get("/api/auth/me").json()["role"] == "operator"  # the cookie alone
    token = viewer_token(client)
    client.cookies.clear()
    assert client.post("/api/auth/login", json={"token": token}).json()["role"] == "viewer"
    assert client.post("/api/missions", json={"waypoints": [{"lat": 1, "lon": 2}]}).status_code == 403
    assert client.post("/api/auth/logout").status_code == 204
    assert client.get("/api/auth/me").status_code == 401


def test_failed_logins_are_rate_limited_per_address(client):
    limiter = client.app.state.login_limiter
    now = [1000.0]
    limiter.clock = lambda: now[0]
    n, window = limiter.max_failures, limiter.window_s
    assert (n, window) == (Config().server.login_max_failures, Config().server.login_window_s)
    for _ in range(n):
        assert client.post("/api/auth/login", json={"token": "guess"}).status_code == 401
        now[0] += 1.0
    r = client.post("/api/auth/login", json={"token": OPERATOR})  # even the right one: nothing is checked
    assert r.status_code == 429
    # first failure at t=1000, window 60 s, now t=1005 -> 55 s to wait
    assert r.headers["retry-after"] == str(int(1000 + window - now[0]))
    assert client.get("/api/missions", headers=bearer(OPERATOR)).status_code == 429  # bearer is limited too
    assert client.get("/api/health").status_code == 200
    now[0] = 1000.0 + window  # the first failure leaves the window: n - 1 remain
    assert client.post("/api/auth/login", json={"token": OPERATOR}).status_code == 200


def test_wrong_bearer_tokens_count_as_failures(client):
    limiter = client.app.state.login_limiter
    for _ in range(limiter.max_failures):
        assert client.get("/api/missions", headers=bearer("wrong")).status_code == 401
    assert client.get("/api/missions", headers=bearer("wrong")).status_code == 429


def test_tokens_are_stored_hashed(tmp_path, monkeypatch, capsys):
    app, c = make_client(tmp_path, monkeypatch, env_token=None)
    with c:
        pass
    out = capsys.readouterr().out
    generated = re.search(r"operator login token \(shown once, stored hashed\): (\S+)", out).group(1)
    assert len(generated) >= 43
    app, c = make_client(tmp_path, monkeypatch, env_token=None)
    with c:
        assert "operator login token" not in capsys.readouterr().out  # printed once only
        assert c.get("/api/auth/me", headers=bearer(generated)).json()["label"] == "generated at first start"
        created = viewer_token_with(c, generated)
    raw = (tmp_path / "auth.db").read_bytes() + b"".join(p.read_bytes() for p in tmp_path.glob("auth.db-*"))
    assert generated.encode() not in raw and created.encode() not in raw
    con = sqlite3.connect(tmp_path / "auth.db")
    hashes = {h for (h,) in con.execute("SELECT hash FROM tokens")}
    con.close()
    assert hashes == {hashlib.sha256(generated.encode()).hexdigest(), hashlib.sha256(created.encode()).hexdigest()}


def viewer_token_with(c: TestClient, operator: str) -> str:
    r = c.post("/api/tokens", json={"role": "viewer"}, headers=bearer(operator))
    assert r.status_code == 201
    assert "hash" not in r.json()
    return r.json()["token"]


def test_env_token_replaces_its_predecessor_and_goes_away(tmp_path, monkeypatch, capsys):
    _, c = make_client(tmp_path, monkeypatch, env_token="first-secret-token-aaaa")
    with c:
        assert c.get("/api/auth/me", headers=bearer("first-secret-token-aaaa")).status_code == 200
    _, c = make_client(tmp_path, monkeypatch, env_token="second-secret-token-bbbb")
    with c:
        assert c.get("/api/auth/me", headers=bearer("first-secret-token-aaaa")).status_code == 401
        assert c.get("/api/auth/me", headers=bearer("second-secret-token-bbbb")).status_code == 200
    capsys.readouterr()
    _, c = make_client(tmp_path, monkeypatch, env_token=None)
    with c:
        assert c.get("/api/auth/me", headers=bearer("second-secret-token-bbbb")).status_code == 401
    assert "operator login token" in capsys.readouterr().out  # no operator left: one is generated


def test_short_env_token_refused_off_loopback(tmp_path):
    from app.db import make_engine, session_factory, upgrade

    upgrade(tmp_path / "s.db")
    sessions = session_factory(make_engine(tmp_path / "s.db"))
    with pytest.raises(AuthSetupError, match="shorter than 16"):
        ensure_operator_token(sessions, "short", "0.0.0.0", 16)
    assert ensure_operator_token(sessions, "short", "127.0.0.1", 16) is None  # warned, allowed locally


def test_token_management(client):
    token = viewer_token(client)
    listed = client.get("/api/tokens", headers=bearer(OPERATOR)).json()
    assert [t["role"] for t in listed] == ["operator", "viewer"]
    assert [t["current"] for t in listed] == [True, False]
    assert all("hash" not in t and "token" not in t for t in listed)
    assert client.get("/api/tokens", headers=bearer(token)).status_code == 403
    viewer_id = listed[1]["id"]
    assert client.delete(f"/api/tokens/{viewer_id}", headers=bearer(OPERATOR)).status_code == 204
    assert client.get("/api/missions", headers=bearer(token)).status_code == 401
    assert client.delete(f"/api/tokens/{viewer_id}", headers=bearer(OPERATOR)).status_code == 404
    r = client.delete(f"/api/tokens/{listed[0]['id']}", headers=bearer(OPERATOR))
    assert r.status_code == 409 and "last operator" in r.json()["detail"]
    r = client.post("/api/tokens", json={"role": "operator", "label": "from ROWNAV_TOKEN"}, headers=bearer(OPERATOR))
    assert r.status_code == 422 and "reserved" in r.json()["detail"]

"""Server-side login sessions (app.auth, app.api.auth): the cookie holds a session secret, never
the token; logout, revocation, an env-token change and expiry end sessions; operators list and
delete them. Through the real app on a temporary database, with test_auth's clients."""

from __future__ import annotations

import hashlib
import json
from datetime import timedelta
from pathlib import Path

import pytest
from fastapi.testclient import TestClient
from sqlalchemy import func, select
from starlette.websockets import WebSocketDisconnect

from app.api.schemas import MAX_ID
from app.auth import COOKIE_NAME, ensure_operator_token
from app.models import LoginSession, utcnow
from nav.config import Config
from tests.app.test_auth import OPERATOR, bearer, make_client, viewer_token

sha256 = lambda text: hashlib.sha256(text.encode()).hexdigest()  # noqa: E731


@pytest.fixture
def client(tmp_path, monkeypatch):
    _, c = make_client(tmp_path, monkeypatch)
    with c:
        yield c


def login(client: TestClient, token: str = OPERATOR) -> tuple[str, dict]:
    """Log ``client`` in with ``token`` (its jar holds only the new cookie); (secret, answer)."""
    r = client.post("/api/auth/login", json={"token": token})
    assert r.status_code == 200, r.text
    secret = r.cookies[COOKIE_NAME]
    use_cookie(client, secret)
    return secret, r.json()


def use_cookie(client: TestClient, value: str) -> None:
    client.cookies.clear()
    client.cookies.set(COOKIE_NAME, value)


def session_rows(client: TestClient) -> list[LoginSession]:
    with client.app.state.sessions() as s:
        return list(s.scalars(select(LoginSession).order_by(LoginSession.id)))


def second_browser(client: TestClient, user_agent: str) -> TestClient:
    """Another cookie jar on the same running app (the lifespan already ran)."""
    return TestClient(client.app, headers={"User-Agent": user_agent})


def test_the_cookie_is_a_session_secret_not_the_token(client):
    r = client.post("/api/auth/login", json={"token": OPERATOR})
    assert r.status_code == 200
    answer, secret = r.json(), client.cookies[COOKIE_NAME]
    assert secret not in (OPERATOR, sha256(OPERATOR)) and len(secret) >= 43
    cookie = r.headers["set-cookie"]
    assert "HttpOnly" in cookie and "SameSite=strict" in cookie and "secure" not in cookie.lower()
    assert f"Max-Age={Config().server.session_cookie_max_age_s}" in cookie
    [row] = session_rows(client)
    assert row.hash == sha256(secret) and row.id == answer["session_id"]
    assert (row.client, row.user_agent) == ("testclient", "testclient")
    assert row.expires_at - row.created_at == timedelta(seconds=Config().server.session_cookie_max_age_s)
    db = Path(client.app.state.db_path)
    raw = b"".join(p.read_bytes() for p in db.parent.glob(f"{db.name}*"))
    assert secret.encode() not in raw  # only the hash is stored

    me = client.get("/api/auth/me")  # the cookie alone
    assert me.status_code == 200
    assert me.json() == {"role": "operator", "label": "from ROWNAV_TOKEN", "token_id": answer["token_id"],
                         "session_id": row.id}
    client.cookies.clear()
    assert client.get("/api/auth/me", headers=bearer(OPERATOR)).json()["session_id"] is None


def test_the_cookie_authenticates_the_status_websocket(client):
    login(client)
    with client.websocket_connect("/api/ws/status") as ws:
        assert "state" in json.loads(ws.receive_text())
    client.post("/api/auth/logout")
    with pytest.raises(WebSocketDisconnect) as info:
        with client.websocket_connect("/api/ws/status") as ws:
            ws.receive_text()
    assert info.value.code == 1008


def test_logout_ends_the_session_for_every_copy_of_the_cookie(client):
    secret, _ = login(client)
    r = client.post("/api/auth/logout")
    assert r.status_code == 204 and f'{COOKIE_NAME}=""' in r.headers["set-cookie"]
    assert session_rows(client) == []
    use_cookie(client, secret)  # a copy taken before the logout
    r = client.get("/api/auth/me")
    assert r.status_code == 401 and "log in again" in r.json()["detail"]
    assert client.post("/api/auth/logout").status_code == 204  # unknown cookie: still never refused
    client.cookies.clear()
    assert client.post("/api/auth/logout").status_code == 204  # no cookie at all


def test_cookie_takes_sessions_only_and_bearer_takes_tokens_only(client):
    secret, _ = login(client)
    use_cookie(client, OPERATOR)  # the raw token in the cookie is just an unknown session
    assert client.get("/api/auth/me").status_code == 401
    use_cookie(client, sha256(OPERATOR))
    assert client.get("/api/auth/me").status_code == 401
    client.cookies.clear()
    assert client.get("/api/auth/me", headers=bearer(secret)).status_code == 401
    with pytest.raises(WebSocketDisconnect) as info:
        with client.websocket_connect(f"/api/ws/status?token={secret}") as ws:
            ws.receive_text()
    assert info.value.code == 1008
    use_cookie(client, secret)
    assert client.get("/api/auth/me").status_code == 200  # the session itself is untouched


def test_unknown_cookies_are_not_counted_as_failures(client):
    use_cookie(client, "stale-cookie-from-last-week")
    for _ in range(client.app.state.login_limiter.max_failures + 2):
        assert client.get("/api/auth/me").status_code == 401
    client.cookies.clear()
    assert client.get("/api/auth/me", headers=bearer(OPERATOR)).status_code == 200  # not 429


def test_logging_in_again_replaces_this_browsers_session(client):
    first, _ = login(client)
    second, answer = login(client)  # the jar sends the first cookie along
    assert first != second
    assert [row.id for row in session_rows(client)] == [answer["session_id"]]
    use_cookie(client, first)
    assert client.get("/api/auth/me").status_code == 401


def test_revoking_a_token_ends_its_sessions(client):
    token = viewer_token(client)
    _, operator = login(client)
    phone = second_browser(client, "phone")
    _, answer = login(phone, token)
    assert phone.get("/api/status").status_code == 200
    assert client.delete(f"/api/tokens/{answer['token_id']}", headers=bearer(OPERATOR)).status_code == 204
    assert phone.get("/api/status").status_code == 401
    assert [row.id for row in session_rows(client)] == [operator["session_id"]]
    assert client.get("/api/auth/me").status_code == 200  # other tokens' sessions stay


def test_a_new_rownav_token_ends_the_old_env_tokens_sessions(tmp_path, monkeypatch):
    first, second = "first-secret-token-aaaa", "second-secret-token-bbbb"
    _, c = make_client(tmp_path, monkeypatch, env_token=first)
    with c:
        secret, _ = login(c, first)
    _, c = make_client(tmp_path, monkeypatch, env_token=first)  # a restart, same token: still logged in
    with c:
        use_cookie(c, secret)
        assert c.get("/api/auth/me").status_code == 200
        assert ensure_operator_token(c.app.state.sessions, second, "127.0.0.1", 16) is None
        assert c.get("/api/auth/me").status_code == 401
        assert session_rows(c) == []
        secret, _ = login(c, second)
        # unset: the env token goes away, its sessions with it (and an operator token is generated)
        assert ensure_operator_token(c.app.state.sessions, None, "127.0.0.1", 16) is not None
        assert c.get("/api/auth/me").status_code == 401
        assert session_rows(c) == []


def test_an_expired_session_is_refused_and_purged_at_the_next_login(client):
    secret, answer = login(client)
    with client.app.state.sessions() as s, s.begin():
        s.get(LoginSession, answer["session_id"]).expires_at = utcnow() - timedelta(seconds=1)
    assert client.get("/api/auth/me").status_code == 401
    listed = client.get("/api/auth/sessions", headers=bearer(OPERATOR)).json()
    assert listed == []  # an expired row is not shown while it waits for its purge
    assert [row.id for row in session_rows(client)] == [answer["session_id"]]
    phone = second_browser(client, "phone")
    _, fresh = login(phone)  # another browser: the row goes by expiry, not by replacement
    assert [row.id for row in session_rows(client)] == [fresh["session_id"]]
    assert fresh["session_id"] > answer["session_id"]  # ids are never reused


def test_operators_list_and_delete_sessions(client):
    _, mine = login(client)
    phone = second_browser(client, "Mozilla/5.0 (phone) " + "x" * 300)
    _, lost = login(phone)
    listed = client.get("/api/auth/sessions").json()
    assert [s["id"] for s in listed] == [mine["session_id"], lost["session_id"]]
    assert [s["current"] for s in listed] == [True, False]
    entry = listed[1]
    assert (entry["token_id"], entry["label"], entry["role"], entry["client"]) == (
        lost["token_id"], "from ROWNAV_TOKEN", "operator", "testclient")
    assert entry["user_agent"].startswith("Mozilla/5.0 (phone)") and len(entry["user_agent"]) == 200
    assert {"created_at", "expires_at", "last_used"} <= entry.keys() and "hash" not in entry
    assert [s["current"] for s in client.get("/api/auth/sessions", headers=bearer(OPERATOR)).json()] == [False, False]

    r = client.delete("/api/auth/sessions/987654")
    assert r.status_code == 404 and "987654" in r.json()["detail"]
    for bad in (0, -1, MAX_ID + 1, "abc"):
        assert client.delete(f"/api/auth/sessions/{bad}").status_code == 422, bad
    assert client.delete(f"/api/auth/sessions/{lost['session_id']}").status_code == 204  # the lost phone
    assert phone.get("/api/auth/me").status_code == 401
    assert client.get("/api/auth/me", headers=bearer(OPERATOR)).status_code == 200  # the token lives on
    r = client.delete(f"/api/auth/sessions/{mine['session_id']}")  # one's own: the cookie goes too
    assert r.status_code == 204 and f'{COOKIE_NAME}=""' in r.headers["set-cookie"]
    assert client.get("/api/auth/me").status_code == 401


def test_session_management_is_for_operators(client):
    token = viewer_token(client)
    _, answer = login(client)
    viewer = second_browser(client, "viewer")
    login(viewer, token)
    for how in ({"headers": bearer(token)}, {}):
        r = viewer.get("/api/auth/sessions", **how)
        assert r.status_code == 403 and "operator" in r.json()["detail"]
        assert viewer.delete(f"/api/auth/sessions/{answer['session_id']}", **how).status_code == 403
    anon = second_browser(client, "anon")
    for r in (anon.get("/api/auth/sessions"), anon.delete(f"/api/auth/sessions/{answer['session_id']}")):
        assert r.status_code == 401 and r.json()["detail"]
    with client.app.state.sessions() as s:
        assert s.scalar(select(func.count()).select_from(LoginSession)) == 2

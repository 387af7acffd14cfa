"""Access at phone size (operators only, opened from the footer), against the real ``rownav serve --sim``:

- the logged-in browsers, this one marked; a second login made through the API appears and
  "Log out" on its row ends it on the server; ending this browser's own login shows the login screen;
- a viewer token created in the form is shown once, works as a bearer token, is listed, and
  revoking it makes it 401; revoking the last operator token shows the server's 409 refusal;
- a viewer sees no Access button.

The server is shared by every browser test: only tokens and sessions made here are created and
deleted; the suite's operator token is the only operator token, so trying to revoke it gets 409.
"""

from __future__ import annotations

import uuid

import httpx
from playwright.sync_api import expect

TAP_PX = 48
PHONE_UA = ("Mozilla/5.0 (Linux; Android 14; Pixel 7) AppleWebKit/537.36 (KHTML, like Gecko) "
            "Chrome/126.0.0.0 Mobile Safari/537.36")
LAST_OPERATOR_DETAIL = "refusing to revoke the last operator token"


def _open_access(page, server, helpers, token=None):
    helpers.login(page, server.base_url, **({"token": token} if token else {}))
    page.locator("#access-open").click()
    expect(page.locator("#panel-access")).to_be_visible()
    expect(page.locator("#panel-run")).to_be_hidden()
    expect(page.locator("#session-list li[data-current]")).to_have_count(1)


def _confirm(page):
    expect(page.locator("#confirm-dialog")).to_be_visible()
    page.locator("#confirm-ok").click()
    expect(page.locator("#confirm-dialog")).to_be_hidden()


def _session_ids(api) -> set[int]:
    return {s["id"] for s in api.get("/api/auth/sessions")}


def _bearer_status(server, token: str) -> int:
    return httpx.get(server.base_url + "/api/status", headers={"Authorization": f"Bearer {token}"}).status_code


def _no_sideways_scroll_and_big_buttons(page, helpers):
    scroll_w, inner_w = helpers.no_horizontal_scroll(page)
    assert scroll_w <= inner_w == helpers.PHONE["width"], f"page is {scroll_w} px wide on a {inner_w} px screen"
    small = page.evaluate("""() => Array.from(document.querySelectorAll(
        '#panel-access button, #panel-access select, #panel-access input, #access-open'))
        .filter(el => el.offsetParent !== null)
        .map(el => [el.id || el.dataset.testid || el.textContent, el.getBoundingClientRect()])
        .filter(([, b]) => b.height < 48 || b.width < 48).map(([n, b]) => `${n}: ${b.width}x${b.height}`)""")
    assert not small, f"touch targets smaller than {TAP_PX} px: {small}"


def test_operator_sees_this_browser_and_logs_out_another(phone_page, server, api, helpers):
    page = phone_page
    other = httpx.post(server.base_url + "/api/auth/login", json={"token": helpers.TOKEN},
                       headers={"User-Agent": PHONE_UA})
    assert other.status_code == 200, other.text
    other_id = other.json()["session_id"]
    try:
        _open_access(page, server, helpers)
        mine = page.locator("#session-list li[data-current]")
        expect(mine).to_contain_text("this browser")
        row = page.get_by_test_id(f"session-{other_id}")
        expect(row).to_be_visible()
        expect(row).to_contain_text("Chrome on Android")
        expect(row).to_contain_text("127.0.0.1")
        expect(row).to_contain_text("operator")
        expect(row).not_to_contain_text("this browser")
        _no_sideways_scroll_and_big_buttons(page, helpers)

        page.get_by_test_id(f"session-end-{other_id}").click()
        _confirm(page)
        expect(row).to_have_count(0)
        expect(page.locator("#toast")).to_contain_text("Logged out Chrome on Android")
        assert other_id not in _session_ids(api)
        # that browser's cookie is dead; this one is still logged in
        assert httpx.get(server.base_url + "/api/auth/me", cookies=other.cookies).status_code == 401
        expect(page.locator("#screen-login")).to_be_hidden()
        expect(mine).to_have_count(1)
    finally:
        api.client.delete(f"/api/auth/sessions/{other_id}")  # 404 when the test got that far


def test_a_new_viewer_token_is_shown_once_works_and_is_revoked(phone_page, server, api, helpers):
    page = phone_page
    label = f"browser-test viewer {uuid.uuid4().hex[:8]}"
    page.context.grant_permissions(["clipboard-read", "clipboard-write"], origin=server.base_url)
    _open_access(page, server, helpers)
    try:
        expect(page.locator("#token-role")).to_have_value("viewer")
        expect(page.locator("#token-new")).to_be_hidden()
        page.locator("#token-label").fill(label)
        page.locator("#token-create").click()
        new = page.locator("#token-new")
        expect(new).to_be_visible()
        expect(new).to_contain_text("will not be shown again")
        expect(new).to_contain_text(f'New viewer token "{label}"')
        token = page.locator("#token-new-value").input_value()
        assert len(token) >= 40
        assert _bearer_status(server, token) == 200

        listed = [t for t in api.get("/api/tokens") if t["label"] == label]
        assert len(listed) == 1 and listed[0]["role"] == "viewer" and "token" not in listed[0]
        token_id = listed[0]["id"]
        row = page.get_by_test_id(f"token-{token_id}")
        expect(row).to_contain_text(label)
        expect(row).to_contain_text("viewer")
        expect(row).to_contain_text("created ")
        expect(row).not_to_contain_text("this token")
        expect(page.locator("#token-list li[data-current]")).to_contain_text("this token")
        _no_sideways_scroll_and_big_buttons(page, helpers)

        page.locator("#token-copy").click()
        expect(page.locator("#toast")).to_have_text("Token copied.")
        assert page.evaluate("navigator.clipboard.readText()") == token
        page.locator("#token-done").click()
        expect(new).to_be_hidden()
        assert page.locator("#token-new-value").input_value() == "", "the plaintext must not stay in the page"

        page.get_by_test_id(f"token-revoke-{token_id}").click()
        expect(page.locator("#confirm-message")).to_contain_text(label)
        _confirm(page)
        expect(row).to_have_count(0)
        assert _bearer_status(server, token) == 401
        assert not [t for t in api.get("/api/tokens") if t["label"] == label]
    finally:
        for t in api.get("/api/tokens"):
            if t["label"] == label:
                api.client.delete(f"/api/tokens/{t['id']}")


def test_revoking_the_last_operator_token_shows_the_refusal(phone_page, server, api, helpers):
    page = phone_page
    operators = [t for t in api.get("/api/tokens") if t["role"] == "operator"]
    # the guard that keeps this test from revoking the token every browser test logs in with
    assert len(operators) == 1, f"expected exactly one operator token on the shared server: {operators}"
    op_id = operators[0]["id"]
    _open_access(page, server, helpers)
    row = page.get_by_test_id(f"token-{op_id}")
    expect(row).to_contain_text("this token")
    page.get_by_test_id(f"token-revoke-{op_id}").click()
    expect(page.locator("#confirm-message")).to_contain_text("this page goes back to the login screen")
    _confirm(page)
    msg = page.locator("#tokens-msg")
    expect(msg).to_be_visible()
    expect(msg).to_contain_text(LAST_OPERATOR_DETAIL)
    expect(msg).to_contain_text("refused")
    expect(page.locator("#toast")).to_contain_text(LAST_OPERATOR_DETAIL)
    expect(row).to_be_visible()
    expect(page.locator("#screen-login")).to_be_hidden()
    assert [t["id"] for t in api.get("/api/tokens") if t["role"] == "operator"] == [op_id]


def test_a_viewer_sees_no_access_button(phone_page, server, api, helpers):
    page = phone_page
    made = api.post("/api/tokens", {"role": "viewer", "label": f"browser-test viewer page {uuid.uuid4().hex[:8]}"})
    try:
        helpers.login(page, server.base_url, token=made["token"])
        expect(page.locator("#whoami")).to_have_text("viewer (watch only)")
        expect(page.locator("#logout")).to_be_visible()
        expect(page.locator("#access-open")).to_be_hidden()
        # typing the address does not open it either
        page.evaluate("location.hash = '#access'")
        expect(page.locator("#panel-run")).to_be_visible()
        expect(page.locator("#panel-access")).to_be_hidden()
    finally:
        api.client.delete(f"/api/tokens/{made['id']}")


def test_ending_this_browser_returns_to_the_login_screen(phone_page, server, api, helpers):
    page = phone_page
    _open_access(page, server, helpers)
    mine = page.locator("#session-list li[data-current]")
    session_id = int(mine.get_attribute("data-session-id"))
    assert session_id in _session_ids(api)
    page.get_by_test_id(f"session-end-{session_id}").click()
    expect(page.locator("#confirm-title")).to_have_text("Log out this browser?")
    _confirm(page)
    expect(page.locator("#screen-login")).to_be_visible()
    expect(page.locator("#app")).to_be_hidden()
    assert session_id not in _session_ids(api)

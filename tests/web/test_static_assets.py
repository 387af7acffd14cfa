"""Static checks of the phone page (web/): no browser, no Node.

- every file index.html references exists, and so does every ES-module import of the page;
- no external (http/https) URL anywhere: the robot has no internet in the field;
- the element ids the browser tests and the page's own scripts use exist, once each;
- uPlot is vendored with its licence.
"""

from __future__ import annotations

import re
from html.parser import HTMLParser
from pathlib import Path

import pytest

WEB = Path(__file__).resolve().parents[2] / "web"
INDEX = WEB / "index.html"

# ids named by the issue / the browser tests to come (web/ must keep them stable)
REQUIRED_IDS = [
    "login-token", "login-submit", "screen-login", "screen-unreachable", "conn-banner",
    "mission-file", "mission-name", "preview", "preview-map", "preview-errors", "preview-segments",
    "save-mission", "mission-list", "mission-select", "controller-select",
    "btn-start", "btn-pause", "btn-resume", "btn-abort", "reason-start", "commissioning-summary",
    "status-state", "status-segment", "status-fix", "status-heading", "status-source", "status-ey",
    "teleop-pad", "teleop-refused", "teleop-readout", "record-add", "record-save", "record-points",
    "run-list", "run-detail", "run-metrics", "plot-ey", "plot-traj", "download-csv", "download-mcap",
    "viser-link", "confirm-dialog", "confirm-ok", "confirm-cancel", "toast",
    "fault-gnss", "fault-heading", "fault-imu", "fault-bridge", "sim-set-pose",
]


class _Collect(HTMLParser):
    def __init__(self) -> None:
        super().__init__()
        self.ids: list[str] = []
        self.testids: list[str] = []
        self.refs: list[tuple[str, str]] = []  # (tag, url)
        self.label_for: list[str] = []
        self.tags: list[tuple[str, dict]] = []

    def handle_starttag(self, tag, attrs):
        a = dict(attrs)
        self.tags.append((tag, a))
        if "id" in a:
            self.ids.append(a["id"])
        if "data-testid" in a:
            self.testids.append(a["data-testid"])
        for key in ("src", "href"):
            if a.get(key):
                self.refs.append((tag, a[key]))
        if tag == "label" and a.get("for"):
            self.label_for.append(a["for"])


@pytest.fixture(scope="module")
def page() -> _Collect:
    p = _Collect()
    p.feed(INDEX.read_text(encoding="utf-8"))
    return p


def _page_files() -> list[Path]:
    return [INDEX, WEB / "style.css", WEB / "app.js", *sorted((WEB / "js").glob("*.js"))]


def _js_files() -> list[Path]:
    return [WEB / "app.js", *sorted((WEB / "js").glob("*.js"))]


def _local(url: str) -> bool:
    return not (url.startswith("#") or url.startswith("data:") or url.startswith("blob:"))


def test_referenced_files_exist(page):
    local = [(t, u) for t, u in page.refs if _local(u)]
    assert local, "index.html references no files at all?"
    for tag, url in local:
        assert "://" not in url and not url.startswith("//"), f"<{tag}> references an external URL: {url}"
        target = WEB / url.split("?")[0].split("#")[0]
        assert target.is_file(), f"<{tag}> references {url}, which is not in web/"


def test_page_loads_the_vendored_chart_and_the_entry_module(page):
    srcs = {u for t, u in page.refs if t == "script"}
    assert "vendor/uPlot.iife.min.js" in srcs
    assert "app.js" in srcs
    modules = [a for t, a in page.tags if t == "script" and a.get("type") == "module"]
    assert [m["src"] for m in modules] == ["app.js"]


def test_module_imports_resolve():
    imp = re.compile(r"""^\s*import\s+(?:[^'"]*?\s+from\s+)?["']([^"']+)["']""", re.M)
    seen = 0
    for f in _js_files():
        for spec in imp.findall(f.read_text(encoding="utf-8")):
            assert spec.startswith("./") or spec.startswith("../"), f"{f.name}: bare or remote import {spec!r}"
            assert (f.parent / spec).resolve().is_file(), f"{f.name} imports {spec}, which does not exist"
            seen += 1
    assert seen >= 10


def test_no_external_urls_anywhere():
    url = re.compile(r"https?://", re.I)
    for f in _page_files():
        text = f.read_text(encoding="utf-8")
        hits = [m.start() for m in url.finditer(text)]
        assert not hits, f"{f.relative_to(WEB)} mentions an external URL at offset {hits[0]}: {text[hits[0]:hits[0] + 60]!r}"
    for f in (WEB / "vendor").glob("*.*"):
        if f.suffix not in (".js", ".css"):
            continue
        text = f.read_text(encoding="utf-8")
        text = re.sub(r"^/\*!.*?\*/", "", text, count=1, flags=re.S)  # the licence banner
        assert not url.search(text), f"vendor/{f.name} would load something from the internet"
    css = (WEB / "style.css").read_text(encoding="utf-8")
    assert "@import" not in css


def test_required_ids_exist_once(page):
    missing = [i for i in REQUIRED_IDS if i not in page.ids]
    assert not missing, f"index.html lacks ids: {missing}"
    dupes = sorted({i for i in page.ids if page.ids.count(i) > 1})
    assert not dupes, f"duplicate ids: {dupes}"
    assert len(set(page.testids)) == len(page.testids), "duplicate data-testid values"


def test_every_id_the_scripts_look_up_exists(page):
    """A typo in $("#...") would be a dead button on the robot; catch it here."""
    lookup = re.compile(r"""\$\(\s*["']#([A-Za-z0-9_-]+)["']\s*\)""")
    ids = set(page.ids)
    used = set()
    for f in _js_files():
        for name in lookup.findall(f.read_text(encoding="utf-8")):
            used.add(name)
            assert name in ids, f"{f.name} looks up #{name}, which index.html does not have"
    assert len(used) > 60


def test_templated_ids_exist(page):
    """Ids built from lists in the scripts: the tabs/panels and the commissioning cards."""
    app = (WEB / "app.js").read_text(encoding="utf-8")
    tabs = re.search(r"const TABS = \[([^\]]+)\]", app).group(1)
    tab_names = re.findall(r'"([a-z]+)"', tabs)
    assert tab_names[:5] == ["run", "missions", "teleop", "runs", "commissioning"]
    for t in tab_names:
        assert f"tab-{t}" in page.ids and f"panel-{t}" in page.ids, t
    comm = (WEB / "js" / "commissioning.js").read_text(encoding="utf-8")
    checks = re.findall(r'\{ name: "([a-z_]+)", title:', comm)
    assert checks == ["yaw_left", "heading_forward", "datum_fixed", "ey_sign"]
    for c in checks:
        for i in (f"check-{c}", f"cm-{c}-live", f"cm-{c}-result", f"cm-{c}-reset", f"cm-{c}-reason"):
            assert i in page.ids, i


def test_labels_point_at_controls(page):
    ids = set(page.ids)
    for target in page.label_for:
        assert target in ids, f"<label for={target!r}> has no control"


def test_phone_viewport_and_vendor_licence(page):
    metas = [a for t, a in page.tags if t == "meta" and a.get("name") == "viewport"]
    assert metas and "width=device-width" in metas[0]["content"]
    assert (WEB / "vendor" / "uPlot.min.css").is_file()
    lic = (WEB / "vendor" / "uPlot.LICENSE").read_text(encoding="utf-8")
    assert "MIT" in lic and "Leon Sorokin" in lic


def test_start_versus_resume_buttons_are_distinct(page):
    """The resume button is its own element (shown while paused/interrupted), never a relabelled Start."""
    by_id = {a["id"]: (t, a) for t, a in page.tags if "id" in a}
    assert by_id["btn-start"][0] == by_id["btn-resume"][0] == "button"
    assert "hidden" in by_id["btn-resume"][1]
    controls = (WEB / "js" / "controls.js").read_text(encoding="utf-8")
    assert "Resume segment ${" in controls  # "Resume segment k of n"
    assert "confirmDialog(" in controls

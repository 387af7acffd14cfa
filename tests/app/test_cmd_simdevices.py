"""``rownav sim-devices``: what it refuses (exit 2, one line naming the problem, nothing touched),
the source it picks, and the ``receivers:`` snippet it prints. The running command is exercised
end to end by tests/e2e/test_e2e_hardware_mode.py."""

from __future__ import annotations

import argparse
from pathlib import Path

import yaml

from app.cli import main
from app.cmd_simdevices import configured, link_paths, snippet
from app.config import load_config

CONFIGS = Path(__file__).resolve().parents[2] / "app" / "configs"


def test_missing_directory_is_refused(tmp_path, capsys):
    missing = tmp_path / "nope"
    assert main(["sim-devices", "--dir", str(missing)]) == 2
    err = capsys.readouterr().err
    assert err.startswith("rownav sim-devices: ") and f"{missing}: no such directory" in err
    assert not missing.exists()


def test_a_link_path_that_is_not_a_symlink_is_refused(tmp_path, capsys):
    (tmp_path / "feather").write_text("mine")
    assert main(["sim-devices", "--dir", str(tmp_path), "--source", "single"]) == 2
    err = capsys.readouterr().err
    assert f"{tmp_path / 'feather'} exists and is not a symlink" in err
    assert (tmp_path / "feather").read_text() == "mine"
    assert not (tmp_path / "gnss").exists() and not (tmp_path / "status.json").exists()


def test_a_bad_config_is_refused(tmp_path, capsys):
    cfg = tmp_path / "c.yaml"
    cfg.write_text("localization: {source: triple}\n")
    assert main(["sim-devices", "--dir", str(tmp_path), "--config", str(cfg)]) == 2
    assert "localization.source" in capsys.readouterr().err


def test_source_from_the_config_or_the_command_line(tmp_path):
    dual = str(CONFIGS / "dual-gnss.yaml")
    assert configured(argparse.Namespace(config=dual, source=None)).localization.source == "dual"
    cfg = configured(argparse.Namespace(config=dual, source="single"))
    assert cfg.localization.source == "single" and cfg.ntrip.enabled  # the rest of the file is kept
    assert list(link_paths(tmp_path, "single")) == ["gnss", "imu", "feather"]
    assert list(link_paths(tmp_path, "dual")) == ["um982", "feather"]


def test_snippet_pasted_into_the_example_config_names_the_links(tmp_path):
    base = load_config(CONFIGS / "single-gnss-imu.yaml")
    links = link_paths(tmp_path, "single")
    text = snippet(base, links)
    data = yaml.safe_load((CONFIGS / "single-gnss-imu.yaml").read_text())
    for port, section in yaml.safe_load(text)["receivers"].items():
        data["receivers"][port].update(section)
    path = tmp_path / "pasted.yaml"
    path.write_text(yaml.safe_dump(data))
    cfg = load_config(path)
    assert (cfg.receivers.gnss.url, cfg.receivers.imu.url, cfg.receivers.feather.url) == tuple(
        str(tmp_path / p) for p in ("gnss", "imu", "feather"))
    assert (cfg.receivers.gnss.baud, cfg.receivers.imu.baud) == (115200, 9600)

"""The example hardware configurations load through the schema and spell out every port, baud
rate, mounting value and gate of their set-up (issue 3 item 5)."""

from pathlib import Path

import pytest
import yaml

from app.config import ConfigError, load_config
from nav.config import DualGnss, SerialPort, SingleGnssImu

CONFIGS = Path(__file__).resolve().parents[2] / "app" / "configs"


def _raw(name):
    return yaml.safe_load((CONFIGS / name).read_text())


@pytest.mark.parametrize(
    "name, source, ports, branch, branch_cls",
    [
        ("single-gnss-imu.yaml", "single", ("gnss", "imu", "feather"), "single", SingleGnssImu),
        ("dual-gnss.yaml", "dual", ("um982", "feather"), "dual", DualGnss),
    ],
)
def test_example_config_is_complete(name, source, ports, branch, branch_cls):
    cfg = load_config(CONFIGS / name)
    assert cfg.localization.source == source
    raw = _raw(name)
    for port in ports:
        assert set(raw["receivers"][port]) == set(SerialPort.model_fields), port
    assert set(raw["localization"][branch]) == set(branch_cls.model_fields)
    assert {"bridge", "mux", "runs"} <= set(raw["safety"])


def test_dual_example_has_the_papers_mounting():
    cfg = load_config(CONFIGS / "dual-gnss.yaml")
    assert cfg.localization.dual.baseline_m == 1.18 and cfg.localization.dual.alpha_b_deg == -90.0
    assert cfg.ntrip.enabled and cfg.ntrip.password == ""


def test_bad_config_names_the_field(tmp_path):
    bad = tmp_path / "bad.yaml"
    bad.write_text("control:\n  common:\n    v_ref_mps: -1\n")
    with pytest.raises(ConfigError, match=r"control\.common\.v_ref_mps"):
        load_config(bad)


def test_committed_examples_are_current():
    from app.configs.generate import render

    for name, text in render().items():
        assert (CONFIGS / name).read_text() == text, f"{name} is stale: run python -m app.configs.generate"

"""Generate the two example hardware configurations from the schema defaults.

``python -m app.configs.generate`` rewrites them; a test checks the committed files are current.
"""

from __future__ import annotations

from pathlib import Path

import yaml

from nav.config import Config

HERE = Path(__file__).resolve().parent
HEAD = """# rownav example configuration: {what}.
# Every port, baud rate, mounting value and gate of this set-up, at the paper's values. Replace the
# REPLACE parts of the port paths with yours (ls -l /dev/serial/by-id/). Values not listed keep the
# defaults of nav/config.py (controllers: the paper's Table 2). See docs/HARDWARE.md.
{extra}"""
FEATHER = "/dev/serial/by-id/usb-Adafruit_Feather_M4_CAN_REPLACE-if00"


def _examples() -> list[tuple[str, dict, str, str]]:
    c = Config().model_dump(mode="json")
    loc, rx = c["localization"], c["receivers"]
    safety = {k: c["safety"][k] for k in ("mux", "bridge", "runs")}
    single = {
        "localization": {"source": "single", "datum": loc["datum"], "single": loc["single"],
                         "heading_check": loc["heading_check"]},
        "receivers": {k: v for k, v in rx.items() if k != "um982"},
        "safety": safety,
        "ntrip": {"enabled": False},
    }
    single["receivers"]["gnss"]["url"] = "/dev/serial/by-id/usb-Emlid_ReachRS3_REPLACE-if02"
    single["receivers"]["imu"]["url"] = "/dev/serial/by-id/usb-1a86_USB_Serial_REPLACE_IMU-if00-port0"
    single["receivers"]["feather"]["url"] = FEATHER
    ntrip = {k: v for k, v in c["ntrip"].items() if k not in ("username", "password")}
    dual = {
        "localization": {"source": "dual", "datum": loc["datum"], "dual": loc["dual"],
                         "heading_check": loc["heading_check"]},
        "receivers": {k: v for k, v in rx.items() if k not in ("gnss", "imu")},
        "safety": safety,
        "ntrip": {**ntrip, "enabled": True, "host": "caster.example.org", "mountpoint": "MOUNT"},
    }
    dual["receivers"]["um982"]["url"] = "/dev/serial/by-id/usb-1a86_USB_Serial_REPLACE_UM982-if00-port0"
    dual["receivers"]["feather"]["url"] = FEATHER
    return [
        ("single-gnss-imu.yaml", single, "Emlid Reach RS3 (NMEA GGA) + WitMotion HWT905 yaw", ""),
        ("dual-gnss.yaml", dual, "Unicore UM982 dual antenna (GGA + #UNIHEADINGA) with NTRIP corrections",
         "# NTRIP credentials come from the environment: ROWNAV_NTRIP_USER, ROWNAV_NTRIP_PASSWORD.\n"),
    ]


def render() -> dict[str, str]:
    """File name -> YAML text of each example configuration (validated against the schema)."""
    out = {}
    for name, data, what, extra in _examples():
        text = HEAD.format(what=what, extra=extra) + yaml.safe_dump(data, sort_keys=False)
        Config.model_validate(yaml.safe_load(text))
        out[name] = text
    return out


if __name__ == "__main__":
    for name, text in render().items():
        (HERE / name).write_text(text)
        print(name, len(text))

"""Loading the configuration schema (nav.config.Config) from a YAML or JSON file.

Errors name the field: a ConfigError carries ``path.to.field: message`` lines.
"""

from __future__ import annotations

import json
from pathlib import Path

import yaml
from pydantic import ValidationError

from nav.config import Config


class ConfigError(ValueError):
    """The configuration file is unreadable or does not fit the schema."""


def load_config(path: str | Path | None = None) -> Config:
    if path is None:
        return Config()
    p = Path(path)
    try:
        text = p.read_text(encoding="utf-8")
    except OSError as exc:
        raise ConfigError(f"{p}: cannot read: {exc.strerror or exc}") from None
    try:
        data = json.loads(text) if p.suffix.lower() == ".json" else yaml.safe_load(text)
    except (json.JSONDecodeError, yaml.YAMLError) as exc:
        raise ConfigError(f"{p}: not valid {'JSON' if p.suffix.lower() == '.json' else 'YAML'}: {exc}") from None
    if data is None:
        data = {}
    if not isinstance(data, dict):
        raise ConfigError(f"{p}: the top level must be a mapping of sections")
    try:
        return Config.model_validate(data)
    except ValidationError as exc:
        lines = [f"{'.'.join(str(x) for x in e['loc'])}: {e['msg']}" for e in exc.errors()]
        raise ConfigError(f"{p}: " + "; ".join(lines)) from None


def config_snapshot(cfg: Config) -> dict:
    """The configuration as stored with a run (credentials removed)."""
    data = cfg.model_dump(mode="json")
    data["ntrip"]["password"] = "***" if data["ntrip"].get("password") else ""
    return data

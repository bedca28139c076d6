"""Read a YAML mapping (configs, protocols) with one-line errors."""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any

import yaml

from radioguide.errors import ConfigError

__all__ = ["read_yaml_mapping"]


def read_yaml_mapping(path: str | os.PathLike[str], what: str) -> dict[str, Any]:
    """The mapping in a YAML file (an empty file is an empty mapping).

    Args:
        path: The file.
        what: What it is, for messages ("training config", "protocol").

    Raises:
        ConfigError: On a missing file, malformed YAML, or a document that is not a mapping.
    """
    p = Path(path)
    if not p.is_file():
        raise ConfigError(f"{what} not found: {p}")
    try:
        raw = yaml.safe_load(p.read_text()) or {}
    except yaml.YAMLError as exc:
        raise ConfigError(f"{p}: not valid YAML ({exc})") from None
    if not isinstance(raw, dict):
        raise ConfigError(f"{p}: the {what} must be a YAML mapping")
    return raw

"""Read a YAML mapping (configs, protocols) with one-line errors."""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any

import yaml

from radioguide.errors import ConfigError

__all__ = ["read_yaml_mapping"]


def read_yaml_mapping(path: str | os.PathLike[str], what: str) -> dict[str, Any]:
    """The mapping in a YAML file.

    Args:
        path: The file.
        what: What it is, for messages ("training config", "protocol").

    Raises:
        ConfigError: On a missing file, malformed YAML, an empty document (a config that says
            nothing is a mistake, not a request for every default), or a document that is not
            a mapping.
    """
    p = Path(path)
    if not p.is_file():
        raise ConfigError(f"{what} not found: {p}")
    try:
        raw = yaml.safe_load(p.read_text(encoding="utf-8-sig"))
    except UnicodeDecodeError:
        raise ConfigError(f"{p}: not a text (YAML) file") from None
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        problem = getattr(exc, "problem", None) or str(exc).splitlines()[0]
        where = f"line {mark.line + 1}: " if mark is not None else ""
        raise ConfigError(f"{p}: not valid YAML ({where}{problem})") from None
    if raw is None or raw == {}:
        raise ConfigError(f"{p}: the {what} is empty")
    if not isinstance(raw, dict):
        raise ConfigError(f"{p}: the {what} must be a YAML mapping")
    return raw

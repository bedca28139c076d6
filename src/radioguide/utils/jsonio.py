"""JSON helpers: NaN-safe encoding (NaN and infinities become null), atomic writing, JSON lines."""

from __future__ import annotations

import json
import math
import os
from pathlib import Path
from typing import Any

import numpy as np

from radioguide.errors import DataError
from radioguide.utils.atomic import write_text_atomic

__all__ = ["dumps_clean", "read_json_lines", "to_jsonable", "write_json_atomic"]


def to_jsonable(value: Any) -> Any:
    """Convert numpy values and containers to plain JSON types, NaN/inf to None."""
    if isinstance(value, dict):
        return {str(k): to_jsonable(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [to_jsonable(v) for v in value]
    if isinstance(value, np.ndarray):
        return to_jsonable(value.tolist())
    if isinstance(value, np.generic):
        return to_jsonable(value.item())
    if isinstance(value, float) and not math.isfinite(value):
        return None
    return value


def dumps_clean(value: Any, **kwargs: Any) -> str:
    """``json.dumps`` of :func:`to_jsonable` (strict JSON: no NaN tokens)."""
    return json.dumps(to_jsonable(value), allow_nan=False, **kwargs)


def write_json_atomic(path: str | os.PathLike[str], value: Any) -> None:
    """Write ``value`` as indented strict JSON, atomically."""
    write_text_atomic(path, dumps_clean(value, indent=2) + "\n")


def read_json_lines(path: str | os.PathLike[str]) -> list[dict[str, Any]]:
    """The objects of a JSON-lines file (e.g. ``frames.jsonl``); blank lines are skipped.

    Raises:
        DataError: If the file is missing or empty, or a line is not a JSON object (naming it).
    """
    p = Path(path)
    try:
        text = p.read_text(encoding="utf-8")
    except OSError as exc:
        raise DataError(f"{p}: {exc.strerror or exc}") from None
    except UnicodeDecodeError:
        raise DataError(f"{p}: not a text file") from None
    rows = []
    for k, line in enumerate(text.splitlines(), start=1):
        if not line.strip():
            continue
        try:
            row = json.loads(line)
        except ValueError:
            row = None
        if not isinstance(row, dict):
            raise DataError(f"{p}: line {k}: not a JSON object")
        rows.append(row)
    if not rows:
        raise DataError(f"{p}: no lines")
    return rows

"""JSON helpers: NaN-safe encoding (NaN and infinities become null) and atomic writing."""

from __future__ import annotations

import json
import math
import os
from typing import Any

import numpy as np

from radioguide.utils.atomic import write_text_atomic

__all__ = ["dumps_clean", "to_jsonable", "write_json_atomic"]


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

"""Shared timing helper of the benchmark scripts (run them as ``python bench/NAME.py``)."""

from __future__ import annotations

import time
from collections.abc import Callable


def calls_per_second(fn: Callable[[], object], repeats: int = 10) -> float:
    """Calls of ``fn`` per second over ``repeats`` calls, after one warm-up call."""
    fn()
    t = time.perf_counter()
    for _ in range(repeats):
        fn()
    return repeats / (time.perf_counter() - t)

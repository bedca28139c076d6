"""Line formats of a gamma probe's control unit: which text field is what.

Probe units differ: some print a bare count per line, some a time and a count, some a dwell
too, some labelled fields (``CPS=123``). A :class:`LineFormat` is a regular expression with the
named groups ``counts`` (required), ``time`` (the unit's own time stamp, s) and ``dwell`` (the
counting interval, s), or one of the :data:`PRESETS` for the plain forms, whose fields may be
separated by commas, semicolons or white space.
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass, field

from radioguide.errors import ConfigError, DataError
from radioguide.gamma.readings import MAX_RATE_CPS

__all__ = ["PRESETS", "LineFormat", "ParsedLine"]

_NUMBER = r"[-+]?(?:\d+\.?\d*|\.\d+)(?:[eE][-+]?\d+)?"
_SEP = r"\s*[,;\s]\s*"


def _fields(*names: str) -> str:
    return r"^\s*" + _SEP.join(f"(?P<{n}>{_NUMBER})" for n in names) + r"\s*$"


#: The plain forms: a count; time and count; time, count and dwell; ``auto``: any of the three.
PRESETS: dict[str, str] = {
    "auto": (rf"^\s*(?:(?P<time>{_NUMBER}){_SEP})?(?P<counts>{_NUMBER})"
             rf"(?:{_SEP}(?P<dwell>{_NUMBER}))?\s*$"),
    "counts": _fields("counts"),
    "time,counts": _fields("time", "counts"),
    "time,counts,dwell": _fields("time", "counts", "dwell"),
}


@dataclass(frozen=True)
class ParsedLine:
    """The fields of one line.

    Attributes:
        counts: Counts of the reading.
        time_s: The unit's time stamp, s (None: the line has none).
        dwell_s: The counting interval, s (None: the line has none).
    """

    counts: int
    time_s: float | None
    dwell_s: float | None


@dataclass(frozen=True)
class LineFormat:
    """How to read a line (see the module's docstring).

    Args:
        spec: A preset name (:data:`PRESETS`) or a regular expression with a ``counts`` group.

    Raises:
        ConfigError: On a regular expression that does not compile or has no ``counts`` group.
    """

    spec: str = "auto"
    _pattern: re.Pattern[str] = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        source = PRESETS.get(self.spec, self.spec)
        try:
            pattern = re.compile(source)
        except re.error as exc:
            raise ConfigError(f"count line format {self.spec!r} is not a regular expression "
                              f"({exc}); presets: {', '.join(PRESETS)}") from None
        if "counts" not in pattern.groupindex:
            raise ConfigError(f"count line format {self.spec!r} has no (?P<counts>...) group; "
                              f"presets: {', '.join(PRESETS)}")
        unknown = set(pattern.groupindex) - {"counts", "time", "dwell"}
        if unknown:
            raise ConfigError(f"count line format {self.spec!r}: unknown group(s) "
                              f"{', '.join(sorted(unknown))} (counts, time, dwell)")
        object.__setattr__(self, "_pattern", pattern)

    def parse(self, line: str) -> ParsedLine:
        """The fields of one line.

        Raises:
            DataError: If the line does not match, or a field is not a valid number (counts a
                non-negative integer, dwell positive, nothing beyond a probe's rate).
        """
        match = self._pattern.search(line.strip())
        if match is None:
            raise DataError(f"does not match the format {self.spec!r}: {line.strip()[:60]!r}")
        values = {k: v for k, v in match.groupdict().items() if v is not None}
        try:
            numbers = {k: float(v) for k, v in values.items()}
        except ValueError:
            raise DataError(f"not a number in {line.strip()[:60]!r}") from None
        if not all(math.isfinite(v) for v in numbers.values()):
            raise DataError(f"non-finite value in {line.strip()[:60]!r}")
        counts = numbers["counts"]
        if counts < 0 or counts != int(counts):
            raise DataError(f"counts must be a non-negative integer: {values['counts']!r}")
        dwell = numbers.get("dwell")
        if dwell is not None and dwell <= 0:
            raise DataError(f"dwell must be positive: {values['dwell']!r}")
        if dwell is not None and counts > MAX_RATE_CPS * dwell:
            raise DataError(f"{int(counts)} counts in {dwell:g} s is beyond a gamma probe")
        return ParsedLine(int(counts), numbers.get("time"), dwell)

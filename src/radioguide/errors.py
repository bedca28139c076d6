"""Exceptions that radioguide raises on bad input.

The CLI turns every :class:`RadioguideError` into one line on stderr and exit code 2. Library
code raises the most specific subclass so that callers can handle, say, a broken calibration
file differently from an impossible simulation request.
"""

__all__ = [
    "CalibrationError",
    "ConfigError",
    "DataError",
    "RadioguideError",
    "TrainingError",
]


class RadioguideError(Exception):
    """Base class of every error radioguide raises on purpose."""


class ConfigError(RadioguideError):
    """A configuration or parameter set that cannot work (e.g. negative baseline, zero frames)."""


class CalibrationError(RadioguideError):
    """A calibration file that is missing, unreadable or lacks required keys."""


class DataError(RadioguideError):
    """Input data that is missing, malformed or inconsistent (images, videos, datasets)."""


class TrainingError(RadioguideError):
    """Training that cannot go on (e.g. a non-finite loss); the last good checkpoint is kept."""

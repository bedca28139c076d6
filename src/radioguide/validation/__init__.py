"""Validation studies on the phantom (reports that reproduce the thesis's tables)."""

from radioguide.validation.tracking_study import TrackingStudy, TrackingStudyConfig

__all__ = ["TrackingStudy", "TrackingStudyConfig"]

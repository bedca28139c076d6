"""Marker-based probe tracking and 6-DoF pose (thesis ch. 3)."""

from radioguide.tracking.chess import chess_corners, chess_response
from radioguide.tracking.detect import Detections, DetectorParams, detect_features
from radioguide.tracking.identify import MarkerPoser
from radioguide.tracking.result import TrackResult
from radioguide.tracking.smoothing import OneEuroPoseFilter
from radioguide.tracking.stereo import MarkerTracker, StereoProbeTracker
from radioguide.tracking.tracker import ProbeTracker

__all__ = [
    "Detections",
    "DetectorParams",
    "MarkerPoser",
    "MarkerTracker",
    "OneEuroPoseFilter",
    "ProbeTracker",
    "StereoProbeTracker",
    "TrackResult",
    "chess_corners",
    "chess_response",
    "detect_features",
]

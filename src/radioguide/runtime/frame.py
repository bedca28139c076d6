"""What passes between the stages of a session.

A source's :class:`Frame`, the pipeline's :class:`FrameOutput`, and :class:`StopSession` to
end a session early.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

from radioguide.gamma.gamma_map import HotSpot
from radioguide.sensing.footprint import Footprint
from radioguide.sensing.intersect import SensingResult
from radioguide.tracking import TrackResult

__all__ = ["Frame", "FrameOutput", "StopSession"]


@dataclass
class Frame:
    """One frame as a source gives it.

    Attributes:
        index: Position in the session (0, 1, ...).
        time_s: Time stamp, s from the session's start (what the counts are aligned to).
        left: (H, W, 3) uint8 RGB left (or only) image.
        right: The right image of a stereo pair, or None.
        wall_time_s: Wall-clock time of the frame (Unix seconds), for streamed time stamps.
        extra: Fields the source adds to the frame's JSON line (capture time, drops, ...).
        host_time_s: Capture on the host's monotonic clock (``time.perf_counter``), s, for
            live readings stamped on the same clock (None: a recorded frame).
    """

    index: int
    time_s: float
    left: NDArray[np.uint8]
    right: NDArray[np.uint8] | None
    wall_time_s: float = 0.0
    extra: dict[str, Any] = field(default_factory=dict)
    host_time_s: float | None = None


class StopSession(Exception):  # noqa: N818 (a signal, not an error)
    """Raised by a sink or source to end a session early; its message is the reason."""


@dataclass
class FrameOutput:
    """What the pipeline made of one frame.

    Attributes:
        frame: Index.
        time_s: Time stamp.
        track: The tracker's result.
        sensing: The sensing point (None when the probe was not detected or no surface).
        footprint: The footprint (None likewise).
        counts: Counts of this frame's readings (0 with no reading).
        dwell_s: Their dwell (0: no reading).
        hot_spots: Current hot spots (reference frame).
        latency_s: Seconds per stage.
        image: The AR view (None when not drawn).
        window_rate_cps: Count rate over the readings of the last ``rate_window_s`` (what
            the overlay shows; None before the first reading).
        surface_update_from: The frame whose images the surface installed on this frame
            came from (None: no new surface on this frame).
    """

    frame: int
    time_s: float
    track: TrackResult
    sensing: SensingResult | None
    footprint: Footprint | None
    counts: int
    dwell_s: float
    hot_spots: list[HotSpot]
    latency_s: dict[str, float]
    image: NDArray[np.uint8] | None
    window_rate_cps: float | None = None
    surface_update_from: int | None = None

    @property
    def rate_cps(self) -> float | None:
        """Count rate of this frame's readings (None without a reading)."""
        return self.counts / self.dwell_s if self.dwell_s > 0 else None

    def to_json(self) -> dict[str, object]:
        """The JSON line of ``radioguide run``."""
        found = self.sensing is not None and self.sensing.found
        s = self.sensing if found else None
        return {
            "frame": self.frame, "time_s": self.time_s, "detected": self.track.detected,
            "tracked_by": self.track.tracked_by, "T_cam_probe": self.track.T_cam_probe,
            "point_px": s.pixel_left if s is not None else [math.nan, math.nan],
            "point_cam_mm": s.point_mm if s is not None else [math.nan] * 3,
            "distance_mm": s.distance_mm if s is not None else math.nan,
            "uncertainty_mm": s.uncertainty_mm if s is not None else math.nan,
            "source": s.method if s is not None else "none",
            "reason": "" if found else ("probe not visible" if not self.track.detected
                                        else (self.sensing.reason if self.sensing is not None
                                              else "no surface")),
            "counts": self.counts, "dwell_s": self.dwell_s, "rate_cps": self.rate_cps,
            "window_rate_cps": self.window_rate_cps,
            "surface_update_from": self.surface_update_from,
            "hot_spots": [h.to_json() for h in self.hot_spots],
            "latency_ms": {k: 1000 * v for k, v in self.latency_s.items()},
        }

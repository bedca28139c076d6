"""Draw a tracking result on a frame: features, marker frame, probe axis and tip."""

from __future__ import annotations

import cv2
import numpy as np
from numpy.typing import NDArray

from radioguide.geometry.camera import PinholeCamera
from radioguide.tracking.result import TrackResult

__all__ = ["draw_tracking"]


def draw_tracking(rgb: NDArray[np.uint8], camera: PinholeCamera, result: TrackResult,
                  axis_length_mm: float = 40.0) -> NDArray[np.uint8]:
    """A copy of ``rgb`` with the tracking result drawn on it (RGB in, RGB out).

    Args:
        rgb: (H, W, 3) uint8 frame.
        camera: The camera.
        result: The tracker's result for this frame.
        axis_length_mm: How far ahead of the tip the axis is drawn.

    Returns:
        The annotated frame.
    """
    out = rgb.copy()
    if not result.detected:
        cv2.putText(out, "probe not detected", (20, 40), cv2.FONT_HERSHEY_SIMPLEX, 1.0,
                    (255, 80, 80), 2, cv2.LINE_AA)
        return out
    for p in result.image_points:
        cv2.circle(out, (round(p[0]), round(p[1])), 3, (255, 255, 0), 1, cv2.LINE_AA)
    T = result.T_cam_probe

    def px(p_probe: NDArray) -> tuple[int, int]:
        q = camera.project(T[:3, :3] @ p_probe + T[:3, 3])
        return (round(float(q[0])), round(float(q[1])))

    origin = np.zeros(3)
    for axis, colour in ((np.array([8.0, 0, 0]), (255, 0, 0)), (np.array([0, 8.0, 0]), (0, 255, 0)),
                         (np.array([0, 0, 8.0]), (0, 0, 255))):
        cv2.line(out, px(origin), px(axis), colour, 2, cv2.LINE_AA)
    ahead = np.array([0.0, 0.0, axis_length_mm])
    if T[2, 3] + (T[:3, :3] @ ahead)[2] > 0:
        cv2.line(out, px(origin), px(ahead), (255, 255, 255), 1, cv2.LINE_AA)
    cv2.circle(out, px(origin), 5, (255, 0, 255), 2, cv2.LINE_AA)
    cv2.putText(out, f"{result.tracked_by} q={result.quality:.2f} err={result.reproj_err_px:.2f}px",
                (20, 40), cv2.FONT_HERSHEY_SIMPLEX, 0.8, (255, 255, 255), 2, cv2.LINE_AA)
    return out

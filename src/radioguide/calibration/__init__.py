"""Camera calibration: boards (chessboard, ChArUco), view screening, mono and stereo fits.

Quick start::

    from radioguide.calibration import CalibrationBoard, calibrate_mono, screen_views
    board = CalibrationBoard("chessboard", (9, 6), square_mm=11.96)
    views = screen_views(board, [(name, grey) for name, grey in images])
    result = calibrate_mono(board, views, image_size=(1280, 720))
"""

from radioguide.calibration.board import BoardKind, CalibrationBoard, Detection, parse_inner
from radioguide.calibration.report import assess, epipolar_row_errors, write_calibration_report
from radioguide.calibration.solve import (
    MIN_VIEWS,
    MonoCalibration,
    StereoCalibration,
    calibrate_mono,
    calibrate_stereo,
    corner_coverage,
)
from radioguide.calibration.views import (
    ScreenedView,
    ScreenSettings,
    edge_blur_px,
    mark_duplicates,
    screen_views,
)

__all__ = [
    "MIN_VIEWS",
    "BoardKind",
    "CalibrationBoard",
    "Detection",
    "MonoCalibration",
    "ScreenSettings",
    "ScreenedView",
    "StereoCalibration",
    "assess",
    "calibrate_mono",
    "calibrate_stereo",
    "corner_coverage",
    "edge_blur_px",
    "epipolar_row_errors",
    "mark_duplicates",
    "parse_inner",
    "screen_views",
    "write_calibration_report",
]

"""Camera geometry: SE(3) helpers, pinhole cameras with distortion, stereo rigs and their files."""

from radioguide.geometry.camera import PinholeCamera
from radioguide.geometry.se3 import (
    apply_transform,
    axis_angle_to_matrix,
    invert_transform,
    look_at,
    make_transform,
    matrix_to_axis_angle,
    rotation_angle,
    rotation_x,
    rotation_y,
    rotation_z,
)
from radioguide.geometry.stereo import (
    Rectification,
    StereoRig,
    is_stereo_calibration,
    load_camera_calibration,
    load_stereo_calibration,
    save_camera_calibration,
    save_stereo_calibration,
)

__all__ = [
    "PinholeCamera",
    "Rectification",
    "StereoRig",
    "apply_transform",
    "axis_angle_to_matrix",
    "invert_transform",
    "is_stereo_calibration",
    "load_camera_calibration",
    "load_stereo_calibration",
    "look_at",
    "make_transform",
    "matrix_to_axis_angle",
    "rotation_angle",
    "rotation_x",
    "rotation_y",
    "rotation_z",
    "save_camera_calibration",
    "save_stereo_calibration",
]

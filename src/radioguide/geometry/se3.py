"""Rigid transforms in SE(3) as 4x4 homogeneous matrices.

Convention (see ``docs/conventions.md``): ``T_a_b`` maps points from frame ``b`` to frame ``a``,
``p_a = T_a_b @ p_b``; compose as ``T_a_c = T_a_b @ T_b_c``. Translations are in mm.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

__all__ = [
    "apply_transform",
    "axis_angle_to_matrix",
    "invert_transform",
    "look_at",
    "make_transform",
    "matrix_to_axis_angle",
    "rotation_angle",
    "rotation_x",
    "rotation_y",
    "rotation_z",
]

Float64Array = NDArray[np.float64]


def make_transform(rotation: ArrayLike, translation: ArrayLike) -> Float64Array:
    """Build a 4x4 transform from a rotation and a translation.

    Args:
        rotation: (3, 3) rotation matrix.
        translation: (3,) translation in mm.

    Returns:
        (4, 4) float64 homogeneous transform.
    """
    T = np.eye(4)
    T[:3, :3] = np.asarray(rotation, dtype=np.float64).reshape(3, 3)
    T[:3, 3] = np.asarray(translation, dtype=np.float64).reshape(3)
    return T


def invert_transform(T: ArrayLike) -> Float64Array:
    """Invert a rigid transform exactly (transpose of the rotation, not a general inverse).

    Args:
        T: (4, 4) rigid transform ``T_a_b``.

    Returns:
        (4, 4) ``T_b_a``.
    """
    T = np.asarray(T, dtype=np.float64)
    R = T[:3, :3]
    return make_transform(R.T, -R.T @ T[:3, 3])


def apply_transform(T: ArrayLike, points: ArrayLike) -> Float64Array:
    """Map points with a rigid transform.

    Args:
        T: (4, 4) transform ``T_a_b``.
        points: (..., 3) points in frame ``b``.

    Returns:
        (..., 3) points in frame ``a``.
    """
    T = np.asarray(T, dtype=np.float64)
    p = np.asarray(points, dtype=np.float64)
    return p @ T[:3, :3].T + T[:3, 3]


def axis_angle_to_matrix(rotation_vector: ArrayLike) -> Float64Array:
    """Rodrigues' formula: rotation vector (axis times angle, radians) to a rotation matrix.

    Args:
        rotation_vector: (3,) axis * angle in radians.

    Returns:
        (3, 3) rotation matrix.
    """
    r = np.asarray(rotation_vector, dtype=np.float64).reshape(3)
    angle = float(np.linalg.norm(r))
    if angle < 1e-15:
        return np.eye(3)
    k = r / angle
    K = np.array([[0.0, -k[2], k[1]], [k[2], 0.0, -k[0]], [-k[1], k[0], 0.0]])
    return np.eye(3) + np.sin(angle) * K + (1.0 - np.cos(angle)) * (K @ K)


def matrix_to_axis_angle(rotation: ArrayLike) -> Float64Array:
    """Rotation matrix to rotation vector (axis times angle in radians, angle in [0, pi]).

    Args:
        rotation: (3, 3) rotation matrix.

    Returns:
        (3,) rotation vector.
    """
    R = np.asarray(rotation, dtype=np.float64)
    angle = rotation_angle(R)
    if angle < 1e-12:
        return np.zeros(3)
    if np.pi - angle < 1e-6:
        # Near pi the antisymmetric part vanishes: take the axis from R + I.
        M = (R + np.eye(3)) / 2.0
        axis = M[:, int(np.argmax(np.diag(M)))]
        axis = axis / np.linalg.norm(axis)
        return axis * angle
    w = np.array([R[2, 1] - R[1, 2], R[0, 2] - R[2, 0], R[1, 0] - R[0, 1]])
    return w / (2.0 * np.sin(angle)) * angle


def rotation_angle(rotation: ArrayLike) -> float:
    """Angle of a rotation matrix in radians, in [0, pi], computed stably.

    Args:
        rotation: (3, 3) rotation matrix.

    Returns:
        The rotation angle in radians.
    """
    R = np.asarray(rotation, dtype=np.float64)
    w = np.array([R[2, 1] - R[1, 2], R[0, 2] - R[2, 0], R[1, 0] - R[0, 1]])
    return float(np.arctan2(np.linalg.norm(w) / 2.0, (np.trace(R) - 1.0) / 2.0))


def rotation_x(angle: float) -> Float64Array:
    """Rotation about x by ``angle`` radians, (3, 3)."""
    c, s = np.cos(angle), np.sin(angle)
    return np.array([[1.0, 0.0, 0.0], [0.0, c, -s], [0.0, s, c]])


def rotation_y(angle: float) -> Float64Array:
    """Rotation about y by ``angle`` radians, (3, 3)."""
    c, s = np.cos(angle), np.sin(angle)
    return np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]])


def rotation_z(angle: float) -> Float64Array:
    """Rotation about z by ``angle`` radians, (3, 3)."""
    c, s = np.cos(angle), np.sin(angle)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def look_at(eye: ArrayLike, target: ArrayLike, up: ArrayLike) -> Float64Array:
    """Pose of a camera at ``eye`` looking at ``target`` (OpenCV camera axes).

    The camera's +z points from ``eye`` to ``target``, +y (image down) is as close as possible
    to ``-up``, and +x completes a right-handed frame.

    Args:
        eye: (3,) camera centre in the world frame, mm.
        target: (3,) point the optical axis passes through, mm.
        up: (3,) world direction that should appear upwards in the image.

    Returns:
        (4, 4) ``T_world_cam``.

    Raises:
        ValueError: If ``eye == target`` or ``up`` is parallel to the viewing direction.
    """
    eye = np.asarray(eye, dtype=np.float64)
    z = np.asarray(target, dtype=np.float64) - eye
    nz = np.linalg.norm(z)
    if nz < 1e-12:
        raise ValueError("look_at: eye and target coincide")
    z /= nz
    x = np.cross(z, -np.asarray(up, dtype=np.float64))
    nx = np.linalg.norm(x)
    if nx < 1e-9:
        raise ValueError("look_at: up is parallel to the viewing direction")
    x /= nx
    y = np.cross(z, x)
    return make_transform(np.column_stack([x, y, z]), eye)

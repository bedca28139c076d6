"""Renders of a calibration board seen by a laparoscope at known intrinsics and poses.

Each pixel's ray (through the lens's distortion, exactly: ``PinholeCamera.pixel_rays``) meets
the board's plane; the printed board is sampled there, supersampled and averaged down, lit with
a fall-off from the image centre, then blurred (defocus and motion) and noised as asked. The
truth is exact: the board's corners projected by the same camera.
"""

from __future__ import annotations

import os
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np
from numpy.typing import NDArray

from radioguide.calibration.board import CalibrationBoard
from radioguide.geometry.camera import PinholeCamera
from radioguide.geometry.se3 import apply_transform, axis_angle_to_matrix, make_transform
from radioguide.geometry.stereo import StereoRig, save_camera_calibration, save_stereo_calibration
from radioguide.utils.atomic import write_png_atomic

__all__ = ["BoardView", "board_corner_truth", "board_view_poses", "render_board_patterns",
           "render_board_view", "write_board_views"]

_TEXTURE_PX_PER_MM = 16.0


@dataclass(frozen=True)
class BoardView:
    """How a board view is degraded.

    Attributes:
        blur_sigma_px: Gaussian defocus, px (0: sharp).
        motion_px: Length of a linear motion blur, px (0: none).
        motion_angle_deg: Direction of the motion blur in the image, degrees.
        noise_sigma: Gaussian sensor noise, grey levels.
    """

    blur_sigma_px: float = 0.0
    motion_px: float = 0.0
    motion_angle_deg: float = 0.0
    noise_sigma: float = 1.5


def board_corner_truth(board: CalibrationBoard, camera: PinholeCamera,
                       T_cam_board: NDArray[np.float64]) -> NDArray[np.float64]:
    """(N, 2) exact pixel positions of every inner corner (NaN behind the camera)."""
    return camera.project(apply_transform(T_cam_board, board.object_points()))


def _outline(board: CalibrationBoard) -> NDArray[np.float64]:
    sx, sy = board.squares
    w, h = sx * board.square_mm, sy * board.square_mm
    return np.array([[0, 0, 0], [w, 0, 0], [w, h, 0], [0, h, 0]], dtype=np.float64)


def board_view_poses(board: CalibrationBoard, camera: PinholeCamera, n: int,
                     rng: np.random.Generator, distance_mm: tuple[float, float] = (120, 260),
                     max_tilt_deg: float = 40.0, margin_px: float = 4.0,
                     T_other_cam: NDArray[np.float64] | None = None,
                     other: PinholeCamera | None = None) -> list[NDArray[np.float64]]:
    """Board poses a person calibrating would film: tilted, spread over the image, in full view.

    Each pose aims the board at a random pixel and, where the board would leave the image,
    pulls it towards the middle until it fits: the board reaches the edges and corners.

    Args:
        board: The board.
        camera: The camera.
        n: Number of poses.
        rng: Random generator.
        distance_mm: Range of the board centre's depth, mm.
        max_tilt_deg: Largest tilt of the board away from facing the camera, degrees.
        margin_px: The whole board (its squares) stays this far inside the image.
        T_other_cam: With ``other``: a second camera's pose (``T_other_cam``) that must see the
            whole board too.
        other: The second camera.

    Returns:
        ``n`` (4, 4) ``T_cam_board``.

    Raises:
        RuntimeError: If no pose fits after many tries (the board does not fit the image).
    """
    outline = _outline(board)
    centre = outline.mean(axis=0)
    poses: list[NDArray[np.float64]] = []
    tries = 0
    while len(poses) < n:
        tries += 1
        if tries > 2000 * max(n, 1):
            raise RuntimeError("no board pose keeps the whole board in view")
        aim = rng.uniform([0, 0], camera.size)
        depth = rng.uniform(*distance_mm)
        tilt_axis = rng.normal(size=2)
        tilt_axis /= np.linalg.norm(tilt_axis)
        tilt = np.deg2rad(max_tilt_deg) * np.sqrt(rng.uniform())
        R = (axis_angle_to_matrix(np.append(tilt_axis * tilt, 0.0))
             @ axis_angle_to_matrix([0.0, 0.0, rng.uniform(-0.5, 0.5)]))
        middle = 0.5 * (np.asarray(camera.size, dtype=np.float64) - 1)
        for pull in np.linspace(0.0, 1.0, 11):  # from the aim towards the middle: edges covered
            target = aim + pull * (middle - aim)
            ray = np.append(camera.undistort_pixels(target[None])[0], 1.0)
            T = make_transform(R, ray * depth - R @ centre)
            if _in_view(camera, T, outline, margin_px) and (
                    other is None or T_other_cam is None
                    or _in_view(other, T_other_cam @ T, outline, margin_px)):
                poses.append(T)
                break
    return poses


def _in_view(camera: PinholeCamera, T: NDArray[np.float64], outline: NDArray[np.float64],
             margin_px: float) -> bool:
    edges = np.concatenate([outline + t * (np.roll(outline, -1, axis=0) - outline)
                            for t in np.linspace(0, 1, 9)])
    px = camera.project(apply_transform(T, edges))
    return bool(np.all(camera.in_image(px, margin=margin_px)))


def _board_hits(board: CalibrationBoard, camera: PinholeCamera,
                T_cam_board: NDArray[np.float64], rng: np.random.Generator, supersample: int,
                rays: NDArray[np.float64] | None
                ) -> tuple[NDArray[np.float32], NDArray[np.float64]]:
    """Albedo in [0, 1] at the supersampled pixels (the background's too) and their 3D points."""
    fine = camera.scaled(supersample)
    if rays is None:
        rays = fine.pixel_rays()
    R, p0 = T_cam_board[:3, :3], T_cam_board[:3, 3]
    normal = R[:, 2]
    denom = rays @ normal
    with np.errstate(divide="ignore", invalid="ignore"):
        t = np.where(denom > 1e-9, (normal @ p0) / denom, np.nan)
    points = rays * t[..., None]
    local = (points - p0) @ R  # board coordinates, mm
    m = board.margin_mm
    texture = board.image(_TEXTURE_PX_PER_MM).astype(np.float32)
    texture = cv2.GaussianBlur(texture, (0, 0), 0.6)
    map_x = ((local[..., 0] + m) * _TEXTURE_PX_PER_MM - 0.5).astype(np.float32)
    map_y = ((local[..., 1] + m) * _TEXTURE_PX_PER_MM - 0.5).astype(np.float32)
    albedo = cv2.remap(texture, map_x, map_y, cv2.INTER_LINEAR, borderMode=cv2.BORDER_CONSTANT,
                       borderValue=-1.0)
    h, w = rays.shape[:2]
    background = cv2.resize(rng.uniform(60, 160, size=(max(h // 40, 2), max(w // 40, 2)))
                            .astype(np.float32), (w, h), interpolation=cv2.INTER_CUBIC)
    grey = np.where(albedo >= 0, 25.0 + 0.85 * albedo, background) / 255.0
    return grey.astype(np.float32), points


def _finish(grey: NDArray[np.float32], camera: PinholeCamera, rng: np.random.Generator,
            view: BoardView) -> NDArray[np.float32]:
    """Averaged down to the camera's pixels, blurred and noised (grey levels)."""
    grey = cv2.resize(grey, camera.size, interpolation=cv2.INTER_AREA)
    if view.blur_sigma_px > 0:
        grey = cv2.GaussianBlur(grey, (0, 0), view.blur_sigma_px)
    if view.motion_px > 0:
        grey = cv2.filter2D(grey, -1, _motion_kernel(view.motion_px, view.motion_angle_deg))
    return grey + rng.normal(0.0, view.noise_sigma, size=grey.shape).astype(np.float32)


def render_board_view(board: CalibrationBoard, camera: PinholeCamera,
                      T_cam_board: NDArray[np.float64], rng: np.random.Generator,
                      view: BoardView | None = None, supersample: int = 2,
                      rays: NDArray[np.float64] | None = None) -> NDArray[np.uint8]:
    """Render the board (printed, with its white margin) over a textured background.

    Args:
        board: The board.
        camera: The camera (its distortion is rendered).
        T_cam_board: (4, 4) board pose.
        rng: Random generator (background and noise).
        view: The degradation (default: sharp, light noise).
        supersample: Samples per pixel along each axis.
        rays: ``camera.scaled(supersample).pixel_rays()`` when already computed (they are the
            slow part of a render).

    Returns:
        (H, W, 3) uint8 RGB.
    """
    grey, _ = _board_hits(board, camera, T_cam_board, rng, supersample, rays)
    h, w = grey.shape
    yy, xx = np.mgrid[0:h, 0:w]
    r2 = ((xx - w / 2) ** 2 + (yy - h / 2) ** 2) / (0.25 * (w * w + h * h))
    lit = 255.0 * grey * (1.0 - 0.35 * r2)  # the laparoscope's light falls off outwards
    out = _finish(lit.astype(np.float32), camera, rng, view or BoardView())
    tint = np.array([1.0, 0.93, 0.88], dtype=np.float32)  # the light's warm cast
    return np.clip(out[..., None] * tint + 0.5, 0, 255).astype(np.uint8)


def render_board_patterns(board: CalibrationBoard, camera: PinholeCamera,
                          T_cam_board: NDArray[np.float64], projector: PinholeCamera,
                          T_cam_projector: NDArray[np.float64], rng: np.random.Generator,
                          phase_period_px: float = 32.0, ambient: float = 0.02,
                          supersample: int = 1, rays: NDArray[np.float64] | None = None
                          ) -> dict[str, NDArray[np.uint8]]:
    """The projector's pattern stack on the board, as the camera captures it (light off).

    Each pixel samples the patterns at its centre by default, as the phantom's structured-light
    renders do: a camera pixel wider than a projector pixel then still reads the finest Gray
    code bits, which a real camera would blur (``supersample=2`` shows that).

    Args:
        board: The board.
        camera: The camera.
        T_cam_board: (4, 4) board pose.
        projector: The projector as a pinhole (``projector_model``).
        T_cam_projector: (4, 4) its pose in the camera frame.
        rng: Random generator (background and noise).
        phase_period_px: Fringe period, projector pixels.
        ambient: Light besides the projector's, relative to its white.
        supersample: Samples per pixel along each axis.
        rays: The supersampled camera's pixel rays, when already computed.

    Returns:
        Pattern name -> (H, W) uint8 grey capture (the names of
        :func:`radioguide.sim.structured_light.projector_patterns`).
    """
    from radioguide.sim.structured_light import projector_patterns

    albedo, points = _board_hits(board, camera, T_cam_board, rng, supersample, rays)
    h, w = albedo.shape
    flat = points.reshape(-1, 3)
    seen = np.isfinite(flat[:, 2])
    uv = np.full((flat.shape[0], 2), np.nan)
    uv[seen] = projector.project(apply_transform(np.linalg.inv(T_cam_projector), flat[seen]))
    u, v = uv[:, 0].reshape(h, w), uv[:, 1].reshape(h, w)
    lit = projector.in_image(np.stack([u, v], axis=-1))
    iu = np.clip(np.nan_to_num(np.floor(u + 0.5)), 0, projector.width - 1).astype(np.intp)
    iv = np.clip(np.nan_to_num(np.floor(v + 0.5)), 0, projector.height - 1).astype(np.intp)
    out = {}
    for pattern in projector_patterns(projector.width, projector.height):
        if pattern.image is not None:
            value = np.where(lit, pattern.image[iv, iu], 0.0)
        else:
            value = np.where(lit, 0.5 + 0.5 * np.cos(2 * np.pi * np.nan_to_num(u)
                                                     / phase_period_px + pattern.phase_offset),
                             0.0)
        grey = _finish((230.0 * albedo * (value + ambient)).astype(np.float32), camera, rng,
                       BoardView(noise_sigma=1.0))
        out[pattern.name] = np.clip(grey + 0.5, 0, 255).astype(np.uint8)
    return out


def _motion_kernel(length_px: float, angle_deg: float) -> NDArray[np.float32]:
    size = int(np.ceil(length_px)) | 1
    kernel = np.zeros((size, size), np.float32)
    c = size // 2
    d = np.array([np.cos(np.deg2rad(angle_deg)), np.sin(np.deg2rad(angle_deg))])
    for s in np.linspace(-length_px / 2, length_px / 2, 4 * size):
        x, y = c + s * d
        cv2.circle(kernel, (int(round(x)), int(round(y))), 0, 1.0, -1)
    return kernel / kernel.sum()


def write_board_views(out: str | os.PathLike[str], board: CalibrationBoard,
                      rig: StereoRig, n: int, seed: int = 0, stereo: bool = True,
                      blurred: int = 2, progress: Callable[[int, int], None] | None = None
                      ) -> Path:
    """Write a calibration recording of the board: ``left/`` (and ``right/``) PNG folders.

    The truth goes beside them as ``truth.yaml`` (the rig, or its left camera alone). The
    board fills 40-80 % of the image width; ``blurred`` extra views are defocused (sigma 3 px)
    and one repeats the first, so a calibration's screening has something to reject.

    Args:
        out: Output folder.
        board: The board.
        rig: The cameras (their distortion is rendered).
        n: Sharp, distinct views.
        seed: Random seed.
        stereo: Render the right camera too.
        blurred: Number of defocused views added.
        progress: Called as ``progress(done, total)``.

    Returns:
        The output folder.
    """
    folder = Path(out)
    rng = np.random.default_rng(seed)
    width_mm = (board.squares[0] + 2 * board.margin_mm / board.square_mm) * board.square_mm
    f, w = rig.left.K[0, 0], rig.left.width
    distance = (f * width_mm / (0.8 * w), f * width_mm / (0.4 * w))
    poses = board_view_poses(board, rig.left, n + blurred, rng, distance_mm=distance,
                             T_other_cam=rig.T_right_left if stereo else None,
                             other=rig.right if stereo else None)
    sides = [("left", rig.left, np.eye(4))] + (
        [("right", rig.right, rig.T_right_left)] if stereo else [])
    total = (n + blurred + 1) * len(sides)
    done = 0
    for side, cam, T_side_left in sides:
        (folder / side).mkdir(parents=True, exist_ok=True)
        rays = cam.scaled(2).pixel_rays()
        for i, T in enumerate(poses):
            view = BoardView(blur_sigma_px=3.0) if i >= n else BoardView()
            name = f"view{i:03d}" + ("_blurred" if i >= n else "")
            img = render_board_view(board, cam, T_side_left @ T, rng, view, rays=rays)
            write_png_atomic(folder / side / f"{name}.png", img)
            if i == 0:
                write_png_atomic(folder / side / f"view{n + blurred:03d}_repeat.png", img)
                done += 1
            done += 1
            if progress is not None:
                progress(done, total)
    if stereo:
        save_stereo_calibration(rig, folder / "truth.yaml")
    else:
        save_camera_calibration(rig.left, folder / "truth.yaml")
    return folder

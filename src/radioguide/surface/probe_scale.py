"""The metric scale of a monocular reconstruction, from the tracked probe (thesis §3.2.6).

A monocular SfM sweep has no scale; the probe's marker has one. Held still on or over the
tissue while the camera sweeps, the probe's points (its tip, and a point on its axis 30 mm
behind) are the same world points in every frame. The tracker puts them in each camera frame in
mm, ``p_i``; the reconstruction gives each camera's pose ``(R_i, t_i)`` in its own units, so
``p_i = R_i Y + s t_i`` with ``Y`` the point (in mm) in the reconstruction's world and ``s``
the scale in mm per unit: linear in ``(Y, s)``, solved by least squares over the frames, and
again without the frames whose residual stands out (the probe moved, or a poor track). Only
positions are used: the tracker's rotations are noisier than its positions.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from radioguide.errors import DataError

__all__ = ["ProbeScale", "scale_from_probe"]


@dataclass(frozen=True)
class ProbeScale:
    """The scale a tracked probe gives a reconstruction.

    Attributes:
        mm_per_unit: Millimetres per reconstruction unit.
        frames: Frames it rests on.
        spread: RMS residual over RMS camera displacement (both mm).
    """

    mm_per_unit: float
    frames: int
    spread: float


def scale_from_probe(T_cam_world: Mapping[int, NDArray[np.float64]],
                     T_cam_probe: Mapping[int, NDArray[np.float64]],
                     behind_mm: float = 30.0) -> ProbeScale:
    """Millimetres per unit of a reconstruction, from the still probe tracked in its frames.

    Args:
        T_cam_world: Frame index -> (4, 4) reconstructed camera pose (world to camera, the
            reconstruction's units).
        T_cam_probe: Frame index -> (4, 4) tracked probe pose, mm (NaN or absent: not tracked).
        behind_mm: The second point's distance behind the tip along the axis, mm.

    Returns:
        The scale; ``spread`` is the RMS residual of the kept frames over the RMS camera
        displacement (small when the sweep moved the camera well beyond the tracking noise).

    Raises:
        DataError: The probe tracked in fewer than 3 reconstructed frames, or the camera not
            moved (no scale to see).
    """
    frames = [i for i in sorted(T_cam_world) if i in T_cam_probe
              and np.all(np.isfinite(T_cam_probe[i]))]
    if len(frames) < 3:
        raise DataError(f"the probe gives no scale: tracked in {len(frames)} of the "
                        f"{len(T_cam_world)} reconstructed frames, at least 3 needed (keep it "
                        "still and in view while the camera sweeps)")
    offsets = (np.array([0.0, 0.0, 0.0, 1.0]), np.array([0.0, 0.0, -behind_mm, 1.0]))
    keep = np.ones(len(frames), bool)
    for _ in range(5):
        rows, rhs = [], []
        for i in np.array(frames)[keep]:
            R, t = T_cam_world[i][:3, :3], T_cam_world[i][:3, 3]
            for k, q in enumerate(offsets):
                block = np.zeros((3, 7))
                block[:, 3 * k:3 * k + 3] = R
                block[:, 6] = t
                rows.append(block)
                rhs.append((T_cam_probe[i] @ q)[:3])
        x = np.linalg.lstsq(np.vstack(rows), np.concatenate(rhs), rcond=None)[0]
        residual = np.array([max(np.linalg.norm(
            T_cam_world[i][:3, :3] @ x[3 * k:3 * k + 3] + x[6] * T_cam_world[i][:3, 3]
            - (T_cam_probe[i] @ q)[:3]) for k, q in enumerate(offsets)) for i in frames])
        limit = max(3.0 * float(np.median(residual[keep])), 1.0)
        bad = keep & (residual > limit)
        if not bad.any() or keep.sum() - bad.sum() < 3:
            break
        keep &= ~bad
    centres = np.array([-T_cam_world[i][:3, :3].T @ T_cam_world[i][:3, 3] for i in frames])
    motion = float(np.sqrt(np.mean(np.sum((centres[keep] - centres[keep].mean(0)) ** 2, 1))))
    scale = float(x[6])
    if motion * abs(scale) < 1.0 or scale <= 0:
        raise DataError("the probe gives no scale: the camera hardly moved in the sweep "
                        "(move it 10-30 mm across the tissue)")
    rms = float(np.sqrt(np.mean(residual[keep] ** 2)))
    return ProbeScale(scale, int(keep.sum()), rms / (motion * scale))

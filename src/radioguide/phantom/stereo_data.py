"""Phantom stereo pairs as training data (the ``phantom`` data kind), rendered in memory."""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import NDArray

from radioguide.errors import ConfigError
from radioguide.learn.data import StereoAugment, StereoDataset
from radioguide.sim import LaparoscopeConfig, PoseRanges, Renderer, Scene, SceneConfig, random_poses

if TYPE_CHECKING:
    from radioguide.learn.config import DataConfig

__all__ = ["PhantomStereo", "phantom_dataset"]


class PhantomStereo(StereoDataset):
    """Phantom stereo pairs at the training size, in memory, with exact depth and tool masks.

    Args:
        frames: Number of pairs.
        size: (H, W), multiples of 32.
        seed: Scene and pose seed (different seeds give different tissue and sources).
        camera_distance_mm: Range of the camera's distance to the tissue.
        augment: Optional augmentation.
    """

    def __init__(self, frames: int, size: tuple[int, int] = (128, 160), seed: int = 0,
                 camera_distance_mm: tuple[float, float] = (50.0, 140.0),
                 augment: StereoAugment | None = None) -> None:
        super().__init__(size, augment, seed)
        if frames < 1:
            raise ConfigError(f"frames must be positive, got {frames}")
        scene = Scene(SceneConfig(seed=seed, laparoscope=LaparoscopeConfig(width=size[1],
                                                                           height=size[0])))
        renderer = Renderer(scene)
        poses = random_poses(scene, frames, np.random.default_rng(seed),
                             PoseRanges(camera_distance_mm=camera_distance_mm))
        self.K = scene.rig.left.K
        self.baseline_mm = scene.rig.baseline_mm
        self.frames = []
        self.tool_masks: list[tuple[NDArray, NDArray]] = []
        for i, pose in enumerate(poses):
            f = renderer.render_frame(pose, seed=seed * 100_003 + i)
            self.frames.append((f.left.rgb, f.right.rgb, f.left.depth))
            self.tool_masks.append((f.left.tool_mask, f.right.tool_mask))

    def __len__(self) -> int:
        return len(self.frames)

    def raw(self, index: int) -> tuple[NDArray, NDArray, NDArray, float, NDArray | None]:
        """One rendered pair."""
        left, right, depth = self.frames[index]
        return left, right, self.K, self.baseline_mm, depth

    def masks(self, index: int) -> tuple[NDArray | None, NDArray | None]:
        """The phantom's exact tool masks (probe, cable, grasper) of both views."""
        return self.tool_masks[index]


def phantom_dataset(data: DataConfig, size: tuple[int, int], augment: StereoAugment | None,
                    seed: int) -> PhantomStereo:
    """The ``phantom`` data kind (``data.frames`` pairs of scene ``data.seed``)."""
    return PhantomStereo(data.frames, size, seed=data.seed, augment=augment)

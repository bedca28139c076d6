"""The SCARED stereo loader.

SCARED: M. Allan et al., "Stereo correspondence and reconstruction of endoscopic data
challenge", arXiv:2101.01133, 2021. Layout as released (one folder per keyframe)::

    dataset_3/keyframe_4/endoscope_calibration.yaml     M1 D1 M2 D2 R T (OpenCV YAML)
    dataset_3/keyframe_4/Left_Image.png, Right_Image.png, left_depth_map.tiff
    dataset_3/keyframe_4/data/rgb.mp4                   left on top of right, stacked
    dataset_3/keyframe_4/data/scene_points/scene_pointsNNNNNN.tiff   (extracted from
                                                        scene_points.tar.gz) 3-channel xyz, mm,
                                                        left camera, left half on top

Samples are listed by an AF-SfMLearner split file (S. Shao et al., MedIA 2022; lines
``dataset3/keyframe4 390 l``, folder, frame, side), or else every video frame of every
keyframe. Frames are rectified with the keyframe's calibration; the ground truth is the z of
the scene points in the rectified left frame. A right-side (``r``) entry is the mirrored pair
(the right view becomes a left view), without ground truth.
"""

from __future__ import annotations

import re
from pathlib import Path
from typing import TYPE_CHECKING

import cv2
import numpy as np
from numpy.typing import NDArray

from radioguide.errors import DataError
from radioguide.geometry.stereo import load_stereo_calibration, rectified_view
from radioguide.learn.data import StereoAugment, StereoDataset

if TYPE_CHECKING:
    from radioguide.learn.config import DataConfig

__all__ = ["ScaredStereo", "read_split_file", "scared_dataset"]


def read_split_file(path: str | Path) -> list[tuple[str, int, str]]:
    """Entries ``(folder, frame, side)`` of an AF-SfMLearner split file.

    Raises:
        DataError: On a missing file or a malformed line (with its number).
    """
    p = Path(path)
    if not p.is_file():
        raise DataError(f"split file not found: {p}")
    entries = []
    for n, line in enumerate(p.read_text().splitlines(), start=1):
        if not line.strip():
            continue
        parts = line.split()
        if len(parts) != 3 or not parts[1].isdigit() or parts[2] not in ("l", "r"):
            raise DataError(f"{p}:{n}: expected 'FOLDER FRAME l|r', got {line!r}")
        entries.append((parts[0], int(parts[1]), parts[2]))
    return entries


def _resolve_keyframe(root: Path, folder: str) -> Path:
    direct = root / folder
    if direct.is_dir():
        return direct
    # AF-SfMLearner writes dataset3/keyframe4 where the release has dataset_3/keyframe_4
    spelled = root / re.sub(r"(dataset|keyframe)(\d+)", r"\1_\2", folder)
    if spelled.is_dir():
        return spelled
    raise DataError(f"SCARED keyframe folder not found: {direct}")


def _read_points(path: Path) -> NDArray[np.float32]:
    points = cv2.imread(str(path), cv2.IMREAD_UNCHANGED)
    if points is None:
        raise DataError(f"cannot read SCARED ground truth {path}")
    return np.asarray(points, dtype=np.float32)


class ScaredStereo(StereoDataset):
    """SCARED stereo frames (see the module docstring).

    Args:
        root: The folder holding ``dataset_*``.
        size: (H, W) training size, multiples of 32.
        split_file: Optional AF-SfMLearner split file.
        keyframes_only: Use each keyframe's ``Left_Image.png`` / ``Right_Image.png`` and
            ``left_depth_map.tiff`` (the evaluation protocol: only keyframe depth is aligned).
        augment: Optional augmentation.
        seed: Augmentation seed.
    """

    def __init__(self, root: str | Path, size: tuple[int, int],
                 split_file: str | Path | None = None, keyframes_only: bool = False,
                 augment: StereoAugment | None = None, seed: int = 0) -> None:
        super().__init__(size, augment, seed)
        self.root = Path(root)
        if not self.root.is_dir():
            raise DataError(f"SCARED root not found: {self.root}")
        self.keyframes_only = keyframes_only
        if split_file is not None:
            self.entries = [(_resolve_keyframe(self.root, f), i, s)
                            for f, i, s in read_split_file(split_file)]
        else:
            self.entries = []
            for kf in sorted(self.root.glob("dataset*/keyframe*")):
                n = 1 if keyframes_only else self._frame_count(kf)
                self.entries += [(kf, i, "l") for i in range(n)]
        if not self.entries:
            raise DataError(f"no SCARED keyframes under {self.root}")
        self._rigs: dict[Path, tuple] = {}

    @staticmethod
    def _frame_count(keyframe: Path) -> int:
        video = keyframe / "data" / "rgb.mp4"
        if not video.is_file():
            raise DataError(f"SCARED video not found: {video}")
        cap = cv2.VideoCapture(str(video))
        n = int(cap.get(cv2.CAP_PROP_FRAME_COUNT))
        cap.release()
        return n

    def __len__(self) -> int:
        return len(self.entries)

    def _frame(self, keyframe: Path, index: int) -> tuple[NDArray[np.uint8], NDArray[np.uint8]]:
        if self.keyframes_only:
            left = cv2.imread(str(keyframe / "Left_Image.png"), cv2.IMREAD_COLOR)
            right = cv2.imread(str(keyframe / "Right_Image.png"), cv2.IMREAD_COLOR)
            if left is None or right is None:
                raise DataError(f"{keyframe}: Left_Image.png / Right_Image.png not readable")
        else:
            cap = cv2.VideoCapture(str(keyframe / "data" / "rgb.mp4"))
            cap.set(cv2.CAP_PROP_POS_FRAMES, index)
            ok, stacked = cap.read()
            cap.release()
            if not ok:
                raise DataError(f"{keyframe}/data/rgb.mp4: cannot read frame {index}")
            if stacked.shape[0] % 2:
                raise DataError(f"{keyframe}/data/rgb.mp4: odd frame height {stacked.shape[0]} "
                                f"(expected left on top of right)")
            h = stacked.shape[0] // 2
            left, right = stacked[:h], stacked[h:]
        return (cv2.cvtColor(left, cv2.COLOR_BGR2RGB), cv2.cvtColor(right, cv2.COLOR_BGR2RGB))

    def _rig(self, keyframe: Path, width: int, height: int) -> tuple:
        if keyframe not in self._rigs:
            rig = load_stereo_calibration(keyframe / "endoscope_calibration.yaml",
                                          image_size=(width, height))
            K, baseline, needs = rectified_view(rig)
            rect = rig.rectify()
            self._rigs[keyframe] = (K, baseline, rect if needs else None, rect.R1)
        return self._rigs[keyframe]

    def _ground_truth(self, keyframe: Path, index: int, height: int) -> NDArray | None:
        if self.keyframes_only:
            path = keyframe / "left_depth_map.tiff"
        else:
            name = f"scene_points{index:06d}.tiff"
            candidates = [keyframe / "data" / "scene_points" / name, keyframe / "data" / name]
            path = next((c for c in candidates if c.is_file()), candidates[0])
        if not path.is_file():
            return None
        points = _read_points(path)
        if points.shape[0] == 2 * height:  # scene points: left half on top
            points = points[:height]
        return points

    def raw(self, index: int) -> tuple[NDArray, NDArray, NDArray, float, NDArray | None]:
        """One rectified pair and its ground-truth depth (z, mm) if there is one."""
        keyframe, frame, side = self.entries[index]
        left, right = self._frame(keyframe, frame)
        h, w = left.shape[:2]
        K, baseline, rect, R1 = self._rig(keyframe, w, h)
        points = self._ground_truth(keyframe, frame, h) if side == "l" else None
        depth = None
        if points is not None:
            if points.ndim == 3 and points.shape[2] >= 3:
                z = (points[..., :3].reshape(-1, 3) @ np.asarray(R1, np.float32).T)[:, 2]
                z = np.where(points[..., 2].reshape(-1) > 0, z, 0.0).reshape(h, w)
            else:
                z = points.reshape(h, w)
            depth = np.nan_to_num(z.astype(np.float32), nan=0.0)
        if rect is not None:
            left, right = rect.remap(left, right)
            if depth is not None:
                depth = cv2.remap(depth, *rect.map_left, cv2.INTER_NEAREST)
        if side == "r":
            left, right = right[:, ::-1].copy(), left[:, ::-1].copy()
            K = K.copy()
            K[0, 2] = (w - 1) - K[0, 2]
        return left, right, K, baseline, depth


def scared_dataset(data: DataConfig, size: tuple[int, int], augment: StereoAugment | None,
                   seed: int) -> ScaredStereo:
    """The ``scared`` data kind (see :data:`radioguide.learn.registry.DATA_KINDS`)."""
    return ScaredStereo(Path(data.path or ""), size, split_file=data.split_file,
                        keyframes_only=data.keyframes_only, augment=augment, seed=seed)

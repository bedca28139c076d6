"""Stereo training data on disk: rectified stereo folders, the phantom's folders, dVPN.

Every dataset yields samples with the :class:`~radioguide.learn.batch.StereoBatch` fields,
resized to the training resolution with the intrinsics scaled to match (the shared base,
sampling and augmentation are in :mod:`radioguide.learn.data`). SCARED is in
:mod:`radioguide.depth.scared`; phantom frames rendered in memory in
:mod:`radioguide.phantom.stereo_data`.

Layouts:

- rectified folder: ``LEFT_DIR/NAME.{png,jpg}`` and ``RIGHT_DIR/NAME.{png,jpg}`` with the same
  names, an optional ``DEPTH_DIR/NAME.npy`` (left z, mm, 0 where unknown) and a calibration
  (OpenCV YAML ``M1 D1 M2 D2 R T``); an unrectified rig is rectified on load;
- the phantom's native layout (``radioguide sim dataset``): ``left/rgb``, ``right/rgb``,
  ``left/depth``, ``calibration.yaml``;
- dVPN (M. Ye et al., "Self-supervised Siamese learning on stereo image pairs for depth
  estimation in robotic surgery", 2017): ``{train,test}/image_0`` (left) and ``image_1``
  (right), rectified, with no calibration: give ``focal_px`` and ``baseline_mm`` for metric
  depth, or the defaults give depth in units of the baseline.
"""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING

import cv2
import numpy as np
from numpy.typing import NDArray

from radioguide.errors import DataError
from radioguide.geometry.stereo import load_stereo_calibration, rectified_view
from radioguide.learn.data import IMAGE_SUFFIXES, StereoAugment, StereoDataset
from radioguide.utils.frames import read_rgb

if TYPE_CHECKING:
    from radioguide.learn.config import DataConfig

__all__ = ["RectifiedFolder", "dvpn", "dvpn_dataset", "folder_dataset", "phantom_folder",
           "phantom_folder_dataset"]


class RectifiedFolder(StereoDataset):
    """Stereo pairs from two folders of same-named images (see the module docstring).

    Args:
        left_dir: Folder of left images.
        right_dir: Folder of right images.
        size: (H, W) training size, multiples of 32.
        calibration: Optional rig YAML; without it ``focal_px`` and ``baseline_mm`` are used
            and the pairs must already be rectified.
        depth_dir: Optional folder of left depth ``NAME.npy``.
        focal_px: Focal length when there is no calibration (default: the image width).
        baseline_mm: Baseline when there is no calibration.
        names: Optional subset (file stems) to use, in this order.
        augment: Optional augmentation.
        seed: Augmentation seed.
        mask_dir: Optional folder of left tool masks ``NAME.png`` (non-zero on instruments).
        mask_right_dir: Optional folder of right tool masks.
    """

    def __init__(self, left_dir: str | Path, right_dir: str | Path, size: tuple[int, int],
                 calibration: str | Path | None = None, depth_dir: str | Path | None = None,
                 focal_px: float | None = None, baseline_mm: float = 1.0,
                 names: list[str] | None = None, augment: StereoAugment | None = None,
                 seed: int = 0, mask_dir: str | Path | None = None,
                 mask_right_dir: str | Path | None = None) -> None:
        super().__init__(size, augment, seed)
        self.left_dir, self.right_dir = Path(left_dir), Path(right_dir)
        for d in (self.left_dir, self.right_dir):
            if not d.is_dir():
                raise DataError(f"image folder not found: {d}")
        self.depth_dir = Path(depth_dir) if depth_dir is not None else None
        self.mask_dirs = (Path(mask_dir) if mask_dir is not None else None,
                          Path(mask_right_dir) if mask_right_dir is not None else None)
        lefts = {p.stem: p for p in sorted(self.left_dir.iterdir())
                 if p.suffix.lower() in IMAGE_SUFFIXES}
        rights = {p.stem: p for p in sorted(self.right_dir.iterdir())
                  if p.suffix.lower() in IMAGE_SUFFIXES}
        stems = names if names is not None else sorted(lefts)
        missing = [s for s in stems if s not in rights or s not in lefts]
        if missing:
            raise DataError(f"{len(missing)} image(s) have no stereo partner, e.g. "
                            f"{missing[0]!r} in {self.left_dir} / {self.right_dir}")
        if not stems:
            raise DataError(f"no images in {self.left_dir}")
        self.pairs = [(lefts[s], rights[s]) for s in stems]
        self.stems = stems
        self.rectification = None
        if calibration is not None:
            first = read_rgb(self.pairs[0][0])
            rig = load_stereo_calibration(calibration, image_size=(first.shape[1],
                                                                   first.shape[0]))
            self.K, self.baseline_mm, needs = rectified_view(rig)
            self.rectification = rig.rectify() if needs else None
        else:
            first = read_rgb(self.pairs[0][0])
            f = float(focal_px) if focal_px is not None else float(first.shape[1])
            self.K = np.array([[f, 0, (first.shape[1] - 1) / 2], [0, f, (first.shape[0] - 1) / 2],
                               [0, 0, 1]])
            self.baseline_mm = float(baseline_mm)

    def __len__(self) -> int:
        return len(self.pairs)

    def raw(self, index: int) -> tuple[NDArray, NDArray, NDArray, float, NDArray | None]:
        """One pair from disk (rectified if the rig needs it)."""
        lp, rp = self.pairs[index]
        left, right = read_rgb(lp), read_rgb(rp)
        depth = None
        if self.depth_dir is not None:
            dp = self.depth_dir / f"{lp.stem}.npy"
            if dp.is_file():
                depth = np.load(dp, allow_pickle=False)
        if self.rectification is not None:
            left, right = self.rectification.remap(left, right)
            if depth is not None:
                depth = cv2.remap(depth.astype(np.float32), *self.rectification.map_left,
                                  cv2.INTER_NEAREST)
        return left, right, self.K, self.baseline_mm, depth

    def masks(self, index: int) -> tuple[NDArray | None, NDArray | None]:
        """Tool masks from the mask folders (rectified like the images)."""
        stem = self.pairs[index][0].stem
        out: list[NDArray | None] = []
        for k, folder in enumerate(self.mask_dirs):
            path = folder / f"{stem}.png" if folder is not None else None
            if path is None or not path.is_file():
                out.append(None)
                continue
            m = cv2.imread(str(path), cv2.IMREAD_GRAYSCALE)
            if m is None:
                raise DataError(f"cannot read mask {path}")
            if self.rectification is not None:
                maps = self.rectification.map_left if k == 0 else self.rectification.map_right
                m = cv2.remap(m, *maps, cv2.INTER_NEAREST)
            out.append(m)
        return out[0], out[1]


def phantom_folder(root: str | Path, size: tuple[int, int], mask_name: str = "tool_mask",
                   **kwargs: object) -> RectifiedFolder:
    """A dataset written by ``radioguide sim dataset`` (native layout).

    ``mask_name``: the masks to carry, ``tool_mask`` (all instruments) or ``probe_mask``.
    """
    r = Path(root)
    return RectifiedFolder(r / "left" / "rgb", r / "right" / "rgb", size,
                           calibration=r / "calibration.yaml", depth_dir=r / "left" / "depth",
                           mask_dir=r / "left" / mask_name,
                           mask_right_dir=r / "right" / mask_name,
                           **kwargs)  # type: ignore[arg-type]


def dvpn(root: str | Path, split: str, size: tuple[int, int], **kwargs: object
         ) -> RectifiedFolder:
    """The dVPN layout: ``ROOT/SPLIT/image_0`` (left) and ``image_1`` (right)."""
    r = Path(root) / split
    return RectifiedFolder(r / "image_0", r / "image_1", size, **kwargs)  # type: ignore[arg-type]


def folder_dataset(data: DataConfig, size: tuple[int, int], augment: StereoAugment | None,
                   seed: int) -> RectifiedFolder:
    """The ``folder`` data kind (see :data:`radioguide.learn.registry.DATA_KINDS`)."""
    root = Path(data.path or "")
    return RectifiedFolder(root / data.left_dir, root / data.right_dir, size,
                           calibration=data.calibration, focal_px=data.focal_px,
                           baseline_mm=data.baseline_mm,
                           depth_dir=root / data.depth_dir if data.depth_dir else None,
                           mask_dir=root / data.mask_dir if data.mask_dir else None,
                           augment=augment, seed=seed)


def phantom_folder_dataset(data: DataConfig, size: tuple[int, int],
                           augment: StereoAugment | None, seed: int) -> RectifiedFolder:
    """The ``phantom_folder`` data kind."""
    return phantom_folder(Path(data.path or ""), size, mask_name=data.mask_dir or "tool_mask",
                          augment=augment, seed=seed)


def dvpn_dataset(data: DataConfig, size: tuple[int, int], augment: StereoAugment | None,
                 seed: int) -> RectifiedFolder:
    """The ``dvpn`` data kind."""
    return dvpn(Path(data.path or ""), data.split, size, calibration=data.calibration,
                focal_px=data.focal_px, baseline_mm=data.baseline_mm, augment=augment,
                seed=seed)

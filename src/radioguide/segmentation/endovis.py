"""EndoVis instrument-segmentation data in the binary-tool layout (2017 / 2018 challenges).

One folder per sequence (``instrument_dataset_N`` in 2017, ``seq_N`` in 2018)::

    SEQ/left_frames/frame000.png      left images
    SEQ/right_frames/frame000.png     right images (the stereo partner; SDSNet's depth branch)
    SEQ/binary_masks/frame000.png     0 background, 1 or 255 instrument   (or, as released in
    SEQ/ground_truth/*_labels/frame000.png   2017: one mask per instrument, any non-zero = tool)

The frames come rectified without an OpenCV calibration: depth is relative (the focal length
defaults to the image width and the baseline to 1) unless ``focal_px`` / ``baseline_mm`` are
given.
"""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING

import cv2
import numpy as np
from numpy.typing import NDArray

from radioguide.errors import DataError
from radioguide.learn.data import StereoAugment, StereoDataset
from radioguide.utils.frames import read_rgb

if TYPE_CHECKING:
    from radioguide.learn.config import DataConfig

__all__ = ["EndoVisTools", "endovis_dataset", "read_binary_mask"]

_SUFFIXES = (".png", ".jpg", ".jpeg")
BINARY_VALUES = (0, 1, 255)


def read_binary_mask(path: Path) -> NDArray[np.uint8]:
    """A binary tool mask (0 / 1 or 0 / 255), as 0 / 1.

    Raises:
        DataError: If unreadable, or holding labels other than 0, 1 and 255.
    """
    m = cv2.imread(str(path), cv2.IMREAD_GRAYSCALE)
    if m is None:
        raise DataError(f"cannot read mask {path}")
    bad = np.setdiff1d(np.unique(m), BINARY_VALUES)
    if bad.size:
        raise DataError(f"{path}: labels {bad[:5].tolist()} are outside the binary class set "
                        f"{{0, 1 or 255}}")
    return (m > 0).astype(np.uint8)


class EndoVisTools(StereoDataset):
    """EndoVis sequences with binary tool masks (see the module docstring).

    Args:
        root: Folder of sequences (or one sequence).
        size: (H, W) training size, multiples of 32.
        require_right: Fail on frames without a right image (needed for depth); False reuses
            the left image (segmentation-only training).
        focal_px: Focal length, px (default: the image width).
        baseline_mm: Baseline (default 1: relative depth).
        augment: Optional augmentation.
        seed: Augmentation seed.
    """

    def __init__(self, root: str | Path, size: tuple[int, int], require_right: bool = True,
                 focal_px: float | None = None, baseline_mm: float = 1.0,
                 augment: StereoAugment | None = None, seed: int = 0) -> None:
        super().__init__(size, augment, seed)
        r = Path(root)
        if not r.is_dir():
            raise DataError(f"EndoVis root not found: {r}")
        sequences = [r] if (r / "left_frames").is_dir() else sorted(
            p for p in r.iterdir() if (p / "left_frames").is_dir())
        if not sequences:
            raise DataError(f"no EndoVis sequence (a folder with left_frames/) under {r}")
        self.items: list[tuple[Path, Path | None, list[Path]]] = []
        for seq in sequences:
            for left in sorted(p for p in (seq / "left_frames").iterdir()
                               if p.suffix.lower() in _SUFFIXES):
                right = next((c for c in (seq / "right_frames").glob(f"{left.stem}.*")), None) \
                    if (seq / "right_frames").is_dir() else None
                if right is None and require_right:
                    raise DataError(f"{left}: no stereo partner in {seq / 'right_frames'} "
                                    f"(set require_right false for segmentation only)")
                masks = list((seq / "binary_masks").glob(f"{left.stem}.png"))
                if not masks:
                    masks = sorted((seq / "ground_truth").glob(f"*_labels/{left.stem}.png"))
                self.items.append((left, right, masks))
        self.focal_px = focal_px
        self.baseline_mm = baseline_mm

    def __len__(self) -> int:
        return len(self.items)

    def raw(self, index: int) -> tuple[NDArray, NDArray, NDArray, float, NDArray | None]:
        """The pair (the left image twice without a partner) and a nominal intrinsics."""
        left_path, right_path, _ = self.items[index]
        left = read_rgb(left_path)
        right = read_rgb(right_path) if right_path is not None else left.copy()
        h, w = left.shape[:2]
        f = float(self.focal_px) if self.focal_px is not None else float(w)
        K = np.array([[f, 0, (w - 1) / 2], [0, f, (h - 1) / 2], [0, 0, 1]])
        return left, right, K, self.baseline_mm, None

    def masks(self, index: int) -> tuple[NDArray | None, NDArray | None]:
        """The left tool mask (the union of per-instrument masks), None if unannotated."""
        _, _, paths = self.items[index]
        if not paths:
            return None, None
        if paths[0].parent.name == "binary_masks":
            return read_binary_mask(paths[0]), None
        union = None
        for p in paths:
            m = cv2.imread(str(p), cv2.IMREAD_GRAYSCALE)
            if m is None:
                raise DataError(f"cannot read mask {p}")
            if union is not None and m.shape != union.shape:
                raise DataError(f"{p}: mask size {m.shape} differs from the frame's other masks")
            union = (m > 0) if union is None else (union | (m > 0))
        assert union is not None
        return union.astype(np.uint8), None


def endovis_dataset(data: DataConfig, size: tuple[int, int], augment: StereoAugment | None,
                    seed: int) -> EndoVisTools:
    """The ``endovis`` data kind (see :data:`radioguide.learn.registry.DATA_KINDS`)."""
    return EndoVisTools(Path(data.path or ""), size, data.require_right, data.focal_px,
                        data.baseline_mm, augment=augment, seed=seed)

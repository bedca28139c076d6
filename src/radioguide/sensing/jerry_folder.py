"""Jerry / Coffbee sensing-area folders (thesis ch. 7): their labels, frames and splits.

Layout (``docs/datasets.md``): ``camera{0,1}/rgb/ID.jpg`` (light on, laser off: the network's
input), ``laserptGT/CenterPt.txt`` and split files ``train.txt`` / ``val.txt`` / ``test.txt``
(``ID.jpg, x, y``: the laser centre in camera0), ``line_annotation_sample/ID.txt`` (50 axis
pixels ``row col``, unordered; also under ``camera0/``) and, for Coffbee, ``depthGT/ID.npy``.

A frame with a problem (no laser-off image or stereo partner, an axis file with the wrong
number of points, a label outside the image or NaN) is left out and reported in
:attr:`JerryFolder.problems` with its file; the rest of the dataset stays usable.
:func:`grouped_split` splits by groups of neighbouring frames (a set-up of the rotation stage,
or a stretch of video), so near-duplicates never straddle train and test.

Reading a folder needs no torch; :class:`radioguide.sensing.jerry.JerryDataset` serves its
frames to a network.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np
from numpy.typing import NDArray

from radioguide.errors import ConfigError, DataError
from radioguide.sensing.axis import read_axis_file

__all__ = ["JerryFolder", "JerryFrame", "fit_geometry", "fit_image", "grouped_split",
           "normalised_to_pixels", "pixels_to_normalised", "read_label_file"]


def pixels_to_normalised(px: NDArray[np.floating], scale: NDArray[np.floating],
                         offset: NDArray[np.floating], size: tuple[int, int]
                         ) -> NDArray[np.float64]:
    """Original-image (x, y) pixels to [0, 1] coordinates of the resized / padded network input.

    Pixel centres are at integer (x, y) (OpenCV); the normalised coordinates are continuous
    (pixel ``j`` of the input spans ``[j, j + 1) / W``), so an image pixel's content and its
    coordinate move together through the resize.

    Args:
        px: (..., 2) pixels of the original image.
        scale: (2,) per-axis resize factor.
        offset: (2,) padding offset of the resized image in the input, px.
        size: (H, W) network input.
    """
    wh = np.array([size[1], size[0]], dtype=np.float64)
    return ((np.asarray(px, np.float64) + 0.5) * scale + offset) / wh


def normalised_to_pixels(norm: NDArray[np.floating], scale: NDArray[np.floating],
                         offset: NDArray[np.floating], size: tuple[int, int]
                         ) -> NDArray[np.float64]:
    """The inverse of :func:`pixels_to_normalised`."""
    wh = np.array([size[1], size[0]], dtype=np.float64)
    return (np.asarray(norm, np.float64) * wh - offset) / scale - 0.5


def read_label_file(path: str | Path) -> tuple[dict[str, tuple[float, float]], list[str]]:
    """``ID.jpg, x, y`` lines: labels by frame id, and the problems found (file:line)."""
    p = Path(path)
    if not p.is_file():
        raise DataError(f"label file not found: {p}")
    labels: dict[str, tuple[float, float]] = {}
    problems: list[str] = []
    for k, line in enumerate(p.read_text().splitlines(), start=1):
        if not line.strip():
            continue
        parts = [s.strip() for s in line.split(",")]
        try:
            x, y = float(parts[1]), float(parts[2])
        except (IndexError, ValueError):
            problems.append(f"{p}:{k}: expected 'ID.jpg, x, y', got {line!r}")
            continue
        if len(parts) != 3 or not (math.isfinite(x) and math.isfinite(y)):
            problems.append(f"{p}:{k}: label is not two finite numbers: {line!r}")
            continue
        labels[Path(parts[0]).stem] = (x, y)
    return labels, problems


def grouped_split(ids: list[str], fractions: tuple[float, float, float] = (0.7, 0.15, 0.15),
                  group_size: int = 10, seed: int = 0) -> dict[str, list[str]]:
    """Split frame ids into train / val / test by groups of ``group_size`` neighbouring frames.

    Frame ids are numbers (``00123``); frame ``n`` is in group ``n // group_size``.
    """
    if group_size < 1 or not math.isclose(sum(fractions), 1.0):
        raise ConfigError("group_size must be positive and the fractions must sum to 1")
    groups = sorted({int(i) // group_size for i in ids})
    order = [groups[k] for k in np.random.default_rng(seed).permutation(len(groups))]
    n_train = max(1, round(fractions[0] * len(order)))
    n_val = round(fractions[1] * len(order))
    members = {"train": set(order[:n_train]), "val": set(order[n_train:n_train + n_val]),
               "test": set(order[n_train + n_val:])}
    return {name: [i for i in ids if int(i) // group_size in keep]
            for name, keep in members.items()}


@dataclass(frozen=True)
class JerryFrame:
    """One usable labelled frame."""

    frame_id: str
    image: Path
    partner: Path | None
    target_px: tuple[float, float]
    axis_px: NDArray[np.float64]
    depth: Path | None
    size: tuple[int, int]  # (H, W) of the original image


class JerryFolder:
    """The usable labelled frames of a Jerry / Coffbee folder.

    Args:
        root: The dataset folder.
        split: ``train``, ``val`` or ``test`` (its split file), or ``all`` (CenterPt.txt).
        stereo: Frames need camera1's image too.
        n_points: Axis points per frame.
        ids: Optional subset of frame ids (e.g. from :func:`grouped_split`).

    Attributes:
        frames: The usable frames, in id order (or ``ids``' order).
        problems: What was left out, and why, with the file.

    Raises:
        DataError: If no frame is usable.
    """

    def __init__(self, root: str | Path, split: str = "train", stereo: bool = False,
                 n_points: int = 50, ids: list[str] | None = None) -> None:
        self.root = Path(root)
        self.stereo, self.n_points = stereo, n_points
        label_file = (self.root / "laserptGT" / "CenterPt.txt" if split == "all"
                      else self.root / f"{split}.txt")
        labels, self.problems = read_label_file(label_file)
        wanted = ids if ids is not None else sorted(labels)
        self.frames: list[JerryFrame] = []
        for fid in wanted:
            if fid not in labels:
                self.problems.append(f"{label_file}: no label for frame {fid}")
                continue
            frame = self._frame(fid, labels[fid])
            if frame is not None:
                self.frames.append(frame)
        if not self.frames:
            raise DataError(f"{self.root}: no usable labelled frame ({len(self.problems)} "
                            f"problem(s), e.g. {self.problems[0] if self.problems else '-'})")

    def _frame(self, fid: str, target: tuple[float, float]) -> JerryFrame | None:
        image = self.root / "camera0" / "rgb" / f"{fid}.jpg"
        if not image.is_file():
            self.problems.append(f"{image}: missing (the laser-off image of a labelled frame)")
            return None
        partner = self.root / "camera1" / "rgb" / f"{fid}.jpg"
        if self.stereo and not partner.is_file():
            self.problems.append(f"{partner}: missing stereo partner")
            return None
        try:
            h, w = _image_size(image)
        except DataError as exc:
            self.problems.append(str(exc))
            return None
        if not (0 <= target[0] <= w - 1 and 0 <= target[1] <= h - 1):
            self.problems.append(f"{fid}: label ({target[0]:g}, {target[1]:g}) is outside the "
                                 f"{w} x {h} image")
            return None
        axis_file = next((p for p in (self.root / "line_annotation_sample" / f"{fid}.txt",
                                      self.root / "camera0" / "line_annotation_sample" /
                                      f"{fid}.txt") if p.is_file()), None)
        if axis_file is None:
            self.problems.append(f"{fid}: no line_annotation_sample/{fid}.txt")
            return None
        try:
            axis = read_axis_file(axis_file, w, h, self.n_points)
        except DataError as exc:
            self.problems.append(str(exc))
            return None
        depth = self.root / "depthGT" / f"{fid}.npy"
        return JerryFrame(fid, image, partner if self.stereo else None, target, axis,
                          depth if depth.is_file() else None, (h, w))

    def __len__(self) -> int:
        return len(self.frames)


def fit_geometry(image_size: tuple[int, int], size: tuple[int, int], fit: str
                 ) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Per-axis scale and the padding offset (px) of an (H0, W0) image fitted to (H, W).

    ``resize`` stretches to the size; ``pad`` keeps the aspect and centres the image on black.
    """
    (h0, w0), (h, w) = image_size, size
    if fit == "resize":
        return np.array([w / w0, h / h0]), np.zeros(2)
    if fit != "pad":
        raise ConfigError(f"fit must be 'resize' or 'pad', got {fit!r}")
    s = min(w / w0, h / h0)
    nw, nh = round(s * w0), round(s * h0)
    return np.array([nw / w0, nh / h0]), np.array([(w - nw) // 2, (h - nh) // 2], float)


def fit_image(rgb: NDArray[np.uint8], size: tuple[int, int], fit: str = "resize"
              ) -> tuple[NDArray[np.float32], NDArray[np.float64], NDArray[np.float64]]:
    """An RGB image as a (3, H, W) network input in [0, 1], resized or padded, never cropped.

    Returns:
        The input, and the scale and offset of :func:`fit_geometry`.
    """
    h0, w0 = rgb.shape[:2]
    scale, offset = fit_geometry((h0, w0), size, fit)
    h, w = size
    nw, nh = round(scale[0] * w0), round(scale[1] * h0)
    small = cv2.resize(np.ascontiguousarray(rgb), (nw, nh), interpolation=cv2.INTER_AREA)
    out = np.zeros((h, w, 3), np.uint8)  # the padding is black
    x0, y0 = int(offset[0]), int(offset[1])
    out[y0:y0 + nh, x0:x0 + nw] = small
    return out.astype(np.float32).transpose(2, 0, 1) / 255.0, scale, offset


def _image_size(path: Path) -> tuple[int, int]:
    img = cv2.imread(str(path), cv2.IMREAD_UNCHANGED)
    if img is None:
        raise DataError(f"cannot read image {path}")
    return img.shape[0], img.shape[1]

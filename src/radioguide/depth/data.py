"""Stereo training data: the phantom, rectified stereo folders, dVPN, and augmentation.

Every dataset yields samples with the :class:`~radioguide.depth.batch.StereoBatch` fields,
resized to the training resolution with the intrinsics scaled to match. SCARED is in
:mod:`radioguide.depth.scared`.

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

from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np
import torch
from numpy.typing import NDArray
from torch.utils.data import Dataset

from radioguide.errors import ConfigError, DataError
from radioguide.geometry.stereo import StereoRig, load_stereo_calibration

__all__ = ["ColourJitter", "PhantomStereo", "RectifiedFolder", "StereoAugment", "dvpn",
           "make_sample", "phantom_folder", "rectified_view"]

_IMAGE_SUFFIXES = (".png", ".jpg", ".jpeg")


def make_sample(left: NDArray[np.uint8], right: NDArray[np.uint8], K: NDArray[np.float64],
                baseline_mm: float, depth: NDArray[np.floating] | None,
                size: tuple[int, int], masks: tuple[NDArray | None, NDArray | None] = (None, None)
                ) -> dict[str, torch.Tensor]:
    """A training sample at ``size`` = (H, W) from a rectified RGB pair.

    Args:
        left: (H0, W0, 3) uint8 RGB.
        right: (H0, W0, 3) uint8 RGB.
        K: (3, 3) rectified left intrinsics at (H0, W0).
        baseline_mm: Baseline, mm.
        depth: Optional (H0, W0) left z (mm, 0 or NaN unknown).
        size: Output (H, W).
        masks: Optional (H0, W0) left and right tool masks (non-zero on instruments); the
            right one lets a flipped pair keep its mask.

    Raises:
        DataError: On images or masks of different sizes, or images without three channels.
    """
    for name, im in (("left", left), ("right", right)):
        if im.ndim != 3 or im.shape[2] != 3:
            raise DataError(f"the {name} image must be H x W x 3 RGB, got shape {im.shape}")
    if left.shape != right.shape:
        raise DataError(f"left {left.shape[:2]} and right {right.shape[:2]} images differ in size")
    h0, w0 = left.shape[:2]
    h, w = size
    sx, sy = w / w0, h / h0
    Ks = np.asarray(K, dtype=np.float64).copy()
    Ks[0] *= sx
    Ks[1] *= sy
    Ks[0, 2] = (K[0, 2] + 0.5) * sx - 0.5
    Ks[1, 2] = (K[1, 2] + 0.5) * sy - 0.5

    def image(im: NDArray[np.uint8]) -> torch.Tensor:
        r = cv2.resize(im, (w, h), interpolation=cv2.INTER_AREA) if (h, w) != (h0, w0) else im
        return torch.from_numpy(np.ascontiguousarray(r)).permute(2, 0, 1).float() / 255.0

    if depth is not None:
        d = np.nan_to_num(np.asarray(depth, dtype=np.float32), nan=0.0)
        if d.shape != (h0, w0):
            raise DataError(f"depth {d.shape} and image {(h0, w0)} differ in size")
        d = cv2.resize(d, (w, h), interpolation=cv2.INTER_NEAREST)
    def mask(m: NDArray | None, name: str) -> torch.Tensor:
        if m is None:
            return torch.zeros(1, h, w)
        if m.shape[:2] != (h0, w0):
            raise DataError(f"{name} mask {m.shape[:2]} and image {(h0, w0)} differ in size")
        r = cv2.resize((np.asarray(m) > 0).astype(np.uint8), (w, h),
                       interpolation=cv2.INTER_NEAREST)
        return torch.from_numpy(r).float()[None]

    sample = {"left": image(left), "right": image(right),
              "K": torch.from_numpy(Ks).float(),
              "baseline_mm": torch.tensor(float(baseline_mm)),
              "depth": torch.from_numpy(d)[None] if depth is not None else torch.zeros(1, h, w),
              "has_depth": torch.tensor(depth is not None),
              "mask": mask(masks[0], "left"), "has_mask": torch.tensor(masks[0] is not None)}
    if masks[1] is not None:
        sample["mask_right"] = mask(masks[1], "right")
    return sample


@dataclass(frozen=True)
class ColourJitter:
    """Colour augmentation applied identically to both views (Monodepth's ranges)."""

    gamma: tuple[float, float] = (0.8, 1.2)
    brightness: tuple[float, float] = (0.8, 1.2)
    colour: tuple[float, float] = (0.8, 1.2)


class StereoAugment:
    """Thesis augmentation: 50 % horizontal flips with the stereo pair swapped, colour jitter.

    A flipped pair is again a rectified pair (the flipped right image becomes the left one);
    its left ground truth is unknown, so ``has_depth`` becomes False, and so does ``has_mask``
    unless the sample carries the right view's mask.
    """

    def __init__(self, flip_probability: float = 0.5, jitter: ColourJitter | None = None,
                 jitter_probability: float = 0.5) -> None:
        self.flip_probability = flip_probability
        self.jitter = jitter or ColourJitter()
        self.jitter_probability = jitter_probability

    def __call__(self, sample: dict[str, torch.Tensor], rng: np.random.Generator
                 ) -> dict[str, torch.Tensor]:
        """The augmented sample (a new dict; the input is not modified)."""
        out = dict(sample)
        if rng.random() < self.flip_probability:
            w = out["left"].shape[-1]
            out["left"], out["right"] = out["right"].flip(-1), out["left"].flip(-1)
            K = out["K"].clone()
            K[0, 2] = (w - 1) - K[0, 2]
            out["K"] = K
            out["depth"] = torch.zeros_like(out["depth"])
            out["has_depth"] = torch.tensor(False)
            if "mask_right" in out:  # the new left view is the mirrored right one
                out["mask"], out["mask_right"] = (out["mask_right"].flip(-1),
                                                  out["mask"].flip(-1))
            else:
                out["mask"] = torch.zeros_like(out["mask"])
                out["has_mask"] = torch.tensor(False)
        if rng.random() < self.jitter_probability:
            j = self.jitter
            g = rng.uniform(*j.gamma)
            gain = rng.uniform(*j.brightness) * torch.tensor(rng.uniform(*j.colour, size=3),
                                                             dtype=torch.float32)
            for key in ("left", "right"):
                out[key] = (out[key] ** g * gain.view(3, 1, 1)).clamp(0.0, 1.0)
        return out


class _StereoDataset(Dataset):
    """Shared resizing and augmentation; subclasses implement :meth:`raw`."""

    def __init__(self, size: tuple[int, int], augment: StereoAugment | None, seed: int) -> None:
        if size[0] % 32 or size[1] % 32:
            raise ConfigError(f"training size {size[1]} x {size[0]} must be multiples of 32")
        self.size = size
        self.augment = augment
        self.seed = seed
        self.epoch = 0

    def raw(self, index: int) -> tuple[NDArray, NDArray, NDArray, float, NDArray | None]:
        """Rectified left, right, K, baseline and optional depth of one frame."""
        raise NotImplementedError

    def masks(self, index: int) -> tuple[NDArray | None, NDArray | None]:
        """Left and right tool masks of one frame (None where the dataset has none)."""
        return None, None

    def __getitem__(self, index: int) -> dict[str, torch.Tensor]:
        sample = make_sample(*self.raw(index), size=self.size, masks=self.masks(index))
        if self.augment is not None:
            rng = np.random.default_rng([self.seed, self.epoch, index])
            sample = self.augment(sample, rng)
        return sample


class PhantomStereo(_StereoDataset):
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
        from radioguide.sim import (
            LaparoscopeConfig,
            PoseRanges,
            Renderer,
            Scene,
            SceneConfig,
            random_poses,
        )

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


def rectified_view(rig: StereoRig) -> tuple[NDArray[np.float64], float, bool]:
    """Rectified K, baseline, and whether the rig needs remapping first."""
    rectified = (np.allclose(rig.R, np.eye(3), atol=1e-9) and rig.T[0] < 0 and abs(rig.T[1]) < 1e-9
                 and abs(rig.T[2]) < 1e-9 and not rig.left.has_distortion
                 and not rig.right.has_distortion and np.allclose(rig.left.K, rig.right.K))
    if rectified:
        return rig.left.K, rig.baseline_mm, False
    rect = rig.rectify()
    return rect.P1[:, :3], rect.baseline_mm, True


class RectifiedFolder(_StereoDataset):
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
                 if p.suffix.lower() in _IMAGE_SUFFIXES}
        rights = {p.stem: p for p in sorted(self.right_dir.iterdir())
                  if p.suffix.lower() in _IMAGE_SUFFIXES}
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
            first = _read_rgb(self.pairs[0][0])
            rig = load_stereo_calibration(calibration, image_size=(first.shape[1],
                                                                   first.shape[0]))
            self.K, self.baseline_mm, needs = rectified_view(rig)
            self.rectification = rig.rectify() if needs else None
        else:
            first = _read_rgb(self.pairs[0][0])
            f = float(focal_px) if focal_px is not None else float(first.shape[1])
            self.K = np.array([[f, 0, (first.shape[1] - 1) / 2], [0, f, (first.shape[0] - 1) / 2],
                               [0, 0, 1]])
            self.baseline_mm = float(baseline_mm)

    def __len__(self) -> int:
        return len(self.pairs)

    def raw(self, index: int) -> tuple[NDArray, NDArray, NDArray, float, NDArray | None]:
        """One pair from disk (rectified if the rig needs it)."""
        lp, rp = self.pairs[index]
        left, right = _read_rgb(lp), _read_rgb(rp)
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


def _read_rgb(path: Path) -> NDArray[np.uint8]:
    bgr = cv2.imread(str(path), cv2.IMREAD_COLOR)
    if bgr is None:
        raise DataError(f"cannot read image {path}")
    return cv2.cvtColor(bgr, cv2.COLOR_BGR2RGB)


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

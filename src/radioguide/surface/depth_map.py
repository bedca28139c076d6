"""A tissue surface as a depth map in the left camera, with its point cloud and accuracy.

Every surface source (stereo, structured light, SfM, a depth network) returns a
:class:`SurfaceEstimate`: z along the left optical axis per left-image pixel (mm, 0 where
unknown, ``docs/conventions.md``), a validity mask and the camera, so the sensing-area code
never needs to know where the surface came from.
"""

from __future__ import annotations

import json
import os
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np
from numpy.typing import NDArray

from radioguide.errors import DataError
from radioguide.geometry.camera import PinholeCamera
from radioguide.utils.atomic import atomic_path, write_text_atomic

__all__ = ["DepthAccuracy", "SurfaceEstimate", "depth_accuracy", "load_surface", "write_ply"]


@dataclass
class SurfaceEstimate:
    """Depth of the tissue in the left camera.

    Attributes:
        depth: (H, W) float32 z in mm, 0 where unknown.
        camera: The left camera (the depth's pixel grid and intrinsics).
        method: Where the surface came from (``stereo``, ``sl``, ``sfm``, ``learned``...).
        confidence: Optional (H, W) float32 in [0, 1] (e.g. structured-light modulation).
    """

    depth: NDArray[np.float32]
    camera: PinholeCamera
    method: str
    confidence: NDArray[np.float32] | None = None

    def __post_init__(self) -> None:
        depth = np.asarray(self.depth, dtype=np.float32)
        if depth.shape != (self.camera.height, self.camera.width):
            raise DataError(f"depth map is {depth.shape[1]} x {depth.shape[0]} px but the "
                            f"camera is {self.camera.width} x {self.camera.height}")
        depth = np.where(np.isfinite(depth) & (depth > 0), depth, 0.0).astype(np.float32)
        self.depth = depth

    @property
    def valid(self) -> NDArray[np.bool_]:
        """(H, W) pixels with a known depth."""
        return self.depth > 0

    @property
    def coverage(self) -> float:
        """Fraction of pixels with a known depth."""
        return float(self.valid.mean())

    def points(self, mask: NDArray[np.bool_] | None = None) -> NDArray[np.float64]:
        """Point cloud in the left camera frame.

        Args:
            mask: Optional (H, W) mask of the pixels to keep (and'ed with :attr:`valid`).

        Returns:
            (N, 3) points, mm, row-major pixel order.
        """
        keep = self.valid if mask is None else self.valid & mask
        v, u = np.nonzero(keep)
        return self.camera.backproject(np.column_stack([u, v]), self.depth[v, u])

    def preview(self, near_mm: float | None = None, far_mm: float | None = None
                ) -> NDArray[np.uint8]:
        """A colour-mapped view of the depth (turbo, near red; unknown black), (H, W, 3) RGB."""
        d = self.depth
        ok = self.valid
        if not ok.any():
            return np.zeros((*d.shape, 3), np.uint8)
        lo = float(np.percentile(d[ok], 1)) if near_mm is None else near_mm
        hi = float(np.percentile(d[ok], 99)) if far_mm is None else far_mm
        scaled = np.clip((hi - d) / max(hi - lo, 1e-6), 0, 1)
        rgb = cv2.applyColorMap((scaled * 255).astype(np.uint8), cv2.COLORMAP_TURBO)[..., ::-1]
        rgb = np.ascontiguousarray(rgb)
        rgb[~ok] = 0
        return rgb

    def save(self, folder: str | os.PathLike[str], image: NDArray[np.uint8] | None = None,
             cloud: tuple[NDArray[np.float64], NDArray[np.uint8] | None] | None = None) -> Path:
        """Write ``depth.npy``, ``cloud.ply``, ``preview.png`` and ``surface.json``.

        Args:
            folder: Output folder (created).
            image: Optional (H, W, 3) RGB left image to colour the point cloud.
            cloud: Optional ``(points, colours)`` written as the cloud instead of the depth
                map's (e.g. an SfM reconstruction, which reaches beyond the view).

        Returns:
            The folder.
        """
        out = Path(folder)
        out.mkdir(parents=True, exist_ok=True)
        with atomic_path(out / "depth.npy") as tmp:
            np.save(tmp, self.depth)
        if self.confidence is not None:
            with atomic_path(out / "confidence.npy") as tmp:
                np.save(tmp, self.confidence.astype(np.float32))
        if cloud is not None:
            write_ply(out / "cloud.ply", cloud[0], cloud[1])
        else:
            write_ply(out / "cloud.ply", self.points(),
                      None if image is None else image[self.valid])
        with atomic_path(out / "preview.png") as tmp:
            cv2.imwrite(str(tmp), self.preview()[..., ::-1])
        cam = self.camera
        meta = {"method": self.method, "width": cam.width, "height": cam.height,
                "K": cam.K.tolist(), "dist": cam.dist.tolist(), "coverage": self.coverage,
                "depth_units": "mm, z along the left optical axis, 0 = unknown"}
        write_text_atomic(out / "surface.json", json.dumps(meta, indent=2) + "\n")
        return out


def load_surface(folder: str | os.PathLike[str]) -> SurfaceEstimate:
    """Read a surface written by :meth:`SurfaceEstimate.save`.

    Raises:
        DataError: If the folder lacks ``depth.npy`` or ``surface.json``, or they disagree.
    """
    root = Path(folder)
    try:
        meta = json.loads((root / "surface.json").read_text())
        depth = np.load(root / "depth.npy", allow_pickle=False)
        cam = PinholeCamera(np.asarray(meta["K"], dtype=np.float64), int(meta["width"]),
                            int(meta["height"]), np.asarray(meta["dist"], dtype=np.float64))
    except (OSError, ValueError, KeyError, TypeError) as exc:
        raise DataError(f"{root} is not a surface folder (depth.npy + surface.json): {exc}"
                        ) from exc
    conf_path = root / "confidence.npy"
    conf = np.load(conf_path, allow_pickle=False) if conf_path.exists() else None
    return SurfaceEstimate(depth, cam, str(meta.get("method", "unknown")), conf)


def write_ply(path: str | os.PathLike[str], points: NDArray[np.float64],
              colours: NDArray[np.uint8] | None = None,
              scalars: dict[str, NDArray[np.float64]] | None = None) -> None:
    """Write a binary little-endian PLY point cloud (mm), optionally with RGB colours.

    ``scalars`` adds a float property per name, one value per point (e.g. a map's rate and
    coverage, which 3D Slicer and CloudCompare show as scalar fields).
    """
    pts = np.asarray(points, dtype=np.float32).reshape(-1, 3)
    fields = [("x", "<f4"), ("y", "<f4"), ("z", "<f4")]
    props = "property float x\nproperty float y\nproperty float z\n"
    if colours is not None:
        fields += [("red", "u1"), ("green", "u1"), ("blue", "u1")]
        props += "property uchar red\nproperty uchar green\nproperty uchar blue\n"
    for name in scalars or {}:
        fields.append((name, "<f4"))
        props += f"property float {name}\n"
    rec = np.empty(len(pts), dtype=fields)
    rec["x"], rec["y"], rec["z"] = pts[:, 0], pts[:, 1], pts[:, 2]
    if colours is not None:
        c = np.asarray(colours, dtype=np.uint8).reshape(-1, 3)
        rec["red"], rec["green"], rec["blue"] = c[:, 0], c[:, 1], c[:, 2]
    for name, values in (scalars or {}).items():
        rec[name] = np.asarray(values, dtype=np.float32).reshape(-1)
    header = (f"ply\nformat binary_little_endian 1.0\ncomment units mm, left camera frame\n"
              f"element vertex {len(pts)}\n{props}end_header\n").encode("ascii")
    with atomic_path(path) as tmp:
        tmp.write_bytes(header + rec.tobytes())


@dataclass(frozen=True)
class DepthAccuracy:
    """A surface's depth error against ground truth.

    Attributes:
        median_mm: Median absolute depth error over pixels both know.
        p90_mm: 90th percentile of the absolute error.
        coverage: Fraction of the truth's valid pixels the estimate covers.
        n_pixels: Pixels compared.
        bias_mm: Median signed error (estimate minus truth; negative: too near).
    """

    median_mm: float
    p90_mm: float
    coverage: float
    n_pixels: int
    bias_mm: float = float("nan")


def depth_accuracy(estimate: SurfaceEstimate, true_depth: NDArray, mask: NDArray | None = None
                   ) -> DepthAccuracy:
    """Compare a surface with a true depth map (same pixel grid).

    Args:
        estimate: The surface.
        true_depth: (H, W) true z in mm (0 where nothing).
        mask: Optional (H, W) pixels to evaluate (e.g. tissue only).

    Returns:
        The accuracy (NaN errors when no pixel is shared).
    """
    truth = np.asarray(true_depth, dtype=np.float64)
    region = truth > 0 if mask is None else (truth > 0) & mask
    both = region & estimate.valid
    n_truth = int(region.sum())
    if not both.any():
        return DepthAccuracy(float("nan"), float("nan"), 0.0, 0)
    signed = estimate.depth[both] - truth[both]
    err = np.abs(signed)
    return DepthAccuracy(float(np.median(err)), float(np.percentile(err, 90)),
                         float(both.sum() / max(n_truth, 1)), int(both.sum()),
                         float(np.median(signed)))

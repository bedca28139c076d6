"""The Jerry / Coffbee sensing-area datasets for the networks (thesis ch. 7).

The folder layout and its checks are :mod:`radioguide.sensing.jerry_folder`'s.
"""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np
import torch
from numpy.typing import NDArray
from torch.utils.data import Dataset

from radioguide.errors import ConfigError
from radioguide.sensing.jerry_folder import (
    JerryFolder,
    fit_geometry,
    fit_image,
    pixels_to_normalised,
)
from radioguide.utils.frames import read_rgb

if TYPE_CHECKING:
    from radioguide.learn.config import DataConfig

__all__ = ["JerryDataset", "jerry_dataset"]


class JerryDataset(Dataset):
    """Labelled frames of a Jerry / Coffbee folder.

    Args:
        root: The dataset folder.
        split: ``train``, ``val`` or ``test`` (its split file), or ``all`` (CenterPt.txt).
        size: (H, W) network input size.
        stereo: Stack camera1's image (6 channels).
        fit: ``resize`` (stretch to ``size``) or ``pad`` (keep the aspect, pad the border);
            never a crop, which could cut the probe out.
        n_points: Axis points per frame.
        ids: Optional subset of frame ids (e.g. from :func:`grouped_split`).

    Samples: ``image`` (C, H, W) in [0, 1]; ``points`` (n, 2) and ``target`` (2,) as (x, y)
    normalised to [0, 1] of the network input; ``target_px`` (2,) in the original image;
    ``scale`` (2,) and ``offset`` (2,) for :func:`normalised_to_pixels`.
    """

    def __init__(self, root: str | Path, split: str = "train", size: tuple[int, int] = (224, 224),
                 stereo: bool = False, fit: str = "resize", n_points: int = 50,
                 ids: list[str] | None = None) -> None:
        if fit not in ("resize", "pad"):
            raise ConfigError(f"fit must be 'resize' or 'pad', got {fit!r}")
        folder = JerryFolder(root, split, stereo, n_points, ids)
        self.root, self.frames, self.problems = folder.root, folder.frames, folder.problems
        self.size, self.stereo, self.fit, self.n_points = size, stereo, fit, n_points

    def __len__(self) -> int:
        return len(self.frames)

    def __getitem__(self, index: int) -> dict[str, torch.Tensor]:
        f = self.frames[index]
        h0, w0 = f.size
        scale, offset = fit_geometry((h0, w0), self.size, self.fit)
        imgs = [fit_image(read_rgb(p), self.size, self.fit)[0]
                for p in (f.image, f.partner) if p is not None]

        def norm(px: NDArray) -> torch.Tensor:
            return torch.tensor(pixels_to_normalised(px, scale, offset, self.size),
                                dtype=torch.float32)

        return {"image": torch.from_numpy(np.concatenate(imgs)),
                "points": norm(f.axis_px), "target": norm(np.array(f.target_px)),
                "target_px": torch.tensor(f.target_px, dtype=torch.float64),
                "scale": torch.tensor(scale), "offset": torch.tensor(offset)}


def jerry_dataset(data: DataConfig, size: tuple[int, int], augment: object, seed: int
                  ) -> JerryDataset:
    """The ``jerry`` data kind (see :data:`radioguide.learn.registry.DATA_KINDS`).

    Jerry / Coffbee labels are pixel positions: the stereo augmentation does not apply.
    """
    return JerryDataset(Path(data.path or ""), data.split, size, stereo=data.stereo, fit=data.fit)

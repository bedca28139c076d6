"""Training configuration of any registered method (YAML), with the thesis's defaults.

Thesis defaults (used where the YAML is silent; each method's row in
:data:`radioguide.learn.registry.METHODS` holds them):

=========  =========  =====  ======  =============  ===========  ==========
method     size       batch  epochs  learning rate  drop at      drop to
=========  =========  =====  ======  =============  ===========  ==========
sadepth    192 x 384  16     20      1e-4           epoch 15     x 0.1
m3depth    256 x 320  18     50      1e-5           epoch 30     x 0.5
sdsnet     192 x 384  16     20      1e-4           epoch 15     x 0.1
unet       192 x 384  16     20      1e-4           epoch 15     x 0.1
sensing    896 x 896  12     700     1e-5           epoch 300    x 0.5
=========  =========  =====  ======  =============  ===========  ==========

(``unet`` takes SDSNet's schedule; ``sensing`` is thesis ch. 7, whose later quartering of the
learning rate is not modelled.)

Example::

    method: m3depth
    model: {encoder: resnet18, use_3d_loss: true, use_blind_mask: true}
    data: {kind: scared, path: /data/SCARED, split_file: splits/endovis/train_files.txt}
    height: 256
    width: 320
    out: runs/m3depth
"""

from __future__ import annotations

import re
from dataclasses import asdict, dataclass, field, fields
from pathlib import Path
from typing import Any

from radioguide.errors import ConfigError
from radioguide.learn.data import StereoAugment
from radioguide.learn.registry import (
    DATA_KINDS,
    MASK_TEACHER,
    METHODS,
    data_builder,
    load_attribute,
)
from radioguide.utils.checks import check_fields, yaml_numbers
from radioguide.utils.yamlio import read_yaml_mapping

__all__ = ["DataConfig", "TrainConfig", "build_dataset", "load_train_config"]

@dataclass(frozen=True)
class DataConfig:
    """Where the stereo pairs come from.

    Attributes:
        kind: ``phantom`` (rendered in memory), ``phantom_folder`` (``radioguide sim dataset``
            output), ``folder`` (rectified stereo folders), ``dvpn``, ``scared``,
            ``endovis`` (binary tool masks), ``jerry`` (Jerry / Coffbee sensing-area data) or
            ``jerry_spot`` (the same as spot masks, for the U-Net baseline of Table 7.1).
        path: Dataset root (not for ``phantom``).
        split: dVPN split folder (``train`` / ``test``); ``jerry``: split file (``train``,
            ``val``, ``test``, or ``all``).
        split_file: SCARED split file (AF-SfMLearner format).
        keyframes_only: SCARED: keyframe images and their depth only.
        left_dir: ``folder``: left images, relative to ``path``.
        right_dir: ``folder``: right images.
        depth_dir: ``folder``: optional left depth ``.npy``.
        calibration: ``folder`` / ``dvpn``: optional rig YAML.
        focal_px: Without a calibration: focal length, px.
        baseline_mm: Without a calibration: baseline, mm.
        frames: ``phantom``: number of pairs.
        seed: ``phantom``: scene seed (use another seed for held-out data).
        augment: Flip-with-swap and colour jitter (training only).
        teacher: A segmentation checkpoint whose masks replace the data's (semi-ground truth,
            thesis ch. 6; training only).
        require_right: ``endovis``: fail on frames without a right image.
        mask_dir: ``folder``: optional left tool masks ``NAME.png``; ``phantom_folder``: the
            mask folder of each view (``tool_mask``, or ``probe_mask`` for a probe segmenter).
        stereo: ``jerry``: stack camera1's image (must match the model's ``stereo``).
        fit: ``jerry``: ``resize`` or ``pad`` to the network size (never a crop).
        spot_radius_px: ``jerry_spot``: radius of the target disc, network-input px.
    """

    kind: str = "phantom"
    path: str | None = None
    split: str = "train"
    split_file: str | None = None
    keyframes_only: bool = False
    left_dir: str = "left"
    right_dir: str = "right"
    depth_dir: str | None = None
    calibration: str | None = None
    focal_px: float | None = None
    baseline_mm: float = 1.0
    frames: int = 64
    seed: int = 0
    augment: bool = True
    teacher: str | None = None
    require_right: bool = True
    mask_dir: str | None = None
    stereo: bool = False
    fit: str = "resize"
    spot_radius_px: float = 4.0

    def __post_init__(self) -> None:
        check_fields(self, "data.")
        if self.kind not in DATA_KINDS:
            raise ConfigError(f"unknown data kind {self.kind!r}; choose from {list(DATA_KINDS)}")
        if self.kind != "phantom" and not self.path:
            raise ConfigError(f"data kind {self.kind!r} needs a 'path'")
        if self.frames < 1:
            raise ConfigError(f"data.frames must be at least 1, got {self.frames}")
        if self.baseline_mm <= 0 or (self.focal_px is not None and self.focal_px <= 0):
            raise ConfigError("data.baseline_mm and data.focal_px must be positive")
        if self.spot_radius_px <= 0:
            raise ConfigError(f"data.spot_radius_px must be positive, got {self.spot_radius_px}")


@dataclass(frozen=True)
class TrainConfig:
    """A training run (see the module docstring for the defaults per method)."""

    method: str = "m3depth"
    model: dict[str, Any] = field(default_factory=dict)
    data: DataConfig = field(default_factory=DataConfig)
    height: int = 256
    width: int = 320
    batch_size: int = 18
    epochs: int = 50
    max_steps: int | None = None
    max_seconds: float | None = None
    lr: float = 1e-5
    lr_drop_epoch: int = 30
    lr_drop_factor: float = 0.5
    seed: int = 0
    num_workers: int = 0
    amp: bool = True
    checkpoint_every: int = 500
    log_every: int = 10
    out: str = "runs/depth"
    device: str = "auto"

    def __post_init__(self) -> None:
        check_fields(self)
        if self.method not in METHODS:
            raise ConfigError(f"unknown method {self.method!r}; choose from {sorted(METHODS)}")
        if self.height % 32 or self.width % 32 or self.height <= 0 or self.width <= 0:
            raise ConfigError(f"size {self.width} x {self.height} must be positive multiples "
                              f"of 32")
        for name in ("batch_size", "epochs", "checkpoint_every", "log_every"):
            if getattr(self, name) < 1:
                raise ConfigError(f"{name} must be at least 1, got {getattr(self, name)}")
        if self.lr <= 0:
            raise ConfigError(f"lr must be positive, got {self.lr}")
        if self.max_steps is not None and self.max_steps < 1:
            raise ConfigError(f"max_steps must be at least 1, got {self.max_steps}")
        if self.max_seconds is not None and self.max_seconds <= 0:
            raise ConfigError(f"max_seconds must be positive, got {self.max_seconds}")
        if self.lr_drop_epoch < 0 or not 0 < self.lr_drop_factor <= 1:
            raise ConfigError("lr_drop_epoch must not be negative and lr_drop_factor must be in "
                              "(0, 1]")
        if self.num_workers < 0:
            raise ConfigError(f"num_workers must not be negative, got {self.num_workers}")
        if not re.fullmatch(r"auto|cpu|cuda(:\d+)?", self.device):
            raise ConfigError(f"device must be auto, cpu, cuda or cuda:N, got {self.device!r}")

    def to_dict(self) -> dict[str, Any]:
        """Plain values (for the checkpoint and the run folder)."""
        return asdict(self)

    @classmethod
    def from_dict(cls, raw: dict[str, Any]) -> TrainConfig:
        """Build from a parsed YAML mapping, the method's thesis defaults filling the gaps.

        Raises:
            ConfigError: On unknown keys or bad values.
        """
        if not isinstance(raw, dict):
            raise ConfigError("the training config must be a YAML mapping")
        known = {f.name for f in fields(cls)}
        unknown = sorted(set(raw) - known)
        if unknown:
            raise ConfigError(f"unknown training config key(s): {', '.join(unknown)}")
        method = raw.get("method", "m3depth")
        schedule = METHODS[method].schedule if method in METHODS else {}
        values = {**schedule, **yaml_numbers(raw, cls)}
        data = values.get("data", {})
        if not isinstance(data, dict | DataConfig):
            raise ConfigError(f"data must be a mapping, got {data!r:.40}")
        if isinstance(data, dict):
            data_known = {f.name for f in fields(DataConfig)}
            bad = sorted(set(data) - data_known)
            if bad:
                raise ConfigError(f"unknown data config key(s): {', '.join(bad)}")
            values["data"] = DataConfig(**yaml_numbers(data, DataConfig))
        try:
            return cls(**values)
        except TypeError as exc:
            raise ConfigError(f"bad training config: {exc}") from exc


def load_train_config(path: str | Path, **overrides: Any) -> TrainConfig:
    """Read a YAML training config; ``overrides`` (non-None) replace top-level keys.

    Raises:
        ConfigError: On a missing or malformed file.
    """
    raw = read_yaml_mapping(path, "training config")
    raw.update({k: v for k, v in overrides.items() if v is not None})
    try:
        return TrainConfig.from_dict(raw)
    except ConfigError as exc:
        raise ConfigError(f"{path}: {exc}") from None


def build_dataset(data: DataConfig, size: tuple[int, int], train: bool = True, seed: int = 0
                  ) -> Any:
    """The torch dataset a :class:`DataConfig` describes, at ``size`` = (H, W).

    Its builder is the data kind's row of :data:`~radioguide.learn.registry.DATA_KINDS`. With a
    ``teacher`` and ``train``, the masks are the teacher's (semi-ground truth).
    """
    augment = StereoAugment() if (train and data.augment) else None
    dataset = data_builder(data.kind)(data, size, augment, seed)
    if train and data.teacher:
        return load_attribute(MASK_TEACHER)(dataset, data.teacher)
    return dataset

"""The one table of trainable methods and data kinds.

This is the only module that knows every network: the trainer, the checkpoints and the CLI look
methods and datasets up here, by name. Rows name their classes by ``module:attribute`` path and
are imported on first use, so ``learn`` depends on no method package and a method package on no
other. Adding a network is one module and one row of :data:`METHODS`; adding a dataset is one
builder and one row of :data:`DATA_KINDS`.

A data-kind builder is called as ``builder(data, size, augment, seed)`` with the
:class:`~radioguide.learn.config.DataConfig`, the (H, W) training size, the augmentation (None
when off) and the run's seed, and returns a torch dataset of ``StereoBatch`` (or the method's own
batch) samples.
"""

from __future__ import annotations

import importlib
from dataclasses import dataclass, field
from typing import Any

from radioguide.errors import ConfigError

__all__ = ["DATA_KINDS", "LOG_COLUMNS", "MASK_TEACHER", "METHODS", "MethodSpec", "build_method",
           "data_builder", "load_attribute", "method_spec"]


@dataclass(frozen=True)
class MethodSpec:
    """One trainable method.

    Attributes:
        model: ``module:Class`` of the ``nn.Module``, built as ``Class(config)``.
        config: ``module:Class`` of its config dataclass.
        serves: What a checkpoint of it can be loaded for: ``depth``, ``segmentation``,
            ``sensing`` (see :data:`radioguide.learn.checkpoint.KINDS`).
        schedule: The thesis's training defaults (size, batch, epochs, learning rate, drop).
        log_columns: The loss parts it logs (``log.csv`` columns).
        sized_by_data: The network's input size and views are the run's (``height``,
            ``width`` and ``data.stereo`` are passed as model options).
    """

    model: str
    config: str
    serves: frozenset[str]
    schedule: dict[str, Any] = field(default_factory=dict)
    log_columns: tuple[str, ...] = ()
    sized_by_data: bool = False


def _schedule(height: int, width: int, batch: int, epochs: int, lr: float, drop_epoch: int,
              drop_factor: float) -> dict[str, Any]:
    return {"height": height, "width": width, "batch_size": batch, "epochs": epochs, "lr": lr,
            "lr_drop_epoch": drop_epoch, "lr_drop_factor": drop_factor}


# SADepth's (thesis ch. 4), which SDSNet and its U-Net teacher take (thesis ch. 6)
_SADEPTH_SCHEDULE = _schedule(192, 384, 16, 20, 1e-4, 15, 0.1)

METHODS: dict[str, MethodSpec] = {
    "m3depth": MethodSpec("radioguide.depth.methods:M3Depth",
                          "radioguide.depth.methods:M3DepthConfig", frozenset({"depth"}),
                          _schedule(256, 320, 18, 50, 1e-5, 30, 0.5),
                          ("total", "appearance", "smoothness", "lr_loss", "geometric")),
    "sadepth": MethodSpec("radioguide.depth.methods:SADepth",
                          "radioguide.depth.methods:SADepthConfig", frozenset({"depth"}),
                          _SADEPTH_SCHEDULE,
                          ("total", "appearance", "smoothness", "adversarial", "discriminator")),
    "sdsnet": MethodSpec("radioguide.segmentation.sdsnet:SDSNet",
                         "radioguide.segmentation.sdsnet:SDSNetConfig",
                         frozenset({"depth", "segmentation"}), _SADEPTH_SCHEDULE,
                         ("total", "appearance", "smoothness", "depth", "segmentation")),
    "unet": MethodSpec("radioguide.segmentation.unet:UNet",
                       "radioguide.segmentation.unet:UNetConfig",
                       frozenset({"segmentation", "sensing"}), _SADEPTH_SCHEDULE,
                       ("total", "segmentation")),
    # thesis ch. 7; its later quartering of the learning rate is not modelled
    "sensing": MethodSpec("radioguide.sensing.learned:SensingAreaNet",
                          "radioguide.sensing.learned:SensingNetConfig", frozenset({"sensing"}),
                          _schedule(896, 896, 12, 700, 1e-5, 300, 0.5), ("total", "mse"),
                          sized_by_data=True),
}

#: Every loss column of ``log.csv``, in the order of the methods' rows.
LOG_COLUMNS: tuple[str, ...] = tuple(dict.fromkeys(
    c for spec in METHODS.values() for c in spec.log_columns))

DATA_KINDS: dict[str, str] = {
    "phantom": "radioguide.phantom.stereo_data:phantom_dataset",
    "phantom_folder": "radioguide.depth.data:phantom_folder_dataset",
    "folder": "radioguide.depth.data:folder_dataset",
    "dvpn": "radioguide.depth.data:dvpn_dataset",
    "scared": "radioguide.depth.scared:scared_dataset",
    "endovis": "radioguide.segmentation.endovis:endovis_dataset",
    "jerry": "radioguide.sensing.jerry:jerry_dataset",
    "jerry_spot": "radioguide.sensing.spot:jerry_spot_dataset",
}

#: Wraps a training dataset so that a segmentation checkpoint's masks replace its own
#: (``data.teacher``: semi-ground truth, thesis ch. 6), as ``Class(dataset, checkpoint)``.
MASK_TEACHER = "radioguide.segmentation.teacher:SemiGroundTruth"


def load_attribute(path: str) -> Any:
    """The object a ``module:attribute`` path names (the module imported on first use)."""
    module, name = path.split(":")
    return getattr(importlib.import_module(module), name)


def method_spec(name: str) -> MethodSpec:
    """The row of a method.

    Raises:
        ConfigError: On an unknown method.
    """
    if name not in METHODS:
        raise ConfigError(f"unknown method {name!r}; choose from {sorted(METHODS)}")
    return METHODS[name]


def build_method(name: str, **options: object) -> Any:
    """A trainable method (a key of :data:`METHODS`) from its config fields.

    Raises:
        ConfigError: On an unknown method or option.
    """
    spec = method_spec(name)
    try:
        config = load_attribute(spec.config)(**options)
    except TypeError as exc:
        raise ConfigError(f"bad option for {name}: {exc}") from exc
    return load_attribute(spec.model)(config)


def data_builder(kind: str) -> Any:
    """The dataset builder of a data kind (a key of :data:`DATA_KINDS`).

    Raises:
        ConfigError: On an unknown kind.
    """
    if kind not in DATA_KINDS:
        raise ConfigError(f"unknown data kind {kind!r}; choose from {list(DATA_KINDS)}")
    return load_attribute(DATA_KINDS[kind])

"""What every learned method shares: batches, losses, networks, data, training, deployment.

- :mod:`~radioguide.learn.registry`: the one table of methods and data kinds.
- :mod:`~radioguide.learn.method`: the method interface (``LossTerms``, the depth bases).
- :mod:`~radioguide.learn.batch`, :mod:`~radioguide.learn.data`: batches, dataset base,
  augmentation.
- :mod:`~radioguide.learn.networks`, :mod:`~radioguide.learn.photometric`,
  :mod:`~radioguide.learn.convert`: backbones and decoders, image losses, depth conversions.
- :mod:`~radioguide.learn.config`, :mod:`~radioguide.learn.trainer`,
  :mod:`~radioguide.learn.checkpoint`: the YAML run, the training loop, checkpoints.
- :mod:`~radioguide.learn.evaluate`, :mod:`~radioguide.learn.metrics`: depth evaluation.
- :mod:`~radioguide.learn.export`: ONNX export and ONNX Runtime sessions.

Needs the ``learn`` extra (``pip install 'radioguide[learn]'``). The method packages
(:mod:`radioguide.depth`, :mod:`radioguide.segmentation`, the learned parts of
:mod:`radioguide.sensing`) build on this one and never on each other.
"""

from radioguide.learn.batch import StereoBatch, collate_stereo
from radioguide.learn.checkpoint import load_checkpoint, load_model, save_checkpoint
from radioguide.learn.config import DataConfig, TrainConfig, build_dataset, load_train_config
from radioguide.learn.convert import depth_to_disparity, disparity_to_depth, sigmoid_to_depth
from radioguide.learn.data import ColourJitter, StereoAugment, StereoDataset, make_sample
from radioguide.learn.evaluate import (
    EvalProtocol,
    EvalResult,
    evaluate,
    evaluate_sgbm,
    format_table,
)
from radioguide.learn.export import BACKENDS, export_module, onnx_session
from radioguide.learn.method import BoundedDepth, LossTerms, SelfSupervisedDepth
from radioguide.learn.metrics import DepthMetrics, depth_metrics
from radioguide.learn.networks import DepthNet, DisparityDecoder, ResNetEncoder
from radioguide.learn.photometric import (
    appearance_loss,
    lr_consistency_loss,
    smoothness_loss,
    ssim,
    warp_horizontal,
)
from radioguide.learn.registry import DATA_KINDS, METHODS, MethodSpec, build_method
from radioguide.learn.trainer import TrainResult, train

__all__ = [
    "BACKENDS",
    "DATA_KINDS",
    "METHODS",
    "BoundedDepth",
    "ColourJitter",
    "DataConfig",
    "DepthMetrics",
    "DepthNet",
    "DisparityDecoder",
    "EvalProtocol",
    "EvalResult",
    "LossTerms",
    "MethodSpec",
    "ResNetEncoder",
    "SelfSupervisedDepth",
    "StereoAugment",
    "StereoBatch",
    "StereoDataset",
    "TrainConfig",
    "TrainResult",
    "appearance_loss",
    "build_dataset",
    "build_method",
    "collate_stereo",
    "depth_metrics",
    "depth_to_disparity",
    "disparity_to_depth",
    "evaluate",
    "evaluate_sgbm",
    "export_module",
    "format_table",
    "load_checkpoint",
    "load_model",
    "load_train_config",
    "lr_consistency_loss",
    "make_sample",
    "onnx_session",
    "save_checkpoint",
    "sigmoid_to_depth",
    "smoothness_loss",
    "ssim",
    "train",
    "warp_horizontal",
]

"""Self-supervised laparoscopic depth (thesis ch. 4-5): SADepth, M3Depth, training, deployment.

Networks (:mod:`~radioguide.depth.networks`), losses (:mod:`~radioguide.depth.photometric`,
:mod:`~radioguide.depth.geometric`), the two methods (:mod:`~radioguide.depth.methods`),
datasets (:mod:`~radioguide.depth.data`, :mod:`~radioguide.depth.scared`), training
(:mod:`~radioguide.depth.training`), evaluation (:mod:`~radioguide.depth.evaluate`) and
deployment (:mod:`~radioguide.depth.inference`). See ``docs/depth.md``.
"""

from radioguide.depth.batch import StereoBatch, collate_stereo
from radioguide.depth.checkpoint import load_checkpoint, load_model, save_checkpoint
from radioguide.depth.config import DataConfig, TrainConfig, build_dataset, load_train_config
from radioguide.depth.convert import depth_to_disparity, disparity_to_depth, sigmoid_to_depth
from radioguide.depth.data import (
    PhantomStereo,
    RectifiedFolder,
    StereoAugment,
    dvpn,
    phantom_folder,
)
from radioguide.depth.evaluate import (
    EvalProtocol,
    EvalResult,
    evaluate,
    evaluate_sgbm,
    format_table,
)
from radioguide.depth.geometric import backproject, blind_mask, icp_loss, rigid_fit
from radioguide.depth.inference import DepthInference, NetworkDepth, export_onnx
from radioguide.depth.methods import (
    Discriminator,
    LossTerms,
    M3Depth,
    M3DepthConfig,
    SADepth,
    SADepthConfig,
    SelfSupervisedDepth,
    build_method,
)
from radioguide.depth.metrics import DepthMetrics, depth_metrics
from radioguide.depth.networks import DepthNet, DisparityDecoder, ResNetEncoder
from radioguide.depth.photometric import (
    appearance_loss,
    lr_consistency_loss,
    smoothness_loss,
    ssim,
    warp_horizontal,
)
from radioguide.depth.scared import ScaredStereo, read_split_file
from radioguide.depth.training import TrainResult, train

__all__ = [
    "DataConfig",
    "DepthInference",
    "DepthMetrics",
    "DepthNet",
    "Discriminator",
    "DisparityDecoder",
    "EvalProtocol",
    "EvalResult",
    "LossTerms",
    "M3Depth",
    "M3DepthConfig",
    "NetworkDepth",
    "PhantomStereo",
    "RectifiedFolder",
    "ResNetEncoder",
    "SADepth",
    "SADepthConfig",
    "ScaredStereo",
    "SelfSupervisedDepth",
    "StereoAugment",
    "StereoBatch",
    "TrainConfig",
    "TrainResult",
    "appearance_loss",
    "backproject",
    "blind_mask",
    "build_dataset",
    "build_method",
    "collate_stereo",
    "depth_metrics",
    "depth_to_disparity",
    "disparity_to_depth",
    "dvpn",
    "evaluate",
    "evaluate_sgbm",
    "export_onnx",
    "format_table",
    "icp_loss",
    "load_checkpoint",
    "load_model",
    "load_train_config",
    "lr_consistency_loss",
    "phantom_folder",
    "read_split_file",
    "rigid_fit",
    "save_checkpoint",
    "sigmoid_to_depth",
    "smoothness_loss",
    "ssim",
    "train",
    "warp_horizontal",
]

"""Self-supervised laparoscopic depth (thesis ch. 4-5): SADepth, M3Depth, their data, deployment.

The two methods (:mod:`~radioguide.depth.methods`) and M3Depth's 3D loss
(:mod:`~radioguide.depth.geometric`), datasets on disk (:mod:`~radioguide.depth.data`,
:mod:`~radioguide.depth.scared`) and deployment (:mod:`~radioguide.depth.inference`). The
networks, photometric losses, trainer, checkpoints and evaluation are shared with the other
learned methods in :mod:`radioguide.learn`. See ``docs/depth.md``.
"""

from radioguide.depth.data import RectifiedFolder, dvpn, phantom_folder
from radioguide.depth.geometric import backproject, blind_mask, icp_loss, rigid_fit
from radioguide.depth.inference import DepthInference, NetworkDepth, export_onnx
from radioguide.depth.methods import Discriminator, M3Depth, M3DepthConfig, SADepth, SADepthConfig
from radioguide.depth.scared import ScaredStereo, read_split_file

__all__ = [
    "DepthInference",
    "Discriminator",
    "M3Depth",
    "M3DepthConfig",
    "NetworkDepth",
    "RectifiedFolder",
    "SADepth",
    "SADepthConfig",
    "ScaredStereo",
    "backproject",
    "blind_mask",
    "dvpn",
    "export_onnx",
    "icp_loss",
    "phantom_folder",
    "read_split_file",
    "rigid_fit",
]

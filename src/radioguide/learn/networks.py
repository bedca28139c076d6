"""Encoder-decoder depth networks shared by SADepth, M3Depth and SDSNet (thesis ch. 4-6).

- :class:`ResNetEncoder`: a torchvision ResNet18/50 (K. He et al., CVPR 2016) built with
  ``weights=None`` (never downloaded), with any number of input channels (6 for a stacked
  stereo pair) and an optional local weights file.
- :class:`DisparityDecoder`: five up-convolution blocks (conv 3x3 + ELU, x2 nearest
  up-sampling, concatenation with the encoder's skip feature, conv 3x3 + ELU) with a sigmoid
  2-channel (left, right) disparity at four scales, after C. Godard et al., CVPR 2017 / ICCV 2019.
- :class:`DepthNet`: both together; ``forward`` returns a plain list of tensors (finest first)
  so that the model traces and exports.
"""

from __future__ import annotations

from pathlib import Path

import torch
import torchvision
from torch import nn
from torch.nn import functional

from radioguide.errors import ConfigError, DataError

__all__ = ["DepthNet", "DisparityDecoder", "ResNetEncoder", "load_state_dict_file",
           "safe_torch_load"]

_ENCODERS = {"resnet18": torchvision.models.resnet18, "resnet50": torchvision.models.resnet50}
_IMAGE_MEAN, _IMAGE_STD = 0.45, 0.225


def safe_torch_load(path: str | Path, what: str) -> object:
    """``torch.load(weights_only=True)`` on the CPU, with one-line errors.

    Args:
        path: The file.
        what: What the file is, for the message (``checkpoint``, ``weights file``).

    Raises:
        DataError: If the file is missing or cannot be read safely (corrupt or foreign).
    """
    p = Path(path)
    if not p.is_file():
        raise DataError(f"{what} not found: {p}")
    if p.suffix.lower() == ".onnx":
        raise DataError(f"{p}: an ONNX export, not a {what}: give the .pt checkpoint it was "
                        f"exported from (--backend onnx runs it with ONNX Runtime)")
    try:
        return torch.load(p, map_location="cpu", weights_only=True)
    except Exception as exc:  # torch raises many kinds on a corrupt or foreign file
        first = str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__
        if "weights only" in first.lower() or "weights_only" in first:
            # torch's message goes on to advise weights_only=False, which would run the file's
            # code: never pass that on
            first = "it holds pickled objects beyond tensors and numbers, which are never loaded"
        raise DataError(f"cannot read {what} {p}: {first}") from None


def load_state_dict_file(path: str | Path) -> dict[str, torch.Tensor]:
    """Read a state dict with ``torch.load(weights_only=True)``.

    Accepts a bare state dict or a radioguide checkpoint (its ``model`` entry).

    Raises:
        DataError: If the file is missing, corrupt or holds no tensors.
    """
    p = Path(path)
    obj = safe_torch_load(p, "weights file")
    if isinstance(obj, dict) and isinstance(obj.get("model"), dict):
        obj = obj["model"]
    if not isinstance(obj, dict) or not all(isinstance(v, torch.Tensor) for v in obj.values()):
        raise DataError(f"{p} does not hold a state dict of tensors")
    return obj


class ResNetEncoder(nn.Module):
    """ResNet feature pyramid.

    Args:
        name: ``resnet18`` or ``resnet50``.
        in_channels: Input channels (3 for one RGB image, 6 for a stacked stereo pair).
        weights_path: Optional local torchvision-format weights for the 3-channel ResNet; with
            more input channels the first convolution's weights are tiled and scaled, as in
            Monodepth2's multi-image encoder.

    Input is (B, C, H, W) in [0, 1]; :meth:`forward` returns five feature maps at strides
    2, 4, 8, 16, 32 with :attr:`channels` channels.
    """

    def __init__(self, name: str = "resnet18", in_channels: int = 3,
                 weights_path: str | Path | None = None) -> None:
        super().__init__()
        if name not in _ENCODERS:
            raise ConfigError(f"unknown encoder {name!r}; choose from {sorted(_ENCODERS)}")
        if in_channels < 1:
            raise ConfigError(f"in_channels must be positive, got {in_channels}")
        net = _ENCODERS[name](weights=None)
        if weights_path is not None:
            state = load_state_dict_file(weights_path)
            state = {k: v for k, v in state.items() if not k.startswith("fc.")}
            missing, _ = net.load_state_dict(state, strict=False)
            if [k for k in missing if not k.startswith("fc.")]:
                raise DataError(f"{weights_path} is not a {name} state dict "
                                f"(missing e.g. {missing[0]})")
        if in_channels != 3:
            old = net.conv1.weight.data
            net.conv1 = nn.Conv2d(in_channels, 64, 7, 2, 3, bias=False)
            if weights_path is not None:
                reps = -(-in_channels // 3)
                net.conv1.weight.data = (old.repeat(1, reps, 1, 1)[:, :in_channels]
                                         * 3.0 / in_channels)
        self.in_channels = in_channels
        self.stem = nn.Sequential(net.conv1, net.bn1, net.relu)
        self.pool = net.maxpool
        self.layers = nn.ModuleList([net.layer1, net.layer2, net.layer3, net.layer4])
        expansion = 4 if name == "resnet50" else 1
        self.channels = [64] + [c * expansion for c in (64, 128, 256, 512)]

    def forward(self, x: torch.Tensor) -> list[torch.Tensor]:
        """Five feature maps, finest first."""
        feats = [self.stem((x - _IMAGE_MEAN) / _IMAGE_STD)]
        y = self.pool(feats[0])
        for layer in self.layers:
            y = layer(y)
            feats.append(y)
        return feats


def _conv_elu(cin: int, cout: int) -> nn.Sequential:
    return nn.Sequential(nn.ReflectionPad2d(1), nn.Conv2d(cin, cout, 3), nn.ELU(inplace=True))


class DisparityDecoder(nn.Module):
    """Five up-convolution blocks with skip connections and sigmoid outputs at four scales.

    Args:
        encoder_channels: Channels of the encoder's five feature maps (finest first).
        out_channels: Channels of each output (2: left and right disparity).
        extra_head: Add a ReLU and a narrower convolution before each sigmoid (M3Depth's
            regression head, thesis ch. 5).
        decoder_channels: Channels of the five blocks (finest first).
    """

    def __init__(self, encoder_channels: list[int], out_channels: int = 2,
                 extra_head: bool = False,
                 decoder_channels: tuple[int, ...] = (16, 32, 64, 128, 256)) -> None:
        super().__init__()
        self.upconv_in = nn.ModuleList()
        self.upconv_out = nn.ModuleList()
        cin = encoder_channels[-1]
        for i in range(4, -1, -1):
            self.upconv_in.append(_conv_elu(cin, decoder_channels[i]))
            skip = encoder_channels[i - 1] if i > 0 else 0
            self.upconv_out.append(_conv_elu(decoder_channels[i] + skip, decoder_channels[i]))
            cin = decoder_channels[i]
        self.heads = nn.ModuleList()
        for s in range(4):
            c = decoder_channels[s]
            layers: list[nn.Module] = []
            if extra_head:
                layers += [nn.ReLU(), nn.Conv2d(c, max(c // 2, 8), 1)]
                c = max(c // 2, 8)
            layers += [nn.ReflectionPad2d(1), nn.Conv2d(c, out_channels, 3), nn.Sigmoid()]
            self.heads.append(nn.Sequential(*layers))
        self.decoder_channels = decoder_channels

    def forward(self, features: list[torch.Tensor], return_features: bool = False
                ) -> list[torch.Tensor]:
        """Sigmoid maps at 1, 1/2, 1/4, 1/8 of the input (finest first).

        With ``return_features`` the list is followed by the decoder's block outputs at
        scales 3, 2, 1, 0 (for feature fusion, e.g. SDSNet).
        """
        x = features[-1]
        outputs: dict[int, torch.Tensor] = {}
        block_feats: list[torch.Tensor] = []
        for k, i in enumerate(range(4, -1, -1)):
            x = functional.interpolate(self.upconv_in[k](x), scale_factor=2.0, mode="nearest")
            if i > 0:
                skip = features[i - 1]
                if skip.shape[-2:] != x.shape[-2:]:
                    x = functional.interpolate(x, size=skip.shape[-2:], mode="nearest")
                x = torch.cat([x, skip], dim=1)
            x = self.upconv_out[k](x)
            if i < 4:
                outputs[i] = self.heads[i](x)
                block_feats.append(x)
        result = [outputs[s] for s in range(4)]
        return result + block_feats if return_features else result


class DepthNet(nn.Module):
    """Encoder + disparity decoder.

    Args:
        encoder: ``resnet18`` or ``resnet50``.
        in_channels: 3 (monocular input) or 6 (stacked stereo input).
        extra_head: M3Depth's ReLU + narrower convolution before the sigmoid.
        weights_path: Optional local encoder weights.
        out_channels: 2 (left and right disparity) or 1 (left only).

    ``forward((B, C, H, W)) -> [(B, 2, H / 2^s, W / 2^s) for s in 0..3]``, sigmoid values;
    channel 0 is the left disparity and channel 1 the right one. H and W must be multiples
    of 32.
    """

    def __init__(self, encoder: str = "resnet18", in_channels: int = 3, extra_head: bool = False,
                 weights_path: str | Path | None = None, out_channels: int = 2) -> None:
        super().__init__()
        self.encoder = ResNetEncoder(encoder, in_channels, weights_path)
        self.decoder = DisparityDecoder(self.encoder.channels, out_channels, extra_head)

    def forward(self, x: torch.Tensor) -> list[torch.Tensor]:
        """Sigmoid disparities at four scales (finest first)."""
        if x.shape[1] != self.encoder.in_channels:
            raise DataError(f"the network takes {self.encoder.in_channels}-channel input, "
                            f"got {x.shape[1]} channels")
        if x.shape[-1] % 32 or x.shape[-2] % 32:
            raise DataError(f"image size {x.shape[-1]} x {x.shape[-2]} is not a multiple of 32")
        return self.decoder(self.encoder(x))

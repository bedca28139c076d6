import pytest
import torch
import torchvision

from radioguide.depth.methods import M3Depth, M3DepthConfig, SADepth
from radioguide.errors import ConfigError, DataError
from radioguide.learn.batch import StereoBatch
from radioguide.learn.networks import DepthNet, ResNetEncoder
from radioguide.learn.registry import build_method


def _batch(b=2, h=64, w=96, seed=0):
    g = torch.Generator().manual_seed(seed)
    K = torch.tensor([[70.0, 0, 47.5], [0, 70.0, 31.5], [0, 0, 1]]).repeat(b, 1, 1)
    return StereoBatch(torch.rand(b, 3, h, w, generator=g), torch.rand(b, 3, h, w, generator=g),
                       K, torch.full((b,), 5.0), torch.zeros(b, 1, h, w),
                       torch.zeros(b, dtype=torch.bool), torch.zeros(b, 1, h, w),
                       torch.zeros(b, dtype=torch.bool))


@pytest.mark.parametrize("encoder,channels", [("resnet18", 3), ("resnet18", 6), ("resnet50", 3)])
def test_depth_net_gives_four_sigmoid_scales(encoder, channels):
    net = DepthNet(encoder, channels)
    outs = net(torch.rand(1, channels, 64, 96))
    assert [tuple(o.shape) for o in outs] == [(1, 2, 64 // 2**s, 96 // 2**s) for s in range(4)]
    assert all(((o > 0) & (o < 1)).all() for o in outs)


def test_network_rejects_bad_input():
    net = DepthNet("resnet18", 3)
    with pytest.raises(DataError, match="3-channel"):
        net(torch.rand(1, 6, 64, 96))
    with pytest.raises(DataError, match="multiple of 32"):
        net(torch.rand(1, 3, 60, 96))
    with pytest.raises(ConfigError):
        DepthNet("vgg", 3)


def test_local_weights_load_and_tile_for_six_channels(tmp_path):
    torch.manual_seed(0)
    ref = torchvision.models.resnet18(weights=None)
    path = tmp_path / "r18.pth"
    torch.save(ref.state_dict(), path)
    enc3 = ResNetEncoder("resnet18", 3, path)
    assert torch.equal(enc3.stem[0].weight, ref.conv1.weight)
    assert torch.equal(enc3.layers[3][1].conv2.weight, ref.layer4[1].conv2.weight)
    enc6 = ResNetEncoder("resnet18", 6, path)
    w6 = enc6.stem[0].weight
    assert w6.shape == (64, 6, 7, 7)
    assert torch.allclose(w6[:, :3], ref.conv1.weight / 2) and torch.allclose(w6[:, 3:], w6[:, :3])
    torch.save({"something": torch.zeros(3)}, tmp_path / "foreign.pth")
    with pytest.raises(DataError, match="not a resnet18"):
        ResNetEncoder("resnet18", 3, tmp_path / "foreign.pth")
    (tmp_path / "junk.pth").write_bytes(b"not a torch file")
    with pytest.raises(DataError, match="cannot read"):
        ResNetEncoder("resnet18", 3, tmp_path / "junk.pth")


@pytest.mark.parametrize("method", [M3Depth(), SADepth()], ids=["m3depth", "sadepth"])
def test_gradients_reach_every_parameter(method):
    loss = method.loss(_batch(), torch.Generator().manual_seed(0))
    loss.total.backward()
    assert torch.isfinite(loss.total)
    missing = [n for n, p in method.named_parameters() if p.grad is None or not p.grad.abs().sum()]
    assert missing == []
    if isinstance(method, SADepth):
        d = method.adversary_loss(_batch(), loss.reconstructions)
        assert torch.isfinite(d) and d > 0


def test_ablation_switches_drop_the_3d_term():
    full = M3Depth(M3DepthConfig()).loss(_batch(), torch.Generator().manual_seed(0))
    base = build_method("m3depth", use_3d_loss=False, use_blind_mask=False).loss(_batch())
    assert full.parts["geometric"] > 0 and base.parts["geometric"] == 0.0
    with pytest.raises(ConfigError):
        build_method("m3depth", no_such_option=1)
    with pytest.raises(ConfigError):
        build_method("monodepth9")


def test_sadepth_needs_the_right_view():
    with pytest.raises(DataError, match="right image"):
        SADepth().network_input(torch.rand(1, 3, 64, 96), None)

"""Every sensing-area configuration runs forward and backward on the CPU."""

import itertools

import pytest
import torch

from radioguide.errors import ConfigError
from radioguide.learn.registry import build_method
from radioguide.sensing.learned import SensingAreaNet, SensingBatch, SensingNetConfig


def _batch(stereo, b=2, h=64, w=96):
    g = torch.Generator().manual_seed(0)
    pts = torch.linspace(0.2, 0.5, 50)[None, :, None].repeat(b, 1, 2)
    f64 = {"dtype": torch.float64}
    return SensingBatch(torch.rand(b, 6 if stereo else 3, h, w, generator=g), pts,
                        torch.rand(b, 2, generator=g), torch.zeros(b, 2, **f64),
                        torch.ones(b, 2, **f64), torch.zeros(b, 2, **f64))


@pytest.mark.parametrize("backbone,points,stereo", list(itertools.product(
    ["resnet18", "resnet50", "vit_tiny"], ["mlp", "lstm", "none"], [False, True])))
def test_configuration_runs_forward_and_backward(backbone, points, stereo):
    torch.manual_seed(0)
    net = SensingAreaNet(SensingNetConfig(backbone=backbone, points=points, stereo=stereo,
                                          height=64, width=96))
    terms = net.loss(_batch(stereo))
    terms.total.backward()
    assert torch.isfinite(terms.total)
    assert [n for n, p in net.named_parameters() if p.grad is None] == []


def test_lstm_reads_one_sequence_per_sample():
    torch.manual_seed(0)
    net = SensingAreaNet(SensingNetConfig(backbone="resnet18", points="lstm", height=64, width=96))
    net.eval()
    batch = _batch(False, b=3)
    with torch.no_grad():
        together = net(batch.image, batch.points)
        alone = torch.cat([net(batch.image[k:k + 1], batch.points[k:k + 1]) for k in range(3)])
    assert torch.allclose(together, alone, atol=1e-5)  # no mixing across the batch


def test_axis_head_stays_on_the_axis():
    torch.manual_seed(0)
    net = build_method("sensing", backbone="resnet18", head="axis", height=64, width=96)
    batch = _batch(False)
    out = net(batch.image, batch.points)
    tip, back = batch.points[:, -1], batch.points[:, 0]
    d = torch.nn.functional.normalize(tip - back, dim=1)
    rel = out - tip
    assert torch.allclose(rel[:, 0] * d[:, 1] - rel[:, 1] * d[:, 0], torch.zeros(2), atol=1e-6)
    assert ((rel * d).sum(1) > 0).all()  # past the tip
    with pytest.raises(ConfigError, match="needs the axis points"):
        SensingNetConfig(head="axis", points="none")
    with pytest.raises(ConfigError, match="backbone"):
        SensingNetConfig(backbone="vgg16")

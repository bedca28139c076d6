import numpy as np
import pytest
import torch

from radioguide.errors import ConfigError, DataError
from radioguide.learn.batch import StereoBatch
from radioguide.learn.registry import build_method
from radioguide.segmentation import SDSNet, SDSNetConfig, UNet, iou_dice, mean_scores


def test_iou_and_dice_against_hand_computed_cases():
    truth = np.zeros((4, 4), np.uint8)
    truth[:2, :2] = 1  # 4 tool pixels
    pred = np.zeros((4, 4), np.uint8)
    pred[:2, 1:3] = 255  # 4 predicted, 2 of them right
    iou, dice = iou_dice(pred, truth)
    assert iou == pytest.approx(2 / 6) and dice == pytest.approx(2 * 2 / 8)
    assert iou_dice(truth, truth) == (1.0, 1.0)
    assert iou_dice(np.zeros((4, 4)), np.zeros((4, 4))) == (1.0, 1.0)  # nothing, nothing found
    assert iou_dice(np.zeros((4, 4)), truth) == (0.0, 0.0)
    scores = mean_scores([(1.0, 1.0), (0.5, 2 / 3)])
    assert scores.iou == pytest.approx(0.75) and scores.n_images == 2
    with pytest.raises(DataError, match="shape"):
        iou_dice(pred[:3], truth)
    with pytest.raises(DataError, match="no image"):
        mean_scores([])


def _batch(b=2, h=64, w=96):
    g = torch.Generator().manual_seed(0)
    K = torch.tensor([[70.0, 0, 47.5], [0, 70.0, 31.5], [0, 0, 1]]).repeat(b, 1, 1)
    return StereoBatch(torch.rand(b, 3, h, w, generator=g), torch.rand(b, 3, h, w, generator=g),
                       K, torch.full((b,), 5.0), torch.zeros(b, 1, h, w),
                       torch.zeros(b, dtype=torch.bool),
                       (torch.rand(b, 1, h, w, generator=g) > 0.8).float(),
                       torch.ones(b, dtype=torch.bool))


def _conv4_input(model, x):
    seen = {}

    def record(module, inputs, output):
        seen["shape"] = tuple(inputs[0].shape)

    hook = model.segmentation.conv4.register_forward_hook(record)
    logits = model.segment(x)
    hook.remove()
    return seen["shape"], logits


def test_fusion_widens_the_segmentation_branch_as_designed():
    torch.manual_seed(0)
    x = torch.rand(1, 3, 64, 96)
    fused_in, logits = _conv4_input(SDSNet(SDSNetConfig(encoder="resnet18")), x)
    plain_in, _ = _conv4_input(SDSNet(SDSNetConfig(encoder="resnet18", variant="no_fusion")), x)
    # the third convolution's 64 channels at 1/2 resolution, plus the depth decoder's fourth
    # block (32 channels at 1/2)
    assert fused_in == (1, 64 + 32, 32, 48) and plain_in == (1, 64, 32, 48)
    assert logits.shape == (1, 2, 64, 96)


@pytest.mark.parametrize("variant", ["fusion", "no_fusion", "seg_only"])
def test_gradients_reach_every_parameter(variant):
    torch.manual_seed(0)
    model = SDSNet(SDSNetConfig(encoder="resnet18", variant=variant))
    terms = model.loss(_batch())
    terms.total.backward()
    assert terms.parts["segmentation"] > 0
    assert (terms.parts["depth"] > 0) == (variant != "seg_only")
    assert [n for n, p in model.named_parameters() if p.grad is None] == []


def test_variants_and_bad_config():
    with pytest.raises(ConfigError, match="variant"):
        build_method("sdsnet", variant="both")
    with pytest.raises(DataError, match="no depth"):
        SDSNet(SDSNetConfig(encoder="resnet18", variant="seg_only"))(torch.rand(1, 3, 64, 96))
    unet = UNet()
    assert unet.loss(_batch()).total > 0
    with pytest.raises(DataError, match="multiple of 16"):
        unet(torch.rand(1, 3, 60, 96))
    # no sample with a mask: no segmentation signal, and no crash
    b = _batch()
    b.has_mask[:] = False
    assert float(unet.loss(b).total.detach()) == 0.0

"""Short CPU training on the phantom: both losses fall, IoU clears a trivial predictor."""

import numpy as np
import pytest
import torch

from radioguide.depth.checkpoint import load_model, save_checkpoint
from radioguide.depth.config import DataConfig, TrainConfig, build_dataset
from radioguide.depth.data import PhantomStereo
from radioguide.depth.training import train
from radioguide.errors import DataError
from radioguide.segmentation import SemiGroundTruth, UNet, evaluate_segmentation


def _cfg(tmp_path, method, steps, **kw):
    return TrainConfig.from_dict({
        "method": method,
        "data": {"kind": "phantom", "frames": 12, "seed": 3, **kw.pop("data", {})},
        "height": 64, "width": 96, "batch_size": 4, "epochs": 100, "lr": 1e-3,
        "max_steps": steps, "log_every": 1, "out": str(tmp_path / method), **kw})


def _column(path, name):
    rows = path.read_text().splitlines()
    k = rows[0].split(",").index(name)
    return [float(r.split(",")[k]) for r in rows[1:]]


@pytest.fixture(scope="module")
def teacher(tmp_path_factory):
    """A U-Net trained on the phantom's exact masks (the semi-ground-truth teacher)."""
    tmp = tmp_path_factory.mktemp("teacher")
    result = train(_cfg(tmp, "unet", 40))
    return tmp / "unet", result


def test_unet_teacher_learns_the_phantom_tools(teacher):
    folder, result = teacher
    ce = _column(folder / "log.csv", "segmentation")
    assert np.mean(ce[-5:]) < 0.6 * np.mean(ce[:5])
    held_out = PhantomStereo(6, (64, 96), seed=60)
    scores = evaluate_segmentation(load_model(result.checkpoint), held_out)
    assert scores.scores.iou > scores.trivial_iou + 0.2


def test_sdsnet_trains_on_semi_ground_truth(tmp_path, teacher):
    _, teacher_run = teacher
    cfg = _cfg(tmp_path, "sdsnet", 30, model={"encoder": "resnet18"}, lr=3e-4,
               data={"teacher": str(teacher_run.checkpoint)})
    result = train(cfg)
    log = tmp_path / "sdsnet" / "log.csv"
    for name in ("segmentation", "depth"):
        values = _column(log, name)
        assert np.mean(values[-5:]) < np.mean(values[:5]), name
    assert result.steps == 30


def test_sdsnet_short_training_beats_a_trivial_segmenter(tmp_path):
    """At 128 x 192 (a 4 x 6 encoder map) on the phantom's masks: both losses fall, IoU far
    above the best constant predictor, depth SSIM measured."""
    cfg = _cfg(tmp_path, "sdsnet", 45, model={"encoder": "resnet18"}, height=128, width=192,
               data={"frames": 16})
    result = train(cfg)
    log = tmp_path / "sdsnet" / "log.csv"
    for name in ("segmentation", "depth"):
        values = _column(log, name)
        assert np.mean(values[-5:]) < np.mean(values[:5]), name
    held_out = PhantomStereo(6, (128, 192), seed=60)
    scores = evaluate_segmentation(load_model(result.checkpoint), held_out)
    assert scores.scores.iou > scores.trivial_iou + 0.3
    assert 0 < scores.depth_ssim < 1


def test_semi_ground_truth_is_the_teachers_prediction(tmp_path):
    torch.manual_seed(0)
    save_checkpoint(tmp_path / "t.pt", UNet(), train_config={"height": 64, "width": 96})
    base = build_dataset(DataConfig(kind="phantom", frames=2, augment=False), (64, 96))
    semi = SemiGroundTruth(base, tmp_path / "t.pt")
    teacher = load_model(tmp_path / "t.pt")
    with torch.no_grad():
        expected = teacher(base[0]["left"][None]).argmax(1).float()
    assert torch.equal(semi[0]["mask"], expected) and bool(semi[0]["has_mask"])
    from radioguide.depth import M3Depth

    save_checkpoint(tmp_path / "d.pt", M3Depth())
    with pytest.raises(DataError, match="does not segment"):
        SemiGroundTruth(base, tmp_path / "d.pt")

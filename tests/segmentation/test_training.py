"""Training the segmenters on the phantom: memorising two pairs, the teacher route, semi-GT."""

import numpy as np
import pytest
import torch

from radioguide.errors import DataError
from radioguide.learn.checkpoint import load_model, save_checkpoint
from radioguide.learn.config import DataConfig, TrainConfig, build_dataset
from radioguide.learn.trainer import train
from radioguide.segmentation import SemiGroundTruth, UNet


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


def _memorise(tmp_path, method, **kw):
    """15 steps on the same two phantom pairs (no augmentation): the log's columns."""
    result = train(_cfg(tmp_path, method, 15, batch_size=2,
                        data={"frames": 2, "augment": False}, **kw))
    assert result.steps == 15
    header, first = (tmp_path / method / "log.csv").read_text().splitlines()[:2]
    logged = [n for n, v in zip(header.split(","), first.split(","), strict=True) if v]
    return {name: _column(tmp_path / method / "log.csv", name)
            for name in ("segmentation", "depth", "total") if name in logged}


def test_unet_memorises_two_pairs(tmp_path):
    """The cross-entropy falls to <= 0.8 x its first value (measured over 5 seeds and the
    three CPU settings: 0.50-0.63). Held-out IoU over a constant predictor:
    bench/learning_checks.py."""
    ce = _memorise(tmp_path, "unet")["segmentation"]
    assert np.mean(ce[-3:]) < 0.8 * ce[0], ce


def test_sdsnet_memorises_two_pairs(tmp_path):
    """Both heads learn: cross-entropy <= 0.5 x (measured 0.19-0.28), the depth branch's
    loss <= 0.95 x its first value (measured 0.57-0.83)."""
    log = _memorise(tmp_path, "sdsnet", model={"encoder": "resnet18"})
    assert np.mean(log["segmentation"][-3:]) < 0.5 * log["segmentation"][0], log
    assert np.mean(log["depth"][-3:]) < 0.95 * log["depth"][0], log


def test_sdsnet_trains_on_a_teachers_masks(tmp_path):
    """The semi-ground-truth route runs end to end: both losses logged and finite."""
    torch.manual_seed(0)
    save_checkpoint(tmp_path / "t.pt", UNet(), train_config={"height": 64, "width": 96})
    cfg = _cfg(tmp_path, "sdsnet", 2, model={"encoder": "resnet18"},
               data={"frames": 4, "teacher": str(tmp_path / "t.pt")})
    assert train(cfg).steps == 2
    log = tmp_path / "sdsnet" / "log.csv"
    assert all(np.isfinite(_column(log, name)).all() and len(_column(log, name)) == 2
               for name in ("segmentation", "depth"))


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

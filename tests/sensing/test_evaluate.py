"""Learned sensing-point detectors on a phantom Coffbee export: training, scoring, baselines."""

import numpy as np
import pytest
import torch

from radioguide.learn.checkpoint import load_model
from radioguide.learn.config import DataConfig, TrainConfig
from radioguide.learn.trainer import train
from radioguide.sensing.evaluate import (
    SensingEvalRow,
    dataset_intrinsics,
    format_sensing_table,
    predict_points,
    score_predictions,
)
from radioguide.sensing.jerry import JerryDataset
from radioguide.sensing.spot import JerrySpotMasks, predict_spots, spot_centre


@pytest.fixture(scope="module")
def coffbee(tmp_path_factory):
    from radioguide.sim.dataset import DatasetRequest, write_dataset
    from tests.conftest import small_config

    root = tmp_path_factory.mktemp("coffbee") / "ds"
    # one stage position per set-up: 120 distinct camera-probe set-ups
    write_dataset(DatasetRequest("coffbee", 120, seed=11, stage_steps=1,
                                 scene=small_config(11, width=160, height=128)), root)
    return root


def _held_out(root):
    return [ln.split(".")[0] for s in ("val", "test")
            for ln in (root / f"{s}.txt").read_text().splitlines() if ln]


def test_sensing_net_memorises_four_frames(coffbee, tmp_path):
    """15 steps on the same four frames: the point loss falls below 0.1 x its first value
    (measured over 5 seeds and the three CPU settings: <= 0.003), and the trained checkpoint
    scores through the evaluation path. Beating the mean label on held-out frames takes
    150 steps and is bench/learning_checks.py's."""
    four = [ln for ln in (coffbee / "train.txt").read_text().splitlines() if ln][:4]
    (coffbee / "four.txt").write_text("\n".join(four) + "\n")
    cfg = TrainConfig(method="sensing", model={"backbone": "resnet18", "points": "mlp"},
                      data=DataConfig(kind="jerry", path=str(coffbee), split="four",
                                      augment=False),
                      height=64, width=64, batch_size=4, epochs=1000, max_steps=15, lr=1e-3,
                      out=str(tmp_path / "run"), checkpoint_every=1000, log_every=1, amp=False,
                      device="cpu")
    model = load_model(train(cfg).checkpoint)
    total = [float(r.split(",")[4]) for r in
             (tmp_path / "run" / "log.csv").read_text().splitlines()[1:]]
    assert len(total) == 15 and np.mean(total[-3:]) < 0.1 * total[0], total
    held_out = JerryDataset(coffbee, "all", (64, 64), ids=_held_out(coffbee))
    pred, fps = predict_points(model, held_out)
    net = score_predictions(pred, held_out, dataset_intrinsics(coffbee))
    assert net.n_scored_3d == len(held_out) and np.isfinite(net.mean_mm) and fps > 0


class _Oracle(torch.nn.Module):
    """Segments by reading the dataset's own target discs, in order."""

    def __init__(self, dataset):
        super().__init__()
        self.masks = [dataset[i]["mask"] for i in range(len(dataset))]
        self.next = 0

    def segment(self, images):
        m = torch.stack(self.masks[self.next:self.next + len(images)])
        self.next += len(images)
        return torch.cat([-10 * m + 5, 10 * m - 5], dim=1)


@pytest.mark.parametrize("fit", ["resize", "pad"])
def test_spot_masks_and_centres_round_trip_to_the_labels(coffbee, fit):
    ds = JerrySpotMasks(coffbee, "test", (64, 96), fit=fit, spot_radius_px=3.0)
    pred = predict_spots(_Oracle(ds), ds, batch_size=3)
    truth = np.array([f.target_px for f in ds.frames_dataset.frames])
    # a disc of radius 3 input px digitised: its centroid within 0.35 input px of the label,
    # about 1 px of the 160 x 128 original
    assert np.abs(pred - truth).max() < 1.0


def test_a_segmenter_that_finds_nothing_fails_every_frame(coffbee):
    ds = JerrySpotMasks(coffbee, "test", (64, 64))

    class Background(torch.nn.Module):
        def segment(self, images):
            b, _, h, w = images.shape
            return torch.stack([torch.ones(b, h, w), torch.zeros(b, h, w)], dim=1)

    pred = predict_spots(Background(), ds)
    assert np.isnan(pred).all()
    row = SensingEvalRow("none", score_predictions(pred, ds.frames_dataset))
    assert row.failure_rate == 1.0 and np.isnan(row.scores.mean_px)
    assert "100%" in format_sensing_table([row])
    assert np.isnan(spot_centre(np.zeros((8, 8))))[0]
    two = np.zeros((20, 20))
    two[2:4, 2:4] = 0.9
    two[10:15, 10:15] = 0.8  # the larger component wins
    assert np.allclose(spot_centre(two), [12.0, 12.0])


def test_table_has_the_thesis_rows_and_failure_rate(coffbee):
    ds = JerryDataset(coffbee, "test", (64, 64))
    truth = np.array([f.target_px for f in ds.frames])
    half = truth + 3.0
    half[: len(half) // 2] = np.nan
    row = SensingEvalRow("half", score_predictions(half, ds, dataset_intrinsics(coffbee)), 12.0)
    assert row.failure_rate == pytest.approx((len(half) // 2) / len(half))
    assert row.scores.mean_px == pytest.approx(np.hypot(3, 3))
    text = format_sensing_table([row], "T", {"2D Mean E.": "70.5"})
    for label in ("Failure rate", "2D Mean E.", "R2 Score", "3D Median", "Frames/s", "70.5"):
        assert label in text

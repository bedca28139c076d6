"""Loaders on small fixtures written in the real layouts (from phantom renders)."""

import cv2
import numpy as np
import pytest
import torch

from radioguide.depth.data import RectifiedFolder, dvpn, phantom_folder
from radioguide.depth.scared import ScaredStereo, read_split_file
from radioguide.errors import ConfigError, DataError
from radioguide.learn.batch import collate_stereo
from radioguide.learn.data import StereoAugment, make_sample
from radioguide.learn.photometric import warp_horizontal
from radioguide.phantom.stereo_data import PhantomStereo

SIZE = (64, 96)


@pytest.fixture(scope="module")
def phantom():
    return PhantomStereo(3, (128, 192), seed=2)


def _true_disparity(sample):
    z = sample["depth"]
    return torch.where(z > 0, sample["K"][0, 0] * sample["baseline_mm"] / z.clamp_min(1e-3), 0)


def _warp_error(sample, disparity):
    rec = warp_horizontal(sample["right"][None], disparity[None], -1.0)[0]
    ok = sample["depth"][0] > 0
    return float((rec - sample["left"]).abs().mean(0)[ok].mean())


def test_make_sample_scales_intrinsics_with_the_image(phantom):
    left, right, K, b, depth = phantom.raw(0)
    s = make_sample(left, right, K, b, depth, SIZE)
    assert s["left"].shape == (3, *SIZE) and s["depth"].shape == (1, *SIZE)
    assert torch.isclose(s["K"][0, 0], torch.tensor(K[0, 0] / 2, dtype=torch.float32))
    # the rescaled pair is still a rectified pair: the true disparity rebuilds the left view
    assert _warp_error(s, _true_disparity(s)) < 0.5 * _warp_error(s, torch.zeros(1, *SIZE))
    with pytest.raises(DataError, match="differ in size"):
        make_sample(left, right[:-2], K, b, None, SIZE)
    with pytest.raises(DataError, match="RGB"):
        make_sample(left[..., 0], right, K, b, None, SIZE)


def test_flip_with_swap_gives_a_valid_rectified_pair(phantom):
    s = phantom[0]
    flip = StereoAugment(flip_probability=1.0, jitter_probability=0.0)
    flipped = flip(s, np.random.default_rng(0))
    assert not bool(flipped["has_depth"])
    assert torch.equal(flipped["left"], s["right"].flip(-1))
    # new left = mirrored old right; its disparity is the mirrored right-view disparity, so
    # rebuilding it from the new right image (mirrored old left) with x - d must work: check by
    # the old left's disparity mirrored, an approximation valid on smooth tissue
    d = _true_disparity(s).flip(-1)
    flipped["depth"] = s["depth"].flip(-1)
    assert _warp_error(flipped, d) < 0.7 * _warp_error(flipped, torch.zeros_like(d))
    assert torch.equal(s["left"], phantom[0]["left"])  # the input sample is not modified


def test_colour_jitter_is_identical_on_both_views(phantom):
    s = phantom[1]
    s = {**s, "right": s["left"].clone()}
    out = StereoAugment(flip_probability=0.0, jitter_probability=1.0)(s, np.random.default_rng(3))
    assert torch.equal(out["left"], out["right"]) and not torch.equal(out["left"], s["left"])


def test_phantom_native_layout(tmp_path):
    from radioguide.sim.dataset import DatasetRequest, write_dataset
    from tests.conftest import small_config

    request = DatasetRequest("tracking", 2, seed=4, scene=small_config(4))
    root = write_dataset(request, tmp_path / "ds")
    ds = phantom_folder(root, SIZE)
    assert len(ds) == 2
    batch = collate_stereo([ds[0], ds[1]])
    assert batch.has_depth.all() and float(batch.baseline_mm[0]) == pytest.approx(5.0)
    ref = np.load(root / "left" / "depth" / "00000.npy")
    assert float(batch.depth[0].max()) == pytest.approx(float(ref.max()), rel=0.05)


def _write_pairs(folder, left_name, right_name, phantom, n=2):
    (folder / left_name).mkdir(parents=True)
    (folder / right_name).mkdir(parents=True)
    for i in range(n):
        left, right, *_ = phantom.raw(i)
        cv2.imwrite(str(folder / left_name / f"{i:06d}.png"), left[..., ::-1])
        cv2.imwrite(str(folder / right_name / f"{i:06d}.png"), right[..., ::-1])


def test_dvpn_layout_and_missing_partner(tmp_path, phantom):
    _write_pairs(tmp_path / "dvpn" / "train", "image_0", "image_1", phantom)
    ds = dvpn(tmp_path / "dvpn", "train", SIZE, focal_px=200.0, baseline_mm=5.0)
    s = ds[0]
    assert len(ds) == 2 and not bool(s["has_depth"])
    assert float(s["K"][0, 0]) == pytest.approx(200.0 / 2)
    (tmp_path / "dvpn" / "train" / "image_1" / "000001.png").unlink()
    with pytest.raises(DataError, match="no stereo partner"):
        dvpn(tmp_path / "dvpn", "train", SIZE)
    with pytest.raises(DataError, match="not found"):
        RectifiedFolder(tmp_path / "nope", tmp_path / "nope2", SIZE)
    with pytest.raises(ConfigError, match="multiples of 32"):
        dvpn(tmp_path / "dvpn", "train", (60, 96))


def _write_scared_keyframe(kf, phantom, frames=3):
    """A SCARED keyframe: stacked rgb.mp4, calibration with only the SCARED keys, scene points."""
    (kf / "data" / "scene_points").mkdir(parents=True)
    left0 = phantom.raw(0)[0]
    h, w = left0.shape[:2]
    writer = cv2.VideoWriter(str(kf / "data" / "rgb.mp4"), cv2.VideoWriter_fourcc(*"mp4v"), 25,
                             (w, 2 * h))
    K = phantom.K
    v, u = np.mgrid[0:h, 0:w]
    for i in range(frames):
        left, right, _, _, depth = phantom.raw(i)
        writer.write(np.vstack([left, right])[..., ::-1].copy())
        xyz = np.stack([(u - K[0, 2]) / K[0, 0] * depth, (v - K[1, 2]) / K[1, 1] * depth, depth],
                       -1).astype(np.float32)
        stacked = np.vstack([xyz, np.zeros_like(xyz)])  # the right half is not used
        cv2.imwrite(str(kf / "data" / "scene_points" / f"scene_points{i:06d}.tiff"), stacked)
    writer.release()
    fs = cv2.FileStorage(str(kf / "endoscope_calibration.yaml"), cv2.FILE_STORAGE_WRITE)
    for key, value in (("M1", K), ("D1", np.zeros((1, 5))), ("M2", K), ("D2", np.zeros((1, 5))),
                       ("R", np.eye(3)), ("T", np.array([[-phantom.baseline_mm], [0], [0]]))):
        fs.write(key, np.asarray(value, dtype=np.float64))
    fs.release()


def test_scared_layout_video_ground_truth_and_split_file(tmp_path, phantom):
    root = tmp_path / "SCARED"
    _write_scared_keyframe(root / "dataset_3" / "keyframe_4", phantom)
    ds = ScaredStereo(root, (128, 192))
    assert len(ds) == 3
    s = ds[1]
    truth = make_sample(*phantom.raw(1), size=(128, 192))
    assert bool(s["has_depth"])
    ok = truth["depth"] > 0
    assert torch.allclose(s["depth"][ok], truth["depth"][ok], rtol=1e-4)
    assert float((s["left"] - truth["left"]).abs().mean()) < 0.03  # mp4 compression only
    split = tmp_path / "train_files.txt"
    split.write_text("dataset3/keyframe4 2 l\ndataset3/keyframe4 0 r\n")
    assert read_split_file(split) == [("dataset3/keyframe4", 2, "l"),
                                      ("dataset3/keyframe4", 0, "r")]
    ds2 = ScaredStereo(root, (128, 192), split_file=split)
    assert len(ds2) == 2 and bool(ds2[0]["has_depth"]) and not bool(ds2[1]["has_depth"])
    truth0 = make_sample(*phantom.raw(0), size=(128, 192))
    assert float((ds2[1]["left"] - truth0["right"].flip(-1)).abs().mean()) < 0.03
    split.write_text("dataset3/keyframe4 two l\n")
    with pytest.raises(DataError, match=":1:"):
        read_split_file(split)
    with pytest.raises(DataError, match="not found"):
        ScaredStereo(tmp_path / "missing", (128, 192))

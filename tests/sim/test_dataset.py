import json
import re
from dataclasses import replace

import cv2
import numpy as np
import pytest

from radioguide.errors import ConfigError, DataError
from radioguide.sim.dataset import DatasetRequest, write_dataset
from tests.conftest import small_config


def _request(preset="coffbee", frames=3, seed=1):
    cfg = replace(small_config(), laparoscope=replace(small_config().laparoscope, width=192,
                                                         height=160))
    return DatasetRequest(preset=preset, frames=frames, seed=seed, scene=cfg)


@pytest.fixture(scope="module")
def coffbee(tmp_path_factory):
    out = tmp_path_factory.mktemp("coffbee")
    write_dataset(_request(frames=12), out)
    return out


def test_native_layout(coffbee):
    for view in ("left", "right"):
        for kind, ext in (("rgb", "png"), ("depth", "npy"), ("tool_mask", "png"),
                          ("probe_mask", "png"), ("laser_on", "png"), ("laser_off", "png")):
            assert len(list((coffbee / view / kind).glob(f"*.{ext}"))) == 12, (view, kind)
    lines = (coffbee / "gt.jsonl").read_text().splitlines()
    assert len(lines) == 12
    gt = json.loads(lines[0])
    assert np.asarray(gt["T_cam_probe"]).shape == (4, 4)
    meta = json.loads((coffbee / "scene.json").read_text())
    assert meta["request"]["preset"] == "coffbee" and len(meta["sources"]) == 3
    depth = np.load(coffbee / "left" / "depth" / "00000.npy")
    assert depth.dtype == np.float32 and depth.shape == (160, 192) and depth.max() > 0


def test_jerry_coffbee_export(coffbee):
    for cam in ("camera0", "camera1"):
        for kind in ("rgb", "laser_on", "laser_off"):
            assert len(list((coffbee / cam / kind).glob("*.jpg"))) == 12
    pattern = re.compile(r"^\d{5}\.jpg, -?\d+\.\d+, -?\d+\.\d+$")
    split_lines = []
    for name in ("train.txt", "val.txt", "test.txt"):
        split_lines += [ln for ln in (coffbee / name).read_text().splitlines() if ln]
    assert split_lines and all(pattern.match(ln) for ln in split_lines)
    assert len(split_lines) == len(set(split_lines))  # no frame in two splits
    centre = (coffbee / "laserptGT" / "CenterPt.txt").read_text().splitlines()
    assert set(split_lines) <= set(centre)
    ann = (coffbee / "line_annotation_sample" / "00004.txt").read_text().split("\n")
    rows = [tuple(map(int, ln.split())) for ln in ann if ln]
    assert len(rows) == 50
    gt = json.loads((coffbee / "gt.jsonl").read_text().splitlines()[4])
    tip = gt["tip_px"]["left"]
    # the annotation is (row, col): the point nearest the tip projection is within a pixel
    d = [np.hypot(r - tip[1], c - tip[0]) for r, c in rows]
    assert min(d) <= 1.0
    d1 = np.load(coffbee / "depthGT" / "00004.npy")
    d0 = np.load(coffbee / "camera0" / "depthGT" / "00004.npy")
    np.testing.assert_array_equal(d1, np.load(coffbee / "left" / "depth" / "00004.npy"))
    np.testing.assert_array_equal(d0, d1)
    # frames of one camera-probe set-up (10 stage positions) stay in one split
    setup_of = {}
    for name in ("train.txt", "val.txt", "test.txt"):
        for ln in (coffbee / name).read_text().splitlines():
            if ln:
                setup_of.setdefault(int(ln[:5]) // 10, set()).add(name)
    assert all(len(v) == 1 for v in setup_of.values())


def test_resume_after_interruption_gives_the_same_bytes(tmp_path):
    req = _request(preset="tracking", frames=3, seed=4)
    write_dataset(req, tmp_path)
    before = (tmp_path / "left" / "rgb" / "00002.png").read_bytes()
    # simulate a kill during frame 2: its ground truth (written last) and one image are gone
    (tmp_path / "gt" / "00002.json").unlink()
    (tmp_path / "left" / "rgb" / "00002.png").unlink()
    stamp = (tmp_path / "left" / "rgb" / "00001.png").stat().st_mtime_ns
    write_dataset(req, tmp_path)
    assert (tmp_path / "left" / "rgb" / "00002.png").read_bytes() == before
    assert (tmp_path / "left" / "rgb" / "00001.png").stat().st_mtime_ns == stamp  # not redone
    assert not list(tmp_path.rglob("*.tmp*"))


def test_refuses_non_empty_or_different(tmp_path):
    (tmp_path / "notes.txt").write_text("mine")
    with pytest.raises(DataError, match="not empty"):
        write_dataset(_request(preset="tracking", frames=1), tmp_path)
    out = tmp_path / "ds"
    write_dataset(_request(preset="tracking", frames=1), out)
    with pytest.raises(DataError, match="different dataset"):
        write_dataset(_request(preset="tracking", frames=1, seed=9), out)
    write_dataset(_request(preset="tracking", frames=1, seed=9), out, overwrite=True)
    assert json.loads((out / "scene.json").read_text())["request"]["seed"] == 9


def test_bad_requests():
    with pytest.raises(ConfigError):
        DatasetRequest(preset="tracking", frames=0)
    with pytest.raises(ConfigError):
        DatasetRequest(preset="nope", frames=3)


def test_marker_probe_in_tracking_preset(tmp_path):
    write_dataset(_request(preset="tracking", frames=1, seed=2), tmp_path)
    rgb = cv2.imread(str(tmp_path / "left" / "rgb" / "00000.png"))
    probe = cv2.imread(str(tmp_path / "left" / "probe_mask" / "00000.png"), 0) > 0
    assert probe.sum() > 50
    # the marker's white background makes the probe brighter than a plain dark probe
    assert rgb[probe].mean() > 60


def test_stage_steps_and_marker_probe_for_the_laser_presets(tmp_path):
    req = replace(_request(frames=6, seed=3), stage_steps=2, probe="marker")
    write_dataset(req, tmp_path)
    gt = [json.loads(ln) for ln in (tmp_path / "gt.jsonl").read_text().splitlines()]
    T = [np.array(g["T_cam_probe"]) for g in gt]
    # camera and probe stay fixed in the lab within a set-up; set-ups differ
    np.testing.assert_allclose(T[0], T[1], atol=1e-9)
    np.testing.assert_allclose(T[4], T[5], atol=1e-9)
    assert np.abs(T[0] - T[2]).max() > 1.0
    # 2 stage positions 180 deg apart: the phantom turned under the fixed camera
    assert np.abs(np.array(gt[0]["T_tissue_cam"]) - gt[1]["T_tissue_cam"]).max() > 1.0
    rgb = cv2.imread(str(tmp_path / "left" / "rgb" / "00000.png"))
    probe = cv2.imread(str(tmp_path / "left" / "probe_mask" / "00000.png"), 0) > 0
    assert rgb[probe].mean() > 60  # the marker, not the plain dark probe
    groups = {}
    for name in ("train.txt", "val.txt", "test.txt"):
        for ln in (tmp_path / name).read_text().splitlines():
            groups.setdefault(int(ln[:5]) // 2, set()).add(name)
    assert all(len(v) == 1 for v in groups.values())
    with pytest.raises(ConfigError, match="stage-steps"):
        DatasetRequest(preset="coffbee", frames=3, stage_steps=0)
    with pytest.raises(ConfigError, match="probe"):
        DatasetRequest(preset="coffbee", frames=3, probe="laser")

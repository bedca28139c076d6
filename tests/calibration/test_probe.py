"""Probe calibration: the tip by pivoting, the axis from the outline, on a mis-wrapped phantom."""

from __future__ import annotations

import json

import cv2
import numpy as np
import pytest
from typer.testing import CliRunner

from radioguide.calibration.probe import axis_from_planes, pivot_calibration, probe_frame
from radioguide.cli.main import app
from radioguide.errors import CalibrationError, DataError
from radioguide.geometry import (
    axis_angle_to_matrix,
    invert_transform,
    make_transform,
    save_stereo_calibration,
)
from radioguide.marker import MarkerDesign, load_marker, write_marker, write_probe_calibration
from radioguide.sim import LaparoscopeConfig, Renderer, Scene, SceneConfig, random_poses
from radioguide.sim.motion import pivot_poses
from radioguide.tracking import ProbeTracker

WRAP = (1.5, 5.0, 1.0)  # the strip 1.5 mm further back, turned 5 degrees, tilted 1 degree


def _pivot_set(rng, n, tip, pivot, spread_deg=25.0):
    poses = []
    for _ in range(n):
        R = axis_angle_to_matrix(rng.normal(size=3) * np.deg2rad(spread_deg) / 2)
        poses.append(make_transform(R, pivot - R @ tip))
    return np.array(poses)


def test_pivot_calibration_finds_the_fixed_point_and_drops_outliers():
    rng = np.random.default_rng(0)
    tip, pivot = np.array([0.3, -0.2, 1.6]), np.array([5.0, -8.0, 110.0])
    T = _pivot_set(rng, 30, tip, pivot)
    T[:, :3, 3] += rng.normal(0, 0.1, size=(30, 3))  # tracking noise
    T[3, :3, 3] += [4.0, 0, 0]  # two bad poses
    T[17, :3, 3] += [0, -3.0, 2.0]
    T[9] = np.nan  # a frame not tracked
    res = pivot_calibration(T)
    assert not res.inliers[3] and not res.inliers[17] and not res.inliers[9]
    assert res.inliers.sum() >= 25
    assert np.linalg.norm(res.tip_marker_mm - tip) < 0.15
    assert np.linalg.norm(res.pivot_cam_mm - pivot) < 0.15
    assert 0.05 < res.rms_mm < 0.3
    with pytest.raises(CalibrationError, match="rocked only"):
        pivot_calibration(_pivot_set(rng, 20, tip, pivot, spread_deg=2.0))
    with pytest.raises(CalibrationError, match="at least 6"):
        pivot_calibration(T[:4])


def test_the_axis_is_perpendicular_to_every_outline_plane():
    rng = np.random.default_rng(1)
    axis = np.array([0.02, -0.015, 1.0])
    axis /= np.linalg.norm(axis)
    normals = np.cross(axis, rng.normal(size=(40, 3)))
    normals /= np.linalg.norm(normals, axis=1, keepdims=True)
    d, misfit = axis_from_planes(normals, np.array([0.0, 0.0, 1.0]))
    assert np.rad2deg(np.arccos(d @ axis)) < 1e-6 and misfit < 1e-9
    T = probe_frame(np.array([0.1, 0.2, 1.5]), d)
    np.testing.assert_allclose(T[:3, :3] @ T[:3, :3].T, np.eye(3), atol=1e-12)
    np.testing.assert_allclose(T[:3, 2], d)
    with pytest.raises(CalibrationError, match="too few orientations"):
        one_way = np.tile(normals[:1], (10, 1))
        axis_from_planes(one_way, np.array([0.0, 0.0, 1.0]))


@pytest.fixture(scope="module")
def miswrapped(tmp_path_factory):
    """A pivot recording and a working session of a probe whose strip is wrapped off."""
    root = tmp_path_factory.mktemp("probe_cal")
    design = MarkerDesign.for_working_range(face_code=False)
    marker = write_marker(design, root / "marker")
    cfg = SceneConfig(seed=3, probe_variant="marker", marker_path=str(marker),
                      laparoscope=LaparoscopeConfig(width=1280, height=720), marker_wrap=WRAP)
    scene = Scene(cfg)
    renderer = Renderer(scene)
    save_stereo_calibration(scene.rig, root / "rig.yaml")
    for name, poses in (("pivot", pivot_poses(scene, 30, np.random.default_rng(0))),
                        ("work", random_poses(scene, 12, np.random.default_rng(5)))):
        (root / name).mkdir()
        for i, pose in enumerate(poses):
            rgb = renderer.render_frame(pose, seed=i).left.rgb
            cv2.imwrite(str(root / name / f"{i:03d}.png"), rgb[..., ::-1])
        truth = [invert_transform(p.T_tissue_cam) @ p.T_tissue_probe for p in poses]
        np.save(root / f"{name}_truth.npy", np.array(truth))
    return root, scene


def test_calibrate_probe_recovers_the_tip_and_axis_of_a_miswrapped_strip(miswrapped):
    root, scene = miswrapped
    res = CliRunner().invoke(app, [
        "calibrate", "probe", "--left", str(root / "pivot"), "--calib", str(root / "rig.yaml"),
        "--marker", str(root / "marker" / "marker.json"), "--out", str(root / "calibrated")])
    assert res.exit_code == 0, res.stderr
    cal = load_marker(root / "calibrated" / "marker.json")
    meta = json.loads((root / "calibrated" / "marker.json").read_text())
    assert meta["probe_calibration"]["pivot_poses"] >= 25
    assert "T_marker_probe" not in json.loads((root / "marker" / "marker.json").read_text())
    # the truth the correction must give: the tip and axis in the frame the tracker reports
    # (the tracker's fit of a mis-wrapped strip is its own; the correction is relative to it)
    raw = load_marker(root / "marker" / "marker.json")
    tips, axes = [], []
    for i, T_true in enumerate(np.load(root / "work_truth.npy")):
        rgb = cv2.imread(str(root / "work" / f"{i:03d}.png"))[..., ::-1].copy()
        track = ProbeTracker(scene.rig.left, raw.design).process(rgb)
        if track.detected:
            T_marker_cam = invert_transform(track.T_cam_probe)
            tips.append(T_marker_cam[:3, :3] @ T_true[:3, 3] + T_marker_cam[:3, 3])
            axes.append(T_marker_cam[:3, :3] @ T_true[:3, 2])
    assert len(tips) >= 10
    tip_ref = np.median(tips, axis=0)
    axis_ref = np.mean(axes, axis=0) / np.linalg.norm(np.mean(axes, axis=0))
    assert np.linalg.norm(tip_ref) > 1.2  # uncorrected, the tip is off by the wrap's shift
    assert np.linalg.norm(cal.T_marker_probe[:3, 3] - tip_ref) < 0.3
    assert np.rad2deg(np.arccos(cal.T_marker_probe[:3, 2] @ axis_ref)) < 0.3
    # end to end: `track` with the calibrated marker reports the probe's tip
    errors = {}
    for name in ("marker", "calibrated"):
        out = root / f"{name}.jsonl"
        res = CliRunner().invoke(app, ["track", "--left", str(root / "work"), "--calib",
                                       str(root / "rig.yaml"), "--marker",
                                       str(root / name / "marker.json"), "--out", str(out)])
        assert res.exit_code == 0, res.stderr
        lines = [json.loads(ln) for ln in out.read_text().splitlines()]
        truth = np.load(root / "work_truth.npy")
        errors[name] = np.median([np.linalg.norm(np.array(ln["tip_mm"]) - T[:3, 3])
                                  for ln, T in zip(lines, truth, strict=True) if ln["detected"]])
    assert errors["calibrated"] < 0.5 < 1.2 < errors["marker"]


def test_a_marker_json_with_an_implausible_correction_is_refused(tmp_path):
    marker = write_marker(MarkerDesign.for_working_range(), tmp_path / "m")
    far = make_transform(np.eye(3), [0.0, 0.0, 40.0])
    write_probe_calibration(marker, tmp_path / "far", far, {})
    with pytest.raises(DataError, match="more than a wrap's error"):
        load_marker(tmp_path / "far" / "marker.json")
    bent = np.eye(4)
    bent[0, 1] = 0.3
    write_probe_calibration(marker, tmp_path / "bent", bent, {})
    with pytest.raises(DataError, match="not a rigid transform"):
        load_marker(tmp_path / "bent" / "marker.json")
    assert np.array_equal(load_marker(marker).T_marker_probe, np.eye(4))

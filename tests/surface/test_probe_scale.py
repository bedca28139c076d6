"""The monocular route (thesis §3.2.6): SfM scaled by the still probe, then `run` on one camera."""

from __future__ import annotations

import json

import cv2
import numpy as np
import pytest
from typer.testing import CliRunner

from radioguide.cli.main import app
from radioguide.errors import DataError
from radioguide.geometry import (
    axis_angle_to_matrix,
    invert_transform,
    make_transform,
    save_camera_calibration,
)
from radioguide.marker import MarkerDesign, write_marker
from radioguide.sensing import intersect_surface
from radioguide.sim import (
    FramePose,
    LaparoscopeConfig,
    Renderer,
    Scene,
    SceneConfig,
    sweep_trajectory,
)
from radioguide.surface import SurfaceEstimate
from radioguide.surface.probe_scale import scale_from_probe


def test_the_scale_is_found_and_a_frame_whose_probe_moved_is_dropped():
    rng = np.random.default_rng(0)
    scale = 2.7  # mm per unit
    X = np.array([3.0, -4.0, 120.0])  # the still probe's tip, world, mm
    axis = np.array([0.1, 0.2, 1.0]) / np.linalg.norm([0.1, 0.2, 1.0])
    T_world, T_probe = {}, {}
    for i in range(10):
        R = axis_angle_to_matrix(rng.normal(size=3) * 0.05)
        t = rng.normal(size=3) * 8.0  # mm
        T_world[i] = make_transform(R, t / scale)  # the reconstruction's units
        T_probe_world = make_transform(np.column_stack(
            [np.cross([0, 1.0, 0], axis) / np.linalg.norm(np.cross([0, 1.0, 0], axis)),
             np.cross(axis, np.cross([0, 1.0, 0], axis) / np.linalg.norm(
                 np.cross([0, 1.0, 0], axis))), axis]), X)
        T_probe[i] = make_transform(R, t) @ T_probe_world
        T_probe[i][:3, 3] += rng.normal(0, 0.1, 3)  # tracking noise
    T_probe[4] = T_probe[4] @ make_transform(np.eye(3), [6.0, 0, 0])  # the probe moved
    T_probe[7] = np.full((4, 4), np.nan)  # not tracked
    found = scale_from_probe(T_world, T_probe)
    assert found.frames == 8 and found.mm_per_unit == pytest.approx(scale, rel=0.01)
    still = {i: T_world[0] for i in range(5)}
    with pytest.raises(DataError, match="hardly moved"):
        scale_from_probe(still, T_probe)
    with pytest.raises(DataError, match="at least 3"):
        scale_from_probe(T_world, {0: T_probe[0]})


def test_one_camera_sfm_scaled_by_the_probe_then_run(tmp_path):
    scene = Scene(SceneConfig(seed=3, probe_variant="marker",
                              laparoscope=LaparoscopeConfig(width=1280, height=1024)))
    renderer = Renderer(scene)
    camera = scene.rig.left
    save_camera_calibration(camera, tmp_path / "mono.yaml")
    marker = write_marker(MarkerDesign.for_working_range(), tmp_path / "marker")
    work = sweep_trajectory(scene, 10, np.random.default_rng(2))
    T0, still_probe = work[0].T_tissue_cam, work[0].T_tissue_probe
    # the sweep: the camera moved across the tissue (~12 mm), the probe held still
    sweep = [FramePose(T0 @ make_transform(np.eye(3), [12 * np.cos(a), 8 * np.sin(a), 0.0]
                                           if k else [0.0, 0.0, 0.0]), still_probe)
             for k, a in enumerate(np.linspace(0, 2 * np.pi, 8, endpoint=False))]
    for name, poses in (("sweep", sweep), ("work", work)):
        (tmp_path / name).mkdir()
        for i, pose in enumerate(poses):
            rgb = renderer.render_frame(pose, seed=i).left.rgb
            cv2.imwrite(str(tmp_path / name / f"{i:03d}.png"), rgb[..., ::-1])
    runner = CliRunner()
    res = runner.invoke(app, ["surface", "--method", "sfm", "--left", str(tmp_path / "sweep"),
                              "--calib", str(tmp_path / "mono.yaml"), "--marker", str(marker),
                              "--dense", "--out", str(tmp_path / "surf")])
    assert res.exit_code == 0, res.stderr
    assert "tracked probe" in res.stdout
    depth = np.load(tmp_path / "surf" / "depth.npy")
    first = renderer.render_frame(sweep[0], seed=0).left
    both = (depth > 0) & (first.part == 1)
    assert both.mean() > 0.3
    relative = np.median((depth[both] - first.depth[both]) / first.depth[both])
    assert abs(relative) < 0.02  # the scale within 2 %
    res = runner.invoke(app, ["run", "--left", str(tmp_path / "work"), "--calib",
                              str(tmp_path / "mono.yaml"), "--marker", str(marker), "--surface",
                              str(tmp_path / "surf"), "--out", str(tmp_path / "run")])
    assert res.exit_code == 0, res.stderr
    lines = [json.loads(ln) for ln in (tmp_path / "run" / "frames.jsonl").read_text()
             .splitlines()]
    errors = []
    for line, pose in zip(lines, work, strict=True):
        frame = renderer.render_frame(pose, seed=0).left
        exact = SurfaceEstimate(frame.depth * (frame.part == 1), camera, "truth")
        T = invert_transform(pose.T_tissue_cam) @ pose.T_tissue_probe
        truth = intersect_surface(exact, T[:3, 3], T[:3, 2]).point_mm
        found = np.array(line["point_cam_mm"], dtype=float)
        if np.all(np.isfinite(truth)) and np.all(np.isfinite(found)):
            errors.append(np.linalg.norm(found - truth))
    assert len(errors) >= 8, [(ln["detected"], ln["point_cam_mm"]) for ln in lines]
    assert np.median(errors) < 2.0

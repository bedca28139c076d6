"""Exactness of the phantom's ground truth, checked against independent references."""

from dataclasses import replace

import cv2
import numpy as np
import pytest
from scipy.interpolate import NdBSpline
from scipy.ndimage import map_coordinates
from scipy.optimize import brentq

from radioguide.geometry import apply_transform, invert_transform
from radioguide.sim import MarkerTexture, Renderer, Scene, random_poses
from radioguide.sim.kernels import PART_PROBE_BODY, PART_PROBE_FACE, PART_TISSUE
from tests.conftest import small_config

DIST = (-0.18, 0.05, 0.0006, -0.0003, 0.0)


@pytest.fixture(scope="module")
def distorted():
    scene = Scene(small_config(seed=5, distortion=DIST))
    return scene, Renderer(scene), random_poses(scene, 3, np.random.default_rng(1))


def _spline_height(surface):
    tx, ty = surface.knots()
    sp = NdBSpline((tx, ty), surface.coefficients.T, 3)
    return lambda x, y: float(sp([[x, y]])[0])


def test_depth_agrees_with_analytic_ray_intersection(distorted):
    scene, renderer, poses = distorted
    cam = scene.rig.left
    h = _spline_height(scene.surface)
    rng = np.random.default_rng(0)
    checked = 0
    for pose in poses:
        gb = renderer.geometry(cam, pose.T_tissue_cam, pose.T_tissue_probe)
        vs, us = np.nonzero(gb.part == PART_TISSUE)
        pick = rng.choice(len(vs), 40, replace=False)
        px = np.column_stack([us[pick], vs[pick]]).astype(np.float64)
        crit = (cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS, 200, 1e-14)
        xn = cv2.undistortPointsIter(px.reshape(-1, 1, 2), cam.K, cam.dist, None, None,
                                     crit).reshape(-1, 2)
        R, o = pose.T_tissue_cam[:3, :3], pose.T_tissue_cam[:3, 3]
        for k in range(len(pick)):
            d = R @ np.array([xn[k, 0], xn[k, 1], 1.0])
            z = gb.depth[vs[pick[k]], us[pick[k]]]
            f = lambda t, d=d, o=o: o[2] + t * d[2] - h(o[0] + t * d[0], o[1] + t * d[1])  # noqa: E731
            # the rendered depth is a root, and nothing nearer along the ray is below the surface
            root = brentq(f, z - 0.5, z + 0.5, xtol=1e-12)
            assert abs(root - z) < 1e-5
            ts = np.linspace(1.0, z - 0.05, 400)
            assert all(f(t) > 0 for t in ts)
            checked += 1
    assert checked == 120


def test_tool_pixels_lie_on_the_probe_cylinder(distorted):
    scene, renderer, poses = distorted
    cam = scene.rig.left
    found = 0
    for pose in poses:
        gb = renderer.geometry(cam, pose.T_tissue_cam, pose.T_tissue_probe)
        vs, us = np.nonzero((gb.part == PART_PROBE_BODY) | (gb.part == PART_PROBE_FACE))
        if len(vs) == 0:
            continue
        px = np.column_stack([us, vs]).astype(np.float64)
        pts_cam = cam.backproject(px, gb.depth[vs, us])
        T_probe_cam = invert_transform(pose.T_tissue_probe) @ pose.T_tissue_cam
        p = apply_transform(T_probe_cam, pts_cam)
        r = np.hypot(p[:, 0], p[:, 1])
        on_side = np.abs(r - scene.probe.radius_mm) < 1e-4
        on_cap = (np.abs(p[:, 2]) < 1e-4) | (np.abs(p[:, 2] + scene.probe.length_mm) < 1e-4)
        assert np.all(on_side | (on_cap & (r <= scene.probe.radius_mm + 1e-4)))
        assert np.all((p[:, 2] > -scene.probe.length_mm - 1e-4) & (p[:, 2] < 1e-4))
        front = gb.part[vs, us] == PART_PROBE_FACE
        assert np.all(np.abs(p[front, 2]) < 1e-4)
        found += len(vs)
    assert found > 100


def test_laser_spot_centroid_is_the_projected_intersection():
    scene = Scene(small_config(seed=7, width=640, height=512))
    renderer = Renderer(scene)
    errors = []
    for i, pose in enumerate(random_poses(scene, 10, np.random.default_rng(11))):
        frame = renderer.render_frame(pose, seed=i, laser=True)
        for name, view in (("left", frame.left), ("right", frame.right)):
            px = frame.truth.intersection_px[name]
            if not frame.truth.intersection_visible[name]:
                continue
            diff = view.laser_on.astype(np.float64)[..., 0] - view.laser_off[..., 0]
            w = np.where(diff > 0.5 * diff.max(), diff, 0.0)  # the spot's core
            v, u = np.mgrid[: w.shape[0], : w.shape[1]]
            centroid = np.array([(w * u).sum() / w.sum(), (w * v).sum() / w.sum()])
            errors.append(np.linalg.norm(centroid - px))
    assert len(errors) >= 12
    assert max(errors) < 0.5


def test_intersection_lies_on_axis_and_surface(scene, renderer, poses):
    for pose in poses:
        truth = renderer.render_frame(pose, seed=0).truth
        p_t = apply_transform(truth.T_tissue_cam, truth.intersection_mm)
        assert abs(p_t[2] - scene.surface.height(p_t[0], p_t[1])) < 1e-6
        tip, axis = truth.tip_mm, truth.axis_dir
        along = truth.intersection_mm - tip
        assert np.linalg.norm(np.cross(along, axis)) < 1e-6
        assert 20.0 - 1e-6 <= truth.tip_to_surface_mm <= 40.0 + 1e-6
        assert abs(np.linalg.norm(along) - truth.tip_to_surface_mm) < 1e-6
        np.testing.assert_allclose(truth.tip_mm, truth.T_cam_probe[:3, 3])


def test_left_depth_reprojects_onto_right_depth(scene, renderer, poses):
    rig = scene.rig
    for i, pose in enumerate(poses[:3]):
        frame = renderer.render_frame(pose, seed=i)
        dl, dr = frame.left.depth, frame.right.depth
        vs, us = np.nonzero(frame.left.part == PART_TISSUE)
        pts = rig.left.backproject(np.column_stack([us, vs]).astype(float), dl[vs, us])
        pr = pts @ rig.R.T + rig.T
        uv = rig.right.project(pr)
        inside = rig.right.in_image(uv, margin=2)
        uv, z_pred = uv[inside], pr[inside, 2]
        coords = [uv[:, 1], uv[:, 0]]
        z_right = map_coordinates(dr.astype(np.float64), coords, order=1)
        tissue_r = map_coordinates((frame.right.part == PART_TISSUE).astype(np.float64), coords,
                                   order=1)
        ok = tissue_r == 1.0  # seen as tissue in both views, away from edges
        err = np.abs(z_right[ok] - z_pred[ok])
        assert ok.sum() > 10000
        assert np.median(err) < 0.005 and np.percentile(err, 95) < 0.05


def test_same_seed_same_bytes(scene, renderer, poses):
    a = renderer.render_frame(poses[0], seed=42, laser=True)
    b = Renderer(Scene(scene.config)).render_frame(poses[0], seed=42, laser=True)
    c = renderer.render_frame(poses[0], seed=43, laser=True)
    assert a.left.rgb.tobytes() == b.left.rgb.tobytes()
    assert a.right.laser_on.tobytes() == b.right.laser_on.tobytes()
    assert a.left.depth.tobytes() == b.left.depth.tobytes()
    assert a.left.rgb.tobytes() != c.left.rgb.tobytes()


def test_marker_texture_follows_the_mapping_convention():
    """Albedo of a ramp texture (R = column, G = row) must match theta and z of the 3D point."""
    W, H = 360, 100
    ramp = np.zeros((H, W, 3), np.float32)
    ramp[..., 0] = (np.arange(W)[None, :] + 0.5) / W
    ramp[..., 1] = (np.arange(H)[:, None] + 0.5) / H
    cfg = replace(small_config(seed=2, variant="marker", width=480, height=384))
    scene = Scene(cfg)
    marker = MarkerTexture(albedo=ramp, z_near_mm=4.0, z_far_mm=30.0)
    scene.probe = replace(scene.probe, marker=marker)
    renderer = Renderer(scene)
    cam = scene.rig.left
    checked = 0
    for pose in random_poses(scene, 3, np.random.default_rng(5)):
        gb = renderer.geometry(cam, pose.T_tissue_cam, pose.T_tissue_probe)
        sel = gb.part == PART_PROBE_BODY
        p = gb.local[sel].astype(np.float64)
        albedo = gb.albedo[sel]
        theta = np.mod(np.arctan2(p[:, 1], p[:, 0]), 2 * np.pi)
        u = W * theta / (2 * np.pi)
        v = H * (-p[:, 2] - 4.0) / 26.0
        on_marker = (np.abs(np.hypot(p[:, 0], p[:, 1]) - 6.0) < 1e-3) & (v > 1) & (v < H - 1)
        away_from_seam = (u > 1) & (u < W - 1)
        m = on_marker & away_from_seam
        np.testing.assert_allclose(albedo[m, 0], u[m] / W, atol=2e-3)
        np.testing.assert_allclose(albedo[m, 1], v[m] / H, atol=2e-3)
        checked += int(m.sum())
    assert checked > 200


def test_tissue_albedo_is_the_texture_at_the_surface_point(scene, renderer, poses):
    """Texel (j, i) covers x in [i s, (i+1) s), y in [j s, (j+1) s): sample it independently."""
    from radioguide.sim.texture import encode_texture_u8, srgb_to_linear

    tex = srgb_to_linear(encode_texture_u8(scene.texture)[..., :3])
    s = scene.config.phantom.mm_per_texel
    cam = scene.rig.left
    pose = poses[0]
    gb = renderer.geometry(cam, pose.T_tissue_cam, pose.T_tissue_probe)
    vs, us = np.nonzero(gb.part == PART_TISSUE)
    pts = apply_transform(pose.T_tissue_cam, cam.backproject(
        np.column_stack([us, vs]).astype(float), gb.depth[vs, us]))
    cols, rows = pts[:, 0] / s - 0.5, pts[:, 1] / s - 0.5
    inside = (cols > 0) & (rows > 0) & (cols < tex.shape[1] - 1) & (rows < tex.shape[0] - 1)
    for c in range(3):
        ref = map_coordinates(tex[..., c], [rows[inside], cols[inside]], order=1)
        np.testing.assert_allclose(gb.albedo[vs[inside], us[inside], c], ref, atol=1e-4)
    assert inside.sum() > 10000

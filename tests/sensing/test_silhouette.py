"""The plain probe's axis from its two silhouette edges, against analytic cylinders and the
phantom's exact projection."""

import math

import cv2
import numpy as np
import pytest

from radioguide.errors import DataError
from radioguide.geometry.camera import PinholeCamera
from radioguide.sensing.axis import dark_probe_masks
from radioguide.sensing.probe_region import grey_probe_mask
from radioguide.sensing.silhouette import silhouette_axis

CAMERA = PinholeCamera.from_fov(640, 512, 70.0)
RADIUS, LENGTH = 6.0, 35.0


def _cylinder_image(tip, direction, dark_beside=False, seed=0, shade=(70.0, 50.0)):
    """A 640 x 512 image of a capped 12 mm cylinder over red tissue, drawn at 4x and averaged.

    The probe is shaded across its width from black to mid grey (a cylinder lit from one
    side); its outline is the convex hull of its projected surface, to a sixteenth of a pixel.
    """
    rng = np.random.default_rng(seed)
    u = np.asarray(direction, float) / np.linalg.norm(direction)
    e1 = np.cross(u, [0.0, 0.0, 1.0])
    e1 /= np.linalg.norm(e1)
    e2 = np.cross(u, e1)
    theta, z = np.meshgrid(np.linspace(0, 2 * np.pi, 720), np.linspace(-LENGTH, 0.0, 80))
    surface = (np.asarray(tip, float)[None] + z.reshape(-1, 1) * u[None]
               + RADIUS * (np.cos(theta).reshape(-1, 1) * e1 + np.sin(theta).reshape(-1, 1) * e2))
    px = cv2.projectPoints(surface, np.zeros(3), np.zeros(3), CAMERA.K, CAMERA.dist)[0]
    hull = cv2.convexHull(px.reshape(-1, 1, 2).astype(np.float32)).reshape(-1, 2)
    scale, bits = 4, 4
    fixed = np.round(((hull + 0.5) * scale - 0.5) * (1 << bits)).astype(np.int32)
    canvas = np.zeros((512 * scale, 640 * scale), np.uint8)
    cv2.fillPoly(canvas, [fixed], 255, lineType=cv2.LINE_8, shift=bits)
    alpha = cv2.resize(canvas.astype(np.float32) / 255.0, (640, 512),
                       interpolation=cv2.INTER_AREA)[..., None]
    texture = cv2.GaussianBlur(rng.normal(0.0, 1.0, (512, 640)).astype(np.float32), (0, 0), 3)
    tissue = np.stack([170 + 25 * texture, 70 + 12 * texture, 60 + 10 * texture], axis=2)
    ys, xs = np.mgrid[0:512, 0:640]
    ends = cv2.projectPoints(np.array([tip, np.asarray(tip) - LENGTH * u]), np.zeros(3),
                             np.zeros(3), CAMERA.K, CAMERA.dist)[0].reshape(2, 2)
    mid = ends.mean(axis=0)
    along = (ends[1] - ends[0]) / np.linalg.norm(ends[1] - ends[0])
    across = np.array([-along[1], along[0]])
    half_width = RADIUS * CAMERA.K[0, 0] / (float(tip[2]) - 0.5 * LENGTH * u[2])
    side = ((xs - mid[0]) * across[0] + (ys - mid[1]) * across[1]) / half_width  # -1..1
    grey = np.clip(shade[0] + shade[1] * side, 20, 140)[..., None] * np.ones(3)
    if dark_beside:  # an irregular black region (a fold out of the light) at the lit side
        field = cv2.GaussianBlur(rng.normal(0.0, 1.0, (512, 640)).astype(np.float32), (0, 0), 4)
        centre = mid + 2.8 * half_width * across
        blob = ((np.hypot(xs - centre[0], ys - centre[1]) + 40.0 * field)
                < 2.0 * half_width).astype(np.float32)[..., None]
        tissue = tissue * (1 - blob) + 12.0 * blob
    image = grey * alpha + tissue * (1 - alpha)
    image += rng.normal(0.0, 1.5, image.shape)
    return np.clip(image, 0, 255).astype(np.uint8)


def _true_axis_px(tip, direction):
    u = np.asarray(direction, float) / np.linalg.norm(direction)
    pts = np.asarray(tip, float)[None] + np.linspace(-3 * LENGTH, 2 * LENGTH, 2000)[:, None] * u
    return cv2.projectPoints(pts, np.zeros(3), np.zeros(3), CAMERA.K,
                             CAMERA.dist)[0].reshape(-1, 2)


def _off_px(points, curve):
    return float(np.linalg.norm(points[:, None] - curve[None], axis=2).min(axis=1).max())


@pytest.mark.parametrize(("tip", "direction"), [
    ((10.0, 5.0, 100.0), (-1.0, -0.3, 0.4)),   # side on, tilted away from the camera
    ((-20.0, 10.0, 150.0), (0.6, -1.0, -0.5)),  # far, tilted towards it
    ((5.0, -8.0, 70.0), (1.0, 0.8, 0.9)),       # near and steep: the edges converge
])
def test_the_axis_of_an_exactly_drawn_cylinder(tip, direction):
    rgb = _cylinder_image(tip, direction)
    found = silhouette_axis(rgb, CAMERA)
    assert found.found, found.reason
    u = np.asarray(direction, float) / np.linalg.norm(direction)
    assert math.degrees(math.acos(abs(float(found.direction_cam @ u)))) < 2.0
    nearest = np.asarray(tip) - (np.asarray(tip) @ u) * u  # the axis's point nearest the camera
    assert found.distance_mm == pytest.approx(float(np.linalg.norm(nearest)), rel=0.03)
    assert _off_px(found.points_px, _true_axis_px(tip, direction)) < 0.5
    # back to tip: the tip end is the far end of the blob from the image border
    tip_px = cv2.projectPoints(np.asarray(tip, float)[None], np.zeros(3), np.zeros(3),
                               CAMERA.K, CAMERA.dist)[0].reshape(2)
    assert np.linalg.norm(found.points_px[-1] - tip_px) < np.linalg.norm(
        found.points_px[0] - tip_px)
    assert found.quality > 0.5


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_a_dark_region_beside_the_probe_is_not_fitted(seed):
    """A black fold larger than the probe touches its lit side: it is the largest dark blob
    and joins the probe's grey region, but the axis is still the probe's. Measured on seeds
    0-5: 0.25-1.1 px from the true axis (the same views without the fold: 0.23 px)."""
    tip, direction = (10.0, 5.0, 100.0), (-1.0, -0.3, 0.4)
    rgb = _cylinder_image(tip, direction, dark_beside=True, seed=seed)
    assert dark_probe_masks(rgb)[0].sum() > dark_probe_masks(rgb)[1].sum()  # the fold first
    found = silhouette_axis(rgb, CAMERA)
    assert found.found, found.reason
    assert _off_px(found.points_px, _true_axis_px(tip, direction)) < 1.5


def test_a_probe_lit_grey_all_over_has_no_dark_core_and_is_found():
    tip, direction = (10.0, 5.0, 100.0), (-1.0, -0.3, 0.4)
    rgb = _cylinder_image(tip, direction, shade=(125.0, 12.0))  # 113-137: nothing below 90
    assert not dark_probe_masks(rgb)
    found = silhouette_axis(rgb, CAMERA)
    assert found.found, found.reason
    assert _off_px(found.points_px, _true_axis_px(tip, direction)) < 0.5


def test_no_probe_and_bad_input():
    tissue = _cylinder_image((5000.0, 0.0, 100.0), (0.0, 1.0, 0.0))  # far out of view: none
    found = silhouette_axis(tissue, CAMERA)
    assert not found.found and found.reason and np.isnan(found.points_px).all()
    assert not grey_probe_mask(tissue).any()
    with pytest.raises(DataError, match="H x W x 3"):
        silhouette_axis(tissue[..., 0], CAMERA)
    with pytest.raises(DataError, match="mask shape"):
        silhouette_axis(tissue, CAMERA, mask=np.ones((10, 10), bool))


def _phantom_errors(scene, frame, points):
    from radioguide.geometry.se3 import apply_transform

    cam = scene.rig.left
    z = np.linspace(-4 * LENGTH, 3 * LENGTH, 3000)
    pts = apply_transform(frame.truth.T_cam_probe, np.column_stack([0 * z, 0 * z, z]))
    curve = cv2.projectPoints(pts[pts[:, 2] > 1], np.zeros(3), np.zeros(3), cam.K,
                              cam.dist)[0].reshape(-1, 2)
    inside = (points[:, 0] >= 0) & (points[:, 0] < cam.width) & (points[:, 1] >= 0) \
        & (points[:, 1] < cam.height)
    p = points[inside]
    nearest = np.linalg.norm(p[:, None] - curve[None], axis=2).argmin(axis=1)
    ours, theirs = p[-1] - p[0], curve[nearest[-1]] - curve[nearest[0]]
    angle = math.degrees(math.acos(min(1.0, abs(float(ours @ theirs)) / (
        np.linalg.norm(ours) * np.linalg.norm(theirs)))))
    return _off_px(p, curve), angle


def test_phantom_views_within_the_issue_s_tolerance(plain_views):
    """Measured on these 12 views: 12 within 3 px and 1 deg, at most 0.59 px (today's dark-mask
    axis: 6); the grasper's shaft and jaws lie beside the probe in most."""
    scene, frames = plain_views
    right = 0
    for frame in frames:
        found = silhouette_axis(frame.left.rgb, scene.rig.left)
        if not found.found:
            continue
        off, angle = _phantom_errors(scene, frame, found.points_px)
        if off <= 3.0 and angle <= 1.0:
            right += 1
        else:
            assert found.quality < 0.5, (off, angle)  # a wrong axis must say it is doubtful
    assert right >= 11


@pytest.mark.parametrize("index", [1, 41, 63, 81, 99])
def test_a_jaw_along_the_probe_neither_widens_nor_narrows_it(index):
    """Views of ``bench/plain_axis.py`` (scene seed 2, poses seed 0). In 1, 41, 63 and 81 a
    grasper's jaw lies along one side of the probe, its edges straight and parallel to the
    probe's: paired with the far side, the jaw's outer edge gave a wider cylinder (19.0, 14.8
    and 5.7 px off in 1, 63 and 81) and its inner edge a narrower one (21.2 px in 41), both
    with more edge points than the probe's own side beside the jaw. In 99 a pair of 8 and 20
    edge points elsewhere, "whole", outranked the probe cut by the border (328 px off).
    Measured now: 0.3-0.6 px."""
    from radioguide.sim import LaparoscopeConfig, Renderer, Scene, SceneConfig, random_poses

    scene = Scene(SceneConfig(seed=2, probe_variant="plain",
                              laparoscope=LaparoscopeConfig(width=640, height=512)))
    pose = random_poses(scene, index + 1, np.random.default_rng(0))[index]
    frame = Renderer(scene).render_frame(pose, seed=index)
    found = silhouette_axis(frame.left.rgb, scene.rig.left)
    assert found.found, found.reason
    off, angle = _phantom_errors(scene, frame, found.points_px)
    assert off <= 3.0 and angle <= 1.0, (off, angle)


def test_a_far_probe_s_edges_are_not_taken_for_a_longer_cylinder():
    """View 31 of ``bench/plain_axis.py`` (220 mm; the jaws hide most of the probe's upper
    edge): the two planes are 4-5 deg apart, so the distance and the axis's tilt rest on a
    fraction of a pixel, and the edges measured 1.2 probe lengths along the axis (no axis
    found). Within half a pixel of each edge's direction they are as short as the probe."""
    from radioguide.sim import LaparoscopeConfig, Renderer, Scene, SceneConfig, random_poses

    scene = Scene(SceneConfig(seed=2, probe_variant="plain",
                              laparoscope=LaparoscopeConfig(width=640, height=512)))
    pose = random_poses(scene, 32, np.random.default_rng(0))[31]
    frame = Renderer(scene).render_frame(pose, seed=31)
    found = silhouette_axis(frame.left.rgb, scene.rig.left)
    assert found.found, found.reason
    off, angle = _phantom_errors(scene, frame, found.points_px)
    assert off <= 3.0 and angle <= 1.0, (off, angle)


def test_a_highlight_down_the_probe_is_not_one_of_its_edges():
    """Border view 58 of ``bench/plain_axis.py``: the probe comes in from the image's top edge,
    lit grey with a highlight down it. The highlight's two edges are straight and run along
    the probe: about the regions that the highlight splits off, each pairs with a side of the
    probe into a narrower cylinder (47.8 px off, 4 deg), with more edge points than the
    probe's own pair. Beyond a highlight edge lies the probe, not the tissue."""
    import json
    from pathlib import Path

    from radioguide.sim import LaparoscopeConfig, Renderer, Scene, SceneConfig
    from radioguide.sim.render import FramePose

    view = json.loads((Path(__file__).parents[1] / "data" / "plain_border_view58.json")
                      .read_text())
    scene = Scene(SceneConfig(seed=2, probe_variant="plain",
                              laparoscope=LaparoscopeConfig(width=640, height=512)))
    pose = FramePose(np.array(view["T_tissue_cam"]), np.array(view["T_tissue_probe"]))
    frame = Renderer(scene).render_frame(pose, seed=view["render_seed"])
    found = silhouette_axis(frame.left.rgb, scene.rig.left)
    assert found.found, found.reason
    off, angle = _phantom_errors(scene, frame, found.points_px)
    assert off <= 3.0 and angle <= 1.0, (off, angle)


def test_the_least_edge_extent_is_at_most_the_measured_one():
    """On an exactly drawn probe 35 mm long, seen whole at 100-150 mm: the extent of its edges
    along the 3D axis is about its length, and turning the edges can only shorten it."""
    from radioguide.sensing.cylinder_image import (
        along_axis,
        edge_plane,
        least_edge_extent,
        tangent_axis,
        undistort_px,
    )
    from radioguide.sensing.edge_lines import edge_steps, outline, outward_normals, straight_edges

    for tip, direction in (((10.0, 5.0, 100.0), (-1.0, -0.3, 0.4)),
                           ((-20.0, 10.0, 150.0), (0.6, -1.0, -0.5))):
        rgb = _cylinder_image(tip, direction)
        grey = rgb.astype(float)
        probe = (grey[..., 0] - grey[..., 1]) < 40  # the grey probe, not the red tissue
        c = outline(probe)
        normals = outward_normals(c, probe)
        pts, which = edge_steps(grey[..., 0].astype(np.float32) - grey[..., 1].astype(np.float32),
                                c, normals, 4.0)
        a, b = straight_edges(pts, normals[which], np.random.default_rng(0), 0.7, 8)[:2]
        inside = np.append(undistort_px(0.5 * (a.points.mean(0) + b.points.mean(0))[None],
                                        CAMERA)[0], 1.0)
        n1, n2 = edge_plane(a.points, CAMERA, inside), edge_plane(b.points, CAMERA, inside)
        q, u, _ = tangent_axis(n1, n2, RADIUS)
        s = along_axis(np.concatenate([a.points, b.points]), CAMERA, q, u)[0]
        measured = float(np.percentile(s, 97) - np.percentile(s, 3))
        assert least_edge_extent(a.points, b.points, n1, n2, CAMERA, RADIUS, 0.0) \
            == pytest.approx(measured, rel=1e-3)
        least = least_edge_extent(a.points, b.points, n1, n2, CAMERA, RADIUS, 0.5)
        assert least <= measured + 1e-9
        assert 0.8 * LENGTH < least <= measured < 1.1 * LENGTH


def test_a_learned_mask_only_guides(plain_views):
    """The phantom's exact body mask in place of the grey region: the same axis."""
    from radioguide.sim import kernels

    scene, frames = plain_views
    frame = frames[0]
    body = (frame.left.part == kernels.PART_PROBE_BODY) | (frame.left.part ==
                                                           kernels.PART_PROBE_FACE)
    ours = silhouette_axis(frame.left.rgb, scene.rig.left, mask=body)
    default = silhouette_axis(frame.left.rgb, scene.rig.left)
    assert ours.found and default.found
    assert _phantom_errors(scene, frame, ours.points_px)[0] <= 3.0
    assert _phantom_errors(scene, frame, default.points_px)[0] <= 3.0


def test_a_hazy_view_whose_refit_loses_its_line_does_not_raise():
    """Found by ``bench/plain_axis.py``: in this hazy view a RANSAC line's refit kept fewer
    points than a line needs (``cv2.fitLine`` then raised)."""
    from radioguide.sim import LaparoscopeConfig, Renderer, Scene, SceneConfig, random_poses
    from radioguide.sim.degrade import Degradations, Degrader

    scene = Scene(SceneConfig(seed=2, probe_variant="plain",
                              laparoscope=LaparoscopeConfig(width=640, height=512)))
    pose = random_poses(scene, 55, np.random.default_rng(0))[54]
    frame = Renderer(scene).render_frame(pose, seed=54)
    rgb = Degrader(scene, Degradations.only("haze", "moderate", seed=0)).apply(frame, "left", 54)
    found = silhouette_axis(rgb, scene.rig.left)
    assert found.found or found.reason


def test_straight_edges_on_scattered_points():
    """Random points with random normals: whatever it returns is a set of straight runs."""
    from radioguide.sensing.edge_lines import straight_edges

    for seed in range(20):
        rng = np.random.default_rng(seed)
        points = rng.uniform(0, 60, (rng.integers(0, 80), 2))
        angle = rng.uniform(0, 2 * np.pi, len(points))
        normals = np.column_stack([np.cos(angle), np.sin(angle)])
        for edge in straight_edges(points, normals, rng, 0.7, 8):
            v = edge.points - edge.points.mean(axis=0)
            assert np.linalg.svd(v, compute_uv=False)[-1] / np.sqrt(len(v)) < 0.7

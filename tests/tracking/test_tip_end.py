from dataclasses import replace

import cv2
import numpy as np
import pytest

from radioguide.marker import MarkerDesign
from radioguide.sim import Renderer, Scene, SceneConfig, random_poses
from radioguide.sim.motion import PoseRanges
from radioguide.tracking import ProbeTracker
from radioguide.tracking.detect import detect_features
from radioguide.tracking.identify import stripe_pixels
from radioguide.tracking.tip_end import shift_by_tip_end, tip_end_score


@pytest.fixture(scope="module")
def posed_views():
    """Clean phantom views at 70-150 mm whose front end is in the image, with their poses."""
    scene = Scene(SceneConfig(seed=3, probe_variant="marker"))
    renderer, design = Renderer(scene), MarkerDesign.for_working_range()
    cam = scene.rig.left
    views = []
    for i, pose in enumerate(random_poses(scene, 12, np.random.default_rng(8),
                                          PoseRanges(camera_distance_mm=(70.0, 150.0)))):
        frame = renderer.render_frame(pose, seed=i)
        tracker = ProbeTracker(cam, design, use_optical_flow=False)
        if tracker.process(frame.left.rgb).detected:
            views.append((frame, tracker.last_estimate))
    return scene, design, views


def _slid(est, design, rows):
    """The pose moved ``rows`` rows along its axis, its features relabelled as many rows."""
    R, _ = cv2.Rodrigues(est.rvec)
    return replace(est, tvec=est.tvec + rows * design.square_mm * R[:, 2],
                   model_points=est.model_points - [0.0, 0.0, rows * design.square_mm],
                   stripe=0.0)


def test_the_front_end_is_where_the_true_pose_puts_it(posed_views):
    scene, design, views = posed_views
    cam = scene.rig.left
    scored = 0
    for frame, _ in views:
        T = frame.truth.T_cam_probe
        R, t = T[:3, :3], T[:3, 3]
        true = tip_end_score(cam, design, R, t, frame.left.rgb)
        if not np.isfinite(true):
            continue
        scored += 1
        assert true > 0.8
        for rows in (-1, 1):  # a row towards the tip: tissue inside; away: the cap beyond
            off = tip_end_score(cam, design, R, t + rows * design.square_mm * R[:, 2],
                                frame.left.rgb)
            assert off < true - 0.3
    assert scored >= 5


def test_a_pose_slid_by_rows_is_shifted_back_by_the_front_end(posed_views):
    scene, design, views = posed_views
    cam = scene.rig.left
    checked = 0
    for frame, full in views:
        green = stripe_pixels(detect_features(frame.left.rgb), frame.left.rgb.shape[:2])
        rows = np.round((-full.model_points[:, 2] - design.row_depth(0)) / design.square_mm)
        near = rows <= 5  # the back rows hidden: the labelling may slide by rows
        est = replace(full, image_points=full.image_points[near],
                      model_points=full.model_points[near], kinds=full.kinds[near])
        rows = rows[near]
        for k in (-2, -1, 1, 2):
            if rows.min() - k < 0 or rows.max() - k > design.rows - 1:
                continue  # the slid labelling would put features off the marker
            back = shift_by_tip_end(cam, design, _slid(est, design, -k), green, frame.left.rgb)
            if back is None:  # the end not seen clearly: nothing claimed
                continue
            checked += 1
            assert np.linalg.norm(back.tvec - est.tvec) < 1e-6
            assert np.allclose(back.model_points, est.model_points)
            assert back.stripe >= 0.3
    assert checked >= 16  # measured: 24, every one shifted back


def test_no_end_is_claimed_on_an_image_without_tissue(posed_views):
    scene, design, views = posed_views
    frame, est = views[0]
    grey = np.full_like(frame.left.rgb, 90)  # probe-like everywhere
    green = np.zeros(grey.shape[:2], bool)
    assert shift_by_tip_end(scene.rig.left, design, _slid(est, design, 1), green, grey) is None

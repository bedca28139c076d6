import cv2
import numpy as np
import pytest

from radioguide.marker import MarkerDesign
from radioguide.sim import Renderer, Scene, SceneConfig, random_poses
from radioguide.sim.motion import PoseRanges
from radioguide.tracking import ProbeTracker
from radioguide.tracking.detect import detect_features
from radioguide.tracking.pose import dot_centroid_offsets
from radioguide.tracking.refine import features_near


@pytest.fixture(scope="module")
def tracked_views():
    """Phantom views at 60-140 mm, the tracker's pose of each (the refinement's start), and
    the true images of the features: vertices projected, dots' image centroids."""
    scene = Scene(SceneConfig(seed=5, probe_variant="marker"))
    renderer, design = Renderer(scene), MarkerDesign.for_working_range()
    cam, views = scene.rig.left, []
    for i, pose in enumerate(random_poses(scene, 8, np.random.default_rng(8),
                                          PoseRanges(camera_distance_mm=(60.0, 140.0)))):
        frame = renderer.render_frame(pose, seed=i)
        tracker = ProbeTracker(cam, design, use_prediction=False)
        if not tracker.process(frame.left.rgb).detected:
            continue
        T = frame.truth.T_cam_probe
        rvec = cv2.Rodrigues(np.ascontiguousarray(T[:3, :3]))[0].ravel()
        truth = {}
        for kind in ("dot", "vertex"):
            model = design.points(kind)
            px = cam.project(model @ T[:3, :3].T + T[:3, 3])
            if kind == "dot":
                px = px + dot_centroid_offsets(cam, design, rvec, T[:3, 3], model)
            truth[kind] = px
        views.append((frame.left.rgb, tracker.last_estimate, truth))
    assert len(views) >= 5
    return cam, design, views


def _matched(found, reference, radius=1.5):
    d = np.linalg.norm(found[:, None] - reference[None], axis=2)
    near = d.min(1) < radius
    return near, d.min(1)[near]


def test_features_found_where_they_are_as_precisely_as_by_the_full_detector(tracked_views):
    """Each feature found about its predicted image is at the true image of a feature (the
    phantom's), as close to it as the full detector's own detections are."""
    cam, design, views = tracked_views
    for rgb, est, truth in views:
        gray = cv2.cvtColor(rgb, cv2.COLOR_RGB2GRAY)
        near = features_near(gray, cam, design, est.rvec, est.tvec)
        full = detect_features(rgb)
        for kind, found, detected in (("dot", near.dots, full.dots),
                                      ("vertex", near.vertices, full.vertices)):
            assert len(found) >= 4
            matched, err = _matched(found, truth[kind])
            assert matched.all() and np.median(err) < 0.4  # px
            _, err_full = _matched(detected, truth[kind])
            assert np.median(err) <= np.median(err_full) + 0.02
            assert err.max() <= err_full.max() + 0.05


def test_a_prediction_a_quarter_pitch_off_is_pulled_in(tracked_views):
    """The windows reach a feature a quarter of its pitch away from where it was predicted,
    and what they find there is a feature (no false one)."""
    cam, design, views = tracked_views
    rng = np.random.default_rng(0)
    for rgb, est, truth in views:
        gray = cv2.cvtColor(rgb, cv2.COLOR_RGB2GRAY)
        exact = features_near(gray, cam, design, est.rvec, est.tvec)
        shift = rng.normal(size=3)
        shift[2] = 0.0  # across the view: a quarter pitch in the image too
        moved = est.tvec + 0.25 * design.square_mm * shift / np.linalg.norm(shift)
        off = features_near(gray, cam, design, est.rvec, moved)
        for kind, found, reference in (("dot", off.dots, exact.dots),
                                       ("vertex", off.vertices, exact.vertices)):
            assert _matched(found, truth[kind], 0.7)[0].all()
            again, dist = _matched(reference, found, 0.05)
            assert again.mean() >= 0.75


def test_nothing_is_found_where_there_is_no_marker(tracked_views):
    cam, design, views = tracked_views
    rgb, est, _ = views[0]
    tissue = np.full_like(rgb, (150, 70, 60))
    gray = cv2.cvtColor(tissue, cv2.COLOR_RGB2GRAY)
    empty = features_near(gray, cam, design, est.rvec, est.tvec)
    assert len(empty.dots) == 0 and len(empty.vertices) == 0


def _window_with_black_dot(size: int = 61) -> np.ndarray:
    img = np.full((size, size), 250.0, np.float32)
    img[-7:] = 45.0  # dark tissue beyond the marker's edge
    cv2.circle(img, (8, 8), 5, 30.0, -1)  # a black dot of the marker in the same window
    return img


def test_a_vertex_of_squares_lit_grey_is_a_vertex_and_a_highlight_is_not():
    """Squares lit from the side are grey beside the black dots; a highlight along a shiny
    instrument is point-symmetric too, but bright where the ring's centre crosses it."""
    from radioguide.tracking.refine import _point_symmetric

    c = 30
    vertex = _window_with_black_dot()
    vertex[c:, :c] = 135.0  # two grey squares meeting at (c, c)
    vertex[:c, c:] = 135.0
    vertex[:8, :20] = 250.0
    cv2.circle(vertex, (8, 8), 5, 30.0, -1)
    vertex[-7:] = 45.0
    highlight = _window_with_black_dot()
    highlight[:, 20:] = 110.0  # a grey instrument with a bright line along it, through (c, c)
    cv2.line(highlight, (0, 2 * c), (2 * c, 0), 250.0, 3)
    for img in (vertex, highlight):
        img[:] = cv2.GaussianBlur(img, (0, 0), 0.8)
    pts = np.array([[c - 0.5, c - 0.5]])
    assert _point_symmetric(vertex, pts, 5.0).all()
    assert not _point_symmetric(highlight, np.array([[c, c]], float), 5.0).any()

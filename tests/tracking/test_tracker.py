from dataclasses import replace

import cv2
import numpy as np
import pytest

from radioguide.marker import MarkerDesign
from radioguide.sim import Renderer, Scene, SceneConfig, random_poses
from radioguide.sim.motion import PoseRanges
from radioguide.tracking import MarkerPoser, ProbeTracker


@pytest.fixture(scope="module")
def marker_scene():
    scene = Scene(replace(SceneConfig(seed=3, probe_variant="marker")))
    return scene, Renderer(scene), MarkerDesign.for_working_range()


def _errors(res, truth):
    tip = np.linalg.norm(res.tip_mm - truth.tip_mm)
    ang = np.degrees(np.arccos(np.clip(res.axis_dir @ truth.axis_dir, -1.0, 1.0)))
    return tip, ang


def test_pose_against_phantom_truth_at_100mm(marker_scene):
    scene, renderer, design = marker_scene
    poses = random_poses(scene, 10, np.random.default_rng(21),
                         PoseRanges(camera_distance_mm=(90.0, 110.0)))
    tips, angs = [], []
    for i, pose in enumerate(poses):
        frame = renderer.render_frame(pose, seed=i)
        res = ProbeTracker(scene.rig.left, design).process(frame.left.rgb)
        if res.detected:
            assert res.tracked_by == "detection"
            assert res.n_features >= 6 and 0 < res.quality <= 1 and res.reproj_err_px < 2
            tip, ang = _errors(res, frame.truth)
            tips.append(tip)
            angs.append(ang)
    assert len(tips) >= 6
    assert np.median(tips) < 0.5 and np.median(angs) < 0.5
    assert max(tips) < 2.0  # no wrong labelling reported as a detection


def test_lost_probe_is_a_result_not_an_error(marker_scene):
    scene, renderer, design = marker_scene
    tracker = ProbeTracker(scene.rig.left, design)
    h, w = scene.rig.left.height, scene.rig.left.width
    rng = np.random.default_rng(0)
    for img in (np.zeros((h, w, 3), np.uint8), np.full((h, w, 3), 255, np.uint8),
                rng.integers(0, 256, (h, w, 3), dtype=np.uint8)):
        res = tracker.process(img)
        assert not res.detected and res.tracked_by == "none" and res.quality == 0.0
        assert np.isnan(res.T_cam_probe).all() and np.isnan(res.reproj_err_px)
    plain = Scene(SceneConfig(seed=3, probe_variant="plain"))
    pose = random_poses(plain, 1, np.random.default_rng(1))[0]
    frame = Renderer(plain).render_frame(pose, seed=0)
    assert not ProbeTracker(plain.rig.left, design).process(frame.left.rgb).detected


def test_fast_path_keeps_the_pose_when_the_stripe_is_hidden(marker_scene):
    scene, renderer, design = marker_scene
    poses = random_poses(scene, 8, np.random.default_rng(21),
                         PoseRanges(camera_distance_mm=(90.0, 110.0)))
    for pose in poses:
        tracker = ProbeTracker(scene.rig.left, design)
        if not tracker.process(renderer.render_frame(pose, seed=0).left.rgb).detected:
            continue
        second = renderer.render_frame(pose, seed=1)  # same pose, new sensor noise
        img = second.left.rgb.copy()
        green = (img[..., 1].astype(int) - np.maximum(img[..., 0], img[..., 2])) > 30
        img[green] = (60, 60, 60)  # the stripe is smudged: only the probe's ends orient it
        for own in (design, replace(design, face_code=False)):
            fresh = ProbeTracker(scene.rig.left, own).process(img)
            # from a face ring or the front end beyond the stripe, which need no stripe
            assert not fresh.detected or _errors(fresh, second.truth)[0] < 1.0
        res = tracker.process(img)  # but the last pose labels the features
        assert res.detected and res.tracked_by == "detection"
        tip, ang = _errors(res, second.truth)
        assert tip < 1.0 and ang < 1.0
        return
    pytest.fail("no pose was detected in the first frame")


def test_optical_flow_carries_the_pose_when_detection_fails(marker_scene, monkeypatch):
    import radioguide.tracking.identify as identify_module
    import radioguide.tracking.tracker as tracker_module
    from radioguide.tracking.detect import detect_features

    scene, renderer, design = marker_scene
    poses = random_poses(scene, 8, np.random.default_rng(21),
                         PoseRanges(camera_distance_mm=(90.0, 110.0)))
    for pose in poses:
        tracker = ProbeTracker(scene.rig.left, design)
        if not tracker.process(renderer.render_frame(pose, seed=0).left.rgb).detected:
            continue
        second = renderer.render_frame(pose, seed=1)
        # the detector finds nothing (glare, smudge): only optical flow can answer
        for module in (tracker_module, identify_module):
            monkeypatch.setattr(module, "detect_features",
                                lambda rgb, roi=None, params=None: detect_features(
                                    np.zeros_like(rgb), roi, params))
        res = tracker.process(second.left.rgb)
        assert res.detected and res.tracked_by == "optical_flow"
        tip, ang = _errors(res, second.truth)
        assert tip < 1.0 and ang < 1.0
        no_flow = ProbeTracker(scene.rig.left, design, use_optical_flow=False)
        monkeypatch.undo()
        no_flow.process(renderer.render_frame(pose, seed=0).left.rgb)
        for module in (tracker_module, identify_module):
            monkeypatch.setattr(module, "detect_features",
                                lambda rgb, roi=None, params=None: detect_features(
                                    np.zeros_like(rgb), roi, params))
        assert not no_flow.process(second.left.rgb).detected
        return
    pytest.fail("no pose was detected in the first frame")


def test_stereo_refinement_is_at_least_as_accurate(marker_scene):
    from radioguide.tracking import StereoProbeTracker

    scene, renderer, design = marker_scene
    poses = random_poses(scene, 10, np.random.default_rng(8),
                         PoseRanges(camera_distance_mm=(90.0, 130.0)))
    mono, stereo = [], []
    for i, pose in enumerate(poses):
        frame = renderer.render_frame(pose, seed=i)
        m = ProbeTracker(scene.rig.left, design).process(frame.left.rgb)
        s = StereoProbeTracker(scene.rig, design).process(frame.left.rgb, frame.right.rgb)
        if m.detected and s.detected:
            assert s.n_features >= m.n_features
            mono.append(_errors(m, frame.truth)[0])
            stereo.append(_errors(s, frame.truth)[0])
    assert len(mono) >= 5
    assert np.mean(stereo) <= np.mean(mono) * 1.05 and np.mean(stereo) < 0.5


def test_stereo_uses_the_right_view_only_when_the_left_pose_is_loose(marker_scene):
    """The right view joins when the left pose's first-order spread exceeds the thresholds."""
    from radioguide.tracking import StereoProbeTracker
    from radioguide.tracking.pose import pose_spread

    scene, renderer, design = marker_scene
    poses = random_poses(scene, 8, np.random.default_rng(11),
                         PoseRanges(camera_distance_mm=(60.0, 200.0)))
    used = []
    for i, pose in enumerate(poses):
        frame = renderer.render_frame(pose, seed=i)
        mono = ProbeTracker(scene.rig.left, design)
        m = mono.process(frame.left.rgb)
        if not m.detected:
            continue
        axis_sd, tip_sd = pose_spread(scene.rig.left, mono.last_estimate)
        loose = axis_sd > 0.5 or tip_sd > 0.25
        s = StereoProbeTracker(scene.rig, design, axis_spread_deg=0.5, tip_spread_mm=0.25
                               ).process(frame.left.rgb, frame.right.rgb)
        assert s.detected
        assert (s.n_features > m.n_features) == loose  # both views' features when loose
        both = StereoProbeTracker(scene.rig, design, axis_spread_deg=0.0, tip_spread_mm=0.0
                                  ).process(frame.left.rgb, frame.right.rgb)
        assert both.n_features > m.n_features  # thresholds of 0: always both views
        used.append(loose)
    assert len(used) >= 5 and any(used) and not all(used)


def test_printed_marker_under_other_light_and_background(tmp_path):
    """A marker written by `marker print` (other sizes), rendered by the phantom from its
    marker.json under dimmer fixed exposure and another tissue, is tracked."""
    from radioguide.marker import load_marker, write_marker
    from radioguide.sim import RenderSettings

    design = MarkerDesign.for_working_range(far_mm=160.0, n_lines=8)
    path = write_marker(design, tmp_path)
    cfg = SceneConfig(seed=11, probe_variant="marker", marker_path=str(path),
                      render=RenderSettings(exposure=None, auto_exposure_target=0.09,
                                            read_noise=0.008))
    scene = Scene(cfg)
    renderer = Renderer(scene)
    loaded = load_marker(path).design
    poses = random_poses(scene, 8, np.random.default_rng(4),
                         PoseRanges(camera_distance_mm=(80.0, 120.0)))
    errs = []
    for i, pose in enumerate(poses):
        frame = renderer.render_frame(pose, seed=i)
        res = ProbeTracker(scene.rig.left, loaded).process(frame.left.rgb)
        if res.detected:
            errs.append(_errors(res, frame.truth)[0])
    assert len(errs) >= 4 and np.median(errs) < 0.5 and max(errs) < 2.0


def test_blur_glare_and_half_out_of_view_are_handled(marker_scene):
    import cv2

    scene, renderer, design = marker_scene
    pose = random_poses(scene, 1, np.random.default_rng(21),
                        PoseRanges(camera_distance_mm=(90.0, 110.0)))[0]
    frame = renderer.render_frame(pose, seed=0)
    img = frame.left.rgb
    tip = frame.truth.tip_px["left"]
    glare = img.copy()
    cv2.circle(glare, (round(tip[0]), round(tip[1])), 40, (255, 255, 255), -1)
    shifted = np.zeros_like(img)
    dx = int(img.shape[1] - tip[0])  # move the tip to the right border: half the probe is out
    if dx > 0:
        shifted[:, dx:] = img[:, : img.shape[1] - dx]
    variants = {"blur": cv2.GaussianBlur(img, (0, 0), 4.0), "glare": glare, "half out": shifted,
                "tiny": img[:20, :20].copy()}
    for name, variant in variants.items():
        res = ProbeTracker(scene.rig.left, design).process(np.ascontiguousarray(variant))
        assert 0.0 <= res.quality <= 1.0, name
        if res.detected:
            assert np.all(np.isfinite(res.T_cam_probe)) and res.reproj_err_px < 2.0, name
        else:
            assert np.isnan(res.T_cam_probe).all(), name


def test_a_followed_pose_that_slid_into_the_wrong_solution_is_dropped():
    """Demo seed 1, frames 20-40 (640 x 512, the probe 100 mm away, two lines in view).

    Followed from frame to frame, the stereo pose slid into the wrong one of two near-planar
    solutions at frame 28 (19 degrees off, 0.75 px) and stayed there to frame 56, fitting
    at 1-2.5 px; a followed pose fitting worse than a fresh identification must give way.
    """
    from radioguide.geometry.se3 import invert_transform
    from radioguide.sim import LaparoscopeConfig, sweep_trajectory
    from radioguide.tracking import StereoProbeTracker

    scene = Scene(SceneConfig(seed=1, probe_variant="marker",
                              laparoscope=LaparoscopeConfig(width=640, height=512)))
    poses = sweep_trajectory(scene, 200, np.random.default_rng([1, 5]), fps=25.0,
                             camera_distance_mm=100.0)
    renderer = Renderer(scene)
    tracker = StereoProbeTracker(scene.rig, MarkerDesign.for_working_range())
    errors = []
    for i in range(20, 41):
        frame = renderer.render_frame(poses[i], seed=i)
        res = tracker.process(frame.left.rgb, frame.right.rgb)
        assert res.detected
        T = invert_transform(poses[i].T_tissue_cam) @ poses[i].T_tissue_probe
        errors.append(np.degrees(np.arccos(np.clip(T[:3, 2] @ res.axis_dir, -1.0, 1.0))))
    assert max(errors) < 3.0


def test_a_probe_seen_18_degrees_from_end_on_is_posed():
    """Nearly end-on the marker's lines foreshorten (the axial pitch ~5 px at 100 mm): the
    dots must still pass the white-ring test against their close neighbours."""
    from radioguide.phantom.scenarios import camera_frame_pose, pose_in_view
    from radioguide.sim import LaparoscopeConfig

    scene = Scene(SceneConfig(seed=0, probe_variant="marker",
                              laparoscope=LaparoscopeConfig(width=1280, height=1024)))
    renderer, design = Renderer(scene), MarkerDesign.for_working_range()
    for k, yaw in enumerate((72.0, 252.0)):  # tip towards the camera, then the back
        frame = renderer.render_frame(
            pose_in_view(scene, camera_frame_pose(100.0, yaw=np.deg2rad(yaw))), seed=k)
        res = ProbeTracker(scene.rig.left, design, use_optical_flow=False).process(
            frame.left.rgb)
        assert res.detected and res.pattern == "both"
        tip, ang = _errors(res, frame.truth)
        assert tip < 1.0 and ang < 1.0


def test_frames_dropped_by_a_live_session_keep_the_fast_path(monkeypatch):
    """Every 4th frame of a sweep (a session that fell behind): followed, not searched anew."""
    import radioguide.tracking.identify as identify_module
    from radioguide.sim import LaparoscopeConfig, sweep_trajectory

    scene = Scene(SceneConfig(seed=3, probe_variant="marker",
                              laparoscope=LaparoscopeConfig(width=640, height=512)))
    renderer, design = Renderer(scene), MarkerDesign.for_working_range()
    poses = sweep_trajectory(scene, 100, np.random.default_rng(4))[::4]
    frames = [renderer.render_frame(p, seed=i) for i, p in enumerate(poses)]
    searches = []
    identify = identify_module.estimate_unit_pose
    monkeypatch.setattr(identify_module, "estimate_unit_pose",
                        lambda *a, **k: searches.append(1) or identify(*a, **k))
    for flow in (True, False):
        tracker = ProbeTracker(scene.rig.left, design, use_optical_flow=flow)
        tips = []
        for i, frame in enumerate(frames):
            res = tracker.process(frame.left.rgb, time_s=4 * i / 25.0)
            tips.append(_errors(res, frame.truth)[0] if res.detected else np.inf)
            if i == 0:
                searches.clear()
        if flow:  # the features followed by optical flow start the fast path
            assert not searches
            assert max(tips) < 2.5 and np.median(tips) < 1.0
        else:  # the prediction alone falls behind: labellings searched again and again
            assert len(searches) > len(frames) // 2


def test_a_pose_slid_by_a_row_along_the_axis_is_not_kept(marker_scene, monkeypatch):
    """After dropped frames the predicted pose can be a whole row off along the axis: every
    feature then matches its neighbour and the pose fits as well, but the green stripe is not
    where that pose puts it, and the features are labelled anew."""
    import radioguide.tracking.identify as identify_module
    import radioguide.tracking.tracker as tracker_module

    scene, renderer, design = marker_scene
    poses = random_poses(scene, 6, np.random.default_rng(21),
                         PoseRanges(camera_distance_mm=(90.0, 110.0)))
    for stripe_checked in (True, False):
        if not stripe_checked:  # without the check the slid labels are kept
            for module in (tracker_module, identify_module):
                monkeypatch.setattr(module, "stripe_score", lambda *a: 1.0)
        errors = []
        for i, pose in enumerate(poses):
            frame = renderer.render_frame(pose, seed=i)
            tracker = ProbeTracker(scene.rig.left, design)
            if not tracker.process(frame.left.rgb).detected:
                continue
            last = tracker.last_estimate
            R, _ = cv2.Rodrigues(last.rvec)
            slid = replace(last, tvec=last.tvec + design.square_mm * R[:, 2])  # one row
            tracker._last, tracker._prev = slid, slid
            res = tracker.process(renderer.render_frame(pose, seed=i + 10).left.rgb)
            errors.append(_errors(res, frame.truth)[0] if res.detected else np.inf)
        assert len(errors) >= 3
        if stripe_checked:
            assert max(errors) < 1.0
        else:
            assert np.median(errors) > 1.0


def test_a_motion_streak_is_taken_off_before_the_features_are_found(marker_scene, monkeypatch):
    """A probe moving at 100 mm/s (the phantom's moderate motion blur: a 1.2 mm streak, two
    thirds of a checker square) hides most vertices and dots from the detectors; the tracker
    finds the streak in the cepstrum, removes it and detects the features where they are."""
    from radioguide.sim.degrade import Degradations, Degrader
    from radioguide.tracking.detect import DetectorParams

    scene, renderer, design = marker_scene
    poses = random_poses(scene, 8, np.random.default_rng(5),
                         PoseRanges(camera_distance_mm=(60.0, 120.0)))
    images, truths = [], []
    for i, pose in enumerate(poses):
        frame = renderer.render_frame(pose, seed=i)
        images.append(Degrader(scene, Degradations.only("motion_blur", "moderate", seed=i))
                      .apply(frame, "left", i))
        truths.append(frame.truth)

    def tips(params=None):
        found = []
        for image, truth in zip(images, truths, strict=True):
            res = ProbeTracker(scene.rig.left, design, params).process(image)
            if res.detected:
                found.append(_errors(res, truth)[0])
        return found

    streak_only = tips(DetectorParams(wide_chess_radii=()))  # no second, wide-ring search
    both = tips()
    monkeypatch.setattr(MarkerPoser, "from_blurred", lambda self, rgb: None)
    neither = tips()
    # measured: 7 of 8 found with the streak taken off (tips 0.17-0.75 mm), the same 7 with
    # the wide ring beside it (0.17-1.18 mm), 2 of 8 with neither
    assert len(streak_only) >= 6 and len(streak_only) >= len(neither) + 3
    assert max(streak_only) < 1.0
    assert len(both) >= len(streak_only) and max(both) < 1.5


def _paint_band(rgb, camera, T, z_from_mm, z_to_mm, radius_mm, colour=(118, 118, 122)):
    """Paint the image of the probe's section between two depths behind its front face (a
    grasper's jaws across it): the convex hull of that section's projected points."""
    phi = np.linspace(0, 2 * np.pi, 64, endpoint=False)
    pts = np.array([[radius_mm * np.cos(p), radius_mm * np.sin(p), -z]
                    for z in np.linspace(z_from_mm, z_to_mm, 8) for p in phi])
    uv = camera.project(pts @ T[:3, :3].T + T[:3, 3])
    cv2.fillConvexPoly(rgb, cv2.convexHull(np.round(uv).astype(np.int32)), colour)


def test_the_stripe_under_the_jaws_is_replaced_by_the_front_end(marker_scene, monkeypatch):
    """Jaws over the green stripe and the back rows out of sight leave the labelling free to
    slide by rows along the axis; the probe's front end beyond the jaws fixes it."""
    import radioguide.tracking.identify as identify_module

    scene, renderer, design = marker_scene
    cam = scene.rig.left
    poses = random_poses(scene, 16, np.random.default_rng(12),
                         PoseRanges(camera_distance_mm=(70.0, 140.0)))
    images, truths = [], []
    for i, pose in enumerate(poses):
        frame = renderer.render_frame(pose, seed=i)
        rgb = frame.left.rgb.copy()
        T = frame.truth.T_cam_probe
        _paint_band(rgb, cam, T, design.z_near_mm - 0.4,
                    design.z_near_mm + design.stripe_mm + 0.4, design.radius_mm + 0.3)
        _paint_band(rgb, cam, T, design.row_depth(6) - 0.5 * design.square_mm,
                    design.z_far_mm + 2.0, design.radius_mm + 0.3)
        images.append(rgb)
        truths.append(frame.truth)

    def tips():
        found = []
        for rgb, truth in zip(images, truths, strict=True):
            res = ProbeTracker(cam, design, use_optical_flow=False).process(rgb)
            found.append(_errors(res, truth)[0] if res.detected else np.inf)
        return np.array(found)

    with_end = tips()
    monkeypatch.setattr(identify_module, "shift_by_tip_end", lambda *a: None)
    without = tips()
    # measured: 8 of 16 posed (tips 0.02-0.25 mm) with the front end, 2 without
    assert np.sum(with_end < 1.0) >= max(6, np.sum(without < 1.0) + 4)
    assert np.all((with_end < 1.0) | ~np.isfinite(with_end))  # no pose slid by a row


def test_a_line_with_two_features_beside_it_is_posed(marker_scene, monkeypatch):
    """A far probe's dots lost to a streak or smoke leave its vertex line and a dot or two
    beside it: one line alone is collinear and poses nothing, two features beside it span
    the unit's plane."""
    import radioguide.tracking.identify as identify_module
    from radioguide.tracking.detect import detect_features

    scene, renderer, design = marker_scene
    cam = scene.rig.left
    poses = random_poses(scene, 8, np.random.default_rng(30),
                         PoseRanges(camera_distance_mm=(80.0, 140.0)))
    tried, tips, alone = 0, [], []
    for i, pose in enumerate(poses):
        frame = renderer.render_frame(pose, seed=i)
        tracker = ProbeTracker(cam, design, use_optical_flow=False)
        if not tracker.process(frame.left.rgb).detected:
            continue
        est = tracker.last_estimate
        line = np.round(np.arctan2(est.model_points[:, 1], est.model_points[:, 0])
                        * design.n_lines / (2 * np.pi) - 0.5).astype(int) % design.n_lines
        detected = detect_features(frame.left.rgb)
        for k in sorted(set(line[est.kinds == "vertex"])):
            beside = [j for j in ((k + 1) % design.n_lines, (k - 1) % design.n_lines)
                      if np.sum((line == j) & (est.kinds == "dot")) >= 2]
            if np.sum(line == k) < 6 or not beside:
                continue
            tried += 1  # the vertex line and two dots of a dot line beside it
            det = replace(detected, dots=est.image_points[line == beside[0]][:2],
                          dot_sizes=np.full(2, 4.0), vertices=est.image_points[line == k])
            found = MarkerPoser(cam, design).from_lines(det, frame.left.rgb)
            if found is not None:
                tips.append(float(np.linalg.norm(found.tvec - frame.truth.T_cam_probe[:3, 3])))
            with monkeypatch.context() as m:  # the line alone
                m.setattr(identify_module, "units_beside_pairs", lambda *a: [])
                alone.append(MarkerPoser(cam, design).from_lines(det, frame.left.rgb))
    # measured: 9 of 10 posed, tips 0.06-0.52 mm; none of the 10 without the two dots' unit
    assert tried >= 8 and len(tips) >= tried - 2 and max(tips) < 1.5
    assert all(a is None for a in alone)



def _cropped_view(name: str):  # noqa: ANN202
    """A cropped bench view from ``tests/data``: (rgb, its camera, the true T_cam_probe)."""
    import json
    from pathlib import Path

    from radioguide.geometry.camera import PinholeCamera

    data = Path(__file__).parents[1] / "data"
    meta = json.loads((data / f"{name}.json").read_text())
    rgb = cv2.imread(str(data / f"{name}.png"))[..., ::-1].copy()
    cam = PinholeCamera(K=np.array(meta["K"]), width=meta["width"], height=meta["height"])
    return rgb, cam, np.array(meta["T_cam_probe"])


def test_a_streak_found_too_long_is_tried_shorter(monkeypatch):
    """Richardson-Lucy with too long a streak rings over the features; the cepstrum finds
    streaks a few per cent long, more under a camera shake or along the pattern's pitch, so
    a streak 0.8 times as long is tried too (its pose must find 80 % of the features it
    expects, with the stripe confirmed)."""
    import radioguide.tracking.identify as identify_module

    rgb, cam, T = _cropped_view("streak_far_view51")
    design = MarkerDesign.for_working_range()
    res = ProbeTracker(cam, design, use_optical_flow=False).process(rgb)
    assert res.detected and np.linalg.norm(res.tip_mm - T[:3, 3]) < 2.5  # measured 1.92 mm
    monkeypatch.setattr(identify_module, "_STREAK_SCALES", (1.0,))
    assert not ProbeTracker(cam, design, use_optical_flow=False).process(rgb).detected


def test_a_streaked_face_ring_is_posed_despite_the_vertices_between_its_dots(monkeypatch):
    """Far off under a streak, ChESS answers between two neighbouring dots of an end face's
    ring, in any direction (the test against it holds only along the lines), and the dots
    beside those "vertices" are dropped as checker squares: the ring is searched among every
    dark spot enclosed by marker white (``Detections.enclosed_dots``)."""
    from radioguide.tracking.detect import Detections, detect_features

    rgb, cam, T = _cropped_view("ring_streak_view50")
    design = MarkerDesign.for_working_range()
    det = detect_features(rgb)
    assert len(det.enclosed_dots) > len(det.dots)  # dots beside a vertex, kept for the rings
    res = ProbeTracker(cam, design, use_optical_flow=False).process(rgb)
    assert res.detected and res.pattern == "dots"
    assert np.linalg.norm(res.tip_mm - T[:3, 3]) < 1.5  # measured 0.15 mm
    # on the features as detected (the streak's removal finds this view too, another way)
    assert MarkerPoser(cam, design).from_detections(det, rgb) is not None
    monkeypatch.setattr(Detections, "ring_pool", lambda self: (self.dots, self.dot_sizes))
    assert MarkerPoser(cam, design).from_detections(det, rgb) is None


def test_the_body_beside_a_defocused_back_face_tells_its_mirrored_poses_apart(monkeypatch):
    """A defocused cable over the back face is paler: on this far view it alone separates the
    ring's two mirrored IPPE poses by less than the margin asked for. The body beside the face,
    probe for the right pose and tissue for its mirror, does."""
    import radioguide.tracking.face as face_module

    rgb, cam, T = _cropped_view("back_face_defocus_view50")
    design = MarkerDesign.for_working_range()
    res = ProbeTracker(cam, design, use_optical_flow=False).process(rgb)
    assert res.detected and res.pattern == "dots"
    assert np.linalg.norm(res.tip_mm - T[:3, 3]) < 1.5  # measured 0.25 mm

    back_evidence = face_module._back_evidence
    monkeypatch.setattr(face_module, "_back_evidence",
                        lambda *args: back_evidence(*args[:-1], with_body=False))
    assert not ProbeTracker(cam, design, use_optical_flow=False).process(rgb).detected


def test_a_unit_is_posed_at_every_row_shift_when_nothing_else_fits(monkeypatch):
    """Far off under glare, the row shifts of a unit posed are those whose homography is
    nearly a rotation's; one feature off its place can leave the right one out. When neither
    the lines nor a face give a pose, every shift is posed, kept only with the stripe clearly
    confirmed."""
    import radioguide.tracking.identify as identify_module

    rgb, cam, T = _cropped_view("glare_far_view41")
    design = MarkerDesign.for_working_range()
    res = ProbeTracker(cam, design, use_optical_flow=False).process(rgb)
    assert res.detected and np.linalg.norm(res.tip_mm - T[:3, 3]) < 2.0  # measured 1.09 mm
    monkeypatch.setattr(identify_module, "_EVERY_SHIFT_MIN_STRIPE", 2.0)  # none can pass
    assert not ProbeTracker(cam, design, use_optical_flow=False).process(rgb).detected


def test_the_streak_is_taken_off_a_window_wider_than_the_marker():
    """Richardson-Lucy spoils the edge of the window it restores, and the features of a far
    streaked marker lie near its white region's edge: the window reaches a margin and one
    streak beyond (with the window the region alone, as before 2ec4495, nothing is found)."""
    rgb, cam, T = _cropped_view("streak_far_view46")
    res = ProbeTracker(cam, MarkerDesign.for_working_range(), use_optical_flow=False).process(rgb)
    assert res.detected and np.linalg.norm(res.tip_mm - T[:3, 3]) < 2.5  # measured 1.32 mm

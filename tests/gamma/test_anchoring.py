import numpy as np

from radioguide.gamma.anchoring import FrameAnchor
from radioguide.geometry.se3 import invert_transform, rotation_angle
from radioguide.phantom.two_sites import TwoSiteConfig, two_site_poses
from radioguide.sim import LaparoscopeConfig, Renderer, Scene, SceneConfig, sweep_trajectory
from radioguide.surface import SurfaceEstimate


def test_frames_register_to_the_reference_view():
    scene = Scene(SceneConfig(seed=0, probe_variant="marker",
                              laparoscope=LaparoscopeConfig(width=640, height=512)))
    renderer = Renderer(scene)
    poses = sweep_trajectory(scene, 100, np.random.default_rng(0), camera_motion_mm=10.0)
    ref = renderer.render_frame(poses[0], seed=0)
    anchor = FrameAnchor(ref.left.rgb, SurfaceEstimate(ref.left.depth, scene.rig.left, "truth"),
                         ref.left.part == 1)
    moved = []
    for i in (30, 99):
        f = renderer.render_frame(poses[i], seed=i)
        T = anchor.register(f.left.rgb, f.left.part >= 2)  # the instruments left out
        T_true = invert_transform(poses[0].T_tissue_cam) @ poses[i].T_tissue_cam
        moved.append(np.linalg.norm(T_true[:3, 3]))
        assert T is not None
        assert np.linalg.norm(T[:3, 3] - T_true[:3, 3]) < 1.0
        assert np.degrees(rotation_angle(T[:3, :3].T @ T_true[:3, :3])) < 0.5
    assert max(moved) > 8.0  # the camera really moved
    blank = np.zeros_like(ref.left.rgb)
    assert anchor.register(blank) is None  # nothing to match: lost, not a wrong pose


def test_a_keyframe_keeps_the_registration_as_the_camera_drifts_away():
    """30 mm of drift: frame 75 matches the reference weakly (45 inliers in a strip of it);
    with frame 50 as a keyframe (registered itself, so it carries its own error) it matches
    with far more inliers and puts the tissue 100 mm in front within 1 mm (the camera centre
    moves more: without the frame's own depth a strip leaves its tilt and shift loose)."""
    scene = Scene(SceneConfig(seed=0, probe_variant="marker",
                              laparoscope=LaparoscopeConfig(width=640, height=512)))
    renderer = Renderer(scene)
    poses = sweep_trajectory(scene, 100, np.random.default_rng(0), camera_motion_mm=30.0)
    frames = {i: renderer.render_frame(poses[i], seed=i) for i in (0, 50, 75)}

    def truth(f):
        return SurfaceEstimate(f.left.depth, scene.rig.left, "truth")

    def error(T, i):  # at a tissue point 100 mm in front of the camera
        T_true = invert_transform(poses[0].T_tissue_cam) @ poses[i].T_tissue_cam
        p = np.array([0.0, 0.0, 100.0, 1.0])
        return np.linalg.norm((T @ p - T_true @ p)[:3])

    anchor = FrameAnchor(frames[0].left.rgb, truth(frames[0]), frames[0].left.part == 1)
    anchor.register(frames[75].left.rgb, frames[75].left.part >= 2)
    alone = anchor.last_inliers
    T_mid = anchor.register(frames[50].left.rgb, frames[50].left.part >= 2)
    assert T_mid is not None and error(T_mid, 50) < 1.0
    assert anchor.add_view(frames[50].left.rgb, truth(frames[50]), T_mid,
                           frames[50].left.part == 1) > 200
    T_kf = anchor.register(frames[75].left.rgb, frames[75].left.part >= 2)
    assert T_kf is not None and anchor.last_inliers > 2 * alone
    assert error(T_kf, 75) < 1.0


def test_the_frames_own_depth_steadies_a_pose_the_reprojections_leave_loose():
    """The map known only in a strip of the view (as after a pan, the last keyframe's tissue
    at one side), its points and the frame's depth with stereo-like noise (1 % of the depth):
    the reprojections of a strip leave the pose's tilt and its shift nearly interchangeable,
    and the frame's own depth in the fit pins it nearer the truth (here 1.31 -> 1.05 mm mean
    at a tissue point 100 mm in front; with the whole view known both give 0.33 mm)."""
    scene = Scene(SceneConfig(seed=0, probe_variant="marker",
                              laparoscope=LaparoscopeConfig(width=640, height=512)))
    renderer = Renderer(scene)
    poses = sweep_trajectory(scene, 100, np.random.default_rng(0), camera_motion_mm=20.0)
    rng = np.random.default_rng(5)

    def noisy(frame):
        z = frame.left.depth
        return SurfaceEstimate((z * (1.0 + 0.01 * rng.standard_normal(z.shape))).astype(
            np.float32), scene.rig.left, "noisy")

    ref = renderer.render_frame(poses[0], seed=0)
    ref_surface = noisy(ref)  # the same map for both
    strip = np.zeros(ref.left.part.shape, bool)
    strip[:strip.shape[0] // 3] = True  # the top third of the reference view
    p = np.array([0.0, 0.0, 100.0, 1.0])
    errors: dict[bool, list[float]] = {False: [], True: []}
    for i in (25, 50, 75, 99):
        f = renderer.render_frame(poses[i], seed=i)
        T_true = invert_transform(poses[0].T_tissue_cam) @ poses[i].T_tissue_cam
        own = noisy(f)
        for with_depth in (False, True):
            anchor = FrameAnchor(ref.left.rgb, ref_surface, (ref.left.part == 1) & strip,
                                 depth_sigma=0.01)
            T = anchor.register(f.left.rgb, f.left.part >= 2, own if with_depth else None)
            assert T is not None
            errors[with_depth].append(float(np.linalg.norm((T @ p - T_true @ p)[:3])))
    assert np.mean(errors[True]) < 0.9 * np.mean(errors[False]), errors


def test_low_contrast_tissue_gives_enough_corners_to_follow_a_pan():
    """Seed 4's tissue is low in contrast: with ORB's default FAST threshold (20) its reference
    view has under a hundred tissue corners (the probe's marker takes the rest) and a frame
    24 mm into the pan is lost; the anchor's threshold (5) fills the budget and registers it."""
    scene = Scene(SceneConfig(seed=4, probe_variant="marker",
                              laparoscope=LaparoscopeConfig(width=480, height=384)))
    renderer = Renderer(scene)
    poses, _, _ = two_site_poses(scene, TwoSiteConfig(seed=4))
    ref, moved = (renderer.render_frame(poses[i], seed=i) for i in (0, 130))
    surface = SurfaceEstimate(ref.left.depth, scene.rig.left, "truth")
    T_true = invert_transform(poses[0].T_tissue_cam) @ poses[130].T_tissue_cam
    assert np.linalg.norm(T_true[:3, 3]) > 20.0  # the camera really moved
    default = FrameAnchor(ref.left.rgb, surface, ref.left.part == 1)
    orb_default = FrameAnchor(ref.left.rgb, surface, ref.left.part == 1, fast_threshold=20)
    assert orb_default.n_features < 150 < 900 < default.n_features
    assert orb_default.register(moved.left.rgb, moved.left.part >= 2) is None
    T = default.register(moved.left.rgb, moved.left.part >= 2)
    assert T is not None and default.last_inliers > 100
    assert np.linalg.norm(T[:3, 3] - T_true[:3, 3]) < 1.0
    assert np.degrees(rotation_angle(T[:3, :3].T @ T_true[:3, :3])) < 0.5

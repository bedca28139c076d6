import cv2
import numpy as np
import pytest

from radioguide.geometry.se3 import make_transform, rotation_x, rotation_y
from radioguide.marker import MarkerDesign, write_marker
from radioguide.phantom.scenarios import camera_frame_pose, pose_in_view
from radioguide.sim import LaparoscopeConfig, Renderer, Scene, SceneConfig
from radioguide.tracking import ProbeTracker, StereoProbeTracker
from radioguide.tracking.face import estimate_face_pose, face_rings


def _errors(T, T_true):
    tip = np.linalg.norm(T[:3, 3] - T_true[:3, 3])
    ang = np.degrees(np.arccos(np.clip(T[:3, 2] @ T_true[:3, 2], -1.0, 1.0)))
    return tip, ang


def _scene(**kw):
    return Scene(SceneConfig(seed=0, probe_variant="marker",
                             laparoscope=LaparoscopeConfig(width=1280, height=1024), **kw))


def test_a_probe_seen_nearly_end_on_is_posed_from_its_faces(tmp_path):
    """6 degrees from end-on the lines have foreshortened to nothing: the face rings pose the
    probe, tip towards the camera (front face) and away (back face, behind the cable); the
    thesis design, without them, is lost there."""
    scene = _scene()
    renderer, design = Renderer(scene), MarkerDesign.for_working_range()
    for k, yaw in enumerate((84.0, 96.0, 264.0, 276.0)):
        frame = renderer.render_frame(
            pose_in_view(scene, camera_frame_pose(100.0, yaw=np.deg2rad(yaw))), seed=k)
        res = ProbeTracker(scene.rig.left, design, use_optical_flow=False).process(
            frame.left.rgb)
        assert res.detected and res.pattern == "dots", yaw
        tip, ang = _errors(res.T_cam_probe, frame.truth.T_cam_probe)
        # the mirrored IPPE pose would tilt the axis by ~12 degrees
        assert tip < 1.5 and ang < 2.0, (yaw, tip, ang)
        if yaw == 84.0:  # a face ring fixes no roll: stereo must not force the lines' roll on it
            both = StereoProbeTracker(scene.rig, design, use_optical_flow=False).process(
                frame.left.rgb, frame.right.rgb)
            tip, ang = _errors(both.T_cam_probe, frame.truth.T_cam_probe)
            assert both.detected and tip < 1.5 and ang < 2.0, (tip, ang)
    plain = MarkerDesign.for_working_range(face_code=False)
    thesis = _scene(marker_path=str(write_marker(plain, tmp_path)))
    frame = Renderer(thesis).render_frame(
        pose_in_view(thesis, camera_frame_pose(100.0, yaw=np.deg2rad(84.0))), seed=0)
    assert not ProbeTracker(thesis.rig.left, plain, use_optical_flow=False).process(
        frame.left.rgb).detected


@pytest.mark.parametrize("tilt_deg", [12.0, -25.0])
def test_front_face_pose_against_truth_and_solvepnp(tilt_deg):
    """Projected ring dots (noisy, shuffled, one stray dot) on tissue red with the probe's body
    painted dark where the true pose puts it: the pose is the truth, the mirrored IPPE pose is
    rejected, and cv2.solvePnP on the same correspondences agrees."""
    cam = _scene().rig.left
    design = MarkerDesign.for_working_range()
    R = rotation_y(np.pi) @ rotation_x(np.deg2rad(tilt_deg)) @ rotation_y(np.deg2rad(8.0))
    T = make_transform(R, np.array([4.0, -3.0, 110.0]))
    body = np.array([[design.radius_mm * np.cos(p), design.radius_mm * np.sin(p), z]
                     for z in (0.0, -design.body_length_mm)
                     for p in np.linspace(0, 2 * np.pi, 64, endpoint=False)])
    rgb = np.zeros((cam.height, cam.width, 3), np.uint8)
    rgb[:] = (170, 60, 50)  # tissue
    hull = cv2.convexHull(cam.project(body @ R.T + T[:3, 3]).astype(np.int32))
    cv2.fillConvexPoly(rgb, hull, (40, 40, 40))
    rng = np.random.default_rng(5)
    truth = cam.project(design.points("front_dot") @ R.T + T[:3, 3])
    dots = np.vstack([truth + rng.normal(0, 0.1, truth.shape), [[100.0, 100.0]]])
    order = rng.permutation(len(dots))
    size = design.face_dot_mm * cam.K[0, 0] / T[2, 3]
    rings = face_rings(dots[order], np.full(len(dots), size), design)
    est = estimate_face_pose(cam, design, dots[order], rings, rgb)
    assert est is not None and len(est.image_points) == design.face_dots + 1
    T_est = make_transform(cv2.Rodrigues(est.rvec)[0], est.tvec)
    tip, ang = _errors(T_est, T)
    assert tip < 0.5 and ang < 1.0
    ok, rv, tv = cv2.solvePnP(est.model_points, est.image_points, cam.K, cam.dist,
                              flags=cv2.SOLVEPNP_ITERATIVE)
    assert ok
    T_pnp = make_transform(cv2.Rodrigues(rv)[0], tv.ravel())
    tip_pnp, ang_pnp = _errors(T_est, T_pnp)
    assert tip_pnp < 0.05 and ang_pnp < 0.1

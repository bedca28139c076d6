import cv2
import numpy as np

from radioguide.geometry import axis_angle_to_matrix, invert_transform, look_at
from radioguide.geometry.camera import PinholeCamera
from radioguide.marker import MarkerDesign
from radioguide.tracking.lines import FeatureLine
from radioguide.tracking.pose import (
    dot_centroid_offsets,
    estimate_unit_pose,
    facing_cosines,
    stripe_score,
)


def _setup(seed=0):
    rng = np.random.default_rng(seed)
    cam = PinholeCamera.from_fov(1280, 1024, 70.0)
    design = MarkerDesign.for_working_range()
    # a probe 100 mm in front of the camera, seen from the side, rolled so lines 0 and 1 face it
    T_cam_probe = invert_transform(look_at([0, 0, -100.0], [0, 0, 0], [0, 1, 0]))
    R = axis_angle_to_matrix([0, np.pi / 2, 0]) @ axis_angle_to_matrix(
        [0, 0, -np.pi / 2 - design.line_angle(0) / 2 - 0.05 + rng.normal(0, 0.02)])
    T_cam_probe = np.eye(4)
    T_cam_probe[:3, :3] = R
    T_cam_probe[:3, 3] = [rng.normal(0, 5), rng.normal(0, 5), 100.0]
    return cam, design, T_cam_probe


def _project(cam, T, pts):
    return cam.project(pts @ T[:3, :3].T + T[:3, 3])


def _green_mask(cam, design, T):
    mask = np.zeros((cam.height, cam.width), np.uint8)
    phis = np.linspace(0, 2 * np.pi, 720)
    zs = -np.linspace(design.z_near_mm, design.z_near_mm + design.stripe_mm, 40)
    pts = np.array([[design.radius_mm * np.cos(p), design.radius_mm * np.sin(p), z]
                    for p in phis for z in zs])
    p_cam = pts @ T[:3, :3].T + T[:3, 3]
    normal = (pts * [1, 1, 0]) @ T[:3, :3].T
    vis = np.einsum("ij,ij->i", normal, -p_cam) > 0
    uv = np.round(cam.project(p_cam[vis])).astype(int)
    ok = (uv[:, 0] >= 0) & (uv[:, 0] < cam.width) & (uv[:, 1] >= 0) & (uv[:, 1] < cam.height)
    mask[uv[ok, 1], uv[ok, 0]] = 1
    return cv2.dilate(mask, np.ones((3, 3), np.uint8)) > 0


def _line(design, cam, T, line, rows):
    feats = [f for f in design.features() if f.line == line and f.row in rows]
    pts = _project(cam, T, np.array([f.xyz for f in feats]))
    kind = design.line_kind(line)
    return FeatureLine(kind, pts, np.array(rows) - rows[0], 0.0)


def test_unit_pose_matches_truth_and_solvepnp():
    cam, design, T = _setup()
    rows = list(range(2, 9))
    la, lb = _line(design, cam, T, 0, rows), _line(design, cam, T, 1, rows)
    est = estimate_unit_pose(cam, design, la, lb, _green_mask(cam, design, T))
    assert est is not None and est.reproj_err_px < 1e-6
    R_est, _ = cv2.Rodrigues(est.rvec)
    # the tip and the axis are fixed; roll only up to the marker's symmetry (here exact)
    np.testing.assert_allclose(est.tvec, T[:3, 3], atol=1e-6)
    np.testing.assert_allclose(R_est[:, 2], T[:3, 2], atol=1e-8)
    ok, rv, tv = cv2.solvePnP(est.model_points, est.image_points, cam.K, cam.dist,
                              flags=cv2.SOLVEPNP_ITERATIVE)
    assert ok
    np.testing.assert_allclose(tv.ravel(), est.tvec, atol=1e-6)
    assert est.stripe > 0.8


def test_row_shift_is_resolved_by_the_stripe():
    cam, design, T = _setup(seed=1)
    rows = list(range(4, 8))  # the first visible features are not row 0
    la, lb = _line(design, cam, T, 0, rows), _line(design, cam, T, 1, rows)
    est = estimate_unit_pose(cam, design, la, lb, _green_mask(cam, design, T))
    assert np.linalg.norm(est.tvec - T[:3, 3]) < 1e-6
    empty = np.zeros((cam.height, cam.width), bool)
    assert stripe_score(cam, design, est.rvec, est.tvec, empty) == 0.0


def test_noisy_points_give_small_pose_error():
    cam, design, T = _setup(seed=2)
    rng = np.random.default_rng(3)
    rows = list(range(0, 10))
    la, lb = _line(design, cam, T, 0, rows), _line(design, cam, T, 1, rows)
    la.points = la.points + rng.normal(0, 0.2, la.points.shape)
    lb.points = lb.points + rng.normal(0, 0.2, lb.points.shape)
    est = estimate_unit_pose(cam, design, la, lb, _green_mask(cam, design, T))
    R_est, _ = cv2.Rodrigues(est.rvec)
    assert np.linalg.norm(est.tvec - T[:3, 3]) < 1.0
    assert np.degrees(np.arccos(np.clip(R_est[:, 2] @ T[:3, 2], -1, 1))) < 1.0


def test_dot_centroid_offset_matches_the_centroid_of_the_rendered_dot():
    """The predicted blob centroid against the moments of a supersampled, filled dot image."""
    cam = PinholeCamera.from_fov(1280, 1024, 70.0)
    design = MarkerDesign.for_working_range()
    # near range and close to the limb, where the offset is largest
    R = axis_angle_to_matrix([0, np.pi / 2, 0]) @ axis_angle_to_matrix([0, 0, 0.3])
    rvec = cv2.Rodrigues(R)[0].ravel()
    tvec = np.array([4.0, -3.0, 45.0])
    dots = design.points("dot")
    facing = facing_cosines(dots, rvec, tvec)
    dots = dots[(facing > 0.2) & (facing < 0.6)]
    assert len(dots) >= 3
    offsets = dot_centroid_offsets(cam, design, rvec, tvec, dots)
    t = np.linspace(0, 2 * np.pi, 720, endpoint=False)
    rho, r = design.dot_diameter_mm / 2, design.radius_mm
    scale = 16  # supersampling of the reference rasterisation
    for centre, offset in zip(dots, offsets, strict=True):
        theta = np.arctan2(centre[1], centre[0]) + rho * np.cos(t) / r
        ring = np.column_stack([r * np.cos(theta), r * np.sin(theta), centre[2] + rho * np.sin(t)])
        poly = cv2.projectPoints(ring, rvec, tvec, cam.K, cam.dist)[0].reshape(-1, 2)
        c_px = cv2.projectPoints(centre[None], rvec, tvec, cam.K, cam.dist)[0].reshape(2)
        origin = np.floor(poly.min(0)) - 2
        img = np.zeros((int(np.ptp(poly[:, 1]) + 5) * scale, int(np.ptp(poly[:, 0]) + 5) * scale),
                       np.uint8)
        cv2.fillPoly(img, [np.round((poly - origin) * scale).astype(np.int32)], 255)
        m = cv2.moments(img, binaryImage=True)
        centroid = origin + np.array([m["m10"], m["m01"]]) / m["m00"] / scale
        assert np.linalg.norm(offset) > 0.05  # the bias is real at this range
        np.testing.assert_allclose(offset, centroid - c_px, atol=0.02)


def _pose_of(cam, design, T, lines):
    from radioguide.tracking.pose import PoseEstimate

    feats = [f for f in design.features() if f.line in lines]
    model = np.array([f.xyz for f in feats])
    rvec, _ = cv2.Rodrigues(T[:3, :3])
    return PoseEstimate(rvec.ravel(), T[:3, 3].copy(), _project(cam, T, model), model,
                        np.array([f.kind for f in feats]), 0.3, 1.0)


def test_pose_spread_matches_monte_carlo_and_falls_with_a_third_line():
    """The predicted axis and tip spread against re-solved poses under 0.3 px image noise."""
    from radioguide.tracking.pose import pose_spread

    cam, design, T = _setup(1)
    rng = np.random.default_rng(3)
    spreads = {}
    for lines in ((0, 1), (0, 1, 2)):
        est = _pose_of(cam, design, T, lines)
        axis_deg, tip_mm = pose_spread(cam, est, sigma_px=0.3)
        axes, tips = [], []
        for _ in range(300):
            noisy = est.image_points + rng.normal(0, 0.3, est.image_points.shape)
            ok, rv, tv = cv2.solvePnP(est.model_points, noisy, cam.K, cam.dist,
                                      est.rvec.copy(), est.tvec.copy(), True,
                                      cv2.SOLVEPNP_ITERATIVE)
            assert ok
            axes.append(cv2.Rodrigues(rv)[0][:, 2])
            tips.append(tv.ravel())
        axes, tips = np.array(axes), np.array(tips)
        mc_axis = np.degrees(np.sqrt(np.trace(np.cov(axes.T))))
        mc_tip = np.sqrt(np.trace(np.cov(tips.T)))
        assert 0.8 < axis_deg / mc_axis < 1.25 and 0.8 < tip_mm / mc_tip < 1.25
        spreads[lines] = axis_deg
    assert spreads[(0, 1, 2)] < 0.9 * spreads[(0, 1)]  # a third line helps (0.17 vs 0.22 deg)


def test_a_stray_feature_at_an_occluders_edge_does_not_shift_the_labelling():
    """The jaws over the strip's first rows cut the first visible dot: found 5 px off, it used
    to spoil the true labelling, which lost to one dropping that dot off the marker's end."""
    cam, design, T = _setup(seed=1)
    rows = list(range(4, 10))
    la, lb = _line(design, cam, T, 0, rows), _line(design, cam, T, 1, rows)
    la.points[0] += [4.0, 3.0]
    est = estimate_unit_pose(cam, design, la, lb, _green_mask(cam, design, T))
    assert est is not None and est.stripe > 0.5
    assert np.linalg.norm(est.tvec - T[:3, 3]) < 0.5
    assert len(est.image_points) == len(rows) * 2 - 1  # the stray dot is left out

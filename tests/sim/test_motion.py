import numpy as np
import pytest

from radioguide.errors import ConfigError
from radioguide.geometry import invert_transform, rotation_angle
from radioguide.sim import PoseRanges, random_poses, rotation_stage_poses, sweep_trajectory


def test_random_poses_respect_working_ranges(scene):
    for pose in random_poses(scene, 8, np.random.default_rng(3)):
        tip = pose.T_tissue_probe[:3, 3]
        axis = pose.T_tissue_probe[:3, 2]
        s = scene.surface.intersect_ray(tip, axis)
        assert 20.0 <= s <= 40.0
        d = np.linalg.norm(pose.T_tissue_cam[:3, 3] - tip)
        assert 40.0 <= d <= 220.0 + 1e-6


def test_rotation_stage_turns_the_tissue_under_a_fixed_rig(scene):
    poses = rotation_stage_poses(scene, 1, np.random.default_rng(4))
    assert len(poses) == 10
    T_cam_probe = [invert_transform(p.T_tissue_cam) @ p.T_tissue_probe for p in poses]
    for T in T_cam_probe[1:]:
        np.testing.assert_allclose(T, T_cam_probe[0], atol=1e-9)
    for k in range(1, 10):
        R_rel = poses[k].T_tissue_cam[:3, :3] @ poses[k - 1].T_tissue_cam[:3, :3].T
        assert np.rad2deg(rotation_angle(R_rel)) == pytest.approx(36.0, abs=1e-6)


def test_sweep_is_smooth(scene):
    poses = sweep_trajectory(scene, 50, np.random.default_rng(0), fps=25.0)
    tips = np.array([p.T_tissue_probe[:3, 3] for p in poses])
    steps = np.linalg.norm(np.diff(tips, axis=0), axis=1)
    assert steps.max() < 8.0  # mm per frame at 25 frames/s
    assert poses[1].time_s == pytest.approx(0.04)
    np.testing.assert_allclose(poses[0].T_tissue_cam, poses[-1].T_tissue_cam)  # still camera


def test_impossible_ranges_raise(scene):
    with pytest.raises(ConfigError, match="outside the view"):
        random_poses(scene, 1, np.random.default_rng(0),
                     PoseRanges(camera_distance_mm=(1.0, 2.0)), max_tries=20)


def _nearest_point_to_lines(points, directions):
    """Least-squares point nearest to the lines ``p + s d``, and its largest distance to them."""
    projectors = [np.eye(3) - np.outer(d, d) for d in directions]
    A = sum(projectors)
    b = sum(P @ p for P, p in zip(projectors, points, strict=True))
    x = np.linalg.solve(A, b)
    return x, max(np.linalg.norm(P @ (x - p)) for P, p in zip(projectors, points, strict=True))


def test_sweep_about_a_fulcrum_turns_the_axis_about_one_point(scene):
    poses = sweep_trajectory(scene, 60, np.random.default_rng(0), fulcrum_mm=150.0)
    tips = np.array([p.T_tissue_probe[:3, 3] for p in poses])
    axes = np.array([p.T_tissue_probe[:3, 2] for p in poses])
    pivot, worst = _nearest_point_to_lines(tips, axes)
    assert worst < 1e-6  # every axis passes through the fulcrum
    behind = np.einsum("ij,ij->i", pivot - tips, axes)
    assert np.all(behind < -80.0)  # behind the tips (~125 mm back at the patch centre)
    spread = np.degrees(np.arccos(np.clip(axes @ axes.mean(0) / np.linalg.norm(axes.mean(0)),
                                          -1, 1)))
    assert 5.0 < spread.max() < 20.0
    # without a fulcrum the axis keeps nearly one direction: the lines meet nowhere near
    still = sweep_trajectory(scene, 60, np.random.default_rng(0))
    _, worst_still = _nearest_point_to_lines(
        np.array([p.T_tissue_probe[:3, 3] for p in still]),
        np.array([p.T_tissue_probe[:3, 2] for p in still]))
    assert worst_still > 5.0


def test_fulcrum_in_front_of_the_tip_raises(scene):
    with pytest.raises(ConfigError, match="fulcrum"):
        sweep_trajectory(scene, 5, np.random.default_rng(0), fulcrum_mm=10.0)


def test_revisits_follow_the_sweep_and_cross_each_place_in_three_directions(scene):
    sweep = sweep_trajectory(scene, 40, np.random.default_rng(2))
    centre = (float(sweep[10].T_tissue_probe[0, 3]), float(sweep[20].T_tissue_probe[1, 3]))
    poses = sweep_trajectory(scene, 40, np.random.default_rng(2), revisit_xy=[centre],
                             revisit_frames=90, revisit_radius_mm=10.0)
    for a, b in zip(sweep, poses[:40], strict=True):  # the sweep itself is unchanged
        np.testing.assert_array_equal(a.T_tissue_probe, b.T_tissue_probe)
    aimed = np.array([p.T_tissue_probe[:3, 3] + 25.0 * p.T_tissue_probe[:3, 2] for p in poses])
    rose = aimed[-90:, :2] - np.array(centre)
    r = np.linalg.norm(rose, axis=1)
    assert r.max() == pytest.approx(10.0, abs=0.8)  # the aim misses the target by the
    assert r.min() < 0.8                            # surface's curvature at most
    # the passes through the centre go in three directions, 60 degrees apart
    through = np.nonzero(r < 2.0)[0]
    heading = np.degrees(np.arctan2(*(rose[through + 1] - rose[through - 1]).T[::-1])) % 180
    assert len(np.unique(np.round(heading / 60) % 3)) == 3
    # the move there keeps to 40 mm/s (1.6 mm per frame at 25 frames/s)
    move = np.linalg.norm(np.diff(aimed[39:-89, :2], axis=0), axis=1)
    assert len(move) >= 1 and move.max() < 1.6 + 0.3
    assert poses[-1].time_s == pytest.approx((len(poses) - 1) / 25.0)

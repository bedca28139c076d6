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

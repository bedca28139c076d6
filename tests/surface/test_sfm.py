import numpy as np

from radioguide.sim import sweep_trajectory
from radioguide.surface import depth_accuracy
from radioguide.surface.sfm import SfmConfig, reconstruct_sweep


def test_sfm_sweep_is_metric_and_matches_the_phantom(vga_scene):
    scene, renderer = vga_scene
    poses = sweep_trajectory(scene, 8, np.random.default_rng(2), camera_motion_mm=15.0)
    frames = [renderer.render_frame(p, seed=i) for i, p in enumerate(poses)]
    res = reconstruct_sweep([f.left.rgb for f in frames], scene.rig,
                            [f.right.rgb for f in frames], SfmConfig(threads=2))
    assert res.n_registered >= 12 and res.scale_source == "stereo baseline"
    first = frames[0].left
    acc = depth_accuracy(res.surface, first.depth, first.part == 1)
    assert acc.n_pixels > 500 and acc.median_mm < 2.0

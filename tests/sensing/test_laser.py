"""Laser ground truth against the phantom's exact intersection."""

import numpy as np
import pytest

from radioguide.errors import DataError
from radioguide.sensing.laser import find_laser_spot


@pytest.fixture(scope="module")
def laser_frames(vga_scene):
    from radioguide.sim import random_poses

    scene, renderer = vga_scene
    poses = random_poses(scene, 8, np.random.default_rng(3))
    return [renderer.render_frame(p, seed=i, laser=True) for i, p in enumerate(poses)]


def test_centroid_within_half_a_pixel_of_the_truth(laser_frames):
    errors = []
    for f in laser_frames:
        for side, view in (("left", f.left), ("right", f.right)):
            spot = find_laser_spot(view.laser_on, view.laser_off)
            assert spot.found == f.truth.intersection_visible[side]
            if spot.found:
                errors.append(np.linalg.norm(spot.centre_px - f.truth.intersection_px[side]))
                assert view.laser_on[..., 0].max() == 255  # the core saturates, as on a real rig
    assert len(errors) >= 10 and max(errors) < 0.5


def test_glints_noise_and_no_spot(laser_frames):
    view = laser_frames[0].left
    on, off = view.laser_on.astype(np.int16), view.laser_off.astype(np.int16)
    rng = np.random.default_rng(0)
    glint = np.zeros_like(on)
    glint[40:46, 60:66] = 255  # a specular glint seen with the laser on and off
    noisy_on = np.clip(on + glint + rng.normal(0, 3, on.shape), 0, 255).astype(np.uint8)
    noisy_off = np.clip(off + glint + rng.normal(0, 3, on.shape), 0, 255).astype(np.uint8)
    clean = find_laser_spot(view.laser_on, view.laser_off)
    spot = find_laser_spot(noisy_on, noisy_off)
    assert spot.found and np.linalg.norm(spot.centre_px - clean.centre_px) < 0.3
    none = find_laser_spot(noisy_off, np.clip(off + glint, 0, 255).astype(np.uint8))
    assert not none.found and np.all(np.isnan(none.centre_px)) and none.reason
    hot = view.laser_off.copy()
    hot[10, 10] = 255  # one hot pixel is not a spot
    assert not find_laser_spot(hot, view.laser_off).found
    with pytest.raises(DataError, match="differ in size"):
        find_laser_spot(view.laser_on, view.laser_off[:-1])

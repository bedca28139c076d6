"""Phantom frames at 640 x 512 for the sensing-area tests (marked and plain probe)."""

from __future__ import annotations

import numpy as np
import pytest

from radioguide.sim import LaparoscopeConfig, PoseRanges, Renderer, Scene, SceneConfig, random_poses


@pytest.fixture(scope="session")
def vga_like():
    scene = Scene(SceneConfig(seed=5, laparoscope=LaparoscopeConfig(width=640, height=512)))
    renderer = Renderer(scene)
    poses = random_poses(scene, 4, np.random.default_rng(3),
                         PoseRanges(camera_distance_mm=(60.0, 120.0)))
    return scene, [renderer.render_frame(p, seed=i) for i, p in enumerate(poses)]


@pytest.fixture(scope="session")
def coffbee(tmp_path_factory):
    from radioguide.sim.dataset import DatasetRequest, write_dataset
    from tests.conftest import small_config

    root = tmp_path_factory.mktemp("coffbee") / "ds"
    write_dataset(DatasetRequest("coffbee", 6, seed=5, scene=small_config(5)), root)
    return root


@pytest.fixture(scope="session")
def plain_views():
    """Twelve random 640 x 512 views of the plain probe (scene seed 2, poses seed 3)."""
    scene = Scene(SceneConfig(seed=2, probe_variant="plain",
                              laparoscope=LaparoscopeConfig(width=640, height=512)))
    renderer = Renderer(scene)
    poses = random_poses(scene, 12, np.random.default_rng(3))
    return scene, [renderer.render_frame(p, seed=i) for i, p in enumerate(poses)]

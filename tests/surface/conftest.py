"""A 640 x 512 phantom frame with structured light, shared by the surface tests."""

from __future__ import annotations

import numpy as np
import pytest

from radioguide.sim import LaparoscopeConfig, PoseRanges, Renderer, Scene, SceneConfig, random_poses


@pytest.fixture(scope="session")
def vga_scene() -> tuple[Scene, Renderer]:
    scene = Scene(SceneConfig(seed=3, laparoscope=LaparoscopeConfig(width=640, height=512)))
    return scene, Renderer(scene)


@pytest.fixture(scope="session")
def vga_frame(vga_scene):
    scene, renderer = vga_scene
    pose = random_poses(scene, 1, np.random.default_rng(1),
                        PoseRanges(camera_distance_mm=(90.0, 110.0)))[0]
    return pose, renderer.render_frame(pose, seed=1)


@pytest.fixture(scope="session")
def vga_structured_light(vga_scene, vga_frame):
    from radioguide.sim.structured_light import render_structured_light

    _, renderer = vga_scene
    return render_structured_light(renderer, vga_frame[0], seed=2)

"""Shared fixtures: small phantom scenes (rendered at low resolution to keep tests fast)."""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from radioguide.sim import (
    LaparoscopeConfig,
    PoseRanges,
    Renderer,
    Scene,
    SceneConfig,
    random_poses,
)

DATA = Path(__file__).parent / "data"


def small_config(seed: int = 0, variant: str = "plain", **lap: object) -> SceneConfig:
    lap_cfg = LaparoscopeConfig(**{"width": 320, "height": 256, **lap})
    return replace(SceneConfig(seed=seed, probe_variant=variant), laparoscope=lap_cfg)


@pytest.fixture(scope="session")
def scene() -> Scene:
    return Scene(small_config(seed=7))


@pytest.fixture(scope="session")
def renderer(scene: Scene) -> Renderer:
    return Renderer(scene)


@pytest.fixture(scope="session")
def poses(scene: Scene):
    return random_poses(scene, 6, np.random.default_rng(11))


# a 640 x 512 phantom frame with structured light (surface and depth tests)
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

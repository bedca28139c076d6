"""Shared fixtures: small phantom scenes (rendered at low resolution to keep tests fast).

Tests of the learned methods (they need the ``learn`` extra, torch) are marked ``learn``:
every test under the folders and files of :data:`LEARN_TESTS`, and single tests marked by
hand. ``make test`` runs the others in a torch-free environment (``-m "not learn"``), the
``learn`` ones with everything installed; without torch, the files of :data:`LEARN_TESTS` are
not collected (they import it).
"""

from __future__ import annotations

import importlib.util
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

TESTS = Path(__file__).parent
DATA = TESTS / "data"
# Test folders and files of the learned methods (relative to tests/).
LEARN_TESTS = ("depth", "segmentation", "learn", "sensing/test_evaluate.py",
               "sensing/test_jerry.py", "sensing/test_learned.py", "cli/test_depth_cli.py",
               "cli/test_seg_cli.py", "cli/test_sensing_cli.py")
HAS_TORCH = importlib.util.find_spec("torch") is not None
collect_ignore_glob = [] if HAS_TORCH else [p if p.endswith(".py") else f"{p}/*"
                                           for p in LEARN_TESTS]


def pytest_collection_modifyitems(config: pytest.Config, items: list[pytest.Item]) -> None:
    """Mark every test under :data:`LEARN_TESTS` ``learn``."""
    for item in items:
        where = Path(str(item.fspath)).relative_to(TESTS).as_posix()
        if any(where == p or where.startswith(f"{p}/") for p in LEARN_TESTS):
            item.add_marker(pytest.mark.learn)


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

"""Shared fixtures: small phantom scenes (rendered at low resolution to keep tests fast)."""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from radioguide.sim import LaparoscopeConfig, Renderer, Scene, SceneConfig, random_poses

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

"""The synthetic stereo-laparoscope phantom: scenes, rendering with exact ground truth, datasets.

Quick start::

    from radioguide.sim import Renderer, Scene, SceneConfig, random_poses
    scene = Scene(SceneConfig(seed=0))
    frame = Renderer(scene).render_frame(random_poses(scene, 1, np.random.default_rng(0))[0], 0)
"""

from radioguide.sim.motion import PoseRanges, random_poses, rotation_stage_poses, sweep_trajectory
from radioguide.sim.probe import MarkerTexture, ProbeModel
from radioguide.sim.render import FramePose, FrameTruth, RenderedFrame, RenderedView, Renderer
from radioguide.sim.scene import (
    LaparoscopeConfig,
    LaserConfig,
    PhantomConfig,
    ProjectorConfig,
    RenderSettings,
    Scene,
    SceneConfig,
)
from radioguide.sim.sources import GammaSource
from radioguide.sim.surface import TissueSurface, make_phantom_surface

__all__ = [
    "FramePose",
    "FrameTruth",
    "GammaSource",
    "LaparoscopeConfig",
    "LaserConfig",
    "MarkerTexture",
    "PhantomConfig",
    "PoseRanges",
    "ProbeModel",
    "ProjectorConfig",
    "RenderSettings",
    "RenderedFrame",
    "RenderedView",
    "Renderer",
    "Scene",
    "SceneConfig",
    "TissueSurface",
    "make_phantom_surface",
    "random_poses",
    "rotation_stage_poses",
    "sweep_trajectory",
]

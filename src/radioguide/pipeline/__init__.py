"""The main job: tracking, surface, sensing area, counts, gamma map and AR view per frame."""

from radioguide.pipeline.session import ArPipeline, FrameOutput, PipelineConfig

__all__ = ["ArPipeline", "FrameOutput", "PipelineConfig"]

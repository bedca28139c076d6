"""The main job as a composed session: stages, the per-frame pipeline and the session loop.

- :mod:`~radioguide.runtime.stages`: the protocols of a frame source, tracker, surface source,
  count source, tool segmenter and output sink.
- :class:`ArPipeline`: tracking, surface, sensing area, counts, gamma map and AR view per frame,
  from injected stages.
- :func:`run_session`: the one session loop (recordings, live cameras, replays).
"""

from radioguide.runtime.frame import Frame, FrameOutput, StopSession
from radioguide.runtime.pipeline import ArPipeline, PipelineConfig
from radioguide.runtime.session import SessionStats, run_session
from radioguide.runtime.sinks import CallbackSink, JsonLinesSink, OutputList, VideoSink
from radioguide.runtime.sources import FrameCountsSource, RecordingFrames, TimedReadings
from radioguide.runtime.stages import (
    CountSource,
    FrameSource,
    OutputSink,
    SurfaceSource,
    ToolSegmenter,
    Tracker,
)
from radioguide.runtime.surfaces import NetworkSurface, StereoSurface

__all__ = ["ArPipeline", "CallbackSink", "CountSource", "Frame", "FrameCountsSource",
           "FrameOutput", "FrameSource", "JsonLinesSink", "NetworkSurface", "OutputList",
           "OutputSink", "PipelineConfig", "RecordingFrames", "SessionStats", "StereoSurface",
           "StopSession", "SurfaceSource", "TimedReadings", "ToolSegmenter", "Tracker", "VideoSink",
           "run_session"]

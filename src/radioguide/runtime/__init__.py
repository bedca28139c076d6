"""The main job as a composed session: stages, the per-frame pipeline and the session loop.

- :mod:`~radioguide.runtime.stages`: the protocols of a frame source, tracker, surface source,
  count source, tool segmenter and output sink.
- :class:`ArPipeline`: tracking, surface, sensing area, counts, gamma map and AR view per frame,
  from injected stages.
- :func:`run_session`: the one session loop (recordings, live cameras, replays).
- :class:`SessionControls`: requests to a running session (background reading, clear the map,
  pause the recording), recorded so a replay repeats them (:class:`RecordedControls`).
"""

from radioguide.runtime.controls import ACTIONS, RecordedControls, SessionControls
from radioguide.runtime.frame import Frame, FrameOutput, StopSession
from radioguide.runtime.pipeline import ArPipeline, PipelineConfig
from radioguide.runtime.session import SessionStats, run_session
from radioguide.runtime.sinks import (
    CallbackSink,
    JsonLinesSink,
    OutputList,
    VideoSink,
    WhileRecording,
)
from radioguide.runtime.sources import FrameCountsSource, RecordingFrames, TimedReadings
from radioguide.runtime.stages import (
    Controls,
    CountSource,
    FrameSource,
    OutputSink,
    SurfaceSource,
    ToolSegmenter,
    Tracker,
)
from radioguide.runtime.surfaces import NetworkSurface, StereoSurface

__all__ = ["ACTIONS", "ArPipeline", "CallbackSink", "Controls", "CountSource", "Frame",
           "FrameCountsSource", "FrameOutput", "FrameSource", "JsonLinesSink", "NetworkSurface",
           "OutputList", "OutputSink", "PipelineConfig", "RecordedControls", "RecordingFrames",
           "SessionControls", "SessionStats", "StereoSurface", "StopSession", "SurfaceSource",
           "TimedReadings", "ToolSegmenter", "Tracker", "VideoSink", "WhileRecording",
           "run_session"]

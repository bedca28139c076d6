"""Live input: capture threads with time stamps, newest-frame policy, the live AR session."""

from radioguide.live.capture import CameraSource, CapturedFrame, StereoCamera
from radioguide.live.session import DisplaySink, LiveFrames, LiveStats, display_available, run_live

__all__ = ["CameraSource", "CapturedFrame", "DisplaySink", "LiveFrames", "LiveStats",
           "StereoCamera", "display_available", "run_live"]

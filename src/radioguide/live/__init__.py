"""Live input: capture, newest-frame policy, the live AR session and its web view."""

from radioguide.live.capture import CameraSource, CapturedFrame, StereoCamera
from radioguide.live.session import DisplaySink, LiveFrames, LiveStats, display_available, run_live
from radioguide.live.web import WebView

__all__ = ["CameraSource", "CapturedFrame", "DisplaySink", "LiveFrames", "LiveStats",
           "StereoCamera", "WebView", "display_available", "run_live"]

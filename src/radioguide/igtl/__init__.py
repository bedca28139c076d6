"""OpenIGTLink streaming to 3D Slicer (pyigtl messages, our non-blocking server)."""

from radioguide.igtl.server import DEFAULT_PORT, IgtlServer, check_device_name
from radioguide.igtl.stream import IgtlNames, PipelineStreamer, frame_messages

__all__ = ["DEFAULT_PORT", "IgtlNames", "IgtlServer", "PipelineStreamer", "check_device_name",
           "frame_messages"]

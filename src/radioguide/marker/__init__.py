"""The dual-pattern cylindrical marker (thesis ch. 3): design, features, printable files."""

from radioguide.marker.design import Feature, MarkerDesign
from radioguide.marker.files import MarkerFile, load_marker, write_marker, write_probe_calibration

__all__ = ["Feature", "MarkerDesign", "MarkerFile", "load_marker", "write_marker",
           "write_probe_calibration"]

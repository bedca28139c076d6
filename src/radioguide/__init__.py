"""radioguide: a toolkit for radio-guided minimally invasive cancer surgery.

Probe tracking and pose, tissue surface and the probe's sensing area, self-supervised depth,
learned sensing-area regression, an AR view of gamma counts, and a synthetic stereo-laparoscope
phantom with exact ground truth (:mod:`radioguide.sim`).
"""

from importlib.metadata import PackageNotFoundError, version

try:
    __version__ = version("radioguide")
except PackageNotFoundError:  # running from a source tree that is not installed
    __version__ = "0.0.0+unknown"

__all__ = ["__version__"]

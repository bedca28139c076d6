"""The phantom side: what runs on the simulator (:mod:`radioguide.sim`), apart from the product.

- :mod:`~radioguide.phantom.demo`, :mod:`~radioguide.phantom.scan`,
  :mod:`~radioguide.phantom.report`: the demo session (``radioguide demo``) and its report.
- :mod:`~radioguide.phantom.rig`: the simulated data-collection rig (``backend: simulated``).
- :mod:`~radioguide.phantom.tracking_study`, :mod:`~radioguide.phantom.scenarios`,
  :mod:`~radioguide.phantom.tracking_report`: the tracking validation study (thesis Tables
  3.1-3.3).
- :mod:`~radioguide.phantom.stereo_data`: phantom frames as training data (needs
  ``radioguide[learn]``; not imported here).

Product packages never import this package; it imports them.
"""

from radioguide.phantom.demo import DemoConfig, DemoResult, run_demo
from radioguide.phantom.rig import SimulatedRig, open_simulated_rig
from radioguide.phantom.tracking_study import TrackingStudy, TrackingStudyConfig

__all__ = ["DemoConfig", "DemoResult", "SimulatedRig", "TrackingStudy", "TrackingStudyConfig",
           "open_simulated_rig", "run_demo"]

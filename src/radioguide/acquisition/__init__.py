"""The data-collection rig of thesis ch. 7: device interfaces and the protocol runner.

The simulated rig is on the phantom side (:mod:`radioguide.phantom.rig`), opened by name.
"""

from radioguide.acquisition.backends import RIG_BACKENDS, open_devices
from radioguide.acquisition.devices import (
    DEVICE_KINDS,
    DeviceTimeoutError,
    LaserModule,
    LightShutter,
    Projector,
    RotationStage,
    StereoCameraDevice,
    load_driver,
)
from radioguide.acquisition.protocol import (
    CAPTURES,
    AcquisitionProtocol,
    AcquisitionResult,
    RigDevices,
    build_jerry_layout,
    load_protocol,
    run_protocol,
)

__all__ = ["RIG_BACKENDS", "CAPTURES", "DEVICE_KINDS", "AcquisitionProtocol", "AcquisitionResult",
           "DeviceTimeoutError", "LaserModule", "LightShutter", "Projector", "RigDevices",
           "RotationStage", "StereoCameraDevice", "build_jerry_layout",
           "load_driver", "load_protocol", "open_devices", "run_protocol"]

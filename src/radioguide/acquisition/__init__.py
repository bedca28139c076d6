"""The data-collection rig of thesis ch. 7: device interfaces, the simulated rig, the protocol."""

from radioguide.acquisition.backends import open_devices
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
from radioguide.acquisition.simulated import SimulatedRig

__all__ = ["CAPTURES", "DEVICE_KINDS", "AcquisitionProtocol", "AcquisitionResult",
           "DeviceTimeoutError", "LaserModule", "LightShutter", "Projector", "RigDevices",
           "RotationStage", "SimulatedRig", "StereoCameraDevice", "build_jerry_layout",
           "load_driver", "load_protocol", "open_devices", "run_protocol"]

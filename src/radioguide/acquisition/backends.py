"""The devices a protocol names: the simulated rig, or hardware drivers."""

from __future__ import annotations

import shutil
from collections.abc import Callable
from pathlib import Path

from radioguide.acquisition.devices import load_driver
from radioguide.acquisition.protocol import AcquisitionProtocol, RigDevices
from radioguide.errors import ConfigError, DataError

__all__ = ["open_devices"]


def open_devices(protocol: AcquisitionProtocol,
                 prompt: Callable[[int], None] | None = None) -> RigDevices:
    """Open every device of the protocol.

    Args:
        protocol: The protocol.
        prompt: Hardware: called before each set-up (the operator repositions the camera and
            probe); the simulated rig places them itself.

    Raises:
        ConfigError: On a bad device entry or an unknown driver.
        DataError: If a device cannot be opened.
    """
    if protocol.backend == "simulated":
        from radioguide.acquisition.simulated import SimulatedRig
        from radioguide.geometry.stereo import save_stereo_calibration

        sim = protocol.simulation
        rig = SimulatedRig(protocol.positions, protocol.step_deg, int(sim.get("width", 640)),
                           int(sim.get("height", 512)), int(sim.get("seed", 0)))

        def truth() -> dict:
            t = rig.rendered().truth
            return {"intersection_px": t.intersection_px, "T_cam_probe": t.T_cam_probe.tolist()}

        return RigDevices(rig, rig, rig, rig, rig, new_setup=rig.new_setup,
                          calibration=lambda p: save_stereo_calibration(rig.scene.rig, p),
                          truth=truth)
    opened = {}
    try:
        for kind, entry in protocol.devices.items():
            if not isinstance(entry, dict) or "driver" not in entry or \
                    set(entry) - {"driver", "options"}:
                raise ConfigError(f"device {kind!r}: expected {{driver: NAME, options: {{...}}}}")
            opened[kind] = load_driver(kind, str(entry["driver"]), entry.get("options") or {})
    except (ConfigError, DataError):
        for dev in opened.values():
            dev.close()
        raise
    calibration = None
    if protocol.calibration is not None:
        src = Path(protocol.calibration)
        if not src.is_file():
            raise DataError(f"{src}: calibration file not found")

        def calibration(dst: Path) -> None:
            shutil.copyfile(src, dst)

    return RigDevices(opened["camera"], opened["shutter"], opened["laser"], opened["stage"],
                      opened.get("projector"), new_setup=prompt, calibration=calibration)

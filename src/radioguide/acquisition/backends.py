"""The devices a protocol names: a rig backend (the simulated rig), or hardware drivers."""

from __future__ import annotations

import importlib
import shutil
from collections.abc import Callable
from pathlib import Path

from radioguide.acquisition.devices import load_driver
from radioguide.acquisition.protocol import AcquisitionProtocol, RigDevices
from radioguide.errors import ConfigError, DataError

__all__ = ["RIG_BACKENDS", "open_devices"]

#: Whole-rig backends by name, as ``module:function(protocol) -> RigDevices``. They are named by
#: path so that the hardware package never loads the phantom (the simulated rig's ray tracer).
RIG_BACKENDS = {"simulated": "radioguide.phantom.rig:open_simulated_rig"}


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
    if protocol.backend in RIG_BACKENDS:
        module, name = RIG_BACKENDS[protocol.backend].split(":")
        opener: Callable[[AcquisitionProtocol], RigDevices] = getattr(
            importlib.import_module(module), name)
        return opener(protocol)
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
    calibration = _copier(protocol.calibration, "calibration")
    projector_calibration = _copier(protocol.projector_calibration, "projector calibration")
    return RigDevices(opened["camera"], opened["shutter"], opened["laser"], opened["stage"],
                      opened.get("projector"), new_setup=prompt, calibration=calibration,
                      projector_calibration=projector_calibration)


def _copier(path: str | None, what: str) -> Callable[[Path], None] | None:
    """A function that copies the protocol's file ``path`` into the dataset (None: no file).

    Raises:
        DataError: The file is missing.
    """
    if path is None:
        return None
    src = Path(path)
    if not src.is_file():
        raise DataError(f"{src}: {what} file not found")

    def copy(dst: Path) -> None:
        shutil.copyfile(src, dst)

    return copy

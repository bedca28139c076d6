"""Device interfaces of the data-collection rig (thesis ch. 7, Contribution 3), and plug-ins.

The rig: a stereo camera, a shutter over the laparoscope light, the laser module in the probe,
the rotation stage under the phantom, and the structured-light projector. Every backend (the
simulated one driven by the phantom, or real drivers) implements these protocols. Drivers are
found by name: the built-in ones, then the ``radioguide.devices`` entry points of installed
packages, whose target is a class (or factory) taking the protocol file's options as keywords.
"""

from __future__ import annotations

from importlib.metadata import entry_points
from typing import Any, Protocol, runtime_checkable

import numpy as np
from numpy.typing import NDArray

from radioguide.errors import ConfigError, DataError

__all__ = ["DEVICE_KINDS", "DeviceTimeoutError", "LaserModule", "LightShutter", "Projector",
           "RotationStage", "StereoCameraDevice", "load_driver"]

DEVICE_KINDS = ("camera", "shutter", "laser", "stage", "projector")


class DeviceTimeoutError(DataError):
    """A device did not answer in time."""


@runtime_checkable
class StereoCameraDevice(Protocol):
    """A triggered stereo camera."""

    def configure(self, exposure_us: float | None, white_balance: tuple[float, float] | None
                  ) -> None:
        """Set the exposure (microseconds) and the red / blue white-balance gains."""

    def capture(self) -> tuple[NDArray[np.uint8], NDArray[np.uint8]]:
        """Trigger both cameras; (left, right) RGB uint8 images."""

    def close(self) -> None:
        """Release the device."""


@runtime_checkable
class LightShutter(Protocol):
    """Blocks or passes the laparoscope light."""

    def set_open(self, is_open: bool) -> None:
        """Open (light on the tissue) or close."""

    def close(self) -> None:
        """Release the device."""


@runtime_checkable
class LaserModule(Protocol):
    """The laser along the probe's axis."""

    def set_on(self, on: bool) -> None:
        """Switch the laser."""

    def close(self) -> None:
        """Release the device."""


@runtime_checkable
class RotationStage(Protocol):
    """The stage turning the phantom."""

    def move_to(self, angle_deg: float) -> float:
        """Move and wait; returns the angle reached, degrees."""

    def close(self) -> None:
        """Release the device."""


@runtime_checkable
class Projector(Protocol):
    """The structured-light projector."""

    def pattern_names(self) -> list[str]:
        """The names of its pattern stack, in order."""

    def show(self, name: str | None) -> None:
        """Project a pattern of the stack; None switches the projector off."""

    def close(self) -> None:
        """Release the device."""


_PROTOCOLS: dict[str, type] = {"camera": StereoCameraDevice, "shutter": LightShutter,
                               "laser": LaserModule, "stage": RotationStage,
                               "projector": Projector}
_BUILT_IN = {("stage", "serial"): "radioguide.acquisition.serial_stage:SerialRotationStage"}


def _resolve(target: str) -> Any:
    import importlib

    module, _, attr = target.partition(":")
    return getattr(importlib.import_module(module), attr)


def load_driver(kind: str, name: str, options: dict[str, Any] | None = None) -> Any:
    """A real device driver by name (``serial`` for the stage, or an entry point).

    Args:
        kind: One of :data:`DEVICE_KINDS`.
        name: The driver's name; entry points are ``KIND.NAME`` (``stage.mystage``).
        options: Keyword options of the driver.

    Raises:
        ConfigError: On an unknown kind or driver, bad options, or a driver that does not
            implement the interface.
    """
    if kind not in _PROTOCOLS:
        raise ConfigError(f"unknown device kind {kind!r}; choose from {list(DEVICE_KINDS)}")
    target = _BUILT_IN.get((kind, name))
    factory = _resolve(target) if target else None
    if factory is None:
        found = [ep for ep in entry_points(group="radioguide.devices")
                 if ep.name == f"{kind}.{name}"]
        if not found:
            raise ConfigError(f"no {kind} driver {name!r} (built in: "
                              f"{[n for k, n in _BUILT_IN if k == kind] or 'none'}; or install "
                              f"a package with a 'radioguide.devices' entry point "
                              f"'{kind}.{name}')")
        factory = found[0].load()
    try:
        device = factory(**(options or {}))
    except TypeError as exc:
        raise ConfigError(f"bad options for the {kind} driver {name!r}: {exc}") from None
    if not isinstance(device, _PROTOCOLS[kind]):
        raise ConfigError(f"the {kind} driver {name!r} does not implement the "
                          f"{_PROTOCOLS[kind].__name__} interface")
    return device

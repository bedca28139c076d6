"""A rotation stage on a serial line: the example of a real driver (pyserial).

The line protocol (ASCII, one command per line, newline terminated), as many simple stepper
controllers speak it:

- ``MOVE <degrees>`` moves and, once there, answers ``POS <degrees>``;
- ``POS?`` answers ``POS <degrees>``;
- any error is answered ``ERR <message>``.

A silent controller raises :class:`~radioguide.acquisition.devices.DeviceTimeoutError`.
"""

from __future__ import annotations

import serial

from radioguide.acquisition.devices import DeviceTimeoutError
from radioguide.errors import DataError

__all__ = ["SerialRotationStage"]


class SerialRotationStage:
    """A rotation stage on a serial port.

    Args:
        port: Serial device (``/dev/ttyUSB0``, ``COM3``).
        baudrate: Line speed.
        timeout_s: How long a move may take before the stage counts as silent.

    Raises:
        DataError: If the port cannot be opened.
    """

    def __init__(self, port: str, baudrate: int = 9600, timeout_s: float = 10.0) -> None:
        try:
            self._line = serial.Serial(port, baudrate=baudrate, timeout=timeout_s)
        except serial.SerialException as exc:
            raise DataError(f"cannot open the stage's serial port {port}: {exc}") from None
        self.port = port
        self.timeout_s = timeout_s

    def _ask(self, command: str) -> float:
        self._line.reset_input_buffer()
        self._line.write(f"{command}\n".encode("ascii"))
        self._line.flush()
        reply = self._line.readline().decode("ascii", errors="replace").strip()
        if not reply:
            raise DeviceTimeoutError(f"stage on {self.port}: no answer to {command!r} within "
                                f"{self.timeout_s:g} s")
        if reply.startswith("ERR"):
            raise DataError(f"stage on {self.port}: {reply[3:].strip() or 'error'} "
                            f"(command {command!r})")
        try:
            if not reply.startswith("POS "):
                raise ValueError
            return float(reply[4:])
        except ValueError:
            raise DataError(f"stage on {self.port}: unexpected answer {reply!r} to "
                            f"{command!r}") from None

    def position_deg(self) -> float:
        """The current angle, degrees."""
        return self._ask("POS?")

    def move_to(self, angle_deg: float) -> float:
        """Move and wait; returns the angle the controller reports."""
        return self._ask(f"MOVE {angle_deg:.3f}")

    def close(self) -> None:
        """Close the port."""
        self._line.close()

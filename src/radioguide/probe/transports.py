"""Where a probe's lines come from: a serial port, a TCP or UDP socket, a growing file.

Each transport opens (raising ``OSError`` when it cannot), gives its lines until the link
drops (the iteration ends or raises ``OSError``), and closes from another thread, which ends a
blocked :meth:`lines` within about :data:`POLL_S`.
"""

from __future__ import annotations

import os
import socket
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any, Protocol, runtime_checkable

__all__ = ["FollowFile", "LineTransport", "SerialPort", "TcpClient", "TcpListener", "UdpPort"]

POLL_S = 0.1
"""How often a blocked read looks whether the transport was closed, s."""


@runtime_checkable
class LineTransport(Protocol):
    """A line source; see the module's docstring."""

    name: str

    def open(self) -> None:
        """Connect (again, after a drop); ``OSError`` when it cannot."""
        ...

    def lines(self) -> Iterator[str]:
        """The lines, as they come, until the link drops."""
        ...

    def close(self) -> None:
        """Stop for good (from any thread)."""
        ...


def _bound(kind: socket.SocketKind, host: str, port: int) -> socket.socket:
    """A socket bound to ``host:port`` (reusable address), polling every :data:`POLL_S`."""
    sock = socket.socket(socket.AF_INET, kind)
    try:
        sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        sock.bind((host, port))
    except OSError:
        sock.close()
        raise
    sock.settimeout(POLL_S)
    return sock


class _SocketLines:
    """Lines of a connected stream socket, a poll at a time so that closing is seen."""

    def __init__(self) -> None:
        self._sock: socket.socket | None = None
        self.closed = False

    def _socket_lines(self, sock: socket.socket) -> Iterator[str]:
        sock.settimeout(POLL_S)
        pending = b""
        while not self.closed:
            try:
                chunk = sock.recv(65536)
            except TimeoutError:
                continue
            if not chunk:
                return  # the peer closed the connection
            pending += chunk
            *done, pending = pending.split(b"\n")
            for raw in done:
                yield raw.decode("utf-8", errors="replace")


class TcpClient(_SocketLines):
    """Connects to ``host:port`` (a probe bridge or other software serving lines)."""

    def __init__(self, host: str, port: int) -> None:
        super().__init__()
        self.host, self.port = host, port
        self.name = f"tcp://{host}:{port}"

    def open(self) -> None:
        """Connect."""
        self._sock = socket.create_connection((self.host, self.port), timeout=2.0)

    def lines(self) -> Iterator[str]:
        """The lines of the connection."""
        assert self._sock is not None, "open() first"
        try:
            yield from self._socket_lines(self._sock)
        finally:
            self._sock.close()

    def close(self) -> None:
        """Stop."""
        self.closed = True


class TcpListener(_SocketLines):
    """Waits on ``host:port`` for a sender, one at a time (127.0.0.1 unless told otherwise)."""

    def __init__(self, host: str, port: int) -> None:
        super().__init__()
        self.host, self.port = host, port
        self._server: socket.socket | None = None
        self.name = f"tcp-listen://{host}:{port}"

    def open(self) -> None:
        """Listen (once; later calls keep the same socket)."""
        if self._server is None:
            server = _bound(socket.SOCK_STREAM, self.host, self.port)
            server.listen(1)
            self.port = server.getsockname()[1]  # port 0: the one the system chose
            self.name = f"tcp-listen://{self.host}:{self.port}"
            self._server = server

    def lines(self) -> Iterator[str]:
        """The lines of the next sender that connects."""
        assert self._server is not None, "open() first"
        while not self.closed:
            try:
                conn, _ = self._server.accept()
            except TimeoutError:
                continue
            with conn:
                yield from self._socket_lines(conn)
            return

    def close(self) -> None:
        """Stop listening."""
        self.closed = True
        if self._server is not None:
            self._server.close()


class UdpPort:
    """Receives datagrams on ``host:port``, each one or more lines (127.0.0.1 by default)."""

    def __init__(self, host: str, port: int) -> None:
        self.host, self.port = host, port
        self._sock: socket.socket | None = None
        self.closed = False
        self.name = f"udp://{host}:{port}"

    def open(self) -> None:
        """Bind (once)."""
        if self._sock is None:
            sock = _bound(socket.SOCK_DGRAM, self.host, self.port)
            self.port = sock.getsockname()[1]
            self.name = f"udp://{self.host}:{self.port}"
            self._sock = sock

    def lines(self) -> Iterator[str]:
        """The lines of every datagram."""
        assert self._sock is not None, "open() first"
        while not self.closed:
            try:
                data, _ = self._sock.recvfrom(65536)
            except TimeoutError:
                continue
            yield from data.decode("utf-8", errors="replace").splitlines()

    def close(self) -> None:
        """Stop."""
        self.closed = True
        if self._sock is not None:
            self._sock.close()


class FollowFile:
    """A text file another program appends to.

    Read from its first line, and again from the start when it is replaced or truncated.
    """

    def __init__(self, path: str | os.PathLike[str]) -> None:
        self.path = Path(path)
        self.closed = False
        self.name = f"follow:{self.path}"

    def open(self) -> None:
        """Check the file is there."""
        if not self.path.is_file():
            raise FileNotFoundError(2, "No such file", str(self.path))

    def lines(self) -> Iterator[str]:
        """Its lines, then those appended, as whole lines."""
        with open(self.path, encoding="utf-8", errors="replace") as fh:
            inode = os.fstat(fh.fileno()).st_ino
            pending = ""
            while not self.closed:
                chunk = fh.readline()
                if chunk:
                    pending += chunk
                    if pending.endswith("\n"):
                        yield pending.rstrip("\r\n")
                        pending = ""
                    continue
                try:
                    stat = os.stat(self.path)
                except FileNotFoundError:
                    return  # gone: reopened when it is back
                if stat.st_ino != inode or stat.st_size < fh.tell():
                    return  # replaced or truncated: read it again from the start
                time.sleep(POLL_S / 2)

    def close(self) -> None:
        """Stop."""
        self.closed = True


class SerialPort:
    """A serial or USB-serial port (pyserial), e.g. a probe control unit's output."""

    def __init__(self, device: str, baud: int = 115200) -> None:
        self.device, self.baud = device, baud
        self._port: Any = None
        self.closed = False
        self.name = f"serial://{device}?baud={baud}"

    def open(self) -> None:
        """Open the port (exclusively: a port another program holds is busy)."""
        import serial

        try:
            self._port = serial.Serial(self.device, self.baud, timeout=POLL_S, exclusive=True)
        except (serial.SerialException, ValueError) as exc:
            raise OSError(str(exc)) from None

    def lines(self) -> Iterator[str]:
        """Its lines, until it is unplugged."""
        import serial

        assert self._port is not None, "open() first"
        pending = b""
        try:
            while not self.closed:
                chunk = self._port.readline()
                if not chunk:
                    continue
                pending += chunk
                if pending.endswith(b"\n"):
                    yield pending.decode("utf-8", errors="replace").rstrip("\r\n")
                    pending = b""
        except (serial.SerialException, OSError) as exc:
            raise OSError(str(exc)) from None
        finally:
            self._port.close()

    def close(self) -> None:
        """Stop."""
        self.closed = True

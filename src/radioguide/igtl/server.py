"""An OpenIGTLink server that never holds the pipeline up.

Messages are packed with pyigtl (the OpenIGTLink v1/v2 wire format Slicer's OpenIGTLinkIF
reads). The socket side is ours rather than ``pyigtl.OpenIGTLinkServer``'s, because that one
serves a single client at a time, binds by interface name rather than by address, and installs
process-wide signal handlers. Here every client has its own sender thread and a short queue:
when a client is slow or gone, its oldest messages are dropped (and counted), the pipeline's
:meth:`IgtlServer.send` returns at once, and a client that connects late first receives the
messages marked ``on_connect`` (e.g. the tip calibration, sent once).
"""

from __future__ import annotations

import collections
import contextlib
import errno
import select
import socket
import threading
from collections.abc import Sequence

from pyigtl.messages import MessageBase

from radioguide.errors import DataError

__all__ = ["DEFAULT_PORT", "IgtlServer", "check_device_name"]

DEFAULT_PORT = 18944
_NAME_BYTES = 20  # OpenIGTLink header: the device name field is 20 bytes


def check_device_name(name: str) -> str:
    """Check an OpenIGTLink device name (ASCII, 1-20 bytes); returned unchanged.

    Raises:
        DataError: If it would not fit the header's 20-byte field (never truncated).
    """
    try:
        raw = name.encode("ascii")
    except UnicodeEncodeError:
        raise DataError(f"OpenIGTLink device name {name!r} is not ASCII") from None
    if not 1 <= len(raw) <= _NAME_BYTES:
        raise DataError(f"OpenIGTLink device name {name!r} is {len(raw)} bytes; the header "
                        f"holds 1 to {_NAME_BYTES}")
    return name


class _Client:
    """One connected client: a bounded queue and the thread that empties it."""

    def __init__(self, conn: socket.socket, max_queue: int, greeting: list[bytes]) -> None:
        self.conn = conn
        self.queue: collections.deque[bytes] = collections.deque(greeting, maxlen=max_queue)
        self.dropped = 0
        self.alive = True
        self.ready = threading.Condition()
        self.thread = threading.Thread(target=self._run, daemon=True)
        self.thread.start()

    def put(self, packets: Sequence[bytes]) -> None:
        with self.ready:
            for p in packets:
                if len(self.queue) == self.queue.maxlen:
                    self.dropped += 1
                self.queue.append(p)
            self.ready.notify()

    def _run(self) -> None:
        try:
            while self.alive:
                with self.ready:
                    if not self.queue:
                        self.ready.wait(0.05)
                    batch = list(self.queue)
                    self.queue.clear()
                readable, _, _ = select.select([self.conn], [], [], 0)
                if readable and not self.conn.recv(65536):  # what a client sends is not used
                    break  # closed by the client
                for packet in batch:
                    self.conn.sendall(packet)
        except OSError:
            pass  # the client went away
        finally:
            self.alive = False
            with contextlib.suppress(OSError):
                self.conn.close()

    def close(self) -> None:
        self.alive = False
        self.thread.join(timeout=1.0)


class IgtlServer:
    """A TCP OpenIGTLink server streaming to any number of clients.

    Args:
        port: TCP port (0: a free one, see :attr:`port`).
        host: Address to bind; 127.0.0.1 unless the user asks for another.
        max_queue: Messages held per client before the oldest are dropped.

    Raises:
        DataError: If the port is in use or the address cannot be bound.
    """

    def __init__(self, port: int = DEFAULT_PORT, host: str = "127.0.0.1",
                 max_queue: int = 64) -> None:
        self._listener = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
        self._listener.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        try:
            self._listener.bind((host, port))
        except OSError as exc:
            self._listener.close()
            why = "is in use" if exc.errno == errno.EADDRINUSE else f"cannot be bound ({exc})"
            raise DataError(f"OpenIGTLink port {port} on {host} {why}; choose another with "
                            f"--igtl-port") from None
        self._listener.listen(8)
        self._listener.settimeout(0.1)
        self.host, self.port = host, int(self._listener.getsockname()[1])
        self.max_queue = max_queue
        self._clients: list[_Client] = []
        self._greeting: dict[str, bytes] = {}  # device name -> packet, for late clients
        self._lock = threading.Lock()
        self._stop = threading.Event()
        self._acceptor = threading.Thread(target=self._accept, daemon=True)
        self._acceptor.start()

    def _accept(self) -> None:
        while not self._stop.is_set():
            try:
                conn, _ = self._listener.accept()
            except TimeoutError:
                continue
            except OSError:
                break
            conn.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
            with self._lock:
                self._clients.append(_Client(conn, self.max_queue,
                                             list(self._greeting.values())))

    @property
    def n_clients(self) -> int:
        """Clients connected now."""
        with self._lock:
            self._clients = [c for c in self._clients if c.alive]
            return len(self._clients)

    @property
    def dropped(self) -> int:
        """Messages dropped for slow clients so far (connected clients)."""
        with self._lock:
            return sum(c.dropped for c in self._clients)

    def send(self, messages: Sequence[MessageBase], on_connect: bool = False) -> None:
        """Queue messages for every client; returns at once.

        Args:
            messages: pyigtl messages (device names checked).
            on_connect: Also keep them for clients that connect later (sent first on connect;
                a later ``on_connect`` message of the same device replaces it).
        """
        packets = []
        for m in messages:
            check_device_name(m.device_name)
            packets.append(m.pack())
        with self._lock:
            if on_connect:
                for m, packet in zip(messages, packets, strict=True):
                    self._greeting.pop(m.device_name, None)
                    self._greeting[m.device_name] = packet
            clients = [c for c in self._clients if c.alive]
        for c in clients:
            c.put(packets)

    def close(self) -> None:
        """Stop accepting, close every client."""
        self._stop.set()
        self._acceptor.join(timeout=1.0)
        with contextlib.suppress(OSError):
            self._listener.close()
        with self._lock:
            clients, self._clients = self._clients, []
        for c in clients:
            c.close()

    def __enter__(self) -> IgtlServer:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

"""Count sources by URI (``radioguide run --counts URI``).

- ``serial:///dev/ttyUSB0?baud=115200&format=counts``: a probe unit's serial output;
- ``tcp://HOST:PORT``: connect to software that serves the lines;
- ``tcp-listen://127.0.0.1:PORT``: wait for a sender;
- ``udp://127.0.0.1:PORT``: datagrams of lines;
- ``follow:PATH``: a file another program appends to;
- a scheme registered by a third-party package under the entry-point group
  ``radioguide.count_sources`` (a callable taking the URI and returning a
  :class:`~radioguide.probe.stream.CountStream`).

Every URI takes ``format=`` (a preset of :data:`~radioguide.probe.formats.PRESETS` or a
regular expression, URL-encoded; default ``auto``) and ``dwell=`` (the default dwell, s).
"""

from __future__ import annotations

from importlib.metadata import entry_points
from urllib.parse import parse_qs, urlsplit

from radioguide.errors import ConfigError
from radioguide.probe.formats import LineFormat
from radioguide.probe.stream import CountStream
from radioguide.probe.transports import (
    FollowFile,
    LineTransport,
    SerialPort,
    TcpClient,
    TcpListener,
    UdpPort,
)

__all__ = ["ENTRY_POINT_GROUP", "SCHEMES", "is_stream_uri", "open_count_source"]

ENTRY_POINT_GROUP = "radioguide.count_sources"
SCHEMES = ("serial", "tcp", "tcp-listen", "udp", "follow")


def _plugins() -> dict[str, object]:
    return {ep.name: ep for ep in entry_points(group=ENTRY_POINT_GROUP)}


def is_stream_uri(text: str) -> bool:
    """Whether ``--counts`` names a live source, not a recorded CSV file.

    A URI of an unknown scheme counts as a source (to be refused as such); a Windows drive
    letter is no scheme.
    """
    scheme, sep, rest = text.partition(":")
    if not sep or len(scheme) < 2:
        return False
    return scheme in SCHEMES or rest.startswith("//") or scheme in _plugins()


def _host_port(uri: str, host: str, port: int | None) -> tuple[str, int]:
    if not host or port is None:
        raise ConfigError(f"{uri}: give HOST:PORT")
    return host, port


def open_count_source(uri: str) -> CountStream:
    """The count stream a URI names (not started: :meth:`CountStream.start` opens it).

    Raises:
        ConfigError: On an unknown scheme or a malformed URI or option.
    """
    scheme = uri.split(":", 1)[0] if ":" in uri else ""
    if scheme not in SCHEMES:
        plugin = _plugins().get(scheme)
        if plugin is None or len(scheme) < 2:
            raise ConfigError(f"{uri}: unknown count source; use a counts CSV or one of "
                              f"{', '.join(f'{s}:' for s in SCHEMES + tuple(_plugins()))}")
        stream = plugin.load()(uri)  # type: ignore[attr-defined]
        if not isinstance(stream, CountStream):
            raise ConfigError(f"{uri}: the {scheme} plug-in gave no CountStream")
        return stream
    parts = urlsplit(uri if scheme != "follow" or uri.startswith("follow://")
                     else "follow://" + uri[len("follow:"):])
    query = {k: v[-1] for k, v in parse_qs(parts.query).items()}
    unknown = set(query) - {"format", "dwell", "baud"}
    if unknown:
        raise ConfigError(f"{uri}: unknown option(s) {', '.join(sorted(unknown))} "
                          f"(format, dwell, baud)")
    try:
        port = parts.port
        dwell = float(query.get("dwell", "0.1"))
        baud = int(query.get("baud", "115200"))
    except ValueError as exc:
        raise ConfigError(f"{uri}: {exc}") from None
    if not dwell > 0 or baud <= 0:
        raise ConfigError(f"{uri}: dwell and baud must be positive")
    transport: LineTransport
    if scheme == "serial":
        if not parts.path:
            raise ConfigError(f"{uri}: give the port, e.g. serial:///dev/ttyUSB0")
        transport = SerialPort(parts.path, baud)
    elif scheme == "follow":
        path = (parts.netloc + parts.path) if parts.netloc else parts.path
        if not path:
            raise ConfigError(f"{uri}: give the file, e.g. follow:counts.csv")
        transport = FollowFile(path)
    elif scheme == "tcp":
        transport = TcpClient(*_host_port(uri, parts.hostname or "", port))
    elif scheme == "tcp-listen":
        transport = TcpListener(*_host_port(uri, parts.hostname or "", port))
    else:
        transport = UdpPort(*_host_port(uri, parts.hostname or "", port))
    return CountStream(transport, LineFormat(query.get("format", "auto")), default_dwell_s=dwell)

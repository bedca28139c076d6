"""The gamma probe's live readings: line formats, transports, a threaded stream, URIs.

``open_count_source("tcp://127.0.0.1:5000").start()`` reads a probe's lines in a thread;
:class:`StreamCounts` hands each frame of a session the readings that arrived for it.
"""

from radioguide.probe.counts import RECORD_COLUMNS, StreamCounts
from radioguide.probe.formats import PRESETS, LineFormat, ParsedLine
from radioguide.probe.stream import CountStream, ProbeReading, StreamEvent
from radioguide.probe.transports import (
    FollowFile,
    LineTransport,
    SerialPort,
    TcpClient,
    TcpListener,
    UdpPort,
)
from radioguide.probe.uri import ENTRY_POINT_GROUP, SCHEMES, is_stream_uri, open_count_source

__all__ = ["ENTRY_POINT_GROUP", "PRESETS", "RECORD_COLUMNS", "SCHEMES", "CountStream",
           "FollowFile", "LineFormat", "LineTransport", "ParsedLine", "ProbeReading",
           "SerialPort", "StreamCounts", "StreamEvent", "TcpClient", "TcpListener", "UdpPort",
           "is_stream_uri", "open_count_source"]

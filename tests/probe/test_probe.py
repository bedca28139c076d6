"""Live count sources: line formats, transports (TCP, UDP, a growing file, a serial port),
reconnection, malformed lines, URIs, and readings handed to frames with an offset."""

from __future__ import annotations

import logging
import os
import socket
import threading
import time

import pytest

from radioguide.errors import ConfigError, DataError
from radioguide.probe import (
    CountStream,
    LineFormat,
    StreamCounts,
    TcpListener,
    is_stream_uri,
    open_count_source,
)
from radioguide.runtime import Frame


def _wait(condition, timeout=5.0):
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        if condition():
            return True
        time.sleep(0.02)
    return False


def _collect(stream: CountStream, n: int, timeout=5.0):
    got = []
    assert _wait(lambda: got.extend(stream.take()) or len(got) >= n, timeout), got
    return got


@pytest.mark.parametrize("spec,line,expected", [
    ("auto", "42", (42, None, None)),
    ("auto", "1.5, 42", (42, 1.5, None)),
    ("auto", "1.5;42;0.1", (42, 1.5, 0.1)),
    ("counts", " 7 ", (7, None, None)),
    ("time,counts", "2e1 3", (3, 20.0, None)),
    ("time,counts,dwell", "0.2,5,0.05", (5, 0.2, 0.05)),
    (r"CPS=(?P<counts>\d+) T=(?P<time>[\d.]+)", "CPS=12 T=3.25", (12, 3.25, None)),
])
def test_line_formats(spec, line, expected):
    parsed = LineFormat(spec).parse(line)
    assert (parsed.counts, parsed.time_s, parsed.dwell_s) == expected


@pytest.mark.parametrize("spec,line,message", [
    ("auto", "abc", "does not match"),
    ("auto", "1.0,-3", "non-negative integer"),
    ("counts", "2.5", "non-negative integer"),
    ("time,counts,dwell", "1,5,0", "dwell must be positive"),
    ("time,counts,dwell", "1,100000000,0.1", "beyond a gamma probe"),
    ("time,counts", "nan,5", "does not match"),
])
def test_bad_lines_are_data_errors(spec, line, message):
    with pytest.raises(DataError, match=message):
        LineFormat(spec).parse(line)


def test_bad_formats_are_config_errors():
    with pytest.raises(ConfigError, match="no \\(\\?P<counts>"):
        LineFormat(r"(?P<time>\d+)")
    with pytest.raises(ConfigError, match="not a regular expression"):
        LineFormat("(")
    with pytest.raises(ConfigError, match="unknown group"):
        LineFormat(r"(?P<counts>\d+) (?P<rate>\d+)")


def _free_port(kind=socket.SOCK_STREAM) -> int:
    with socket.socket(socket.AF_INET, kind) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def test_tcp_client_reads_lines_and_reconnects_when_the_server_returns(caplog):
    port = _free_port()
    server = socket.socket()
    server.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
    server.bind(("127.0.0.1", port))
    server.listen(1)

    def serve(lines):
        conn, _ = server.accept()
        with conn:
            for ln in lines:
                conn.sendall(ln.encode())
                time.sleep(0.01)

    first = threading.Thread(target=serve, args=(["0.1,5\n", "0.2,garbage\n", "0.2,", "7\n"],))
    first.start()
    stream = open_count_source(f"tcp://127.0.0.1:{port}?format=time,counts")
    stream.reconnect_s = 0.1
    with caplog.at_level(logging.WARNING, "radioguide.probe"), stream:
        got = _collect(stream, 2)
        assert [(r.counts, r.source_time_s) for r in got] == [(5, 0.1), (7, 0.2)]
        assert got[1].dwell_s == pytest.approx(0.1)  # from the previous reading's time
        assert got[0].host_time_s <= got[1].host_time_s
        assert stream.malformed == 1
        first.join()
        assert _wait(lambda: not stream.connected)  # the server hung up
        second = threading.Thread(target=serve, args=(["0.3,9\n"],))
        second.start()
        assert [r.counts for r in _collect(stream, 1)] == [9]
        second.join()
    server.close()
    messages = [e.message for e in stream.events]
    assert any("reconnecting" in m for m in messages) and "reconnected" in messages
    assert any("malformed" in r.message for r in caplog.records)


def test_malformed_lines_are_counted_and_logged_once_a_second(caplog):
    listener = TcpListener("127.0.0.1", 0)
    stream = CountStream(listener, LineFormat("counts"))
    with caplog.at_level(logging.WARNING, "radioguide.probe"), stream, \
            socket.create_connection(("127.0.0.1", listener.port)) as client:
        client.sendall(b"".join(b"x%d\n" % i for i in range(200)) + b"3\n")
        got = _collect(stream, 1)
    assert [r.counts for r in got] == [3] and stream.malformed == 200
    assert sum("malformed" in r.message for r in caplog.records) == 1


def test_udp_datagrams_of_lines():
    port = _free_port(socket.SOCK_DGRAM)
    with open_count_source(f"udp://127.0.0.1:{port}?format=counts&dwell=0.25") as stream, \
            socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as sender:
        sender.sendto(b"4\n5\n", ("127.0.0.1", port))
        got = _collect(stream, 2)
    assert [r.counts for r in got] == [4, 5] and got[0].dwell_s == 0.25


def test_a_growing_file_is_followed_from_its_header_on(tmp_path):
    path = tmp_path / "counts.csv"
    path.write_text("time_s,counts,dwell_s\n0.0,3,0.1\n")
    with open_count_source(f"follow:{path}") as stream:
        assert [r.counts for r in _collect(stream, 1)] == [3]
        with open(path, "a") as fh:
            fh.write("0.1,4,0.1\n0.2,")
            fh.flush()
            assert [r.counts for r in _collect(stream, 1)] == [4]
            time.sleep(0.2)
            assert stream.take() == []  # half a line waits for its end
            fh.write("5,0.1\n")
        assert [r.counts for r in _collect(stream, 1)] == [5]
    assert stream.malformed == 0  # the header is no malformed line


def test_a_serial_port_against_a_pseudo_terminal():
    master, slave = os.openpty()
    port = os.ttyname(slave)
    with open_count_source(f"serial://{port}?baud=9600&format=counts") as stream:
        os.write(master, b"11\r\n12\r\n")
        assert [r.counts for r in _collect(stream, 2)] == [11, 12]
    os.close(master)
    os.close(slave)


@pytest.mark.parametrize("uri,error,message", [
    ("carrier-pigeon://x", ConfigError, "unknown count source"),
    ("tcp://127.0.0.1", ConfigError, "HOST:PORT"),
    ("tcp://127.0.0.1:5000?colour=red", ConfigError, "unknown option"),
    ("udp://127.0.0.1:5000?dwell=-1", ConfigError, "positive"),
    ("serial://", ConfigError, "give the port"),
    ("tcp://127.0.0.1:5000?format=(", ConfigError, "regular expression"),
])
def test_bad_uris(uri, error, message):
    with pytest.raises(error, match=message):
        open_count_source(uri)


@pytest.mark.parametrize("uri,message", [
    ("serial:///dev/does-not-exist", "cannot open"),
    ("follow:/nonexistent/counts.csv", "cannot open"),
])
def test_a_source_that_cannot_open_fails_at_start(uri, message):
    with pytest.raises(DataError, match=message):
        open_count_source(uri).start()


def test_a_refused_tcp_port_fails_at_start():
    with pytest.raises(DataError, match="cannot open"):
        open_count_source(f"tcp://127.0.0.1:{_free_port()}").start()


def test_stream_uris_are_told_from_files():
    assert is_stream_uri("tcp://h:1") and is_stream_uri("follow:c.csv")
    assert is_stream_uri("carrier-pigeon://x")  # then an unknown scheme, not a missing file
    assert not is_stream_uri("counts.csv") and not is_stream_uri("C:/data/counts.csv")


class _Scripted(CountStream):
    """A stream whose readings the test puts in (host times chosen by the test)."""

    def __init__(self):
        super().__init__(TcpListener("127.0.0.1", 0))
        self.queue = []
        self.connected = True

    def take(self):
        out, self.queue = self.queue, []
        return out

    def close(self):
        self.closed = True


def _frame(i, host):
    return Frame(i, 0.04 * i, None, None, host_time_s=host)  # type: ignore[arg-type]


def test_readings_go_to_the_frame_they_arrived_for_with_the_offset(tmp_path):
    from radioguide.probe import RECORD_COLUMNS, ProbeReading

    stream = _Scripted()
    with StreamCounts(stream, offset_s=0.15, record=tmp_path / "counts.csv") as counts:
        stream.queue = [ProbeReading(3, 0.1, 1.0, 100.10), ProbeReading(4, 0.1, 1.1, 100.20)]
        # frame at host 100.00: the first reading (100.10 - 0.15 = 99.95) is due, not the second
        assert counts.reading(_frame(0, 100.00)) == (3, pytest.approx(0.1))
        assert counts.reading(_frame(1, 100.04)) == (0, 0.0)
        assert counts.reading(_frame(2, 100.08)) == (4, pytest.approx(0.1))
        assert counts.silent_s == pytest.approx(0.0)  # the newest reading arrived after it
        assert counts.reading(_frame(3, 101.0)) == (0, 0.0)
        assert counts.silent_s == pytest.approx(0.8) and counts.status() is None
        # 3.3 s without a reading: shown as silent, not as zero counts, and noted
        assert counts.reading(_frame(4, 103.5)) == (0, 0.0)
        assert counts.status() == "probe silent 3 s"
        stream.connected = False
        assert counts.status() == "count source lost: reconnecting"
        stream.connected = True
        stream.queue = [ProbeReading(5, 0.1, 3.6, 103.6)]  # after the last frame
        assert not (tmp_path / "counts.csv").exists()  # renamed into place at the end
    assert stream.closed and counts.handed == 2
    assert [n["message"] for n in counts.notes] == ["probe silent 3 s"]
    assert counts.notes[0]["time_s"] == pytest.approx(0.16)
    rows = [ln.split(",") for ln in (tmp_path / "counts.csv").read_text().splitlines()]
    assert tuple(rows[0]) == RECORD_COLUMNS
    assert [(float(r[0]), int(r[1]), r[-1]) for r in rows[1:]] == [
        (pytest.approx(-0.05), 3, "0"), (pytest.approx(0.05), 4, "2"),
        (pytest.approx(3.45), 5, "")]  # every reading recorded; the last went to no frame
    assert [float(r[5]) for r in rows[1:]] == [0.15, 0.15, 0.15]

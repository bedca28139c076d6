"""A live session's view in a web browser: the AR video, the count rate, tracking, controls.

OpenCV is headless on most machines that run a session; a browser is everywhere.
:class:`WebView` is a session sink that serves, from the standard library's threaded HTTP
server (bound to 127.0.0.1 unless told otherwise):

- ``/``: the page (AR video, count rate and a strip chart of it, tracking state, latency,
  drops, the count source's state, and buttons to take a background reading, clear the map and
  pause or resume the recording);
- ``/stream.mjpg``: the AR view as MJPEG (``multipart/x-mixed-replace``), ``/frame.jpg``: the
  newest frame;
- ``/state.json``: the figures the page shows, with the rate history of the last minute;
- ``POST /control/<action>``: a request to the session
  (:class:`radioguide.runtime.SessionControls`; 404 for an unknown action).

Frames are JPEG-encoded only when a browser asks for them, in the server's threads.
"""

from __future__ import annotations

import json
import threading
import time
from collections import deque
from collections.abc import Callable
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer
from importlib import resources
from typing import Any

import cv2
import numpy as np
from numpy.typing import NDArray

from radioguide.errors import DataError
from radioguide.runtime import ACTIONS, Frame, FrameOutput, SessionControls

__all__ = ["WebView"]

_HISTORY_S = 60.0
_BOUNDARY = "radioguideframe"


class WebView:
    """Serves the session's view to browsers while the session runs.

    Args:
        port: The TCP port (0: any free one; see :attr:`port`).
        host: The address to bind (127.0.0.1: this machine only).
        controls: Where the buttons' requests go (None: the page has no controls).
        figures: Further figures for the page, asked each frame (e.g. the background in use:
            ``{"background_cps": ..., "count_status": ...}``).
        jpeg_quality: JPEG quality of the frames, 1-100.

    Attributes:
        port: The bound port.
        url: The page's address.

    Raises:
        DataError: If the port cannot be bound.
    """

    def __init__(self, port: int = 8765, host: str = "127.0.0.1",
                 controls: SessionControls | None = None,
                 figures: Callable[[], dict[str, Any]] | None = None,
                 jpeg_quality: int = 80) -> None:
        self.controls, self.figures = controls, figures
        self.jpeg_quality = int(jpeg_quality)
        self._lock = threading.Condition()
        self._image: NDArray[np.uint8] | None = None
        self._jpeg: bytes | None = None
        self._seq = 0
        self._state: dict[str, Any] = {"frame": None, "ended": False}
        self._history: deque[tuple[float, float | None]] = deque()
        self._latency: deque[float] = deque(maxlen=250)
        self._dropped = 0
        try:
            self._server = ThreadingHTTPServer((host, port), self._handler())
        except OSError as exc:
            raise DataError(f"web view: cannot listen on {host}:{port}: "
                            f"{exc.strerror or exc}") from None
        self._server.daemon_threads = True
        self.host, self.port = host, int(self._server.server_address[1])
        self.url = f"http://{host}:{self.port}/"
        self._thread: threading.Thread | None = None

    def __enter__(self) -> WebView:
        self._thread = threading.Thread(target=self._server.serve_forever, name="web-view",
                                        daemon=True)
        self._thread.start()
        return self

    def __exit__(self, *exc: object) -> None:
        with self._lock:
            self._state["ended"] = True
            self._lock.notify_all()
        self._server.shutdown()
        self._server.server_close()

    def write(self, frame: Frame, output: FrameOutput) -> None:
        """Make the frame the one served, and update the figures."""
        image = output.image if output.image is not None else frame.left
        latency = output.latency_s.get("capture_to_overlay")
        rate = output.window_rate_cps
        with self._lock:
            self._image, self._jpeg = image, None
            self._seq += 1
            self._history.append((frame.time_s, rate))
            while self._history and self._history[0][0] < frame.time_s - _HISTORY_S:
                self._history.popleft()
            if latency is not None:
                self._latency.append(1000.0 * latency)
            self._dropped += int(frame.extra.get("dropped_before", 0))
            lat = np.asarray(self._latency) if self._latency else np.full(1, np.nan)
            track = output.track
            self._state.update({
                "frame": frame.index, "time_s": frame.time_s,
                "rate_cps": rate, "frame_counts": output.counts,
                "count_status": frame.extra.get("count_status"),
                "tracking": {"detected": track.detected, "tracked_by": track.tracked_by,
                             "quality": track.quality},
                "sensing": (None if output.sensing is None or not output.sensing.found
                            else {"distance_mm": output.sensing.distance_mm}),
                "hot_spots": len(output.hot_spots),
                "latency_ms": {"last": None if latency is None else 1000.0 * latency,
                               "p95": float(np.nanpercentile(lat, 95))},
                "dropped": self._dropped,
                "recording": self.controls.recording if self.controls else True})
            if self.figures is not None:
                self._state.update(self.figures())
            self._lock.notify_all()

    def state(self) -> dict[str, Any]:
        """What ``/state.json`` serves now."""
        with self._lock:
            return {**self._state, "history": [list(h) for h in self._history],
                    "controls": list(ACTIONS) if self.controls is not None else []}

    def _jpeg_now(self) -> tuple[int, bytes | None]:
        with self._lock:
            if self._jpeg is None and self._image is not None:
                ok, buf = cv2.imencode(".jpg", cv2.cvtColor(self._image, cv2.COLOR_RGB2BGR),
                                       [cv2.IMWRITE_JPEG_QUALITY, self.jpeg_quality])
                self._jpeg = buf.tobytes() if ok else None
            return self._seq, self._jpeg

    def _next_jpeg(self, after: int, timeout_s: float = 2.0) -> tuple[int, bytes | None]:
        with self._lock:
            self._lock.wait_for(lambda: self._seq > after or self._state["ended"], timeout_s)
        return self._jpeg_now()

    def _handler(self) -> type[BaseHTTPRequestHandler]:
        view = self

        class Handler(BaseHTTPRequestHandler):
            def log_message(self, format: str, *args: Any) -> None:  # noqa: A002
                return  # no line per request on the session's console

            def _send(self, status: int, body: bytes, kind: str) -> None:
                self.send_response(status)
                self.send_header("Content-Type", kind)
                self.send_header("Content-Length", str(len(body)))
                self.send_header("Cache-Control", "no-store")
                self.end_headers()
                self.wfile.write(body)

            def do_GET(self) -> None:  # noqa: N802 (the standard library's name)
                path = self.path.split("?")[0]
                if path == "/":
                    page = resources.files("radioguide.live").joinpath("web_view.html")
                    self._send(200, page.read_bytes(), "text/html; charset=utf-8")
                elif path == "/state.json":
                    from radioguide.utils.jsonio import dumps_clean

                    self._send(200, dumps_clean(view.state()).encode(), "application/json")
                elif path == "/frame.jpg":
                    _, jpeg = view._jpeg_now()
                    if jpeg is None:
                        self._send(503, b"no frame yet", "text/plain")
                    else:
                        self._send(200, jpeg, "image/jpeg")
                elif path == "/stream.mjpg":
                    self._stream()
                else:
                    self._send(404, b"not found", "text/plain")

            def _stream(self) -> None:
                self.send_response(200)
                self.send_header("Content-Type",
                                 f"multipart/x-mixed-replace; boundary={_BOUNDARY}")
                self.send_header("Cache-Control", "no-store")
                self.end_headers()
                seen = 0
                try:
                    while not view._state["ended"]:
                        seen, jpeg = view._next_jpeg(seen)
                        if jpeg is None:
                            continue
                        self.wfile.write(f"--{_BOUNDARY}\r\nContent-Type: image/jpeg\r\n"
                                         f"Content-Length: {len(jpeg)}\r\n\r\n".encode())
                        self.wfile.write(jpeg + b"\r\n")
                except (BrokenPipeError, ConnectionResetError):
                    return  # the browser went away

            def do_POST(self) -> None:  # noqa: N802
                action = self.path.removeprefix("/control/")
                if view.controls is None or action not in ACTIONS:
                    self._send(404, b"no such control", "text/plain")
                    return
                view.controls.request(action)
                self._send(200, json.dumps({"requested": action,
                                            "at": time.time()}).encode(), "application/json")

        return Handler

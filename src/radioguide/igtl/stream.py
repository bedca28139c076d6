"""The AR pipeline's results as OpenIGTLink messages, named as PLUS names them.

Per frame: TRANSFORM ``ProbeToCamera`` (``T_cam_probe``, mm; none when the probe is not
detected, as PLUS sends no transform for an invalid tool), POINT ``SensingPoint`` (the sensing
point, mm, camera frame; none when there is none), STRING ``CountRate`` (``"123.4 cps"``, or
``"no reading"``) and, every ``image_every`` frames, IMAGE ``ArView`` (the AR frame, RGB, one
slice, 1 mm per pixel, identity IJK-to-world). TRANSFORM ``ProbeTipToProbe`` is sent once, and
again to every client that connects later. Every ``map_every`` frames and at the end, POLYDATA
``GammaMap``: the tissue surface with the gamma map as colours (:mod:`radioguide.igtl.polydata`).
Timestamps are the frames' capture times.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, fields

import numpy as np
from numpy.typing import NDArray
from pyigtl.messages import ImageMessage, MessageBase, PointMessage, StringMessage, TransformMessage

from radioguide.gamma.gamma_map import GammaMap
from radioguide.gamma.mosaic import GammaMosaic
from radioguide.igtl.polydata import GammaMapMessage
from radioguide.igtl.server import IgtlServer, check_device_name
from radioguide.runtime.frame import Frame, FrameOutput

__all__ = ["IgtlNames", "PipelineStreamer", "frame_messages"]


@dataclass(frozen=True)
class IgtlNames:
    """Device names (PLUS convention ``FromToTo``; at most 20 ASCII bytes, checked)."""

    probe: str = "ProbeToCamera"
    tip: str = "ProbeTipToProbe"
    point: str = "SensingPoint"
    rate: str = "CountRate"
    image: str = "ArView"
    gamma_map: str = "GammaMap"

    def __post_init__(self) -> None:
        for f in fields(self):
            check_device_name(getattr(self, f.name))


def frame_messages(out: FrameOutput, timestamp: float, names: IgtlNames | None = None,
                   with_image: bool = False) -> list[MessageBase]:
    """One frame's messages.

    Args:
        out: The pipeline's output for the frame.
        timestamp: Capture time, seconds since 1970.
        names: Device names.
        with_image: Add the AR view (when it was drawn).
    """
    n = names or IgtlNames()
    msgs: list[MessageBase] = []
    T = np.asarray(out.track.T_cam_probe, dtype=np.float64)
    if out.track.detected and np.all(np.isfinite(T)):
        msgs.append(TransformMessage(T, timestamp=timestamp, device_name=n.probe))
    s = out.sensing
    if s is not None and s.found:
        msgs.append(PointMessage(positions=np.asarray(s.point_mm, np.float64).reshape(1, 3),
                                 names=[n.point], timestamp=timestamp, device_name=n.point))
    rate = out.rate_cps
    msgs.append(StringMessage("no reading" if rate is None else f"{rate:.1f} cps",
                              timestamp=timestamp, device_name=n.rate))
    if with_image and out.image is not None:
        msgs.append(ImageMessage(np.ascontiguousarray(out.image)[np.newaxis],
                                 timestamp=timestamp, device_name=n.image))
    return msgs


class PipelineStreamer:
    """Streams every frame of a run to an :class:`IgtlServer`.

    A session's output sink (:class:`radioguide.runtime.OutputSink`); the server stays open
    when the sink closes.

    Args:
        server: The server.
        names: Device names.
        image_every: Send the AR view every this many frames (0: never).
        T_probe_tip: (4, 4) the tip in the probe frame (identity: frame P's origin is the tip).
        gamma_map: Gives the session's gamma map (e.g. ``lambda: pipeline.explored_map``;
            None: no map is sent).
        map_every: Send the map every this many frames (and when the session ends).
    """

    def __init__(self, server: IgtlServer, names: IgtlNames | None = None, image_every: int = 5,
                 T_probe_tip: NDArray[np.float64] | None = None,
                 gamma_map: Callable[[], GammaMap | GammaMosaic | None] | None = None,
                 map_every: int = 25) -> None:
        self.server, self.names, self.image_every = server, names or IgtlNames(), image_every
        self.gamma_map, self.map_every = gamma_map, map_every
        self.maps_sent = 0
        self._last_timestamp = 0.0
        tip = np.eye(4) if T_probe_tip is None else np.asarray(T_probe_tip, np.float64)
        server.send([TransformMessage(tip, device_name=self.names.tip)], on_connect=True)
        self.sent = 0

    def send(self, out: FrameOutput, timestamp: float) -> None:
        """Queue one frame's messages (never blocks)."""
        with_image = self.image_every > 0 and out.frame % self.image_every == 0
        self.server.send(frame_messages(out, timestamp, self.names, with_image))
        self.sent += 1
        self._last_timestamp = timestamp
        if self.map_every > 0 and out.frame % self.map_every == self.map_every - 1:
            self.send_map(timestamp)

    def send_map(self, timestamp: float | None = None) -> bool:
        """Queue the gamma map as POLYDATA now; whether there was one to send."""
        gamma_map = self.gamma_map() if self.gamma_map is not None else None
        if gamma_map is None:
            return False
        self.server.send([GammaMapMessage(gamma_map, timestamp, self.names.gamma_map)])
        self.maps_sent += 1
        return True

    def __enter__(self) -> PipelineStreamer:
        return self

    def __exit__(self, *exc: object) -> None:
        self.send_map(self._last_timestamp or None)  # the map as the session left it

    def write(self, frame: Frame, output: FrameOutput) -> None:
        """Queue the frame's messages, stamped with its wall-clock time."""
        self.send(output, frame.wall_time_s)

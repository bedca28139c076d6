"""``--counts sim://``: a simulated gamma probe over the phantom's sources, for dry runs.

Counts come from the count model (:class:`radioguide.gamma.CountModel`) at the probe's
tracked pose, in real time: every ``1/rate`` s a Poisson reading of that dwell is drawn for the
last pose the session tracked (the background alone while the probe is not tracked), as a
``time,counts,dwell`` line. The sources are those of a demo's ``truth.json`` (left camera frame
of the first frame, so the camera must not move). The session hands the transport its outputs
through :meth:`SimulatedProbe.observe` (a transport with ``observe`` watches the session).

``sim://?truth=demo_out/truth.json&rate=10&seed=0&activity=2`` (``activity`` in MBq replaces
the file's). Registered as the ``sim`` scheme of the ``radioguide.count_sources`` entry-point
group, so the product's count sources never import the phantom.
"""

from __future__ import annotations

import json
import threading
import time
from collections.abc import Iterator
from pathlib import Path
from urllib.parse import parse_qs, urlsplit

import numpy as np
from numpy.typing import NDArray

from radioguide.errors import ConfigError
from radioguide.gamma.counts import CountModel, SourceInCamera
from radioguide.probe.formats import LineFormat
from radioguide.probe.stream import CountStream
from radioguide.runtime.frame import FrameOutput

__all__ = ["SimulatedProbe", "open_sim", "read_truth_sources"]


def read_truth_sources(path: str | Path, activity_mbq: float | None = None
                       ) -> list[SourceInCamera]:
    """The sources of a demo's ``truth.json``.

    Raises:
        ConfigError: If the file is missing or not a demo's truth.
    """
    p = Path(path)
    try:
        truth = json.loads(p.read_text(encoding="utf-8"))
        sources = []
        for s in truth["sources"]:
            pos = np.asarray(s["position_mm"], float)
            above = np.asarray(s["surface_above_mm"], float)
            normal = (above - pos) / max(float(np.linalg.norm(above - pos)), 1e-9)
            activity = activity_mbq if activity_mbq is not None else float(
                s.get("activity_mbq", 2.0))
            sources.append(SourceInCamera(pos, float(s["depth_mm"]), activity, normal))
    except OSError as exc:
        raise ConfigError(f"sim://: {p}: {exc.strerror or exc}") from None
    except (ValueError, KeyError, TypeError):
        raise ConfigError(f"sim://: {p}: not a demo's truth.json") from None
    return sources


class SimulatedProbe:
    """A line transport that counts, in real time, what the probe would at its tracked pose.

    Args:
        sources: The sources, camera frame.
        rate_hz: Readings per second.
        seed: Seeds the Poisson draws.
        model: The probe's count model.
    """

    def __init__(self, sources: list[SourceInCamera], rate_hz: float = 10.0, seed: int = 0,
                 model: CountModel | None = None) -> None:
        self.sources, self.rate_hz = sources, float(rate_hz)
        self.model = model or CountModel()
        self.name = f"sim://({len(sources)} sources, {rate_hz:g} readings/s)"
        self._rng = np.random.default_rng(seed)
        self._pose: NDArray[np.float64] | None = None
        self._lock = threading.Lock()
        self._closed = threading.Event()
        self._start = time.perf_counter()

    def open(self) -> None:
        """Start counting."""
        self._start = time.perf_counter()

    def observe(self, output: FrameOutput, wall_time_s: float = 0.0) -> None:
        """Take the session's latest tracked pose (a ``CallbackSink`` callback)."""
        if output.track.detected:
            with self._lock:
                self._pose = output.track.T_cam_probe.copy()

    def expected_cps(self) -> float:
        """The count rate at the last tracked pose (the background without one)."""
        with self._lock:
            pose = self._pose
        if pose is None:
            return self.model.background_cps
        return self.model.rate(pose[:3, 3], pose[:3, 2], self.sources)

    def lines(self) -> Iterator[str]:
        """``time,counts,dwell`` every ``1/rate_hz`` s until closed."""
        dwell = 1.0 / self.rate_hz
        k = 0
        while not self._closed.is_set():
            k += 1
            due = self._start + k * dwell
            if self._closed.wait(max(0.0, due - time.perf_counter())):
                return
            counts = self.model.sample(self.expected_cps(), dwell, self._rng)
            yield f"{due - self._start:.4f},{counts},{dwell:.4f}"

    def close(self) -> None:
        """Stop."""
        self._closed.set()


def open_sim(uri: str) -> CountStream:
    """The ``sim://`` count source (the entry point).

    Raises:
        ConfigError: On a missing ``truth=``, an unknown option or a bad value.
    """
    query = {k: v[-1] for k, v in parse_qs(urlsplit(uri).query).items()}
    unknown = set(query) - {"truth", "rate", "seed", "activity"}
    if unknown:
        raise ConfigError(f"{uri}: unknown option(s) {', '.join(sorted(unknown))} "
                          f"(truth, rate, seed, activity)")
    if "truth" not in query:
        raise ConfigError(f"{uri}: give the sources: sim://?truth=DEMO_OUT/truth.json")
    try:
        rate = float(query.get("rate", "10"))
        seed = int(query.get("seed", "0"))
        activity = float(query["activity"]) if "activity" in query else None
    except ValueError as exc:
        raise ConfigError(f"{uri}: {exc}") from None
    if not rate > 0 or (activity is not None and not activity > 0):
        raise ConfigError(f"{uri}: rate and activity must be positive")
    probe = SimulatedProbe(read_truth_sources(query["truth"], activity), rate, seed)
    return CountStream(probe, LineFormat("time,counts,dwell"))

"""What ``radioguide run`` shares between recordings and live cameras.

The session's options, its learned models, its pipeline and its OpenIGTLink stream.
"""

from __future__ import annotations

from contextlib import ExitStack
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import typer


@dataclass(frozen=True)
class SessionOptions:
    """The options of a run that do not depend on where the frames come from.

    Attributes:
        calib: Calibration YAML.
        marker: The probe's ``marker.json``.
        out: Output folder.
        tbr: Hot-spot target-to-background ratio.
        background_cps: A measured background rate, cps (None: estimated from the map).
        depth_model: A depth checkpoint as the surface source (None: stereo matching).
        seg_model: A tool-segmenter checkpoint (None: the tracked probe's silhouette only).
        backend: ``torch`` or ``onnx`` for the learned models.
        igtl: Stream to OpenIGTLink.
        igtl_port: Its port.
        igtl_host: The address it binds.
        igtl_image_every: Send the AR view every N frames (0: never).
        network_baseline_mm: One camera with ``depth_model``: the baseline of the rig the
            network was trained on, mm.
        surface_every: Recompute the surface every N frames (0: only the first frame's;
            None: the default of recordings, or of live sessions).
    """

    calib: Path
    marker: Path
    out: Path
    tbr: float = 2.0
    background_cps: float | None = None
    depth_model: Path | None = None
    seg_model: Path | None = None
    backend: str = "torch"
    igtl: bool = False
    igtl_port: int = 18944
    igtl_host: str = "127.0.0.1"
    igtl_image_every: int = 5
    network_baseline_mm: float | None = None
    surface_every: int | None = None

    def model_summary(self, learned: bool) -> dict[str, str]:
        """``backend`` and ``surface_source`` of ``summary.json`` (without a fixed surface)."""
        return {"backend": self.backend if learned else "none",
                "surface_source": (f"network {self.depth_model} ({self.backend})"
                                   if self.depth_model is not None else "stereo SGBM + WLS")}


def network_rig(rig: Any, baseline_mm: float | None) -> Any:
    """The rig a depth network runs on: the stereo rig, or one camera beside itself.

    A monocular network's depth is in the scale of the stereo rig it was trained on; with one
    camera, that rig is the camera and a copy of it ``baseline_mm`` to its right (its
    rectified view is the undistorted camera).

    Raises:
        DataError: One camera without ``baseline_mm``.
    """
    import numpy as np

    from radioguide.errors import DataError
    from radioguide.geometry.stereo import StereoRig

    if isinstance(rig, StereoRig):
        return rig
    if baseline_mm is None:
        raise DataError("a depth network with a one-camera calibration needs "
                        "--network-baseline-mm (the baseline of the rig it was trained on)")
    return StereoRig(left=rig, right=rig, R=np.eye(3), T=np.array([-baseline_mm, 0.0, 0.0]))


def learned_models(rig: Any, depth_model: Path | None, seg_model: Path | None, backend: str,
                   stereo: bool) -> tuple[Any, Any]:
    """The depth network and tool segmenter of a run (None where not asked for).

    Args:
        rig: The rig the network runs on (:func:`network_rig`).
        depth_model: The depth checkpoint, or None.
        seg_model: The segmenter checkpoint, or None.
        backend: ``torch`` or ``onnx``.
        stereo: Whether a right view comes.

    Raises:
        DataError: On an unreadable checkpoint, or a stereo depth network without a right view.
        ModuleNotFoundError: Without the ``learn`` extra (torch) installed.
    """
    from radioguide.errors import DataError

    network = segmenter = None
    if depth_model is not None:
        from radioguide.depth import NetworkDepth
        from radioguide.geometry.stereo import rectified_view

        K_rect, baseline, _ = rectified_view(rig)
        network = NetworkDepth(depth_model, float(K_rect[0, 0]), baseline, backend=backend)
        if network.stereo and not stereo:
            raise DataError(f"{depth_model} is a stereo network: give the right view too")
    if seg_model is not None:
        from radioguide.segmentation.inference import NetworkSegmenter

        segmenter = NetworkSegmenter(seg_model, backend=backend)
    return network, segmenter


def build_pipeline(rig: Any, marker: Any, options: SessionOptions, config: Any,
                   stereo: bool, surface: Any = None,
                   surface_schedule: dict[int, int] | None = None) -> tuple[Any, bool]:
    """The session's pipeline, with its learned stages where asked for.

    Args:
        rig: The calibration.
        marker: The probe's marker (:class:`radioguide.marker.MarkerFile`: its design and,
            once calibrated, where the probe is in its frame).
        options: The run's options.
        config: Its :class:`radioguide.runtime.PipelineConfig`.
        stereo: Whether a right view comes.
        surface: A fixed surface (no surface source then).
        surface_schedule: A replayed session's surface updates (see ``ArPipeline``).

    Returns:
        The pipeline, and whether it runs a learned model.
    """
    from radioguide.runtime import ArPipeline, NetworkSurface
    from radioguide.tracking import MarkerTracker

    net_rig = network_rig(rig, options.network_baseline_mm) if options.depth_model else rig
    network, segmenter = learned_models(net_rig, options.depth_model, options.seg_model,
                                        options.backend, stereo)
    source = NetworkSurface(net_rig, network) if network is not None else None
    tracker = MarkerTracker(rig, marker.design, config.stereo_tracking, marker.T_marker_probe)
    pipe = ArPipeline(rig, marker.design, config, surface=surface, surface_source=source,
                      tracker=tracker, segmenter=segmenter, surface_schedule=surface_schedule)
    return pipe, network is not None or segmenter is not None


def igtl_streamer(stack: ExitStack, options: SessionOptions, pipeline: Any = None) -> Any:
    """The OpenIGTLink sink of a run, its server open until ``stack`` closes (None: off).

    With ``pipeline``, its gamma map goes too (POLYDATA ``GammaMap``).
    """
    if not options.igtl:
        return None
    from radioguide.igtl import IgtlServer, PipelineStreamer

    server = stack.enter_context(IgtlServer(options.igtl_port, options.igtl_host))
    typer.echo(f"OpenIGTLink server on {server.host}:{server.port}", err=True)
    return PipelineStreamer(server, image_every=options.igtl_image_every,
                            gamma_map=(lambda: pipeline.explored_map) if pipeline is not None
                            else None)


def output_sinks(stack: ExitStack, options: SessionOptions, pipeline: Any, fps: float,
                 size: tuple[int, int]) -> tuple[list[Any], Any]:
    """The sinks of a run on recorded frames: ar.mp4, frames.jsonl and OpenIGTLink if asked.

    Returns:
        The sinks, and the OpenIGTLink streamer among them (None when off).
    """
    from radioguide.runtime import JsonLinesSink, VideoSink

    streamer = igtl_streamer(stack, options, pipeline)
    sinks: list[Any] = [VideoSink(options.out / "ar.mp4", fps, size),
                        JsonLinesSink(options.out / "frames.jsonl")]
    if streamer is not None:
        sinks.append(streamer)
    return sinks, streamer


def igtl_summary(streamer: Any, options: SessionOptions) -> dict[str, object]:
    """The ``igtl`` entry of ``summary.json``."""
    return {"host": options.igtl_host, "port": streamer.server.port,
            "frames_sent": streamer.sent, "maps_sent": streamer.maps_sent,
            "messages_dropped": streamer.server.dropped}


def write_report(out: Path, first_frame_of: Path | None, title: str) -> Path:
    """Write the run's ``report.html`` (:func:`radioguide.ar.report.write_run_report`).

    The map is drawn over the first frame of ``first_frame_of`` (a video or image folder;
    None: the map alone).
    """
    from radioguide.ar.report import write_run_report
    from radioguide.utils.frames import FrameSource

    image = None
    if first_frame_of is not None:
        image = next(iter(FrameSource(first_frame_of)))[2]
    return write_run_report(out, image, title)

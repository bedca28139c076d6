"""The pipeline's settings (:class:`PipelineConfig`): one frozen dataclass per session."""

from __future__ import annotations

from dataclasses import dataclass, field

from radioguide.ar.overlay import ArStyle
from radioguide.surface.stereo import StereoConfig

__all__ = ["PipelineConfig"]


@dataclass(frozen=True)
class PipelineConfig:
    """Pipeline settings.

    Attributes:
        surface_every: Recompute the stereo surface every N frames and fuse it with the
            earlier ones (0: only the first frame's).
        map_step: Gamma-map cell spacing, px.
        hot_every: Recompute the hot spots every N frames.
        tbr: Target-to-background ratio of a hot spot.
        background_cps: A measured background rate over normal tissue, cps (None: estimated
            from the map; see :class:`~radioguide.gamma.GammaMap`).
        alpha: Poisson significance of a hot spot.
        stereo: Stereo matcher settings.
        style: Overlay styling.
        draw: Draw the overlay (False: numbers only, for speed measurements).
        stereo_tracking: Refine the pose in both images when a right image is given and the
            left pose alone leaves the axis or tip loosely fixed. A mono pose from the two
            marker lines a small probe image shows is nearly planar and tilted by 5-15 degrees
            in some frames of the demo (640 x 512), which moves the sensing point by up to
            10 mm; the right view costs about 20 ms more on the frames that need it.
        camera_moves: Register every frame to the map's reference view (ORB + PnP) so the
            map stays on the tissue; the surface is then recomputed, not fused.
        grow_map: With ``camera_moves``, each keyframe that shows new tissue adds its surface
            to the map (:class:`~radioguide.gamma.mosaic.GammaMosaic`), so readings land on
            any tissue seen; False keeps the reference view's map alone.
        surface_async: Compute the surfaces in a background thread, the first one too:
            frames go on with the last surface until the new one is ready (before the first,
            without a sensing point; an update that falls due while one is running is
            skipped). For live use; what a frame sees then depends on timing, so offline runs
            keep it off to be reproducible (a replay installs each where the session did).
        update_depth_margin: Stereo updates after the first search only the depths the
            current surface spans (0.5-99.5th percentile) widened by this fraction each way
            (None: the whole configured range every time); about 40 % cheaper at
            1280 x 720, where the tissue lies 120-280 mm away and the search starts at 30 mm.
        update_cross_check: Stereo updates match the right view back against the left
            (False: SGBM's own left-right check only; about 40 % cheaper again, with more
            outliers: 95th percentile depth error 7.7 instead of 5.8 mm on a phantom frame).
        rate_window_s: The count-rate readout sums the readings of this many seconds (a
            console integrates ~1 s: one 40 ms frame at 20 cps holds 0.8 counts).
        update_band: Stereo updates after the first match only the rows where the probe
            sensed on the last frame (its footprint and sensing point), widened by this
            fraction of the image height each way, and fuse them in; the other rows keep
            their depth (None: the whole frame every time; so is an update after a frame
            without a sensing point). SGBM's cost is about proportional to the rows: about a
            third at 1280 x 720.
        background_window_s: A background reading taken during a session
            (:meth:`ArPipeline.take_background`) is the rate of this many seconds' readings.
    """

    surface_every: int = 5
    map_step: int = 4
    hot_every: int = 10
    tbr: float = 2.0
    background_cps: float | None = None
    alpha: float = 1e-3
    stereo: StereoConfig = field(default_factory=StereoConfig)
    style: ArStyle = field(default_factory=ArStyle)
    draw: bool = True
    stereo_tracking: bool = True
    camera_moves: bool = False
    grow_map: bool = True
    surface_async: bool = False
    update_depth_margin: float | None = 0.25
    update_cross_check: bool = True
    rate_window_s: float = 1.0
    update_band: float | None = 0.1
    background_window_s: float = 5.0

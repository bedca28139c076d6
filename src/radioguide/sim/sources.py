"""Gamma sources hidden below the phantom's surface (truth for the gamma-count model)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from radioguide.sim.surface import TissueSurface

__all__ = ["GammaSource", "sample_sources"]


@dataclass(frozen=True)
class GammaSource:
    """A point (radius 0) or small spherical source of 99mTc activity.

    Attributes:
        position_mm: (x, y, z) centre in the tissue frame, mm.
        depth_mm: Depth of the centre below the surface point straight above it, mm.
        radius_mm: Sphere radius, mm (0 for a point source).
        activity_mbq: Activity at the start of the session, MBq.
    """

    position_mm: tuple[float, float, float]
    depth_mm: float
    radius_mm: float
    activity_mbq: float

    def to_dict(self) -> dict[str, object]:
        """JSON-serialisable form."""
        return {"position_mm": list(self.position_mm), "depth_mm": self.depth_mm,
                "radius_mm": self.radius_mm, "activity_mbq": self.activity_mbq}


def sample_sources(surface: TissueSurface, count: int, rng: np.random.Generator,
                   depth_range_mm: tuple[float, float] = (2.0, 10.0),
                   margin_mm: float = 50.0) -> list[GammaSource]:
    """Place sources under the surface, away from the phantom's edge and from each other.

    Args:
        surface: The tissue surface.
        count: Number of sources.
        rng: Random generator.
        depth_range_mm: Range of depths below the surface, mm.
        margin_mm: Minimum distance from the phantom's edge, mm.

    Returns:
        The sources (lymph-node-like: radius 0-4 mm, 0.5-5 MBq).
    """
    x_min, x_max, y_min, y_max = surface.extent_mm
    sources: list[GammaSource] = []
    tries = 0
    while len(sources) < count and tries < 1000:
        tries += 1
        x = rng.uniform(x_min + margin_mm, x_max - margin_mm)
        y = rng.uniform(y_min + margin_mm, y_max - margin_mm)
        if any(np.hypot(x - s.position_mm[0], y - s.position_mm[1]) < 25.0 for s in sources):
            continue
        depth = float(rng.uniform(*depth_range_mm))
        z = float(surface.height(x, y)) - depth
        sources.append(GammaSource(position_mm=(float(x), float(y), z), depth_mm=depth,
                                   radius_mm=float(rng.uniform(0.0, 4.0)),
                                   activity_mbq=float(rng.uniform(0.5, 5.0))))
    return sources

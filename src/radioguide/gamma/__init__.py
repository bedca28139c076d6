"""Gamma counts: the probe's count model, readings, and the gamma map on the tissue."""

from radioguide.gamma.counts import TC99M_HALF_LIFE_S, CountModel, SourceInCamera, decay_factor
from radioguide.gamma.export import save_gamma_map
from radioguide.gamma.gamma_map import GammaMap, HotSpot
from radioguide.gamma.mosaic import GammaMosaic
from radioguide.gamma.readings import (
    CountReading,
    FrameCounts,
    align_to_frames,
    background_rate,
    parse_count_line,
    read_count_stream,
    read_counts_csv,
)

__all__ = [
    "TC99M_HALF_LIFE_S",
    "CountModel",
    "CountReading",
    "FrameCounts",
    "GammaMap",
    "GammaMosaic",
    "HotSpot",
    "SourceInCamera",
    "align_to_frames",
    "background_rate",
    "decay_factor",
    "parse_count_line",
    "read_count_stream",
    "read_counts_csv",
    "save_gamma_map",
]

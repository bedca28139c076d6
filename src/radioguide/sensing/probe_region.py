"""The plain probe's region in the image: grey pixels about a dark core (thesis ch. 7).

The classical dark-probe mask (:func:`~radioguide.sensing.axis.dark_probe_mask`) keeps only
the unlit side of a black cylinder under the laparoscope's light; the lit side is grey. Here
the region is the grey pixels (low redness and saturation: tissue and blood are red, fat is
yellow) connected to a dark core, opened at its own thickness so that the thinner cable and
grasper drop off. :func:`probe_regions` gives one such region about each of the largest dark
cores, for a method that can tell which is the probe
(:func:`~radioguide.sensing.silhouette.silhouette_axis`).
"""

from __future__ import annotations

import cv2
import numpy as np
from numpy.typing import NDArray

from radioguide.sensing.axis import colour_cues, dark_blobs, open_to_thickness

__all__ = ["grey_probe_mask", "probe_regions"]


def grey_probe_mask(rgb: NDArray[np.uint8], max_redness: float = 0.2,
                    max_saturation: float = 0.35, max_value: float = 230.0
                    ) -> NDArray[np.bool_]:
    """The plain probe's region: grey parts that hold its dark core, without cable and grasper.

    Args:
        rgb: (H, W, 3) uint8 image.
        max_redness: Largest ``(R - G) / V`` of a probe pixel (tissue and blood are red).
        max_saturation: Largest HSV saturation (0-1) of a probe pixel (fat is yellow).
        max_value: Largest HSV value of a probe pixel (a saturated highlight is not kept).

    Returns:
        (H, W) bool about the largest dark core, empty when there is none.
    """
    found = probe_regions(rgb, max_redness, max_saturation, max_value, most=1)
    return found[0][0] if found else np.zeros(rgb.shape[:2], bool)


def probe_regions(rgb: NDArray[np.uint8], max_redness: float = 0.2,
                  max_saturation: float = 0.35, max_value: float = 230.0, most: int = 4
                  ) -> list[tuple[NDArray[np.bool_], NDArray[np.bool_]]]:
    """Regions that may be the probe, about each of the largest dark cores, and their cores.

    The largest dark blob is not always the probe (a dark fold beside it can be larger), so
    each of the ``most`` largest is tried, twice: with the grey pixels connected to it, and
    without the other dark blobs (a dark region touching the probe would otherwise join it;
    but the shaded sides of one probe, parted by its highlight, are two blobs too). Then the
    two largest grey blobs, opened the same way: a probe lit grey all over has no dark core.

    Args:
        rgb: (H, W, 3) uint8 image.
        max_redness: As :func:`grey_probe_mask`.
        max_saturation: As :func:`grey_probe_mask`.
        max_value: As :func:`grey_probe_mask`.
        most: Dark cores tried.

    Returns:
        ``(region, dark pixels in it)`` pairs of (H, W) bool masks, distinct regions only.
    """
    value, redness, saturation = colour_cues(rgb)
    cores = dark_blobs(value, redness, most=most)
    grey = ((value <= max_value) & (redness <= max_redness)
            & (saturation <= max_saturation)).astype(np.uint8)
    grey = cv2.morphologyEx(grey, cv2.MORPH_CLOSE, np.ones((5, 5), np.uint8))
    dark = np.logical_or.reduce(cores) if cores else np.zeros(rgb.shape[:2], bool)
    out: list[tuple[NDArray[np.bool_], NDArray[np.bool_]]] = []
    seen: set[tuple[int, int]] = set()
    for core in cores:
        others = dark & ~core
        variants = [(grey | core, dark)]  # (pixels it may take, its dark pixels)
        if others.any():
            variants.append(((grey | core) & ~others, core))
        for allowed, own_dark in variants:
            blob = _holding(allowed.astype(np.uint8), core)
            region = _holding(open_to_thickness(blob), core, most=True).astype(bool)
            key = (int(region.sum()), int(np.argmax(region)))
            if key[0] > 0 and key not in seen:
                seen.add(key)
                out.append((region, own_dark & region))
    # a probe lit grey all over has no dark core: the largest grey blobs too
    count, labels, stats, _ = cv2.connectedComponentsWithStats(grey, connectivity=8)
    areas = stats[1:, cv2.CC_STAT_AREA]
    for label in (1 + np.argsort(-areas, kind="stable"))[:2]:
        if stats[label, cv2.CC_STAT_AREA] < 400:
            break
        opened = open_to_thickness((labels == label).astype(np.uint8))
        parts, part_labels, part_stats, _ = cv2.connectedComponentsWithStats(opened)
        if parts <= 1:
            continue
        region = part_labels == 1 + int(np.argmax(part_stats[1:, cv2.CC_STAT_AREA]))
        key = (int(region.sum()), int(np.argmax(region)))
        if key not in seen:
            seen.add(key)
            out.append((region, dark & region))
    return out


def _holding(mask: NDArray[np.uint8], core: NDArray[np.bool_], most: bool = False
             ) -> NDArray[np.uint8]:
    """The components of ``mask`` with core pixels (``most``: only the one with the most)."""
    count, labels = cv2.connectedComponents(mask, connectivity=8)
    hit = labels[core]
    hit = hit[hit > 0]
    keep = np.zeros(count, np.uint8)
    if hit.size:
        if most:
            keep[np.bincount(hit).argmax()] = 1
        else:
            keep[hit] = 1
    return keep[labels]

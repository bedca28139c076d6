"""The tissue surface with the gamma map as colours, as an OpenIGTLink POLYDATA message.

The map's cells are the mesh's points (mm, the map's reference camera frame: the left camera of
the first surface), each grid square with four known corners two triangles; a mosaic (a map
over several sites) gives every patch's mesh in the tissue frame, on one colour scale. Two point
attributes: ``GammaRate`` (scalar, contact-equivalent cps, 0 where unread) and ``GammaColour``
(RGBA in [0, 1]: the colours of ``gamma_map.ply``; unread cells grey and half transparent), so
3D Slicer shows the map on the tissue in 3D. Packed after the OpenIGTLink POLYDATA
specification (protocol 3.0: big-endian counts, float32 points, uint32 cells, attribute types
with their number of components in the high byte); pyigtl's ``PolyDataMessage`` gives the
message type and header but packs no attributes.
"""

from __future__ import annotations

import struct

import numpy as np
from numpy.typing import NDArray
from pyigtl.messages import PolyDataMessage

from radioguide.gamma.export import highest_rate, map_colours
from radioguide.gamma.gamma_map import GammaMap
from radioguide.gamma.mosaic import GammaMosaic
from radioguide.geometry.se3 import apply_transform

__all__ = ["GammaMapMessage", "map_mesh"]

_POINT_SCALARS, _POINT_RGBA = 0x00, 0x04


def map_mesh(gamma_map: GammaMap | GammaMosaic
             ) -> tuple[NDArray[np.float64], NDArray[np.int64], NDArray[np.float64],
                        NDArray[np.float64]]:
    """The map as a triangle mesh.

    Returns:
        points (P, 3) mm, triangles (T, 3) point indices, rates (P,) cps (NaN unread) and
        colours (P, 4) RGBA in [0, 1], for the cells the surface covers.
    """
    if isinstance(gamma_map, GammaMap):
        return _patch_mesh(gamma_map, np.eye(4), None)
    high = highest_rate(gamma_map.patches)
    parts = [_patch_mesh(p, T, high)
             for p, T in zip(gamma_map.patches, gamma_map.T_tissue_patch, strict=True)]
    offsets = np.cumsum([0] + [len(part[0]) for part in parts[:-1]])
    return (np.concatenate([part[0] for part in parts]),
            np.concatenate([part[1] + off for part, off in zip(parts, offsets, strict=True)]),
            np.concatenate([part[2] for part in parts]),
            np.concatenate([part[3] for part in parts]))


def _patch_mesh(gamma_map: GammaMap, T_tissue_patch: NDArray[np.float64], high: float | None
                ) -> tuple[NDArray[np.float64], NDArray[np.int64], NDArray[np.float64],
                           NDArray[np.float64]]:
    """One map's mesh, its points brought into the tissue frame; colours up to ``high``."""
    rows, cols = gamma_map.grid_shape
    known = gamma_map.known.reshape(rows, cols)
    index = np.full((rows, cols), -1, np.int64)
    index[known] = np.arange(int(known.sum()))
    rates, rgb = map_colours(gamma_map, high)
    a, b = index[:-1, :-1], index[:-1, 1:]
    c, d = index[1:, :-1], index[1:, 1:]
    full = (a >= 0) & (b >= 0) & (c >= 0) & (d >= 0)
    triangles = np.concatenate([np.stack([a[full], c[full], b[full]], 1),
                                np.stack([b[full], c[full], d[full]], 1)])
    colours = np.concatenate([rgb[known] / 255.0, np.ones((int(known.sum()), 1))], axis=1)
    unread = ~np.isfinite(rates[known])
    colours[unread] = (0.6, 0.6, 0.6, 0.5)
    points = apply_transform(T_tissue_patch, gamma_map.points.reshape(rows, cols, 3)[known])
    return points, triangles, rates[known], colours


class GammaMapMessage(PolyDataMessage):
    """POLYDATA of the gamma map (see the module's docstring).

    Args:
        gamma_map: The map (of a mosaic, every patch).
        timestamp: Seconds since 1970.
        device_name: The device (Slicer's node name).
    """

    def __init__(self, gamma_map: GammaMap | GammaMosaic, timestamp: float | None = None,
                 device_name: str = "GammaMap") -> None:
        points, triangles, rates, colours = map_mesh(gamma_map)
        cells = np.concatenate([np.full((len(triangles), 1), 3), triangles], axis=1)
        super().__init__(points=points, polygons=cells.ravel(), timestamp=timestamp,
                         device_name=device_name)
        self.rates = np.nan_to_num(rates, nan=0.0)
        self.colours = colours

    def _pack_content(self) -> bytes:
        n = len(self.points)
        polygons = np.asarray(self.polygons, np.uint32)
        n_polygons = len(polygons) // 4
        attributes = [(_POINT_SCALARS | (1 << 8), "GammaRate", self.rates.reshape(n, 1)),
                      (_POINT_RGBA | (4 << 8), "GammaColour", self.colours)]
        body = struct.pack(">10I", n, 0, 0, 0, 0, n_polygons, 4 * len(polygons), 0, 0,
                           len(attributes))
        body += np.ascontiguousarray(self.points, ">f4").tobytes()
        body += np.ascontiguousarray(polygons, ">u4").tobytes()
        for kind, _, data in attributes:
            body += struct.pack(">HI", kind, len(data))
        names = b"".join(name.encode("ascii") + b"\0" for _, name, _ in attributes)
        body += names + (b"\0" if len(names) % 2 else b"")
        for _, _, data in attributes:
            body += np.ascontiguousarray(data, ">f4").tobytes()
        return body

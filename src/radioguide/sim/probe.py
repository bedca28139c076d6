"""The gamma probe (SENSEI-like cylinder), its tether cable and the grasper that holds it.

Probe frame P (see ``docs/conventions.md``): origin at the centre of the front face, +z along the
axis out of the front face towards the tissue, +x towards the texture seam, right-handed. The
body occupies ``z in [-length, 0]``. A marker texture (H, W) wraps the body: the surface point at
``theta = atan2(y, x) in [0, 2 pi)`` and ``z`` maps to texture column ``u = W theta / (2 pi)`` and
row ``v = H (-z - z_near) / (z_far - z_near)``; row 0 is the end nearest the tip.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from radioguide.errors import ConfigError
from radioguide.sim import kernels

__all__ = ["MarkerTexture", "ProbeModel", "wrap_error"]


@dataclass(frozen=True, eq=False)
class MarkerTexture:
    """A texture wrapped on the probe body between ``z = -z_far_mm`` and ``z = -z_near_mm``.

    Attributes:
        albedo: (H, W, 3) float32 linear RGB albedo; column 0 at the seam (+x), row 0 nearest
            the tip.
        z_near_mm: Distance from the front face to the marker's tip-side edge, mm.
        z_far_mm: Distance from the front face to the marker's far edge, mm.
        faces: Optional (2, S, S, 3) float32 linear albedo of the front and back face (as
            :meth:`radioguide.marker.design.MarkerDesign.face_texture`, S texels across the
            probe's diameter).
        T_marker_probe: (4, 4) how the strip sits on the probe: probe-frame points to the
            strip's own frame, in which the texture mapping above holds (the identity for a
            strip wrapped exactly; :func:`wrap_error` for a hand-wrapped one). The face
            textures stay on the faces.
    """

    albedo: NDArray[np.float32]
    z_near_mm: float
    z_far_mm: float
    faces: NDArray[np.float32] | None = None
    T_marker_probe: NDArray[np.float64] = field(default_factory=lambda: np.eye(4))

    def __post_init__(self) -> None:
        a = np.ascontiguousarray(self.albedo, dtype=np.float32)
        if a.ndim != 3 or a.shape[2] != 3 or min(a.shape[:2]) < 2:
            raise ConfigError("marker texture must be an (H, W, 3) image of at least 2 x 2")
        if not 0.0 <= self.z_near_mm < self.z_far_mm:
            raise ConfigError("marker needs 0 <= z_near_mm < z_far_mm")
        object.__setattr__(self, "albedo", a)
        if self.faces is not None:
            f = np.ascontiguousarray(self.faces, dtype=np.float32)
            if f.ndim != 4 or f.shape[0] != 2 or f.shape[1] != f.shape[2] or f.shape[3] != 3 \
                    or f.shape[1] < 2:
                raise ConfigError("face textures must be a (2, S, S, 3) image pair")
            object.__setattr__(self, "faces", f)
        T = np.asarray(self.T_marker_probe, dtype=np.float64)
        if T.shape != (4, 4) or not np.allclose(T[:3, :3] @ T[:3, :3].T, np.eye(3), atol=1e-9):
            raise ConfigError("T_marker_probe must be a rigid (4, 4) transform")
        object.__setattr__(self, "T_marker_probe", T)


def wrap_error(shift_mm: float, spin_deg: float, tilt_deg: float,
               z_near_mm: float, z_far_mm: float) -> NDArray[np.float64]:
    """``T_marker_probe`` of a strip wrapped a little off.

    Args:
        shift_mm: The strip sits this much further from the tip than designed, mm.
        spin_deg: Its seam turned this much about the axis (counter-clockwise from +x), degrees.
        tilt_deg: Its axis tilted this much about the probe's +x, through the strip's middle,
            degrees.
        z_near_mm: The design's tip-side edge, mm from the front face.
        z_far_mm: The design's far edge, mm from the front face.

    Returns:
        (4, 4) probe-frame points to the strip's frame.
    """
    mid = np.array([0.0, 0.0, -(z_near_mm + z_far_mm) / 2.0])
    a = np.deg2rad(tilt_deg)
    tilt = np.array([[1.0, 0.0, 0.0], [0.0, np.cos(a), -np.sin(a)], [0.0, np.sin(a), np.cos(a)]])
    b = -np.deg2rad(spin_deg)
    spin = np.array([[np.cos(b), -np.sin(b), 0.0], [np.sin(b), np.cos(b), 0.0], [0.0, 0.0, 1.0]])
    # probe point -> about the middle, tilted -> spun -> slid towards the tip by the shift
    T = np.eye(4)
    T[:3, :3] = spin @ tilt
    T[:3, 3] = spin @ (mid - tilt @ mid) + np.array([0.0, 0.0, shift_mm])
    return T


def _frame_with_z(direction: NDArray[np.float64]) -> NDArray[np.float64]:
    """A rotation whose third column is ``direction`` (unit)."""
    z = direction / np.linalg.norm(direction)
    helper = np.array([1.0, 0.0, 0.0]) if abs(z[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
    x = np.cross(helper, z)
    x /= np.linalg.norm(x)
    return np.column_stack([x, np.cross(z, x), z])


@dataclass(frozen=True, eq=False)
class ProbeModel:
    """Geometry and look of the probe, cable and grasper.

    Attributes:
        radius_mm: Probe radius (SENSEI: 6 mm).
        length_mm: Probe body length (SENSEI: about 35 mm).
        cable_radius_mm: Tether cable radius.
        cable_length_mm: Visible cable length behind the probe.
        marker: Marker texture on the body, or None for the plain dark probe (Jerry/Coffbee).
        grasper: Whether a grasper holds the probe.
        grasper_angle_rad: Angle about the probe axis (from +x) where the grasper holds it.
        shaft_radius_mm: Grasper shaft radius (5 mm instrument).
        shaft_length_mm: Visible shaft length.
        shaft_tilt_rad: Angle between the shaft and the probe's backward axis.
    """

    radius_mm: float = 6.0
    length_mm: float = 35.0
    cable_radius_mm: float = 1.75
    cable_length_mm: float = 120.0
    marker: MarkerTexture | None = None
    grasper: bool = True
    grasper_angle_rad: float = float(np.pi / 2)
    shaft_radius_mm: float = 2.5
    shaft_length_mm: float = 200.0
    shaft_tilt_rad: float = float(np.deg2rad(32.0))

    def __post_init__(self) -> None:
        if self.radius_mm <= 0 or self.length_mm <= 0:
            raise ConfigError("probe radius and length must be positive")
        if self.marker is not None and self.marker.z_far_mm > self.length_mm:
            raise ConfigError("the marker extends past the back of the probe")

    def cylinders(self, T_tissue_probe: NDArray[np.float64]) -> NDArray[np.float64]:
        """The scene's capped cylinders for a probe pose, in the kernel's record layout.

        Args:
            T_tissue_probe: (4, 4) probe pose in the tissue frame.

        Returns:
            (N, 22) float64 records (see :mod:`radioguide.sim.kernels`).
        """
        L, r = self.length_mm, self.radius_mm
        eye = np.eye(3)
        parts: list[tuple[NDArray, NDArray, float, float, float, tuple[int, int, int]]] = [
            (eye, np.zeros(3), r, -L, 0.0,
             (kernels.PART_PROBE_BODY, kernels.PART_PROBE_BODY, kernels.PART_PROBE_FACE)),
            (eye, np.zeros(3), self.cable_radius_mm, -L - self.cable_length_mm, -L,
             (kernels.PART_CABLE,) * 3),
        ]
        if self.grasper:
            phi = self.grasper_angle_rad
            radial = np.array([np.cos(phi), np.sin(phi), 0.0])
            jaw_r = 1.2
            for side in (-0.42, 0.42):
                rho = r + jaw_r
                c = rho * np.array([np.cos(phi + side), np.sin(phi + side), 0.0])
                parts.append((eye, c, jaw_r, -L + 1.0, -L + 15.0, (kernels.PART_GRASPER,) * 3))
            pivot = (r + self.shaft_radius_mm + 0.6) * radial + np.array([0.0, 0.0, -L + 8.0])
            direction = -np.cos(self.shaft_tilt_rad) * np.array([0, 0, 1.0]) + \
                np.sin(self.shaft_tilt_rad) * radial
            parts.append((_frame_with_z(direction), pivot, self.shaft_radius_mm, 0.0,
                          self.shaft_length_mm, (kernels.PART_GRASPER,) * 3))
        R_tp, t_tp = T_tissue_probe[:3, :3], T_tissue_probe[:3, 3]
        out = np.zeros((len(parts), kernels.CYL_FIELDS))
        for k, (R_pl, c_p, rad, z0, z1, ids) in enumerate(parts):
            R_tl = R_tp @ R_pl
            c_t = R_tp @ c_p + t_tp
            out[k, 0:9] = R_tl.T.ravel()
            out[k, 9:12] = c_t
            out[k, 12:15] = (rad, z0, z1)
            out[k, 15:18] = ids
            out[k, 18:21] = c_t + R_tl[:, 2] * (z0 + z1) / 2.0
            out[k, 21] = np.hypot(rad, (z1 - z0) / 2.0) * (1.0 + 1e-9)
        return out

"""The dual-pattern cylindrical marker of thesis chapter 3.

Lines parallel to the probe axis, equally spaced around the circumference, alternate between a
line of circular dots and a line of chessboard vertices (the X-junctions of a two-square-wide
checker strip); a green stripe at the end nearest the tip fixes the direction along the axis.
Two adjacent lines are generators of the cylinder and hence coplanar, so each two-line unit is a
planar target for IPPE. Feature positions are exact in float64 mm in the probe frame P, and the
texture follows the mapping of ``docs/conventions.md``.

Our addition (``face_code``, on by default; off is the thesis design): a ring of dots on each end
face, with a dot at the centre of the front face. Seen nearly end-on, the lines foreshorten to
nothing while a face ring is a planar target seen almost squarely (see
:mod:`radioguide.tracking.face`).
"""

from __future__ import annotations

import functools
import math
from dataclasses import asdict, dataclass

import cv2
import numpy as np
from numpy.typing import NDArray

from radioguide.errors import ConfigError
from radioguide.utils.checks import check_fields

__all__ = ["FACE_KINDS", "Feature", "MarkerDesign"]

_SHIFT = 4  # sub-pixel bits for OpenCV drawing
_BLACK = (20, 20, 20)
_WHITE = (235, 235, 235)
_GREEN = (30, 160, 60)
FACE_KINDS = ("front_dot", "back_dot")


def _coverage(lo: float, hi: float, n: int) -> NDArray[np.float64]:
    """Fraction of each texel [i, i + 1), i < n, covered by the interval [lo, hi)."""
    i = np.arange(n, dtype=np.float64)
    return np.clip(np.minimum(i + 1.0, hi) - np.maximum(i, lo), 0.0, 1.0)


def _fill_box(img: NDArray[np.uint8], u0: float, u1: float, v0: float, v1: float,
              color: tuple[int, int, int]) -> None:
    """Paint an axis-aligned box with exact area coverage.

    Its edges then sit where they should to well under a texel, unlike rasterised anti-aliasing.
    """
    cov = np.outer(_coverage(v0, v1, img.shape[0]), _coverage(u0, u1, img.shape[1]))
    rows, cols = np.nonzero(cov)
    if rows.size == 0:
        return
    r0, r1, c0, c1 = rows.min(), rows.max() + 1, cols.min(), cols.max() + 1
    a = cov[r0:r1, c0:c1, None]
    patch = img[r0:r1, c0:c1].astype(np.float64)
    img[r0:r1, c0:c1] = np.round(patch * (1 - a) + np.asarray(color) * a).astype(np.uint8)


@functools.lru_cache(maxsize=64)
def _feature_points(design: MarkerDesign, kind: str | None) -> NDArray[np.float64]:
    """The tracker asks for these every frame: build them once per design (designs are frozen)."""
    pts = np.array([f.xyz for f in design.features() if kind in (None, f.kind)]).reshape(-1, 3)
    pts.setflags(write=False)
    return pts


@dataclass(frozen=True)
class Feature:
    """One marker feature.

    Attributes:
        id: Index in :meth:`MarkerDesign.features`.
        kind: ``"dot"`` or ``"vertex"`` (the lines), ``"front_dot"`` or ``"back_dot"`` (the
            face rings).
        line: Index of the line (0 .. n_lines - 1), counter-clockwise from the seam; -1 for
            a face dot.
        row: Index along the line, 0 nearest the tip; for a face dot its slot on the ring
            (counter-clockwise from +x), ``face_dots`` for the front face's centre dot.
        xyz: Position in the probe frame P, mm (on the cylinder surface).
    """

    id: int
    kind: str
    line: int
    row: int
    xyz: tuple[float, float, float]


@dataclass(frozen=True)
class MarkerDesign:
    """Geometry of a dual-pattern marker.

    Attributes:
        radius_mm: Probe radius (SENSEI: 6 mm).
        n_lines: Number of feature lines around the circumference (even: dots and vertices
            alternate; line 0 is a dot line).
        rows: Features per line.
        square_mm: Checker square side, which is also the axial pitch of the features.
        dot_diameter_mm: Diameter of the circular dots.
        z_near_mm: Distance from the front face to the marker's tip-side edge.
        stripe_mm: Length of the green stripe at the tip-side edge.
        gap_mm: Blank band between the stripe and the first square, and after the last one.
        face_code: Add the face rings (False: the thesis design).
        face_dots: Dots on each face ring.
        face_dot_mm: Diameter of a face dot.
        body_length_mm: Probe body length (where the back face is), mm.
        cable_radius_mm: Radius of the tether cable leaving the back face's centre, mm.
    """

    radius_mm: float = 6.0
    n_lines: int = 8
    rows: int = 10
    square_mm: float = 1.8
    dot_diameter_mm: float = 1.08
    z_near_mm: float = 4.0
    stripe_mm: float = 2.5
    gap_mm: float = 1.0
    face_code: bool = True
    face_dots: int = 10
    face_dot_mm: float = 1.2
    body_length_mm: float = 35.0
    cable_radius_mm: float = 1.75

    def __post_init__(self) -> None:
        check_fields(self)  # a marker.json's design: numbers finite, counts integers
        if self.radius_mm <= 0 or self.square_mm <= 0 or self.dot_diameter_mm <= 0:
            raise ConfigError("marker radius and feature sizes must be positive")
        if min(self.z_near_mm, self.stripe_mm, self.gap_mm, self.cable_radius_mm) < 0:
            raise ConfigError("marker offsets, stripe, gap and cable radius must not be negative")
        if self.n_lines < 4 or self.n_lines % 2:
            raise ConfigError("n_lines must be even and at least 4 (dots and vertices alternate)")
        if self.rows < 2:
            raise ConfigError("a marker line needs at least 2 features")
        if 2.0 * self.square_mm >= 0.9 * self.line_spacing_mm:
            raise ConfigError("checker strips would touch: fewer lines or smaller squares")
        if self.dot_diameter_mm > 0.75 * self.square_mm:
            raise ConfigError("dots must stay well apart: diameter <= 0.75 x the pitch")
        if self.face_code:
            if self.face_dots < 5:
                raise ConfigError("a face ring needs at least 5 dots (an ellipse)")
            ring, d = self.face_ring_mm, self.face_dot_mm
            if d <= 0 or ring + d / 2 > 0.9 * self.radius_mm \
                    or ring - d / 2 < self.cable_radius_mm + 0.3:
                raise ConfigError("face dots must fit between the cable and the rim")
            if 2 * ring * math.sin(math.pi / self.face_dots) < 1.8 * d:
                raise ConfigError("face dots would touch: fewer or smaller dots")
            if self.z_far_mm > self.body_length_mm - 1.0:
                raise ConfigError("the marker reaches the back face: a longer body or fewer rows")

    @classmethod
    def for_working_range(cls, radius_mm: float = 6.0, far_mm: float = 220.0,
                          focal_px: float = 914.0, min_feature_px: float = 7.5,
                          max_length_mm: float = 26.0, n_lines: int = 8,
                          face_code: bool = True, body_length_mm: float = 35.0,
                          cable_radius_mm: float = 1.75) -> MarkerDesign:
        """Size the marker so each feature spans ``min_feature_px`` at the far working distance.

        Args:
            radius_mm: Probe radius.
            far_mm: Largest camera-to-probe distance the marker must work at.
            focal_px: Focal length of the laparoscope in pixels.
            min_feature_px: Size a checker square must keep in the image at ``far_mm``.
            max_length_mm: Axial length available for the marker (from ``z_near``).
            n_lines: Lines around the circumference; with 8, two lines face the camera within
                +-45 degrees of the line of sight whatever the roll.
            face_code: Add the face rings (False: the thesis design).
            body_length_mm: Probe body length (the back face's ring sits there).
            cable_radius_mm: Tether cable radius (the back ring stays clear of it).

        Returns:
            The design.
        """
        spacing = 2 * math.pi * radius_mm / n_lines
        square = min(max(min_feature_px * far_mm / focal_px, 0.8), 0.42 * spacing)
        base = cls(radius_mm=radius_mm, n_lines=n_lines, square_mm=square,
                   dot_diameter_mm=0.6 * square, rows=2, face_code=False)
        usable = max_length_mm - base.stripe_mm - 2 * base.gap_mm
        rows = max(2, int(usable / square) - 1)
        return cls(radius_mm=radius_mm, n_lines=n_lines, square_mm=square,
                   dot_diameter_mm=0.6 * square, rows=rows, face_code=face_code,
                   face_dot_mm=0.2 * radius_mm, body_length_mm=body_length_mm,
                   cable_radius_mm=cable_radius_mm)

    @property
    def line_spacing_mm(self) -> float:
        """Arc length between neighbouring lines, mm."""
        return 2 * math.pi * self.radius_mm / self.n_lines

    @property
    def length_mm(self) -> float:
        """Axial length of the marker, mm."""
        return self.stripe_mm + 2 * self.gap_mm + (self.rows + 1) * self.square_mm

    @property
    def face_ring_mm(self) -> float:
        """Radius of the face rings, mm (0.65 of the probe radius)."""
        return 0.65 * self.radius_mm

    @property
    def z_far_mm(self) -> float:
        """Distance from the front face to the marker's far edge, mm."""
        return self.z_near_mm + self.length_mm

    def line_angle(self, line: int) -> float:
        """Angle of a line about the axis, radians (lines sit between texel seams)."""
        return 2 * math.pi * (line + 0.5) / self.n_lines

    def line_kind(self, line: int) -> str:
        """``"dot"`` for even lines, ``"vertex"`` for odd ones."""
        return "dot" if line % 2 == 0 else "vertex"

    def row_depth(self, row: int) -> float:
        """Axial distance of feature row ``row`` behind the front face, mm (z = -depth)."""
        return self.z_near_mm + self.stripe_mm + self.gap_mm + (row + 1) * self.square_mm

    def features(self) -> list[Feature]:
        """All features, line by line, tip to back (float64 mm in frame P)."""
        out: list[Feature] = []
        for line in range(self.n_lines):
            theta = self.line_angle(line)
            for row in range(self.rows):
                xyz = (self.radius_mm * math.cos(theta), self.radius_mm * math.sin(theta),
                       -self.row_depth(row))
                out.append(Feature(len(out), self.line_kind(line), line, row, xyz))
        if self.face_code:
            for kind, z in (("front_dot", 0.0), ("back_dot", -self.body_length_mm)):
                for slot in range(self.face_dots):
                    phi = 2 * math.pi * slot / self.face_dots
                    xyz = (self.face_ring_mm * math.cos(phi), self.face_ring_mm * math.sin(phi), z)
                    out.append(Feature(len(out), kind, -1, slot, xyz))
                if kind == "front_dot":
                    out.append(Feature(len(out), kind, -1, self.face_dots, (0.0, 0.0, 0.0)))
        return out

    def points(self, kind: str | None = None) -> NDArray[np.float64]:
        """(N, 3) feature positions in frame P, optionally of one kind (read-only, cached)."""
        return _feature_points(self, kind)

    def texture_size(self, px_per_mm: float) -> tuple[int, int]:
        """``(width, height)`` in texels of the texture at ``px_per_mm``."""
        return (round(2 * math.pi * self.radius_mm * px_per_mm), round(self.length_mm * px_per_mm))

    def texture(self, px_per_mm: float = 40.0) -> NDArray[np.uint8]:
        """Draw the marker as an sRGB image following the texture mapping.

        Args:
            px_per_mm: Resolution (the width is rounded to whole texels; positions use the
                exact mapping of the rounded size).

        Returns:
            (H, W, 3) uint8 RGB; column 0 at the seam (+x), row 0 at the tip-side edge.
        """
        w, h = self.texture_size(px_per_mm)
        su = w / (2 * math.pi * self.radius_mm)  # texels per mm around
        sv = h / self.length_mm  # texels per mm along
        img = np.full((h, w, 3), _WHITE, np.uint8)
        one = 1 << _SHIFT
        img[: max(1, round(self.stripe_mm * sv))] = _GREEN
        for line in range(self.n_lines):
            cu = w * (line + 0.5) / self.n_lines
            for row in range(self.rows):
                cv_ = (self.row_depth(row) - self.z_near_mm) * sv
                if self.line_kind(line) == "dot":
                    cv2.circle(img, (round(cu * one - one / 2), round(cv_ * one - one / 2)),
                               round(self.dot_diameter_mm / 2 * su * one), _BLACK, -1,
                               cv2.LINE_AA, _SHIFT)
            if self.line_kind(line) == "vertex":
                for m in range(self.rows + 1):
                    v0 = (self.stripe_mm + self.gap_mm + m * self.square_mm) * sv
                    for side in (0, 1):
                        if (side + m) % 2:
                            continue
                        u0 = cu + (side - 1) * self.square_mm * su
                        _fill_box(img, u0, u0 + self.square_mm * su, v0,
                                  v0 + self.square_mm * sv, _BLACK)
        return img

    def face_texture(self, face: str, px_per_mm: float = 40.0) -> NDArray[np.uint8]:
        """Draw one end face (the disc and its ring) as seen from outside the probe.

        Texel ``(col, row)`` covers the face point ``x = (col + 0.5) / s - r`` and ``y = r -
        (row + 0.5) / s`` on the front face, ``y = (row + 0.5) / s - r`` on the back face
        (``s`` texels per mm), so that both print the right way round.

        Args:
            face: ``"front"`` or ``"back"``.
            px_per_mm: Resolution.

        Returns:
            (S, S, 3) uint8 RGB, S = round(2 r px_per_mm); outside the disc white.

        Raises:
            ConfigError: Without a face code, or for an unknown face.
        """
        if not self.face_code or face not in ("front", "back"):
            raise ConfigError(f"no face texture {face!r} (face_code is {self.face_code})")
        size = round(2 * self.radius_mm * px_per_mm)
        s = size / (2 * self.radius_mm)
        img = np.full((size, size, 3), _WHITE, np.uint8)
        one = 1 << _SHIFT
        sign = 1.0 if face == "front" else -1.0
        for f in self.features():
            if f.kind != f"{face}_dot":
                continue
            col = (f.xyz[0] + self.radius_mm) * s
            row = (self.radius_mm - sign * f.xyz[1]) * s
            cv2.circle(img, (round(col * one - one / 2), round(row * one - one / 2)),
                       round(self.face_dot_mm / 2 * s * one), _BLACK, -1, cv2.LINE_AA, _SHIFT)
        return img

    def to_dict(self) -> dict[str, object]:
        """Design parameters as a dictionary."""
        return asdict(self)

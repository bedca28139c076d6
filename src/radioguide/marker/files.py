"""Marker files: ``marker.json``, the printable texture (PNG at a DPI) and an SVG at scale.

``marker.json`` holds ``radius_mm``, ``z_near_mm``, ``z_far_mm``, the texture file and its size
in texels, the design parameters and every feature (``id``, ``kind``
dot|vertex|front_dot|back_dot, ``line``, ``row``, ``xyz`` in the marker's frame, mm), and with a
face code the two face textures (``face_textures``). The textures follow the mappings of
``docs/conventions.md``. After ``radioguide calibrate probe`` it also holds ``T_marker_probe``
(the probe's frame in the marker's: the tip as its translation, the axis as its third column)
and ``probe_calibration`` (how it was measured), kept apart from the printed design; without
them the marker's frame is the probe's.
"""

from __future__ import annotations

import json
import os
from dataclasses import dataclass, field
from pathlib import Path

import cv2
import numpy as np
from numpy.typing import NDArray

from radioguide.errors import ConfigError, DataError
from radioguide.marker.design import Feature, MarkerDesign
from radioguide.utils.atomic import write_bytes_atomic, write_png_atomic, write_text_atomic
from radioguide.utils.jsonio import write_json_atomic

__all__ = ["MarkerFile", "load_marker", "write_marker", "write_probe_calibration"]

MM_PER_INCH = 25.4


@dataclass(frozen=True)
class MarkerFile:
    """A marker as read from ``marker.json``.

    Attributes:
        design: The design parameters.
        features: The features (frame P, mm).
        texture_path: The texture image next to the JSON file.
        texture_size: ``(width, height)`` of the texture in texels.
        T_marker_probe: (4, 4) the probe's frame in the marker's (``calibrate probe``; the
            identity for a strip wrapped as designed): ``T_cam_probe = T_cam_marker @ it``.
    """

    design: MarkerDesign
    features: list[Feature]
    texture_path: Path
    texture_size: tuple[int, int]
    T_marker_probe: NDArray[np.float64] = field(default_factory=lambda: np.eye(4))

    def points(self, kind: str | None = None) -> NDArray[np.float64]:
        """(N, 3) feature positions, optionally of one kind."""
        return np.array([f.xyz for f in self.features if kind in (None, f.kind)])


def _svg(design: MarkerDesign) -> str:
    """The marker at physical scale (mm user units), with a 10 mm scale bar and cut marks."""
    w = 2 * np.pi * design.radius_mm
    h = design.length_mm
    m = 10.0  # margin for the marks and the scale bar
    su = 1.0  # mm per mm around (SVG works in mm directly)
    extra = (4 * design.radius_mm + 4 + m) if design.face_code else 0.0  # the face discs
    out = [f'<svg xmlns="http://www.w3.org/2000/svg" width="{w + 2 * m + extra:.3f}mm" '
           f'height="{h + 2 * m + 8:.3f}mm" viewBox="{-m:.3f} {-m:.3f} {w + 2 * m + extra:.3f} '
           f'{h + 2 * m + 8:.3f}">',
           f'<rect x="0" y="0" width="{w:.4f}" height="{h:.4f}" fill="rgb(235,235,235)"/>',
           f'<rect x="0" y="0" width="{w:.4f}" height="{design.stripe_mm:.4f}" '
           'fill="rgb(30,160,60)"/>']
    s = design.square_mm
    for line in range(design.n_lines):
        cu = w * (line + 0.5) / design.n_lines
        if design.line_kind(line) == "dot":
            for row in range(design.rows):
                cv_ = design.row_depth(row) - design.z_near_mm
                out.append(f'<circle cx="{cu:.4f}" cy="{cv_:.4f}" '
                           f'r="{design.dot_diameter_mm / 2 * su:.4f}" fill="rgb(20,20,20)"/>')
        else:
            for k in range(design.rows + 1):
                v0 = design.stripe_mm + design.gap_mm + k * s
                for side in (0, 1):
                    if (side + k) % 2 == 0:
                        out.append(f'<rect x="{cu + (side - 1) * s:.4f}" y="{v0:.4f}" '
                                   f'width="{s:.4f}" height="{s:.4f}" fill="rgb(20,20,20)"/>')
    if design.face_code:  # the two end faces, as seen from outside, beside the strip
        r = design.radius_mm
        for k, face in enumerate(("front", "back")):
            cx, cy = w + m + r + k * (2 * r + 4), r
            out.append(f'<circle cx="{cx:.4f}" cy="{cy:.4f}" r="{r:.4f}" fill="rgb(235,235,235)" '
                       'stroke="black" stroke-width="0.1"/>')
            for f in design.features():
                if f.kind == f"{face}_dot":
                    y = -f.xyz[1] if face == "front" else f.xyz[1]
                    out.append(f'<circle cx="{cx + f.xyz[0]:.4f}" cy="{cy + y:.4f}" '
                               f'r="{design.face_dot_mm / 2:.4f}" fill="rgb(20,20,20)"/>')
            if face == "back":  # the cable's hole, cut out
                out.append(f'<circle cx="{cx:.4f}" cy="{cy:.4f}" r="{design.cable_radius_mm:.4f}" '
                           'fill="none" stroke="black" stroke-width="0.1" '
                           'stroke-dasharray="0.5,0.5"/>')
            out.append(f'<text x="{cx - r:.3f}" y="{2 * r + 4:.3f}" font-size="2.5" '
                       f'font-family="sans-serif">{face} face</text>')
    for x, y in ((0, 0), (w, 0), (0, h), (w, h)):  # cut marks just outside each corner
        dx = -1 if x == 0 else 1
        dy = -1 if y == 0 else 1
        out.append(f'<path d="M {x + dx * 2:.3f} {y:.3f} h {dx * 6:.3f} M {x:.3f} '
                   f'{y + dy * 2:.3f} v {dy * 6:.3f}" stroke="black" stroke-width="0.2"/>')
    yb = h + m
    out.append(f'<path d="M 0 {yb:.3f} h 10" stroke="black" stroke-width="0.5"/>')
    out.append(f'<text x="11" y="{yb + 1.2:.3f}" font-size="3" font-family="sans-serif">'
               f'10 mm; wrap around a {2 * design.radius_mm:g} mm probe, green end at the tip'
               '</text>')
    out.append("</svg>")
    return "\n".join(out) + "\n"


def write_marker(design: MarkerDesign, out: str | os.PathLike[str], dpi: float = 1200.0,
                 texture_px_per_mm: float = 40.0) -> Path:
    """Write a marker's files into ``out``.

    The files: ``marker.json``, ``marker_texture.png`` (for rendering), ``marker_print.png``
    (at ``dpi``, with its physical size in the PNG header) and ``marker_print.svg`` (at scale,
    with cut marks and a 10 mm scale bar); with a face code also ``marker_face_front.png`` and
    ``marker_face_back.png`` (at ``dpi``; the SVG has both discs).

    Args:
        design: The marker design.
        out: Output folder.
        dpi: Resolution of the printable PNG.
        texture_px_per_mm: Resolution of the texture referenced by ``marker.json``.

    Returns:
        The path of ``marker.json``.
    """
    folder = Path(out)
    folder.mkdir(parents=True, exist_ok=True)
    texture = design.texture(texture_px_per_mm)
    write_png_atomic(folder / "marker_texture.png", texture, texture_px_per_mm * MM_PER_INCH)
    write_png_atomic(folder / "marker_print.png", design.texture(dpi / MM_PER_INCH), dpi)
    write_text_atomic(folder / "marker_print.svg", _svg(design))
    faces = {}
    if design.face_code:
        for face in ("front", "back"):
            faces[face] = f"marker_face_{face}.png"
            write_png_atomic(folder / faces[face],
                             design.face_texture(face, dpi / MM_PER_INCH), dpi)
    meta = {
        "radius_mm": design.radius_mm, "z_near_mm": design.z_near_mm,
        "z_far_mm": design.z_far_mm, "texture": "marker_texture.png",
        "texture_size_px": [texture.shape[1], texture.shape[0]],
        "design": design.to_dict(),
        "features": [{"id": f.id, "kind": f.kind, "line": f.line, "row": f.row,
                      "xyz": list(f.xyz)} for f in design.features()],
    }
    if faces:
        meta["face_textures"] = faces
    write_json_atomic(folder / "marker.json", meta)
    return folder / "marker.json"


def load_marker(path: str | os.PathLike[str]) -> MarkerFile:
    """Read ``marker.json`` and check that it agrees with itself.

    The design parameters define the marker; the listed features, the top-level sizes and the
    texture's size are derived from them, so a file whose derived values disagree with its
    design (edited by hand, scaled, truncated) is refused rather than half used.

    Raises:
        DataError: If the file is missing, not JSON, lacks keys, has bad values, disagrees with
            itself, or its texture is missing (each naming the file).
    """
    p = Path(path)
    if not p.is_file():
        raise DataError(f"{p}: marker file not found")
    try:
        meta = json.loads(p.read_text(encoding="utf-8"))
        # a marker.json written before the face code existed describes a marker without one
        design = MarkerDesign(**{"face_code": False, **meta["design"]})
        features = [Feature(int(f["id"]), str(f["kind"]), int(f["line"]), int(f["row"]),
                            tuple(float(c) for c in f["xyz"]))  # type: ignore[arg-type]
                    for f in meta["features"]]
        texture = p.parent / str(meta["texture"])
        size = (int(meta["texture_size_px"][0]), int(meta["texture_size_px"][1]))
        sizes = {k: float(meta[k]) for k in ("radius_mm", "z_near_mm", "z_far_mm")}
    except ConfigError as exc:
        raise DataError(f"{p}: bad marker design: {exc}") from None
    except (json.JSONDecodeError, UnicodeDecodeError, KeyError, IndexError, TypeError,
            ValueError, OverflowError) as exc:
        raise DataError(f"{p}: malformed marker.json ({exc.__class__.__name__}: {exc})") from None
    _check_consistent(p, design, features, sizes)
    if not texture.is_file():
        raise DataError(f"{p}: texture {texture.name} not found next to marker.json")
    img = cv2.imread(str(texture), cv2.IMREAD_UNCHANGED)
    if img is None:
        raise DataError(f"{p}: texture {texture.name} is not a readable image")
    if (img.shape[1], img.shape[0]) != size:
        raise DataError(f"{p}: texture_size_px {size[0]}x{size[1]} but {texture.name} is "
                        f"{img.shape[1]}x{img.shape[0]}")
    ratio = size[0] / size[1] / (2 * np.pi * design.radius_mm / design.length_mm)
    if not 0.98 < ratio < 1.02:
        raise DataError(f"{p}: the texture's shape does not fit the design's circumference "
                        f"and length")
    return MarkerFile(design=design, features=features, texture_path=texture, texture_size=size,
                      T_marker_probe=_probe_offset(p, meta.get("T_marker_probe")))


MAX_OFFSET_MM = 15.0
MAX_OFFSET_DEG = 15.0


def _probe_offset(p: Path, value: object) -> NDArray[np.float64]:
    """``T_marker_probe`` of a calibrated marker.json: rigid, and within a wrap's error."""
    if value is None:
        return np.eye(4)
    try:
        T = np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError):
        T = np.zeros(0)
    if T.shape != (4, 4) or not np.all(np.isfinite(T)):
        raise DataError(f"{p}: T_marker_probe must be a 4x4 matrix of numbers")
    R = T[:3, :3]
    if (not np.allclose(R @ R.T, np.eye(3), atol=1e-6) or np.linalg.det(R) < 0
            or not np.allclose(T[3], [0, 0, 0, 1])):
        raise DataError(f"{p}: T_marker_probe is not a rigid transform")
    tilt = np.rad2deg(np.arccos(np.clip(R[2, 2], -1, 1)))  # a turn about the axis is free
    if np.linalg.norm(T[:3, 3]) > MAX_OFFSET_MM or tilt > MAX_OFFSET_DEG:
        raise DataError(f"{p}: T_marker_probe moves the tip {np.linalg.norm(T[:3, 3]):.1f} mm "
                        f"and tilts the axis {tilt:.1f} degrees: more than a wrap's error "
                        f"({MAX_OFFSET_MM:g} mm, {MAX_OFFSET_DEG:g} degrees)")
    return T


def write_probe_calibration(marker_json: str | os.PathLike[str], out: str | os.PathLike[str],
                            T_marker_probe: NDArray[np.float64], details: dict[str, object]
                            ) -> Path:
    """A copy of a marker's folder whose ``marker.json`` carries the probe's calibration.

    Args:
        marker_json: The marker's ``marker.json`` (left unchanged).
        out: The new folder (its textures and prints are copied there).
        T_marker_probe: (4, 4) the probe's frame in the marker's.
        details: How it was measured (``probe_calibration``: residuals, views).

    Returns:
        The new ``marker.json``.
    """
    src = Path(marker_json)
    folder = Path(out)
    folder.mkdir(parents=True, exist_ok=True)
    meta = json.loads(src.read_text(encoding="utf-8"))
    for f in sorted(src.parent.iterdir()):
        if f.is_file() and f.name != src.name and f.suffix.lower() in (".png", ".svg"):
            write_bytes_atomic(folder / f.name, f.read_bytes())
    meta["T_marker_probe"] = np.asarray(T_marker_probe, dtype=np.float64).tolist()
    meta["probe_calibration"] = details
    write_json_atomic(folder / "marker.json", meta)
    return folder / "marker.json"


def _check_consistent(p: Path, design: MarkerDesign, features: list[Feature],
                      sizes: dict[str, float]) -> None:
    """The listed features and sizes must be those the design generates (to 1e-6 mm)."""
    derived = {"radius_mm": design.radius_mm, "z_near_mm": design.z_near_mm,
               "z_far_mm": design.z_far_mm}
    for key, value in sizes.items():
        if not abs(value - derived[key]) <= 1e-6:
            raise DataError(f"{p}: {key} is {value:g} but the design gives {derived[key]:g}")
    expected = design.features()
    if len(features) != len(expected):
        raise DataError(f"{p}: lists {len(features)} features but the design has "
                        f"{len(expected)}")
    for got, want in zip(features, expected, strict=True):
        same = ((got.id, got.kind, got.line, got.row) == (want.id, want.kind, want.line, want.row)
                and len(got.xyz) == 3)
        if not same or not np.allclose(got.xyz, want.xyz, rtol=0.0, atol=1e-6):
            raise DataError(f"{p}: feature {got.id} does not match the design (edited or "
                            f"scaled by hand?)")

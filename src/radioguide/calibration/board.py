"""Calibration boards: a chessboard or a ChArUco board, its corners, its printout, its detector.

Board frame (mm): origin at the outer corner of the board's first square (top left as
printed), +x along a row of squares, +y down the columns, z = 0 on the board, so the board's
normal (+z) points away from a camera that sees it printed side up. The board has
``inner = (cols, rows)`` inner corners, so ``(cols + 1) x (rows + 1)`` squares; square
``(i, j)`` is black where ``i + j`` is even. Inner corner ``k`` (row-major, as
``cv2.findChessboardCornersSB`` orders them and ChArUco numbers them) lies at
``((k % cols + 1) s, (k // cols + 1) s, 0)`` with ``s`` the square side. The ChArUco board is
OpenCV's (``cv2.aruco.CharucoBoard``, not the legacy pattern): its markers sit in the white
squares.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

import cv2
import numpy as np
from numpy.typing import NDArray

from radioguide.errors import ConfigError

__all__ = ["BoardKind", "CalibrationBoard", "Detection", "parse_inner"]

BoardKind = Literal["chessboard", "charuco"]
_DICTIONARIES = {"4x4": cv2.aruco.DICT_4X4_1000, "5x5": cv2.aruco.DICT_5X5_1000,
                 "6x6": cv2.aruco.DICT_6X6_1000}
_MARGIN_SQUARES = 1.0  # the white quiet zone around a printed board, in squares


def parse_inner(text: str) -> tuple[int, int]:
    """``"9x6"`` -> ``(9, 6)``: inner corners along a row and down a column.

    Raises:
        ConfigError: Not two integers of at least 2 joined by ``x``.
    """
    parts = text.lower().replace("×", "x").split("x")
    try:
        cols, rows = (int(p) for p in parts)
    except ValueError:
        raise ConfigError(f"board size {text!r}: give inner corners as COLSxROWS, "
                          f"e.g. 9x6") from None
    if cols < 2 or rows < 2:
        raise ConfigError(f"board size {text!r}: at least 2x2 inner corners")
    return cols, rows


@dataclass(frozen=True)
class Detection:
    """The board's corners found in one image.

    Attributes:
        corners_px: (N, 2) float64 corner positions in pixels (radioguide's pixel convention).
        ids: (N,) int corner numbers (row-major inner-corner index, see the module docstring).
    """

    corners_px: NDArray[np.float64]
    ids: NDArray[np.int64]


@dataclass(frozen=True)
class CalibrationBoard:
    """A planar calibration target.

    Attributes:
        kind: ``"chessboard"`` or ``"charuco"``.
        inner: ``(cols, rows)`` inner corners.
        square_mm: Side of a square, mm (measure the print: printers scale).
        marker_mm: ChArUco only: side of an ArUco marker, mm (default 0.7 of a square).
        dictionary: ChArUco only: the ArUco dictionary, ``4x4``, ``5x5`` or ``6x6``.
    """

    kind: BoardKind
    inner: tuple[int, int]
    square_mm: float
    marker_mm: float | None = None
    dictionary: str = "5x5"

    def __post_init__(self) -> None:
        if self.kind not in ("chessboard", "charuco"):
            raise ConfigError(f"board kind {self.kind!r}: chessboard or charuco")
        cols, rows = (int(v) for v in self.inner)
        if cols < 2 or rows < 2:
            raise ConfigError("a board needs at least 2x2 inner corners")
        object.__setattr__(self, "inner", (cols, rows))
        if not np.isfinite(self.square_mm) or self.square_mm <= 0:
            raise ConfigError(f"square size {self.square_mm} mm: must be positive")
        if self.kind == "charuco":
            if self.dictionary not in _DICTIONARIES:
                raise ConfigError(f"ArUco dictionary {self.dictionary!r}: one of "
                                  f"{', '.join(_DICTIONARIES)}")
            marker = 0.7 * self.square_mm if self.marker_mm is None else self.marker_mm
            if not 0 < marker < self.square_mm:
                raise ConfigError(f"marker size {marker} mm: must be below the square's "
                                  f"{self.square_mm} mm")
            object.__setattr__(self, "marker_mm", float(marker))

    @property
    def n_corners(self) -> int:
        """Number of inner corners."""
        return self.inner[0] * self.inner[1]

    @property
    def squares(self) -> tuple[int, int]:
        """``(columns, rows)`` of squares."""
        return self.inner[0] + 1, self.inner[1] + 1

    @property
    def rotation_ambiguous(self) -> bool:
        """Whether a detection cannot tell the board from its 180-degree turn.

        A chessboard whose inner corner counts are both even or both odd looks the same turned
        over; ChArUco markers are unambiguous.
        """
        return self.kind == "chessboard" and (self.inner[0] + self.inner[1]) % 2 == 0

    def object_points(self, ids: NDArray[np.int64] | None = None) -> NDArray[np.float64]:
        """(N, 3) positions of inner corners in the board frame, mm (all, or those of ``ids``)."""
        k = np.arange(self.n_corners) if ids is None else np.asarray(ids, dtype=np.int64)
        cols = self.inner[0]
        return np.stack([(k % cols + 1) * self.square_mm, (k // cols + 1) * self.square_mm,
                         np.zeros(k.size)], axis=1).astype(np.float64)

    def grid_position(self, ids: NDArray[np.int64]) -> NDArray[np.int64]:
        """(N, 2) ``(column, row)`` of each inner corner."""
        ids = np.asarray(ids, dtype=np.int64)
        return np.stack([ids % self.inner[0], ids // self.inner[0]], axis=1)

    def _charuco(self) -> cv2.aruco.CharucoBoard:
        assert self.marker_mm is not None
        dictionary = cv2.aruco.getPredefinedDictionary(_DICTIONARIES[self.dictionary])
        return cv2.aruco.CharucoBoard(self.squares, self.square_mm, self.marker_mm, dictionary)

    def image(self, px_per_mm: float, margin: bool = True) -> NDArray[np.uint8]:
        """The board as a grey image at ``px_per_mm`` (the white quiet zone included).

        Args:
            px_per_mm: Resolution.
            margin: Add a white margin of one square on every side.

        Returns:
            (H, W) uint8, 0 black, 255 white. Board point ``(x, y)`` mm lies at pixel
            ``((x + m) px_per_mm - 0.5, (y + m) px_per_mm - 0.5)``, ``m`` the margin in mm.
        """
        sx, sy = self.squares
        s = self.square_mm * px_per_mm
        w, h = round(sx * s), round(sy * s)
        if self.kind == "charuco":
            board = self._charuco().generateImage((w, h), marginSize=0, borderBits=1)
        else:
            ys, xs = np.mgrid[0:h, 0:w]
            i = np.minimum(((xs + 0.5) / s).astype(int), sx - 1)
            j = np.minimum(((ys + 0.5) / s).astype(int), sy - 1)
            board = np.where((i + j) % 2 == 0, 0, 255).astype(np.uint8)
        if not margin:
            return board
        m = round(_MARGIN_SQUARES * s)
        return cv2.copyMakeBorder(board, m, m, m, m, cv2.BORDER_CONSTANT, value=255)

    def print_image(self, px_per_mm: float) -> NDArray[np.uint8]:
        """:meth:`image` with a 10 mm scale bar and the board's description below it.

        Args:
            px_per_mm: Resolution.

        Returns:
            (H, W) uint8; the board's squares exactly as in :meth:`image`.
        """
        board = self.image(px_per_mm)
        strip = np.full((max(int(8 * px_per_mm), 24), board.shape[1]), 255, np.uint8)
        x0, y = int(self.margin_mm * px_per_mm), strip.shape[0] // 3
        thickness = max(1, int(0.5 * px_per_mm))
        length = int(round(10 * px_per_mm))  # a filled box: exactly 10 mm, no round caps
        cv2.rectangle(strip, (x0, y - thickness // 2), (x0 + length - 1, y + thickness // 2), 0,
                      cv2.FILLED)
        scale = max(0.3, 0.12 * px_per_mm)
        cv2.putText(strip, f"10 mm. {self.describe()}", (x0, int(2.4 * y)),
                    cv2.FONT_HERSHEY_SIMPLEX, scale, 0, max(1, thickness // 2), cv2.LINE_AA)
        return np.vstack([board, strip])

    @property
    def margin_mm(self) -> float:
        """Width of the white margin of :meth:`image` and :meth:`svg`, mm."""
        return _MARGIN_SQUARES * self.square_mm

    def svg(self) -> str:
        """The board at physical scale (mm user units) with its margin and a 10 mm scale bar."""
        sx, sy = self.squares
        s, m = self.square_mm, self.margin_mm
        w, h = sx * s + 2 * m, sy * s + 2 * m
        text_h = max(8.0, 0.1 * h)
        out = [f'<svg xmlns="http://www.w3.org/2000/svg" width="{w:.3f}mm" '
               f'height="{h + text_h:.3f}mm" viewBox="0 0 {w:.3f} {h + text_h:.3f}">',
               f'<rect x="0" y="0" width="{w:.3f}" height="{h + text_h:.3f}" fill="white"/>']
        for j in range(sy):
            for i in range(sx):
                if (i + j) % 2 == 0:
                    out.append(f'<rect x="{m + i * s:.4f}" y="{m + j * s:.4f}" width="{s:.4f}" '
                               f'height="{s:.4f}" fill="black"/>')
        if self.kind == "charuco":
            out.extend(self._svg_markers(m))
        bar_y = h + 0.35 * text_h
        out.append(f'<path d="M {m:.3f} {bar_y:.3f} h 10" stroke="black" stroke-width="0.5"/>')
        out.append(f'<text x="{m + 12:.3f}" y="{bar_y + 1.2:.3f}" font-size="3" '
                   f'font-family="sans-serif">10 mm. {self.describe()}; print at 100 %, '
                   'glue flat, measure a square</text>')
        out.append("</svg>")
        return "\n".join(out) + "\n"

    def _svg_markers(self, m: float) -> list[str]:
        """The ArUco markers' black cells (white cells are the paper)."""
        assert self.marker_mm is not None
        board = self._charuco()
        dictionary = board.getDictionary()
        bits = dictionary.markerSize + 2  # one black border bit on each side
        out = []
        for marker_id, corners in zip(board.getIds().ravel(), board.getObjPoints(), strict=True):
            x0, y0 = float(corners[0][0]), float(corners[0][1])
            cell = self.marker_mm / bits
            img = cv2.aruco.generateImageMarker(dictionary, int(marker_id), bits)
            for r, c in zip(*np.nonzero(img == 0), strict=True):
                out.append(f'<rect x="{m + x0 + c * cell:.4f}" y="{m + y0 + r * cell:.4f}" '
                           f'width="{cell + 0.001:.4f}" height="{cell + 0.001:.4f}" '
                           'fill="black"/>')
        return out

    def describe(self) -> str:
        """One line: kind, corners, square (and marker) size."""
        text = (f"{self.kind} {self.inner[0]}x{self.inner[1]} inner corners, "
                f"{self.square_mm:g} mm squares")
        if self.kind == "charuco":
            text += f", {self.marker_mm:g} mm {self.dictionary} markers"
        return text

    def detect(self, gray: NDArray[np.uint8]) -> Detection | None:
        """Find the board's inner corners (sub-pixel).

        The chessboard by ``cv2.findChessboardCornersSB`` with its accuracy refinement (the
        whole board must be in view); the ChArUco board by ``cv2.aruco.CharucoDetector``
        (corners interpolated from the markers found and refined, partial views allowed). A
        chessboard whose turn is ambiguous (:attr:`rotation_ambiguous`) keeps OpenCV's order;
        otherwise the order is fixed so that corner 0 has a black square outside it.

        Args:
            gray: (H, W) uint8 image.

        Returns:
            The corners, or None when the board is not found.
        """
        if self.kind == "charuco":
            detector = cv2.aruco.CharucoDetector(self._charuco())
            corners, ids, _, _ = detector.detectBoard(gray)
            if ids is None or len(ids) < 4:
                return None
            return Detection(corners.reshape(-1, 2).astype(np.float64),
                             ids.reshape(-1).astype(np.int64))
        flags = cv2.CALIB_CB_NORMALIZE_IMAGE | cv2.CALIB_CB_ACCURACY
        found, corners = cv2.findChessboardCornersSB(gray, self.inner, flags=flags)
        if not found:
            return None
        pts = corners.reshape(-1, 2).astype(np.float64)
        if not self.rotation_ambiguous and not self._black_outside_first(gray, pts):
            pts = pts[::-1].copy()
        return Detection(pts, np.arange(self.n_corners, dtype=np.int64))

    def _black_outside_first(self, gray: NDArray[np.uint8], pts: NDArray[np.float64]) -> bool:
        """Whether the square outside corner 0 is darker than the one outside the last corner."""
        cols = self.inner[0]

        def outside(k: int, along: int, down: int) -> float:
            """Mean grey of a patch at the middle of the square beyond corner ``k``."""
            c = pts[k] - 0.5 * ((pts[k + along] - pts[k]) + (pts[k + down] - pts[k]))
            side = max(1, int(0.3 * np.linalg.norm(pts[k + along] - pts[k])))
            patch = cv2.getRectSubPix(gray, (side, side), (float(c[0]), float(c[1])))
            return float(patch.mean())

        last = self.n_corners - 1
        return outside(0, 1, cols) < outside(last, -1, -cols)

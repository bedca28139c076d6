"""``report.html`` of a camera calibration, and the verdict a person acts on.

A self-contained page (figures embedded as PNG, matplotlib): the numbers, the verdict, each
view's reprojection error, where in the image the board's corners were (a heat map: corners
the calibration never saw are where its distortion model is guessed), for a stereo pair one
pair rectified with epipolar lines and the rows its corners disagree by, and every rejected
view with the reason.
"""

from __future__ import annotations

import base64
import html
import io
import os
from typing import Any

import cv2
import numpy as np
from numpy.typing import NDArray

from radioguide.calibration.solve import MonoCalibration, StereoCalibration, corner_coverage
from radioguide.calibration.views import ScreenedView
from radioguide.utils.atomic import write_text_atomic

__all__ = ["assess", "epipolar_row_errors", "write_calibration_report"]

GOOD_RMS_PX = 0.5
GOOD_COVERAGE = 0.7
GOOD_VIEWS = 10
_REGIONS = ("top left", "top", "top right", "left", "centre", "right", "bottom left", "bottom",
            "bottom right")


def _empty_regions(views: list[ScreenedView], size: tuple[int, int]) -> list[str]:
    grid = corner_coverage(views, size, cells=(3, 3))
    return [name for name, n in zip(_REGIONS, grid.ravel(), strict=True) if n == 0]


def assess(calibrations: list[MonoCalibration], stereo: StereoCalibration | None = None
           ) -> list[str]:
    """What to do about a calibration, in a person's words (the first line is the verdict).

    Args:
        calibrations: Each camera's calibration.
        stereo: The stereo fit, if any.

    Returns:
        Lines; the first starts with "good" or "improve".
    """
    advice = []
    for cal in calibrations:
        who = f"{cal.camera.width}x{cal.camera.height} camera" if len(calibrations) == 1 else (
            "left camera" if cal is calibrations[0] else "right camera")
        size = cal.camera.size
        coverage = float(np.mean(corner_coverage(cal.views, size) > 0))
        empty = _empty_regions(cal.views, size)
        if empty:
            advice.append(f"{who}: add views with the board near the image's "
                          f"{', '.join(empty)} (no corner was seen there)")
        elif coverage < GOOD_COVERAGE:
            advice.append(f"{who}: add views near the image's corners and edges (corners cover "
                          f"{coverage:.0%} of it)")
        if cal.n_used < GOOD_VIEWS:
            advice.append(f"{who}: only {cal.n_used} views used: film 15-30, the board tilted "
                          "up to 45 degrees in different directions")
        if cal.rms_px > GOOD_RMS_PX:
            advice.append(f"{who}: RMS {cal.rms_px:.2f} px is high: check the board is flat, "
                          "its square size measured, the views in focus")
    if stereo is not None and stereo.rms_px > 2 * GOOD_RMS_PX:
        advice.append(f"stereo RMS {stereo.rms_px:.2f} px is high: were the two images of each "
                      "pair taken at the same instant?")
    head = "good: this calibration can be used" if not advice else "improve: see below"
    return [head, *advice]


def epipolar_row_errors(stereo: StereoCalibration) -> NDArray[np.float64]:
    """|row difference| of every corner of the pairs used, after rectification, px."""
    rig = stereo.rig
    rect = rig.rectify()
    used = set(stereo.pairs)
    out = []
    for vl, vr in zip(stereo.left.views, stereo.right.views, strict=True):
        if vl.name not in used or vl.detection is None or vr.detection is None:
            continue
        _, il, ir = np.intersect1d(vl.detection.ids, vr.detection.ids, return_indices=True)
        pl = cv2.undistortPoints(vl.detection.corners_px[il].reshape(-1, 1, 2), rig.left.K,
                                 rig.left.dist, R=rect.R1, P=rect.P1).reshape(-1, 2)
        pr = cv2.undistortPoints(vr.detection.corners_px[ir].reshape(-1, 1, 2), rig.right.K,
                                 rig.right.dist, R=rect.R2, P=rect.P2).reshape(-1, 2)
        out.append(np.abs(pl[:, 1] - pr[:, 1]))
    return np.concatenate(out) if out else np.zeros(0)


def _png(fig: Any) -> str:
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=90, bbox_inches="tight")
    return base64.b64encode(buf.getvalue()).decode("ascii")


def _error_figure(plt: Any, calibrations: list[MonoCalibration], labels: list[str]) -> str:
    fig, ax = plt.subplots(figsize=(8, 3))
    width = 0.8 / len(calibrations)
    # one slot per view (a stereo pair: the two cameras' views share an index) that either
    # camera used, in the order filmed
    slots = [i for i in range(len(calibrations[0].views))
             if any(cal.views[i].used for cal in calibrations)]
    for k, (cal, label) in enumerate(zip(calibrations, labels, strict=True)):
        used = [(j, cal.views[i].error_px) for j, i in enumerate(slots) if cal.views[i].used]
        ax.bar([j + k * width for j, _ in used], [e for _, e in used], width=width,
               label=f"{label} (RMS {cal.rms_px:.3f} px)")
    names = [calibrations[0].views[i].name for i in slots]
    ax.set_xticks(np.arange(len(names)), names, rotation=90, fontsize=7)
    ax.set_ylabel("RMS reprojection error (px)")
    ax.legend(loc="upper right")
    ax.grid(axis="y", alpha=0.3)
    out = _png(fig)
    plt.close(fig)
    return out


def _coverage_figure(plt: Any, calibrations: list[MonoCalibration], labels: list[str]) -> str:
    fig, axes = plt.subplots(1, len(calibrations), figsize=(4.6 * len(calibrations), 3.2),
                             squeeze=False)
    for ax, cal, label in zip(axes[0], calibrations, labels, strict=True):
        w, h = cal.camera.size
        grid = corner_coverage(cal.views, (w, h))
        im = ax.imshow(grid, extent=(0, w, h, 0), cmap="viridis", interpolation="nearest")
        for v in cal.views:
            if v.used and v.detection is not None:
                ax.plot(*v.detection.corners_px.T, ".", ms=1, color="white", alpha=0.5)
        ax.set_title(f"{label}: corners seen")
        ax.set_xlim(0, w)
        ax.set_ylim(h, 0)
        fig.colorbar(im, ax=ax, label="corners per cell")
    out = _png(fig)
    plt.close(fig)
    return out


def _rectified_pair(stereo: StereoCalibration, left: NDArray[np.uint8],
                    right: NDArray[np.uint8]) -> str:
    rect = stereo.rig.rectify()
    rl, rr = rect.remap(left, right)
    pair = np.concatenate([rl, rr], axis=1)
    if pair.ndim == 2:
        pair = cv2.cvtColor(pair, cv2.COLOR_GRAY2RGB)
    for y in np.linspace(0, pair.shape[0] - 1, 16)[1:-1]:
        cv2.line(pair, (0, int(y)), (pair.shape[1] - 1, int(y)), (0, 255, 0), 1)
    scale = min(1.0, 1400 / pair.shape[1])
    pair = cv2.resize(pair, None, fx=scale, fy=scale, interpolation=cv2.INTER_AREA)
    ok, buf = cv2.imencode(".png", pair[..., ::-1])
    return base64.b64encode(buf.tobytes()).decode("ascii") if ok else ""


def _row(key: str, value: str) -> str:
    return f"<tr><td>{html.escape(key)}</td><td>{html.escape(value)}</td></tr>"


def _camera_rows(label: str, cal: MonoCalibration) -> list[str]:
    K, d = cal.camera.K, cal.camera.dist
    return [_row(f"{label} focal length", f"{K[0, 0]:.2f}, {K[1, 1]:.2f} px"),
            _row(f"{label} principal point", f"{K[0, 2]:.2f}, {K[1, 2]:.2f} px"),
            _row(f"{label} distortion", " ".join(f"{v:.4g}" for v in d)),
            _row(f"{label} views used", f"{cal.n_used} of {len(cal.views)}"),
            _row(f"{label} RMS", f"{cal.rms_px:.3f} px")]


def write_calibration_report(path: str | os.PathLike[str], board_text: str,
                             calibrations: list[MonoCalibration],
                             stereo: StereoCalibration | None = None,
                             pair_images: tuple[NDArray[np.uint8], NDArray[np.uint8]] | None
                             = None) -> None:
    """Write the report (atomically).

    Args:
        path: The ``report.html`` to write.
        board_text: The board, in words.
        calibrations: Each camera's calibration (left first).
        stereo: The stereo fit, if any.
        pair_images: A stereo pair to show rectified, if any.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    labels = ["camera"] if len(calibrations) == 1 else ["left", "right"]
    verdict = assess(calibrations, stereo)
    rows = [_row("board", board_text),
            _row("image size", "{}x{}".format(*calibrations[0].camera.size))]
    for label, cal in zip(labels, calibrations, strict=True):
        rows += _camera_rows(label, cal)
    figures = [("Reprojection error of each view", _error_figure(plt, calibrations, labels)),
               ("Where the board's corners were", _coverage_figure(plt, calibrations, labels))]
    if stereo is not None:
        rows_err = epipolar_row_errors(stereo)
        rows += [_row("baseline", f"{stereo.rig.baseline_mm:.3f} mm"),
                 _row("T (left to right)", " ".join(f"{v:.3f}" for v in stereo.rig.T) + " mm"),
                 _row("stereo pairs used", str(len(stereo.pairs))),
                 _row("stereo RMS", f"{stereo.rms_px:.3f} px"),
                 _row("rectified row error", f"median {np.median(rows_err):.3f} px, max "
                      f"{rows_err.max():.3f} px" if rows_err.size else "-")]
        if pair_images is not None:
            figures.append(("A pair rectified (corresponding points share a row)",
                            _rectified_pair(stereo, *pair_images)))
    rejected = [(label, v) for label, cal in zip(labels, calibrations, strict=True)
                for v in cal.views if not v.used]
    css = ("body{font-family:sans-serif;max-width:1100px;margin:1em auto}"
           "td{padding:2px 10px}img{max-width:100%}.good{color:#176117}.improve{color:#9a4b00}")
    klass = "good" if verdict[0].startswith("good") else "improve"
    parts = [f"<!doctype html><html><head><meta charset='utf-8'><title>radioguide: camera "
             f"calibration</title><style>{css}</style></head><body>",
             "<h1>Camera calibration</h1>",
             f"<h2 class='{klass}' id='verdict'>{html.escape(verdict[0])}</h2>",
             "<ul>" + "".join(f"<li>{html.escape(v)}</li>" for v in verdict[1:]) + "</ul>",
             "<table>" + "".join(rows) + "</table>"]
    for title, png in figures:
        parts.append(f"<h3>{html.escape(title)}</h3><img src=\"data:image/png;base64,{png}\">")
    parts.append(f"<h3>Views not used ({len(rejected)})</h3><table>"
                 + "".join(_row(f"{label} {v.name}", v.rejected) for label, v in rejected)
                 + "</table></body></html>")
    write_text_atomic(path, "\n".join(parts) + "\n")

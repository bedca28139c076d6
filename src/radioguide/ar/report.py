"""``report.html`` of any run: a recording, a live session, a replay.

A self-contained page (figures embedded as PNG, matplotlib) built from the run's own files:
``summary.json``, ``frames.jsonl`` and ``gamma_map.npz``, with the first input frame under the
map. Figures: the count rate over time (each frame's readings and the rate over the last
second) with the tracking state beneath; the gamma map over the reference view with the hot
spots ringed; the per-stage latency (and, live, capture to overlay). The demo's report adds the
phantom's truth (:mod:`radioguide.phantom.report`); this one has none to add.
"""

from __future__ import annotations

import base64
import html
import io
import os
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from radioguide.utils.atomic import write_text_atomic
from radioguide.utils.jsonio import read_json_lines

__all__ = ["write_run_report"]


def _png(fig: Any) -> str:
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=100, bbox_inches="tight")
    return base64.b64encode(buf.getvalue()).decode("ascii")


def _rate_figure(plt: Any, frames: list[dict[str, Any]]) -> str:
    t = np.array([f["time_s"] for f in frames], float)
    rate = np.array([np.nan if f.get("rate_cps") is None else f["rate_cps"] for f in frames])
    window = np.array([np.nan if f.get("window_rate_cps") is None else f["window_rate_cps"]
                       for f in frames])
    fig, ax = plt.subplots(2, 1, figsize=(8, 4.2), sharex=True,
                           gridspec_kw={"height_ratios": [3, 1]})
    ax[0].plot(t, rate, ".", ms=2, alpha=0.5, label="each frame's readings")
    ax[0].plot(t, window, "-", lw=1.2, label="last second")
    ax[0].set_ylabel("count rate (cps)")
    ax[0].legend(loc="upper right")
    ax[0].grid(alpha=0.3)
    ax[1].step(t, [bool(f["detected"]) for f in frames], where="post")
    ax[1].set_ylabel("probe\ntracked")
    ax[1].set_xlabel("time (s)")
    out = _png(fig)
    plt.close(fig)
    return out


def _map_figure(plt: Any, image: NDArray[np.uint8] | None, rates: NDArray[np.float64],
                hot: list[dict[str, Any]]) -> str:
    fig, ax = plt.subplots(figsize=(8, 6.4))
    h, w = (image.shape[:2] if image is not None else (rates.shape[0] * 4, rates.shape[1] * 4))
    if image is not None:
        ax.imshow(image)
    ax.imshow(np.ma.masked_invalid(rates), cmap="inferno", alpha=0.7,
              extent=(-0.5, w - 0.5, h - 0.5, -0.5), interpolation="nearest")
    for k, spot in enumerate(hot):
        ax.plot(*spot["pixel"], "o", mfc="none", mec="#40ffff", ms=16, mew=2)
        ax.annotate(f"H{k + 1} {spot['tbr']:.1f}x", tuple(spot["pixel"]), xytext=(10, 10),
                    textcoords="offset points", color="#40ffff")
    ax.set_xlim(-0.5, w - 0.5)
    ax.set_ylim(h - 0.5, -0.5)
    ax.set_axis_off()
    out = _png(fig)
    plt.close(fig)
    return out


def _latency_figure(plt: Any, frames: list[dict[str, Any]]) -> str:
    fig, ax = plt.subplots(figsize=(8, 3.2))
    keys = sorted({k for f in frames for k in f.get("latency_ms", {})})
    for k in keys:
        vals = [f["latency_ms"][k] for f in frames if k in f.get("latency_ms", {})]
        ax.hist(vals, bins=40, histtype="step", label=k.replace("_", " "), lw=1.5)
    ax.set_xlabel("latency per frame (ms)")
    ax.set_ylabel("frames")
    ax.set_yscale("log")
    ax.legend()
    out = _png(fig)
    plt.close(fig)
    return out


def _rows(summary: dict[str, Any], frames: list[dict[str, Any]]) -> list[tuple[str, str]]:
    n = len(frames)
    detected = sum(bool(f["detected"]) for f in frames)
    sensed = sum(f.get("source", "none") != "none" for f in frames)
    counts = sum(int(f.get("counts") or 0) for f in frames)
    dwell = sum(float(f.get("dwell_s") or 0.0) for f in frames)
    total = [sum(v for k, v in f.get("latency_ms", {}).items() if k != "capture_to_overlay")
             for f in frames]
    rows = [("mode", str(summary.get("mode", "recording"))), ("frames", str(n)),
            ("probe tracked", f"{detected} frames ({detected / max(n, 1):.1%})"),
            ("sensing point found", f"{sensed} frames"),
            ("counts read", f"{counts} over {dwell:.1f} s"
             + (f" ({counts / dwell:.1f} cps on average)" if dwell > 0 else ""))]
    background = summary.get("background") or {}
    measured = background.get("measured_cps") if isinstance(background, dict) else None
    rows.append(("background", f"{measured:.1f} cps (measured)" if measured else
                 "estimated from the map"))
    for k, spot in enumerate(summary.get("hot_spots", [])):
        p = spot["position_mm"]
        rows.append((f"hot spot H{k + 1}", f"{spot['tbr']:.1f} x background at ({p[0]:.1f}, "
                                           f"{p[1]:.1f}, {p[2]:.1f}) mm, p = "
                                           f"{spot['p_value']:.1e}"))
    if not summary.get("hot_spots"):
        rows.append(("hot spots", "none"))
    if total:
        rows.append(("pipeline", f"{np.median(total):.0f} ms a frame (median)"))
    lat = summary.get("latency_ms")
    if isinstance(lat, dict) and lat.get("p95") is not None:
        rows.append(("capture to overlay", f"median {lat['median']:.0f} ms, p95 "
                                           f"{lat['p95']:.0f} ms"))
    if "frames_dropped" in summary:
        rows.append(("frames dropped", str(summary["frames_dropped"])))
    count_info = summary.get("counts") or {}
    for note in count_info.get("notes", []) if isinstance(count_info, dict) else []:
        rows.append(("count source", f"{note['message']} at {note['time_s']:.1f} s"))
    for event in summary.get("events", []):
        rows.append(("request", f"{event['action'].replace('_', ' ')} at frame "
                                f"{event['frame']}"))
    for note in summary.get("notes", []):
        rows.append(("note", str(note)))
    return rows


def write_run_report(folder: str | os.PathLike[str], first_image: NDArray[np.uint8] | None,
                     title: str = "radioguide run") -> Path:
    """Write ``report.html`` into a run's output folder from its files.

    Args:
        folder: The run's folder (``summary.json``, ``frames.jsonl``, ``gamma_map.npz``).
        first_image: (H, W, 3) RGB of the map's reference view (None: the map alone).
        title: The page's heading.

    Returns:
        The report's path.
    """
    import json

    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    out = Path(folder)
    summary = json.loads((out / "summary.json").read_text(encoding="utf-8"))
    frames = read_json_lines(out / "frames.jsonl")
    figs = [("Count rate over time (each frame's readings, and over the last second) and "
             "whether the probe was tracked", _rate_figure(plt, frames))]
    if (out / "gamma_map.npz").is_file():
        with np.load(out / "gamma_map.npz") as saved:
            rates = saved["rate_cps"]
        figs.append(("Gamma map (contact-equivalent count rate, inferno) over the reference "
                     "view; rings: hot spots", _map_figure(plt, first_image, rates,
                                                           summary.get("hot_spots", []))))
    figs.append(("Latency per stage", _latency_figure(plt, frames)))
    table = "\n".join(f"<tr><td>{html.escape(a)}</td><td>{html.escape(b)}</td></tr>"
                      for a, b in _rows(summary, frames))
    body = "\n".join(f"<figure><img src='data:image/png;base64,{b64}' alt='{html.escape(cap)}'>"
                     f"<figcaption>{html.escape(cap)}</figcaption></figure>"
                     for cap, b64 in figs)
    page = f"""<!doctype html><html><head><meta charset="utf-8">
<title>{html.escape(title)}</title>
<style>body{{font-family:sans-serif;max-width:900px;margin:2em auto;color:#222}}
td{{padding:3px 12px;border-bottom:1px solid #ddd}} figure{{margin:1.5em 0}}
img{{max-width:100%}} figcaption{{color:#555;font-size:0.9em}}</style></head><body>
<h1>{html.escape(title)}</h1>
<p>{html.escape(str(out.resolve()))}</p>
<table id="summary">{table}</table>
{body}
</body></html>
"""
    write_text_atomic(out / "report.html", page)
    return out / "report.html"

"""The demo's report: a self-contained HTML page and a terminal summary.

Figures (matplotlib, embedded as PNG): the sensing-point error over time, the gamma map over
the first frame beside the true source positions, the detection state over time, and the
per-stage latency histogram.
"""

from __future__ import annotations

import base64
import html
import io
import math
import os
from typing import Any

import numpy as np

from radioguide.phantom.demo import DemoResult
from radioguide.runtime.pipeline import STAGES
from radioguide.utils.atomic import write_text_atomic

__all__ = ["demo_summary", "write_demo_report"]


def demo_summary(res: DemoResult) -> dict[str, Any]:
    """The numbers of the report (plain values)."""
    outs = res.outputs
    det = np.array([o.track.detected for o in outs])
    err_px, err_mm = [], []
    for o in outs:
        t_px = res.true_points_px[o.frame]
        if o.sensing is not None and o.sensing.found and np.all(np.isfinite(t_px)):
            err_px.append(float(np.linalg.norm(o.sensing.pixel_left - t_px)))
            err_mm.append(float(np.linalg.norm(o.sensing.point_mm - res.true_points_mm[o.frame])))
    hot = res.pipeline.hot_spots
    src = []
    for k, (p, depth) in enumerate(zip(res.sources_surface_mm, res.sources_depth_mm,
                                       strict=True)):
        d = [float(np.linalg.norm(h.position_mm - p)) for h in hot]
        src.append({"source": k + 1, "depth_mm": float(depth),
                    "nearest_hot_spot_mm": min(d) if d else math.nan})
    lat = {s: [1000 * o.latency_s[s] for o in outs] for s in STAGES}
    total = [sum(o.latency_s.values()) for o in outs]
    return {
        "frames": len(outs), "detection_rate": float(det.mean()),
        "sensing_found": len(err_px),
        "sensing_err_px_median": float(np.median(err_px)) if err_px else math.nan,
        "sensing_err_mm_median": float(np.median(err_mm)) if err_mm else math.nan,
        "sensing_err_mm_p90": float(np.percentile(err_mm, 90)) if err_mm else math.nan,
        "hot_spots": len(hot), "sources": src, "background_reading_cps": res.background_cps,
        "latency_ms_mean": {s: float(np.mean(v)) for s, v in lat.items()},
        "pipeline_fps": float(len(total) / max(sum(total), 1e-9)),
        "run_s": res.seconds, "render_s": res.render_seconds,
        "_lat": lat, "_err_px": err_px,
    }


def _png(fig: Any) -> str:
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=100, bbox_inches="tight")
    return base64.b64encode(buf.getvalue()).decode("ascii")


def _figures(res: DemoResult, summary: dict[str, Any]) -> list[tuple[str, str]]:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    figs = []
    t = np.array([o.time_s for o in res.outputs])
    err = np.full(len(t), np.nan)
    for o in res.outputs:
        tp = res.true_points_px[o.frame]
        if o.sensing is not None and o.sensing.found and np.all(np.isfinite(tp)):
            err[o.frame] = np.linalg.norm(o.sensing.pixel_left - tp)
    fig, ax = plt.subplots(2, 1, figsize=(8, 4.2), sharex=True,
                           gridspec_kw={"height_ratios": [3, 1]})
    ax[0].plot(t, err, ".-", lw=0.8)
    ax[0].set_ylabel("sensing point error (px)")
    ax[0].grid(alpha=0.3)
    ax[1].step(t, [o.track.detected for o in res.outputs], where="post")
    ax[1].set_ylabel("detected")
    ax[1].set_xlabel("time (s)")
    figs.append(("Sensing-point error over time (left image, against the phantom's exact "
                 "point) and the tracker's detection state", _png(fig)))
    plt.close(fig)
    gm = res.pipeline.gamma_map
    fig, ax = plt.subplots(figsize=(8, 6.4))
    ax.imshow(res.first_image)
    if gm is not None:
        v = gm.values()
        ax.imshow(np.ma.masked_invalid(v), cmap="inferno", alpha=0.7,
                  extent=(-0.5, res.first_image.shape[1] - 0.5,
                          res.first_image.shape[0] - 0.5, -0.5), interpolation="nearest")
    cam = res.pipeline.camera
    for k, p in enumerate(res.sources_surface_mm):
        q = cam.project(p)
        ax.plot(*q, "wx", ms=12, mew=3)
        ax.annotate(f"source {k + 1} ({res.sources_depth_mm[k]:.0f} mm deep)", (q[0], q[1]),
                    xytext=(8, -8), textcoords="offset points", color="w")
    for k, h in enumerate(res.pipeline.hot_spots):
        ax.plot(*h.pixel, "o", mfc="none", mec="#ff40ff", ms=16, mew=2)
        ax.annotate(f"H{k + 1} {h.tbr:.1f}x", (h.pixel[0], h.pixel[1]), xytext=(10, 10),
                    textcoords="offset points", color="#ff40ff")
    ax.set_axis_off()
    figs.append(("Gamma map (normalised count rate, inferno) over the first frame; white "
                 "crosses: the true sources (surface point above each); rings: hot spots",
                 _png(fig)))
    plt.close(fig)
    fig, ax = plt.subplots(figsize=(8, 3.2))
    for s, vals in summary["_lat"].items():
        ax.hist(vals, bins=40, histtype="step", label=s, lw=1.5)
    ax.set_xlabel("latency per frame (ms)")
    ax.set_ylabel("frames")
    ax.set_yscale("log")
    ax.legend()
    figs.append(("Per-stage latency", _png(fig)))
    plt.close(fig)
    return figs


def write_demo_report(res: DemoResult, path: str | os.PathLike[str]) -> dict[str, Any]:
    """Write ``report.html``; returns the summary."""
    summary = demo_summary(res)
    frames = f"{summary['frames']}"
    if 0 < res.sweep_frames < summary["frames"]:
        frames += f" (sweep {res.sweep_frames}, revisits {summary['frames'] - res.sweep_frames})"
    rows = [("frames", frames),
            ("probe detected", f"{summary['detection_rate']:.1%}"),
            ("sensing point found", f"{summary['sensing_found']} frames"),
            ("sensing point error, median", f"{summary['sensing_err_mm_median']:.2f} mm, "
                                            f"{summary['sensing_err_px_median']:.1f} px"),
            ("sensing point error, 90th percentile", f"{summary['sensing_err_mm_p90']:.2f} mm"),
            ("background reading before the scan",
             "none (estimated from the scan)" if res.background_cps is None
             else f"{res.background_cps:.1f} cps"),
            ("hot spots found", f"{summary['hot_spots']}")]
    for s in summary["sources"]:
        rows.append((f"source {s['source']} ({s['depth_mm']:.0f} mm deep): nearest hot spot",
                     f"{s['nearest_hot_spot_mm']:.1f} mm (target 5 mm)"))
    rows.append(("pipeline speed", f"{summary['pipeline_fps']:.1f} frames/s (rendering excluded)"))
    for s, v in summary["latency_ms_mean"].items():
        rows.append((f"latency: {s}", f"{v:.1f} ms"))
    table = "\n".join(f"<tr><td>{html.escape(a)}</td><td>{html.escape(b)}</td></tr>"
                      for a, b in rows)
    figs = "\n".join(f"<figure><img src='data:image/png;base64,{b64}'>"
                     f"<figcaption>{html.escape(cap)}</figcaption></figure>"
                     for cap, b64 in _figures(res, summary))
    page = f"""<!doctype html><html><head><meta charset="utf-8">
<title>radioguide demo report</title>
<style>body{{font-family:sans-serif;max-width:900px;margin:2em auto;color:#222}}
td{{padding:3px 12px;border-bottom:1px solid #ddd}} figure{{margin:1.5em 0}}
img{{max-width:100%}} figcaption{{color:#555;font-size:0.9em}}</style></head><body>
<h1>radioguide demo: a scanning session on the phantom</h1>
<p>A stereo laparoscope watches the marked gamma probe sweep over the phantom's tissue, then
return to the places where its count rate was highest and circle them, as a surgeon follows the
probe's sound; two 99mTc sources are hidden under the tissue. The pipeline sees only the
images and the simulated counts (Poisson, one reading per frame) and runs tracking, stereo
surface, sensing point, gamma map and hot spots, the hot spots judged against a background
reading taken over normal tissue before the scan; the phantom's truth scores it. Source
positions are compared with the tissue surface point straight above each source.</p>
<table>{table}</table>
{figs}
</body></html>
"""
    write_text_atomic(path, page)
    return {k: v for k, v in summary.items() if not k.startswith("_")}

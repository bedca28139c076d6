"""Write the tracking study as a Markdown report with plots, the thesis's numbers beside ours."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from radioguide.utils.atomic import atomic_path, write_text_atomic  # noqa: E402
from radioguide.utils.jsonio import dumps_clean  # noqa: E402

__all__ = ["write_tracking_report"]

THESIS = {  # thesis ch. 3, Tables 3.1-3.3 (real laparoscope, OptiTrack ground truth)
    "tip_dots": "1.78 ± 0.81", "tip_vertices": "1.81 ± 0.80",
    "rot_dots": "0.05 ± 0.02", "rot_vertices": "0.06 ± 0.02",
    "projection": "0.22 ± 0.19 (max 1.90, min 0.00)",
    "roll": "360°", "pitch": "360°", "yaw": "8°–82° ∪ 188°–352° (blind ~16°)",
    "distance": "50–220", "rate_near": "100%", "rate_middle": "100%", "rate_far": "99.7%",
}


def _fmt(stat: dict[str, float], digits: int = 2) -> str:
    if not stat or stat.get("n", 0) == 0:
        return "n/a"
    return f"{stat['mean']:.{digits}f} ± {stat['std']:.{digits}f} (n = {stat['n']})"


def _ranges(angles: list[float], detected: list[bool], step: float) -> str:
    """Detected angle intervals, e.g. ``0°–80° ∪ 190°–350°``."""
    out, start = [], None
    for a, d in zip(angles, detected, strict=True):
        if d and start is None:
            start = a
        if not d and start is not None:
            out.append((start, a - step))
            start = None
    if start is not None:
        out.append((start, angles[-1]))
    if len(out) == 1 and out[0] == (angles[0], angles[-1]):
        return "360° (all tested)"
    return " ∪ ".join(f"{a:.0f}°–{b:.0f}°" for a, b in out) if out else "none"


def _end_on_rows(end_on: dict[str, Any]) -> list[str]:
    """Rows of the end-on table: undetected yaws, blind zone bounds, errors near end-on."""
    rows = []
    for centre, v in end_on.items():
        a = np.asarray(v["angles_deg"])
        hit = np.asarray(v["detected"], bool)
        step = float(a[1] - a[0]) if len(a) > 1 else 0.0
        missed = a[~hit]
        # the widest run of misses: the zone is at least as wide as the run, and narrower than
        # the gap between the detections on either side
        run, best = 0, 0
        for h in hit:
            run = 0 if h else run + 1
            best = max(best, run)
        zone = (f"{(best - 1) * step:.0f}–{(best + 1) * step:.0f}°" if best > 1
                else f"< {(best + 1) * step:.0f}°")
        err_tip = np.asarray(v["tip_mm"], float)[hit]
        err_axis = np.asarray(v["axis_deg"], float)[hit]
        worst = (f"{np.nanmax(err_tip):.1f} mm / {np.nanmax(err_axis):.1f}°" if hit.any()
                 else "—")
        where = ", ".join(f"{m:.0f}°" for m in missed) if len(missed) else "none"
        face = "tip towards the camera" if centre == "90" else "back face and cable towards it"
        rows.append(f"| {centre}° ({face}) | {a[0]:.0f}–{a[-1]:.0f}° by {step:.0f}° | {where} | "
                    f"{zone} | {worst} |")
    return rows


def _condition_rows(conditions: dict[str, Any] | None) -> list[str]:
    """The real-imaging-conditions section (issue 23's targets beside), or nothing."""
    if not conditions:
        return []
    bins = " / ".join(f"{lo:.0f}–{hi:.0f}" for lo, hi in conditions["bins_mm"])
    views = next(iter(conditions["by_condition"].values()))["views"]
    lines = [
        f"## Real imaging conditions (the phantom's degradations at {conditions['level']})", "",
        "Random working views with at least two lines of four features in view "
        f"({' / '.join(map(str, views))} per bin; "
        f"{' / '.join(map(str, conditions['left_out']))} drawn views left out), each tracked",
        "from scratch on the left image. Targets (issue 23): ≥ 99 % under each factor at",
        "moderate, ≥ 97 % under all of them, tip ≤ 0.5 mm, axis ≤ 0.5°, no wrong pose (more",
        "than 5 mm off with a quality above 0.5). docs/phantom.md describes each factor.",
        "A view that the grasper's jaws or blood leave with less than two lines of four",
        "features showing is tracked but not counted in the rate (\"covered\"; its poses count",
        "among the wrong ones).", "",
        f"| condition | detected {bins} mm | covered | tip (mm) | axis (deg) | wrong poses |",
        "| --- | --- | --- | --- | --- | --- |",
    ]
    for name, v in conditions["by_condition"].items():
        rates = " / ".join("—" if r != r else f"{100 * r:.0f} %" for r in v["rates"])
        tip = "—" if v["tip_mm"] != v["tip_mm"] else f"{v['tip_mm']:.2f}"
        axis = "—" if v["axis_deg"] != v["axis_deg"] else f"{v['axis_deg']:.2f}"
        covered = " / ".join(map(str, v.get("covered", [0] * len(v["rates"]))))
        lines.append(f"| {name.replace('_', ' ')} | {rates} | {covered} | {tip} | {axis} | "
                     f"{v['wrong']} |")
    return [*lines, ""]


def _plot_limits(limits: dict[str, Any], path: Path) -> None:
    fig, axes = plt.subplots(1, 4, figsize=(14, 2.8))
    axes[0].step(limits["distance_mm"], np.asarray(limits["distance_detected"], int), where="mid")
    axes[0].set(xlabel="camera to marker (mm)", ylabel="detected", ylim=(-0.1, 1.1))
    for ax, name in zip(axes[1:], ("roll", "pitch", "yaw"), strict=True):
        ax.step(limits[name]["angles_deg"], np.asarray(limits[name]["detected"], int), where="mid")
        ax.set(xlabel=f"{name} (deg) at 100 mm", ylim=(-0.1, 1.1))
    fig.tight_layout()
    with atomic_path(path) as tmp:
        fig.savefig(tmp, dpi=110, format="png")
    plt.close(fig)


def write_tracking_report(results: dict[str, Any], out: str | Path, config: dict[str, Any]
                          ) -> Path:
    """Write ``report.md``, ``results.json`` and ``limits.png`` into ``out``.

    Args:
        results: :attr:`radioguide.phantom.TrackingStudy.results`.
        out: Output folder.
        config: The study configuration (recorded in the report).

    Returns:
        The report's path.
    """
    folder = Path(out)
    folder.mkdir(parents=True, exist_ok=True)
    write_text_atomic(folder / "results.json", dumps_clean(
        {"config": config, "results": results}, indent=2) + "\n")
    lim = results["limits"]
    _plot_limits(lim, folder / "limits.png")
    pe = results["pose_error_100mm"]
    ax = results["ax_yb"]
    rates = results["detection_rates"]
    occ = results["occlusion"]
    proj = results["projection_error"]
    step = lim["roll"]["angles_deg"][1] - lim["roll"]["angles_deg"][0]
    dist_ok = [d for d, ok in zip(lim["distance_mm"], lim["distance_detected"], strict=True) if ok]
    dist_range = f"{min(dist_ok):.0f}–{max(dist_ok):.0f}" if dist_ok else "none"
    lines = [
        "# Tracking validation on the phantom (thesis ch. 3)",
        "",
        f"Images {config['width']} × {config['height']}, seed {config['seed']}. Ground truth is",
        "the phantom's exact pose; the thesis used a real laparoscope with OptiTrack, so its",
        "numbers include registration and hardware error that the phantom does not have.",
        "Tip error: distance between estimated and true front-face centre; axis error: angle",
        "between estimated and true probe axis.",
        "",
        "## Pose error at 100 mm (Table 3.1)",
        "",
        "| pattern | detected | tip error (mm) | axis error (deg) | thesis tip (mm) "
        "| thesis rotation (deg) |",
        "| --- | --- | --- | --- | --- | --- |",
    ]
    for name, tt, tr in (("dots", THESIS["tip_dots"], THESIS["rot_dots"]),
                         ("vertices", THESIS["tip_vertices"], THESIS["rot_vertices"]),
                         ("both", "—", "—")):
        v = pe[name]
        lines.append(f"| {name} | {v['detected']}/{v['of']} | {_fmt(v['tip_mm'])} | "
                     f"{_fmt(v['axis_deg'], 3)} | {tt} | {tr} |")
    lines += ["", "## External tracker protocol (Eq. 3.1 AX = YB, Eq. 3.2)", ""]
    if "error" in ax:
        lines.append(f"Not run: {ax['error']}.")
    else:
        lines += [
            f"Simulated OptiTrack (0.1 mm, 0.05° noise); registration on {ax['registration_poses']}"
            f" poses with `cv2.calibrateRobotWorldHandEye`, evaluation on "
            f"{ax['evaluation_poses']}. The estimate's roll is turned to the nearest multiple of",
            "90° first (the marker's symmetry), which moves neither tip nor axis.",
            "",
            "| relative pose error | ours | thesis (dual marker) | thesis (previous marker) |",
            "| --- | --- | --- | --- |",
            f"| translation (mm) | {_fmt(ax['translation_mm'])} | 1.78–1.81 | 2.53 ± 1.40 |",
            f"| rotation (deg) | {_fmt(ax['rotation_deg'], 3)} | 0.05–0.06 | 0.69 ± 0.33 |",
        ]
    lines += [
        "", "## Detection limits (Table 3.3)", "",
        "| axis | ours | thesis |", "| --- | --- | --- |",
        f"| roll | {_ranges(lim['roll']['angles_deg'], lim['roll']['detected'], step)} | "
        f"{THESIS['roll']} |",
        f"| pitch | {_ranges(lim['pitch']['angles_deg'], lim['pitch']['detected'], step)} | "
        f"{THESIS['pitch']} |",
        f"| yaw | {_ranges(lim['yaw']['angles_deg'], lim['yaw']['detected'], step)} | "
        f"{THESIS['yaw']} |",
        f"| distance to camera (mm) | {dist_range} | {THESIS['distance']} |",
        "", "![detection limits](limits.png)", "",
        "### End-on views (yaw at 100 mm, roll 0.4 rad; the thesis's blind zone: ~16°)", "",
        "| end-on at | swept | not detected | blind zone | worst tip / axis error detected |",
        "| --- | --- | --- | --- | --- |",
        *_end_on_rows(lim.get("end_on", {})),
        "",
        "## Detection rates", "", "| range (mm) | ours | thesis |", "| --- | --- | --- |",
    ]
    for name in ("near", "middle", "far"):
        r = rates[name]
        pct = 100.0 * r["detected"] / max(r["of"], 1)
        lines.append(f"| {name} {r['range_mm'][0]}–{r['range_mm'][1]} | {pct:.1f}% "
                     f"({r['detected']}/{r['of']}) | {THESIS['rate_' + name]} |")
    lines += [
        "", "## Occlusion (a red stripe across the marker and its green stripe)", "",
        "| | detected | tip error (mm) |", "| --- | --- | --- |",
    ]
    for name, v in occ.items():
        lines.append(f"| {name.replace('_', ' ')} | {v['detected']}/{v['of']} | "
                     f"{_fmt(v['tip_mm'])} |")
    lines += [
        "", "## Projection error: tip fixed, probe rotating (Table 3.2)", "",
        "| | ours | thesis |", "| --- | --- | --- |",
        f"| distance between consecutive tips (mm) | {_fmt(proj['tip_distance_mm'])}, "
        f"{proj['detected']}/{proj['frames']} frames detected | {THESIS['projection']} |", "",
    ]
    lines += _condition_rows(results.get("conditions"))
    report = folder / "report.md"
    write_text_atomic(report, "\n".join(lines))
    json.loads((folder / "results.json").read_text())  # written strictly: must parse back
    return report

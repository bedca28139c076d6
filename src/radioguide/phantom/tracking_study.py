"""The tracking validation study of thesis chapter 3 (Tables 3.1-3.3), run on the phantom.

Every number comes from rendering the phantom with a known probe pose and running
:class:`radioguide.tracking.ProbeTracker` on the image; nothing is assumed. Parts:

- pose error at 100 mm, for dots only, vertices only and both patterns (Table 3.1);
- the external-tracker protocol: simulated OptiTrack poses with noise, the AX = YB registration
  of thesis Eq. 3.1 (``cv2.calibrateRobotWorldHandEye``, 10 poses) and the relative-pose error
  of Eq. 3.2 over 50 poses;
- detection limits: a distance sweep and roll, pitch and yaw sweeps at 100 mm (Table 3.3);
- detection rates at near, middle and far range;
- occlusion by a stripe across the marker, with and without optical flow;
- the projection error: the tip held fixed while the probe rotates (Table 3.2);
- real imaging conditions (on by default; issue 23): detection rates, tip and axis error on
  random working views under each of the phantom's degradations at one severity and under all
  of them together (:mod:`radioguide.phantom.conditions`). The parts above use clean renders,
  as the thesis's tables compare a method, not a camera.

The marker's roll is known only up to its symmetry (a turn by two lines); where a full rotation
is compared (AX = YB) the estimate is first turned by the multiple of 90 degrees nearest the
truth, which changes neither the tip nor the axis.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import cv2
import numpy as np
from numpy.typing import NDArray

from radioguide.geometry.se3 import (
    axis_angle_to_matrix,
    invert_transform,
    make_transform,
    rotation_angle,
    rotation_z,
)
from radioguide.marker.design import MarkerDesign
from radioguide.phantom.conditions import BINS_MM, summarise, track_conditions, working_views
from radioguide.phantom.scenarios import camera_frame_pose, pose_in_view, wobble_poses
from radioguide.sim.degrade import FACTORS, SCENE_FACTORS
from radioguide.sim.motion import PoseRanges, random_poses
from radioguide.sim.render import Renderer
from radioguide.sim.scene import LaparoscopeConfig, Scene, SceneConfig
from radioguide.tracking.detect import DetectorParams
from radioguide.tracking.result import TrackResult
from radioguide.tracking.tracker import ProbeTracker

__all__ = ["TrackingStudy", "TrackingStudyConfig", "align_roll", "pose_errors"]

PATTERNS = {"dots": DetectorParams(use_vertices=False),
            "vertices": DetectorParams(use_dots=False),
            "both": DetectorParams()}


@dataclass(frozen=True)
class TrackingStudyConfig:
    """Size of the study.

    Attributes:
        seed: Scene and pose seed.
        width: Image width, px.
        height: Image height, px.
        n_pose: Poses for the pose-error table (the AX = YB protocol uses 10 + 50 of them).
        n_rate: Poses per range for the detection rates.
        sweep_step_deg: Step of the roll, pitch and yaw sweeps.
        end_on_step_deg: Step of the fine yaw sweeps around the two end-on views.
        end_on_span_deg: How far those sweeps reach either side of end-on.
        distance_step_mm: Step of the distance sweep.
        n_sequence: Frames of the occlusion and projection-error sequences.
        conditions: Run the real-imaging-conditions part.
        n_conditions: Views per distance bin in it.
        condition_level: The severity of each factor there (``"mild"``, ``"moderate"``,
            ``"severe"``).
    """

    seed: int = 0
    width: int = 1280
    height: int = 1024
    n_pose: int = 60
    n_rate: int = 40
    sweep_step_deg: float = 10.0
    end_on_step_deg: float = 2.0
    end_on_span_deg: float = 20.0
    distance_step_mm: float = 10.0
    n_sequence: int = 30
    conditions: bool = True
    n_conditions: int = 6
    condition_level: str = "moderate"

    @classmethod
    def quick(cls) -> TrackingStudyConfig:
        """A small study for tests and smoke runs."""
        return cls(width=640, height=512, n_pose=12, n_rate=6, sweep_step_deg=60.0,
                   end_on_step_deg=10.0, end_on_span_deg=10.0, distance_step_mm=60.0,
                   n_sequence=6, n_conditions=1)


def pose_errors(T_est: NDArray[np.float64], T_true: NDArray[np.float64]) -> tuple[float, float]:
    """Tip translation error (mm) and axis direction error (degrees)."""
    tip = float(np.linalg.norm(T_est[:3, 3] - T_true[:3, 3]))
    cos = float(np.clip(T_est[:3, 2] @ T_true[:3, 2], -1.0, 1.0))
    return tip, float(np.degrees(np.arccos(cos)))


def align_roll(T_est: NDArray[np.float64], T_true: NDArray[np.float64], symmetry: int = 4
               ) -> NDArray[np.float64]:
    """Turn the estimate about the probe axis by the symmetry step nearest the truth."""
    best, best_angle = T_est, np.inf
    for k in range(symmetry):
        T = T_est.copy()
        T[:3, :3] = T_est[:3, :3] @ rotation_z(2 * np.pi * k / symmetry)
        ang = rotation_angle(T[:3, :3].T @ T_true[:3, :3])
        if ang < best_angle:
            best, best_angle = T, ang
    return best


def _mean_std(values: list[float]) -> dict[str, float]:
    a = np.asarray(values, dtype=np.float64)
    if a.size == 0:
        return {"mean": float("nan"), "std": float("nan"), "n": 0}
    return {"mean": float(a.mean()), "std": float(a.std()), "n": int(a.size),
            "max": float(a.max()), "min": float(a.min())}


@dataclass
class TrackingStudy:
    """Runs the study; results land in :attr:`results` (plain, JSON-ready values)."""

    config: TrackingStudyConfig = field(default_factory=TrackingStudyConfig)
    results: dict[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        cfg = self.config
        lap = LaparoscopeConfig(width=cfg.width, height=cfg.height)
        self.scene = Scene(SceneConfig(seed=cfg.seed, probe_variant="marker", laparoscope=lap))
        self.renderer = Renderer(self.scene)
        self.design = MarkerDesign.for_working_range()
        self.camera = self.scene.rig.left
        self._frame = 0

    def _render(self, pose: Any) -> tuple[NDArray[np.uint8], NDArray[np.float64]]:
        self._frame += 1
        f = self.renderer.render_frame(pose, seed=self.config.seed * 100003 + self._frame)
        return f.left.rgb, f.truth.T_cam_probe

    def _track(self, rgb: NDArray[np.uint8], params: DetectorParams | None = None) -> TrackResult:
        return ProbeTracker(self.camera, self.design, params, use_optical_flow=False).process(rgb)

    def run(self, progress: Callable[[str], None] | None = None) -> dict[str, Any]:
        """Run every part; returns :attr:`results`."""
        steps = [("pose error", self._pose_error), ("detection limits", self._limits),
                 ("detection rates", self._rates), ("occlusion", self._occlusion),
                 ("projection error", self._projection)]
        if self.config.conditions:
            steps.append(("imaging conditions", self._conditions))
        for name, fn in steps:
            if progress is not None:
                progress(name)
            fn()
        return self.results

    def _pose_error(self) -> None:
        rng = np.random.default_rng([self.config.seed, 1])
        per: dict[str, dict[str, list[float]]] = {k: {"tip": [], "axis": []} for k in PATTERNS}
        pairs: list[tuple[NDArray, NDArray]] = []
        n = self.config.n_pose
        for _ in range(n):
            T_true = camera_frame_pose(rng.uniform(95, 105), roll=rng.uniform(0, 2 * np.pi),
                                       pitch=rng.uniform(0, 2 * np.pi),
                                       yaw=np.deg2rad(rng.uniform(-40, 40)),
                                       offset=(rng.normal(0, 5), rng.normal(0, 5)))
            rgb, T_true = self._render(pose_in_view(self.scene, T_true))
            for name, params in PATTERNS.items():
                res = self._track(rgb, params)
                if res.detected:
                    tip, ang = pose_errors(res.T_cam_probe, T_true)
                    per[name]["tip"].append(tip)
                    per[name]["axis"].append(ang)
                    if name == "both":
                        pairs.append((res.T_cam_probe, T_true))
        self.results["pose_error_100mm"] = {
            name: {"detected": len(v["tip"]), "of": n, "tip_mm": _mean_std(v["tip"]),
                   "axis_deg": _mean_std(v["axis"])} for name, v in per.items()}
        self.results["ax_yb"] = self._ax_yb(pairs, rng)

    def _ax_yb(self, pairs: list[tuple[NDArray, NDArray]], rng: np.random.Generator
               ) -> dict[str, Any]:
        """Thesis Eq. 3.1-3.2 with simulated OptiTrack poses (0.1 mm, 0.05 deg noise)."""
        n_reg = 10
        if len(pairs) < n_reg + 3:
            return {"error": f"only {len(pairs)} detected poses"}
        X_true = make_transform(axis_angle_to_matrix([0.3, -0.2, 0.1]), [5.0, 25.0, -60.0])
        Y_true = make_transform(axis_angle_to_matrix([0.2, 2.8, -0.1]), [200.0, -300.0, 1500.0])
        A, B = [], []
        for T_est, T_true in pairs:
            B_true = invert_transform(Y_true) @ T_true @ X_true  # optical sensors in OptiTrack
            noise = make_transform(axis_angle_to_matrix(rng.normal(0, np.deg2rad(0.05), 3)),
                                   rng.normal(0, 0.1, 3))
            A.append(align_roll(T_est, T_true))
            B.append(B_true @ noise)
        R_b2w, t_b2w, R_g2c, t_g2c = cv2.calibrateRobotWorldHandEye(
            [a[:3, :3] for a in A[:n_reg]], [a[:3, 3] for a in A[:n_reg]],
            [b[:3, :3] for b in B[:n_reg]], [b[:3, 3] for b in B[:n_reg]])
        X = make_transform(R_b2w, t_b2w.ravel())
        Y = make_transform(R_g2c, t_g2c.ravel())
        trans, rot = [], []
        for a, b in zip(A[n_reg:], B[n_reg:], strict=True):
            rel = invert_transform(X) @ invert_transform(a) @ Y @ b  # Eq. 3.2, ideally I
            trans.append(float(np.linalg.norm(rel[:3, 3])))
            rot.append(float(np.degrees(rotation_angle(rel[:3, :3]))))
        return {"registration_poses": n_reg, "evaluation_poses": len(trans),
                "translation_mm": _mean_std(trans), "rotation_deg": _mean_std(rot),
                "X_translation_error_mm": float(np.linalg.norm(X[:3, 3] - X_true[:3, 3]))}

    def _limits(self) -> None:
        cfg = self.config
        dist = np.arange(30.0, 300.0 + 1e-9, cfg.distance_step_mm)
        det_d = [self._track(self._render(pose_in_view(
            self.scene, camera_frame_pose(d, roll=0.4)))[0]).detected for d in dist]
        angles = np.arange(0.0, 360.0, cfg.sweep_step_deg)
        sweeps = {}
        for name in ("roll", "pitch", "yaw"):
            found = []
            for a in angles:
                kw = {"roll": 0.4, name: np.deg2rad(a)} if name != "roll" else {
                    "roll": np.deg2rad(a)}
                T = camera_frame_pose(100.0, **kw)
                found.append(self._track(self._render(pose_in_view(self.scene, T))[0]).detected)
            sweeps[name] = {"angles_deg": angles.tolist(), "detected": found}
        end_on = {}
        for centre in (90.0, 270.0):  # the tip towards the camera, then away from it
            span, fine = cfg.end_on_span_deg, cfg.end_on_step_deg
            yaws = centre + np.arange(-span, span + 1e-9, fine)
            found, tip, axis = [], [], []
            for a in yaws:
                rgb, T_true = self._render(pose_in_view(
                    self.scene, camera_frame_pose(100.0, roll=0.4, yaw=np.deg2rad(a))))
                res = self._track(rgb)
                e = pose_errors(res.T_cam_probe, T_true) if res.detected else (np.nan, np.nan)
                found.append(res.detected)
                tip.append(e[0])
                axis.append(e[1])
            end_on[f"{centre:.0f}"] = {"angles_deg": yaws.tolist(), "detected": found,
                                       "tip_mm": tip, "axis_deg": axis}
        self.results["limits"] = {"distance_mm": dist.tolist(), "distance_detected": det_d,
                                  **sweeps, "end_on": end_on}

    def _rates(self) -> None:
        rng = np.random.default_rng([self.config.seed, 2])
        rates = {}
        for name, (lo, hi) in (("near", (50, 100)), ("middle", (100, 150)), ("far", (150, 220))):
            poses = random_poses(self.scene, self.config.n_rate, rng,
                                 PoseRanges(camera_distance_mm=(lo, hi)))
            hits = [self._track(self._render(p)[0]).detected for p in poses]
            rates[name] = {"range_mm": [lo, hi], "detected": int(sum(hits)), "of": len(hits)}
        self.results["detection_rates"] = rates

    def _occlusion(self) -> None:
        seq = wobble_poses(self.config.n_sequence, 20.0,
                           np.random.default_rng([self.config.seed, 3]))
        frames = [self._render(pose_in_view(self.scene, T)) for T in seq]
        out = {}
        for flow in (False, True):
            tracker = ProbeTracker(self.camera, self.design, use_optical_flow=flow)
            hits, errs = 0, []
            for k, (rgb, T_true) in enumerate(frames):
                img = rgb.copy()
                if k > 0:  # a red stripe hides the middle of the marker and the green stripe
                    tip_px = self.camera.project(T_true[:3, 3])
                    centre = self.camera.project(T_true[:3, :3] @ [0, 0, -12.0] + T_true[:3, 3])
                    cv2.line(img, tuple(np.round(tip_px).astype(int)),
                             tuple(np.round(centre).astype(int)), (200, 30, 30),
                             thickness=max(4, int(0.04 * self.config.width)))
                res = tracker.process(img)
                if res.detected and k > 0:
                    hits += 1
                    errs.append(pose_errors(res.T_cam_probe, T_true)[0])
            out["with_optical_flow" if flow else "without_optical_flow"] = {
                "detected": hits, "of": len(frames) - 1, "tip_mm": _mean_std(errs)}
        self.results["occlusion"] = out

    def _projection(self) -> None:
        seq = wobble_poses(self.config.n_sequence, 45.0,
                           np.random.default_rng([self.config.seed, 4]), fixed_tip=True)
        tips = []
        for T in seq:
            rgb, _ = self._render(pose_in_view(self.scene, T))
            res = self._track(rgb)
            tips.append(res.tip_mm if res.detected else None)
        # the tip is fixed: distance between the estimated tips of consecutive detected frames
        dists = [float(np.linalg.norm(a - b)) for a, b in zip(tips[:-1], tips[1:], strict=True)
                 if a is not None and b is not None]
        self.results["projection_error"] = {"frames": len(tips),
                                            "detected": sum(t is not None for t in tips),
                                            "tip_distance_mm": _mean_std(dists)}

    def _conditions(self) -> None:
        cfg = self.config
        views, left_out = working_views(self.scene, self.design, cfg.n_conditions, cfg.seed)
        conditions = [("clean", "off"), *((f, cfg.condition_level)
                                          for f in (*FACTORS, *SCENE_FACTORS)),
                      ("all", cfg.condition_level)]
        found = track_conditions(self.scene, self.design, views, conditions)
        self.results["conditions"] = {
            "level": cfg.condition_level, "bins_mm": [list(b) for b in BINS_MM],
            "left_out": left_out,
            "by_condition": {name: summarise(found[(name, level)])
                             for name, level in conditions}}

import cv2
import numpy as np

from radioguide.marker import MarkerDesign
from radioguide.sim import Renderer, Scene, SceneConfig, random_poses
from radioguide.sim.motion import PoseRanges
from radioguide.tracking.detect import detect_features
from radioguide.tracking.pose import dot_centroid_offsets, facing_cosines


def test_dot_centres_at_near_range_match_the_projected_centroids():
    """At 50-60 mm dots are 15-30 px wide: each detection is its dot's image centroid."""
    scene = Scene(SceneConfig(seed=5, probe_variant="marker"))
    renderer, design, cam = Renderer(scene), MarkerDesign.for_working_range(), scene.rig.left
    poses = random_poses(scene, 3, np.random.default_rng(4),
                         PoseRanges(camera_distance_mm=(50.0, 60.0)))
    residuals = []
    for i, pose in enumerate(poses):
        frame = renderer.render_frame(pose, seed=i)
        T = frame.truth.T_cam_probe
        det = detect_features(frame.left.rgb)
        model = design.points("dot")
        rvec = cv2.Rodrigues(T[:3, :3])[0].ravel()
        model = model[facing_cosines(model, rvec, T[:3, 3]) > 0.2]
        expected = cam.project(model @ T[:3, :3].T + T[:3, 3]) + dot_centroid_offsets(
            cam, design, rvec, T[:3, 3], model)
        if len(det.dots) == 0:
            continue
        d = np.linalg.norm(det.dots[:, None] - expected[None], axis=2)
        residuals.extend(d.min(1)[d.min(1) < 3.0])  # detections of visible dots
    assert len(residuals) >= 15
    assert np.median(residuals) < 0.2 and np.percentile(residuals, 90) < 0.4

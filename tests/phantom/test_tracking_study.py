import json

import numpy as np

from radioguide.geometry import axis_angle_to_matrix, make_transform, rotation_z
from radioguide.phantom import TrackingStudy, TrackingStudyConfig
from radioguide.phantom.scenarios import camera_frame_pose, wobble_poses
from radioguide.phantom.tracking_report import write_tracking_report
from radioguide.phantom.tracking_study import align_roll, pose_errors


def test_camera_frame_pose_puts_the_marker_on_the_optical_axis():
    T = camera_frame_pose(120.0, roll=0.3, pitch=1.0, yaw=0.2, marker_centre_mm=16.0)
    centre = T[:3, :3] @ [0, 0, -16.0] + T[:3, 3]
    np.testing.assert_allclose(centre, [0, 0, 120.0], atol=1e-9)
    side = camera_frame_pose(100.0)
    np.testing.assert_allclose(side[:3, 2], [1.0, 0, 0], atol=1e-12)  # axis across the image
    end_on = camera_frame_pose(100.0, yaw=np.pi / 2)
    assert abs(abs(end_on[2, 2]) - 1.0) < 1e-12  # yaw 90 deg: along the optical axis


def test_projection_protocol_pivots_about_the_tip():
    poses = wobble_poses(8, 45.0, np.random.default_rng(0), fixed_tip=True)
    tips = np.array([T[:3, 3] for T in poses])
    np.testing.assert_allclose(tips, np.repeat(tips[:1], len(tips), axis=0), atol=1e-12)
    axes = np.array([T[:3, 2] for T in poses])
    assert np.degrees(np.arccos(np.clip(axes @ axes[0], -1, 1))).max() > 20  # it does rotate
    free = wobble_poses(8, 45.0, np.random.default_rng(0))
    moved = [np.linalg.norm(T[:3, 3] - free[0][:3, 3]) for T in free]
    assert max(moved) > 5  # about the marker centre the tip moves


def test_align_roll_and_errors():
    T = make_transform(axis_angle_to_matrix([0.2, -0.4, 1.0]), [3.0, 4.0, 100.0])
    turned = T.copy()
    turned[:3, :3] = T[:3, :3] @ rotation_z(np.pi / 2)
    np.testing.assert_allclose(align_roll(turned, T), T, atol=1e-12)
    assert pose_errors(turned, T) == (0.0, 0.0)  # roll changes neither the tip nor the axis


def test_quick_study_writes_a_report(tmp_path):
    study = TrackingStudy(TrackingStudyConfig.quick())
    results = study.run()
    path = write_tracking_report(results, tmp_path, {"width": 640, "height": 512, "seed": 0})
    text = path.read_text()
    for heading in ("Pose error at 100 mm", "AX = YB", "Detection limits", "Detection rates",
                    "Occlusion", "Projection error", "Real imaging conditions"):
        assert heading in text
    assert "1.78 ± 0.81" in text  # the thesis's number is beside ours
    data = json.loads((tmp_path / "results.json").read_text())
    both = data["results"]["pose_error_100mm"]["both"]
    assert both["of"] == 12 and both["detected"] >= 1
    if both["detected"]:
        assert both["tip_mm"]["mean"] < 3.0
    assert (tmp_path / "limits.png").stat().st_size > 1000
    end_on = data["results"]["limits"]["end_on"]
    assert set(end_on) == {"90", "270"} and end_on["90"]["angles_deg"] == [80.0, 90.0, 100.0]
    assert "End-on views" in text and "| 90° (tip towards the camera) | 80–100° by 10° |" in text
    # on by default: every factor at moderate and all together, one view per distance bin
    cond = data["results"]["conditions"]
    assert cond["level"] == "moderate"
    assert set(cond["by_condition"]) >= {"clean", "glare", "motion_blur", "seam", "all"}
    clean = cond["by_condition"]["clean"]
    assert clean["views"] == [1, 1, 1] and sum(clean["detected"]) >= 2
    assert clean["covered"] == [0, 0, 0]  # nothing over the strip: every view counted
    jaws = cond["by_condition"]["jaws"]
    assert [v + c for v, c in zip(jaws["views"], jaws["covered"], strict=True)] == [1, 1, 1]
    assert "| motion blur |" in text and "covered" in text


def test_end_on_rows_bound_the_blind_zone():
    from radioguide.phantom.tracking_report import _end_on_rows

    hit = [True, True, False, False, False, True, True]
    row = _end_on_rows({"270": {"angles_deg": [264.0, 266, 268, 270, 272, 274, 276],
                                "detected": hit, "tip_mm": [0.1, 0.5, 0, 0, 0, 2.0, 0.2],
                                "axis_deg": [0.2, 1.0, 0, 0, 0, 3.5, 0.3]}})[0]
    assert "268°, 270°, 272°" in row and "| 4–8° |" in row and "2.0 mm / 3.5°" in row


def test_the_conditions_can_be_left_out(monkeypatch):
    from dataclasses import replace

    ran = []
    for part in ("_pose_error", "_limits", "_rates", "_occlusion", "_projection",
                 "_conditions"):
        monkeypatch.setattr(TrackingStudy, part, lambda self, name=part: ran.append(name))
    TrackingStudy(replace(TrackingStudyConfig.quick(), conditions=False)).run()
    assert "_conditions" not in ran and len(ran) == 5
    TrackingStudy(TrackingStudyConfig.quick()).run()
    assert ran[-1] == "_conditions"

"""The views and figures of the real-imaging-conditions study."""

import math

import numpy as np

from radioguide.marker import MarkerDesign
from radioguide.phantom.conditions import ConditionResult, degradations_for, summarise
from radioguide.phantom.scenarios import camera_frame_pose, marker_in_view, pose_in_view
from radioguide.sim import LaparoscopeConfig, Renderer, Scene, SceneConfig, kernels


def test_marker_in_view_needs_two_lines_of_four_inside_the_image():
    scene = Scene(SceneConfig(seed=0, probe_variant="marker",
                              laparoscope=LaparoscopeConfig(width=640, height=512)))
    renderer, design = Renderer(scene), MarkerDesign.for_working_range()
    whole = renderer.render_frame(pose_in_view(scene, camera_frame_pose(100.0, roll=0.4)), seed=0)
    assert marker_in_view(design, whole, scene.rig.left)
    # the marker's centre 90 mm to the side at 100 mm: 411 px off the centre (f = 457 px)
    beside = renderer.render_frame(pose_in_view(
        scene, camera_frame_pose(100.0, roll=0.4, offset=(90.0, 0.0))), seed=0)
    assert not marker_in_view(design, beside, scene.rig.left)
    # end-on, the lines face sideways: no line's features face the camera within 70 degrees
    end_on = renderer.render_frame(pose_in_view(
        scene, camera_frame_pose(100.0, yaw=math.pi / 2)), seed=0)
    assert not marker_in_view(design, end_on, scene.rig.left)
    # what lies over the strip hides its features: all of the probe's body hidden, none show
    body = whole.left.part == kernels.PART_PROBE_BODY
    assert not marker_in_view(design, whole, scene.rig.left, hidden=body)
    assert marker_in_view(design, whole, scene.rig.left, hidden=np.zeros_like(body))


def test_summarise_counts_rates_medians_and_wrong_poses():
    rows = [ConditionResult(0, True, 0.2, 0.1, 0.9), ConditionResult(0, False, math.nan,
                                                                     math.nan, 0.0),
            ConditionResult(1, True, 6.0, 4.0, 0.6),  # wrong: 6 mm off, reported at 0.6
            ConditionResult(1, True, 7.0, 5.0, 0.4),  # far off, but reported as doubtful
            ConditionResult(2, True, 0.4, 0.3, 0.8)]
    s = summarise(rows)
    assert s["views"] == [2, 2, 1] and s["detected"] == [1, 2, 1]
    assert s["rates"] == [0.5, 1.0, 1.0]
    assert s["tip_mm"] == np.median([0.2, 6.0, 7.0, 0.4]) and s["wrong"] == 1
    empty = summarise([])
    assert all(math.isnan(r) for r in empty["rates"]) and math.isnan(empty["tip_mm"])
    # views the occluders leave with too little of the marker: not in the rate, nor in the
    # medians, but a wrong pose there is still counted
    covered = [*rows, ConditionResult(0, False, math.nan, math.nan, 0.0, in_view=False),
               ConditionResult(2, True, 9.0, 6.0, 0.7, in_view=False)]
    c = summarise(covered)
    assert c["rates"] == s["rates"] and c["tip_mm"] == s["tip_mm"]
    assert c["covered"] == [1, 0, 1] and s["covered"] == [0, 0, 0] and c["wrong"] == 2


def test_conditions_name_their_degradations():
    assert degradations_for("clean", "off", 3).motion_blur == 0.0
    only = degradations_for("glare", "moderate", 3)
    assert only.glare > 0 and only.motion_blur == 0.0 and only.seed == 3
    every = degradations_for("all", "mild", 3)
    assert every.glare == every.seam == every.motion_blur > 0

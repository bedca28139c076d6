"""Rows of a line's features counted from their gaps."""

import numpy as np

from radioguide.tracking.lines import _gap_steps, axis_direction, group_lines


def test_a_long_gap_under_perspective_counts_its_rows():
    # a row's spacing grows from 15 to 23 px along the line (perspective); the jaws hide rows
    # 3-7, so rows 0, 1, 2, 8, 9 are seen, as on a phantom view
    spacing = np.linspace(15.0, 23.0, 9)
    along = np.concatenate([[0.0], np.cumsum(spacing)])
    seen = [0, 1, 2, 8, 9]
    gaps = np.diff(along[seen])
    assert _gap_steps(gaps).tolist() == [1, 1, 6, 1]
    # one missed feature among regular ones is two rows
    assert _gap_steps(np.array([15.0, 15.5, 32.0, 16.5, 17.0])).tolist() == [1, 1, 2, 1, 1]


def test_group_lines_reads_the_rows_of_an_occluded_line():
    spacing = np.linspace(15.0, 23.0, 9)
    along = np.concatenate([[0.0], np.cumsum(spacing)])
    direction = np.array([0.8, 0.6])
    points = np.array([100.0, 50.0]) + along[[0, 1, 2, 8, 9], None] * direction
    axis = axis_direction([points])
    (line,) = group_lines(points, "vertex", axis, points.mean(0))
    assert (line.steps - line.steps.min()).tolist() in ([0, 1, 2, 8, 9], [0, 1, 7, 8, 9])

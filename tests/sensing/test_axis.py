"""Probe axis from the laser-off RGB image, and the public axis-file format."""

import numpy as np
import pytest

from radioguide.errors import DataError
from radioguide.sensing.axis import (
    axis_points,
    dark_probe_mask,
    order_axis_points,
    read_axis_file,
    write_axis_file,
)
from radioguide.sim.export import axis_annotation


@pytest.fixture(scope="module")
def plain_frames(plain_views):
    """The first ten of the shared views."""
    scene, frames = plain_views
    return scene, frames[:10]


def _true_axis(scene, frame):
    return axis_annotation(frame.truth.T_cam_probe, scene.rig.left.K, scene.rig.left.dist,
                           scene.probe.length_mm)


def test_classical_axis_on_the_phantom(plain_frames):
    """Measured: with the edge bisector the dark-probe segmenter's axis is within 2 px on 7 of
    these 10 frames (6 with PCA alone); where the cable or grasper joins the blob it is not."""
    scene, frames = plain_frames
    good = 0
    for f in frames:
        pts = axis_points(dark_probe_mask(f.left.rgb))
        assert pts.shape == (50, 2)
        true = _true_axis(scene, f)
        d = (true[-1] - true[0]) / np.linalg.norm(true[-1] - true[0])
        off_axis = np.abs((pts - true[0]) @ np.array([-d[1], d[0]]))
        if np.nanmax(off_axis) < 2.0:
            good += 1
            assert np.linalg.norm(pts[-1] - true[-1]) < np.linalg.norm(pts[0] - true[-1])
    assert good >= 7


def test_public_format_round_trips_and_orders(tmp_path, plain_frames):
    scene, frames = plain_frames
    true = _true_axis(scene, frames[0])
    shuffled = true[np.random.default_rng(0).permutation(50)]
    write_axis_file(tmp_path / "00000.txt", shuffled)
    first = (tmp_path / "00000.txt").read_text().splitlines()[0].split()
    assert float(first[0]) == pytest.approx(shuffled[0, 1], abs=1e-3)  # row first
    back = read_axis_file(tmp_path / "00000.txt", 640, 512)
    assert np.allclose(back, order_axis_points(true, 640, 512), atol=1e-3)
    (tmp_path / "short.txt").write_text("".join(f"{y} {x}\n" for x, y in true[:49]))
    with pytest.raises(DataError, match="49 axis points, expected 50"):
        read_axis_file(tmp_path / "short.txt", 640, 512)
    (tmp_path / "out.txt").write_text("".join(f"{y} {x + 1000}\n" for x, y in true))
    with pytest.raises(DataError, match=r"out.txt:1: point .* outside"):
        read_axis_file(tmp_path / "out.txt", 640, 512)
    (tmp_path / "nan.txt").write_text("nan 3\n" + "1 1\n" * 49)
    with pytest.raises(DataError, match="nan.txt:1"):
        read_axis_file(tmp_path / "nan.txt", 640, 512)
    assert np.isnan(axis_points(np.zeros((64, 64), bool))).all()

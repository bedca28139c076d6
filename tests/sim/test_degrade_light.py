"""Cast shadows and dark tissue beside the probe: where they fall, against brute force."""

from dataclasses import replace

import numpy as np
import pytest

from radioguide.sim import LaparoscopeConfig, Renderer, Scene, SceneConfig, kernels, random_poses
from radioguide.sim import degrade_light as light
from radioguide.sim.degrade import Degradations, Degrader


def test_segment_cylinder_test_matches_sampling():
    """``_blocked`` against points sampled every 0.01 of each segment, inside the capped
    cylinder or not, over random segments and a tilted, offset cylinder."""
    rng = np.random.default_rng(0)
    R = np.linalg.qr(rng.normal(size=(3, 3)))[0]
    record = np.zeros(22)
    record[0:9] = R.ravel()  # world -> local, as ProbeModel.cylinders stores it
    record[9:12] = (3.0, -2.0, 5.0)
    record[12:15] = (4.0, -20.0, 10.0)
    points = rng.uniform(-30, 30, (400, 3))
    lamp = np.array([1.0, 2.0, 40.0])
    got = light._blocked(points, lamp, record)
    t = np.linspace(0.0, 1.0, 101)[1:]
    samples = points[:, None] + t[None, :, None] * (lamp - points)[:, None]
    local = (samples - record[9:12]) @ R.T
    inside = (np.hypot(local[..., 0], local[..., 1]) <= 4.0) & (local[..., 2] >= -20.0) \
        & (local[..., 2] <= 10.0)
    expected = inside.any(axis=1)
    assert 20 < expected.sum() < 380  # both cases occur
    assert (got != expected).sum() <= 2  # a segment only grazing it may fall between samples


@pytest.fixture(scope="module")
def plain_view():
    scene = Scene(replace(SceneConfig(seed=2, probe_variant="plain"),
                          laparoscope=LaparoscopeConfig(width=320, height=256)))
    pose = random_poses(scene, 1, np.random.default_rng(4))[0]
    return scene, Renderer(scene).render_frame(pose, seed=0)


@pytest.mark.parametrize("factor", ["shadow", "dark_surround"])
def test_only_tissue_darkens_and_more_when_severe(plain_view, factor):
    scene, frame = plain_view
    clean = frame.left.rgb.astype(int)
    tissue = frame.left.part == kernels.PART_TISSUE
    darker = {}
    for level in ("mild", "severe"):
        out = Degrader(scene, Degradations.only(factor, level, seed=1)).apply(frame, "left", 0)
        diff = out.astype(int) - clean
        assert np.abs(diff[~tissue]).max() == 0  # the instruments are untouched
        assert diff.max() <= 0  # light is taken away, never added
        darker[level] = (diff.sum(axis=2) < -6) & tissue
    assert darker["mild"].sum() > 20
    assert darker["severe"].sum() > darker["mild"].sum()


def test_dark_surround_lies_along_one_side(plain_view):
    scene, frame = plain_view
    out = Degrader(scene, Degradations.only("dark_surround", "moderate", seed=3)).apply(
        frame, "left", 0)
    dark = (out.astype(int) - frame.left.rgb).sum(axis=2) < -20
    body = (frame.left.part == kernels.PART_PROBE_BODY) | (frame.left.part ==
                                                          kernels.PART_PROBE_FACE)
    ys, xs = np.nonzero(body)
    centre = np.array([xs.mean(), ys.mean()])
    _, _, vt = np.linalg.svd(np.column_stack([xs, ys]) - centre, full_matrices=False)
    normal = vt[1]
    dy, dx = np.nonzero(dark)
    side = (np.column_stack([dx, dy]) - centre) @ normal
    assert dark.sum() > 50
    assert max((side > 0).mean(), (side < 0).mean()) > 0.9

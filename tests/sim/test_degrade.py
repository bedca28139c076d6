"""The degradation model: each factor where and as strong as it says, seeded, switchable."""

from dataclasses import replace

import cv2
import numpy as np
import pytest

from radioguide.errors import ConfigError, DataError
from radioguide.sim import LaparoscopeConfig, PoseRanges, Renderer, Scene, SceneConfig, kernels
from radioguide.sim import degrade_ops as ops
from radioguide.sim.contact_sheet import side_on_pose
from radioguide.sim.degrade import FACTORS, SEVERITY, Background, Degradations, Degrader

LEVELS = ("mild", "moderate", "severe")


@pytest.fixture(scope="module")
def view():
    """A side-on 320 x 256 view of the marker probe about 90 mm away."""
    cfg = replace(SceneConfig(seed=2, probe_variant="marker"),
                  laparoscope=LaparoscopeConfig(width=320, height=256))
    scene = Scene(cfg)
    pose = side_on_pose(scene, np.random.default_rng(2),
                        PoseRanges(camera_distance_mm=(80.0, 100.0), image_margin=0.25))
    return scene, Renderer(scene).render_frame(pose, seed=2)


def _apply(scene, frame, **kwargs):
    return Degrader(scene, Degradations(**kwargs)).apply(frame, "left", 0)


def test_severities_are_checked_and_named():
    assert Degradations.only("haze", "moderate").haze == pytest.approx(2 / 3)
    assert all(v == 1.0 for k, v in Degradations.all_at("severe").to_dict().items()
               if k in FACTORS)
    assert Degradations.only("noise", 0.2).active == ["noise"]
    with pytest.raises(ConfigError, match="severity"):
        Degradations(glare=1.5)
    with pytest.raises(ConfigError, match="unknown degradation"):
        Degradations.only("rain", "mild")
    with pytest.raises(ConfigError, match="unknown severity"):
        Degradations.only("haze", "extreme")


def test_off_is_the_render_and_every_factor_changes_it(view):
    scene, frame = view
    assert np.array_equal(_apply(scene, frame), frame.left.rgb)
    for name in FACTORS:
        out = _apply(scene, frame, **{name: SEVERITY["severe"]})
        assert out.shape == frame.left.rgb.shape and out.dtype == np.uint8
        assert np.abs(out.astype(int) - frame.left.rgb).mean() > 0.05, name


def test_the_strip_is_where_the_render_put_it(tmp_path):
    """A pure red strip: the pixels the model finds from depth and pose are the red ones."""
    red = np.zeros((64, 256, 3), np.uint8)
    red[..., 2] = 255
    cv2.imwrite(str(tmp_path / "red.png"), red)
    cfg = replace(SceneConfig(seed=2, probe_variant="marker",
                              marker_texture_path=str(tmp_path / "red.png"),
                              marker_z_near_mm=6.0, marker_z_far_mm=24.0),
                  laparoscope=LaparoscopeConfig(width=320, height=256))
    scene = Scene(cfg)
    pose = side_on_pose(scene, np.random.default_rng(2),
                        PoseRanges(camera_distance_mm=(80.0, 100.0), image_margin=0.25))
    frame = Renderer(scene).render_frame(pose, seed=2)
    rgb = frame.left.rgb.astype(int)
    is_red = ((rgb[..., 0] > rgb[..., 1] + 40) & (rgb[..., 0] > rgb[..., 2] + 40)
              & (frame.left.part == kernels.PART_PROBE_BODY))
    geo = ops.ProbeGeometry.of(frame.left.depth, frame.left.part, scene.rig.left,
                               frame.truth.T_cam_probe, scene.probe.radius_mm, (6.0, 24.0))
    overlap = (geo.marker & is_red).sum() / (geo.marker | is_red).sum()
    assert is_red.sum() > 300 and overlap > 0.9


def test_strip_factors_stay_on_the_probe(view):
    scene, frame = view
    near_probe = cv2.dilate((frame.left.part != kernels.PART_TISSUE).astype(np.uint8),
                            np.ones((9, 9), np.uint8)) > 0
    for name in ("paper", "print_blur", "glare", "fluid", "jaws"):
        out = _apply(scene, frame, **{name: 1.0})
        changed = np.abs(out.astype(int) - frame.left.rgb).max(axis=2) > 0
        assert changed.any() and not (changed & ~near_probe).any(), name


@pytest.mark.parametrize("name", ["jaws", "fluid"])
def test_what_lies_over_the_strip_is_reported_where_it_is(view, name):
    """``apply_covered`` gives the same image as ``apply`` and the pixels it hides: where the
    jaws are drawn, or the blood is more than half opaque."""
    scene, frame = view
    degrader = Degrader(scene, Degradations(**{name: 1.0}))
    out, covered = degrader.apply_covered(frame, "left", 0)
    assert np.array_equal(out, degrader.apply(frame, "left", 0))
    changed = np.abs(out.astype(int) - frame.left.rgb).max(axis=2) > 0
    assert covered.sum() > 50
    if name == "jaws":  # drawn on the band only (over the black casing it can look the same)
        assert not (changed & ~covered).any() and changed[covered].mean() > 0.5
    else:
        assert changed[covered].mean() > 0.95
    none = Degrader(scene, Degradations(glare=1.0)).apply_covered(frame, "left", 0)[1]
    assert not none.any()


def test_glare_brightens_the_strip_facing_the_lens_more_with_severity(view):
    scene, frame = view
    m = scene.probe.marker
    geo = ops.ProbeGeometry.of(frame.left.depth, frame.left.part, scene.rig.left,
                               frame.truth.T_cam_probe, scene.probe.radius_mm,
                               (m.z_near_mm, m.z_far_mm))
    facing = geo.marker & (geo.facing > 0.97)
    assert facing.sum() > 20
    levels = [float(_apply(scene, frame, glare=SEVERITY[lv])[facing].mean())
              for lv in ("off", *LEVELS)]
    assert levels == sorted(levels) and levels[-1] > levels[0] + 10


def test_global_factors_grow_with_severity(view):
    scene, frame = view
    clean = frame.left.rgb.astype(float)
    for name in ("haze", "noise", "compression", "motion_blur", "colour_cast", "defocus"):
        err = [np.abs(_apply(scene, frame, **{name: SEVERITY[lv]}) - clean).mean()
               for lv in LEVELS]
        assert err[0] < err[1] < err[2], (name, err)


def test_exposure_and_colour_cast_scale_linear_light(view):
    scene, frame = view
    lin = ops.to_linear(frame.left.rgb)
    dim = lin.max(axis=2) < 0.2  # far from clipping either way
    for s in (1 / 3, 1.0):
        out = ops.to_linear(_apply(scene, frame, exposure=s))
        ratio = out[dim].sum() / lin[dim].sum()
        assert ratio == pytest.approx(2.0 ** (1.5 * s), rel=0.03) or \
            ratio == pytest.approx(2.0 ** (-1.5 * s), rel=0.03)
    out = ops.to_linear(_apply(scene, frame, colour_cast=1.0))
    gains = out[dim].sum(axis=0) / lin[dim].sum(axis=0)
    assert gains[1] == pytest.approx(1.0, abs=0.02)
    assert abs(np.log(gains[0])) > 0.15 and abs(np.log(gains[2])) > 0.15


def test_defocus_blurs_what_is_off_the_focal_plane(view):
    scene, frame = view
    out = _apply(scene, frame, defocus=1.0)
    depth = frame.left.depth
    tissue = depth[frame.left.part == kernels.PART_TISSUE]
    z_f = float(np.median(tissue))
    far_off = (np.abs(1 - z_f / np.maximum(depth, 1e-3)) > 0.3) & (depth > 0)
    in_focus = np.abs(1 - z_f / np.maximum(depth, 1e-3)) < 0.02

    def sharpness(img, mask):
        lap = np.abs(cv2.Laplacian(cv2.cvtColor(img, cv2.COLOR_RGB2GRAY), cv2.CV_64F))
        return lap[mask].mean()

    assert far_off.sum() > 100 and in_focus.sum() > 100
    assert sharpness(out, far_off) < 0.6 * sharpness(frame.left.rgb, far_off)
    assert sharpness(out, in_focus) > 0.8 * sharpness(frame.left.rgb, in_focus)


def test_seeded(view):
    scene, frame = view
    all_moderate = Degradations.all_at("moderate", seed=4)
    a = Degrader(scene, all_moderate).apply(frame, "left", 3)
    b = Degrader(scene, all_moderate).apply(frame, "left", 3)
    c = Degrader(scene, replace(all_moderate, seed=5)).apply(frame, "left", 3)
    assert np.array_equal(a, b) and not np.array_equal(a, c)


def test_background_image_and_video(view, tmp_path):
    scene, frame = view
    rng = np.random.default_rng(0)
    photo = cv2.resize(rng.integers(0, 255, (40, 60, 3), dtype=np.uint8), (640, 480))
    cv2.imwrite(str(tmp_path / "tissue.png"), photo)
    out = _apply(scene, frame, background=str(tmp_path / "tissue.png"))
    tissue = frame.left.part == kernels.PART_TISSUE
    expected = Background(tmp_path / "tissue.png", (320, 256)).frame(0)
    assert np.array_equal(out[tissue], expected[tissue])
    assert np.array_equal(out[~tissue], frame.left.rgb[~tissue])
    writer = cv2.VideoWriter(str(tmp_path / "tissue.avi"), cv2.VideoWriter_fourcc(*"MJPG"),
                             25.0, (64, 48))
    for k in range(3):
        writer.write(np.full((48, 64, 3), 60 * k + 20, np.uint8))
    writer.release()
    video = Background(tmp_path / "tissue.avi", (32, 24))
    assert [round(float(video.frame(k).mean()) / 60) for k in (0, 1, 2, 3)] == [0, 1, 2, 0]
    with pytest.raises(DataError, match="not found"):
        Background(tmp_path / "none.png", (32, 24))
    (tmp_path / "junk.png").write_bytes(b"not an image")
    with pytest.raises(DataError, match="neither an image nor a video"):
        Background(tmp_path / "junk.png", (32, 24))


def test_scene_factors():
    base = SceneConfig()
    cfg = Degradations(distortion=1.0, seam=2 / 3).scene_config(base)
    assert cfg.laparoscope.distortion[0] == pytest.approx(-0.3)
    assert np.allclose(np.abs(cfg.marker_wrap), [1.0, 10 / 3, 1.0])
    assert Degradations().scene_config(base) == base


def test_contact_sheet_cli(tmp_path):
    from typer.testing import CliRunner

    from radioguide.cli.main import app

    runner = CliRunner()
    res = runner.invoke(app, ["sim", "contact-sheet", "--out", str(tmp_path / "sheet.png"),
                              "--width", "160", "--height", "128"])
    assert res.exit_code == 0, res.stderr
    sheet = cv2.imread(str(tmp_path / "sheet.png"))
    rows = len(FACTORS) + 2 + 1  # the image factors, the scene factors, all together
    assert sheet.shape[0] == rows * round(280 * 128 / 160) and sheet.shape[1] == 150 + 4 * 280
    res = runner.invoke(app, ["sim", "contact-sheet", "--out", str(tmp_path / "b.png"),
                              "--background", str(tmp_path / "missing.png")])
    assert res.exit_code == 2 and "background file not found" in res.stderr


def test_the_motion_streak_is_the_same_length_on_the_probe_at_any_distance():
    """A fixed motion in mm during the exposure: in pixels the streak shrinks as 1 / depth."""
    size = 81
    image = np.zeros((size, size, 3), np.float32)
    probe = np.zeros((size, size), bool)
    probe[40, 40] = True
    image[40, 40] = 1.0

    def spread(depth_mm: float) -> float:
        geo = ops.ProbeGeometry(probe, probe, np.zeros((size, size), np.float32),
                                np.full((size, size), np.nan, np.float32), depth_mm, 914.0, 1.0)
        out = ops.motion_blur(image, geo, SEVERITY["moderate"], np.random.default_rng(0))
        energy = out[..., 0]
        ys, xs = np.nonzero(energy > 1e-6)
        w = energy[ys, xs]
        cov = np.cov(np.vstack([xs, ys]), aweights=w)
        return float(np.sqrt(np.linalg.eigvalsh(cov).max()))

    near, far = spread(100.0), spread(200.0)
    # a streak of 1.2 mm: 11 px at 100 mm (std 11 / sqrt(12) = 3.2 px), 5.5 px at 200 mm,
    # both over the same camera shake
    assert near == pytest.approx(11.0 / np.sqrt(12.0), rel=0.25)
    assert near > 1.6 * far

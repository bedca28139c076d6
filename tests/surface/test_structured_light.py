import cv2
import numpy as np
import pytest

from radioguide.errors import DataError
from radioguide.sim.structured_light import projector_model
from radioguide.surface import depth_accuracy
from radioguide.surface.structured_light import (
    StructuredLightConfig,
    decode_gray_code,
    decode_phase,
    decode_projector,
    depth_from_projector,
    depth_from_stereo_codes,
)


def test_gray_code_matches_opencv_and_the_truth(vga_structured_light):
    cap = vga_structured_light["left"]
    cfg = StructuredLightConfig()
    col, row = decode_gray_code(cap.images, cfg)
    true_u = cap.projector_u
    both = np.isfinite(col) & np.isfinite(true_u)
    assert both.mean() > 0.3
    assert np.mean(col[both] == np.floor(true_u[both] + 0.5)) > 0.995
    # OpenCV's own decoder on the same images
    gc = cv2.structured_light.GrayCodePattern.create(cfg.projector_width, cfg.projector_height)
    gc.setWhiteThreshold(int(cfg.min_bit_contrast))
    gc.setBlackThreshold(int(cfg.min_lit))
    names = [n for n in cap.images if n.startswith("gray_")]
    stack = [cv2.cvtColor(cap.images[n], cv2.COLOR_RGB2GRAY) for n in names]
    rng = np.random.default_rng(0)
    agree = total = 0
    for _ in range(400):
        x, y = int(rng.integers(0, 640)), int(rng.integers(0, 512))
        err, proj = gc.getProjPixel(stack, x, y)
        if not err and np.isfinite(col[y, x]):
            total += 1
            agree += int(proj[0] == col[y, x] and proj[1] == row[y, x])
    assert total > 100 and agree / total > 0.98


def test_phase_and_modulation_are_analytic():
    """I_k = A + B cos(theta + 2 pi k / 3) gives back theta, and T = 2B (thesis Eq.)."""
    theta = np.linspace(0, 2 * np.pi, 50, endpoint=False)[None].repeat(4, 0)
    a, b = 100.0, np.array([[40.0], [20.0], [5.0], [0.0]])
    imgs = {}
    for k in range(3):
        off = 2 * np.pi * k / 3
        imgs[f"phase_{k}"] = a + b * np.cos(theta + off)
        imgs[f"phase_{k}_inv"] = a + b * np.cos(theta + off + np.pi)
    phase, modulation = decode_phase(imgs)
    assert np.allclose(modulation, 2 * b, atol=1e-9)
    diff = np.angle(np.exp(1j * (phase[:3] - theta[:3])))
    assert np.abs(diff).max() < 1e-9


def test_low_modulation_pixels_are_uncertain(vga_structured_light):
    cap = vga_structured_light["left"]
    images = dict(cap.images)
    flat = images["phase_0"].copy()
    for k in range(3):  # no fringe contrast in the top half
        for suffix in ("", "_inv"):
            img = images[f"phase_{k}{suffix}"].copy()
            img[:256] = flat[:256]
            images[f"phase_{k}{suffix}"] = img
    codes = decode_projector(images)
    assert not codes.valid[:256].any() and codes.valid[256:].mean() > 0.2


def test_structured_light_depth(vga_scene, vga_frame, vga_structured_light):
    scene, renderer = vga_scene
    _, frame = vga_frame
    tissue = frame.left.part == 1
    left = decode_projector(vga_structured_light["left"].images)
    right = decode_projector(vga_structured_light["right"].images)
    proj_cam, T_cam_proj = projector_model(renderer)
    cam_proj = depth_from_projector(left, scene.rig.left, proj_cam, T_cam_proj)
    acc = depth_accuracy(cam_proj, frame.left.depth, tissue)
    assert acc.median_mm < 0.2 and acc.p90_mm < 0.6 and acc.coverage > 0.35
    cam_cam = depth_from_stereo_codes(left, right, scene.rig)
    acc2 = depth_accuracy(cam_cam, frame.left.depth, tissue)
    assert acc2.median_mm < 1.0 and acc2.coverage > 0.3


def test_missing_pattern_is_a_clear_error(vga_structured_light):
    images = dict(vga_structured_light["left"].images)
    del images["gray_col_03_inv"]
    with pytest.raises(DataError, match="gray_col_03_inv"):
        decode_gray_code(images)


def test_a_camera_coarser_than_the_projector_still_decodes_the_columns(
        vga_scene, vga_frame, vga_structured_light):
    """Blurred captures lose the finest Gray-code stripes; the phase stands in for them."""
    scene, renderer = vga_scene
    _, frame = vga_frame
    tissue = frame.left.part == 1
    proj_cam, T_cam_proj = projector_model(renderer)
    sharp = decode_projector(vga_structured_light["left"].images)
    blurred = {k: cv2.GaussianBlur(v, (0, 0), 1.4)
               for k, v in vga_structured_light["left"].images.items()}
    col, _ = decode_gray_code(blurred)  # every bit: most of the image is lost
    codes = decode_projector(blurred)
    assert np.isfinite(col[tissue]).mean() < 0.5 * np.isfinite(codes.column[tissue]).mean()
    assert np.isfinite(codes.column[tissue]).mean() > 0.9 * np.isfinite(sharp.column[tissue]).mean()
    acc = depth_accuracy(depth_from_projector(codes, scene.rig.left, proj_cam, T_cam_proj),
                         frame.left.depth, tissue)
    assert acc.median_mm < 0.2 and acc.coverage > 0.35

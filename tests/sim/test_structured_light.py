import cv2
import numpy as np

from radioguide.sim.structured_light import render_structured_light
from radioguide.sim.texture import srgb_to_linear


def test_gray_code_decodes_with_opencv_to_the_exact_projector_pixel(renderer, poses):
    caps = render_structured_light(renderer, poses[0], seed=1)
    cfg = renderer.scene.config.projector
    decoder = cv2.structured_light.GrayCodePattern.create(cfg.width, cfg.height)
    cap = caps["left"]
    gray = lambda k: cv2.cvtColor(cap.images[k], cv2.COLOR_RGB2GRAY)  # noqa: E731
    stack = [gray(k) for k in cap.images if k.startswith("gray_")]
    assert len(stack) == 2 * (int(np.ceil(np.log2(cfg.width))) + int(np.ceil(np.log2(cfg.height))))
    contrast = gray("white").astype(int) - gray("black")
    vs, us = np.nonzero(np.isfinite(cap.projector_u) & (contrast > 30))
    assert len(vs) > 1000
    rng = np.random.default_rng(0)
    agree = 0
    pick = rng.choice(len(vs), 400, replace=False)
    for k in pick:
        v, u = int(vs[k]), int(us[k])
        bad, (pu, pv) = decoder.getProjPixel(stack, u, v)
        exp_u = np.floor(cap.projector_u[v, u] + 0.5)
        exp_v = np.floor(cap.projector_v[v, u] + 0.5)
        agree += (not bad) and pu == exp_u and pv == exp_v
    assert agree / len(pick) > 0.97


def test_three_step_phase_recovers_the_projector_column(renderer, poses):
    cap = render_structured_light(renderer, poses[1], seed=2)["left"]
    period = renderer.scene.config.projector.phase_period_px
    # the camera writes sRGB: undo the gamma first (as a real SL system's gamma calibration does)
    i0, i1, i2 = (srgb_to_linear(cap.images[f"phase_{k}"]).astype(np.float64).sum(-1)
                  for k in range(3))
    # I_k = A + B cos(phi + 2 pi k / 3)  =>  phi = atan2(sqrt(3) (I2 - I1), 2 I0 - I1 - I2)
    phi = np.arctan2(np.sqrt(3.0) * (i2 - i1), 2 * i0 - i1 - i2)
    lit = np.isfinite(cap.projector_u) & ((i0 + i1 + i2) > 0.3)
    truth = np.mod(2 * np.pi * cap.projector_u[lit] / period + np.pi, 2 * np.pi) - np.pi
    err = np.angle(np.exp(1j * (phi[lit] - truth)))
    assert lit.sum() > 1000
    assert np.median(np.abs(err)) < 0.05

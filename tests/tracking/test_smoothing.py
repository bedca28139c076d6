import numpy as np

from radioguide.geometry import axis_angle_to_matrix, make_transform
from radioguide.tracking.smoothing import OneEuroPoseFilter


def _pose(t_mm, r):
    return make_transform(axis_angle_to_matrix(r), t_mm)


def test_reduces_jitter_of_a_still_pose():
    rng = np.random.default_rng(0)
    truth = _pose([10.0, -5.0, 100.0], [0.1, 0.2, 0.3])
    f = OneEuroPoseFilter()
    raw_err, out_err = [], []
    for k in range(200):
        noisy = _pose(truth[:3, 3] + rng.normal(0, 0.3, 3),
                      [0.1, 0.2, 0.3] + rng.normal(0, 0.003, 3))
        out = f(noisy, k / 25.0)
        if k > 50:
            raw_err.append(np.linalg.norm(noisy[:3, 3] - truth[:3, 3]))
            out_err.append(np.linalg.norm(out[:3, 3] - truth[:3, 3]))
            assert np.allclose(out[:3, :3] @ out[:3, :3].T, np.eye(3), atol=1e-9)
    assert np.mean(out_err) < 0.7 * np.mean(raw_err)


def test_follows_fast_motion_within_a_frame():
    f = OneEuroPoseFilter(beta=0.5)
    lags = []
    for k in range(50):
        x = 4.0 * k  # 100 mm/s at 25 frames/s
        out = f(_pose([x, 0, 100.0], [0, 0, 0]), k / 25.0)
        lags.append(x - out[0, 3])
    assert max(lags[10:]) < 4.0  # less than one frame's motion behind


def test_nan_and_jumps_reset():
    f = OneEuroPoseFilter()
    f(_pose([0, 0, 100.0], [0, 0, 0]), 0.0)
    nan = np.full((4, 4), np.nan)
    assert np.isnan(f(nan, 0.04)).all()
    far = _pose([50.0, 0, 100.0], [0, 0, 0])
    np.testing.assert_allclose(f(far, 0.08), far)  # restarts at the new pose

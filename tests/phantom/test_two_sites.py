"""Issue 25 §2 on the phantom: the camera pans 150 mm between two scan sites and back."""

import numpy as np
import pytest

from radioguide.phantom.two_sites import TwoSiteConfig, run_two_sites

CONFIG = TwoSiteConfig()


@pytest.fixture(scope="module")
def session():
    return run_two_sites(CONFIG)


@pytest.fixture(scope="module")
def baseline():
    """The reference view's map alone (no patches): what the session had before the mosaic."""
    return run_two_sites(TwoSiteConfig(grow_map=False))


def test_both_sites_have_a_hot_spot_over_their_source(session, baseline):
    assert session.processed == (2 * CONFIG.scan_frames + 2 * CONFIG.pan_frames
                                 + CONFIG.return_frames)
    assert session.n_patches == 2  # site B's view joined the map, once
    # both within the 5 mm (1.8 and 1.6 mm in bench/two_sites.py's run; over its eight seeds
    # 15 of the 16 sources were, the worst 5.8 mm: a 4 s scan carries little information, and
    # at B the registration's error over the pan adds 0.8-3.1 mm (p90), see docs/ar.md), B
    # drawn over its source where the surgeon looks at it; without the mosaic B was not found
    error_a, error_b = session.source_errors_mm
    assert error_a < 5.0 and error_b < 5.0
    assert np.median(session.drawn_b_mm) < 5.0
    assert baseline.source_errors_mm[1] > 50.0


def test_back_at_the_first_site_the_map_is_drawn_where_it_was(session):
    assert len(session.loop_mm) >= CONFIG.return_frames // 2
    assert np.max(session.loop_mm) < 2.0
    assert np.all(np.isfinite(session.registration_mm))
    assert np.median(session.registration_mm) < 1.0

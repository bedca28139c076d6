import math

import numpy as np

from radioguide.gamma import CountModel, source_fit
from radioguide.phantom.demo import DemoConfig, plan_session
from radioguide.phantom.scan import simulate_scan_map


def test_a_thinned_band_counts_each_cell_once_and_the_bounded_fit_finds_the_exact_place(
        monkeypatch):
    """bench/hot_spots.py's ``+fulcrum`` scan of seed 3 (200 readings, so only the candidate
    cells are bounded), each fit taking the readings that sensed within 20 mm of its peak: the
    likely cells about one source are then more than a fit takes and are thinned; each kept
    one stands for the cells left out, and the sub-grid's cells among those for none. Counted
    as single cells beside the sub-grid's, the marker was 1.6 mm from the exact fit's; the
    target is 0.5 mm."""
    monkeypatch.setattr(source_fit, "_SENSED_WITHIN_MM", 20.0)
    model = CountModel()
    session = plan_session(DemoConfig(frames=200, seed=3, camera_distance_mm=100.0,
                                      fulcrum_mm=150.0, probe_tilt_deg=None, revisits=0), model)
    gm = simulate_scan_map(session.scene, session.poses, model, np.random.default_rng([3, 7]),
                           0.04, 0.3, math.radians(0.5), session.counts)
    gm.background_cps = session.background_cps
    bounded = gm.hot_spots(second_pass=False)
    exact = gm.hot_spots(second_pass=False, fit_readings=None)
    assert len(bounded) == len(exact) == 2
    for spot in bounded:
        apart = min(float(np.linalg.norm(spot.position_mm - e.position_mm)) for e in exact)
        assert apart <= 0.5, apart

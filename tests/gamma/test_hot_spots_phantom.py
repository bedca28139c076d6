"""Hot spots from a sweep over the phantom's tissue, readings simulated from the true poses."""

import math

import numpy as np

from radioguide.gamma import CountModel
from radioguide.gamma import gamma_map as gamma_map_module
from radioguide.geometry.se3 import invert_transform
from radioguide.phantom.scan import (
    measure_background,
    place_sources,
    simulate_scan_map,
    sources_in_camera,
)
from radioguide.phantom.two_sites import TwoSiteConfig, two_site_session
from radioguide.sim import LaparoscopeConfig, Scene, SceneConfig, sweep_trajectory


def _demo_sweep_map(seed: int):
    """The demo's 8 s sweep over two 2 MBq sources (5 and 10 mm deep), on the true surface."""
    scene = Scene(SceneConfig(seed=seed, probe_variant="marker",
                              laparoscope=LaparoscopeConfig(width=640, height=512)))
    rng = np.random.default_rng([seed, 5])
    poses = sweep_trajectory(scene, 200, rng, camera_distance_mm=100.0)
    hits = np.array([p.T_tissue_probe[:3, 3] + 25.0 * p.T_tissue_probe[:3, 2] for p in poses])
    scene.sources = place_sources(scene, hits, (5.0, 10.0), 2.0)
    model = CountModel()
    gm = simulate_scan_map(scene, poses, model, rng)
    T_cam_tissue = invert_transform(poses[0].T_tissue_cam)
    sources, above = sources_in_camera(scene, T_cam_tissue)
    return gm, above, (scene, T_cam_tissue, sources, model)


def _far_spots(spots, above, limit_mm=15.0):
    return [h for h in spots if all(np.linalg.norm(h.position_mm - p) > limit_mm for p in above)]


def test_the_tails_of_two_sources_are_no_hot_spot_of_their_own(monkeypatch):
    """Against the true background the two sources' tails add up between them (demo seed 4)
    to a third spot 31 mm from both; the hotter spots' fitted sources explain it away."""
    gm, above, _ = _demo_sweep_map(4)
    gm.background_cps = CountModel().background_cps
    spots = gm.hot_spots()
    for p in above:
        assert min(np.linalg.norm(h.position_mm - p) for h in spots) <= 5.0
    assert _far_spots(spots, above) == []
    # the check is what removes it
    monkeypatch.setattr(gamma_map_module.GammaMap, "_unexplained",
                        lambda self, spots, *args: spots)
    assert len(_far_spots(gm.hot_spots(), above)) == 1


def test_a_background_reading_finds_the_deep_source_a_source_centred_sweep_hides():
    """Demo seed 7: the sweep stays over the sources and the map's median is ~4x the true
    background: the 10 mm deep source does not pass twice it. A 10 s reading over normal
    tissue finds both."""
    gm, above, (scene, T_cam_tissue, sources, model) = _demo_sweep_map(7)
    true_bg = model.background_cps / model.geometric(np.median(gm._readings.distance_mm))
    assert gm.background() > 3 * true_bg
    assert all(np.linalg.norm(h.position_mm - above[1]) > 5.0 for h in gm.hot_spots())
    reading = measure_background(scene, T_cam_tissue, sources, model, 10.0,
                                 np.random.default_rng(0))
    assert abs(reading - model.background_cps) < 4 * math.sqrt(model.background_cps / 10.0)
    gm.background_cps = reading
    spots = gm.hot_spots()
    # the deep source within 5 mm; the shallow one 5.2 mm off (2.9 mm with the map's peak
    # alone as the marker: this sweep passes over it often, bench/hot_spots.py)
    for p, limit in zip(above, (6.0, 5.0), strict=True):
        assert min(np.linalg.norm(h.position_mm - p) for h in spots) <= limit
    assert _far_spots(spots, above) == []


def _two_site_scan_map(seed: int, site: int):
    """One site's 4 s scan of the two-site session (its 2 MBq source 5 mm deep), true surface
    and poses, the session's counts."""
    model = CountModel()
    session = two_site_session(TwoSiteConfig(seed=seed), model)
    _, first, end = session.segments[2 * site]
    scan = session.poses[first:end]
    gm = simulate_scan_map(session.scene, scan, model, np.random.default_rng(seed),
                           counts=session.counts[first:end])
    gm.background_cps = session.background_cps
    _, above = sources_in_camera(session.scene, invert_transform(scan[0].T_tissue_cam))
    return gm, above[site]


def test_the_end_of_session_refit_places_a_short_scans_source_from_its_flank_too():
    """Seed 7's site A (100 readings, a median of 4.5 counts, at most 15): the fit on the
    readings within 12 mm of the map's peak puts the marker 6.0 mm from the surface point
    above the source; the end-of-session refit on those within 20 mm, 2.3 mm."""
    gm, above = _two_site_scan_map(7, 0)
    live = gm.hot_spots(second_pass=False)
    final = gm.hot_spots()

    def error(spots):
        return min(float(np.linalg.norm(h.position_mm - above)) for h in spots)

    assert error(live) > 5.0
    assert error(final) < 3.5

import numpy as np
import pytest
from scipy import ndimage

from radioguide.gamma import CountModel, GammaMap, SourceInCamera
from radioguide.geometry.camera import PinholeCamera
from radioguide.surface import SurfaceEstimate

CAM = PinholeCamera.from_fov(320, 256, 70.0)


def _scan(sources, n=600, seed=0, noise=True, half_mm=(40.0, 30.0), background_cps=None):
    """A raster-like random scan over a flat tissue 120 mm away, probe 25 mm above it.

    The sensing points cover ``+-half_mm`` (x, y) about the optical axis.
    """
    surf = SurfaceEstimate(np.full((256, 320), 120.0, np.float32), CAM, "plane")
    model = CountModel()
    gm = GammaMap(surf, model, step=2, background_cps=background_cps)
    rng = np.random.default_rng(seed)
    hx, hy = half_mm
    for _ in range(n):
        hit = np.array([rng.uniform(-hx, hx), rng.uniform(-hy, hy), 120.0])
        axis = np.array([rng.normal(0, 0.1), rng.normal(0, 0.1), 1.0])
        axis /= np.linalg.norm(axis)
        tip = hit - 25.0 * axis
        lam = model.rate(tip, axis, sources)
        c = model.sample(lam, 0.1, rng) if noise else lam * 0.1
        gm.add_reading(c, 0.1, tip, axis, 25.0)
    return gm


def _src(x, y, depth, mbq=2.0):
    return SourceInCamera(np.array([x, y, 120.0 + depth]), depth, mbq, np.array([0, 0, -1.0]))


def test_hot_spots_sit_over_the_sources():
    sources = [_src(-20.0, 5.0, 5.0), _src(22.0, -8.0, 10.0)]
    gm = _scan(sources)
    spots = gm.hot_spots(tbr=2.0)
    assert len(spots) == 2
    for s in sources:
        above = s.position_mm - [0, 0, s.depth_mm]
        err = min(np.linalg.norm(h.position_mm - above) for h in spots)
        assert err < 5.0  # the target for sources up to 10 mm deep
    assert all(h.tbr >= 2.0 and h.p_value < 1e-3 for h in spots)


def test_no_source_no_hot_spot():
    gm = _scan([], n=400)
    assert gm.hot_spots(tbr=2.0) == []
    assert abs(gm.background() - CountModel().background_cps / CountModel().geometric(25.0)) \
        < 0.2 * gm.background()


def test_the_map_stays_where_it_was_measured_when_the_camera_moves():
    """Readings taken from a moved camera, brought back with T_ref_cam, land on the same cells."""
    from radioguide.geometry.se3 import axis_angle_to_matrix, invert_transform, make_transform

    sources = [_src(0.0, 0.0, 5.0)]
    still = _scan(sources, n=300, seed=3, noise=False)
    T_cam_ref = make_transform(axis_angle_to_matrix([0.05, -0.03, 0.02]), [4.0, -3.0, 2.0])
    surf = SurfaceEstimate(np.full((256, 320), 120.0, np.float32), CAM, "plane")
    moved = GammaMap(surf, CountModel(), step=2)
    rng = np.random.default_rng(3)
    model = CountModel()
    for _ in range(300):
        hit = np.array([rng.uniform(-40, 40), rng.uniform(-30, 30), 120.0])
        axis = np.array([rng.normal(0, 0.1), rng.normal(0, 0.1), 1.0])
        axis /= np.linalg.norm(axis)
        tip = hit - 25.0 * axis
        c = model.rate(tip, axis, sources) * 0.1
        tip_c = T_cam_ref[:3, :3] @ tip + T_cam_ref[:3, 3]  # the same pose, moved camera
        moved.add_reading(c, 0.1, tip_c, T_cam_ref[:3, :3] @ axis, 25.0,
                          T_ref_cam=invert_transform(T_cam_ref))
    a, b = still.values(), moved.values()
    both = np.isfinite(a) & np.isfinite(b)
    assert both.sum() > 1000 and np.allclose(a[both], b[both], rtol=1e-6)


def test_two_close_sources_are_two_hot_spots():
    """Sources 30 mm apart: their hot regions touch at TBR 2 and are cut between the peaks."""
    sources = [_src(-15.0, 0.0, 5.0), _src(15.0, 0.0, 5.0)]
    gm = _scan(sources, n=800, seed=2)
    spots = gm.hot_spots(tbr=2.0)
    assert len(spots) == 2
    for s in sources:
        above = s.position_mm - [0, 0, s.depth_mm]
        assert min(np.linalg.norm(h.position_mm - above) for h in spots) < 5.0


def test_fitted_source_depth_and_position():
    sources = [_src(-20.0, 5.0, 5.0), _src(22.0, -8.0, 10.0)]
    spots = _scan(sources).hot_spots(tbr=2.0)
    for s in sources:
        best = min(spots, key=lambda h: np.linalg.norm(h.source_mm - s.position_mm))
        assert np.linalg.norm(best.source_mm - s.position_mm) < 5.0
        assert abs(best.depth_mm - s.depth_mm) <= 4.0  # candidates every 4 mm
        # the source lies its depth below the surface (the plane z = 120) along the inward
        # normal (+z), under a cell near the marker
        assert best.source_mm[2] == pytest.approx(120.0 + best.depth_mm, abs=1e-6)
        assert np.linalg.norm(best.source_mm[:2] - best.position_mm[:2]) < 5.0


@pytest.mark.parametrize("distance_mm, lean", [(25.0, 0.1), (1.0, 0.0), (40.0, 0.9), (30.0, 2.0)])
def test_a_reading_weighs_the_cells_it_reaches_as_weighing_every_cell_does(distance_mm, lean):
    """The deposit weighs only a box around the footprint found on coarse cells near the
    sensing point, from a table of the weight: the same weights as every cell weighed with
    ``arccos`` (a curved surface with holes; near, usual, oblique and grazing: a footprint
    beyond the search window)."""
    v, u = np.mgrid[0:256, 0:320]
    depth = (120.0 + 10.0 * np.sin(u / 40.0) * np.cos(v / 30.0)).astype(np.float32)
    depth[100:120, 150:200] = 0.0
    surf = SurfaceEstimate(depth, CAM, "curved")
    gm = GammaMap(surf, CountModel(), step=2)
    rng = np.random.default_rng(3)
    for _ in range(5):
        hit = gm.points[rng.integers(20, 108), rng.integers(20, 140)]
        axis = np.array([lean, rng.normal(0, 0.1), 1.0])
        axis /= np.linalg.norm(axis)
        tip = hit - distance_mm * axis
        before = gm.weight.copy()
        gm.add_reading(10, 0.1, tip, axis, distance_mm)
        every = np.zeros(gm.grid_shape)
        every[gm.known] = gm._footprint_weights(gm.points[gm.known], tip[None], axis[None])[0]
        assert (every > 0).sum() > 0
        np.testing.assert_allclose(gm.weight - before, every, rtol=1e-7, atol=1e-12)


def test_rebuild_on_a_refined_surface_equals_a_map_built_on_it():
    """Readings deposited on a first, wrong surface, rebuilt after update_surface, give the
    map that depositing them on the final surface from the start gives."""
    sources = [_src(0.0, 0.0, 5.0)]
    final = _scan(sources, n=200, seed=5, noise=False)
    first = SurfaceEstimate(np.full((256, 320), 110.0, np.float32), CAM, "plane")
    early = GammaMap(first, CountModel(), step=2)
    log = final._readings
    for c, t, tip, a, hit in zip(log.counts, log.dwell_s, log.tips, log.axes, log.hits,
                                 strict=True):
        early.add_reading(c, t, tip, a, float(np.linalg.norm(hit - tip)))
    early.update_surface(SurfaceEstimate(np.full((256, 320), 120.0, np.float32), CAM, "plane"))
    before = early.values()
    early.rebuild()
    ok = np.isfinite(final.values())
    assert not np.allclose(np.nan_to_num(before[ok]), final.values()[ok], rtol=1e-6)
    np.testing.assert_allclose(early.values()[ok], final.values()[ok], rtol=1e-9)
    np.testing.assert_allclose(early.weighted_counts, final.weighted_counts, rtol=1e-9)


def test_a_rebuild_split_over_threads_spreads_what_one_thread_does(monkeypatch):
    """Every reading spread again in four parts on their own arrays, added up: the sums one
    pass gives, for the full rebuild and for other counts on the same cells."""
    import radioguide.gamma.gamma_map as gamma_map

    gm = _scan([_src(0.0, 0.0, 5.0)], n=400, seed=2)
    arrays = ("weight", "weighted_rate", "weighted_counts", "exposure", "sensitivity")
    residual = gm._readings.counts * 0.5 + 1.0

    def spread(counts):
        gm._stale = counts is None
        gm.rebuild(counts)
        return {a: getattr(gm, a).copy() for a in arrays}

    one = [spread(None), spread(residual)]
    monkeypatch.setattr(gamma_map, "_THREADED_READINGS", 100)
    monkeypatch.setattr(gamma_map.os, "cpu_count", lambda: 4)
    split = [spread(None), spread(residual)]
    assert np.any(one[0]["weighted_counts"] != one[1]["weighted_counts"])
    for a, b in zip(one, split, strict=True):
        for name in arrays:
            np.testing.assert_allclose(b[name], a[name], rtol=1e-12, atol=1e-12, err_msg=name)


def test_a_deep_source_on_a_bright_ones_shoulder_is_found_by_subtraction():
    """A 4 MBq source 5 mm deep and a 1 MBq one 10 mm deep, 18 mm apart: one region with one
    peak; subtracting the bright source's fitted counts uncovers the weak one."""
    sources = [_src(-9.0, 0.0, 5.0, 4.0), _src(9.0, 0.0, 10.0, 1.0)]
    gm = _scan(sources, n=800, seed=1)
    assert len(gm.hot_spots(second_pass=False)) == 1
    spots = gm.hot_spots()
    assert len(spots) == 2
    for s in sources:
        above = s.position_mm - [0, 0, s.depth_mm]
        assert min(np.linalg.norm(h.position_mm - above) for h in spots) < 5.0
    before = gm.values()
    gm.hot_spots()
    np.testing.assert_array_equal(np.nan_to_num(gm.values()), np.nan_to_num(before))  # restored


def test_a_two_peak_region_is_cut_even_beside_small_regions():
    """The cut is decided per region: hot specks at a region's edge (noise) must not stop it.

    The specks lie within a peak window of the big region, so they hold no peak of their own:
    counting peaks against regions over the whole map would see no region with two.
    """
    gm = _scan([], n=10, noise=False)
    rows, cols = gm.grid_shape
    yy, xx = np.mgrid[0:rows, 0:cols]
    v = np.full(gm.grid_shape, 1.0)
    r = gm._spacing_mm()
    centres = [(rows // 2, cols // 2 - int(16 / r)), (rows // 2, cols // 2 + int(16 / r))]
    for cy, cx in centres:  # two bumps 32 mm apart whose 2x-background regions merge
        v += 4.0 * np.exp(-((yy - cy) ** 2 + (xx - cx) ** 2) / (2 * (11.0 / r) ** 2))
    region = v >= 2.0
    ring = np.argwhere(ndimage.distance_transform_edt(~region) == 3.0)
    specks = ring[np.linspace(0, len(ring) - 1, 8).astype(int)]
    v[specks[:, 0], specks[:, 1]] = 2.05  # hot, unconnected, more of them than peaks
    hot = v >= 2.0
    _, n_regions = ndimage.label(hot)
    assert n_regions == 1 + len(specks)
    labels, peaks = gm._split(v, hot)
    assert len(peaks) >= 2 + len(specks)  # each speck keeps a peak of its own
    assert labels[centres[0]] > 0 and labels[centres[1]] > 0
    assert labels[centres[0]] != labels[centres[1]]
    assert np.all(labels[specks[:, 0], specks[:, 1]] > 0)  # the specks are kept


def test_a_measured_background_finds_a_source_the_whole_scan_sees():
    """A scan kept within 15 mm of a 10 mm deep source: every reading sees it, the map's median
    is ~2.8x the true background and no cell reaches twice it; the background measured over
    normal tissue (the model's 20 cps) finds the source."""
    sources = [_src(2.0, -3.0, 10.0, 1.0)]
    kept = _scan(sources, n=300, seed=0, half_mm=(15.0, 15.0))
    assert kept.hot_spots() == []
    assert kept.background() > 2.0 * 20.0 / CountModel().geometric(25.0)
    gm = _scan(sources, n=300, seed=0, half_mm=(15.0, 15.0), background_cps=20.0)
    assert gm.background() == pytest.approx(20.0 / CountModel().geometric(25.0), rel=1e-9)
    spots = gm.hot_spots()
    assert len(spots) == 1
    above = sources[0].position_mm - [0, 0, sources[0].depth_mm]
    assert np.linalg.norm(spots[0].position_mm - above) < 5.0
    # and no source, no hot spot, with the measured background too
    assert _scan([], n=300, seed=1, half_mm=(15.0, 15.0), background_cps=20.0).hot_spots() == []


def _replayed(gm):
    """A new map holding the same readings (nothing computed on it yet)."""
    fresh = GammaMap(SurfaceEstimate(np.full((256, 320), 120.0, np.float32), CAM, "plane"),
                     CountModel(), step=2, background_cps=gm.background_cps)
    log = gm._readings
    for c, t, tip, a, d in zip(log.counts, log.dwell_s, log.tips, log.axes, log.distance_mm,
                               strict=True):
        fresh.add_reading(c, t, tip, a, d)
    return fresh


def test_a_search_bounded_for_long_sessions_finds_the_exact_computations_hot_spots():
    """1500 readings over one source: each fit takes 400 of the ~750 near it; the marker is
    where every reading puts it, and the source within a depth step."""
    gm = _scan([_src(2.0, -3.0, 6.0)], n=1500, seed=3, half_mm=(15.0, 15.0),
               background_cps=20.0)
    assert len(gm._readings.sensed_within(np.array([2.0, -3.0, 120.0]), 12.0)) > 600
    bounded, exact = gm.hot_spots(exact_readings=0), gm.hot_spots(fit_readings=None)
    assert len(bounded) == len(exact) == 1
    assert np.linalg.norm(bounded[0].position_mm - exact[0].position_mm) <= 0.5
    assert np.linalg.norm(bounded[0].source_mm - exact[0].source_mm) <= 4.5


def test_a_sharp_likelihood_places_the_source_between_the_cells_and_depths():
    """Noiseless counts over a source half a cell from four cells and between two candidate
    depths: the likelihood is sharper than the grid, and the place is found between them."""
    probe = _scan([], n=1, noise=False)
    cells = probe.points.reshape(-1, 3)
    near4 = cells[np.argsort(np.linalg.norm(cells[:, :2] - [2.0, -3.0], axis=1))[:4]]
    x, y = near4[:, :2].mean(axis=0)  # the middle of the four cells
    spacing = float(np.linalg.norm(near4[0] - near4[1:], axis=1).min())
    gm = _scan([_src(x, y, 6.0)], n=1500, seed=3, noise=False, half_mm=(15.0, 15.0))
    spot, = gm.hot_spots(fit_readings=None)
    off = float(np.linalg.norm(spot.position_mm[:2] - [x, y]))
    assert np.min(np.linalg.norm(cells[:, :2] - [x, y], axis=1)) > 0.3 * spacing
    assert off < 0.1 * spacing, (off, spacing)
    assert abs(spot.depth_mm - 6.0) < 1.0


def test_a_fit_is_reused_only_while_nothing_new_reached_it():
    """After readings elsewhere the search gives what a map that never searched gives."""
    gm = _scan([_src(-12.0, 0.0, 5.0)], n=800, seed=4, half_mm=(25.0, 20.0),
               background_cps=20.0)
    gm.hot_spots(second_pass=False)  # fits kept
    model, rng = CountModel(), np.random.default_rng(9)
    axis = np.array([0.0, 0.0, 1.0])
    for _ in range(5):  # far from the source
        hit = np.array([rng.uniform(15, 25), rng.uniform(-20, 20), 120.0])
        c = model.sample(model.rate(hit - 25 * axis, axis, [_src(-12.0, 0.0, 5.0)]), 0.1, rng)
        gm.add_reading(c, 0.1, hit - 25 * axis, axis, 25.0)
        again = gm.hot_spots(second_pass=False)
        fresh = _replayed(gm).hot_spots(second_pass=False)
        assert len(again) == len(fresh)
        for a, b in zip(again, fresh, strict=True):
            np.testing.assert_allclose(a.position_mm, b.position_mm, atol=1e-9)
            np.testing.assert_allclose(a.source_mm, b.source_mm, atol=1e-9)


def test_a_fit_stands_for_the_next_until_the_readings_near_it_grew_five_percent():
    """Readings over the source one at a time (about 180 near it): each refresh's source is
    the last one's while the readings near the peak grew by less than 5 %, else fitted again;
    a kept one is within a millimetre of what a map that never searched fits (which itself
    moves up to 0.8 mm from one reading to the next here) and as near the true source."""
    src = _src(-12.0, 0.0, 5.0)
    gm = _scan([src], n=800, seed=4, half_mm=(25.0, 20.0), background_cps=20.0)
    last = gm.hot_spots(second_pass=False)[0]
    model, rng = CountModel(), np.random.default_rng(9)
    axis = np.array([0.0, 0.0, 1.0])
    kept = refit = 0
    errors, fresh_errors = [], []
    for _ in range(40):
        hit = np.array([rng.uniform(-15, -9), rng.uniform(-5, 5), 120.0])
        c = model.sample(model.rate(hit - 25 * axis, axis, [src]), 0.1, rng)
        gm.add_reading(c, 0.1, hit - 25 * axis, axis, 25.0)
        fitted = gm._warm.near(last.position_mm).fitted_readings
        again = gm.hot_spots(second_pass=False)[0]
        fresh = _replayed(gm).hot_spots(second_pass=False)[0]
        if np.array_equal(again.source_mm, last.source_mm):
            kept += 1
        else:
            assert gm._warm.near(again.position_mm).fitted_readings != fitted
            refit += 1
        assert np.linalg.norm(again.source_mm - fresh.source_mm) <= 1.0
        errors.append(np.linalg.norm(again.source_mm - src.position_mm))
        fresh_errors.append(np.linalg.norm(fresh.source_mm - src.position_mm))
        last = again
    assert kept > 0 and 0 < refit <= 10  # ~25 new readings near it: a few refits
    assert np.mean(errors) <= np.mean(fresh_errors) + 0.2


def _lines_scan(ys, sources, seed):
    """Passes along x at the given y (mm) over the flat tissue, the probe straight down."""
    surf = SurfaceEstimate(np.full((256, 320), 120.0, np.float32), CAM, "plane")
    model = CountModel()
    gm = GammaMap(surf, model, step=2, background_cps=model.background_cps)
    rng = np.random.default_rng(seed)
    axis = np.array([0.0, 0.0, 1.0])
    for y in ys:
        for x in np.linspace(-30.0, 30.0, 60):
            tip = np.array([x, y, 120.0]) - 25.0 * axis
            gm.add_reading(model.sample(model.rate(tip, axis, sources), 0.1, rng), 0.1, tip,
                           axis, 25.0)
    return gm


def test_a_source_between_two_passes_is_marked_between_them_not_on_the_nearer():
    """Passes 4 mm on one side of a 5 mm deep source and 10 mm on the other: the map's peak
    (smoothed as the marker's) sits by the nearer pass; the fit, fused with it, moves the
    marker towards the source (seeds 0-5: 1.5-3.9 mm against 3.4-3.9 mm, never further)."""
    from radioguide.gamma.grid_ops import smoothed

    source = _src(0.0, 0.0, 5.0)
    above = source.position_mm - [0, 0, source.depth_mm]
    gains = []
    for seed in range(6):
        gm = _lines_scan((-14.0, -4.0, 10.0, 20.0), [source], seed)
        (spot,) = gm.hot_spots()
        v = smoothed(gm.values(), 2.5 / gm._spacing_mm())
        v[~np.isfinite(gm.values())] = -np.inf
        peak = gm.points.reshape(-1, 3)[int(np.argmax(v))]
        gains.append(np.linalg.norm(peak - above) - np.linalg.norm(spot.position_mm - above))
    assert np.mean(gains) >= 0.5 and min(gains) >= 0.0


def _entries_counted(monkeypatch):
    """A list that grows by the kernel entries of each ``_kernel`` call (sources x readings)."""
    from radioguide.gamma.source_fit import SourceFit

    counted = []
    kernel = SourceFit._kernel

    def counting(self, sources, rows, surface=None):
        counted.append(len(sources) * rows.distance.shape[1])
        return kernel(self, sources, rows, surface)

    monkeypatch.setattr(SourceFit, "_kernel", counting)
    return counted


def test_a_refresh_after_new_readings_starts_where_the_last_sharp_fit_was_placed(monkeypatch):
    """Ten readings more over a source 3000 readings placed sharply: the refresh checks the
    last place on the sub-grid with half the readings and fits between the cells from there
    (no band of candidates), and marks what a map that never searched marks."""
    source = _src(2.0, -3.0, 6.0)
    gm = _scan([source], n=3000, seed=3, half_mm=(15.0, 15.0), background_cps=20.0)
    gm.hot_spots(second_pass=False)
    assert len(gm._warm) == 1  # the fit was sharp: its place is kept
    rng, model, axis = np.random.default_rng(5), CountModel(), np.array([0.0, 0.0, 1.0])
    for _ in range(10):
        tip = np.array([rng.uniform(-3.0, 7.0), rng.uniform(-8.0, 2.0), 95.0])
        gm.add_reading(model.sample(model.rate(tip, axis, [source]), 0.1, rng), 0.1, tip,
                       axis, 25.0)
    fresh = _replayed(gm)
    counted = _entries_counted(monkeypatch)
    warm, = gm.hot_spots(second_pass=False)
    warm_entries = sum(counted)
    counted.clear()
    cold, = fresh.hot_spots(second_pass=False)
    spacing = gm._spacing_mm()
    assert warm_entries < 0.7 * sum(counted), (warm_entries, sum(counted))
    assert np.linalg.norm(warm.position_mm - cold.position_mm) < 0.2 * spacing
    assert np.linalg.norm(warm.source_mm - cold.source_mm) < 0.5

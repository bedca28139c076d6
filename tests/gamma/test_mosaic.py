"""A map over two sites: patches in one tissue frame (no rendering: exact geometry)."""

import numpy as np

from radioguide.gamma import CountModel, GammaMap, GammaMosaic, SourceInCamera, save_gamma_map
from radioguide.geometry.camera import PinholeCamera
from radioguide.surface import SurfaceEstimate

CAM = PinholeCamera.from_fov(320, 256, 70.0)
SHIFT_MM = 120.0  # the second site's camera, along x from the first's (150 mm FOV at 110 mm)


def _plane_view(shift_x: float) -> tuple[SurfaceEstimate, np.ndarray]:
    """A tissue plane 110 mm deep seen by a camera shifted along x; T_tissue_cam."""
    surface = SurfaceEstimate(np.full((256, 320), 110.0, np.float32), CAM, "plane")
    T = np.eye(4)
    T[0, 3] = shift_x
    return surface, T


def _scan(mosaic, model, sources, site_x, T_tissue_cam, rng, n=500):
    """Readings about a site (tissue frame x), given in the current camera's frame."""
    T_cam_tissue = np.linalg.inv(T_tissue_cam)
    for _ in range(n):
        hit = np.array([site_x + rng.uniform(-25, 25), rng.uniform(-20, 20), 110.0])
        axis = np.array([rng.normal(0, 0.1), rng.normal(0, 0.1), 1.0])
        axis /= np.linalg.norm(axis)
        tip = hit - 25.0 * axis
        counts = model.sample(model.rate(tip, axis, sources), 0.1, rng)
        tip_cam = T_cam_tissue[:3, :3] @ tip + T_cam_tissue[:3, 3]
        mosaic.add_reading(counts, 0.1, tip_cam, T_cam_tissue[:3, :3] @ axis, 25.0 / axis[2],
                           T_tissue_cam)


def test_two_sites_each_keep_their_hot_spot_in_the_tissue_frame(tmp_path):
    model = CountModel()
    first, T_a = _plane_view(0.0)
    mosaic = GammaMosaic(GammaMap(first, model, step=4, background_cps=model.background_cps))
    second, T_b = _plane_view(SHIFT_MM)
    patch = mosaic.add_patch(second, T_b)
    assert patch is not None
    # the second patch holds only tissue the first does not: its cells start where the first
    # view's end (x = 77 mm at 110 mm) and none lies within 3 mm of a first-patch cell
    xs = patch.points[patch.known][:, 0] + SHIFT_MM
    assert xs.min() > first.camera.backproject(np.array([[319.0, 128.0]]),
                                               np.array([110.0]))[0, 0] - 3.0
    assert 0.3 < patch.known.mean() < 0.9
    assert mosaic.add_patch(second, T_b) is None  # nothing new the second time
    normal = np.array([0.0, 0.0, -1.0])
    sources = [SourceInCamera(np.array([-5.0, 4.0, 115.0]), 5.0, 2.0, normal),
               SourceInCamera(np.array([SHIFT_MM + 10.0, -6.0, 115.0]), 5.0, 2.0, normal)]
    rng = np.random.default_rng(0)
    _scan(mosaic, model, sources, 0.0, T_a, rng)
    n_first = mosaic.first.n_readings
    _scan(mosaic, model, sources, SHIFT_MM + 10.0, T_b, rng)
    assert mosaic.first.n_readings < n_first + 50  # site B's readings hardly reach A's cells
    assert patch.n_readings > 400
    spots = mosaic.hot_spots()
    above = [s.position_mm + 5.0 * normal for s in sources]  # the surface over each
    for p in above:
        assert min(np.linalg.norm(h.position_mm - p) for h in spots) < 5.0
    assert len(spots) == 2
    written = save_gamma_map(mosaic, tmp_path)
    with np.load(written[0]) as npz:
        assert np.allclose(npz["patch1_T_tissue_patch"], T_b)
        cover = npz["patch1_coverage_counts"]
        assert np.nanmax(cover) > 0
    header = written[1].read_bytes().split(b"end_header\n")[0].decode()
    assert "property float coverage_counts" in header
    n_vertices = int(header.split("element vertex ")[1].split()[0])
    read = sum(int(np.isfinite(p.values()).sum()) for p in mosaic.patches)
    assert n_vertices == read


def test_a_registered_view_fills_what_the_first_view_could_not_see():
    """A hole of the reference view (the probe hid the tissue) takes the tissue a later view
    from another pose shows there, on the plane; cells elsewhere do not move."""
    depth = np.full((256, 320), 110.0, np.float32)
    depth[100:150, 120:180] = 0.0  # hidden in the first view
    mosaic = GammaMosaic(GammaMap(SurfaceEstimate(depth, CAM, "holed"), CountModel(), step=4))
    first = mosaic.first
    hole = ~first.known.copy()
    before = first.points.copy()
    second, T = _plane_view(10.0)
    filled = mosaic.fill_holes(second, T)
    assert filled == hole.sum() and first.known.all()
    np.testing.assert_allclose(first.points[hole][:, 2], 110.0, atol=1e-4)
    np.testing.assert_array_equal(first.points[~hole], before[~hole])
    assert mosaic.add_patch(second, T) is None  # a shifted view of the same site: no patch

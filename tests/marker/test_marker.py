import json
import math

import cv2
import numpy as np
import pytest

from radioguide.errors import ConfigError, DataError
from radioguide.marker import MarkerDesign, load_marker, write_marker


def _texture_coords(design, xyz, size):
    w, h = size
    theta = np.mod(np.arctan2(xyz[:, 1], xyz[:, 0]), 2 * np.pi)
    u = w * theta / (2 * np.pi)
    v = h * (-xyz[:, 2] - design.z_near_mm) / (design.z_far_mm - design.z_near_mm)
    return np.column_stack([u, v]) - 0.5  # continuous texture coords -> pixel-centre coords


def test_adjacent_lines_are_coplanar():
    d = MarkerDesign.for_working_range()
    for line in range(d.n_lines):
        pts = np.array([f.xyz for f in d.features() if f.line in (line, (line + 1) % d.n_lines)])
        centred = pts - pts.mean(0)
        assert np.linalg.svd(centred, compute_uv=False)[-1] < 1e-9
        assert np.allclose(np.hypot(pts[:, 0], pts[:, 1]), d.radius_mm)


def test_dot_centres_in_the_texture_follow_the_mapping():
    d = MarkerDesign.for_working_range()
    img = d.texture(40.0)
    gray = cv2.cvtColor(img, cv2.COLOR_RGB2GRAY)
    n, labels, stats, centroids = cv2.connectedComponentsWithStats((gray < 128).astype(np.uint8))
    dots = d.points("dot")
    expected = _texture_coords(d, dots, (img.shape[1], img.shape[0]))
    small = [centroids[k] for k in range(1, n)
             if stats[k, cv2.CC_STAT_AREA] < math.pi * (d.dot_diameter_mm * 25) ** 2]
    small = np.array(small)
    dist = np.linalg.norm(expected[:, None] - small[None], axis=2).min(1)
    assert dist.max() < 0.15  # texels


def test_vertices_in_the_texture_follow_the_mapping():
    d = MarkerDesign.for_working_range()
    img = d.texture(40.0)
    gray = cv2.cvtColor(img, cv2.COLOR_RGB2GRAY).astype(np.float32)
    expected = _texture_coords(d, d.points("vertex"), (img.shape[1], img.shape[0]))
    crit = (cv2.TERM_CRITERIA_EPS | cv2.TERM_CRITERIA_COUNT, 100, 1e-4)
    refined = cv2.cornerSubPix(gray, expected.astype(np.float32).reshape(-1, 1, 2) + 1.3,
                               (9, 9), (-1, -1), crit).reshape(-1, 2)
    assert np.abs(refined - expected).max() < 0.2


def test_marker_files_round_trip(tmp_path):
    d = MarkerDesign.for_working_range(far_mm=180.0)
    path = write_marker(d, tmp_path, dpi=600)
    m = load_marker(path)
    n_face = 2 * d.face_dots + 1
    assert m.design == d and len(m.features) == d.n_lines * d.rows + n_face
    np.testing.assert_allclose(m.points(), d.points())
    meta = json.loads(path.read_text())
    assert meta["radius_mm"] == 6.0 and meta["z_far_mm"] == pytest.approx(d.z_far_mm)
    png = (tmp_path / "marker_print.png").read_bytes()
    assert b"pHYs" in png[:100]
    svg = (tmp_path / "marker_print.svg").read_text()
    assert f'width="{2 * math.pi * 6 + 20 + 38:.3f}mm"' in svg and "10 mm" in svg
    assert svg.count('fill="rgb(20,20,20)"') == d.rows * d.n_lines // 2 + (
        d.rows + 1) * d.n_lines // 2 + n_face
    img = cv2.imread(str(tmp_path / "marker_print.png"))
    assert img.shape[1] == round(2 * math.pi * 6 / 25.4 * 600)
    assert meta["face_textures"] == {"front": "marker_face_front.png",
                                     "back": "marker_face_back.png"}
    face = cv2.imread(str(tmp_path / "marker_face_back.png"))
    assert face.shape[:2] == (round(12 / 25.4 * 600),) * 2
    plain = MarkerDesign.for_working_range(face_code=False)
    thesis = write_marker(plain, tmp_path / "thesis")
    assert len(load_marker(thesis).features) == plain.n_lines * plain.rows
    assert not (tmp_path / "thesis" / "marker_face_front.png").exists()
    old = json.loads((tmp_path / "thesis" / "marker.json").read_text())
    for key in ("face_code", "face_dots", "face_dot_mm", "body_length_mm", "cable_radius_mm"):
        del old["design"][key]  # as written before the face code existed
    (tmp_path / "thesis" / "marker.json").write_text(json.dumps(old))
    loaded = load_marker(tmp_path / "thesis" / "marker.json").design
    assert not loaded.face_code and loaded.z_far_mm == pytest.approx(plain.z_far_mm)
    np.testing.assert_allclose(loaded.points(), plain.points())


def test_malformed_marker_json(tmp_path):
    (tmp_path / "marker.json").write_text("{not json")
    with pytest.raises(DataError, match="malformed"):
        load_marker(tmp_path / "marker.json")
    (tmp_path / "marker.json").write_text(json.dumps({"design": {}, "features": []}))
    with pytest.raises(DataError, match="malformed"):
        load_marker(tmp_path / "marker.json")
    with pytest.raises(DataError, match="not found"):
        load_marker(tmp_path / "nothing.json")


def test_bad_designs():
    with pytest.raises(ConfigError):
        MarkerDesign(n_lines=5)
    with pytest.raises(ConfigError):
        MarkerDesign(square_mm=3.0)


@pytest.mark.parametrize("face", ["front", "back"])
def test_face_dots_in_the_face_texture_follow_the_mapping(face):
    d = MarkerDesign.for_working_range()
    s = 40.0
    img = d.face_texture(face, s)
    n, _, _, centroids = cv2.connectedComponentsWithStats(
        (cv2.cvtColor(img, cv2.COLOR_RGB2GRAY) < 128).astype(np.uint8))
    xyz = d.points(f"{face}_dot")
    assert n - 1 == len(xyz) == d.face_dots + (face == "front")
    np.testing.assert_allclose(xyz[:, 2], 0.0 if face == "front" else -d.body_length_mm)
    sign = 1.0 if face == "front" else -1.0  # both as seen from outside the probe
    expected = np.column_stack([(xyz[:, 0] + d.radius_mm) * s,
                                (d.radius_mm - sign * xyz[:, 1]) * s])
    dist = np.linalg.norm(expected[:, None] - (centroids[1:] + 0.5)[None], axis=2).min(1)
    assert dist.max() < 0.15  # texels


def test_the_face_code_leaves_the_lines_as_in_the_thesis_design():
    d = MarkerDesign.for_working_range()
    thesis = MarkerDesign.for_working_range(face_code=False)
    assert thesis.length_mm == d.length_mm and thesis.z_far_mm == d.z_far_mm
    np.testing.assert_array_equal(thesis.texture(40.0), d.texture(40.0))
    np.testing.assert_allclose(d.points("dot"), thesis.points("dot"))
    assert len(d.features()) == len(thesis.features()) + 2 * d.face_dots + 1
    with pytest.raises(ConfigError):
        thesis.face_texture("front")
    with pytest.raises(ConfigError, match="cable"):
        MarkerDesign(cable_radius_mm=3.5)

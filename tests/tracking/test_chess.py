import cv2
import numpy as np

from radioguide.tracking.chess import chess_corners, chess_response


def _checkerboard(square=24, n=6, offset=(30.3, 40.7), size=(260, 260)):
    """A checkerboard drawn with exact area coverage (8x supersampling), and its inner corners."""
    s = 8
    h, w = size
    yy, xx = np.mgrid[: h * s, : w * s]
    x = (xx + 0.5) / s - 0.5 - offset[0]
    y = (yy + 0.5) / s - 0.5 - offset[1]
    inside = (x >= 0) & (y >= 0) & (x < n * square) & (y < n * square)
    black = ((np.floor(x / square) + np.floor(y / square)) % 2 == 0) & inside
    img = np.where(black, 30.0, 220.0).reshape(h, s, w, s).mean(axis=(1, 3))
    corners = np.array([[offset[0] + i * square, offset[1] + j * square]
                        for j in range(1, n) for i in range(1, n)])
    return img.astype(np.uint8), corners


def test_finds_every_inner_corner_to_subpixel():
    img, corners = _checkerboard()
    rng = np.random.default_rng(0)
    noisy = np.clip(img + rng.normal(0, 3, img.shape), 0, 255).astype(np.uint8)
    pts, resp = chess_corners(noisy, radius=5)
    dist = np.linalg.norm(corners[:, None] - pts[None], axis=2)
    assert np.all(dist.min(1) < 0.15)  # every corner, to 0.15 px
    assert len(pts) == len(corners)  # and nothing else (no outer-edge or border responses)
    assert np.all(np.diff(resp) <= 0)


def test_response_prefers_x_junctions_over_edges_and_blobs():
    img = np.full((64, 64), 200, np.uint8)
    img[:, 32:] = 40  # an edge
    cv2.circle(img, (16, 16), 5, 40, -1)  # a blob on the bright side
    resp = chess_response(img, radius=5)
    assert resp.max() <= 0  # neither an edge nor a blob is a corner
    board, _ = _checkerboard(size=(200, 200))
    assert chess_response(board, radius=5).max() > 500  # strongly positive at the corners


def test_blank_and_tiny_images():
    assert len(chess_corners(np.full((50, 50), 128, np.uint8))[0]) == 0
    assert len(chess_corners(np.zeros((5, 5), np.uint8))[0]) == 0


def test_vertices_at_several_radii_are_merged_into_one_each():
    """The tracker's detector runs ChESS at several ring radii: each corner once."""
    from radioguide.tracking.detect import _vertices

    img, corners = _checkerboard(square=12)
    merged = _vertices(img, (3.0, 5.0, 2.0))
    assert len(merged) == len(corners)
    assert np.all(np.linalg.norm(corners[:, None] - merged[None], axis=2).min(1) < 0.3)
    gaps = np.linalg.norm(merged[:, None] - merged[None], axis=2) + 1e9 * np.eye(len(merged))
    assert gaps.min() > 2.0

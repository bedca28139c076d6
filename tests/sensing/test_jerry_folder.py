"""Jerry / Coffbee folders: labels, broken files, splits, normalised coordinates."""

import numpy as np
import pytest

from radioguide.errors import DataError
from radioguide.sensing.jerry_folder import (
    JerryFolder,
    grouped_split,
    normalised_to_pixels,
    pixels_to_normalised,
    read_label_file,
)


def test_broken_files_are_reported_and_the_rest_stays_usable(coffbee, tmp_path):
    import shutil

    root = tmp_path / "broken"
    shutil.copytree(coffbee, root)
    ids = sorted(p.stem for p in (root / "camera0" / "rgb").glob("*.jpg"))
    labels, _ = read_label_file(root / "laserptGT" / "CenterPt.txt")
    ids = [i for i in ids if i in labels]
    (root / "camera0" / "rgb" / f"{ids[0]}.jpg").unlink()  # no laser-off image
    ann = root / "line_annotation_sample" / f"{ids[1]}.txt"
    ann.write_text("\n".join(ann.read_text().splitlines()[:40]) + "\n")  # 40 of 50 points
    text = (root / "laserptGT" / "CenterPt.txt").read_text().replace(
        f"{ids[2]}.jpg, ", f"{ids[2]}.jpg, nan, ", 1)
    text += f"{ids[-1]}.jpg, 5000.0, 3.0\n"  # outside the image (overrides the good label)
    (root / "laserptGT" / "CenterPt.txt").write_text(text)
    ds = JerryFolder(root, "all")
    report = "\n".join(ds.problems)
    assert f"{ids[0]}.jpg: missing" in report
    assert "40 axis points, expected 50" in report
    assert "CenterPt.txt:" in report and "outside" in report
    assert len(ds) == len(ids) - 4 and all(f.frame_id not in ids[:3] for f in ds.frames)


def test_grouped_split_keeps_neighbours_together():
    ids = [f"{i:05d}" for i in range(100)]
    parts = grouped_split(ids, group_size=10, seed=3)
    assert sum(len(v) for v in parts.values()) == 100
    groups = {k: {int(i) // 10 for i in v} for k, v in parts.items()}
    assert not (groups["train"] & groups["test"]) and not (groups["train"] & groups["val"])
    assert len(parts["train"]) == 70
    with pytest.raises(DataError):
        JerryFolder("/nonexistent", "train")


def test_normalised_coordinates_follow_the_image_content():
    # a bright pixel of a 40 x 20 image lands, after a 4x area-downscale, in the input pixel
    # whose normalised span contains the pixel's normalised coordinate
    import cv2

    img = np.zeros((20, 40), np.float32)
    img[9:11, 26:30] = 1.0  # centre (27.5, 9.5)
    small = cv2.resize(img, (10, 5), interpolation=cv2.INTER_AREA)
    ys, xs = np.nonzero(small)
    centre = np.array([np.average(xs + 0.5, weights=small[ys, xs]),
                       np.average(ys + 0.5, weights=small[ys, xs])]) / [10, 5]
    norm = pixels_to_normalised(np.array([27.5, 9.5]), np.array([0.25, 0.25]), np.zeros(2),
                                (5, 10))
    assert np.allclose(norm, centre, atol=1e-6)
    assert np.allclose(normalised_to_pixels(norm, np.array([0.25, 0.25]), np.zeros(2), (5, 10)),
                       [27.5, 9.5])

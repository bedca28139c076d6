"""The Jerry / Coffbee dataset for the networks: normalised inputs and labels."""

import numpy as np

from radioguide.sensing.jerry import JerryDataset
from radioguide.sensing.jerry_folder import normalised_to_pixels


def test_loader_gives_normalised_points_and_labels(coffbee):
    ds = JerryDataset(coffbee, "all", size=(64, 96), stereo=True)
    assert len(ds) >= 3 and ds.problems == []
    s = ds[0]
    assert s["image"].shape == (6, 64, 96)
    assert s["points"].shape == (50, 2) and float(s["points"].min()) >= -0.05
    f = ds.frames[0]
    back = normalised_to_pixels(s["target"].double().numpy(), s["scale"].numpy(),
                                s["offset"].numpy(), (64, 96))
    assert np.allclose(back, f.target_px, atol=1e-3)
    padded = JerryDataset(coffbee, "all", size=(96, 96), fit="pad")[0]
    assert padded["image"].shape == (3, 96, 96) and float(padded["offset"][1]) > 0
    back = normalised_to_pixels(padded["target"].double().numpy(), padded["scale"].numpy(),
                                padded["offset"].numpy(), (96, 96))
    assert np.allclose(back, f.target_px, atol=1e-3)

"""The EndoVis binary-tool layout on a small fixture made from phantom renders."""

import cv2
import numpy as np
import pytest
import torch

from radioguide.errors import DataError
from radioguide.phantom.stereo_data import PhantomStereo
from radioguide.segmentation import EndoVisTools

SIZE = (64, 96)


@pytest.fixture(scope="module")
def phantom():
    return PhantomStereo(2, (128, 192), seed=4)


def _sequence(root, phantom, masks="binary"):
    for sub in ("left_frames", "right_frames"):
        (root / sub).mkdir(parents=True)
    for i in range(2):
        left, right, *_ = phantom.raw(i)
        tool = phantom.masks(i)[0]
        cv2.imwrite(str(root / "left_frames" / f"frame{i:03d}.png"), left[..., ::-1])
        cv2.imwrite(str(root / "right_frames" / f"frame{i:03d}.png"), right[..., ::-1])
        if masks == "binary":
            (root / "binary_masks").mkdir(exist_ok=True)
            cv2.imwrite(str(root / "binary_masks" / f"frame{i:03d}.png"),
                        tool.astype(np.uint8) * 255)
        else:  # 2017 release: one mask per instrument part, labels 10 / 20
            for name, part, value in (("Left_Prograsp_Forceps", slice(None, 64), 10),
                                      ("Right_Large_Needle_Driver", slice(64, None), 20)):
                folder = root / "ground_truth" / f"{name}_labels"
                folder.mkdir(parents=True, exist_ok=True)
                m = np.zeros_like(tool, dtype=np.uint8)
                m[:, part] = tool[:, part] * value
                cv2.imwrite(str(folder / f"frame{i:03d}.png"), m)
    return root


@pytest.mark.parametrize("masks", ["binary", "per_instrument"])
def test_loader_reads_images_and_the_tool_mask(tmp_path, phantom, masks):
    _sequence(tmp_path / "instrument_dataset_1", phantom, masks)
    ds = EndoVisTools(tmp_path, SIZE)
    assert len(ds) == 2
    s = ds[1]
    truth = cv2.resize(phantom.masks(1)[0].astype(np.uint8), (96, 64),
                       interpolation=cv2.INTER_NEAREST)
    assert bool(s["has_mask"]) and torch.equal(s["mask"][0], torch.from_numpy(truth).float())
    assert s["left"].shape == (3, *SIZE) and not bool(s["has_depth"])


def test_bad_masks_and_missing_partner(tmp_path, phantom):
    root = _sequence(tmp_path / "seq_1", phantom)
    cv2.imwrite(str(root / "binary_masks" / "frame000.png"), np.full((128, 192), 7, np.uint8))
    with pytest.raises(DataError, match="outside the binary class set"):
        EndoVisTools(root, SIZE)[0]
    cv2.imwrite(str(root / "binary_masks" / "frame000.png"), np.zeros((10, 10), np.uint8))
    with pytest.raises(DataError, match="differ in size"):
        EndoVisTools(root, SIZE)[0]
    (root / "right_frames" / "frame001.png").unlink()
    with pytest.raises(DataError, match="no stereo partner"):
        EndoVisTools(root, SIZE)
    assert len(EndoVisTools(root, SIZE, require_right=False)) == 2
    with pytest.raises(DataError, match="no EndoVis sequence"):
        EndoVisTools(tmp_path / "seq_1" / "left_frames", SIZE)

"""Property tests of every parser of user files: whatever the file holds, the parser returns a
valid value or raises radioguide's own one-line error, never anything else; valid contents
round-trip. Seeded (``derandomize``), so every machine tries the same cases."""

from __future__ import annotations

import json
import math
import shutil
import string
import tempfile
from pathlib import Path

import cv2
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from radioguide.errors import RadioguideError

SETTINGS = settings(max_examples=60, deadline=None, derandomize=True)

# what a hand-edited YAML or JSON file may hold where a number or a list is expected
scalars = st.one_of(st.none(), st.booleans(), st.integers(-10**30, 10**30),
                    st.floats(allow_nan=True, allow_infinity=True),
                    st.text(string.ascii_letters + string.digits + " _-.", max_size=10))
values = st.one_of(scalars, st.lists(scalars, max_size=4),
                   st.dictionaries(st.text(string.ascii_lowercase, min_size=1, max_size=8),
                                   scalars, max_size=3))


_DIR = Path(tempfile.mkdtemp(prefix="radioguide-prop-"))
_COUNT = [0]


@pytest.fixture(scope="module", autouse=True)
def _cleanup():
    yield
    shutil.rmtree(_DIR, ignore_errors=True)


def _file(name: str, data: str | bytes) -> Path:
    _COUNT[0] += 1
    path = _DIR / f"{_COUNT[0]}-{name}"
    if isinstance(data, bytes):
        path.write_bytes(data)
    else:
        path.write_text(data, encoding="utf-8")
    return path


def _valid_or_one_line(parse, path: Path):
    """``parse(path)``, or None after checking the error is radioguide's own and one line."""
    try:
        return parse(path)
    except RadioguideError as exc:
        assert "\n" not in str(exc) and str(exc), repr(str(exc))
        return None


# --- counts CSV ---------------------------------------------------------------------------

cells = st.one_of(st.floats(allow_nan=True, allow_infinity=True).map(repr),
                  st.integers(-10**25, 10**25).map(str),
                  st.text(string.printable.replace("\r", ""), max_size=6))


@SETTINGS
@given(header=st.sampled_from(["time_s,counts", "\ufefftime_s,counts,dwell_s",
                               " time_s , counts ", "counts,time_s", "t,c", ""]),
       rows=st.lists(st.lists(cells, min_size=1, max_size=4), max_size=6))
def test_counts_csv_is_valid_or_a_one_line_error(header, rows):
    from radioguide.gamma import read_counts_csv
    from radioguide.gamma.readings import MAX_RATE_CPS

    text = header + "\n" + "".join(",".join(r) + "\n" for r in rows)
    readings = _valid_or_one_line(read_counts_csv, _file("c.csv", text))
    for r in readings or []:
        assert math.isfinite(r.time_s) and r.dwell_s > 0 and isinstance(r.counts, int)
        assert 0 <= r.counts <= MAX_RATE_CPS * r.dwell_s
    times = [r.time_s for r in readings or []]
    assert times == sorted(times)


@SETTINGS
@given(st.lists(st.tuples(st.floats(0, 1e4), st.integers(0, 10**5),
                          st.floats(0.01, 10.0)), max_size=8))
def test_counts_csv_round_trips(readings):
    from radioguide.gamma import read_counts_csv

    readings = sorted(readings)
    text = "time_s,counts,dwell_s\n" + "".join(f"{t!r},{c},{d!r}\n" for t, c, d in readings)
    back = read_counts_csv(_file("c.csv", text))
    assert [(r.time_s, r.counts, r.dwell_s) for r in back] == readings


@SETTINGS
@given(st.binary(max_size=64))
def test_counts_csv_of_any_bytes(data):
    from radioguide.gamma import read_counts_csv

    _valid_or_one_line(read_counts_csv, _file("c.csv", data))


# --- calibration YAML ---------------------------------------------------------------------

numbers = st.floats(allow_nan=True, allow_infinity=True, width=64)


@SETTINGS
@given(fx=st.one_of(numbers, st.floats(100, 2000)), cx=st.one_of(numbers, st.floats(0, 640)),
       t=st.one_of(numbers, st.floats(-20, 20)), k1=st.one_of(numbers, st.floats(-1, 1)),
       r_scale=st.sampled_from([1.0, 1.0, -1.0, 2.0]), width=st.integers(-5, 5000))
def test_calibration_is_plausible_or_a_one_line_error(fx, cx, t, k1, r_scale, width):
    from radioguide.geometry.stereo import load_stereo_calibration

    path = _file("rig.yaml", "")
    K = np.array([[fx, 0, cx], [0, fx, 240.0], [0, 0, 1]])
    fs = cv2.FileStorage(str(path), cv2.FILE_STORAGE_WRITE)
    for key, mat in (("M1", K), ("D1", np.array([[k1, 0, 0, 0, 0]])), ("M2", K),
                     ("D2", np.zeros((1, 5))), ("R", r_scale * np.eye(3)),
                     ("T", np.array([[t], [0.0], [0.0]]))):
        fs.write(key, mat)
    fs.write("image_width", width)
    fs.write("image_height", 480)
    fs.release()
    rig = _valid_or_one_line(load_stereo_calibration, path)
    if rig is not None:
        f = rig.left.K[0, 0]
        assert 0.05 * rig.left.width <= f <= 50 * rig.left.width
        assert 0.1 <= rig.baseline_mm <= 2000 and abs(np.linalg.det(rig.R) - 1) < 1e-6


@SETTINGS
@given(st.one_of(st.binary(max_size=80), st.text(max_size=80)))
def test_calibration_of_any_content(data):
    from radioguide.geometry.stereo import load_stereo_calibration

    _valid_or_one_line(lambda p: load_stereo_calibration(p, image_size=(640, 480)),
                       _file("rig.yaml", data))


# --- marker.json --------------------------------------------------------------------------

@pytest.fixture(scope="module")
def marker_json(tmp_path_factory) -> Path:
    from radioguide.marker import MarkerDesign, write_marker

    return write_marker(MarkerDesign.for_working_range(), tmp_path_factory.mktemp("mk"))


DESIGN_KEYS = ["radius_mm", "n_lines", "rows", "square_mm", "dot_diameter_mm", "z_near_mm",
               "face_code", "face_dots", "body_length_mm", "cable_radius_mm"]


@SETTINGS
@given(key=st.sampled_from([*DESIGN_KEYS, "features", "texture_size_px", "radius_mm"]),
       value=values, top=st.booleans())
def test_marker_json_is_consistent_or_a_one_line_error(marker_json, key, value, top):
    from radioguide.marker import load_marker

    meta = json.loads(marker_json.read_text())
    (meta if top or key not in DESIGN_KEYS else meta["design"])[key] = value
    path = marker_json.parent / "edited.json"
    path.write_text(json.dumps(meta))
    marker = _valid_or_one_line(load_marker, path)
    if marker is not None:  # what loads is what its design generates
        assert len(marker.features) == len(marker.design.features())
        assert all(math.isfinite(c) for f in marker.features for c in f.xyz)


@settings(max_examples=8, deadline=None, derandomize=True)
@given(radius=st.floats(3.0, 8.0), far=st.floats(120.0, 260.0),
       face_code=st.booleans())
def test_marker_json_round_trips(radius, far, face_code):
    from radioguide.errors import ConfigError
    from radioguide.marker import MarkerDesign, load_marker, write_marker

    try:
        design = MarkerDesign.for_working_range(radius_mm=radius, far_mm=far,
                                                face_code=face_code)
    except ConfigError:
        return  # a combination the design rules refuse
    folder = _DIR / f"mk{radius:.3f}-{far:.1f}-{face_code}"
    loaded = load_marker(write_marker(design, folder, dpi=150.0))
    assert loaded.design == design


# --- protocol YAML and training configs ---------------------------------------------------

PROTOCOL_KEYS = ["backend", "setups", "positions", "step_deg", "captures", "exposure_us",
                 "white_balance", "settle_s", "simulation", "split_seed", "devices"]
TRAIN_KEYS = ["method", "height", "width", "batch_size", "epochs", "max_steps", "max_seconds",
              "lr", "lr_drop_epoch", "lr_drop_factor", "seed", "num_workers", "amp", "device",
              "data", "model"]


def _yaml(mapping: dict) -> str:
    import yaml

    return yaml.safe_dump(mapping, allow_unicode=True)


@SETTINGS
@given(st.dictionaries(st.sampled_from(PROTOCOL_KEYS), values, min_size=1, max_size=4))
def test_protocol_is_valid_or_a_one_line_error(entries):
    from radioguide.acquisition import load_protocol

    proto = _valid_or_one_line(load_protocol, _file("protocol.yaml", _yaml(entries)))
    if proto is not None:
        assert proto.setups >= 1 and proto.positions >= 1 and math.isfinite(proto.step_deg)
        assert proto.exposure_us is None or proto.exposure_us > 0
        assert proto.white_balance is None or len(proto.white_balance) == 2


@pytest.mark.learn
@SETTINGS
@given(st.dictionaries(st.sampled_from(TRAIN_KEYS), values, min_size=1, max_size=4),
       st.sampled_from(["m3depth", "unet", "sensing", None]))
def test_training_config_is_valid_or_a_one_line_error(entries, method):
    from radioguide.learn.config import load_train_config

    if method is not None:
        entries = {**entries, "method": method}
    cfg = _valid_or_one_line(load_train_config, _file("train.yaml", _yaml(entries)))
    if cfg is not None:
        assert cfg.height % 32 == 0 and cfg.batch_size >= 1 and cfg.lr > 0
        assert cfg.max_seconds is None or cfg.max_seconds > 0
        assert all(isinstance(getattr(cfg, k), int) for k in ("height", "width", "epochs"))


@pytest.mark.parametrize("parser", ["protocol", pytest.param("train", marks=pytest.mark.learn)])
@SETTINGS
@given(st.one_of(st.binary(max_size=60), st.text(max_size=60)))
def test_yaml_configs_of_any_content(parser, data):
    if parser == "protocol":
        from radioguide.acquisition import load_protocol as parse
    else:
        from radioguide.learn.config import load_train_config as parse
    _valid_or_one_line(parse, _file("any.yaml", data))

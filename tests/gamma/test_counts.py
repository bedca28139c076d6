import io
import math

import numpy as np
import pytest

from radioguide.errors import DataError
from radioguide.gamma import (
    TC99M_HALF_LIFE_S,
    CountModel,
    CountReading,
    SourceInCamera,
    align_to_frames,
    background_rate,
    decay_factor,
    read_count_stream,
    read_counts_csv,
)

SRC = SourceInCamera(np.array([0.0, 0.0, 100.0]), 0.0, 1.0, np.array([0.0, 0.0, -1.0]))


def test_count_model_terms_are_analytic():
    m = CountModel(background_cps=0.0)
    axis = np.array([0.0, 0.0, 1.0])
    on_axis = [m.rate(np.array([0, 0, 100.0 - d]), axis, [SRC]) for d in (10.0, 20.0, 40.0)]
    # inverse square about d0 behind the face
    for d, r in zip((10.0, 20.0, 40.0), on_axis, strict=True):
        assert r == pytest.approx(1e4 * 4.0 ** 2 / (d + 4.0) ** 2, rel=1e-12)
    # half the rate at half the FWHM off the axis
    half = math.radians(20.0)
    tip = np.array([0.0, 0.0, 80.0])
    tilted = np.array([math.sin(half), 0.0, math.cos(half)])
    assert m.rate(tip, tilted, [SRC]) / m.rate(tip, axis, [SRC]) == pytest.approx(0.5)
    # attenuation through 10 mm of tissue at 0.15 /cm
    deep = SourceInCamera(np.array([0.0, 0.0, 110.0]), 10.0, 1.0, np.array([0.0, 0.0, -1.0]))
    shallow = SourceInCamera(np.array([0.0, 0.0, 110.0]), 0.0, 1.0, np.array([0.0, 0.0, -1.0]))
    assert m.rate(tip, axis, [deep]) / m.rate(tip, axis, [shallow]) == pytest.approx(
        math.exp(-0.15))
    # 99mTc decay: half after 6.01 h
    assert decay_factor(TC99M_HALF_LIFE_S) == pytest.approx(0.5)
    assert m.rate(tip, axis, [SRC], elapsed_s=2 * TC99M_HALF_LIFE_S) == pytest.approx(
        0.25 * m.rate(tip, axis, [SRC]))


def test_counts_are_poisson():
    m = CountModel()
    rng = np.random.default_rng(0)
    c = np.array([m.sample(250.0, 0.04, rng) for _ in range(20000)])
    assert c.mean() == pytest.approx(10.0, rel=0.02) and c.var() == pytest.approx(10.0, rel=0.05)


def test_counts_csv_and_bad_rows(tmp_path):
    good = tmp_path / "c.csv"
    good.write_text("time_s,counts,dwell_s\n0.00,3,0.04\n0.04,5,0.04\n\n0.08,7\n")
    r = read_counts_csv(good)
    assert [x.counts for x in r] == [3, 5, 7] and r[2].dwell_s == pytest.approx(0.1)
    cases = {"time_s,counts\n0.0,3\n0.1,x\n": "line 3",
             "time_s,counts\n0.2,3\n0.1,4\n": "line 3: time goes backwards",
             "time,value\n0,1\n": "line 1",
             "time_s,counts\n0.0,-2\n": "line 2: counts must be"}
    for text, message in cases.items():
        bad = tmp_path / "bad.csv"
        bad.write_text(text)
        with pytest.raises(DataError, match=message):
            read_counts_csv(bad)
    with pytest.raises(DataError, match="empty"):
        (tmp_path / "e.csv").write_text("")
        read_counts_csv(tmp_path / "e.csv")


def test_stream_skips_and_reports_bad_lines():
    errors: list[str] = []
    text = io.StringIO("# probe v1\n0.00 3 0.04\n0.04,x\n0.08 5\n0.02 1\n0.12, 6, 0.04\n")
    r = list(read_count_stream(text, errors=errors))
    assert [x.counts for x in r] == [3, 5, 6]
    assert errors[0].startswith("line 3") and "line 5: time goes backwards" in errors[1]


def test_alignment_to_frames():
    from radioguide.gamma import CountReading

    times = np.arange(5) * 0.04
    readings = [CountReading(0.001, 2, 0.04), CountReading(0.041, 3, 0.04),
                CountReading(0.05, 1, 0.01), CountReading(0.5, 9, 0.04)]  # last: after the video
    aligned = align_to_frames(readings, times)
    assert aligned.counts.tolist() == [2, 4, 0, 0, 0] and aligned.dwell_s[1] == pytest.approx(0.05)
    assert aligned.frame_of.tolist() == [0, 1, 1, -1]
    assert aligned.used() == 3 and aligned.used(n_frames=1) == 1


def test_background_rate_over_a_window_of_readings():
    readings = [CountReading(0.1 * k, c, 0.1) for k, c in enumerate([2, 1, 3, 2, 40, 55], 1)]
    # dwells ending at 0.1 ... 0.4 s lie within 0-0.4 s: 8 counts in 0.4 s
    assert background_rate(readings, 0.0, 0.4) == pytest.approx(20.0)
    assert background_rate(readings, 0.05, 0.4) == pytest.approx(6 / 0.3)  # the first starts at 0
    with pytest.raises(DataError, match="no counts reading"):
        background_rate(readings, 0.61, 0.9)
    with pytest.raises(DataError, match="empty"):
        background_rate(readings, 0.4, 0.4)
    with pytest.raises(DataError, match="no counts within"):
        background_rate([CountReading(0.1, 0, 0.1)], 0.0, 0.1)


def test_a_spreadsheets_byte_order_mark_and_padded_header_are_accepted(tmp_path):
    path = tmp_path / "c.csv"
    path.write_bytes("\ufeff Time_s , counts , dwell_s \n0.1, 5, 0.1\n".encode())
    assert read_counts_csv(path) == [CountReading(0.1, 5, 0.1)]
    path.write_bytes(b"\x00\x01binary")
    with pytest.raises(DataError, match="not a text"):
        read_counts_csv(path)
    path.write_text("time_s,counts\n0.0,100000000\n")  # 1e8 counts in the default 0.1 s dwell
    with pytest.raises(DataError, match="beyond what a gamma probe can count"):
        read_counts_csv(path)

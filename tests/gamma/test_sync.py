"""The probe-to-video offset fitted from the counts (``radioguide calibrate sync``).

A phantom session whose readings are stamped 150 ms late: the fit recovers the offset, and
the hot spots land on the sources with it but not without it.
"""

from __future__ import annotations

import json

import numpy as np
import pytest
from typer.testing import CliRunner

from radioguide.cli.main import app
from radioguide.errors import DataError
from radioguide.gamma import CountModel, GammaMap, align_to_frames
from radioguide.gamma.readings import CountReading
from radioguide.gamma.sync import estimate_count_offset
from radioguide.utils.jsonio import dumps_clean

TRUE_OFFSET_S = 0.15


@pytest.fixture(scope="module")
def session():
    """A fast 4 s sweep over two 10 MBq sources (a timing calibration), 480 x 384.

    At 320 x 256 the sweep's hot spots lay 2.1-5.2 mm from the sources whatever the offset
    (seeds 0-2, the offset exact): the resolution's limit, not the timing's.
    """
    from radioguide.phantom.demo import DemoConfig, run_demo

    cfg = DemoConfig(frames=100, width=480, height=384, seed=0, revisits=0, background_s=0,
                     source_activity_mbq=10.0)
    res = run_demo(cfg)
    late = [CountReading(o.time_s + TRUE_OFFSET_S, o.counts, o.dwell_s) for o in res.outputs]
    return res, late


def _arrays(outputs):
    times = np.array([o.time_s for o in outputs])
    T = np.array([o.track.T_cam_probe for o in outputs])
    hits = np.array([o.sensing.point_mm if o.sensing is not None and o.sensing.found
                     else [np.nan] * 3 for o in outputs])
    return times, T, hits


def _hot_spot_errors(res, readings, offset_s):
    """Each source's distance to its nearest hot spot, the counts given with ``offset_s``."""
    times, _, _ = _arrays(res.outputs)
    shifted = [CountReading(r.time_s - offset_s, r.counts, r.dwell_s) for r in readings]
    aligned = align_to_frames(shifted, times)
    pipe = res.pipeline
    # the background a reading over normal tissue gives (the count model's)
    gmap = GammaMap(pipe.surface, pipe.model, pipe.config.map_step,
                    background_cps=CountModel().background_cps)
    for o, c, d in zip(res.outputs, aligned.counts, aligned.dwell_s, strict=True):
        if o.sensing is not None and o.sensing.found and d > 0:
            gmap.add_reading(int(c), float(d), o.track.tip_mm, o.track.axis_dir,
                             o.sensing.distance_mm)
    spots = np.array([h.position_mm for h in gmap.hot_spots(2.0, 1e-3)]).reshape(-1, 3)
    return np.array([np.min(np.linalg.norm(spots - s, axis=1)) if len(spots) else np.inf
                     for s in res.sources_surface_mm])


def test_the_offset_is_recovered_and_moves_the_hot_spots_onto_the_sources(session):
    res, late = session
    est = estimate_count_offset(*_arrays(res.outputs), late)
    assert abs(est.offset_s - TRUE_OFFSET_S) <= 0.020, est.offset_s
    assert est.contrast > 2.0  # the passes over the sources pin it down
    given = _hot_spot_errors(res, late, est.offset_s)
    ignored = _hot_spot_errors(res, late, 0.0)
    print(f"offset {1000 * est.offset_s:.1f} ms; hot spot to source with it {given} mm, "
          f"without {ignored} mm")
    assert np.all(given <= 5.0), given
    assert np.max(ignored) > 5.0, ignored  # a 150 ms lag at this speed misplaces the map


def test_calibrate_sync_cli_and_flat_counts(session, tmp_path):
    res, late = session
    run_dir = tmp_path / "run"
    run_dir.mkdir()
    (run_dir / "frames.jsonl").write_text(
        "".join(dumps_clean(o.to_json()) + "\n" for o in res.outputs))
    rows = "".join(f"{r.time_s!r},{r.counts},{r.dwell_s!r}\n" for r in late)
    (tmp_path / "counts.csv").write_text("time_s,counts,dwell_s\n" + rows)
    runner = CliRunner()
    base = ["calibrate", "sync", "--run", str(run_dir)]
    got = runner.invoke(app, [*base, "--counts", str(tmp_path / "counts.csv"), "--out",
                              str(tmp_path / "sync.json")])
    assert got.exit_code == 0, got.stderr
    ms = json.loads((tmp_path / "sync.json").read_text())["count_offset_ms"]
    assert abs(ms - 1000 * TRUE_OFFSET_S) <= 20.0
    assert f"--count-offset-ms {ms:.0f}" in got.stdout
    # counts that carry no source (the probe never passed over one): refused, one line
    flat = "".join(f"{o.time_s!r},2,0.04\n" for o in res.outputs)
    (tmp_path / "flat.csv").write_text("time_s,counts,dwell_s\n" + flat)
    got = runner.invoke(app, [*base, "--counts", str(tmp_path / "flat.csv"), "--out",
                              str(tmp_path / "flat.json")])
    assert got.exit_code == 2 and "do not constrain" in got.stderr
    assert not (tmp_path / "flat.json").exists()
    # a live session's counts.csv: its applied offset is added back; a broken one is refused
    live = "".join(f"{r.time_s - 0.1!r},{r.counts},{r.dwell_s!r},,,0.1,{i}\n"
                   for i, r in enumerate(late))
    header = "time_s,counts,dwell_s,host_time_s,source_time_s,offset_s,frame\n"
    (tmp_path / "live.csv").write_text(header + live)
    got = runner.invoke(app, [*base, "--counts", str(tmp_path / "live.csv"), "--out",
                              str(tmp_path / "live.json")])
    assert got.exit_code == 0, got.stderr
    assert json.loads((tmp_path / "live.json").read_text())["count_offset_ms"] == pytest.approx(
        ms, abs=1.0)
    (tmp_path / "broken.csv").write_text(header + live.replace(",0.1,0\n", ",x,0\n", 1))
    got = runner.invoke(app, [*base, "--counts", str(tmp_path / "broken.csv"), "--out",
                              str(tmp_path / "broken.json")])
    assert got.exit_code == 2 and "offset_s" in got.stderr and "Traceback" not in got.stderr
    got = runner.invoke(app, [*base.copy()[:3], str(tmp_path), "--counts",
                              str(tmp_path / "counts.csv"), "--out", str(tmp_path / "x.json")])
    assert got.exit_code == 2 and "frames.jsonl" in got.stderr


def test_too_few_tracked_frames_are_refused():
    T = np.full((5, 4, 4), np.nan)
    with pytest.raises(DataError, match="tracked in fewer than two frames"):
        estimate_count_offset(np.arange(5) * 0.04, T, np.full((5, 3), np.nan), [])

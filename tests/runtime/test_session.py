"""The session loop from Python: the same frames as ``radioguide run``, its ends, its errors."""

from __future__ import annotations

import json

import numpy as np
import pytest
from typer.testing import CliRunner

from radioguide.cli.main import app
from radioguide.errors import DataError
from radioguide.gamma import align_to_frames, read_counts_csv
from radioguide.geometry.stereo import load_stereo_calibration
from radioguide.marker import load_marker
from radioguide.runtime import (
    ArPipeline,
    Frame,
    FrameCountsSource,
    FrameOutput,
    JsonLinesSink,
    OutputList,
    RecordingFrames,
    StopSession,
    VideoSink,
    run_session,
)
from radioguide.utils.frames import FrameSource
from tests.runtime.test_pipeline import _recording


@pytest.fixture(scope="module")
def recording(tmp_path_factory):
    root = _recording(tmp_path_factory.mktemp("rec"))
    (root / "counts.csv").write_text("time_s,counts\n0.0,3\n0.04,4\n0.08,2\n0.12,5\n")
    return root


def _session(root, sinks, **kwargs):
    left, right = FrameSource(root / "left"), FrameSource(root / "right")
    rig = load_stereo_calibration(root / "rig.yaml", image_size=left.size)
    pipeline = ArPipeline(rig, load_marker(root / "marker" / "marker.json").design)
    counts = align_to_frames(read_counts_csv(root / "counts.csv"),
                             np.arange(left.count) / left.fps)
    frames = RecordingFrames(left, left.fps, left.size, right)
    return run_session(frames, pipeline, sinks, FrameCountsSource(counts.counts,
                                                                  counts.dwell_s), **kwargs)


def _without_latency(lines):
    rows = [json.loads(line) for line in lines]
    for row in rows:
        row.pop("latency_ms")
    return rows


def test_the_library_session_writes_what_the_cli_writes(recording, tmp_path):
    stats = _session(recording, [VideoSink(tmp_path / "ar.mp4", 25.0, (320, 256)),
                                 JsonLinesSink(tmp_path / "frames.jsonl")])
    res = CliRunner().invoke(app, [
        "run", "--left", str(recording / "left"), "--right", str(recording / "right"),
        "--calib", str(recording / "rig.yaml"), "--marker",
        str(recording / "marker" / "marker.json"), "--counts", str(recording / "counts.csv"),
        "--out", str(tmp_path / "cli")])
    assert res.exit_code == 0, res.stderr
    ours = (tmp_path / "frames.jsonl").read_text().splitlines()
    theirs = (tmp_path / "cli" / "frames.jsonl").read_text().splitlines()
    assert _without_latency(ours) == _without_latency(theirs)
    summary = json.loads((tmp_path / "cli" / "summary.json").read_text())
    assert stats.processed == summary["frames"] == 4
    assert stats.detected == summary["detected"] and stats.end_reason == "the recording ended"
    assert [h.position_mm for h in stats.hot_spots] == [
        h["position_mm"] for h in summary["hot_spots"]]
    assert [json.loads(line)["counts"] for line in ours] == [3, 4, 2, 5]
    assert (tmp_path / "ar.mp4").stat().st_size > 0


class _StopAfter:
    """A sink that ends the session after ``n`` frames."""

    def __init__(self, n: int) -> None:
        self.n, self.seen = n, 0

    def __enter__(self):
        return self

    def __exit__(self, *exc: object) -> None:
        return None

    def write(self, frame: Frame, output: FrameOutput) -> None:
        self.seen += 1
        if self.seen == self.n:
            raise StopSession("enough")


def test_a_sink_stops_the_session_and_the_files_are_kept(recording, tmp_path):
    kept = OutputList()
    stats = _session(recording, [JsonLinesSink(tmp_path / "f.jsonl"), kept, _StopAfter(2)])
    assert stats.end_reason == "enough" and stats.processed == 2 and not stats.interrupted
    assert len((tmp_path / "f.jsonl").read_text().splitlines()) == 2 and len(kept.outputs) == 2


def test_max_frames_ends_the_session(recording, tmp_path):
    stats = _session(recording, [], max_frames=3)
    assert stats.processed == 3 and stats.end_reason == "3 frames processed"


def test_a_short_right_stream_is_an_error_and_leaves_no_file(recording, tmp_path):
    short = tmp_path / "right"
    short.mkdir()
    for p in sorted((recording / "right").iterdir())[:2]:
        (short / p.name).write_bytes(p.read_bytes())
    left = FrameSource(recording / "left")
    rig = load_stereo_calibration(recording / "rig.yaml", image_size=left.size)
    pipeline = ArPipeline(rig, load_marker(recording / "marker" / "marker.json").design)
    frames = RecordingFrames(left, left.fps, left.size, FrameSource(short), ("L", "R"))
    with pytest.raises(DataError, match="R: ends at frame 2, before L"):
        run_session(frames, pipeline, [JsonLinesSink(tmp_path / "f.jsonl")])
    assert not (tmp_path / "f.jsonl").exists()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["right"]  # no temporary file either


def test_a_count_offset_moves_the_readings_to_earlier_frames(recording, tmp_path):
    res = CliRunner().invoke(app, [
        "run", "--left", str(recording / "left"), "--right", str(recording / "right"),
        "--calib", str(recording / "rig.yaml"), "--marker",
        str(recording / "marker" / "marker.json"), "--counts", str(recording / "counts.csv"),
        "--count-offset-ms", "40", "--out", str(tmp_path / "o")])
    assert res.exit_code == 0, res.stderr
    lines = (tmp_path / "o" / "frames.jsonl").read_text().splitlines()
    # readings at 0, 40, 80, 120 ms counted 40 ms earlier: the first falls before the video
    assert [json.loads(line)["counts"] for line in lines] == [4, 2, 5, 0]
    summary = json.loads((tmp_path / "o" / "summary.json").read_text())
    assert summary["readings_dropped"] == 1

"""Live input through a virtual camera (a video file behind the camera interface)."""

import json
import time

import cv2
import numpy as np
import pytest

from radioguide.errors import DataError
from radioguide.live import CameraSource, StereoCamera, run_live

N_FRAMES = 24  # the side-by-side video's: about a second, time for the first surface


@pytest.fixture(scope="module")
def side_by_side(tmp_path_factory):
    """A side-by-side stereo video of the phantom (``N_FRAMES`` frames, 25 f/s) and its rig."""
    from radioguide.geometry.stereo import save_stereo_calibration
    from radioguide.marker import MarkerDesign, write_marker
    from radioguide.sim import LaparoscopeConfig, Renderer, Scene, SceneConfig, sweep_trajectory

    root = tmp_path_factory.mktemp("live")
    scene = Scene(SceneConfig(seed=1, probe_variant="marker",
                              laparoscope=LaparoscopeConfig(width=640, height=512)))
    renderer = Renderer(scene)
    writer = cv2.VideoWriter(str(root / "sbs.avi"), cv2.VideoWriter_fourcc(*"MJPG"), 25.0,
                             (1280, 512))
    for i, pose in enumerate(sweep_trajectory(scene, N_FRAMES, np.random.default_rng(0))):
        f = renderer.render_frame(pose, seed=i)
        writer.write(np.ascontiguousarray(np.hstack([f.left.rgb, f.right.rgb])[..., ::-1]))
    writer.release()
    save_stereo_calibration(scene.rig, root / "rig.yaml")
    write_marker(MarkerDesign.for_working_range(), root / "marker")
    return root, scene


def test_virtual_camera_is_paced_and_keeps_only_the_newest_frame(side_by_side):
    root, _ = side_by_side
    cam = CameraSource(str(root / "sbs.avi")).start()
    assert cam.fps == pytest.approx(25.0) and cam.size == (1280, 512)
    start = time.perf_counter()
    seen = []
    last = -1
    while (got := cam.newest(last, timeout=2.0)) is not None:
        seen.append(got.index)
        last = got.index
        time.sleep(0.1)  # a slow consumer: 10 f/s against 25 f/s
    elapsed = time.perf_counter() - start
    assert elapsed > (N_FRAMES - 1) / 25 * 0.8  # paced at the file's rate, not flat out
    assert cam.end_reason == "end of the video" and cam.captured == N_FRAMES
    assert seen == sorted(seen) and len(seen) < N_FRAMES and seen[-1] == N_FRAMES - 1  # drops
    with pytest.raises(DataError, match="did not open"):
        CameraSource(str(root / "missing.avi"))


def test_preloaded_virtual_camera_gives_the_files_frames(side_by_side):
    root, _ = side_by_side
    cap = cv2.VideoCapture(str(root / "sbs.avi"))
    expected = []
    while (got := cap.read())[0]:
        expected.append(cv2.cvtColor(got[1], cv2.COLOR_BGR2RGB))
    cap.release()
    cam = CameraSource(str(root / "sbs.avi"), preload=True).start()
    seen = []
    last = -1
    while (got := cam.newest(last, timeout=2.0)) is not None:
        seen.append(got)
        last = got.index
    assert cam.end_reason == "end of the video" and cam.captured == len(expected) == N_FRAMES
    for frame in seen:  # a fast consumer may still miss one; each frame it sees is exact
        assert np.array_equal(frame.rgb, expected[frame.index])
    with pytest.raises(DataError, match="too long to preload"):
        CameraSource(str(root / "sbs.avi"), preload=True,
                     preload_limit_bytes=5 * 1280 * 512 * 3)
    with pytest.raises(DataError, match="only a video file"):
        CameraSource(0, preload=True)


def test_live_session_runs_records_and_measures_latency(side_by_side, tmp_path):
    from radioguide.geometry.stereo import load_stereo_calibration
    from radioguide.marker import load_marker
    from radioguide.runtime import ArPipeline

    root, scene = side_by_side
    camera = StereoCamera(CameraSource(str(root / "sbs.avi")), side_by_side=True).start()
    assert camera.size == (640, 512) and camera.stereo
    pipe = ArPipeline(load_stereo_calibration(root / "rig.yaml"),
                      load_marker(root / "marker" / "marker.json").design)
    sent = []
    stats = run_live(camera, pipe, tmp_path / "out", on_frame=lambda o, t: sent.append(t))
    assert stats.end_reason == "end of the video"
    assert stats.processed + stats.dropped == N_FRAMES and stats.processed == len(sent)
    assert stats.detected >= stats.processed // 2
    lines = [json.loads(x) for x in (tmp_path / "out" / "frames.jsonl").read_text().splitlines()]
    assert len(lines) == stats.processed
    lat = [ln["latency_ms"]["capture_to_overlay"] for ln in lines]
    stages = [sum(v for k, v in ln["latency_ms"].items() if k != "capture_to_overlay")
              for ln in lines]
    assert all(a >= b for a, b in zip(lat, stages, strict=True))  # capture-to-overlay >= work
    assert sum(ln["dropped_before"] for ln in lines) == stats.dropped
    for name in ("input_left.avi", "input_right.avi", "ar.mp4"):
        cap = cv2.VideoCapture(str(tmp_path / "out" / name))
        assert int(cap.get(cv2.CAP_PROP_FRAME_COUNT)) == stats.processed, name
        cap.release()
    s = stats.summary()
    assert s["frames_processed"] == stats.processed and s["latency_ms"]["median"] > 0


def test_max_frames_and_bad_pairs(side_by_side, tmp_path):
    from radioguide.geometry.stereo import load_stereo_calibration
    from radioguide.marker import load_marker
    from radioguide.runtime import ArPipeline

    root, _ = side_by_side
    cam = CameraSource(str(root / "sbs.avi"))
    with pytest.raises(DataError, match="one camera"):
        StereoCamera(cam, cam, side_by_side=True)
    camera = StereoCamera(cam, side_by_side=True).start()
    pipe = ArPipeline(load_stereo_calibration(root / "rig.yaml"),
                      load_marker(root / "marker" / "marker.json").design)
    stats = run_live(camera, pipe, tmp_path / "o", max_frames=2)
    assert stats.processed == 2 and stats.end_reason == "2 frames processed"


def test_run_cli_live_with_a_virtual_camera(side_by_side, tmp_path):
    from typer.testing import CliRunner

    from radioguide.cli.main import app

    root, _ = side_by_side
    runner = CliRunner()
    base = ["run", "--calib", str(root / "rig.yaml"), "--marker",
            str(root / "marker" / "marker.json"), "--no-display"]
    res = runner.invoke(app, [*base, "--camera", str(root / "sbs.avi"), "--side-by-side",
                              "--max-frames", "2", "--out", str(tmp_path / "o")])
    assert res.exit_code == 0, res.stderr
    summary = json.loads((tmp_path / "o" / "summary.json").read_text())
    # the first and the last frame of the stream are always processed, whatever is dropped
    # between them on a slow machine: 2 frames whatever the speed
    assert summary["mode"] == "live" and summary["frames_processed"] == 2
    # preloaded, every frame; one surface only (--surface-every 0)
    res = runner.invoke(app, [*base, "--camera", str(root / "sbs.avi"), "--side-by-side",
                              "--camera-preload", "--surface-every", "0", "--out",
                              str(tmp_path / "p")])
    assert res.exit_code == 0, res.stderr
    frames = [json.loads(ln) for ln in (tmp_path / "p" / "frames.jsonl").read_text()
              .splitlines()]
    assert len(frames) >= 2 and {f["surface_update_from"] for f in frames} <= {None, 0}
    res = runner.invoke(app, [*base, "--camera", str(root / "nothing.avi"), "--out",
                              str(tmp_path / "x")])
    assert res.exit_code == 2 and "did not open" in res.stderr
    res = runner.invoke(app, [*base, "--camera", str(root / "sbs.avi"), "--out",
                              str(tmp_path / "y")])  # 1280 x 512 is not the rig's size
    assert res.exit_code == 2 and "calibration" in res.stderr
    res = runner.invoke(app, [*base, "--out", str(tmp_path / "z")])
    assert res.exit_code == 2 and "--left" in res.stderr


def test_run_cli_live_with_counts_over_tcp(side_by_side, tmp_path):
    import socket
    import threading

    from typer.testing import CliRunner

    from radioguide.cli.main import app
    from radioguide.probe import RECORD_COLUMNS

    root, _ = side_by_side
    server = socket.socket()
    server.bind(("127.0.0.1", 0))
    server.listen(1)
    port = server.getsockname()[1]
    stop = threading.Event()

    def serve():  # a probe bridge: a reading of 5 counts every 20 ms
        conn, _ = server.accept()
        with conn:
            while not stop.is_set():
                try:
                    conn.sendall(b"5\n")
                except OSError:
                    return
                time.sleep(0.02)

    thread = threading.Thread(target=serve, daemon=True)
    thread.start()
    base = ["run", "--calib", str(root / "rig.yaml"), "--marker",
            str(root / "marker" / "marker.json"), "--no-display", "--camera",
            str(root / "sbs.avi"), "--side-by-side", "--max-frames", "20"]
    runner = CliRunner()
    res = runner.invoke(app, [*base, "--counts", f"tcp://127.0.0.1:{port}?format=counts",
                              "--out", str(tmp_path / "o")])
    stop.set()
    thread.join(timeout=5)
    server.close()
    assert res.exit_code == 0, res.stderr
    out = tmp_path / "o"
    summary = json.loads((out / "summary.json").read_text())["counts"]
    rows = [ln.split(",") for ln in (out / "counts.csv").read_text().splitlines()]
    assert tuple(rows[0]) == RECORD_COLUMNS and summary["readings_used"] > 0
    # every reading received is recorded; those no frame came for have no frame
    assert len(rows) - 1 == summary["readings"] and summary["malformed_lines"] == 0
    assert sum(1 for r in rows[1:] if r[-1]) == summary["readings_used"]
    frames = [json.loads(ln) for ln in (out / "frames.jsonl").read_text().splitlines()]
    per_frame = {f["frame"]: f["counts"] for f in frames}
    recorded: dict[int, int] = {}
    for r in rows[1:]:
        if r[-1]:
            recorded[int(r[-1])] = recorded.get(int(r[-1]), 0) + int(r[1])
    # every reading handed to a frame is in counts.csv, under that frame
    assert {k: v for k, v in per_frame.items() if v} == recorded
    assert any(f["rate_cps"] for f in frames)
    # a source that cannot be opened, an unknown scheme, a URI for a recording: exit 2
    for counts, message in ((f"tcp://127.0.0.1:{port}", "cannot open"),
                            ("carrier-pigeon://x", "unknown count source")):
        res = runner.invoke(app, [*base, "--counts", counts, "--out", str(tmp_path / "x")])
        assert res.exit_code == 2 and message in res.stderr, res.stderr
    res = runner.invoke(app, ["run", "--left", str(root / "sbs.avi"), "--calib",
                              str(root / "rig.yaml"), "--marker",
                              str(root / "marker" / "marker.json"), "--counts",
                              "udp://127.0.0.1:9", "--out", str(tmp_path / "r")])
    assert res.exit_code == 2 and "needs --camera" in res.stderr
    # the recording replays to the same frames.jsonl: poses, sensing points, counts, surfaces
    assert (out / "session.json").is_file() and (out / "marker" / "marker.json").is_file()
    recorded_pipeline = json.loads((out / "session.json").read_text())["pipeline"]
    assert recorded_pipeline["stereo_symmetric"] is True  # how its surfaces were matched
    res = runner.invoke(app, ["run", "--replay", str(out), "--out", str(tmp_path / "rep")])
    assert res.exit_code == 0, res.stderr
    again = [json.loads(ln) for ln in (tmp_path / "rep" / "frames.jsonl").read_text()
             .splitlines()]
    assert len(again) == len(frames)
    for a, b in zip(frames, again, strict=True):
        assert a["time_s"] == b["time_s"] and a["counts"] == b["counts"]
        assert a["detected"] == b["detected"] and a["reason"] == b["reason"]
        assert a["surface_update_from"] == b["surface_update_from"]
        for key in ("T_cam_probe", "point_cam_mm", "point_px"):
            np.testing.assert_allclose(np.array(a[key], float), np.array(b[key], float),
                                       atol=1e-6, err_msg=key)
    # the first surface, from frame 0, computed behind the frames and installed when ready
    assert [f["surface_update_from"] for f in frames].count(0) == 1
    # a session folder missing a file: one line, exit 2
    import shutil

    broken = tmp_path / "broken"
    shutil.copytree(out, broken)
    (broken / "calibration.yaml").unlink()
    res = runner.invoke(app, ["run", "--replay", str(broken), "--out", str(tmp_path / "b")])
    assert res.exit_code == 2 and "calibration.yaml" in res.stderr
    assert "Traceback" not in res.output

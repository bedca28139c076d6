import json
import threading
import time

import numpy as np
import pytest
from typer.testing import CliRunner

from radioguide.ar import draw_ar
from radioguide.cli.main import app
from radioguide.gamma import CountModel
from radioguide.geometry.camera import PinholeCamera
from radioguide.phantom.demo import DemoConfig, run_demo
from radioguide.phantom.report import write_demo_report
from radioguide.sim import LaparoscopeConfig

runner = CliRunner()


@pytest.fixture(scope="module")
def short_demo():
    return run_demo(DemoConfig(frames=16, width=640, height=512, seed=1, revisits=0))


def test_pipeline_end_to_end_against_the_phantom(short_demo, tmp_path):
    res = short_demo
    det = np.mean([o.track.detected for o in res.outputs])
    errs = [np.linalg.norm(o.sensing.point_mm - res.true_points_mm[o.frame])
            for o in res.outputs if o.sensing is not None and o.sensing.found
            and np.all(np.isfinite(res.true_points_mm[o.frame]))]
    assert det >= 0.9 and len(errs) >= 12
    # 640 x 512 stereo from ~170 mm: a tenth of a pixel of disparity is ~2 mm of depth
    assert np.median(errs) < 4.0
    assert all(set(o.latency_s) == {"track", "surface", "sensing", "gamma", "overlay"}
               for o in res.outputs)
    summary = write_demo_report(res, tmp_path / "report.html")
    page = (tmp_path / "report.html").read_text()
    assert page.count("data:image/png;base64,") == 3 and summary["frames"] == 16
    # the background reading before the scan: 10 s at the true 20 cps, the sources far away
    assert abs(summary["background_reading_cps"] - 20.0) < 4 * np.sqrt(20.0 / 10.0)
    assert res.pipeline.gamma_map.background_cps == res.background_cps
    assert "background reading before the scan" in page
    line = json.loads(json.dumps(res.outputs[5].to_json(), default=list))
    assert {"point_px", "point_cam_mm", "distance_mm", "uncertainty_mm", "source",
            "counts", "hot_spots"} <= set(line)


def test_overlay_states():
    cam = PinholeCamera.from_fov(320, 240, 70.0)
    img = np.full((240, 320, 3), 90, np.uint8)
    lost = draw_ar(img, cam, False, None, None, None, None)
    assert lost[5:30, 100:200, 0].mean() > lost[5:30, 100:200, 2].mean() + 40  # red banner
    assert np.array_equal(img, np.full((240, 320, 3), 90, np.uint8))  # input untouched
    seen = draw_ar(img, cam, True, np.array([0.0, 0.0, 80.0]), None, None, 120.0)
    assert not np.array_equal(seen[5:30, 100:200], lost[5:30, 100:200])


def test_demo_cli(tmp_path):
    res = runner.invoke(app, ["demo", "--out", str(tmp_path / "d"), "--frames", "10",
                              "--width", "320", "--height", "256", "--revisits", "0"])
    assert res.exit_code == 0, res.stderr
    for name in ("ar.mp4", "report.html", "frames.jsonl", "summary.json"):
        assert (tmp_path / "d" / name).stat().st_size > 0
    assert len((tmp_path / "d" / "frames.jsonl").read_text().splitlines()) == 10
    assert "background reading" in res.stdout
    res = runner.invoke(app, ["demo", "--out", str(tmp_path / "e"), "--frames", "10",
                              "--width", "320", "--height", "256", "--background-s", "0",
                              "--revisits", "0"])
    assert res.exit_code == 0, res.stderr
    summary = json.loads((tmp_path / "e" / "summary.json").read_text())
    assert summary["background_reading_cps"] is None


def _recording(tmp_path):
    """Four stereo frames of the phantom as image folders, with calibration and marker."""
    import cv2

    from radioguide.geometry.stereo import save_stereo_calibration
    from radioguide.marker import MarkerDesign, write_marker
    from radioguide.sim import LaparoscopeConfig, Renderer, Scene, SceneConfig, sweep_trajectory

    for side in ("left", "right"):
        (tmp_path / side).mkdir()

    scene = Scene(SceneConfig(seed=1, probe_variant="marker",
                              laparoscope=LaparoscopeConfig(width=320, height=256)))
    r = Renderer(scene)
    for i, p in enumerate(sweep_trajectory(scene, 4, np.random.default_rng(0))):
        f = r.render_frame(p, seed=i)
        cv2.imwrite(str(tmp_path / "left" / f"{i:03d}.png"), f.left.rgb[..., ::-1])
        cv2.imwrite(str(tmp_path / "right" / f"{i:03d}.png"), f.right.rgb[..., ::-1])
    save_stereo_calibration(scene.rig, tmp_path / "rig.yaml")
    write_marker(MarkerDesign.for_working_range(), tmp_path / "marker")
    return tmp_path


def test_run_cli_and_bad_input(tmp_path):
    root = _recording(tmp_path)
    (root / "counts.csv").write_text("time_s,counts\n0.0,3\n0.04,4\n0.08,2\n0.12,5\n")
    base = ["run", "--left", str(root / "left"), "--right", str(root / "right"), "--calib",
            str(root / "rig.yaml"), "--marker", str(root / "marker" / "marker.json")]
    res = runner.invoke(app, [*base, "--counts", str(root / "counts.csv"), "--out",
                              str(root / "out")])
    assert res.exit_code == 0, res.stderr
    lines = (root / "out" / "frames.jsonl").read_text().splitlines()
    assert len(lines) == 4 and json.loads(lines[1])["counts"] == 4
    estimated = json.loads((root / "out" / "summary.json").read_text())["background"]
    assert estimated["measured_cps"] is None and estimated["map_cps"] > 0
    # a background measured over normal tissue replaces the map's estimate
    res = runner.invoke(app, [*base, "--counts", str(root / "counts.csv"), "--background-cps",
                              "20", "--out", str(root / "out_bg")])
    assert res.exit_code == 0, res.stderr
    measured = json.loads((root / "out_bg" / "summary.json").read_text())["background"]
    g = CountModel().geometric(np.array([20.0, 40.0]))  # sensing distances of the working range
    assert measured["measured_cps"] == 20.0 and 20.0 / g[0] <= measured["map_cps"] <= 20.0 / g[1]
    res = runner.invoke(app, [*base, "--background-cps", "0", "--out", str(root / "out_bg0")])
    assert res.exit_code == 2 and "Traceback" not in res.stderr
    # or the stretch of the counts when the probe was over normal tissue
    (root / "timed.csv").write_text("time_s,counts,dwell_s\n0.04,1,0.04\n0.08,0,0.04\n"
                                    "0.12,2,0.04\n0.16,50,0.04\n")
    timed = [*base, "--counts", str(root / "timed.csv")]
    res = runner.invoke(app, [*timed, "--background-window", "0:0.12", "--out",
                              str(root / "out_win")])
    assert res.exit_code == 0, res.stderr
    windowed = json.loads((root / "out_win" / "summary.json").read_text())["background"]
    assert windowed["measured_cps"] == pytest.approx(3 / 0.12) and windowed["window_s"] == "0:0.12"
    for bad, message in ((["--background-window", "1:2"], "no counts reading"),
                         (["--background-window", "soon"], "START:END"),
                         (["--background-window", "0:1", "--background-cps", "20"], "excludes")):
        res = runner.invoke(app, [*timed, *bad, "--out", str(root / "out_bad")])
        assert res.exit_code == 2 and message in res.stderr and "Traceback" not in res.stderr
    # no counts: runs, and says the map is empty
    res = runner.invoke(app, [*base, "--out", str(root / "out2")])
    assert res.exit_code == 0 and "no counts" in res.stderr
    # counts out of time order
    (root / "bad.csv").write_text("time_s,counts\n0.1,3\n0.0,4\n")
    res = runner.invoke(app, [*base, "--counts", str(root / "bad.csv"), "--out",
                              str(root / "out3")])
    assert res.exit_code == 2 and "line 3: time goes backwards" in res.stderr
    # left and right of different length
    (root / "right" / "003.png").unlink()
    res = runner.invoke(app, [*base, "--out", str(root / "out4")])
    assert res.exit_code == 2 and "left has 4 frames, right has 3" in res.stderr
    assert "Traceback" not in res.stderr


def test_run_streams_over_openigtlink_and_reports_a_busy_port(tmp_path):
    import socket

    root = _recording(tmp_path)
    base = ["run", "--left", str(root / "left"), "--right", str(root / "right"), "--calib",
            str(root / "rig.yaml"), "--marker", str(root / "marker" / "marker.json")]
    res = runner.invoke(app, [*base, "--out", str(root / "o"), "--igtl", "--igtl-port", "0"])
    assert res.exit_code == 0, res.stderr
    summary = json.loads((root / "o" / "summary.json").read_text())
    assert summary["igtl"]["frames_sent"] == 4 and summary["igtl"]["host"] == "127.0.0.1"
    busy = socket.socket()
    busy.bind(("127.0.0.1", 0))
    busy.listen(1)
    res = runner.invoke(app, [*base, "--out", str(root / "o2"), "--igtl", "--igtl-port",
                              str(busy.getsockname()[1])])
    busy.close()
    assert res.exit_code == 2 and "is in use" in res.stderr and "Traceback" not in res.stderr



class _TrueDepth:
    """A 'network' that returns the phantom's exact depth of the frame being processed."""

    depth: np.ndarray

    def predict(self, left, right=None):
        return self.depth


def test_pipeline_takes_a_depth_network_as_its_surface():
    from radioguide.marker import MarkerDesign
    from radioguide.runtime import ArPipeline, NetworkSurface
    from radioguide.sim import LaparoscopeConfig, Renderer, Scene, SceneConfig, sweep_trajectory

    scene = Scene(SceneConfig(seed=1, probe_variant="marker",
                              laparoscope=LaparoscopeConfig(width=640, height=512)))
    renderer = Renderer(scene)
    net = _TrueDepth()
    pipe = ArPipeline(scene.rig, MarkerDesign.for_working_range(),
                      surface_source=NetworkSurface(scene.rig, net))
    errors = []
    for i, pose in enumerate(sweep_trajectory(scene, 4, np.random.default_rng(0))):
        frame = renderer.render_frame(pose, seed=i)
        net.depth = frame.left.depth
        out = pipe.process(frame.left.rgb, None, i / 25)  # mono: the network is the surface
        assert pipe.surface is not None and pipe.surface.method.startswith("learned")
        if out.sensing is not None and out.sensing.found:
            errors.append(np.linalg.norm(out.sensing.point_mm - frame.truth.intersection_mm))
    assert errors and np.median(errors) < 1.5  # the pose is tracked; the depth is exact


class _GatedDepth(_TrueDepth):
    """Returns at once the first time, then only when the test opens the gate."""

    def __init__(self, depth):
        self.depth, self.calls, self.gate = depth, 0, threading.Event()

    def predict(self, left, right=None):
        self.calls += 1
        if self.calls > 1:
            assert self.gate.wait(30)
        return self.depth


def test_background_surface_updates_do_not_hold_up_the_frames():
    from radioguide.marker import MarkerDesign
    from radioguide.runtime import ArPipeline, NetworkSurface, PipelineConfig
    from radioguide.sim import LaparoscopeConfig, Renderer, Scene, SceneConfig, sweep_trajectory

    scene = Scene(SceneConfig(seed=1, probe_variant="marker",
                              laparoscope=LaparoscopeConfig(width=320, height=256)))
    renderer = Renderer(scene)
    frames = [renderer.render_frame(p, seed=i)
              for i, p in enumerate(sweep_trajectory(scene, 3, np.random.default_rng(0)))]
    net = _GatedDepth(frames[0].left.depth)
    pipe = ArPipeline(scene.rig, MarkerDesign.for_working_range(),
                      PipelineConfig(surface_every=1, surface_async=True, draw=False),
                      surface_source=NetworkSurface(scene.rig, net))
    out = pipe.process(frames[0].left.rgb, None, 0.0)
    assert pipe.surface is None and out.sensing is None  # the first surface runs behind too
    deadline = time.monotonic() + 30.0
    while pipe.surface is None and time.monotonic() < deadline:  # the frames go on meanwhile
        time.sleep(0.01)
        pipe.process(frames[1].left.rgb, None, 1 / 25)
    first = pipe.surface  # installed; the next update started with it, blocked at the gate
    assert first is not None
    pipe.process(frames[2].left.rgb, None, 2 / 25)
    assert pipe.surface is first
    net.gate.set()
    pipe.finish()  # waits for the running update and puts it in use
    assert pipe.surface is not first and pipe.fusion.frames == 2
    assert net.calls == 2  # an update that fell due while one was running was skipped


@pytest.mark.learn
def test_run_cli_with_a_depth_model(tmp_path):
    import torch

    from radioguide.depth import M3Depth, SADepth
    from radioguide.learn import save_checkpoint

    root = _recording(tmp_path)
    torch.manual_seed(0)
    save_checkpoint(root / "mono.pt", M3Depth(), train_config={"height": 256, "width": 320})
    save_checkpoint(root / "stereo.pt", SADepth(), train_config={"height": 256, "width": 320})
    base = ["run", "--left", str(root / "left"), "--calib", str(root / "rig.yaml"), "--marker",
            str(root / "marker" / "marker.json")]
    res = runner.invoke(app, [*base, "--depth-model", str(root / "mono.pt"), "--backend", "onnx",
                              "--out", str(root / "out")])
    assert res.exit_code == 0, res.stderr
    summary = json.loads((root / "out" / "summary.json").read_text())
    assert "network" in summary["surface_source"] and "onnx" in summary["surface_source"]
    res = runner.invoke(app, [*base, "--depth-model", str(root / "stereo.pt"), "--out",
                              str(root / "out2")])
    assert res.exit_code == 2 and "stereo network" in res.stderr
    # one camera: the network on the camera beside a copy of itself at its training baseline
    from radioguide.geometry import load_stereo_calibration, save_camera_calibration

    rig = load_stereo_calibration(root / "rig.yaml")
    save_camera_calibration(rig.left, root / "mono.yaml")
    mono = ["run", "--left", str(root / "left"), "--calib", str(root / "mono.yaml"), "--marker",
            str(root / "marker" / "marker.json"), "--depth-model", str(root / "mono.pt")]
    res = runner.invoke(app, [*mono, "--out", str(root / "out3")])
    assert res.exit_code == 2 and "--network-baseline-mm" in res.stderr
    res = runner.invoke(app, [*mono, "--network-baseline-mm", f"{rig.baseline_mm}", "--out",
                              str(root / "out4")])
    assert res.exit_code == 0, res.stderr
    summary = json.loads((root / "out4" / "summary.json").read_text())
    assert "network" in summary["surface_source"] and summary["frames"] == 4


def _flat_map(source_xy, x_range, y_range, n, step, seed):
    """A gamma map on a plane 120 mm away, read from 25 mm above by n random readings."""
    from radioguide.gamma import CountModel, GammaMap, SourceInCamera
    from radioguide.surface import SurfaceEstimate

    cam = PinholeCamera.from_fov(320, 256, 70.0)
    gm = GammaMap(SurfaceEstimate(np.full((256, 320), 120.0, np.float32), cam, "plane"),
                  CountModel(), step=step)
    model, rng = CountModel(), np.random.default_rng(seed)
    source = [SourceInCamera(np.array([*source_xy, 125.0]), 5.0, 2.0, np.array([0, 0, -1.0]))]
    down = np.array([0, 0, 1.0])
    for _ in range(n):
        tip = np.array([rng.uniform(*x_range), rng.uniform(*y_range), 95.0])
        gm.add_reading(model.sample(model.rate(tip, down, source), 0.1, rng), 0.1, tip, down,
                       25.0)
    return cam, gm


def test_gamma_map_is_never_painted_over_instruments():
    cam, gm = _flat_map((0.0, 0.0), (-30, 30), (-25, 25), 300, 2, 0)
    img = np.full((256, 320, 3), 90, np.uint8)
    tools = np.zeros((256, 320), bool)
    tools[100:160, 130:190] = True  # an instrument over the hot spot (image centre)
    plain = draw_ar(img, cam, True, None, None, None, None, gm)
    masked = draw_ar(img, cam, True, None, None, None, None, gm, tool_mask=tools)
    assert not np.array_equal(plain[tools], img[tools])  # the map is there...
    assert np.array_equal(masked[tools], img[tools])  # ...but not on the instrument
    assert np.array_equal(masked[~tools], plain[~tools])


def test_a_moving_camera_stays_registered_through_keyframes():
    from radioguide.geometry.se3 import invert_transform
    from radioguide.sim import LaparoscopeConfig, Scene, SceneConfig, sweep_trajectory

    cfg = DemoConfig(frames=48, camera_motion_mm=10.0, seed=1, width=480, height=384,
                     revisits=0)
    res = run_demo(cfg)
    scene = Scene(SceneConfig(seed=cfg.seed, probe_variant="marker",
                              laparoscope=LaparoscopeConfig(width=cfg.width, height=cfg.height)))
    poses = sweep_trajectory(scene, cfg.frames, np.random.default_rng([cfg.seed, 5]), fps=cfg.fps,
                             camera_motion_mm=cfg.camera_motion_mm,
                             camera_distance_mm=cfg.camera_distance_mm)
    T_true = invert_transform(poses[0].T_tissue_cam) @ poses[-1].T_tissue_cam
    assert np.linalg.norm(T_true[:3, 3]) > 5.0  # the camera moved
    assert res.pipeline.anchor is not None and res.pipeline.anchor.n_keyframes >= 1
    assert np.linalg.norm(res.pipeline.T_ref_cam[:3, 3] - T_true[:3, 3]) < 2.0


def test_the_map_is_painted_where_its_cells_project():
    from radioguide.ar.overlay import ArStyle, _draw_map

    cam, gm = _flat_map((25.0, 10.0), (-15, 65), (-25, 45), 400, 4, 1)
    img = np.full((256, 320, 3), 90, np.uint8)
    out = img.copy()
    _draw_map(out, cam, gm, None, ArStyle())  # the map alone (no labels, no banner)
    painted = np.any(out != img, axis=2)
    v, bg = gm.values(), gm.background()
    shown = np.isfinite(v) & (v >= ArStyle().show_above_tbr * bg)
    cells_px = cam.project(gm.points[shown])
    ys, xs = np.nonzero(painted)
    assert len(xs) > 500
    # the painted area's centre lies on the shown cells' projections (the cells are 4 px
    # apart; an overlay that stretched its grid to the image size was 3.7 px off here)
    np.testing.assert_allclose([xs.mean(), ys.mean()], cells_px.mean(0), atol=2.5)


def test_the_readout_integrates_the_last_second_of_counts():
    """A console shows counts over ~1 s, not one 40 ms frame's (0 or 25 cps at 20 cps)."""
    from radioguide.marker import MarkerDesign
    from radioguide.runtime import ArPipeline, PipelineConfig
    from radioguide.sim import Scene, SceneConfig
    from radioguide.surface import SurfaceEstimate

    scene = Scene(SceneConfig(seed=1, laparoscope=LaparoscopeConfig(width=160, height=128)))
    cam = scene.rig.left
    flat = SurfaceEstimate(np.full((128, 160), 100.0, np.float32), cam, "plane")
    counts = np.random.default_rng(4).poisson(0.8, 60)
    blank = np.full((128, 160, 3), 120, np.uint8)
    for measured in (None, 20.0):
        pipe = ArPipeline(scene.rig, MarkerDesign.for_working_range(),
                          PipelineConfig(background_cps=measured), surface=flat)
        outs = [pipe.process(blank, None, k * 0.04, int(c), 0.04) for k, c in enumerate(counts)]
        for k, o in enumerate(outs):
            first = max(0, k - 24)  # the 25 readings of the last second, this one included
            assert o.window_rate_cps == pytest.approx(counts[first:k + 1].sum()
                                                      / (0.04 * (k + 1 - first)))
            assert o.to_json()["window_rate_cps"] == o.window_rate_cps
        if measured is None:
            plain = outs[-1].image
    readout = (slice(18, 66), slice(-198, -8))  # top right: where the rate is written
    assert not np.array_equal(plain[readout], outs[-1].image[readout])  # "x bg" added
    assert pipe.process(blank, None, 10.0, 0, 0.0).window_rate_cps is None  # a second later


def test_surface_updates_match_the_rows_the_probe_senses():
    """An update after the first surface matches only the rows around where the probe sensed
    on the last frame: every other row keeps its depth, and those rows get the tissue's. After
    a frame without a sensing point (here the first surface's hole under the probe) the
    update is of the whole frame."""
    from radioguide.marker import MarkerDesign
    from radioguide.runtime import ArPipeline, PipelineConfig
    from radioguide.sim import Renderer, Scene, SceneConfig, sweep_trajectory

    scene = Scene(SceneConfig(seed=0, probe_variant="marker",
                              laparoscope=LaparoscopeConfig(width=640, height=512)))
    renderer = Renderer(scene)
    poses = sweep_trajectory(scene, 60, np.random.default_rng(0))[::6]
    pipe = ArPipeline(scene.rig, MarkerDesign.for_working_range(),
                      PipelineConfig(surface_every=2, draw=False))
    bands = 0
    sensed = False
    for i, pose in enumerate(poses[:8]):
        frame = renderer.render_frame(pose, seed=i)
        rows = pipe._update_rows()
        before = None if pipe.surface is None else pipe.surface.depth.copy()
        out = pipe.process(frame.left.rgb, frame.right.rgb, i / 25)
        sensed, sensed_before = out.sensing is not None and out.sensing.found, sensed
        if i % 2 or before is None:
            continue
        assert (rows is not None) == sensed_before
        if rows is None:
            continue
        top, bottom = rows
        assert 0.15 * 512 <= bottom - top < 512  # the sensed rows and 10 % each way
        after = pipe.surface.depth
        np.testing.assert_array_equal(after[:top], before[:top])
        np.testing.assert_array_equal(after[bottom:], before[bottom:])
        tissue = (frame.left.part == 1)[top:bottom] & (after[top:bottom] > 0)
        err = np.abs(after[top:bottom] - frame.left.depth[top:bottom])[tissue]
        assert tissue.mean() > 0.5 and np.median(err) < 1.5
        bands += 1
    assert bands >= 2
    grey = np.full_like(frame.left.rgb, 128)  # no probe: the next update is of the whole frame
    assert not pipe.process(grey, grey, 1.0).track.detected
    assert pipe._update_rows() is None

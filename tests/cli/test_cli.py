import json

import pytest
from typer.testing import CliRunner

from radioguide.cli.main import app

runner = CliRunner()


def test_version():
    res = runner.invoke(app, ["--version"])
    assert res.exit_code == 0 and res.stdout.startswith("radioguide ")


@pytest.mark.parametrize("args", [["--help"], ["sim", "--help"], ["sim", "dataset", "--help"],
                                  ["sim", "video", "--help"], ["demo", "--help"]])
def test_help(args):
    res = runner.invoke(app, args)
    assert res.exit_code == 0 and "Usage" in res.stdout


@pytest.mark.parametrize("extra, message", [
    (["--preset", "tracking", "--frames", "0"], "frames must be positive"),
    (["--preset", "bogus", "--frames", "2"], "unknown preset"),
    (["--preset", "tracking", "--frames", "2", "--baseline", "-1"], "baseline must be positive"),
    (["--preset", "tracking", "--frames", "1", "--camera-distance", "1", "2", "--width", "96",
      "--height", "80"], "outside the view"),
    (["--preset", "tracking", "--frames", "1", "--texture", "/no/such.png"], "not found"),
])
def test_bad_input_is_one_line_and_exit_2(tmp_path, extra, message):
    res = runner.invoke(app, ["sim", "dataset", "--out", str(tmp_path / "o"), *extra])
    assert res.exit_code == 2
    assert message in res.stderr
    assert "Traceback" not in res.stderr and len(res.stderr.strip().splitlines()) == 1


def test_non_empty_output_refused(tmp_path):
    (tmp_path / "x").write_text("keep me")
    res = runner.invoke(app, ["sim", "dataset", "--preset", "tracking", "--frames", "1",
                              "--out", str(tmp_path), "--width", "96", "--height", "80"])
    assert res.exit_code == 2 and "--overwrite" in res.stderr
    assert (tmp_path / "x").read_text() == "keep me"


def test_video(tmp_path):
    res = runner.invoke(app, ["sim", "video", "--out", str(tmp_path), "--frames", "3",
                              "--width", "128", "--height", "96"])
    assert res.exit_code == 0, res.stderr
    assert (tmp_path / "left.mp4").stat().st_size > 0 and (tmp_path / "right.mp4").exists()
    lines = (tmp_path / "gt.jsonl").read_text().splitlines()
    assert len(lines) == 3 and json.loads(lines[2])["frame"] == 2
    res = runner.invoke(app, ["sim", "video", "--out", str(tmp_path), "--frames", "3"])
    assert res.exit_code == 2 and "--overwrite" in res.stderr


@pytest.fixture(scope="module")
def tracked_inputs(tmp_path_factory):
    root = tmp_path_factory.mktemp("track")
    assert runner.invoke(app, ["marker", "print", "--out", str(root / "mk")]).exit_code == 0
    res = runner.invoke(app, ["sim", "video", "--out", str(root / "vid"), "--frames", "6",
                              "--width", "320", "--height", "256"])
    assert res.exit_code == 0, res.stderr
    return root


def test_track_writes_one_line_per_frame(tracked_inputs, tmp_path):
    root = tracked_inputs
    out = tmp_path / "poses.jsonl"
    res = runner.invoke(app, ["track", "--left", str(root / "vid" / "left.mp4"),
                              "--calib", str(root / "vid" / "calibration.yaml"),
                              "--marker", str(root / "mk" / "marker.json"), "--out", str(out),
                              "--overlay", str(tmp_path / "o.mp4")])
    assert res.exit_code == 0, res.stderr
    lines = [json.loads(ln) for ln in out.read_text().splitlines()]
    assert [ln["frame"] for ln in lines] == list(range(6))
    keys = {"frame", "time_s", "detected", "tracked_by", "T_cam_probe", "tip_mm", "axis_dir",
            "tip_px", "reproj_err_px", "pattern", "n_features", "quality"}
    assert all(set(ln) == keys for ln in lines)
    assert (tmp_path / "o.mp4").stat().st_size > 0


def test_track_bad_inputs(tracked_inputs, tmp_path):
    root = tracked_inputs
    base = ["track", "--left", str(root / "vid" / "left.mp4"),
            "--calib", str(root / "vid" / "calibration.yaml"),
            "--marker", str(root / "mk" / "marker.json"), "--out", str(tmp_path / "p.jsonl")]
    bad_marker = tmp_path / "m.json"
    bad_marker.write_text("{}")
    (tmp_path / "v.mp4").write_bytes(b"not a video")
    from radioguide.geometry import save_stereo_calibration
    from radioguide.sim import LaparoscopeConfig

    save_stereo_calibration(LaparoscopeConfig(width=640, height=512).rig(), tmp_path / "big.yaml")
    cases = [
        (["--calib", str(tmp_path / "big.yaml")], "calibration is for 640x512"),
        (["--left", str(tmp_path / "v.mp4")], "unreadable video"),
        (["--marker", str(bad_marker)], "malformed marker.json"),
        (["--calib", str(tmp_path / "none.yaml")], "not found"),
    ]
    for extra, message in cases:
        args = list(base)
        for k in range(0, len(extra), 2):
            args[args.index(extra[k]) + 1] = extra[k + 1]
        res = runner.invoke(app, args)
        assert res.exit_code == 2 and message in res.stderr, (extra, res.stderr)
    assert not (tmp_path / "p.jsonl").exists()


def test_track_takes_a_one_camera_calibration_and_run_says_it_needs_two(tmp_path):
    from radioguide.geometry import load_stereo_calibration, save_camera_calibration

    res = runner.invoke(app, ["sim", "video", "--out", str(tmp_path / "vid"), "--frames", "4",
                              "--width", "640", "--height", "512"])
    assert res.exit_code == 0, res.stderr
    assert runner.invoke(app, ["marker", "print", "--out", str(tmp_path / "mk")]).exit_code == 0
    rig = load_stereo_calibration(tmp_path / "vid" / "calibration.yaml")
    save_camera_calibration(rig.left, tmp_path / "mono.yaml")
    left, marker = str(tmp_path / "vid" / "left.mp4"), str(tmp_path / "mk" / "marker.json")
    outs = {}
    for name, calib in (("mono", tmp_path / "mono.yaml"),
                        ("stereo", tmp_path / "vid" / "calibration.yaml")):
        outs[name] = tmp_path / f"{name}.jsonl"
        res = runner.invoke(app, ["track", "--left", left, "--calib", str(calib), "--marker",
                                  marker, "--out", str(outs[name])])
        assert res.exit_code == 0, res.stderr
    mono = [json.loads(ln) for ln in outs["mono"].read_text().splitlines()]
    assert sum(ln["detected"] for ln in mono) >= 3
    assert mono == [json.loads(ln) for ln in outs["stereo"].read_text().splitlines()]
    for command in (["track", "--right", str(tmp_path / "vid" / "right.mp4")],
                    ["run"]):  # without --surface: a stereo surface needs the rig
        res = runner.invoke(app, [command[0], "--left", left, *command[1:], "--calib",
                                  str(tmp_path / "mono.yaml"), "--marker", marker, "--out",
                                  str(tmp_path / "x")])
        assert res.exit_code == 2 and "one-camera calibration (M1 D1)" in res.stderr, res.stderr


def test_track_stereo_and_smoothing(tracked_inputs, tmp_path):
    root = tracked_inputs
    out = tmp_path / "stereo.jsonl"
    res = runner.invoke(app, ["track", "--left", str(root / "vid" / "left.mp4"),
                              "--right", str(root / "vid" / "right.mp4"), "--smooth",
                              "--calib", str(root / "vid" / "calibration.yaml"),
                              "--marker", str(root / "mk" / "marker.json"), "--out", str(out)])
    assert res.exit_code == 0, res.stderr
    assert len(out.read_text().splitlines()) == 6


def test_marker_print_writes_the_face_discs_unless_asked_for_the_thesis_design(tmp_path):
    res = runner.invoke(app, ["marker", "print", "--out", str(tmp_path / "a"), "--dpi", "300"])
    assert res.exit_code == 0 and "face rings of 10 dots" in res.stdout
    assert (tmp_path / "a" / "marker_face_back.png").is_file()
    res = runner.invoke(app, ["marker", "print", "--out", str(tmp_path / "b"), "--dpi", "300",
                              "--no-face-code"])
    assert res.exit_code == 0 and "face rings" not in res.stdout
    assert not (tmp_path / "b" / "marker_face_front.png").exists()
    meta = json.loads((tmp_path / "b" / "marker.json").read_text())
    assert {f["kind"] for f in meta["features"]} == {"dot", "vertex"}
    res = runner.invoke(app, ["marker", "print", "--out", str(tmp_path / "c"),
                              "--cable-radius", "3.5"])
    assert res.exit_code == 2 and "cable" in res.stderr

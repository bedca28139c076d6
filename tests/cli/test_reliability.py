"""Defects found by trying bad input (issue 20), each reproduced: damaged videos, counts outside
the video, Ctrl-C at any moment, a corrected protocol, training over an existing run."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import cv2
import pytest
from typer.testing import CliRunner

from radioguide.cli.main import app

runner = CliRunner()
CLI = [sys.executable, "-c", "from radioguide.cli import main; main()"]


@pytest.fixture(scope="module")
def videos(tmp_path_factory) -> Path:
    """Twelve stereo phantom frames as mp4 (and avi), damaged copies, calibration, marker."""
    from tests.runtime.test_pipeline import _recording

    root = _recording(tmp_path_factory.mktemp("videos"))
    for side in ("left", "right"):
        frames = [cv2.imread(str(p)) for p in sorted((root / side).glob("*.png"))] * 3
        for name, fourcc in ((f"{side}.mp4", "mp4v"), (f"{side}.avi", "MJPG")):
            writer = cv2.VideoWriter(str(root / name), cv2.VideoWriter_fourcc(*fourcc), 25.0,
                                     (320, 256))
            for f in frames:
                writer.write(f)
            writer.release()
    data = (root / "left.mp4").read_bytes()
    third = len(data) // 3
    (root / "corrupt.mp4").write_bytes(data[:third] + bytes(third) + data[2 * third:])
    avi = (root / "left.avi").read_bytes()
    (root / "truncated.avi").write_bytes(avi[: len(avi) // 2])
    return root


def _base(root: Path, left: str, right: str) -> list[str]:
    return ["--left", str(root / left), "--right", str(root / right), "--calib",
            str(root / "rig.yaml"), "--marker", str(root / "marker" / "marker.json")]


def _decoded(path: Path) -> int:
    cap = cv2.VideoCapture(str(path))
    n = 0
    while cap.read()[0]:
        n += 1
    cap.release()
    return n


@pytest.mark.parametrize("damaged", ["corrupt.mp4", "truncated.avi"])
def test_a_damaged_video_is_reported_not_processed_silently(videos, tmp_path, damaged):
    n = _decoded(videos / damaged)
    assert 0 < n < 12  # OpenCV itself: decodes a part of the 12 frames the header announces
    res = runner.invoke(app, ["track", "--left", str(videos / damaged), "--calib",
                              str(videos / "rig.yaml"), "--marker",
                              str(videos / "marker" / "marker.json"), "--out",
                              str(tmp_path / "poses.jsonl")])
    assert res.exit_code == 0, res.stderr
    assert f"decoded {n} of the 12 frames" in res.stderr
    assert len((tmp_path / "poses.jsonl").read_text().splitlines()) == n
    # stereo: the right view really has 12 frames, the left fewer: an error, nothing written
    suffix = Path(damaged).suffix
    res = runner.invoke(app, ["run", *_base(videos, damaged, f"right{suffix}"), "--out",
                              str(tmp_path / "stereo")])
    assert res.exit_code == 2 and f"ends at frame {n}, before" in res.stderr
    assert not (tmp_path / "stereo" / "summary.json").exists()


def test_run_reports_the_decoded_frames_and_the_dropped_readings(videos, tmp_path):
    counts = tmp_path / "counts.csv"  # 12 frames at 25 f/s: 0-0.44 s; two readings after it
    counts.write_text("time_s,counts\n0.0,3\n0.2,4\n0.4,2\n5.0,9\n6.0,9\n")
    res = runner.invoke(app, ["run", "--left", str(videos / "corrupt.mp4"), "--surface",
                              str(_surface(videos, tmp_path)), "--calib",
                              str(videos / "rig.yaml"), "--marker",
                              str(videos / "marker" / "marker.json"), "--counts", str(counts),
                              "--out", str(tmp_path / "out")])
    assert res.exit_code == 0, res.stderr
    n = _decoded(videos / "corrupt.mp4")
    summary = json.loads((tmp_path / "out" / "summary.json").read_text())
    assert summary["frames"] == n and summary["frames_announced"] == 12
    used = sum(t < (n - 0.5) / 25.0 for t in (0.0, 0.2, 0.4))
    assert summary["readings"] == 5 and summary["readings_used"] == used
    assert summary["readings_dropped"] == 5 - used
    assert f"{5 - used} of 5 readings fall outside" in res.stderr
    assert any("decoded" in note for note in summary["notes"])


def _surface(videos: Path, tmp_path: Path) -> Path:
    res = runner.invoke(app, ["surface", "--left", str(videos / "left"), "--right",
                              str(videos / "right"), "--calib", str(videos / "rig.yaml"),
                              "--out", str(tmp_path / "surf")])
    assert res.exit_code == 0, res.stderr
    return tmp_path / "surf"


def _interrupt_after(args: list[str], seconds: float) -> subprocess.CompletedProcess:
    proc = subprocess.Popen([*CLI, *args], stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            text=True)
    time.sleep(seconds)
    proc.send_signal(signal.SIGINT)
    out, err = proc.communicate(timeout=120)
    return subprocess.CompletedProcess(args, proc.returncode, out, err)


@pytest.mark.parametrize("seconds", [0.5, 3.0])
def test_ctrl_c_at_any_moment_exits_130_with_one_line(videos, tmp_path, seconds):
    """Early (while the commands load), in the middle of a numba-compiled plan, in the loop."""
    for args in (["demo", "--frames", "40", "--out", str(tmp_path / f"demo{seconds}")],
                 ["run", *_base(videos, "left.mp4", "right.mp4"), "--out",
                  str(tmp_path / f"run{seconds}")]):
        res = _interrupt_after(args, seconds)
        if res.returncode == 0:
            continue  # it finished first: nothing to interrupt
        lines = [ln for ln in res.stderr.splitlines() if ln.strip() and "━" not in ln]
        assert res.returncode == 130, res.stderr[-1500:]
        assert "Traceback" not in res.stderr and len(lines) == 1, res.stderr[-1500:]
        assert lines[0].startswith("radioguide: interrupted")


def test_numba_system_error_of_a_ctrl_c_counts_as_the_interrupt():
    from radioguide.cli.common import _is_interrupt

    err = SystemError("<function> returned a result with an exception set")
    err.__cause__ = KeyboardInterrupt()
    assert _is_interrupt(err) and _is_interrupt(KeyboardInterrupt())
    assert not _is_interrupt(SystemError("another"))


def test_an_error_a_ctrl_c_caused_in_a_class_body_counts_as_the_interrupt():
    """A Ctrl-C while a lazily imported package makes its classes: Python's RuntimeError."""
    from radioguide.cli.common import _is_interrupt

    try:
        class Lazy:
            class Descriptor:
                def __set_name__(self, owner, name):
                    raise KeyboardInterrupt

            attribute = Descriptor()
    except RuntimeError as exc:
        err = exc
    assert "__set_name__" in str(err) and _is_interrupt(err)
    wrapped = ValueError("later")
    wrapped.__context__ = err
    assert _is_interrupt(wrapped)
    assert not _is_interrupt(RuntimeError("a bug"))


def test_a_corrected_protocol_is_accepted_where_a_bad_one_failed_to_start(tmp_path):
    from radioguide.acquisition import AcquisitionProtocol, run_protocol
    from radioguide.acquisition.backends import open_devices

    out = tmp_path / "rig"
    small = {"simulation": {"width": 64, "height": 64}, "setups": 1, "positions": 1}
    first = AcquisitionProtocol(**small, exposure_us=100.0)

    class Failing:
        def __getattr__(self, name):
            raise RuntimeError("camera unplugged")

    devices = open_devices(first)
    devices.camera = Failing()  # fails after protocol.json is written, before any capture
    with pytest.raises(RuntimeError):
        run_protocol(first, devices, out)
    assert (out / "protocol.json").is_file() and not (out / "captures").exists()
    corrected = AcquisitionProtocol(**small, exposure_us=200.0)
    res = run_protocol(corrected, open_devices(corrected), out)
    assert res.captured == 1
    assert json.loads((out / "protocol.json").read_text())["exposure_us"] == 200.0
    with pytest.raises(Exception, match="another protocol"):  # captured: no longer replaceable
        run_protocol(first, open_devices(first), out)


@pytest.mark.learn
def test_a_checkpoint_message_never_advises_weights_only_false(tmp_path):
    import torch

    from radioguide.errors import DataError
    from radioguide.learn.checkpoint import load_checkpoint

    torch.save({"a": Path("x")}, tmp_path / "pickled.pt")
    with pytest.raises(DataError) as info:
        load_checkpoint(tmp_path / "pickled.pt")
    assert "weights_only" not in str(info.value) and "pickled" in str(info.value)
    (tmp_path / "m.onnx").write_bytes(b"onnx")
    with pytest.raises(DataError, match="an ONNX export"):
        load_checkpoint(tmp_path / "m.onnx")


def test_one_line_yaml_errors_name_the_line():
    from radioguide.errors import ConfigError
    from radioguide.utils.yamlio import read_yaml_mapping

    path = Path(os.environ.get("TMPDIR", "/tmp")) / f"radioguide-bad-{os.getpid()}.yaml"
    path.write_text("method: m3depth\ndata: [1, 2\nheight: 3\n")
    try:
        with pytest.raises(ConfigError) as info:
            read_yaml_mapping(path, "training config")
    finally:
        path.unlink()
    assert "\n" not in str(info.value) and "line 3" in str(info.value)


def test_a_calibration_in_metres_is_refused_with_a_hint(tmp_path):
    from radioguide.errors import CalibrationError
    from radioguide.geometry.stereo import load_stereo_calibration, save_stereo_calibration
    from radioguide.sim import Scene, SceneConfig

    rig = Scene(SceneConfig(seed=0)).rig
    good = tmp_path / "rig.yaml"
    save_stereo_calibration(rig, good)
    assert load_stereo_calibration(good).baseline_mm == pytest.approx(rig.baseline_mm)
    text = good.read_text()
    fs = cv2.FileStorage(str(good), cv2.FILE_STORAGE_READ)
    T = fs.getNode("T").mat()
    fs.release()
    out = cv2.FileStorage(str(tmp_path / "m.yaml"), cv2.FILE_STORAGE_WRITE)
    for key in ("M1", "D1", "M2", "D2", "R"):
        fs = cv2.FileStorage(str(good), cv2.FILE_STORAGE_READ)
        out.write(key, fs.getNode(key).mat())
        fs.release()
    out.write("T", T / 1000.0)
    out.write("image_width", rig.left.width)
    out.write("image_height", rig.left.height)
    out.release()
    with pytest.raises(CalibrationError, match="metres") as info:
        load_stereo_calibration(tmp_path / "m.yaml")
    assert str(tmp_path / "m.yaml") in str(info.value) and "M1" in text
    sample = Path(__file__).parents[1] / "data" / "scared_endoscope_calibration.yaml"
    assert load_stereo_calibration(sample, image_size=(1280, 1024)).baseline_mm > 1.0

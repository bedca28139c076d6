"""The acquisition protocol on the simulated rig; a serial stage against a pseudo-terminal."""

import json
import os
import threading
from importlib.metadata import EntryPoint

import numpy as np
import pytest

from radioguide.acquisition import (
    AcquisitionProtocol,
    DeviceTimeoutError,
    load_driver,
    load_protocol,
    open_devices,
    run_protocol,
)
from radioguide.errors import ConfigError, DataError
from radioguide.sensing.jerry_folder import JerryFolder, read_label_file

SMALL = {"width": 320, "height": 256, "seed": 3}


def _protocol(**kw):
    return AcquisitionProtocol(**{"setups": 2, "positions": 2, "step_deg": 180.0,
                                  "simulation": SMALL, **kw})


def test_simulated_session_writes_a_dataset_with_laser_labels(tmp_path):
    proto = _protocol()
    res = run_protocol(proto, open_devices(proto), tmp_path)
    assert res.captured == 4 and res.skipped == 0
    labels, bad = read_label_file(tmp_path / "laserptGT" / "CenterPt.txt")
    assert bad == [] and len(labels) >= 3
    for fid, (x, y) in labels.items():
        truth = json.loads((tmp_path / "captures" / f"{fid}.json").read_text())["truth"]
        tx, ty = truth["intersection_px"]["left"]
        assert np.hypot(x - tx, y - ty) < 0.5  # laser subtraction vs the exact intersection
    assert (tmp_path / "calibration.yaml").is_file()
    assert res.labelled == 4 and res.problems == []
    ds = JerryFolder(tmp_path, "all", stereo=True)
    assert len(ds) == 4 and ds.problems == []
    splits = [(tmp_path / f"{n}.txt").read_text().splitlines() for n in ("train", "val", "test")]
    setups = [{int(ln[:5]) // 2 for ln in lines} for lines in splits]
    assert sum(len(x) for x in splits) == 4 and not (setups[0] & (setups[1] | setups[2]))


def test_interrupted_session_resumes_and_never_rewrites(tmp_path):
    proto = _protocol()

    class Failing:
        """The simulated stage until the third move, then a silent controller."""

        def __init__(self, inner):
            self.inner, self.moves = inner, 0

        def move_to(self, angle):
            self.moves += 1
            if self.moves == 3:
                raise DeviceTimeoutError("stage: no answer")
            return self.inner.move_to(angle)

        def close(self):
            pass

    devices = open_devices(proto)
    devices.stage = Failing(devices.stage)
    with pytest.raises(DataError, match="no answer"):
        run_protocol(proto, devices, tmp_path)
    done = sorted(p.name for p in (tmp_path / "captures").iterdir())
    assert done == ["00000.json", "00001.json"]  # what was captured stays
    first = (tmp_path / "left" / "rgb" / "00000.png").stat()
    res = run_protocol(proto, open_devices(proto), tmp_path)
    assert res.captured == 2 and res.skipped == 2
    again = (tmp_path / "left" / "rgb" / "00000.png").stat()
    assert (again.st_mtime_ns, again.st_ino) == (first.st_mtime_ns, first.st_ino)
    other = _protocol(positions=3, step_deg=120.0)
    with pytest.raises(DataError, match="another protocol"):
        run_protocol(other, open_devices(other), tmp_path)


def test_structured_light_stack_is_captured_and_decoded_into_depth_ground_truth(tmp_path):
    proto = _protocol(setups=1, positions=2, captures=("light_on", "structured_light"))
    devices = open_devices(proto)
    res = run_protocol(proto, devices, tmp_path)
    names = devices.projector.pattern_names()
    assert res.captured == 2 and len(names) > 10
    assert sorted(p.stem for p in (tmp_path / "left" / "sl" / "00000").iterdir()) == sorted(names)
    assert res.problems and "no laser labels" in res.problems[0]
    assert res.depth_maps == 2
    rig = devices.camera  # the simulated rig: the phantom's exact depth at each pose
    rig.new_setup(0)
    for p, fid in enumerate(("00000", "00001")):
        rig.move_to(p * proto.step_deg)
        truth = rig.rendered().left.depth
        depth = np.load(tmp_path / "depthGT" / f"{fid}.npy")
        assert depth.shape == truth.shape and depth.dtype == np.float32
        both = (depth > 0) & (truth > 0)
        assert both.mean() > 0.3 * (truth > 0).mean()  # most of what the projector lights
        assert np.median(np.abs(depth[both] - truth[both])) < 0.3
        assert (tmp_path / "camera0" / "depthGT" / f"{fid}.npy").is_file()
    again = run_protocol(proto, devices, tmp_path)  # resumes: nothing recomputed
    assert again.depth_maps == 2 and again.captured == 0


def test_protocol_file_is_checked(tmp_path):
    (tmp_path / "p.yaml").write_text("setups: 1\npositons: 3\n")
    with pytest.raises(ConfigError, match="unknown protocol key.*positons"):
        load_protocol(tmp_path / "p.yaml")
    (tmp_path / "p.yaml").write_text("backend: hardware\nsetups: 1\n")
    with pytest.raises(ConfigError, match="lacks device"):
        load_protocol(tmp_path / "p.yaml")
    (tmp_path / "p.yaml").write_text("captures: [light_on, flash]\n")
    with pytest.raises(ConfigError, match="flash"):
        load_protocol(tmp_path / "p.yaml")
    with pytest.raises(ConfigError, match="no stage driver 'nope'"):
        load_driver("stage", "nope")


class _FakeController(threading.Thread):
    """A stage controller on the master side of a pseudo-terminal."""

    def __init__(self, fd, answer=True):
        super().__init__(daemon=True)
        self.fd, self.answer, self.angle, self.lines = fd, answer, 0.0, []

    def run(self):
        buf = b""
        while True:
            try:
                chunk = os.read(self.fd, 256)
            except OSError:
                return
            buf += chunk
            while b"\n" in buf:
                line, buf = buf.split(b"\n", 1)
                cmd = line.decode().strip()
                self.lines.append(cmd)
                if not self.answer:
                    continue
                if cmd.startswith("MOVE "):
                    self.angle = float(cmd[5:])
                    os.write(self.fd, f"POS {self.angle:.3f}\r\n".encode())
                elif cmd == "POS?":
                    os.write(self.fd, f"POS {self.angle:.3f}\r\n".encode())
                else:
                    os.write(self.fd, b"ERR unknown command\r\n")


def _pty(answer=True):
    master, slave = os.openpty()
    ctl = _FakeController(master, answer)
    ctl.start()
    return ctl, os.ttyname(slave)


def test_serial_stage_driver_against_a_pseudo_terminal():
    ctl, port = _pty()
    stage = load_driver("stage", "serial", {"port": port, "timeout_s": 2.0})
    assert stage.move_to(36.0) == pytest.approx(36.0)
    assert stage.position_deg() == pytest.approx(36.0)
    assert ctl.lines[:2] == ["MOVE 36.000", "POS?"]
    stage.close()
    silent, port2 = _pty(answer=False)
    stage = load_driver("stage", "serial", {"port": port2, "timeout_s": 0.3})
    with pytest.raises(DeviceTimeoutError, match="no answer"):
        stage.move_to(72.0)
    stage.close()
    with pytest.raises(DataError, match="cannot open"):
        load_driver("stage", "serial", {"port": "/dev/does-not-exist"})


class FakeLaser:
    def __init__(self, level=1.0):
        self.level, self.on = level, False

    def set_on(self, on):
        self.on = on

    def close(self):
        pass


def test_plug_in_drivers_come_from_entry_points(monkeypatch):
    import radioguide.acquisition.devices as devices

    eps = [EntryPoint("laser.fake", f"{__name__}:FakeLaser", "radioguide.devices"),
           EntryPoint("stage.broken", f"{__name__}:FakeLaser", "radioguide.devices")]
    monkeypatch.setattr(devices, "entry_points", lambda group: eps)
    laser = load_driver("laser", "fake", {"level": 0.5})
    assert isinstance(laser, FakeLaser) and laser.level == 0.5
    with pytest.raises(ConfigError, match="bad options"):
        load_driver("laser", "fake", {"colour": "red"})
    with pytest.raises(ConfigError, match="does not implement"):
        load_driver("stage", "broken")


def test_acquire_cli(tmp_path):
    from typer.testing import CliRunner

    from radioguide.cli.main import app

    (tmp_path / "p.yaml").write_text("setups: 1\npositions: 2\nstep_deg: 180\n"
                                     "simulation: {width: 320, height: 256, seed: 1}\n")
    runner = CliRunner()
    res = runner.invoke(app, ["acquire", "--protocol", str(tmp_path / "p.yaml"), "--out",
                              str(tmp_path / "d")])
    assert res.exit_code == 0, res.output
    assert "2 poses captured now, 0 already there" in res.stdout
    res = runner.invoke(app, ["acquire", "--protocol", str(tmp_path / "p.yaml"), "--out",
                              str(tmp_path / "d")])
    assert res.exit_code == 0 and "0 poses captured now, 2 already there" in res.stdout
    (tmp_path / "bad.yaml").write_text("setups: 1\nlaser_power: 5\n")
    res = runner.invoke(app, ["acquire", "--protocol", str(tmp_path / "bad.yaml"), "--out",
                              str(tmp_path / "e")])
    assert res.exit_code == 2 and "laser_power" in res.stderr and "Traceback" not in res.stderr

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

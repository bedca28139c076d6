"""``report.html`` of a recording's run, read in headless Chromium."""

from __future__ import annotations

import re

import cv2
from typer.testing import CliRunner

from radioguide.cli.main import app
from tests.browser import chromium
from tests.runtime.test_pipeline import _recording


def test_a_recordings_run_writes_a_report_a_browser_shows(tmp_path):
    root = _recording(tmp_path)
    (root / "counts.csv").write_text("time_s,counts,dwell_s\n0.0,3,0.04\n0.04,40,0.04\n"
                                     "0.08,2,0.04\n0.12,5,0.04\n")
    res = CliRunner().invoke(app, [
        "run", "--left", str(root / "left"), "--right", str(root / "right"), "--calib",
        str(root / "rig.yaml"), "--marker", str(root / "marker" / "marker.json"), "--counts",
        str(root / "counts.csv"), "--out", str(root / "out")])
    assert res.exit_code == 0, res.stderr
    report = root / "out" / "report.html"
    assert report.is_file() and "report.html" in res.stdout
    dom = chromium(tmp_path, report.as_uri(), "--dump-dom").stdout
    rows = dict(re.findall(r"<tr><td>([^<]+)</td><td>([^<]+)</td></tr>", dom))
    assert rows["frames"] == "4" and rows["counts read"].startswith("50 over 0.2 s")
    assert "probe tracked" in rows and "background" in rows
    assert dom.count("<img src=\"data:image/png;base64,") == 3  # rate, map, latency
    shot = tmp_path / "report.png"
    chromium(tmp_path, report.as_uri(), f"--screenshot={shot}")
    png = cv2.imread(str(shot))
    assert png is not None and png.std() > 20  # a page with figures, not a blank one

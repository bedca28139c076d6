"""``kill -9`` in the middle of a command, then the same command again: nothing finished is lost,
nothing is written twice, and no half-written file sits under a final name."""

from __future__ import annotations

import csv
import json
import os
import signal
import subprocess
import sys
import time
from collections.abc import Callable
from pathlib import Path

import pytest

CLI = [sys.executable, "-c", "from radioguide.cli import main; main()"]
ENV = {**os.environ, "OMP_NUM_THREADS": "1", "PYTHONUNBUFFERED": "1"}


def _kill_when(args: list[str], ready: Callable[[], bool], timeout_s: float = 240.0) -> None:
    """Start the command, SIGKILL it as soon as ``ready()`` holds (it must not finish first)."""
    proc = subprocess.Popen([*CLI, *args], env=ENV, stdout=subprocess.DEVNULL,
                            stderr=subprocess.PIPE, start_new_session=True)
    t0 = time.monotonic()
    try:
        while not ready():
            if proc.poll() is not None:
                pytest.fail(f"finished before it could be killed: {proc.stderr.read()[-800:]!r}")
            if time.monotonic() - t0 > timeout_s:
                pytest.fail("never got far enough to be killed")
            time.sleep(0.05)
    finally:
        os.killpg(proc.pid, signal.SIGKILL)
        proc.wait()
        proc.stderr.close()


def _run(args: list[str]) -> subprocess.CompletedProcess:
    res = subprocess.run([*CLI, *args], env=ENV, capture_output=True, text=True, timeout=600)
    assert res.returncode == 0, res.stderr[-2000:]
    return res


def _stamps(paths: list[Path]) -> dict[str, tuple[int, int]]:
    """Inode and modification time: a file rewritten (even identically) changes them."""
    return {str(p): (p.stat().st_ino, p.stat().st_mtime_ns) for p in paths}


@pytest.mark.learn
def test_depth_train_killed_then_resumed(tmp_path):
    import torch
    from typer.testing import CliRunner

    from radioguide.cli.main import app
    from radioguide.learn.checkpoint import load_checkpoint
    from radioguide.learn.config import load_train_config
    from radioguide.learn.trainer import train

    cfg = tmp_path / "train.yaml"
    cfg.write_text("method: m3depth\ndata: {kind: phantom, frames: 2, augment: false}\n"
                   "height: 64\nwidth: 96\nbatch_size: 1\nepochs: 100\nmax_steps: 6\n"
                   "checkpoint_every: 1\nlog_every: 1\ndevice: cpu\n")
    run = tmp_path / "run"

    def two_steps_logged() -> bool:
        log = run / "log.csv"
        return log.is_file() and len(log.read_text().splitlines()) >= 3

    _kill_when(["depth", "train", "--config", str(cfg), "--out", str(run)], two_steps_logged)
    res = CliRunner().invoke(app, ["depth", "train", "--config", str(cfg), "--out", str(run)])
    assert res.exit_code == 2 and "--resume" in res.stderr  # a run is there: not replaced
    _run(["depth", "train", "--config", str(cfg), "--out", str(run), "--resume"])
    with (run / "log.csv").open(newline="") as fh:
        steps = [int(r["step"]) for r in csv.DictReader(fh)]
    assert steps == list(range(1, 7))  # every step once: none twice, none lost
    threads = torch.get_num_threads()
    torch.set_num_threads(1)  # as the killed and the resumed run (OMP_NUM_THREADS=1)
    try:
        straight = train(load_train_config(cfg, out=str(tmp_path / "straight")))
    finally:
        torch.set_num_threads(threads)
    a, b = load_checkpoint(run / "last.pt"), load_checkpoint(straight.checkpoint)
    assert a["step"] == b["step"] == 6
    assert all(torch.allclose(a["model"][k].float(), b["model"][k].float(), atol=1e-4)
               for k in a["model"])


def test_sim_dataset_killed_then_rerun(tmp_path):
    out = tmp_path / "ds"
    args = ["sim", "dataset", "--preset", "tracking", "--frames", "8", "--width", "160",
            "--height", "128", "--out", str(out)]

    def two_frames() -> bool:
        return len(list((out / "gt").glob("*.json"))) >= 2 if (out / "gt").is_dir() else False

    _kill_when(args, two_frames)
    done = sorted((out / "gt").glob("*.json"))
    finished = [p for p in out.rglob("*") if p.is_file() and not p.name.startswith(".")
                and any(p.stem == d.stem for d in done)]
    before = _stamps(finished)
    _run(args)
    # a kill mid-write leaves the writer's hidden temporary file (".00001.xxxx.tmp.json")
    final = [p for p in (out / "gt").glob("*.json") if not p.name.startswith(".")]
    assert len(final) == 8
    assert _stamps(finished) == before  # the frames finished before the kill were not rewritten
    for p in final:
        json.loads(p.read_text())  # whole files under every final name


def test_acquire_killed_then_rerun(tmp_path):
    proto = tmp_path / "protocol.yaml"
    proto.write_text("backend: simulated\nsetups: 2\npositions: 3\n"
                     "simulation: {width: 160, height: 128}\n")
    out = tmp_path / "rig"
    args = ["acquire", "--protocol", str(proto), "--out", str(out)]

    def one_capture() -> bool:
        return any((out / "captures").glob("*.json")) if (out / "captures").is_dir() else False

    _kill_when(args, one_capture)
    done = sorted((out / "captures").glob("*.json"))
    finished = [*done, *[p for d in done for p in out.glob(f"*/*/{d.stem}.png")]]
    before = _stamps(finished)
    res = _run(args)
    assert f"{6 - len(done)} poses captured now, {len(done)} already there" in res.stdout
    assert _stamps(finished) == before
    assert len(list((out / "captures").glob("*.json"))) == 6


def test_run_killed_leaves_no_half_written_output(tmp_path):
    from tests.runtime.test_pipeline import _recording

    root = _recording(tmp_path)
    out = root / "out"
    args = ["run", "--left", str(root / "left"), "--right", str(root / "right"), "--calib",
            str(root / "rig.yaml"), "--marker", str(root / "marker" / "marker.json"),
            "--out", str(out)]

    def writing() -> bool:  # the temporary outputs exist: the frame loop runs
        return out.is_dir() and any(p.name.startswith(".frames.") for p in out.iterdir())

    _kill_when(args, writing)
    finals = [p for p in out.iterdir() if not p.name.startswith(".")]
    assert finals == []  # nothing renamed into place
    _run([*args, "--overwrite"])
    lines = (out / "frames.jsonl").read_text().splitlines()
    assert len(lines) == 4 and all(json.loads(line)["frame"] == k for k, line in enumerate(lines))
    assert json.loads((out / "summary.json").read_text())["frames"] == 4

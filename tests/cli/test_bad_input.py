"""The bad-input matrix: every file-reading and output option of every command, generated.

For each file a command reads, the cases are missing / empty / wrong format / wrong types /
NaN / out of range (each kind of file adds its own); for each output, an existing file or
folder in the way, a non-empty output, a folder that cannot be written and a parent that is a
file. Every case must end with exit 2, one line on stderr naming the file, no traceback, and
nothing new (or changed) on disk.
"""

from __future__ import annotations

import json
from collections.abc import Callable
from pathlib import Path

import cv2
import numpy as np
import pytest
from typer.testing import CliRunner

from radioguide.cli.main import app
from tests.conftest import HAS_TORCH

runner = CliRunner()
UNWRITABLE = Path("/sys/radioguide-bad-input-test")  # EACCES even for root


# --- valid inputs -------------------------------------------------------------------------

@pytest.fixture(scope="module")
def good(tmp_path_factory) -> dict[str, Path]:
    """One valid file of every kind the commands read."""
    from radioguide.geometry.stereo import save_stereo_calibration
    from radioguide.marker import MarkerDesign, write_marker
    from radioguide.sim import LaparoscopeConfig, Renderer, Scene, SceneConfig, sweep_trajectory
    from radioguide.surface import StereoDepth

    root = tmp_path_factory.mktemp("good")
    scene = Scene(SceneConfig(seed=1, probe_variant="marker",
                              laparoscope=LaparoscopeConfig(width=320, height=256)))
    renderer = Renderer(scene)
    frames = [renderer.render_frame(p, seed=i)
              for i, p in enumerate(sweep_trajectory(scene, 3, np.random.default_rng(0)))]
    for side in ("left", "right"):
        (root / side).mkdir()
        for i, f in enumerate(frames):
            cv2.imwrite(str(root / side / f"{i:03d}.png"), getattr(f, side).rgb[..., ::-1])
    save_stereo_calibration(scene.rig, root / "rig.yaml")
    write_marker(MarkerDesign.for_working_range(), root / "marker")
    (root / "counts.csv").write_text("time_s,counts\n0.0,3\n0.04,4\n0.08,2\n")
    StereoDepth(scene.rig).compute(frames[0].left.rgb, frames[0].right.rgb).save(root / "surf")
    T = np.eye(4)
    T[:3, 3] = [0.0, 0.0, 60.0]
    (root / "poses.jsonl").write_text(json.dumps({"frame": 0, "time_s": 0.0, "detected": True,
                                                  "T_cam_probe": T.tolist()}) + "\n")
    (root / "train.yaml").write_text(
        "method: m3depth\ndata: {kind: phantom, frames: 2, augment: false}\nheight: 64\n"
        "width: 96\nbatch_size: 2\nmax_steps: 1\n")
    if HAS_TORCH:  # the checkpoints of the learned commands (tests marked learn)
        import torch

        from radioguide.learn.checkpoint import save_checkpoint
        from radioguide.learn.registry import build_method

        torch.manual_seed(0)
        size = {"height": 64, "width": 96}
        save_checkpoint(root / "depth.pt", build_method("m3depth"), train_config=size)
        save_checkpoint(root / "seg.pt", build_method("unet"), train_config=size)
        save_checkpoint(root / "sensing.pt", build_method("sensing", backbone="resnet18",
                                                          **size), train_config=size)
    (root / "protocol.yaml").write_text(
        "backend: simulated\nsetups: 1\npositions: 1\nsimulation: {width: 64, height: 64}\n")
    pose = root / "captures" / "pose00"  # a structured-light capture of one board pose
    pose.mkdir(parents=True)
    for name in ("white", "black"):
        cv2.imwrite(str(pose / f"{name}.png"), np.full((256, 320), 200 if name == "white" else 5,
                                                         np.uint8))
    return {"captures": root / "captures", "left": root / "left", "right": root / "right",
            "calib": root / "rig.yaml",
            "marker": root / "marker" / "marker.json", "counts": root / "counts.csv",
            "surface": root / "surf", "poses": root / "poses.jsonl",
            "config": root / "train.yaml", "depth_ckpt": root / "depth.pt",
            "seg_ckpt": root / "seg.pt", "sensing_ckpt": root / "sensing.pt",
            "protocol": root / "protocol.yaml"}


# --- bad inputs, per kind of file ---------------------------------------------------------

def _cv_calib(path: Path, good_calib: Path, **changes: object) -> Path:
    fs = cv2.FileStorage(str(good_calib), cv2.FILE_STORAGE_READ)
    mats = {k: fs.getNode(k).mat() for k in ("M1", "D1", "M2", "D2", "R", "T")}
    size = (int(fs.getNode("image_width").real()), int(fs.getNode("image_height").real()))
    fs.release()
    for key, fn in changes.items():
        mats[key] = fn(mats[key].copy())  # type: ignore[operator]
    out = cv2.FileStorage(str(path), cv2.FILE_STORAGE_WRITE)
    for k, m in mats.items():
        out.write(k, m)
    out.write("image_width", size[0])
    out.write("image_height", size[1])
    out.release()
    return path


def _set(mat: np.ndarray, index: tuple[int, int], value: float) -> np.ndarray:
    mat[index] = value
    return mat


def _json_edit(good_file: Path, path: Path, edit: Callable[[dict], None]) -> Path:
    meta = json.loads(good_file.read_text())
    edit(meta)
    path.write_text(json.dumps(meta))
    return path


def _marker_copy(good_marker: Path, path: Path, edit: Callable[[dict], None]) -> Path:
    path.mkdir()
    for f in good_marker.parent.iterdir():
        (path / f.name).write_bytes(f.read_bytes())
    return _json_edit(good_marker, path / "marker.json", edit)


def _scale_features(meta: dict) -> None:
    for f in meta["features"]:
        f["xyz"] = [10 * c for c in f["xyz"]]


def _torch_save(obj: dict, path: Path) -> Path:
    """``torch.save`` an object (``"zeros(2)"`` values become tensors) and return the path."""
    import torch

    torch.save({k: torch.zeros(2) if v == "zeros(2)" else v for k, v in obj.items()}, path)
    return path


def _w(path: Path, data: str | bytes) -> Path:
    """Write ``data`` to ``path`` and return the path."""
    if isinstance(data, bytes):
        path.write_bytes(data)
    else:
        path.write_text(data)
    return path


def _folder(path: Path, files: dict[str, bytes] | None = None,
            image: np.ndarray | None = None) -> Path:
    path.mkdir()
    for name, data in (files or {}).items():
        (path / name).write_bytes(data)
    if image is not None:
        cv2.imwrite(str(path / "000.png"), image)
    return path


Maker = Callable[[Path, dict[str, Path]], Path]
CSV = "time_s,counts\n"

COMMON: dict[str, Maker] = {
    "missing": lambda d, g: d / "does-not-exist.dat",
    "empty": lambda d, g: _w(d / "empty.dat", b""),
    "binary": lambda d, g: _w(d / "junk.dat", bytes(range(256)) * 4),
}

BAD: dict[str, dict[str, Maker]] = {
    "calib": {
        "wrong type": lambda d, g: _w(d / "c.yaml", "%YAML:1.0\n---\nM1: abc\n"),
        "nan": lambda d, g: _cv_calib(d / "c.yaml", g["calib"],
                                      M1=lambda m: _set(m, (0, 0), np.nan)),
        "focal 1e300": lambda d, g: _cv_calib(d / "c.yaml", g["calib"],
                                              M1=lambda m: _set(m, (0, 0), 1e300)),
        "negative focal": lambda d, g: _cv_calib(d / "c.yaml", g["calib"],
                                                 M2=lambda m: _set(m, (1, 1), -500.0)),
        "baseline in metres": lambda d, g: _cv_calib(d / "c.yaml", g["calib"],
                                                     T=lambda t: t / 1000.0),
        "R not a rotation": lambda d, g: _cv_calib(d / "c.yaml", g["calib"],
                                                   R=lambda r: 2.0 * r),
    },
    "marker": {
        "not json": lambda d, g: _w(d / "m.json", "{radius: 6"),
        "wrong type": lambda d, g: _marker_copy(
            g["marker"], d / "mk", lambda m: m["design"].update(radius_mm="six")),
        "nan": lambda d, g: _marker_copy(
            g["marker"], d / "mk", lambda m: m["design"].update(radius_mm=float("nan"))),
        "negative radius": lambda d, g: _marker_copy(
            g["marker"], d / "mk", lambda m: m["design"].update(radius_mm=-6.0)),
        "features scaled": lambda d, g: _marker_copy(g["marker"], d / "mk", _scale_features),
        "features empty": lambda d, g: _marker_copy(
            g["marker"], d / "mk", lambda m: m.update(features=[])),
        "texture size": lambda d, g: _marker_copy(
            g["marker"], d / "mk", lambda m: m.update(texture_size_px=[10, 10])),
    },
    "counts": {
        "wrong type": lambda d, g: _w(d / "c.csv", CSV + "0.0,abc\n"),
        "nan": lambda d, g: _w(d / "c.csv", CSV + "nan,3\n"),
        "negative": lambda d, g: _w(d / "c.csv", CSV + "0.0,-3\n"),
        "1e30": lambda d, g: _w(d / "c.csv", CSV + "0.0,1e30\n"),
        "2**70": lambda d, g: _w(d / "c.csv", CSV + f"0.0,{2**70}\n"),
        "outside the video": lambda d, g: _w(d / "c.csv", CSV + "100.0,3\n101.0,4\n"),
        "negative times": lambda d, g: _w(d / "c.csv", CSV + "-9.0,3\n-8.0,4\n"),
        "no header": lambda d, g: _w(d / "c.csv", "0.0,3\n"),
    },
    "frames": {
        "empty folder": lambda d, g: _folder(d / "frames"),
        "corrupt image": lambda d, g: _folder(d / "frames", {"000.png": b"\x89PNG not really"}),
        "other size": lambda d, g: _folder(d / "frames", image=np.zeros((100, 120, 3), np.uint8)),
    },
    "surface": {
        "empty folder": lambda d, g: _folder(d / "surf"),
        "junk depth": lambda d, g: _folder(d / "surf", {"depth.npy": b"junk",
                                                        "surface.json": b"{}"}),
    },
    "poses": {
        "not json": lambda d, g: _w(d / "p.jsonl", "{frame: 0\n"),
        "wrong type": lambda d, g: _w(
            d / "p.jsonl", '{"frame": 0, "detected": true, "T_cam_probe": "abc"}\n'),
        "wrong shape": lambda d, g: _w(
            d / "p.jsonl", '{"frame": 0, "detected": true, "T_cam_probe": [1, 2, 3]}\n'),
    },
    "config": {
        "not yaml": lambda d, g: _w(d / "t.yaml", "a: [1, 2\n"),
        "wrong type": lambda d, g: _w(
            d / "t.yaml", g["config"].read_text().replace("max_steps: 1", "max_steps: abc")),
        "data a list": lambda d, g: _w(d / "t.yaml", "method: m3depth\ndata: [1, 2]\n"),
        "nan": lambda d, g: _w(d / "t.yaml", g["config"].read_text() + "lr: .nan\n"),
        "negative budget": lambda d, g: _w(d / "t.yaml",
                                           g["config"].read_text() + "max_seconds: -1\n"),
        "unknown key": lambda d, g: _w(d / "t.yaml",
                                       g["config"].read_text() + "lerning_rate: 0.1\n"),
    },
    "checkpoint": {
        "onnx": lambda d, g: _w(d / "m.onnx", b"\x08\x07\x12\x07pytorch"),
        "foreign pickle": lambda d, g: _torch_save({"a": Path("x")}, d / "f.pt"),
        "plain weights": lambda d, g: _torch_save({"w": "zeros(2)"}, d / "w.pt"),
    },
    "protocol": {
        "not yaml": lambda d, g: _w(d / "p.yaml", "a: [1, 2\n"),
        "white balance [1.0]": lambda d, g: _w(
            d / "p.yaml", g["protocol"].read_text() + "white_balance: [1.0]\n"),
        "step nan": lambda d, g: _w(d / "p.yaml", g["protocol"].read_text() + "step_deg: .nan\n"),
        "exposure -5": lambda d, g: _w(d / "p.yaml",
                                       g["protocol"].read_text() + "exposure_us: -5\n"),
        "captures a string": lambda d, g: _w(
            d / "p.yaml", g["protocol"].read_text() + "captures: light_on\n"),
        "setups a word": lambda d, g: _w(
            d / "p.yaml", g["protocol"].read_text().replace("setups: 1", "setups: two")),
    },
}
# a checkpoint of the wrong kind, per command that reads one
WRONG_KIND = {"depth_ckpt": "seg_ckpt", "seg_ckpt": "depth_ckpt", "sensing_ckpt": "depth_ckpt"}
KIND_OF = {"left": "frames", "right": "frames", "images": "frames", "captures": "frames",
           "depth_ckpt": "checkpoint",
           "seg_ckpt": "checkpoint", "sensing_ckpt": "checkpoint"}

OUT_CASES = ("existing file or folder", "non-empty", "unwritable", "parent is a file")

# command, its other arguments, the file options (option -> kind of good input), the outputs
COMMANDS: list[tuple[str, list[str], dict[str, str], dict[str, str]]] = [
    ("run", [], {"--left": "left", "--right": "right", "--calib": "calib", "--marker": "marker",
                 "--counts": "counts"}, {"--out": "folder"}),
    ("track", [], {"--left": "left", "--right": "right", "--calib": "calib",
                   "--marker": "marker"}, {"--out": "file", "--overlay": "file"}),
    ("surface", [], {"--left": "left", "--right": "right", "--calib": "calib"},
     {"--out": "folder"}),
    ("sensing intersect", [], {"--poses": "poses", "--surface": "surface", "--calib": "calib"},
     {"--out": "file"}),
    ("marker print", [], {}, {"--out": "folder"}),
    ("demo", ["--frames", "10", "--width", "160", "--height", "128", "--revisits", "0"], {},
     {"--out": "folder"}),
    ("depth train", [], {"--config": "config"}, {"--out": "folder"}),
    ("depth eval", ["--no-sgbm"], {"--checkpoint": "depth_ckpt", "--config": "config"},
     {"--out": "file"}),
    ("depth predict", [], {"--checkpoint": "depth_ckpt", "--left": "left", "--calib": "calib"},
     {"--out": "folder"}),
    ("depth export", [], {"--checkpoint": "depth_ckpt", "--calib": "calib"}, {"--out": "file"}),
    ("seg eval", [], {"--checkpoint": "seg_ckpt", "--config": "config"}, {"--out": "file"}),
    ("seg predict", [], {"--checkpoint": "seg_ckpt", "--images": "left"}, {"--out": "folder"}),
    ("seg export", [], {"--checkpoint": "seg_ckpt"}, {"--out": "file"}),
    ("sensing predict", [], {"--checkpoint": "sensing_ckpt", "--images": "left"},
     {"--out": "folder"}),
    ("acquire", [], {"--protocol": "protocol"}, {"--out": "folder"}),
    ("validate tracking", ["--quick"], {}, {"--out": "folder"}),
    ("sim dataset", ["--preset", "tracking", "--frames", "1"], {}, {"--out": "folder"}),
    ("sim video", ["--frames", "2"], {}, {"--out": "folder"}),
    ("sim board-views", ["--views", "1", "--width", "64", "--height", "64"], {},
     {"--out": "folder"}),
    ("calibrate board", [], {}, {"--out": "folder"}),
    ("calibrate camera", ["--inner", "9x6", "--square-mm", "5"],
     {"--left": "left", "--right": "right"}, {"--out": "folder"}),
    ("calibrate probe", [], {"--left": "left", "--calib": "calib", "--marker": "marker"},
     {"--out": "folder"}),
    ("calibrate projector", ["--inner", "9x6", "--square-mm", "5"],
     {"--captures": "captures", "--calib": "calib"}, {"--out": "file"}),
]


LEARNED = {"depth train", "depth eval", "depth predict", "depth export", "seg eval",
           "seg predict", "seg export", "sensing predict"}


def _marked(cases: list[tuple[str, ...]]) -> list[object]:
    """The cases, those of a learned command marked ``learn`` (they need torch)."""
    return [pytest.param(*c, marks=pytest.mark.learn) if c[0] in LEARNED else c for c in cases]


def _input_cases() -> list[tuple[str, str, str, str]]:
    cases = []
    for command, _, inputs, _ in COMMANDS:
        for option, good_kind in inputs.items():
            kind = KIND_OF.get(option.strip("-"), KIND_OF.get(good_kind, good_kind))
            names = [*COMMON, *BAD[kind]]
            if kind == "frames" and "--calib" not in inputs:
                names.remove("other size")  # any size is good input without a calibration
            if good_kind in WRONG_KIND:
                names.append("wrong kind")
            cases += [(command, option, good_kind, name) for name in names]
    return cases


def _output_cases() -> list[tuple[str, str, str]]:
    return [(command, option, case) for command, _, _, outputs in COMMANDS
            for option in outputs for case in OUT_CASES]


def _snapshot(root: Path) -> dict[str, tuple[int, int]]:
    return {str(p.relative_to(root)): (p.stat().st_size if p.is_file() else -1,
                                       p.stat().st_mtime_ns if p.is_file() else 0)
            for p in root.rglob("*")}


def _args(command: str, good: dict[str, Path], out_root: Path) -> tuple[list[str], dict]:
    name, extra, inputs, outputs = next(c for c in COMMANDS if c[0] == command)
    args = [*name.split(), *extra]
    files = {opt: str(good[kind]) for opt, kind in inputs.items()}
    outs = {opt: str(out_root / f"out{k}{'.dat' if kind == 'file' else ''}")
            for k, (opt, kind) in enumerate(outputs.items())}
    return args, {**files, **outs}


def _invoke_and_check(args: list[str], options: dict[str, str], roots: list[Path],
                      named: str) -> None:
    before = [_snapshot(root) for root in roots]
    flat = [*args, *[x for kv in options.items() for x in kv]]
    res = runner.invoke(app, flat)
    lines = res.stderr.strip().splitlines()
    assert res.exit_code == 2, (flat, res.exit_code, res.stderr[-2000:], res.stdout[-500:])
    assert "Traceback" not in res.stderr and len(lines) == 1, res.stderr
    assert lines[0].startswith("radioguide: error: ") and named in lines[0], (named, lines)
    assert [_snapshot(root) for root in roots] == before, "something changed on disk"


@pytest.mark.parametrize("command,option,good_kind,case", _marked(_input_cases()),
                         ids=lambda x: str(x).replace(" ", "_"))
def test_bad_input_file(command, option, good_kind, case, good, tmp_path):
    bad_dir = tmp_path / "bad"
    bad_dir.mkdir()
    kind = KIND_OF.get(option.strip("-"), KIND_OF.get(good_kind, good_kind))
    if case == "wrong kind":
        bad = good[WRONG_KIND[good_kind]]
    else:
        bad = {**COMMON, **BAD[kind]}[case](bad_dir, good)
    args, options = _args(command, good, tmp_path)
    options[option] = str(bad)
    _invoke_and_check(args, options, [tmp_path, good["left"].parent], str(bad))


@pytest.mark.parametrize("command,option,case", _marked(_output_cases()),
                         ids=lambda x: str(x).replace(" ", "_"))
def test_bad_output(command, option, case, good, tmp_path):
    args, options = _args(command, good, tmp_path)
    is_folder = dict(next(c for c in COMMANDS if c[0] == command)[3])[option] == "folder"
    target = tmp_path / "target"
    if case == "existing file or folder":  # a file where a folder goes, a folder for a file
        if is_folder:
            target.write_text("precious")
        else:
            target.mkdir()
    elif case == "non-empty":
        if is_folder:
            target.mkdir()
            (target / "summary.json").write_text("precious")
        else:
            target.write_text("precious")
    elif case == "unwritable":
        target = UNWRITABLE / "out"
    else:
        (tmp_path / "afile").write_text("precious")
        target = tmp_path / "afile" / "sub"
    options[option] = str(target)
    _invoke_and_check(args, options, [tmp_path, good["left"].parent], str(target))


def test_the_matrix_is_large():
    """The closing note quotes this count; it must cover every command above."""
    n = len(_input_cases()) + len(_output_cases())
    assert {c[0] for c in _input_cases()} | {c[0] for c in _output_cases()} == \
        {c[0] for c in COMMANDS}
    assert n > 250, n

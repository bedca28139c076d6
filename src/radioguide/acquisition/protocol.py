"""The acquisition protocol of thesis ch. 7, resumable, and the dataset it writes.

At every stage position of every camera-probe set-up the runner captures, in this order, what
the protocol lists of: ``light_on`` (laparoscope light on, laser off: the network's input),
``laser_on`` (light off, laser on), ``laser_off`` (light off, laser off) and
``structured_light`` (light off, the projector's pattern stack). Raw captures go to the native
layout (``left|right/KIND/ID.png``, ``left|right/sl/ID/NAME.png``; each stack is decoded into
``depthGT/ID.npy``, :mod:`radioguide.acquisition.depth_gt`); ``captures/ID.json`` (stage
angle reached, set-up, time, camera settings) is written last, so a frame counts as captured
only once it is complete. An interrupted session resumes at the next pose with the same
command and never rewrites a captured frame. When every pose is captured the Jerry / Coffbee
layout is built from the captures: laser labels by laser-on minus laser-off
(:func:`~radioguide.sensing.laser.find_laser_spot`), the probe axis from the light-on image,
splits by set-up; frames without a laser spot or a probe are listed, not labelled.
"""

from __future__ import annotations

import json
import time
from collections.abc import Callable
from dataclasses import asdict, dataclass, field, fields
from pathlib import Path
from typing import Any

import cv2
import numpy as np

from radioguide.errors import ConfigError, DataError
from radioguide.utils.atomic import atomic_path, link_or_copy, write_jpeg_atomic, write_text_atomic
from radioguide.utils.checks import check_fields, check_value, yaml_numbers
from radioguide.utils.jsonio import dumps_clean, write_json_atomic
from radioguide.utils.yamlio import read_yaml_mapping

__all__ = ["CAPTURES", "AcquisitionProtocol", "AcquisitionResult", "RigDevices",
           "build_jerry_layout", "load_protocol", "run_protocol"]

CAPTURES = ("light_on", "laser_on", "laser_off", "structured_light")
_STATE = {"light_on": (True, False), "laser_on": (False, True), "laser_off": (False, False),
          "structured_light": (False, False)}
_FOLDER = {"light_on": "rgb", "laser_on": "laser_on", "laser_off": "laser_off"}


@dataclass(frozen=True)
class AcquisitionProtocol:
    """What to capture (``protocol.yaml``; unknown keys are errors).

    Attributes:
        backend: ``simulated`` (the phantom) or ``hardware`` (drivers in ``devices``).
        setups: Camera-probe set-ups (the operator repositions between them).
        positions: Stage positions per set-up.
        step_deg: Stage step, degrees.
        captures: Which of :data:`CAPTURES`, in capture order.
        exposure_us: Camera exposure, microseconds (None: the device's).
        white_balance: Red and blue gains (None: the device's).
        settle_s: Wait after each state change before triggering (hardware).
        devices: ``hardware``: per kind, ``{driver: NAME, options: {...}}``.
        calibration: ``hardware``: the rig's calibration YAML, copied into the dataset.
        simulation: ``simulated``: ``width``, ``height``, ``seed``.
        split_seed: Seed of the set-up split (70 / 15 / 15).
        projector: The structured-light projector for the decoder of ``depthGT``:
            ``width``, ``height`` (px) and ``phase_period_px`` (default 1024, 768 and 32, the
            simulated rig's).
        projector_calibration: ``hardware``: the projector's file (``calibrate projector``),
            copied into the dataset as ``projector.yaml``: ``depthGT`` is then triangulated
            camera to projector (the simulated rig writes its own).
    """

    backend: str = "simulated"
    setups: int = 2
    positions: int = 10
    step_deg: float = 36.0
    captures: tuple[str, ...] = ("light_on", "laser_on", "laser_off")
    exposure_us: float | None = None
    white_balance: tuple[float, float] | None = None
    settle_s: float = 0.0
    devices: dict[str, Any] = field(default_factory=dict)
    calibration: str | None = None
    simulation: dict[str, Any] = field(default_factory=dict)
    split_seed: int = 0
    projector: dict[str, Any] = field(default_factory=dict)
    projector_calibration: str | None = None

    def __post_init__(self) -> None:
        check_fields(self)
        if self.backend not in ("simulated", "hardware"):
            raise ConfigError(f"backend must be 'simulated' or 'hardware', got {self.backend!r}")
        if self.setups < 1 or self.positions < 1:
            raise ConfigError("setups and positions must be at least 1")
        if not -360.0 <= self.step_deg <= 360.0:
            raise ConfigError(f"step_deg must be within +-360, got {self.step_deg}")
        bad = [c for c in self.captures if c not in CAPTURES]
        if bad or not self.captures:
            raise ConfigError(f"unknown capture(s) {bad}; choose from {list(CAPTURES)}")
        if len(set(self.captures)) != len(self.captures):
            raise ConfigError(f"captures lists one kind twice: {list(self.captures)}")
        if self.exposure_us is not None and self.exposure_us <= 0:
            raise ConfigError(f"exposure_us must be positive, got {self.exposure_us}")
        if self.white_balance is not None and min(self.white_balance) <= 0:
            raise ConfigError(f"white_balance gains must be positive, got "
                              f"{list(self.white_balance)}")
        if self.settle_s < 0:
            raise ConfigError(f"settle_s must not be negative, got {self.settle_s}")
        unknown = sorted(set(self.simulation) - {"width", "height", "seed"})
        if unknown:
            raise ConfigError(f"unknown simulation key(s): {', '.join(unknown)}")
        for key, value in self.simulation.items():
            check_value(value, int, f"simulation.{key}")
            if key != "seed" and not 32 <= value <= 8192:
                raise ConfigError(f"simulation.{key} must be 32-8192 px, got {value}")
        unknown = sorted(set(self.projector) - {"width", "height", "phase_period_px"})
        if unknown:
            raise ConfigError(f"unknown projector key(s): {', '.join(unknown)}")
        for key, value in self.projector.items():
            check_value(value, float if key == "phase_period_px" else int, f"projector.{key}")
            if not 2 <= value <= 16384:
                raise ConfigError(f"projector.{key} must be 2-16384, got {value}")
        if self.backend == "hardware":
            missing = [k for k in ("camera", "shutter", "laser", "stage") if k not in self.devices]
            if "structured_light" in self.captures and "projector" not in self.devices:
                missing.append("projector")
            if missing:
                raise ConfigError(f"hardware protocol lacks device(s): {', '.join(missing)}")

    def to_dict(self) -> dict[str, Any]:
        """Plain values (compared on resume)."""
        d = asdict(self)
        d["captures"] = list(self.captures)
        d["white_balance"] = list(self.white_balance) if self.white_balance else None
        return d


def load_protocol(path: str | Path) -> AcquisitionProtocol:
    """Read ``protocol.yaml``.

    Raises:
        ConfigError: On a missing file, malformed YAML, unknown keys or bad values.
    """
    p = Path(path)
    raw = read_yaml_mapping(p, "protocol")
    unknown = sorted(set(raw) - {f.name for f in fields(AcquisitionProtocol)})
    if unknown:
        raise ConfigError(f"{p}: unknown protocol key(s): {', '.join(unknown)}")
    raw = yaml_numbers(raw, AcquisitionProtocol)
    for key in ("captures", "white_balance"):
        if isinstance(raw.get(key), list):
            raw[key] = tuple(raw[key])
    try:
        return AcquisitionProtocol(**raw)
    except (TypeError, ConfigError) as exc:
        raise ConfigError(f"{p}: {exc}") from None


@dataclass
class RigDevices:
    """The devices one session drives (one object may serve several roles)."""

    camera: Any
    shutter: Any
    laser: Any
    stage: Any
    projector: Any | None = None
    new_setup: Callable[[int], None] | None = None
    calibration: Callable[[Path], None] | None = None
    truth: Callable[[], dict[str, Any]] | None = None
    projector_calibration: Callable[[Path], None] | None = None

    def close(self) -> None:
        """Release every device once."""
        seen: set[int] = set()
        for dev in (self.camera, self.shutter, self.laser, self.stage, self.projector):
            if dev is not None and id(dev) not in seen:
                seen.add(id(dev))
                dev.close()


@dataclass(frozen=True)
class AcquisitionResult:
    """What a session did."""

    captured: int
    skipped: int
    labelled: int
    problems: list[str]
    depth_maps: int = 0


def _write_png(path: Path, rgb: np.ndarray) -> None:
    with atomic_path(path) as tmp:
        if not cv2.imwrite(str(tmp), np.ascontiguousarray(rgb[..., ::-1])):
            raise DataError(f"{path}: cannot write image")


def _capture_pose(devices: RigDevices, protocol: AcquisitionProtocol, out: Path, fid: str
                  ) -> None:
    for kind in protocol.captures:
        light, laser = _STATE[kind]
        devices.shutter.set_open(light)
        devices.laser.set_on(laser)
        if kind == "structured_light":
            assert devices.projector is not None
            for name in devices.projector.pattern_names():
                devices.projector.show(name)
                time.sleep(protocol.settle_s)
                left, right = devices.camera.capture()
                for side, img in (("left", left), ("right", right)):
                    _write_png(out / side / "sl" / fid / f"{name}.png", img)
            devices.projector.show(None)
            continue
        time.sleep(protocol.settle_s)
        left, right = devices.camera.capture()
        for side, img in (("left", left), ("right", right)):
            _write_png(out / side / _FOLDER[kind] / f"{fid}.png", img)


def run_protocol(protocol: AcquisitionProtocol, devices: RigDevices, out: str | Path,
                 progress: Callable[[int, int], None] | None = None) -> AcquisitionResult:
    """Capture every pose not yet captured, then build the Jerry / Coffbee layout.

    Raises:
        DataError: If ``out`` holds another protocol's session, or a device fails (what was
            captured stays).
    """
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    meta = out / "protocol.json"
    wanted = json.loads(dumps_clean(protocol.to_dict()))
    started = any((out / "captures").glob("*.json"))
    if meta.is_file() and started:
        if json.loads(meta.read_text()) != wanted:
            raise DataError(f"{out}: holds a session of another protocol; use a new folder")
    elif not meta.is_file() or json.loads(meta.read_text()) != wanted:
        # nothing captured yet: a corrected protocol replaces the one that failed to start
        (out / "calibration.yaml").unlink(missing_ok=True)
        (out / "projector.yaml").unlink(missing_ok=True)
        write_json_atomic(meta, wanted)
    if devices.calibration is not None and not (out / "calibration.yaml").is_file():
        devices.calibration(out / "calibration.yaml")
    if devices.projector_calibration is not None and not (out / "projector.yaml").is_file():
        devices.projector_calibration(out / "projector.yaml")
    devices.camera.configure(protocol.exposure_us, protocol.white_balance)
    total = protocol.setups * protocol.positions
    captured = skipped = 0
    for s in range(protocol.setups):
        ids = [f"{s * protocol.positions + p:05d}" for p in range(protocol.positions)]
        todo = [p for p, fid in enumerate(ids) if not (out / "captures" / f"{fid}.json").is_file()]
        skipped += protocol.positions - len(todo)
        if todo and devices.new_setup is not None:
            devices.new_setup(s)
        for p in todo:
            fid = ids[p]
            reached = devices.stage.move_to(p * protocol.step_deg)
            _capture_pose(devices, protocol, out, fid)
            write_json_atomic(out / "captures" / f"{fid}.json", {
                "id": fid, "setup": s, "position": p, "stage_deg": reached,
                "time": time.time(), "exposure_us": protocol.exposure_us,
                "white_balance": protocol.white_balance, "captures": list(protocol.captures),
                **({"truth": devices.truth()} if devices.truth is not None else {})})
            captured += 1
            if progress is not None:
                progress(skipped + captured, total)
    labelled, problems = build_jerry_layout(out, protocol)
    depth_maps = 0
    if "structured_light" in protocol.captures:
        from radioguide.acquisition.depth_gt import build_depth_gt
        from radioguide.surface.structured_light import StructuredLightConfig

        proj = protocol.projector
        depth_maps, more = build_depth_gt(out, StructuredLightConfig(
            projector_width=int(proj.get("width", 1024)),
            projector_height=int(proj.get("height", 768)),
            phase_period_px=float(proj.get("phase_period_px", 32.0))))
        problems += more
    return AcquisitionResult(captured, skipped, labelled, problems, depth_maps)


def build_jerry_layout(out: Path, protocol: AcquisitionProtocol) -> tuple[int, list[str]]:
    """The Jerry / Coffbee layout from the captures; returns (labelled frames, problems).

    Each frame's axis file is the probe's silhouette axis (the rig's calibration is in the
    session) or, without a calibration, the dark-probe mask's axis.
    """
    from radioguide.geometry.stereo import load_stereo_calibration
    from radioguide.sensing.axis import axis_points, dark_probe_mask, write_axis_file
    from radioguide.sensing.jerry_folder import grouped_split
    from radioguide.sensing.laser import find_laser_spot
    from radioguide.sensing.silhouette import silhouette_axis

    if not {"light_on", "laser_on", "laser_off"} <= set(protocol.captures):
        return 0, ["no laser labels: the protocol lacks light_on, laser_on or laser_off"]
    records = sorted(out.glob("captures/*.json"))
    labels: dict[str, list[str]] = {"left": [], "right": []}
    problems: list[str] = []
    labelled: list[str] = []
    for rec in records:
        fid = rec.stem
        for cam, side in ((0, "left"), (1, "right")):
            for kind in ("rgb", "laser_on", "laser_off"):
                write_jpeg_atomic(out / side / kind / f"{fid}.png",
                                  out / f"camera{cam}" / kind / f"{fid}.jpg")
            on = cv2.imread(str(out / side / "laser_on" / f"{fid}.png"))[..., ::-1]
            off = cv2.imread(str(out / side / "laser_off" / f"{fid}.png"))[..., ::-1]
            spot = find_laser_spot(on, off)
            if not spot.found:
                problems.append(f"{fid} camera{cam}: no laser spot ({spot.reason})")
                continue
            labels[side].append(f"{fid}.jpg, {spot.centre_px[0]:.3f}, {spot.centre_px[1]:.3f}")
            if cam == 0:
                rgb = np.ascontiguousarray(
                    cv2.imread(str(out / "left" / "rgb" / f"{fid}.png"))[..., ::-1])
                if (out / "calibration.yaml").is_file():
                    h, w = rgb.shape[:2]
                    camera = load_stereo_calibration(out / "calibration.yaml", (w, h)).left
                    axis = silhouette_axis(rgb, camera).points_px
                else:
                    axis = axis_points(dark_probe_mask(rgb))
                if not np.all(np.isfinite(axis)):
                    problems.append(f"{fid}: the probe was not found for its axis")
                    continue
                ann = out / "camera0" / "line_annotation_sample" / f"{fid}.txt"
                write_axis_file(ann, axis)
                link_or_copy(ann, out / "line_annotation_sample" / f"{fid}.txt")
                labelled.append(labels["left"][-1])
    write_text_atomic(out / "laserptGT" / "CenterPt.txt", "".join(f"{x}\n" for x in labels["left"]))
    write_text_atomic(out / "laserptGT" / "CenterPt_camera1.txt",
                      "".join(f"{x}\n" for x in labels["right"]))
    ids = [line.split(".")[0] for line in labelled]
    split = grouped_split(ids, group_size=protocol.positions, seed=protocol.split_seed) \
        if ids else {"train": [], "val": [], "test": []}
    by_id = dict(zip(ids, labelled, strict=True))
    for name, members in split.items():
        write_text_atomic(out / f"{name}.txt", "".join(f"{by_id[i]}\n" for i in members))
    return len(labelled), problems

"""Simulated devices of the acquisition rig, driven by the phantom.

One :class:`SimulatedRig` holds the shared physical state (light shutter, laser, projector
pattern, stage angle, camera settings) and the phantom; its devices implement the interfaces of
:mod:`radioguide.acquisition.devices`, so the protocol runner cannot tell them from hardware.
What the camera sees follows the state: light on (laser off) gives the laparoscope image; light
off gives the laser-on or laser-off image; a projected pattern gives that structured-light
image; light and laser both on add the laser spot to the lit image. Each camera-probe set-up is
drawn from the seed, so a resumed session sees the same set-ups.
"""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from radioguide.acquisition.protocol import AcquisitionProtocol, RigDevices
from radioguide.errors import ConfigError
from radioguide.geometry.stereo import save_stereo_calibration
from radioguide.sim.motion import rotation_stage_poses
from radioguide.sim.render import FramePose, RenderedFrame, Renderer
from radioguide.sim.scene import LaparoscopeConfig, Scene, SceneConfig

__all__ = ["SimulatedRig", "open_simulated_rig"]

_NOMINAL_EXPOSURE_US = 10_000.0


class SimulatedRig:
    """The phantom behind simulated camera, shutter, laser, stage and projector.

    Args:
        positions: Stage positions per set-up.
        step_deg: Stage step, degrees.
        width: Image width, px.
        height: Image height, px.
        seed: Scene and set-up seed.
    """

    def __init__(self, positions: int = 10, step_deg: float = 36.0, width: int = 640,
                 height: int = 512, seed: int = 0) -> None:
        cfg = replace(SceneConfig(seed=seed, probe_variant="plain"),
                      laparoscope=LaparoscopeConfig(width=width, height=height))
        self.scene = Scene(cfg)
        self.renderer = Renderer(self.scene)
        self.positions, self.step_deg, self.seed = positions, step_deg, seed
        self.light_open, self.laser_on = True, False
        self.pattern: str | None = None
        self.angle_deg = 0.0
        self.exposure_gain, self.white_balance = 1.0, (1.0, 1.0)
        self._poses: list[FramePose] = []
        self._setup = -1
        self._frame: RenderedFrame | None = None
        self._sl: dict | None = None
        self._key: tuple[int, int] = (-1, -1)
        self._pattern_names: list[str] | None = None

    def new_setup(self, index: int) -> None:
        """Place camera and probe for set-up ``index`` (the same every time for a seed)."""
        rng = np.random.default_rng(np.random.SeedSequence([self.seed, 7, index]))
        self._poses = rotation_stage_poses(self.scene, 1, rng, steps=self.positions,
                                           step_deg=self.step_deg)
        self._setup = index

    def _position(self) -> int:
        k = self.angle_deg / self.step_deg
        if abs(k - round(k)) > 1e-6 or not 0 <= round(k) < self.positions:
            raise ConfigError(f"the simulated stage renders the protocol's {self.positions} "
                              f"positions of {self.step_deg:g} deg; {self.angle_deg:g} is not one")
        return int(round(k))

    def pose(self) -> FramePose:
        """The current camera / probe pose in the tissue frame."""
        if self._setup < 0:
            raise ConfigError("no set-up placed yet (new_setup)")
        return self._poses[self._position()]

    def rendered(self) -> RenderedFrame:
        """The phantom at the current set-up and stage position (cached)."""
        key = (self._setup, self._position())
        if key != self._key or self._frame is None:
            seed = int(np.random.SeedSequence([self.seed, 8, *key]).generate_state(1)[0])
            self._frame = self.renderer.render_frame(self.pose(), seed=seed, laser=True)
            self._sl, self._key = None, key
        return self._frame

    def structured_light(self) -> dict:
        """The structured-light captures of the current position (cached)."""
        from radioguide.sim.structured_light import render_structured_light

        self.rendered()  # brings the cache to the current position
        if self._sl is None:
            self._sl = render_structured_light(self.renderer, self.pose(), seed=self._key[1])
        return self._sl

    def _view(self, side: str) -> NDArray[np.uint8]:
        frame = self.rendered()
        view = frame.left if side == "left" else frame.right
        assert view.laser_on is not None and view.laser_off is not None
        if self.pattern is not None:
            img = self.structured_light()[side].images[self.pattern]
            if img.ndim == 2:
                img = np.repeat(img[..., None], 3, axis=2)
        elif self.light_open:
            img = view.rgb
            if self.laser_on:
                spot = view.laser_on.astype(np.int16) - view.laser_off.astype(np.int16)
                img = np.clip(img.astype(np.int16) + np.maximum(spot, 0), 0, 255)
        else:
            img = view.laser_on if self.laser_on else view.laser_off
        out = img.astype(np.float32) * self.exposure_gain
        out[..., 0] *= self.white_balance[0]
        out[..., 2] *= self.white_balance[1]
        return np.clip(np.rint(out), 0, 255).astype(np.uint8)

    # the devices -------------------------------------------------------------------------

    def configure(self, exposure_us: float | None, white_balance: tuple[float, float] | None
                  ) -> None:
        """Camera: exposure (relative to 10 ms) and red / blue gains."""
        if exposure_us is not None:
            self.exposure_gain = float(exposure_us) / _NOMINAL_EXPOSURE_US
        if white_balance is not None:
            self.white_balance = (float(white_balance[0]), float(white_balance[1]))

    def capture(self) -> tuple[NDArray[np.uint8], NDArray[np.uint8]]:
        """Camera: trigger both views."""
        return self._view("left"), self._view("right")

    def set_open(self, is_open: bool) -> None:
        """Shutter."""
        self.light_open = bool(is_open)

    def set_on(self, on: bool) -> None:
        """Laser."""
        self.laser_on = bool(on)

    def move_to(self, angle_deg: float) -> float:
        """Stage."""
        self.angle_deg = float(angle_deg)
        self._position()
        return self.angle_deg

    def pattern_names(self) -> list[str]:
        """Projector: the pattern stack."""
        from radioguide.sim.structured_light import pattern_stack

        if self._pattern_names is None:
            self._pattern_names = [p.name for p in pattern_stack(self.renderer)]
        return list(self._pattern_names)

    def show(self, name: str | None) -> None:
        """Projector: a pattern, or off."""
        if name is not None and name not in self.pattern_names():
            raise ConfigError(f"the projector has no pattern {name!r}")
        self.pattern = name

    def close(self) -> None:
        """Nothing to release."""


def open_simulated_rig(protocol: AcquisitionProtocol) -> RigDevices:
    """Every device of a ``backend: simulated`` protocol, on one :class:`SimulatedRig`."""
    sim = protocol.simulation
    rig = SimulatedRig(protocol.positions, protocol.step_deg, int(sim.get("width", 640)),
                       int(sim.get("height", 512)), int(sim.get("seed", 0)))

    def truth() -> dict:
        t = rig.rendered().truth
        return {"intersection_px": t.intersection_px, "T_cam_probe": t.T_cam_probe.tolist()}

    def projector_calibration(path: Path) -> None:
        from radioguide.calibration.projector import (
            ProjectorCalibration,
            save_projector_calibration,
        )
        from radioguide.sim.structured_light import projector_model

        proj, T_cam_proj = projector_model(rig.renderer)
        save_projector_calibration(ProjectorCalibration(proj, T_cam_proj, 0.0, 0), path)

    return RigDevices(rig, rig, rig, rig, rig, new_setup=rig.new_setup,
                      calibration=lambda p: save_stereo_calibration(rig.scene.rig, p),
                      truth=truth, projector_calibration=projector_calibration)

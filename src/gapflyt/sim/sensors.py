"""The simulated onboard camera: renders frames from the vehicle's true pose.

Each capture gives two records: the :class:`~gapflyt.vehicle.camera_mount.CameraFrame`
the vehicle's computer receives (index, time, image) and, apart from it, the
:class:`FrameTruth` only the renderer knows (the true camera pose and gap
mask), which goes to the harness alone (judge, benchmarks, plots).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy.spatial.transform import Rotation

from gapflyt.errors import InvalidInputError
from gapflyt.geometry.camera import Pose
from gapflyt.sim.render import Effects, render
from gapflyt.sim.scene import Scene
from gapflyt.vehicle.camera_mount import CameraFrame, CameraMount
from gapflyt.vehicle.state import VehicleState

__all__ = ["FrameTruth", "OnboardCamera"]


@dataclass(frozen=True, eq=False)
class FrameTruth:
    """Ground truth of one rendered frame, for the harness only (never onboard).

    Attributes
    ----------
    index : int
        Index of the :class:`~gapflyt.vehicle.camera_mount.CameraFrame` it belongs to.
    pose : Pose
        True camera pose at the frame's time.
    gap_mask : ndarray of bool, shape (H, W)
        Pixels that see through the gap.
    """

    index: int
    pose: Pose
    gap_mask: np.ndarray


class OnboardCamera:
    """Renders the scene from the vehicle's true pose at the mount's frame rate.

    Parameters
    ----------
    scene : Scene
    mount : CameraMount
    effects : Effects, optional
        Sensor noise and blur (default: Gaussian noise of 2 grey levels).
    seed : int
        Seeds the noise.
    exposure_s : float
        Exposure time, seconds (0: no motion blur). Each row then averages
        `blur_samples` renderings spread over its exposure.
    readout_s : float
        Rolling-shutter readout time from the first row to the last, seconds
        (0: global shutter). Row ``r`` ends its exposure at
        ``t - readout_s (1 - r / (H - 1))``, ``t`` being the frame's time.
    blur_samples : int
        Renderings per row band averaged for the motion blur.
    shutter_bands : int
        Bands of rows rendered at their own time for the rolling shutter
        (the readout is piecewise constant over a band).

    Notes
    -----
    Drawing 660 000 Gaussian samples per frame would cost more than the
    rendering, so the noise of ``effects`` is drawn once, on a field 64 px
    larger than the image, and each frame adds a window of it at a fresh
    random offset (the pattern moves between frames, so flow and tracking
    do not lock onto it).

    Motion blur and the rolling shutter need the camera's pose shortly
    before the frame's time: it is extrapolated from the vehicle's state
    with constant velocity and body rates (exposures and readouts last
    milliseconds). They cost ``blur_samples`` and ``shutter_bands``
    renderings per frame, so both are off by default. The frame's ground
    truth mask is composed band by band like the image (the majority of
    the blur samples).
    """

    def __init__(self, scene: Scene, mount: CameraMount | None = None, effects: Effects | None = None,
                 seed: int = 0, *, exposure_s: float = 0.0, readout_s: float = 0.0, blur_samples: int = 5,
                 shutter_bands: int = 16):
        if not isinstance(scene, Scene):
            raise InvalidInputError(f"scene must be a Scene, got {type(scene).__name__}")
        for name, value in (("exposure_s", exposure_s), ("readout_s", readout_s)):
            if not (math.isfinite(value) and value >= 0):
                raise InvalidInputError(f"{name} must be a number of seconds >= 0, got {value!r}")
        if int(blur_samples) < 1 or int(shutter_bands) < 1:
            raise InvalidInputError(f"blur_samples and shutter_bands must be >= 1, got {blur_samples} and {shutter_bands}")
        self.exposure_s = float(exposure_s)
        self.readout_s = float(readout_s)
        self.scene = scene
        self.mount = mount or CameraMount()
        self.blur_samples = int(blur_samples) if self.exposure_s > 0 else 1
        self.shutter_bands = min(int(shutter_bands), self.mount.camera.height) if self.readout_s > 0 else 1
        self.effects = Effects(noise_sigma=2.0) if effects is None else effects
        self.seed = int(seed)
        self._rng = np.random.default_rng(self.seed)
        cam = self.mount.camera
        self._noise = None
        if self.effects.noise_sigma > 0:
            field = self._rng.standard_normal((cam.height + 64, cam.width + 64, 3), dtype=np.float32)
            self._noise = np.round(field * np.float32(self.effects.noise_sigma)).astype(np.int16)
        self._clean_effects = Effects(blur_sigma_px=self.effects.blur_sigma_px,
                                      brightness_gain=self.effects.brightness_gain,
                                      brightness_offset=self.effects.brightness_offset)
        self.period_s = 1.0 / self.mount.frame_rate_hz
        self._next_time = 0.0
        self._count = 0

    def due(self, time_s: float) -> bool:
        """True when a frame is due at `time_s` (within half a microsecond of the schedule)."""
        return time_s + 5e-7 >= self._next_time

    def capture(self, state: VehicleState) -> tuple[CameraFrame, FrameTruth] | None:
        """Render the frame of `state` and advance the schedule.

        Parameters
        ----------
        state : VehicleState
            The vehicle's true state at the frame's time.

        Returns
        -------
        (CameraFrame, FrameTruth) or None
            The onboard frame and its ground truth; None when the scene
            cannot be rendered from there (the camera has reached or passed
            the foreground wall).
        """
        self._next_time += self.period_s
        while self._next_time <= state.time_s:
            self._next_time += self.period_s
        pose = self.mount.pose_of(state)
        try:
            if self.blur_samples == 1 and self.shutter_bands == 1:
                frame = render(self.scene, self.mount.camera, pose, self._clean_effects)
                image, gap_mask = frame.image, frame.gap_mask
            else:
                image, gap_mask = self._render_exposure(state)
        except InvalidInputError:
            return None
        if self._noise is not None:
            h, w = image.shape[:2]
            dy, dx = self._rng.integers(0, 64, 2)
            noisy = image.astype(np.int16) + self._noise[dy:dy + h, dx:dx + w]
            image = np.clip(noisy, 0, 255).astype(np.uint8)
        out = CameraFrame(self._count, state.time_s, image), FrameTruth(self._count, pose, gap_mask)
        self._count += 1
        return out

    def _pose_before(self, state: VehicleState, seconds: float) -> Pose:
        """Camera pose `seconds` before `state`, at constant velocity and body rates."""
        position = state.position - state.velocity * seconds
        rotation = state.rotation @ Rotation.from_rotvec(-np.asarray(state.body_rates, dtype=float) * seconds).as_matrix()
        return self.mount.pose(position, rotation)

    def _render_exposure(self, state: VehicleState) -> tuple[np.ndarray, np.ndarray]:
        """Image and gap mask with motion blur and/or a rolling shutter (see the class notes)."""
        cam = self.mount.camera
        h = cam.height
        edges = np.linspace(0, h, self.shutter_bands + 1).round().astype(int)
        image = np.zeros((h, cam.width, 3), np.float32)
        votes = np.zeros((h, cam.width), np.float32)
        for b in range(self.shutter_bands):
            y0, y1 = edges[b], edges[b + 1]
            if y1 <= y0:
                continue
            centre_row = 0.5 * (y0 + y1 - 1)
            band_end = self.readout_s * (1.0 - centre_row / max(h - 1, 1))  # seconds before the frame time
            for k in range(self.blur_samples):
                before = band_end + self.exposure_s * (k + 0.5) / self.blur_samples
                frame = render(self.scene, cam, self._pose_before(state, before), self._clean_effects)
                image[y0:y1] += frame.image[y0:y1]
                votes[y0:y1] += frame.gap_mask[y0:y1]
        n = np.float32(self.blur_samples)
        return np.clip(np.rint(image / n), 0, 255).astype(np.uint8), votes / n >= 0.5

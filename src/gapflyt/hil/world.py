"""The simulated world behind a loopback peer: rotorpy dynamics, the onboard camera and the judge, in one scene.

:class:`SimulatedWorld` gives a peer its two hooks (:mod:`gapflyt.hil.hooks`)
and a referee:

* ``step(command, dt)``: the body-frame command the link delivered, turned
  into a world velocity by the vehicle's heading, flown by the rotorpy
  :class:`~gapflyt.sim.dynamics.Quadrotor` (Bebop 2 + TX2, the scene's wind);
  after every physics step the :class:`~gapflyt.sim.judge.CrossingJudge`
  checks the clearance ellipsoid against the walls;
* ``render(state)``: the :class:`~gapflyt.sim.sensors.OnboardCamera` frame of
  that state (full 576×384 at the mount's rate: the mission's inputs are the
  simulator's);
* ``report()``: the judge's verdict and the truth of the flight, which the
  peer sends over its control pipe.

Frames: the peer's vehicle stands on the ground before its take-off, the
mission starts where the scene's flight starts (:attr:`FlightScene.start_position`).
So the peer's frame P is the scene's world W lifted by the take-off height:
``p_P = p_W + (0, 0, takeoff_height_m)``; the vehicle rests at P's origin and
the take-off climbs to the scene's start. A vehicle that touches a wall
stops there (it crashed); the state stream goes on.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from gapflyt._shared.validation import check_integer, check_real
from gapflyt.links.messages import VelocityCommand, yaw_rotation
from gapflyt.sim.dynamics import Quadrotor
from gapflyt.sim.flight import FlightScene, FlightSceneParams, random_flight_scene
from gapflyt.sim.judge import Crossing, CrossingJudge
from gapflyt.sim.render import Effects
from gapflyt.sim.sensors import OnboardCamera
from gapflyt.vehicle.airframe import BEBOP2_TX2_BODY
from gapflyt.vehicle.camera_mount import CameraMount
from gapflyt.vehicle.state import VehicleState

__all__ = ["FINAL_VERDICTS", "SimulatedWorld", "WorldConfig"]

#: The judge's verdicts that end a flight.
FINAL_VERDICTS = (Crossing.PASSED, Crossing.COLLIDED, Crossing.REACHED_BACKGROUND)


@dataclass(frozen=True)
class WorldConfig:
    """The simulated world of one HIL trial (picklable: it travels to the peer process).

    Parameters
    ----------
    seed : int
        Seeds the flight scene (:func:`~gapflyt.sim.flight.random_flight_scene`) and the camera noise.
    takeoff_height_m : float
        Height of the scene's start above the peer's ground, metres (> 0); the peer's take-off height.
    physics_rate_hz : float
        Physics steps per second (the peer's rate), Hz (>= 50).
    max_tilt_deg : float
        Tilt limit of the emulated autopilot, degrees.
    noise_sigma : float
        Camera noise, grey levels (>= 0).
    mount : CameraMount
        The camera (its frame rate is the video rate).
    """

    seed: int = 0
    takeoff_height_m: float = 1.0
    physics_rate_hz: float = 100.0
    max_tilt_deg: float = 12.0
    noise_sigma: float = 2.0
    mount: CameraMount = field(default_factory=CameraMount)

    def __post_init__(self):
        check_integer(self.seed, "seed", 0)
        object.__setattr__(self, "takeoff_height_m", check_real(self.takeoff_height_m, "takeoff_height_m", 0.0,
                                                                low_open=True))
        object.__setattr__(self, "physics_rate_hz", check_real(self.physics_rate_hz, "physics_rate_hz", 50.0))
        object.__setattr__(self, "max_tilt_deg", check_real(self.max_tilt_deg, "max_tilt_deg", 0.0, 80.0,
                                                            low_open=True, high_open=True))
        object.__setattr__(self, "noise_sigma", check_real(self.noise_sigma, "noise_sigma", 0.0))

    def flight(self) -> FlightScene:
        """The trial's flight scene: the one ``gapflyt fly --seed`` draws for this camera mount."""
        params = FlightSceneParams(camera_offset_m=float(self.mount.position_body_m[0]),
                                   camera_pitch_deg=self.mount.uptilt_deg)
        return random_flight_scene(self.seed, BEBOP2_TX2_BODY.frontal_semi_axes_m, self.mount.camera, params)


class SimulatedWorld:
    """Dynamics, camera and judge of one HIL trial (see the module notes).

    Parameters
    ----------
    config : WorldConfig
    flight : FlightScene, optional
        Default ``config.flight()``.
    """

    def __init__(self, config: WorldConfig | None = None, flight: FlightScene | None = None):
        self.config = config if config is not None else WorldConfig()
        self.flight = flight if flight is not None else self.config.flight()
        self.lift = np.array([0.0, 0.0, self.config.takeoff_height_m])
        self.quadrotor = Quadrotor(max_tilt_deg=self.config.max_tilt_deg, physics_rate_hz=self.config.physics_rate_hz,
                                   wind_mps=self.flight.wind_mps)
        self.quadrotor.reset(np.asarray(self.flight.start_position, dtype=float) - self.lift)
        self.camera = OnboardCamera(self.flight.scene, self.config.mount, Effects(noise_sigma=self.config.noise_sigma),
                                    seed=self.config.seed)
        self.judge = CrossingJudge(self.flight.scene, self.quadrotor.body)
        self.verdict = Crossing.APPROACHING
        self.crossing_speed_mps: float | None = None
        self.crashed_at_s: float | None = None
        self._state = self._lifted(self.quadrotor.state)
        self._blank: np.ndarray | None = None
        self.frames_rendered = 0

    def _lifted(self, state: VehicleState) -> VehicleState:
        return VehicleState(state.time_s, state.position + self.lift, state.velocity, state.rotation, state.body_rates)

    def step(self, command: VelocityCommand, dt: float) -> VehicleState:
        """Fly `command` (body frame, heading-aligned) for `dt` seconds; the peer's state (frame P)."""
        steps = int(round(dt * self.config.physics_rate_hz))
        for _ in range(steps):
            if self.verdict in (Crossing.COLLIDED, Crossing.REACHED_BACKGROUND):
                break  # crashed: the vehicle stays at the wall
            s = self.quadrotor.state
            heading = math.atan2(s.rotation[1, 0], s.rotation[0, 0])
            world = yaw_rotation(heading) @ command.linear
            state = self.quadrotor.step({"cmd_v": world})
            self._judge(state)
        self._state = self._lifted(self.quadrotor.state)
        return self._state

    def _judge(self, state: VehicleState) -> None:
        crossed = self.judge.crossing_point_m
        verdict = self.judge.update(state.position, state.rotation)
        if crossed is None and self.judge.crossing_point_m is not None:
            self.crossing_speed_mps = float(np.linalg.norm(state.velocity))
        if verdict in FINAL_VERDICTS and self.verdict not in FINAL_VERDICTS:
            self.crashed_at_s = None if verdict is Crossing.PASSED else state.time_s
        self.verdict = verdict

    def render(self, state: VehicleState) -> np.ndarray:
        """The onboard camera's RGB frame of the peer's `state` (grey where the camera is past the wall)."""
        world = VehicleState(state.time_s, state.position - self.lift, state.velocity, state.rotation,
                             state.body_rates)
        captured = self.camera.capture(world)
        self.frames_rendered += 1
        if captured is None:
            if self._blank is None:
                cam = self.config.mount.camera
                self._blank = np.full((cam.height, cam.width, 3), 128, np.uint8)
            return self._blank
        return captured[0].image

    def report(self) -> dict:
        """The judge's verdict and the flight's truth (JSON-ready)."""
        scene = self.flight.scene
        clearance = self.judge.min_clearance_m
        gap = scene.gap_polygon
        size = None if gap is None else [float(gap.bounds[2] - gap.bounds[0]), float(gap.bounds[3] - gap.bounds[1])]
        return {
            "verdict": self.verdict.name, "final": self.verdict in FINAL_VERDICTS,
            "min_clearance_m": None if math.isinf(clearance) else float(clearance),
            "crossing_point_m": None if self.judge.crossing_point_m is None else list(self.judge.crossing_point_m),
            "crossing_speed_mps": self.crossing_speed_mps, "shape": scene.shape,
            "tolerance_m": float(self.flight.tolerance_m), "true_gap_size_m": size,
            "sim_time_s": float(self.quadrotor.time_s), "frames_rendered": self.frames_rendered,
            "position_m": (self.quadrotor.state.position).tolist(),
        }

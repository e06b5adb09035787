"""Quadrotor dynamics: rotorpy's ``Multirotor`` behind the velocity interface of a Bebop 2.

Frames
------
World W (gapflyt's): right-handed, z up, metres; the walls face a vehicle
looking along +y. rotorpy's ``cmd_vel`` abstraction holds the heading at
yaw 0, i.e. the body x axis along *its* world x. The dynamics therefore run
in a simulation frame S that is W yawed by -90°: ``x_W = R_WORLD_FROM_SIM @ x_S``
(S's x is W's +y, the direction of the walls). Every state and command that
leaves or enters :class:`Quadrotor` is in W. The body frame B is rotorpy's:
x forward, y left, z up, origin at the centre of mass.

The Bebop 2 is flown through ROS with velocity commands; its autopilot
limits the tilt and smooths the commands. :class:`Quadrotor` emulates that
by shaping the velocity set-point that reaches rotorpy's velocity loop: it
approaches the command with a time constant ``setpoint_time_constant_s``, with
its acceleration limited to ``g tan(max_tilt)`` and its jerk to ``max_jerk``
(so the attitude, and with it the camera, turns smoothly).
"""

from __future__ import annotations

import math

import numpy as np
from scipy.spatial.transform import Rotation

from gapflyt.constants import GRAVITY_MPS2
from gapflyt.errors import InvalidInputError
from gapflyt.vehicle.airframe import BEBOP2_TX2_BODY, BEBOP2_TX2_PARAMS
from gapflyt.vehicle.body import ClearanceEllipsoid
from gapflyt.vehicle.interface import CONTROL_ABSTRACTIONS, VehicleInterface
from gapflyt.vehicle.state import VehicleState

__all__ = ["R_WORLD_FROM_SIM", "Quadrotor", "QuadrotorInterface", "CONTROL_ABSTRACTIONS"]

#: Rotation from rotorpy's simulation frame S to the world frame W (yaw +90°).
R_WORLD_FROM_SIM = np.array([[0.0, -1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]])


def _clip_norm(v: np.ndarray, limit: float) -> np.ndarray:
    norm = float(np.linalg.norm(v))
    return v if norm <= limit else v * (limit / norm)


class Quadrotor:
    """A multirotor flown by velocity (or thrust and attitude) commands in the world frame.

    Parameters
    ----------
    params : dict
        rotorpy ``quad_params``; default a Bebop 2 with a TX2.
    body : ClearanceEllipsoid
        Clearance ellipsoid of the vehicle.
    control_abstraction : {"cmd_vel", "cmd_ctatt"}
        ``cmd_vel``: commands ``{"cmd_v": (3,)}``, world velocity, m/s (the
        Bebop's interface). ``cmd_ctatt``: ``{"cmd_thrust": N, "cmd_q": (4,)}``,
        collective thrust and the body-to-world attitude quaternion [x, y, z, w].
    max_tilt_deg : float
        Tilt the emulated autopilot allows; the velocity set-point slews at
        ``g tan(max_tilt_deg)`` m/s² (cmd_vel only).
    physics_rate_hz : float
        Integration steps per second.
    max_jerk_mps3 : float
        Limit on the change of the set-point's acceleration, m/s³ (cmd_vel only).
    setpoint_time_constant_s : float
        Time constant with which the set-point follows the command, seconds.
    velocity_integral_gain_per_s : float
        Integral gain of the emulated autopilot's velocity loop, 1/s (cmd_vel
        only; 0 leaves rotorpy's proportional loop and its drag lag alone).
    wind_mps : array_like, shape (3,)
        Constant wind in the world frame, m/s (it drags the vehicle off its
        course, so the controller has drift to correct).
    integrator : {"rk4", "solve_ivp"}
        ``rk4``: rotorpy's state derivative (``Multirotor._s_dot_fn``) with one
        classical Runge–Kutta step per physics step (4 evaluations, without
        ``solve_ivp``'s overhead). ``solve_ivp``: rotorpy's own
        ``Multirotor.step`` (adaptive RK23).

    Notes
    -----
    The command is held over each physics step; ground contact is off (the
    mission starts in the air).
    """

    #: Anti-windup bound of the velocity integral, m/s.
    MAX_VELOCITY_INTEGRAL_MPS = 1.0

    def __init__(self, params: dict | None = None, body: ClearanceEllipsoid = BEBOP2_TX2_BODY,
                 control_abstraction: str = "cmd_vel", max_tilt_deg: float = 12.0,
                 physics_rate_hz: float = 120.0, wind_mps=(0.0, 0.0, 0.0), *, max_jerk_mps3: float = 10.0,
                 setpoint_time_constant_s: float = 0.1, velocity_integral_gain_per_s: float = 2.0,
                 integrator: str = "rk4"):
        from rotorpy.vehicles.multirotor import Multirotor

        if control_abstraction not in CONTROL_ABSTRACTIONS:
            raise InvalidInputError(
                f"control_abstraction must be one of {', '.join(CONTROL_ABSTRACTIONS)}, got {control_abstraction!r}"
            )
        if not (math.isfinite(max_tilt_deg) and 0.0 < max_tilt_deg < 80.0):
            raise InvalidInputError(f"max_tilt_deg must lie in (0, 80) degrees, got {max_tilt_deg!r}")
        if not (math.isfinite(physics_rate_hz) and physics_rate_hz >= 50.0):
            raise InvalidInputError(f"physics_rate_hz must be >= 50 Hz, got {physics_rate_hz!r}")
        if not (math.isfinite(max_jerk_mps3) and max_jerk_mps3 > 0):
            raise InvalidInputError(f"max_jerk_mps3 must be positive, got {max_jerk_mps3!r}")
        if not (math.isfinite(setpoint_time_constant_s) and setpoint_time_constant_s > 0):
            raise InvalidInputError(f"setpoint_time_constant_s must be positive, got {setpoint_time_constant_s!r}")
        if not (math.isfinite(velocity_integral_gain_per_s) and velocity_integral_gain_per_s >= 0):
            raise InvalidInputError(f"velocity_integral_gain_per_s must be >= 0, got {velocity_integral_gain_per_s!r}")
        if integrator not in ("rk4", "solve_ivp"):
            raise InvalidInputError(f'integrator must be "rk4" or "solve_ivp", got {integrator!r}')
        self.integrator = integrator
        wind = np.asarray(wind_mps, dtype=float)
        if wind.shape != (3,) or not np.all(np.isfinite(wind)):
            raise InvalidInputError(f"wind_mps must be three finite numbers, got {wind_mps!r}")
        self.params = dict(BEBOP2_TX2_PARAMS if params is None else params)
        self.body = body
        self.control_abstraction = control_abstraction
        self.max_acceleration_mps2 = GRAVITY_MPS2 * math.tan(math.radians(max_tilt_deg))
        self.max_jerk_mps3 = float(max_jerk_mps3)
        self.setpoint_time_constant_s = float(setpoint_time_constant_s)
        self.dt = 1.0 / float(physics_rate_hz)
        self.mass_kg = float(self.params["mass"])
        self.hover_rotor_speed = math.sqrt(self.mass_kg * GRAVITY_MPS2 / (self.params["num_rotors"] * self.params["k_eta"]))
        self._wind_sim = R_WORLD_FROM_SIM.T @ wind
        self._model = Multirotor(self.params, control_abstraction=control_abstraction,
                                 integrator_kwargs={"method": "RK23", "rtol": 1e-2, "atol": 1e-4})
        self._sim_state: dict | None = None
        self._setpoint = np.zeros(3)
        self._setpoint_acceleration = np.zeros(3)
        self._velocity_integral = np.zeros(3)
        self._velocity_gain = float(self.params["k_v"])
        self.velocity_integral_gain_per_s = float(velocity_integral_gain_per_s)
        self.time_s = 0.0

    # ------------------------------------------------------------------ state
    def reset(self, position, velocity=(0.0, 0.0, 0.0)) -> VehicleState:
        """Start hovering level at `position` (world, metres), facing +y."""
        pos = np.asarray(position, dtype=float)
        vel = np.asarray(velocity, dtype=float)
        if pos.shape != (3,) or vel.shape != (3,) or not (np.all(np.isfinite(pos)) and np.all(np.isfinite(vel))):
            raise InvalidInputError(f"position and velocity must be three finite numbers, got {position!r}, {velocity!r}")
        self._sim_state = {
            "x": R_WORLD_FROM_SIM.T @ pos,
            "v": R_WORLD_FROM_SIM.T @ vel,
            "q": np.array([0.0, 0.0, 0.0, 1.0]),
            "w": np.zeros(3),
            "wind": self._wind_sim.copy(),
            "rotor_speeds": np.full(self.params["num_rotors"], self.hover_rotor_speed),
        }
        self._setpoint = vel.copy()
        self._setpoint_acceleration = np.zeros(3)
        self._velocity_integral = np.zeros(3)
        self.time_s = 0.0
        return self.state

    @property
    def state(self) -> VehicleState:
        """The current state in the world frame."""
        if self._sim_state is None:
            raise InvalidInputError("the quadrotor has no state yet: call reset(position) first")
        s = self._sim_state
        rot = R_WORLD_FROM_SIM @ Rotation.from_quat(s["q"]).as_matrix()
        return VehicleState(self.time_s, R_WORLD_FROM_SIM @ s["x"], R_WORLD_FROM_SIM @ s["v"], rot, s["w"].copy())

    @property
    def velocity_setpoint(self) -> np.ndarray:
        """The slewed velocity set-point the autopilot tracks now, world, m/s."""
        return self._setpoint.copy()

    def speed_up_distance_m(self, speed_mps: float, from_speed_mps: float = 0.0, reached_fraction: float = 0.98) -> float:
        """Distance the velocity set-point covers while it slews from `from_speed_mps` to `speed_mps`.

        The set-point shaper (time constant, acceleration limit ``g tan(max_tilt)``,
        jerk limit) is integrated along one axis until the set-point reaches
        `reached_fraction` of the change. The vehicle's velocity loop lags the
        set-point slightly, so the vehicle itself needs a little more: the
        mission adds a margin.

        Parameters
        ----------
        speed_mps, from_speed_mps : float
            Final and initial speed along the axis, m/s (negative: backwards).
        reached_fraction : float
            Part of the change in speed that counts as reached, in (0, 1).

        Returns
        -------
        float
            Signed distance along the axis, metres.
        """
        if not (math.isfinite(speed_mps) and math.isfinite(from_speed_mps)):
            raise InvalidInputError(f"speeds must be finite, got {speed_mps!r} and {from_speed_mps!r}")
        if not 0.0 < reached_fraction < 1.0:
            raise InvalidInputError(f"reached_fraction must lie in (0, 1), got {reached_fraction!r}")
        change = speed_mps - from_speed_mps
        v, a, distance = np.array([from_speed_mps]), np.zeros(1), 0.0
        target = np.array([speed_mps])
        # A slew from rest at the acceleration limit takes |change| / a_max; ten
        # times that bounds the loop for any time constant and jerk limit.
        steps = int(10.0 * (abs(change) / self.max_acceleration_mps2 + self.setpoint_time_constant_s
                            + self.max_acceleration_mps2 / self.max_jerk_mps3) / self.dt) + 1
        for _ in range(steps):
            if abs(float(v[0]) - from_speed_mps) >= reached_fraction * abs(change):
                break
            v, a = self._shaper_step(v, a, target)
            distance += float(v[0]) * self.dt
        return distance

    # ------------------------------------------------------------------- step
    def step(self, command: dict) -> VehicleState:
        """Integrate one physics step (``1 / physics_rate_hz`` s) with `command` held.

        Parameters
        ----------
        command : dict
            ``{"cmd_v": (3,)}`` (cmd_vel) or ``{"cmd_thrust": float, "cmd_q": (4,)}``
            (cmd_ctatt), world frame.

        Returns
        -------
        VehicleState
        """
        if self._sim_state is None:
            raise InvalidInputError("the quadrotor has no state yet: call reset(position) first")
        self._sim_state["wind"] = self._wind_sim.copy()
        control = self._to_sim(command)
        if self.integrator == "solve_ivp":
            self._sim_state = self._model.step(self._sim_state, control, self.dt)
        else:
            self._sim_state = self._rk4_step(self._sim_state, control)
        self.time_s += self.dt
        return self.state

    def _rk4_step(self, state: dict, control: dict) -> dict:
        from rotorpy.vehicles.multirotor import Multirotor

        model = self._model
        rotor_cmd = np.clip(model.get_cmd_motor_speeds(state, control), model.rotor_speed_min, model.rotor_speed_max)
        s = Multirotor._pack_state(state)
        h = self.dt
        k1 = model._s_dot_fn(0.0, s, rotor_cmd)
        k2 = model._s_dot_fn(0.0, s + 0.5 * h * k1, rotor_cmd)
        k3 = model._s_dot_fn(0.0, s + 0.5 * h * k2, rotor_cmd)
        k4 = model._s_dot_fn(0.0, s + h * k3, rotor_cmd)
        new = Multirotor._unpack_state(s + (h / 6.0) * (k1 + 2.0 * k2 + 2.0 * k3 + k4))
        new["q"] = new["q"] / np.linalg.norm(new["q"])
        new["rotor_speeds"] = np.clip(new["rotor_speeds"], model.rotor_speed_min, model.rotor_speed_max)
        return new

    def _shaper_step(self, setpoint: np.ndarray, acceleration: np.ndarray,
                     target: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """One physics step of the set-point shaper: (new set-point, new set-point acceleration)."""
        wanted = _clip_norm((target - setpoint) / self.setpoint_time_constant_s, self.max_acceleration_mps2)
        acceleration = acceleration + _clip_norm(wanted - acceleration, self.max_jerk_mps3 * self.dt)
        return setpoint + acceleration * self.dt, acceleration

    def _shape_setpoint(self, target: np.ndarray) -> None:
        self._setpoint, self._setpoint_acceleration = self._shaper_step(
            self._setpoint, self._setpoint_acceleration, target)

    def _to_sim(self, command: dict) -> dict:
        if self.control_abstraction == "cmd_vel":
            try:
                target = np.asarray(command["cmd_v"], dtype=float)
            except KeyError as exc:
                raise InvalidInputError("a cmd_vel command needs the key 'cmd_v' (world velocity, m/s)") from exc
            if target.shape != (3,) or not np.all(np.isfinite(target)):
                raise InvalidInputError(f"cmd_v must be three finite numbers, got {command['cmd_v']!r}")
            self._shape_setpoint(target)
            # rotorpy's velocity loop is proportional (a = k_v (v_cmd - v)), so
            # rotor drag leaves a steady lag (0.2 m/s at 4 m/s); the Bebop's
            # autopilot holds the commanded speed. Emulate that with an
            # integral of the velocity error and a feed-forward of the
            # set-point's acceleration.
            velocity = R_WORLD_FROM_SIM @ self._sim_state["v"]
            self._velocity_integral = _clip_norm(
                self._velocity_integral + self.velocity_integral_gain_per_s * (self._setpoint - velocity) * self.dt,
                self.MAX_VELOCITY_INTEGRAL_MPS,
            )
            sent = self._setpoint + self._setpoint_acceleration / self._velocity_gain + self._velocity_integral
            return {"cmd_v": R_WORLD_FROM_SIM.T @ sent}
        try:
            thrust = float(command["cmd_thrust"])
            r_world_body = Rotation.from_quat(np.asarray(command["cmd_q"], dtype=float)).as_matrix()
        except KeyError as exc:
            raise InvalidInputError("a cmd_ctatt command needs 'cmd_thrust' (N) and 'cmd_q' ([x, y, z, w])") from exc
        q_sim = Rotation.from_matrix(R_WORLD_FROM_SIM.T @ r_world_body).as_quat()
        return {"cmd_thrust": thrust, "cmd_q": q_sim}


class QuadrotorInterface(VehicleInterface):
    """The simulated vehicle as the flight code sees it: a :class:`VehicleInterface` over a :class:`Quadrotor`.

    It passes on the vehicle's control abstraction, mass, clearance body and
    the autopilot's speed-up distance, and nothing of its true state (the
    harness hands the mission the state as its estimate).

    Parameters
    ----------
    quadrotor : Quadrotor
    """

    def __init__(self, quadrotor: Quadrotor):
        if not isinstance(quadrotor, Quadrotor):
            raise InvalidInputError(f"quadrotor must be a Quadrotor, got {type(quadrotor).__name__}")
        self._quadrotor = quadrotor

    @property
    def control_abstraction(self) -> str:
        return self._quadrotor.control_abstraction

    @property
    def mass_kg(self) -> float:
        return self._quadrotor.mass_kg

    @property
    def body(self) -> ClearanceEllipsoid:
        return self._quadrotor.body

    def speed_up_distance_m(self, speed_mps: float, from_speed_mps: float = 0.0) -> float:
        return self._quadrotor.speed_up_distance_m(speed_mps, from_speed_mps)

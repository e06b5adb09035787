"""The Tello's coarse state string fused into a usable estimate: attitude, velocity, position.

A Tello reports whole degrees, speeds in whole decimetres per second and
its height in whole centimetres (:mod:`gapflyt.links.tello_protocol`), and
no horizontal position. Read as they are, these readings step: a 0.3 m/s
scan along the X-Z diagonal reads 2 dm/s on both axes (6 % short), its
height moves in 1 cm steps (a 3 cm scan step rises 2.1 cm), and an attitude
that sits near half a degree flips by a whole degree between two frames,
which derotating a scan frame turns into 7 px of false flow at 576 px and
70 deg (more than the scan's parallax). The readings' errors are not white
noise: a steady value reads the same wrong number every time, so averaging
them does not help. Two things do:

* the reading bounds the truth: a value read as ``r`` lies in
  ``[r - q/2, r + q/2]`` (``q`` the unit), so an estimate is kept inside
  that interval and moved only as far as a new reading forces it
  (:func:`hold_within`, a set-membership estimate): a steady attitude keeps
  a steady estimate, a real rotation is followed within half a unit;
* the commanded velocity predicts the motion: a Kalman filter per axis
  (filterpy) with position and velocity as state and the vehicle's velocity
  response to the velocity sent as input: first order (its time constant)
  with the acceleration capped (the autopilot's tilt limit), so that small
  steps (a scan) and large ones (the approach) are both followed;
  on z the height is its measurement (the quantisation's variance ``q**2 /
  12`` as its noise). The speed readings are not measurements of the filter
  but only bounds: its velocity (and height) are kept inside their readings'
  intervals. Where the model is right (a steady scan) the estimate is the
  commanded speed, not the reading's whole decimetre; where it is wrong (a
  gust, a wrong stick gain) the reading's interval bounds the error by what
  the raw reading has. A Gaussian update by the speed reading would pull the
  estimate onto the whole decimetre: a slowed scan at 0.06 m/s per axis reads
  1 dm/s every time, and x, which nothing else measures, was dead-reckoned
  1.56 times too far (0.17 times at 0.03 m/s), which scales the scan's wall
  depth and gap size by as much.

x and y are the filter's dead reckoning (the Tello measures no horizontal
position); z is the height above the take-off point.

A real Tello streams the state string at about 10 Hz on port 8890 (the
loopback peer at 30 Hz); the filter runs at whatever rate it comes.
"""

from __future__ import annotations

import math

import numpy as np
from filterpy.kalman import KalmanFilter

from gapflyt._shared.validation import check_real
from gapflyt.links.messages import Z_DOWN_TO_Z_UP, StateEstimate
from gapflyt.links.tello_protocol import HEIGHT_UNIT_M, SPEED_UNIT_MPS, tello_rotation

__all__ = ["ATTITUDE_UNIT_DEG", "TelloStateFilter", "hold_within", "limited_first_order"]

#: Resolution of the Tello's pitch, roll and yaw, degrees.
ATTITUDE_UNIT_DEG = 1.0
#: Standard deviation of the accelerations the first-order model leaves out (gusts, the tilt limit), m/s^2.
UNMODELLED_ACCELERATION_MPS2 = 0.2
#: Longest step the filter predicts over; a longer silence restarts it from the readings, seconds.
MAX_PREDICTION_S = 0.5


def hold_within(estimate: float, reading: float, unit: float) -> float:
    """`estimate` moved the least so that it lies within half a `unit` of `reading` (same units)."""
    offset = reading - estimate
    half = 0.5 * unit
    return estimate + offset - max(-half, min(half, offset))


def _angle_within(estimate_deg: float, reading_deg: float) -> float:
    """:func:`hold_within` for an angle in degrees (the shortest way round), result in (-180, 180]."""
    offset = math.remainder(reading_deg - estimate_deg, 360.0)
    moved = estimate_deg + offset - max(-0.5 * ATTITUDE_UNIT_DEG, min(0.5 * ATTITUDE_UNIT_DEG, offset))
    return math.remainder(moved, 360.0)


def _axis_filter(time_constant_s: float, with_position: bool) -> KalmanFilter:
    """A position-velocity Kalman filter of one axis; measures position if `with_position`, else nothing."""
    kf = KalmanFilter(dim_x=2, dim_z=1, dim_u=1)
    kf.H = np.array([[1.0, 0.0]])  # the height; the speed reading only bounds the velocity (see the module notes)
    kf.R = np.array([[HEIGHT_UNIT_M ** 2 / 12.0]])
    kf.P = np.diag([1e-4, SPEED_UNIT_MPS ** 2 / 12.0])
    kf.measures_position = with_position
    kf.time_constant_s = time_constant_s
    return kf


def limited_first_order(velocity: float, command: float, dt: float, time_constant_s: float,
                        max_acceleration: float | None) -> tuple[float, float]:
    """(displacement, m; velocity, m/s) after `dt` s of ``v' = (u - v) / tau`` with ``|v'|`` capped, exactly.

    While the first-order rate would exceed `max_acceleration` (m/s^2; None:
    no cap) the velocity ramps at the cap; from where the rate falls below
    it, it decays exponentially onto the command.
    """
    tau = time_constant_s
    displacement, v, left = 0.0, float(velocity), float(dt)
    if max_acceleration is not None and abs(command - v) > max_acceleration * tau:
        accel = math.copysign(max_acceleration, command - v)
        ramp = min(left, (abs(command - v) - max_acceleration * tau) / max_acceleration)
        displacement += v * ramp + 0.5 * accel * ramp * ramp
        v += accel * ramp
        left -= ramp
    decay = math.exp(-left / tau)
    displacement += command * left + (v - command) * tau * (1.0 - decay)
    return displacement, command + (v - command) * decay


def _set_step(kf: KalmanFilter, dt: float) -> None:
    """The exact discretisation over `dt` of ``p' = v``, ``v' = (u - v) / tau``, with unmodelled accelerations."""
    tau = kf.time_constant_s
    decay = math.exp(-dt / tau)
    kf.F = np.array([[1.0, tau * (1.0 - decay)], [0.0, decay]])
    kf.B = np.array([[dt - tau * (1.0 - decay)], [1.0 - decay]])
    g = np.array([[0.5 * dt * dt], [dt]])
    kf.Q = g @ g.T * UNMODELLED_ACCELERATION_MPS2 ** 2


class TelloStateFilter:
    """Turn Tello state strings into :class:`StateEstimate` (see the module notes).

    Parameters
    ----------
    time_constant_s : float
        The vehicle's first-order velocity time constant, seconds (> 0).
    max_acceleration_mps2 : float or None
        Largest acceleration the vehicle flies, m/s^2 (> 0; None: no cap).
    """

    def __init__(self, time_constant_s: float = 0.3, max_acceleration_mps2: float | None = None):
        self.time_constant_s = check_real(time_constant_s, "time_constant_s", 0.0, low_open=True)
        self.max_acceleration_mps2 = check_real(max_acceleration_mps2, "max_acceleration_mps2", 0.0, low_open=True,
                                                allow_none=True)
        self._axes: list[KalmanFilter] | None = None
        self._attitude_deg: np.ndarray | None = None
        self._last_s: float | None = None

    def reset(self) -> None:
        """Forget the estimate; the next reading starts it afresh."""
        self._axes = self._attitude_deg = self._last_s = None

    def update(self, fields: dict[str, float], received_s: float, commanded_mps=(0.0, 0.0, 0.0)) -> StateEstimate:
        """Fuse one state string's fields, received at `received_s` (monotonic clock, s).

        Parameters
        ----------
        fields : dict
            The parsed state string (:func:`~gapflyt.links.tello_protocol.parse_state`).
        received_s : float
            Arrival time, seconds.
        commanded_mps : array_like, shape (3,)
            The velocity the vehicle was last told to fly, odometry frame (z up), m/s.
        """
        reading_v = Z_DOWN_TO_Z_UP @ (SPEED_UNIT_MPS * np.array([fields.get(k, 0.0) for k in ("vgx", "vgy", "vgz")]))
        reading_h = HEIGHT_UNIT_M * fields.get("h", 0.0)
        reading_att = np.array([fields.get(k, 0.0) for k in ("roll", "pitch", "yaw")], dtype=float)
        dt = None if self._last_s is None else received_s - self._last_s
        if dt is None or not 0.0 <= dt <= MAX_PREDICTION_S:
            self._start(reading_v, reading_h, reading_att)
        else:
            self._step(dt, reading_v, reading_h, reading_att, np.asarray(commanded_mps, dtype=float).reshape(3))
        self._last_s = received_s
        roll, pitch, yaw = self._attitude_deg
        position = np.array([kf.x[0, 0] for kf in self._axes])
        velocity = np.array([kf.x[1, 0] for kf in self._axes])
        return StateEstimate(received_s=received_s, position=position, velocity=velocity,
                             rotation=tello_rotation(pitch, roll, yaw), vehicle_time_s=fields.get("time", math.nan),
                             battery_pct=fields.get("bat", math.nan))

    def _start(self, reading_v: np.ndarray, reading_h: float, reading_att: np.ndarray) -> None:
        previous = None if self._axes is None else [kf.x[0, 0] for kf in self._axes]
        self._axes = [_axis_filter(self.time_constant_s, with_position=i == 2) for i in range(3)]
        for i, kf in enumerate(self._axes):
            # x and y are dead-reckoned: after a silence they go on from where they were.
            start = reading_h if i == 2 else (0.0 if previous is None else previous[i])
            kf.x = np.array([[start], [reading_v[i]]])
        self._attitude_deg = reading_att.copy()

    def _step(self, dt: float, reading_v: np.ndarray, reading_h: float, reading_att: np.ndarray,
              commanded: np.ndarray) -> None:
        for i, kf in enumerate(self._axes):
            _set_step(kf, dt)
            position, velocity = kf.x[0, 0], kf.x[1, 0]
            kf.predict(u=np.array([[commanded[i]]]))  # the covariance; the state by the capped response
            moved, velocity = limited_first_order(velocity, commanded[i], dt, self.time_constant_s,
                                                  self.max_acceleration_mps2)
            kf.x = np.array([[position + moved], [velocity]])
            if kf.measures_position:
                kf.update(np.array([[reading_h]]))
            kf.x[1, 0] = hold_within(kf.x[1, 0], reading_v[i], SPEED_UNIT_MPS)
            if i == 2:
                kf.x[0, 0] = hold_within(kf.x[0, 0], reading_h, HEIGHT_UNIT_M)
        self._attitude_deg = np.array([_angle_within(e, r) for e, r in zip(self._attitude_deg, reading_att)])

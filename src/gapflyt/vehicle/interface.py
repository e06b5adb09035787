"""The vehicle as the onboard flight code sees it: a template every vehicle adapter implements.

The mission (:mod:`gapflyt.mission`) is handed one :class:`VehicleInterface`
and reads from it only what the flight code may legitimately know of the
vehicle it flies: the control abstraction its autopilot accepts, its mass,
its clearance body and how far its autopilot needs to reach a speed. It
never sees the vehicle's true state: the state estimate (odometry) comes in
with every tick.

Adapters: the simulator's is :class:`gapflyt.sim.dynamics.QuadrotorInterface`.
Real-vehicle adapters (a DJI Tello, a MAVLink autopilot; a later issue)
implement this template and add the link itself: sending the commands,
receiving the state estimate and the camera frames, and reporting a lost
link.
"""

from __future__ import annotations

from gapflyt.vehicle.body import ClearanceEllipsoid

__all__ = ["CONTROL_ABSTRACTIONS", "VehicleInterface"]

#: Control abstractions (rotorpy's names): ``cmd_vel`` takes ``{"cmd_v": (3,)}``,
#: a world velocity in m/s (the Bebop's interface); ``cmd_ctatt`` takes
#: ``{"cmd_thrust": N, "cmd_q": (4,)}``, collective thrust and the body-to-world
#: attitude quaternion [x, y, z, w].
CONTROL_ABSTRACTIONS = ("cmd_vel", "cmd_ctatt")


class VehicleInterface:
    """Template: what the flight code knows of a vehicle. Subclass and implement every member."""

    @property
    def control_abstraction(self) -> str:
        """The command interface of the autopilot, one of :data:`CONTROL_ABSTRACTIONS`."""
        raise NotImplementedError

    @property
    def mass_kg(self) -> float:
        """Flying mass, kg (the hover thrust of thrust-and-attitude control is ``m g``)."""
        raise NotImplementedError

    @property
    def body(self) -> ClearanceEllipsoid:
        """Clearance ellipsoid enclosing the vehicle, body frame (GapFlyt Sec. III-B)."""
        raise NotImplementedError

    def speed_up_distance_m(self, speed_mps: float, from_speed_mps: float = 0.0) -> float:
        """Distance the autopilot's velocity set-point covers while it changes from `from_speed_mps` to `speed_mps`.

        Parameters
        ----------
        speed_mps, from_speed_mps : float
            Final and initial speed along one axis, m/s (negative: backwards).

        Returns
        -------
        float
            Signed distance along that axis, metres.
        """
        raise NotImplementedError

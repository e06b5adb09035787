"""What the flight code knows about the vehicle: airframe, body, state, camera mount.

``airframe``      parameters of a Parrot Bebop 2 carrying a Jetson TX2 (the only home of its numbers)
``body``          clearance ellipsoid and its section with a wall plane
``state``         the state estimate the flight code works with
``camera_mount``  intrinsics and extrinsics of the front camera, and its frames
``interface``     :class:`VehicleInterface`, the template every vehicle adapter implements

Nothing here knows the simulator: the rotorpy dynamics and the rendering
camera live in :mod:`gapflyt.sim`.
"""

from gapflyt.vehicle.airframe import (
    BEBOP2_TX2_BODY,
    BEBOP2_TX2_DIMENSIONS_M,
    BEBOP2_TX2_MASS_KG,
    BEBOP2_TX2_PARAMS,
)
from gapflyt.vehicle.body import ClearanceEllipsoid, plane_section, section_polygon
from gapflyt.vehicle.camera_mount import (
    DEFAULT_CAMERA_UPTILT_DEG,
    R_BODY_FROM_CAMERA,
    CameraFrame,
    CameraMount,
    camera_rotation,
)
from gapflyt.vehicle.interface import CONTROL_ABSTRACTIONS, VehicleInterface
from gapflyt.vehicle.state import VehicleState

__all__ = [
    "BEBOP2_TX2_BODY", "BEBOP2_TX2_DIMENSIONS_M", "BEBOP2_TX2_MASS_KG", "BEBOP2_TX2_PARAMS",
    "DEFAULT_CAMERA_UPTILT_DEG", "CameraFrame", "camera_rotation", "CameraMount", "ClearanceEllipsoid",
    "CONTROL_ABSTRACTIONS", "R_BODY_FROM_CAMERA", "VehicleInterface", "VehicleState", "plane_section",
    "section_polygon",
]

"""The simulated vehicle: dynamics, body, onboard camera.

``bebop2``        parameters of a Parrot Bebop 2 carrying a Jetson TX2
``body``          clearance ellipsoid and its section with a wall plane
``quadrotor``     rotorpy's Multirotor behind a velocity (or thrust/attitude) interface, world frame
``camera_mount``  the rigidly mounted front camera and its 30 Hz sensor
"""

from .bebop2 import BEBOP2_TX2_BODY, BEBOP2_TX2_DIMENSIONS_M, BEBOP2_TX2_MASS_KG, BEBOP2_TX2_PARAMS
from .body import ClearanceEllipsoid, plane_section, section_polygon
from .camera_mount import (
    DEFAULT_CAMERA_UPTILT_DEG, R_BODY_FROM_CAMERA, CameraFrame, CameraMount, OnboardCamera, camera_rotation,
)
from .quadrotor import CONTROL_ABSTRACTIONS, R_WORLD_FROM_SIM, Quadrotor, VehicleState

__all__ = [
    "BEBOP2_TX2_BODY", "BEBOP2_TX2_DIMENSIONS_M", "BEBOP2_TX2_MASS_KG", "BEBOP2_TX2_PARAMS",
    "CONTROL_ABSTRACTIONS", "DEFAULT_CAMERA_UPTILT_DEG", "CameraFrame", "camera_rotation", "CameraMount", "ClearanceEllipsoid", "OnboardCamera",
    "Quadrotor", "R_BODY_FROM_CAMERA", "R_WORLD_FROM_SIM", "VehicleState", "plane_section", "section_polygon",
]

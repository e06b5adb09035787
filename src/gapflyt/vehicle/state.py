"""The vehicle's state as the flight code sees it: an estimate in the world frame."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

__all__ = ["VehicleState"]


@dataclass(frozen=True, eq=False)
class VehicleState:
    """State of the vehicle in the world frame.

    Attributes
    ----------
    time_s : float
        Simulation time, seconds.
    position : ndarray, shape (3,)
        Centre of mass, metres.
    velocity : ndarray, shape (3,)
        m/s.
    rotation : ndarray, shape (3, 3)
        Body-to-world rotation (columns: body x forward, y left, z up).
    body_rates : ndarray, shape (3,)
        Angular velocity in the body frame, rad/s.
    """

    time_s: float
    position: np.ndarray
    velocity: np.ndarray
    rotation: np.ndarray
    body_rates: np.ndarray

    @property
    def forward_axis(self) -> np.ndarray:
        """Body x in the world, shape (3,)."""
        return self.rotation[:, 0]

    @property
    def tilt_deg(self) -> float:
        """Angle between body z and world z, degrees."""
        return math.degrees(math.acos(float(np.clip(self.rotation[2, 2], -1.0, 1.0))))

    def is_finite(self) -> bool:
        return bool(np.all(np.isfinite(self.position)) and np.all(np.isfinite(self.velocity))
                    and np.all(np.isfinite(self.rotation)))

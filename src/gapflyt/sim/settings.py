"""What the simulator adds to a mission: the physics rate and the simulated camera's imperfections."""

from __future__ import annotations

from dataclasses import dataclass

from gapflyt._shared.validation import check_real

__all__ = ["SimulationSettings"]


@dataclass(frozen=True)
class SimulationSettings:
    """Settings of the simulated vehicle and camera, apart from the onboard mission's own.

    Attributes
    ----------
    physics_rate_hz : float
        Integration steps of the rotorpy dynamics per second (>= 50).
    noise_sigma : float
        Camera noise, grey levels (>= 0).
    exposure_s, readout_s : float
        Motion blur (exposure time) and rolling shutter (readout time) of the
        onboard camera, seconds (>= 0); 0 turns each off (see
        :class:`gapflyt.sim.sensors.OnboardCamera`).

    Raises
    ------
    InvalidInputError
        For any field outside its range, naming the field and the range.
    """

    physics_rate_hz: float = 120.0
    noise_sigma: float = 2.0
    exposure_s: float = 0.0
    readout_s: float = 0.0

    def __post_init__(self):
        check_real(self.physics_rate_hz, "physics_rate_hz", 50.0)
        for name in ("noise_sigma", "exposure_s", "readout_s"):
            check_real(getattr(self, name), name, 0.0)

"""A PID controller on one scalar error, with output and integral limits."""

from __future__ import annotations

import math
from dataclasses import dataclass, field

from gapflyt.errors import InvalidInputError

__all__ = ["PID"]


@dataclass
class PID:
    """``u = kp e + ki ∫e dt + kd de/dt``, clipped to ``±output_limit``.

    Parameters
    ----------
    kp, ki, kd : float
        Gains (units: output per error, per error·s, per error/s).
    output_limit : float
        |u| is clipped to this (> 0).
    integral_limit : float
        |∫e dt| is clipped to this (anti wind-up, >= 0).
    integrate_below : float
        The integral only accumulates while ``|e|`` is below this (anti
        wind-up: a large initial error must not leave an integral that
        overshoots the target later).

    Attributes
    ----------
    integral : float
        The accumulated ∫e dt.
    previous_error : float or None
        Error at the last update (None after reset: the first derivative is 0).
    """

    kp: float
    ki: float = 0.0
    kd: float = 0.0
    output_limit: float = math.inf
    integral_limit: float = math.inf
    integrate_below: float = math.inf
    integral: float = field(default=0.0, init=False)
    previous_error: float | None = field(default=None, init=False)

    def __post_init__(self):
        for name in ("kp", "ki", "kd"):
            if not math.isfinite(getattr(self, name)):
                raise InvalidInputError(f"PID gain {name} must be finite, got {getattr(self, name)!r}")
        if not self.output_limit > 0 or not self.integral_limit >= 0:
            raise InvalidInputError("PID output_limit must be > 0 and integral_limit >= 0")

    def reset(self) -> None:
        self.integral = 0.0
        self.previous_error = None

    def update(self, error: float, dt: float) -> float:
        """Control output for `error` after `dt` seconds (> 0)."""
        if not (math.isfinite(dt) and dt > 0):
            raise InvalidInputError(f"dt must be a positive number of seconds, got {dt!r}")
        if not math.isfinite(error):
            raise InvalidInputError(f"error must be finite, got {error!r}")
        if abs(error) < self.integrate_below:
            self.integral = max(-self.integral_limit, min(self.integral_limit, self.integral + error * dt))
        derivative = 0.0 if self.previous_error is None else (error - self.previous_error) / dt
        self.previous_error = error
        u = self.kp * error + self.ki * self.integral + self.kd * derivative
        return max(-self.output_limit, min(self.output_limit, u))

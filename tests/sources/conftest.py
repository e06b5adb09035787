"""Fixtures of the frame-source tests: small smooth textures and recorded poses."""

from __future__ import annotations

import numpy as np
import pytest

from gapflyt.geometry.camera import rotation_about_axis
from gapflyt.sources import CameraCalibration, Frame, PoseEstimate
from gapflyt.sources.bench import synthetic_frames

WIDTH, HEIGHT = 64, 48


@pytest.fixture(scope="session")
def textures() -> list[np.ndarray]:
    """Ten 64x48 RGB frames of a smooth texture panning right."""
    return synthetic_frames(10, WIDTH, HEIGHT, seed=3)


def recorded_frames(images, dt_s=0.1, odometry_lag_s=0.01):
    """Frames at t = i * dt_s with odometry `odometry_lag_s` later and IMU attitude at the same time."""
    frames = []
    for i, img in enumerate(images):
        t = i * dt_s
        rot = rotation_about_axis((0, 0, 1), 5.0 * i)  # yawing 5 degrees per frame
        frames.append(Frame(
            index=i, time_s=t, image=img,
            odometry=PoseEstimate(time_s=t + odometry_lag_s, offset_s=odometry_lag_s, rotation=rot,
                                  position=[0.1 * i, 2.0, 1.0], velocity=[1.0, 0.5, 0.0],
                                  body_rates=[0.0, 0.0, 0.9]),
            attitude=PoseEstimate(time_s=t, offset_s=0.0, rotation=rot, body_rates=[0.0, 0.0, 0.9]),
        ))
    return frames


@pytest.fixture(scope="session")
def calibration() -> CameraCalibration:
    return CameraCalibration(WIDTH, HEIGHT, [[60.0, 0, 31.5], [0, 61.0, 23.5], [0, 0, 1]],
                             [-0.2, 0.05, 0.001, -0.001, 0.0])

"""Fixtures of the frame-source tests: small smooth textures and a distorting calibration."""

from __future__ import annotations

import numpy as np
import pytest

from gapflyt.sources import CameraCalibration
from gapflyt.sources.bench import synthetic_frames

WIDTH, HEIGHT = 64, 48


@pytest.fixture(scope="session")
def textures() -> list[np.ndarray]:
    """Ten 64x48 RGB frames of a smooth texture panning right."""
    return synthetic_frames(10, WIDTH, HEIGHT, seed=3)


@pytest.fixture(scope="session")
def calibration() -> CameraCalibration:
    return CameraCalibration(WIDTH, HEIGHT, [[60.0, 0, 31.5], [0, 61.0, 23.5], [0, 0, 1]],
                             [-0.2, 0.05, 0.001, -0.001, 0.0])

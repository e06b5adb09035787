"""The scan's speed follows the fraction of frames that arrive (issue 12: a sparse H.264 stream)."""

import numpy as np
import pytest

from gapflyt.mission.config import MissionConfig
from gapflyt.mission.scan_detection import ScanArrival

RATE_HZ = 30.0


def _fly(arrival: ScanArrival, arrived, duration_s: float, start_s: float = 0.0) -> float:
    """Feed frame slots (arrived[k] for slot k) and control ticks at 100 Hz; the last speed, m/s."""
    config = arrival.config
    arrival.start_scan(start_s)
    t0 = start_s + config.scan_settle_s
    speed = arrival.scan_speed_mps(start_s)
    slot = 0
    for tick in range(int(round(duration_s * 100))):
        now = t0 + tick / 100.0
        while slot / RATE_HZ <= now - t0 and slot < len(arrived):
            if arrived[slot]:
                arrival.frame_arrived(t0 + slot / RATE_HZ)
            slot += 1
        speed = arrival.scan_speed_mps(now)
    return speed


def test_dense_frames_keep_the_set_speed_exactly():
    config = MissionConfig()
    arrival = ScanArrival(config, RATE_HZ, 0.72)
    assert _fly(arrival, [True] * 60, 1.9) == config.scan_speed_mps
    assert arrival.fraction == 1.0


def test_bursts_slow_the_scan_by_the_fraction_that_arrived():
    config = MissionConfig()
    arrival = ScanArrival(config, RATE_HZ, 0.72)
    # 9 of every 20 frames arrive, in one burst (frames lost up to the next key frame).
    pattern = ([True] * 9 + [False] * 11) * 6
    speed = _fly(arrival, pattern, 4.0)
    assert arrival.fraction == pytest.approx(0.45, abs=0.05)
    assert speed == pytest.approx(config.scan_speed_mps * arrival.fraction)
    # The travel per frame that arrived stays the dense scan's.
    assert speed / (arrival.fraction * RATE_HZ) == pytest.approx(config.scan_speed_mps / RATE_HZ)


def test_no_frames_at_all_give_the_slowest_scan_that_fits_the_time_limit():
    config = MissionConfig()
    arrival = ScanArrival(config, RATE_HZ, 0.72)
    speed = _fly(arrival, [False] * 90, 3.0)
    slowest = config.max_scans * 0.72 / config.time_limit_s
    assert speed == pytest.approx(slowest)
    assert speed < config.scan_speed_mps


def test_the_fraction_is_carried_to_the_next_scan():
    config = MissionConfig()
    arrival = ScanArrival(config, RATE_HZ, 0.72)
    _fly(arrival, ([True] * 5 + [False] * 15) * 6, 4.0)
    carried = arrival.fraction
    assert carried < 0.5
    # While the next scan settles it records nothing and keeps the measured fraction.
    arrival.start_scan(10.0)
    assert arrival.scan_speed_mps(10.1) == pytest.approx(config.scan_speed_mps * carried)


def test_a_slowed_scan_spaces_contiguous_frames_by_odometry():
    from gapflyt.mission.scan_detection import choose_scan_frames, scan_window_frames
    from gapflyt.vehicle.camera_mount import CameraFrame, CameraMount
    from gapflyt.vehicle.state import VehicleState

    config, mount = MissionConfig(), CameraMount()
    fps = mount.frame_rate_hz
    image = np.zeros((mount.camera.height, mount.camera.width, 3), np.uint8)
    slow = 0.45 * config.scan_speed_mps  # a burst of contiguous frames while the scan flies at 45 %

    def frame(i):
        state = VehicleState(i / fps, np.array([slow * i / fps, 0.0, 1.0]), np.zeros(3), np.eye(3), np.zeros(3))
        return CameraFrame(i, i / fps, image), state

    burst = [frame(i) for i in range(3 * scan_window_frames(config, fps))]
    by_count = choose_scan_frames(burst, config, fps)
    steps = np.diff([s.position[0] for _, s in by_count])
    assert steps.max() < config.scan_step_m  # every third frame: too short a baseline at the slower speed
    chosen = choose_scan_frames(burst, config, fps, by_odometry=True)
    assert chosen is not None and len(chosen) == config.scan_frames + 1
    steps = np.diff([s.position[0] for _, s in chosen])
    assert steps.min() >= config.scan_step_m - 1e-9

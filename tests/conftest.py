"""Fixtures every test folder shares: rendered scans and the location of ../shared.

Tests ask for these by name (``def test_x(scan_frames): ...``); nothing is
imported from this file.
"""

from __future__ import annotations

from pathlib import Path

import pytest

from gapflyt.constants import IMAGE_HEIGHT_PX, IMAGE_WIDTH_PX, SCAN_STEP_M

PROJECT_ROOT = Path(__file__).resolve().parents[1]
SHARED = PROJECT_ROOT / ".." / "shared"


def _shared_path(*parts: str) -> Path:
    path = SHARED.joinpath(*parts)
    if not path.exists():
        pytest.skip(f"{path} is absent (../shared is only beside developer and CI checkouts)")
    return path


def _render_scan_frames(scene, n_frames=4, step_m=SCAN_STEP_M, width=IMAGE_WIDTH_PX, height=IMAGE_HEIGHT_PX,
                        noise_sigma=2.0, seed=0):
    from gapflyt import sim

    frames, ref_i = sim.simulate_scan(scene, n_frames=n_frames, step_m=step_m, width=width, height=height,
                                      noise_sigma=noise_sigma, seed=seed)
    return frames[ref_i], [f.image for i, f in enumerate(frames) if i != ref_i]


@pytest.fixture(scope="session")
def shared_data():
    """``shared_data(*parts)``: a path under ../shared, or skip the test with a message where it is absent."""
    return _shared_path


@pytest.fixture(scope="session")
def scan_frames():
    """``scan_frames(scene, n_frames=4, ..., seed=0)``: (reference frame, list of other images) of a rendered scan."""
    return _render_scan_frames


#: Test files that fly or talk to a peer process in real time (wall-clock rates, latencies, timeouts).
#: They are marked ``realtime`` (and ``slow``) here, by path, so that the README's test command can run
#: them on their own, after the parallel run: a real-time loop starved of CPU by the other tests fails
#: for reasons that have nothing to do with the code.
REALTIME_TEST_FILES = ("hil/test_hil_mission.py", "links/test_links_mavlink.py", "links/test_links_tello.py",
                       "cli/test_interrupts.py")


def pytest_collection_modifyitems(config, items):
    for item in items:
        path = Path(str(item.fspath)).as_posix()
        if any(path.endswith(name) for name in REALTIME_TEST_FILES):
            item.add_marker(pytest.mark.realtime)
            item.add_marker(pytest.mark.slow)

"""Shared fixtures: rendered scans and the location of ../shared."""

from __future__ import annotations

from pathlib import Path

import pytest

from gapflyt.constants import IMAGE_HEIGHT_PX, IMAGE_WIDTH_PX, SCAN_STEP_M

PROJECT_ROOT = Path(__file__).resolve().parents[1]
SHARED = PROJECT_ROOT / ".." / "shared"


def shared_path(*parts: str) -> Path:
    """Path under ../shared, or skip the test with a message when it is absent."""
    path = SHARED.joinpath(*parts)
    if not path.exists():
        pytest.skip(f"{path} is absent (../shared is only beside developer and CI checkouts)")
    return path


def render_scan_frames(scene, n_frames=4, step_m=SCAN_STEP_M, width=IMAGE_WIDTH_PX, height=IMAGE_HEIGHT_PX,
                       noise_sigma=2.0, seed=0):
    """(reference frame, list of other images) of a scan in front of `scene`."""
    from gapflyt import sim

    frames, ref_i = sim.simulate_scan(scene, n_frames=n_frames, step_m=step_m, width=width, height=height,
                                      noise_sigma=noise_sigma, seed=seed)
    return frames[ref_i], [f.image for i, f in enumerate(frames) if i != ref_i]

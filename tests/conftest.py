"""Shared fixtures: rendered scans and the location of ../shared."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

PROJECT_ROOT = Path(__file__).resolve().parents[1]
SHARED = PROJECT_ROOT / ".." / "shared"


def shared_path(*parts: str) -> Path:
    """Path under ../shared, or skip the test with a message when it is absent."""
    path = SHARED.joinpath(*parts)
    if not path.exists():
        pytest.skip(f"{path} is absent (../shared is only beside developer and CI checkouts)")
    return path


def render_scan_frames(scene, n_frames=4, step_m=0.03, width=576, height=384, noise_sigma=2.0, seed=0):
    """(reference frame, list of other images) of a scan in front of `scene`."""
    from gapflyt import sim

    camera = sim.PinholeCamera.from_hfov(width=576, height=384).scaled(width, height)
    poses = sim.scan_poses(sim.Pose.looking_forward(np.zeros(3)), n_frames=n_frames, step_m=step_m)
    frames = sim.render_scan(scene, camera, poses, effects=sim.Effects(noise_sigma=noise_sigma), seed=seed,
                             require_gap_in_view=scene.gap_polygon is not None)
    ref_i = sim.reference_index(n_frames)
    return frames[ref_i], [f.image for i, f in enumerate(frames) if i != ref_i]

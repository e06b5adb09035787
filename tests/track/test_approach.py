"""GapTracker on rendered approach sequences (gapflyt.sim)."""

import numpy as np
import pytest

sim = pytest.importorskip("gapflyt.sim")
from gapflyt.errors import InvalidInputError  # noqa: E402
from gapflyt.sim.approach import approach_poses, render_approach  # noqa: E402
from gapflyt.track.tracker import GapTracker, TrackState  # noqa: E402


def test_approach_poses_move_forward_with_sway():
    start = sim.Pose.looking_forward()
    poses = approach_poses(start, 31, 1.5, fps=30, lateral_amplitude_m=0.1, seed=1)
    assert len(poses) == 31
    forward = [p.position[1] for p in poses]  # world +y is the viewing direction
    assert forward[-1] == pytest.approx(1.5, abs=1e-9)
    assert max(abs(p.position[0]) for p in poses) <= 0.1 + 1e-9
    assert np.ptp([p.position[0] for p in poses]) > 0.05
    with pytest.raises(InvalidInputError, match="n_frames"):
        approach_poses(start, 0, 1.0)


@pytest.mark.slow
def test_tracker_follows_a_rendered_approach():
    camera = sim.PinholeCamera.from_hfov()
    scene = sim.random_scene(2)
    poses = approach_poses(sim.Pose.looking_forward(), 20, 1.0, 30, 0.05, 0.03, 0.2, seed=2)
    seq = render_approach(scene, camera, poses, seed=2)
    assert len(seq.images) == 20 and seq.safe_points.shape == (20, 2)
    tracker = GapTracker(seq.images[0], seq.gap_masks[0])
    errors = []
    for k in range(1, 20):
        step = tracker.step(seq.images[k])
        assert step.state is not TrackState.LOST
        errors.append(np.hypot(*(np.array(step.safe_point_filtered) - seq.safe_points[k])))
    assert np.median(errors) < 2.0 and max(errors) < 5.0
    m = seq.gap_masks[-1]
    assert (step.opening & m).sum() / (step.opening | m).sum() > 0.9


@pytest.mark.slow
def test_tracker_follows_a_rendered_back_off():
    # An approach played backwards: the vehicle backs away from 0.8 m to 2.6 m.
    # The foreground wall then occludes the outer part of B (the background
    # seen through the opening), which grows in area relative to F; the safe
    # point must stay on the opening, which moves with F. (Following B's own
    # motion instead puts it 10-13 px off in this scene.)
    camera = sim.PinholeCamera.from_hfov()
    scene = sim.make_scene("rectangle", 2.6, 4.5, gap_size_m=(0.6, 0.6), seed=5)
    poses = approach_poses(sim.Pose.looking_forward(), 45, 1.2, 30, 0.03, 0.02, 0.1, seed=4)[::-1]
    seq = render_approach(scene, camera, poses, seed=4)
    tracker = GapTracker(seq.images[0], seq.gap_masks[0])
    errors = []
    for k in range(1, len(poses)):
        step = tracker.step(seq.images[k])
        assert step.state is not TrackState.LOST
        errors.append(np.hypot(*(np.array(step.safe_point_filtered) - seq.safe_points[k])))
    assert np.median(errors) < 2.0 and max(errors) < 4.0, (np.median(errors), max(errors))
    m = seq.gap_masks[-1]
    assert (step.opening & m).sum() / (step.opening | m).sum() > 0.85

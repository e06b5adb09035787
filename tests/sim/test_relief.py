"""Foreground relief (the appendix's bumpy walls): depth varies smoothly, by at most the amplitude."""

import numpy as np

from gapflyt import sim


def test_relief_brings_the_wall_closer_by_at_most_its_amplitude():
    scene = sim.make_scene(z_foreground_m=2.8, z_background_m=5.6)
    camera = sim.PinholeCamera.from_hfov(width=144, height=96)
    pose = sim.Pose.looking_forward()
    flat = sim.render(scene, camera, pose)
    bumpy = sim.render(scene, camera, pose, relief=sim.Relief(amplitude_m=0.08))
    wall = ~flat.gap_mask & ~bumpy.gap_mask
    lift = flat.depth[wall] - bumpy.depth[wall]
    assert lift.min() >= -1e-4 and lift.max() <= 0.08 * 1.2  # oblique rays: depth along z, not the normal
    assert lift.std() > 0.005  # real relief, not an offset
    # The gap is cut along the normal: its image moves by the rim's parallax only.
    overlap = (flat.gap_mask & bumpy.gap_mask).sum() / flat.gap_mask.sum()
    assert overlap > 0.9


def test_relief_scan_is_reproducible():
    scene = sim.make_scene()
    camera = sim.PinholeCamera.from_hfov(width=72, height=48)
    poses = sim.scan_poses(sim.Pose.looking_forward(), n_frames=2, step_m=0.03)
    relief = sim.Relief(amplitude_m=0.05, seed=3)
    a = sim.render_scan(scene, camera, poses, seed=1, relief=relief)
    b = sim.render_scan(scene, camera, poses, seed=1, relief=relief)
    assert all(np.array_equal(x.image, y.image) for x, y in zip(a, b))

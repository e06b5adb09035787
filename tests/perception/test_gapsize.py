"""Metric gap size from the scan's known translation."""

from __future__ import annotations

import numpy as np
import pytest

from gapflyt import sim
from gapflyt.errors import InvalidInputError
from gapflyt.perception.detect import detect_gap
from gapflyt.perception.gapsize import (
    metric_gap_size,
    scan_translations,
    wall_depth_from_scan,
)
from gapflyt.vehicle.airframe import BEBOP2_TX2_BODY


def measure(scene, step_m=0.03):
    camera = sim.PinholeCamera.from_hfov()
    centre = sim.Pose.looking_forward(np.zeros(3))
    poses = sim.scan_poses(centre, n_frames=4, step_m=step_m)
    frames = sim.render_scan(scene, camera, poses, effects=sim.Effects(noise_sigma=2.0), seed=1)
    ref = sim.reference_index(4)
    det = detect_gap(frames[ref].image, [f.image for i, f in enumerate(frames) if i != ref])
    assert det.found, det.reason
    translations = scan_translations(poses[ref], [p for i, p in enumerate(poses) if i != ref])
    depth = wall_depth_from_scan(det.mean_flow_magnitude, det.opening, translations, camera)
    return depth, metric_gap_size(det.opening, depth, camera, BEBOP2_TX2_BODY)


@pytest.mark.slow
@pytest.mark.parametrize("shape, z_fg, size", [("rectangle", 2.6, (0.6, 0.45)), ("circle", 2.0, (0.6, 0.6))])
def test_estimated_gap_size_is_within_15_percent(shape, z_fg, size):
    scene = sim.make_scene(shape, z_fg, 5.5, gap_size_m=size, seed=3)
    depth, gap = measure(scene)
    assert depth == pytest.approx(z_fg, rel=0.05)
    lo_u, lo_v, hi_u, hi_v = scene.gap_polygon.bounds
    assert gap.width_m == pytest.approx(hi_u - lo_u, rel=0.15)
    assert gap.height_m == pytest.approx(hi_v - lo_v, rel=0.15)
    assert gap.fits


@pytest.mark.slow
def test_a_gap_narrower_than_the_vehicle_does_not_fit():
    scene = sim.make_scene("rectangle", 2.0, 5.0, gap_size_m=(0.30, 0.30), seed=2)
    _, gap = measure(scene)
    assert gap.width_m < BEBOP2_TX2_BODY.width_m
    assert not gap.fits and gap.slack_m < 0


def test_a_scan_without_sideways_motion_is_refused():
    camera = sim.PinholeCamera.from_hfov()
    with pytest.raises(InvalidInputError, match="sideways"):
        wall_depth_from_scan(np.ones(camera.shape), np.zeros(camera.shape, bool), np.zeros((4, 3)), camera)

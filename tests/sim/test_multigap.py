"""Walls with several gaps: per-gap ground truth, the main gap, files; a single gap is what it was."""

import numpy as np
import pytest
from shapely import affinity
from shapely.geometry import MultiPolygon

from gapflyt import sim
from gapflyt.errors import InvalidInputError
from gapflyt.sim.shapes import make_gap_shape


def _two_gap_scene():
    scene = sim.make_scene("rectangle", 2.0, 5.0, foreground_texture="brick", background_texture="grass", seed=3)
    big = affinity.translate(make_gap_shape("rectangle", 0.6, 0.5), -0.45, 0.0)
    small = affinity.translate(make_gap_shape("circle", 0.3, 0.3), 0.5, 0.1)
    scene.foreground.set_holes([small, big])
    return scene, small, big


@pytest.mark.slow
def test_each_gap_mask_is_that_gap_rendered_alone():
    scene, small, big = _two_gap_scene()
    camera, pose = sim.scan_camera(192, 128), sim.Pose.looking_forward()
    frame = sim.render(scene, camera, pose)
    assert len(frame.gap_masks) == 2
    a, b = frame.gap_masks
    assert not np.any(a & b) and np.array_equal(a | b, frame.gap_mask)
    for mask, hole in ((a, small), (b, big)):
        alone = sim.make_scene("rectangle", 2.0, 5.0, foreground_texture="brick", background_texture="grass", seed=3)
        alone.foreground.set_holes([hole])
        assert np.array_equal(mask, sim.render(alone, camera, pose).gap_mask)
    # The main gap is the largest: in the image, and on the wall.
    assert frame.main_gap_index == 1 and b.sum() > a.sum()
    assert scene.gap_polygon.equals(big)


def test_a_gap_out_of_view_has_an_empty_mask():
    scene, small, big = _two_gap_scene()
    scene.foreground.set_holes([big, affinity.translate(small, 40.0, 0.0)])
    frame = sim.render(scene, sim.scan_camera(96, 64), sim.Pose.looking_forward())
    assert frame.gap_masks[0].any() and not frame.gap_masks[1].any()


def test_single_gap_keeps_a_plain_polygon_and_its_mask():
    scene = sim.make_scene(foreground_texture="brick", background_texture="grass", seed=1)
    hole = scene.foreground.hole
    frame = sim.render(scene, sim.scan_camera(96, 64), sim.Pose.looking_forward())
    scene.foreground.set_holes([hole])
    assert scene.foreground.hole is hole and scene.foreground.holes == (hole,)
    assert len(frame.gap_masks) == 1 and frame.gap_masks[0] is frame.gap_mask
    assert "polygons" not in scene.to_dict()["foreground"]["hole"]


def test_wall_without_gap():
    scene = sim.make_scene(foreground_texture="brick", background_texture="grass", seed=1)
    scene.foreground.set_holes([])
    frame = sim.render(scene, sim.scan_camera(96, 64), sim.Pose.looking_forward())
    assert scene.gap_polygon is None and frame.gap_masks == () and not frame.gap_mask.any()
    assert frame.main_gap_index is None


def test_several_gaps_round_trip_through_a_dict():
    scene, small, big = _two_gap_scene()
    back = sim.Scene.from_dict(scene.to_dict())
    assert len(back.gap_polygons) == 2
    assert all(p.equals(q) for p, q in zip(back.gap_polygons, (small, big)))


def test_overlapping_gaps_are_refused():
    scene, small, big = _two_gap_scene()
    with pytest.raises(InvalidInputError, match="overlap"):
        scene.foreground.set_holes([big, affinity.translate(big, 0.1, 0.0)])
    with pytest.raises(InvalidInputError, match="overlap"):
        sim.Wall.facing_camera(2.0, "brick", hole=MultiPolygon([big, affinity.translate(big, 0.6, 0.0)]))


@pytest.mark.slow
def test_relief_keeps_each_gap_apart():
    # The relief moves the outlines by their parallax; every pixel of the opening still goes to one gap.
    scene, small, big = _two_gap_scene()
    camera, pose = sim.scan_camera(192, 128), sim.Pose.looking_forward()
    flat = sim.render(scene, camera, pose)
    bumpy = sim.render(scene, camera, pose, relief=sim.Relief(0.08, 0.3, seed=1))
    assert np.any(bumpy.gap_mask & ~flat.gap_mask)  # the relief did move the outlines
    a, b = bumpy.gap_masks
    assert not np.any(a & b) and np.array_equal(a | b, bumpy.gap_mask)
    for rough, exact in zip(bumpy.gap_masks, flat.gap_masks):
        assert np.count_nonzero(rough & exact) / np.count_nonzero(rough | exact) > 0.8

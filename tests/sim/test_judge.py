"""Geometric judgement: constructed passes and collisions."""

from __future__ import annotations

import numpy as np
import pytest

from gapflyt.sim.dynamics import R_WORLD_FROM_SIM
from gapflyt.sim.judge import Crossing, CrossingJudge
from gapflyt.sim.scene import Scene, Wall, make_scene
from gapflyt.vehicle.airframe import BEBOP2_TX2_BODY
from gapflyt.vehicle.body import plane_section

LEVEL = R_WORLD_FROM_SIM  # body x along world +y


def fly_straight(scene, x, z, rotation=LEVEL, step=0.01):
    judge = CrossingJudge(scene, BEBOP2_TX2_BODY)
    for y in np.arange(0.0, 3.0, step):
        status = judge.update([x, y, z], rotation)
        if status in (Crossing.PASSED, Crossing.COLLIDED, Crossing.REACHED_BACKGROUND):
            break
    return judge, status


def test_section_of_a_level_body_is_its_width_and_height():
    wall = make_scene(z_foreground_m=2.0).foreground
    centre, matrix = plane_section(BEBOP2_TX2_BODY, [0.0, 2.0, 0.0], LEVEL, wall.center, wall.rotation[:, :2])
    np.testing.assert_allclose(centre, [0.0, 0.0], atol=1e-12)
    np.testing.assert_allclose(np.sort(1.0 / np.sqrt(np.linalg.eigvalsh(matrix))), [0.060, 0.191], atol=1e-9)
    assert plane_section(BEBOP2_TX2_BODY, [0.0, 1.5, 0.0], LEVEL, wall.center, wall.rotation[:, :2]) is None


def test_straight_through_the_middle_passes_with_the_expected_clearance():
    scene = make_scene("rectangle", 2.0, 5.0, gap_size_m=(0.8, 0.6))
    judge, status = fly_straight(scene, 0.0, 0.0)
    assert status is Crossing.PASSED
    assert judge.min_clearance_m == pytest.approx(0.4 - 0.191, abs=2e-3)  # the sides are the tight ones
    assert judge.crossing_point_m == pytest.approx((0.0, 0.0), abs=1e-9)


def test_grazing_the_edge_is_a_collision():
    scene = make_scene("rectangle", 2.0, 5.0, gap_size_m=(0.8, 0.6))
    judge, status = fly_straight(scene, 0.22, 0.0)  # right side 1.1 cm beyond the gap
    assert status is Crossing.COLLIDED
    assert -0.011 - 2e-3 < judge.min_clearance_m < 0.0  # the first section that pokes out ends the run


def test_rolled_body_collides_where_the_level_one_fits():
    scene = make_scene("rectangle", 2.0, 5.0, gap_size_m=(0.6, 0.14))
    assert fly_straight(scene, 0.0, 0.0)[1] is Crossing.PASSED
    roll = np.array([[1, 0, 0], [0, np.cos(0.3), -np.sin(0.3)], [0, np.sin(0.3), np.cos(0.3)]])
    assert fly_straight(scene, 0.0, 0.0, LEVEL @ roll)[1] is Crossing.COLLIDED


@pytest.mark.slow
def test_solid_wall_and_background_wall():
    solid = make_scene()
    solid = Scene(Wall.facing_camera(2.0, "newsprint"), solid.background)
    assert fly_straight(solid, 0.0, 0.0)[1] is Crossing.COLLIDED
    near_background = make_scene("rectangle", 1.0, 1.3, gap_size_m=(1.0, 1.0))
    assert fly_straight(near_background, 0.0, 0.0)[1] is Crossing.REACHED_BACKGROUND

"""gapflyt.sim: the paper's scan in one call, and the validated knobs of flight scenes."""

import numpy as np
import pytest

from gapflyt import sim
from gapflyt.constants import IMAGE_HEIGHT_PX, IMAGE_WIDTH_PX, SCAN_STEP_M
from gapflyt.errors import InvalidInputError
from gapflyt.sim.flight import FlightSceneParams, random_flight_scene

SECTION_M = (0.191, 0.060)


def test_simulate_scan_is_the_diagonal_scan_of_the_scan_camera():
    scene = sim.make_scene(seed=3)
    frames, ref = sim.simulate_scan(scene, n_frames=2, width=144, height=96, noise_sigma=2.0, seed=7)
    camera = sim.scan_camera(144, 96)
    poses = sim.scan_poses(sim.Pose.looking_forward(), n_frames=2)
    expected = sim.render_scan(scene, camera, poses, effects=sim.Effects(noise_sigma=2.0), seed=7)
    assert ref == sim.reference_index(2) == 1 and len(frames) == 3
    for got, want in zip(frames, expected):
        assert got.camera == camera and np.array_equal(got.image, want.image)
    step = np.linalg.norm(frames[1].pose.position - frames[0].pose.position)
    assert step == pytest.approx(SCAN_STEP_M)


def test_scan_camera_defaults_to_the_default_image_size():
    camera = sim.scan_camera()
    assert (camera.width, camera.height) == (IMAGE_WIDTH_PX, IMAGE_HEIGHT_PX)
    assert camera == sim.PinholeCamera.from_hfov()


@pytest.mark.slow
def test_random_flight_scene_is_reproducible_and_honours_params():
    params = FlightSceneParams(tolerance_range_m=(0.1, 0.1), max_wind_mps=0.0)
    a = random_flight_scene(5, SECTION_M, params=params)
    b = random_flight_scene(5, SECTION_M, params=params)
    assert a.tolerance_m == 0.1 and np.array_equal(a.wind_mps, np.zeros(3))
    assert np.array_equal(np.asarray(a.scene.gap_polygon.exterior.coords), np.asarray(b.scene.gap_polygon.exterior.coords))


@pytest.mark.parametrize("field,value", [
    ("camera_pitch_deg", 90.0), ("camera_offset_m", float("nan")), ("shapes", ()), ("shapes", "rectangle"),
    ("textures", ("brick", "brick")), ("textures", ("brick", "no-such-texture")),
    ("z_foreground_range_m", (0.0, 2.0)), ("z_background_range_m", (6.0, 4.0)), ("tolerance_range_m", (-0.1, 0.2)),
    ("tight_fraction", 1.5), ("start_offset_m", -0.1), ("max_wind_mps", -1.0), ("scan_extent_m", 0.0),
    ("margin_px", -1.0),
])
def test_flight_scene_params_refuse_bad_values_by_name(field, value):
    with pytest.raises(InvalidInputError, match=f"FlightSceneParams.*{field}"):
        FlightSceneParams(**{field: value})


def test_random_flight_scene_refuses_other_params():
    with pytest.raises(InvalidInputError, match="params"):
        random_flight_scene(0, SECTION_M, params={"margin_px": 3})

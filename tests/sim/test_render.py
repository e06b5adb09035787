"""Renderer of gapflyt.sim: ground truth against pinhole geometry, speed, bad input."""

import json

import numpy as np
import pytest
from shapely.geometry import Polygon

from gapflyt.errors import InvalidInputError
from gapflyt.geometry.camera import PinholeCamera, Pose
from gapflyt.sim.io import load_scene_files, write_scene_files
from gapflyt.sim.random_scenes import random_scene
from gapflyt.sim.render import Effects, render, true_flow
from gapflyt.sim.scan import reference_index, render_scan, scan_poses
from gapflyt.sim.scene import Scene, Wall, make_scene
from gapflyt.sim.textures import load_texture

CAM = PinholeCamera.from_hfov()  # 576 x 384, 70 deg


def project_by_hand(camera, pose, points):
    """Pinhole formula written out, independent of PinholeCamera.project."""
    pc = (np.asarray(points) - pose.position) @ pose.rotation
    return np.stack([camera.fx * pc[:, 0] / pc[:, 2] + camera.cx,
                     camera.fy * pc[:, 1] / pc[:, 2] + camera.cy], axis=1)


def scene_cases():
    yield "fronto", make_scene("rectangle", seed=1), Pose.looking_forward()
    yield "rotated-gap", make_scene("rectangle", rotation_deg=20, seed=1), Pose.looking_forward((0.1, 0, -0.05))
    yield "tilted", make_scene("trapezoid", tilt_deg=(15, -10), seed=2), \
        Pose.looking_forward((0.05, 0.2, 0.1), roll_deg=3, pitch_deg=-2, yaw_deg=4)
    yield "star", make_scene("star", gap_size_m=(1.0, 0.9), z_foreground_m=2.0, seed=3), Pose.looking_forward()


def test_camera_conventions():
    pose = Pose.looking_forward()
    # Camera axes in world: x -> +x, y -> -z, z -> +y.
    np.testing.assert_allclose(pose.rotation, [[1, 0, 0], [0, 0, 1], [0, -1, 0]], atol=1e-12)
    pix, depth = CAM.project([[1.0, 5.0, 0.0], [0.0, 5.0, 1.0], [0.0, -1.0, 0.0]], pose)
    assert pix[0, 0] > CAM.cx and pix[1, 1] < CAM.cy  # right is right, up is up
    assert depth[0] == pytest.approx(5.0) and np.isnan(pix[2]).all()
    assert CAM.fx == pytest.approx(288 / np.tan(np.radians(35)))
    small = CAM.scaled(48, 32)
    assert small.hfov_deg == pytest.approx(70.0) and small.K.shape == (3, 3)
    pts = np.array([[0.3, 4.0, -0.2]])
    np.testing.assert_allclose((small.project(pts, pose)[0] + 0.5) * 12, CAM.project(pts, pose)[0] + 0.5)


@pytest.mark.parametrize("case", list(scene_cases()), ids=lambda c: c[0])
def test_gap_corners_and_area_match_pinhole_projection(case):
    _, scene, pose = case
    frame = render(scene, CAM, pose)
    corners = project_by_hand(CAM, pose, scene.gap_polygon_world)
    np.testing.assert_allclose(CAM.project(scene.gap_polygon_world, pose)[0], corners, atol=1e-9)
    # Each corner lies in (or, for a tip thinner than the 1/8 px scan lines,
    # next to) a covered pixel, and the covered pixels span the pixels of the
    # projected outline.
    cov = np.pad(frame.gap_coverage, 1)
    cols, rows = np.floor(corners + 0.5).astype(int).T + 1
    near = np.max([cov[rows + dy, cols + dx] for dy in (-1, 0, 1) for dx in (-1, 0, 1)], axis=0)
    assert np.all(near > 0)
    assert np.mean(cov[rows, cols] > 0) >= 0.5
    ys, xs = np.nonzero(cov > 0)
    covered = np.array([xs.min(), xs.max(), ys.min(), ys.max()])
    assert np.abs(covered - [cols.min(), cols.max(), rows.min(), rows.max()]).max() <= 1
    area = Polygon(corners).area
    assert frame.gap_mask.sum() == pytest.approx(area, rel=0.02)
    assert cov.sum() == pytest.approx(area, rel=0.002)
    # The mask is exactly the part of the image where depth is the background's.
    fg_depth = frame.depth[~frame.gap_mask]
    assert np.all(frame.depth[frame.gap_mask] > fg_depth.max())


def test_edge_positions_subpixel():
    scene = make_scene("rectangle", gap_size_m=(0.9, 0.7), gap_center_m=(0.0123, -0.0456), seed=0)
    frame = render(scene, CAM, Pose.looking_forward())
    corners = project_by_hand(CAM, frame.pose, scene.gap_polygon_world)
    row = int(round(corners[:, 1].mean()))
    cov_row = frame.gap_coverage[row]
    first = int(np.argmax(cov_row > 0))
    left_edge = first + 0.5 - cov_row[first]
    assert left_edge == pytest.approx(corners[:, 0].min(), abs=1e-3)
    assert cov_row.sum() == pytest.approx(np.ptp(corners[:, 0]), abs=1e-3)
    col = int(round(corners[:, 0].mean()))
    assert frame.gap_coverage[:, col].sum() == pytest.approx(np.ptp(corners[:, 1]), abs=0.1)


def test_depth_of_fronto_parallel_walls():
    scene = make_scene(z_foreground_m=2.6, z_background_m=5.7)
    frame = render(scene, CAM, Pose.looking_forward())
    assert frame.depth.dtype == np.float32 and frame.depth.shape == (384, 576)
    np.testing.assert_allclose(frame.depth[~frame.gap_mask], 2.6, rtol=1e-6)
    np.testing.assert_allclose(frame.depth[frame.gap_mask], 5.7, rtol=1e-6)
    assert frame.gap_mask.any()


@pytest.mark.parametrize("translation", [(0.05, 0.0, 0.0), (0.03, 0.0, 0.03), (0.0, 0.0, -0.02)])
def test_true_flow_of_lateral_translation_is_f_t_over_z(translation):
    scene = make_scene(z_foreground_m=2.6, z_background_m=5.7)
    pose0 = Pose.looking_forward()
    flow = true_flow(scene, CAM, pose0, pose0.translated(translation))
    mask = render(scene, CAM, pose0).gap_mask
    tx, _, tz = translation
    for sel, z in ((~mask, 2.6), (mask, 5.7)):
        # Camera moves right (+x) -> scene moves left; camera moves up (+z) -> scene moves down (+y).
        np.testing.assert_allclose(flow[..., 0][sel], -CAM.fx * tx / z, atol=1e-3)
        np.testing.assert_allclose(flow[..., 1][sel], CAM.fy * tz / z, atol=1e-3)


@pytest.mark.slow
def test_true_flow_agrees_with_backprojection_for_general_motion():
    scene = make_scene("hexagon", tilt_deg=(20, 10), background_tilt_deg=(-10, 5), seed=4)
    pose0 = Pose.looking_forward((0.0, 0.1, 0.0), roll_deg=2, yaw_deg=-3)
    pose1 = Pose.looking_forward((0.04, 0.15, 0.03), roll_deg=1, pitch_deg=2, yaw_deg=-1)
    frame = render(scene, CAM, pose0)
    flow = true_flow(scene, CAM, pose0, pose1)
    rng = np.random.default_rng(0)
    ys, xs = rng.integers(0, 384, 500), rng.integers(0, 576, 500)
    ys = np.concatenate([ys, np.nonzero(frame.gap_mask)[0][:200]])
    xs = np.concatenate([xs, np.nonzero(frame.gap_mask)[1][:200]])
    world = CAM.backproject(np.stack([xs, ys], 1), frame.depth[ys, xs].astype(np.float64), pose0)
    expected = CAM.project(world, pose1)[0] - np.stack([xs, ys], 1)
    # float32 depth limits this comparison, not the flow.
    np.testing.assert_allclose(flow[ys, xs], expected, atol=2e-3)


def test_scan_poses_and_reference():
    center = Pose.looking_forward((0.1, 0.0, 0.2))
    poses = scan_poses(center, n_frames=4, step_m=0.04)
    assert len(poses) == 5 and reference_index(4) == 2 and poses[2] == center
    steps = np.diff([p.position for p in poses], axis=0)
    np.testing.assert_allclose(steps, np.tile([0.04 / np.sqrt(2), 0, 0.04 / np.sqrt(2)], (4, 1)), atol=1e-12)
    assert all(np.array_equal(p.rotation, center.rotation) for p in poses)
    assert len(scan_poses(center, n_frames=3)) == 4 and reference_index(3) == 1


@pytest.mark.slow
def test_render_is_deterministic_given_a_seed():
    scene = random_scene(11)
    poses = scan_poses(Pose.looking_forward(), n_frames=2)
    effects = Effects(noise_sigma=3.0, blur_sigma_px=0.7, brightness_gain=1.1, brightness_offset=-5)
    a = render_scan(scene, CAM, poses, effects, seed=5)
    b = render_scan(random_scene(11), CAM, poses, effects, seed=5)
    c = render_scan(scene, CAM, poses, effects, seed=6)
    for fa, fb, fc in zip(a, b, c):
        assert fa.image.dtype == np.uint8 and fa.image.shape == (384, 576, 3)
        assert np.array_equal(fa.image, fb.image) and np.array_equal(fa.gap_mask, fb.gap_mask)
        assert not np.array_equal(fa.image, fc.image)
        assert np.array_equal(fa.gap_mask, fc.gap_mask)  # effects never touch ground truth
    assert not np.array_equal(a[0].image, a[1].image)  # noise differs per frame


@pytest.mark.slow
def test_random_scenes_keep_the_gap_in_view():
    poses = scan_poses(Pose.looking_forward())
    for seed in range(12):
        scene = random_scene(seed)
        assert scene.foreground.texture.name != scene.background.texture.name
        zf, zb = scene.foreground.center[1], scene.background.center[1]
        assert 1.5 <= zf <= 3.0 and 4.0 <= zb <= 6.0
        for pose in (poses[0], poses[-1]):
            pix = CAM.project(scene.gap_polygon_world, pose)[0]
            assert pix.min() >= 7.5 and pix[:, 0].max() <= 576 - 8.5 and pix[:, 1].max() <= 384 - 8.5


@pytest.mark.slow
def test_scene_json_round_trip_renders_identically(tmp_path):
    scene = make_scene("blob", tilt_deg=(5, 0), foreground_texture="noise", background_texture="newsprint",
                       seed=7)
    rebuilt = Scene.from_dict(json.loads(json.dumps(scene.to_dict())))
    pose = Pose.looking_forward((0.02, 0, 0.01))
    assert np.array_equal(render(scene, CAM, pose).image, render(rebuilt, CAM, pose).image)

    poses = scan_poses(Pose.looking_forward(), n_frames=2)
    frames = render_scan(scene, CAM, poses, Effects(noise_sigma=1.0), seed=3)
    write_scene_files(tmp_path, scene, CAM, frames, poses, reference_index(2), seed=3)
    names = sorted(p.name for p in tmp_path.iterdir())
    assert names == ["frame_00.png", "frame_01.png", "frame_02.png", "gt_mask.png", "scene.json"]
    loaded = load_scene_files(tmp_path)
    assert loaded.reference_index == 1 and loaded.seed == 3 and loaded.camera == CAM
    assert np.array_equal(loaded.gt_mask, frames[1].gap_mask)
    assert all(np.array_equal(a, f.image) for a, f in zip(loaded.frames, frames))
    meta = loaded.metadata
    assert meta["shape"] == "blob" and meta["z_foreground_m"] == pytest.approx(2.6)
    assert len(meta["poses"]) == 3 and meta["background_texture"]["name"] == "newsprint"


def test_tiny_camera_for_size_sweeps():
    scene = make_scene()
    big = render(scene, CAM, Pose.looking_forward())
    small = render(scene, CAM.scaled(48, 32), Pose.looking_forward())
    assert small.image.shape == (32, 48, 3)
    assert small.gap_coverage.sum() * 144 == pytest.approx(big.gap_coverage.sum(), rel=0.01)


# ----------------------------------------------------------------------------- bad input


def test_non_orthonormal_rotation():
    with pytest.raises(InvalidInputError, match="orthonormal"):
        Pose(np.zeros(3), np.diag([1.0, 1.0, 1.1]))
    with pytest.raises(InvalidInputError, match="reflection"):
        Pose(np.zeros(3), np.diag([1.0, 1.0, -1.0]))
    with pytest.raises(InvalidInputError, match="wall rotation"):
        Wall(np.zeros(3), np.ones((3, 3)), load_texture("brick"))


@pytest.mark.parametrize("kwargs", [dict(width=0, height=384, fx=400, fy=400, cx=0, cy=0),
                                    dict(width=576, height=0, fx=400, fy=400, cx=0, cy=0),
                                    dict(width=576, height=384, fx=0, fy=400, cx=0, cy=0)])
def test_camera_with_zero_size(kwargs):
    with pytest.raises(InvalidInputError, match="width|height|fx"):
        PinholeCamera(**kwargs)
    with pytest.raises(InvalidInputError, match="width"):
        CAM.scaled(0, 32)


def test_unknown_names():
    with pytest.raises(InvalidInputError, match="unknown gap shape"):
        make_scene("dodecagon")
    with pytest.raises(InvalidInputError, match="unknown texture"):
        make_scene(background_texture="marble")


def test_wall_behind_camera():
    scene = make_scene()
    with pytest.raises(InvalidInputError, match="foreground wall does not cover"):
        render(scene, CAM, Pose.looking_forward(yaw_deg=180))
    with pytest.raises(InvalidInputError, match="foreground wall does not cover"):
        render(scene, CAM, Pose.looking_forward((0, 3.0, 0)))  # walked past the wall
    with pytest.raises(InvalidInputError, match="z_background_m"):
        make_scene(z_foreground_m=3.0, z_background_m=2.0)


def test_gap_not_in_view():
    scene = make_scene(gap_center_m=(4.0, 0.0))
    frame = render(scene, CAM, Pose.looking_forward())  # a frame without the gap is fine
    assert not frame.gap_mask.any()
    with pytest.raises(InvalidInputError, match="gap not fully in view"):
        render_scan(scene, CAM, scan_poses(Pose.looking_forward()))


def test_bad_effects_and_types():
    with pytest.raises(InvalidInputError, match="noise_sigma"):
        Effects(noise_sigma=-1)
    with pytest.raises(InvalidInputError, match="scene must be a Scene"):
        render("scene", CAM, Pose.looking_forward())
    with pytest.raises(InvalidInputError, match="step_m"):
        scan_poses(Pose.looking_forward(), step_m=0)


def test_gap_partly_out_of_view_is_clipped_exactly():
    from shapely.geometry import box

    scene = make_scene("ellipse", gap_size_m=(1.2, 1.0), gap_center_m=(1.7, 0.9))
    pose = Pose.looking_forward()
    frame = render(scene, CAM, pose)
    visible = Polygon(CAM.project(scene.gap_polygon_world, pose)[0]).intersection(box(-0.5, -0.5, 575.5, 383.5))
    assert frame.gap_coverage.sum() == pytest.approx(visible.area, rel=1e-3)
    assert frame.gap_mask.sum() == pytest.approx(visible.area, rel=0.02)
    # Without a seed, noise still differs between poses (it is derived from the pose).
    effects = Effects(noise_sigma=2.0)
    a, b = render(scene, CAM, pose, effects), render(scene, CAM, pose.translated((0.01, 0, 0)), effects)
    assert np.array_equal(a.image, render(scene, CAM, pose, effects).image)
    assert not np.array_equal(a.image[:, :100] - frame.image[:, :100], b.image[:, :100] - frame.image[:, :100])

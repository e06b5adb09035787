"""Runs of missing frames: the tracker restarts from the odometry, the vehicle brakes when it could not stop in time,
and a tracked aim point that leaves the detected opening on the wall is refused."""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from gapflyt.control.visual_servo import VisualServoVelocityPID
from gapflyt.links.linked_vehicle import first_order_speed_up_distance_m
from gapflyt.mission import GapFlytMission, MissionConfig, MissionPhase
from gapflyt.mission.gap_track import PREDICTION_HORIZON_S, RESEED_AFTER_PERIODS, GapTrack
from gapflyt.track.tracker import GapTracker, TrackState
from gapflyt.vehicle.airframe import BEBOP2_TX2_BODY
from gapflyt.vehicle.camera_mount import CameraFrame, CameraMount
from gapflyt.vehicle.interface import VehicleInterface
from gapflyt.vehicle.state import VehicleState

# Level, facing +y: body x -> world +y, body y -> world -x (camera right = world +x).
_FACING_WALL = np.array([[0.0, -1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]])
# A camera looking straight ahead (no up-tilt): camera x = -body y, y = -body z, z = body x. The wall is then
# fronto-parallel to the camera and a sideways move shifts its image by fx * move / depth.
_LEVEL_CAMERA = np.array([[0.0, 0.0, 1.0], [-1.0, 0.0, 0.0], [0.0, -1.0, 0.0]])
_MARGIN_PX = 64


def _state(t: float, position) -> VehicleState:
    return VehicleState(t, np.asarray(position, dtype=float), np.zeros(3), _FACING_WALL, np.zeros(3))


def _wall_texture(mount: CameraMount, seed: int = 4) -> np.ndarray:
    """A textured wall image larger than the frame by `_MARGIN_PX` on every side (gray, uint8)."""
    h, w = mount.camera.height + 2 * _MARGIN_PX, mount.camera.width + 2 * _MARGIN_PX
    noise = np.random.default_rng(seed).random((h, w)).astype(np.float32)
    blurred = cv2.GaussianBlur(noise, (0, 0), 2.0)
    return cv2.normalize(blurred, None, 0, 255, cv2.NORM_MINMAX).astype(np.uint8)


def _view(texture: np.ndarray, mount: CameraMount, shift_px: int) -> np.ndarray:
    """The frame (RGB) of the wall seen after the camera moved right so that the wall shifts `shift_px` left."""
    h, w = mount.camera.height, mount.camera.width
    gray = texture[_MARGIN_PX:_MARGIN_PX + h, _MARGIN_PX + shift_px:_MARGIN_PX + shift_px + w]
    return cv2.cvtColor(np.ascontiguousarray(gray), cv2.COLOR_GRAY2RGB)


def _opening(mount: CameraMount) -> np.ndarray:
    h, w = mount.camera.height, mount.camera.width
    mask = np.zeros((h, w), bool)
    mask[h // 2 - 60:h // 2 + 60, w // 2 - 80:w // 2 + 80] = True
    return mask


def _track(mount: CameraMount, start: VehicleState, depth_m: float, tracker=None, room_m=None) -> GapTrack:
    pose = mount.pose_of(start)
    return GapTrack(tracker, mount, wall_point=pose.position + depth_m * pose.rotation[:, 2],
                    wall_normal=np.array([0.0, 1.0, 0.0]), reference_rotation=pose.rotation,
                    best_point_px=(mount.camera.cx, mount.camera.cy), lost_frames=6, room_m=room_m)


def _tracked_wall(depth_m: float = 2.0):
    mount = CameraMount(rotation_body_camera=_LEVEL_CAMERA)
    texture = _wall_texture(mount)
    start = _state(0.0, [0.0, 0.0, 1.0])
    first = CameraFrame(0, 0.0, _view(texture, mount, 0))
    tracker = GapTracker(first.image, _opening(mount), fps=mount.frame_rate_hz)
    track = _track(mount, start, depth_m, tracker=tracker)
    track.catch_up([(first, start)], reference_index=0)
    return mount, texture, track


def _opening_centre(track: GapTrack) -> np.ndarray:
    ys, xs = np.nonzero(track.tracker.last_step.opening)
    return np.array([xs.mean(), ys.mean()])


def test_after_a_run_of_missing_frames_the_tracker_restarts_where_the_odometry_puts_the_gap():
    depth_m, shift_px = 2.0, 24
    mount, texture, track = _tracked_wall(depth_m)
    before = _opening_centre(track)
    move_m = shift_px * depth_m / mount.camera.fx  # the camera moved right: the wall shifts left in the image
    gap_s = 15 / mount.frame_rate_hz  # half a second of frames lost, as up to a raw H.264 stream's next key frame
    assert gap_s * mount.frame_rate_hz > RESEED_AFTER_PERIODS
    moved = _state(gap_s, [move_m, 0.0, 1.0])
    target, _ = track.target(CameraFrame(15, gap_s, _view(texture, mount, shift_px)), moved)
    assert track.reseeded and track.reseeds == 1
    np.testing.assert_allclose(_opening_centre(track), before - [shift_px, 0.0], atol=1.0)
    assert target is not None
    assert target.safe_point_px[0] == pytest.approx(mount.camera.cx - shift_px, abs=1.0)
    # The next frame, one period later and a little further right, is tracked from the restarted tracker.
    t1 = gap_s + 1.0 / mount.frame_rate_hz
    target, _ = track.target(CameraFrame(16, t1, _view(texture, mount, shift_px + 2)),
                             _state(t1, [move_m + 2 * depth_m / mount.camera.fx, 0.0, 1.0]))
    assert not track.reseeded and track.tracker.last_step.state is not TrackState.LOST
    assert target is not None and target.safe_point_px[0] == pytest.approx(mount.camera.cx - shift_px - 2, abs=2.0)


def test_a_skipped_frame_is_tracked_across_not_restarted():
    mount, texture, track = _tracked_wall()
    t = 2.0 / mount.frame_rate_hz  # one frame skipped
    track.target(CameraFrame(2, t, _view(texture, mount, 2)), _state(t, [2 * 2.0 / mount.camera.fx, 0.0, 1.0]))
    assert not track.reseeded and track.reseeds == 0


def test_an_aim_point_that_leaves_the_detected_opening_on_the_wall_is_refused():
    depth_m = 2.0
    mount, _, track = _tracked_wall(depth_m)
    track.room_m = (0.10, 0.05)
    start = _state(0.0, [0.0, 0.0, 1.0])
    centre = np.array([mount.camera.cx, mount.camera.cy])
    track.note_safe_point(centre, start)  # the first tracked aim point anchors the room
    position = mount.pose_of(start).position
    px_per_m = mount.camera.fx / depth_m
    assert track.explains(centre + [0.08 * px_per_m, 0.0], position)
    assert not track.explains(centre + [0.12 * px_per_m, 0.0], position)
    assert track.explains(centre + [0.0, 0.04 * px_per_m], position)
    assert not track.explains(centre + [0.0, 0.07 * px_per_m], position)
    # A sliver of an opening still allows the tracker's pixel noise.
    track.room_m = (0.0, 0.0)
    assert track.explains(centre + [2.0, 0.0], position)
    assert not track.explains(centre + [0.12 * px_per_m, 0.0], position)


class _Vehicle(VehicleInterface):
    control_abstraction = property(lambda self: "cmd_vel")
    mass_kg = property(lambda self: 0.68)
    body = property(lambda self: BEBOP2_TX2_BODY)

    def speed_up_distance_m(self, speed_mps, from_speed_mps=0.0):
        return first_order_speed_up_distance_m(0.3, speed_mps, from_speed_mps)  # a velocity loop of 0.3 s


def _approaching(distance_m: float, frame_age_s: float):
    """A mission in APPROACH, `distance_m` from the wall, whose last frame gave a safe point `frame_age_s` ago."""
    mount = CameraMount()
    config = MissionConfig(forward_speed_mps=2.5)
    mission = GapFlytMission(config, _Vehicle(), mount, VisualServoVelocityPID())
    seen = _state(0.0, [0.0, 0.0, 1.0])
    track = _track(mount, seen, distance_m)
    track.note_safe_point((mount.camera.cx, mount.camera.cy), seen)
    mission.track, mission.estimate = track, seen
    mission.phase = MissionPhase.APPROACH
    now = _state(frame_age_s, [0.0, 0.0, 1.0])
    mission.update(now)
    mission.on_frame(None, now)
    return mission, float(mission.command["cmd_v"][1])


def test_missing_frames_far_from_the_wall_fly_on_at_the_forward_speed():
    # 4 m out: even if no frame came for the rest of the prediction the vehicle could stop 0.6 m short.
    mission, forward = _approaching(4.0, 0.1)
    assert mission.phase is MissionPhase.APPROACH
    assert forward == pytest.approx(2.5)


def test_missing_frames_close_to_the_wall_brake_instead_of_flying_on():
    # 1.8 m out: 0.4 s more at 2.5 m/s and the 0.74 m to stop would end within the commit distance.
    mission, forward = _approaching(1.8, 0.1)
    assert mission.phase is MissionPhase.APPROACH and mission.status is None
    assert forward == pytest.approx(0.0)


def test_no_frame_for_longer_than_the_prediction_holds_brakes_even_far_out():
    mission, forward = _approaching(6.0, PREDICTION_HORIZON_S + 0.05)
    assert mission.phase is MissionPhase.APPROACH
    assert forward == pytest.approx(0.0)


def test_a_scan_window_stretched_by_missing_frames_drops_its_oldest_frames():
    from gapflyt.mission.scan_detection import MAX_SCAN_SPAN_WINDOWS, trim_scan_window

    config = MissionConfig()
    limit_m = MAX_SCAN_SPAN_WINDOWS * config.scan_frames * config.scan_step_m
    mount = CameraMount()
    image = np.zeros((mount.camera.height, mount.camera.width, 3), np.uint8)
    step_m = config.scan_step_m / 3  # one frame period of the scan
    # Five frames, then a second lost (25 frames), then five more.
    travel = [k * step_m for k in range(5)] + [k * step_m for k in range(30, 35)]
    frames = [(CameraFrame(i, t, image), _state(t, [t, 0.0, 1.0])) for i, t in enumerate(travel)]
    trim_scan_window(frames, config)
    spans = [f[1].position[0] for f in frames]
    assert spans[-1] - spans[0] <= limit_m and len(frames) < 10
    assert frames[-1][0].index == 9  # the newest frames are kept
    kept = list(frames)
    trim_scan_window(frames, config)  # a window within the limit is left alone
    assert frames == kept


def test_a_scan_that_gets_too_few_frames_gives_up_after_its_longest_travel():
    mission = GapFlytMission(MissionConfig(max_scans=2, hover_s=0.0), _Vehicle(), CameraMount(),
                             VisualServoVelocityPID())
    mission.update(_state(0.0, [0.0, 0.0, 1.0]))
    assert mission.phase is MissionPhase.SCAN and mission.scans == 1
    far = mission.max_scan_travel_m * 1.01
    mission.update(_state(3.0, [far, 0.0, 1.0]))
    assert mission.phase is MissionPhase.SCAN and mission.scans == 2  # the second scan, back along the diagonal
    mission.update(_state(6.0, [far * 2.0, 0.0, 1.0]))
    assert mission.phase is MissionPhase.HOLD  # no scan left: hover, then end ABORTED_NO_GAP
    mission.update(_state(6.0 + mission.config.hold_s, [far * 2.0, 0.0, 1.0]))
    assert mission.status.name == "ABORTED_NO_GAP"


def test_scan_frames_are_taken_by_count_when_all_came_and_by_odometry_when_some_went_missing():
    from gapflyt.mission.scan_detection import choose_scan_frames, scan_spacing, scan_window_frames

    config, mount = MissionConfig(), CameraMount()
    fps = mount.frame_rate_hz
    image = np.zeros((mount.camera.height, mount.camera.width, 3), np.uint8)
    speed = config.scan_speed_mps

    def scan(indices):
        return [(CameraFrame(i, i / fps, image), _state(i / fps, [speed * i / fps, 0.0, 1.0])) for i in indices]

    every = scan(range(scan_window_frames(config, fps)))
    assert choose_scan_frames(every[:-1], config, fps) is None  # the window is not full yet
    chosen = choose_scan_frames(every, config, fps)
    assert [f.index for f, _ in chosen] == list(range(0, len(every), scan_spacing(config, fps)))
    # Frames 3-9 lost: the frames taken are the first scan_step_m on from the last taken.
    gapped = scan([0, 1, 2, 10, 11, 12, 13, 14, 15, 16, 17, 18, 19])
    chosen = choose_scan_frames(gapped, config, fps)
    assert chosen is not None and len(chosen) == config.scan_frames + 1
    positions = [s.position[0] for _, s in chosen]
    assert all(b - a >= config.scan_step_m - 1e-9 for a, b in zip(positions, positions[1:]))
    assert [f.index for f, _ in chosen][:2] == [0, 10]
    assert choose_scan_frames(gapped[:5], config, fps) is None  # not enough spread yet


def test_a_scan_too_short_for_its_frames_is_refused_with_a_clear_error():
    from gapflyt.errors import InvalidInputError
    from gapflyt.mission.scan_detection import analyse_scan

    config, mount = MissionConfig(), CameraMount()
    fps = mount.frame_rate_hz
    image = np.zeros((mount.camera.height, mount.camera.width, 3), np.uint8)
    # Five frames a frame period apart: fewer than the window, and not scan_step_m apart either.
    frames = [(CameraFrame(i, i / fps, image), _state(i / fps, [0.001 * i, 0.0, 1.0])) for i in range(5)]
    with pytest.raises(InvalidInputError, match=r"the 5 scan frames hold no \d+ frames"):
        analyse_scan(frames, config, mount, BEBOP2_TX2_BODY)


@pytest.mark.parametrize("uncertain", [False, True])
def test_an_aim_point_tracked_with_an_uncertain_attitude_is_not_taken_as_a_measurement(uncertain):
    """A frame paired by arrival while the vehicle rotates: its image moves, its attitude says it did not.

    Its aim point moves with the unremoved rotation; with the attitude
    known to better than the tracker's noise it is taken (the median of the
    measured wall points follows it), with an uncertain one the servo keeps
    aiming at the wall point measured before.
    """
    mount, texture, track = _tracked_wall()
    still = _state(1.0 / mount.frame_rate_hz, [0.0, 0.0, 1.0])
    first, _ = track.target(CameraFrame(1, still.time_s, _view(texture, mount, 0)), still)
    assert first.safe_point_px[0] == pytest.approx(mount.camera.cx, abs=1.0)
    angle = 2.0 * track.attitude_tolerance_rad if uncertain else 0.0
    for k, shift_px in enumerate((6, 12, 18), start=2):
        t = k / mount.frame_rate_hz
        target, _ = track.target(CameraFrame(k, t, _view(texture, mount, shift_px)), _state(t, [0.0, 0.0, 1.0]),
                                 attitude_uncertainty_rad=angle)
    assert target is not None
    expected = mount.camera.cx if uncertain else mount.camera.cx - 9.0  # the median of 0, 6, 12, 18 px
    assert target.safe_point_px[0] == pytest.approx(expected, abs=2.0)


def _view_shifted(texture: np.ndarray, mount: CameraMount, right_px: int, down_px: int) -> np.ndarray:
    """The wall's frame (RGB) with its image moved `right_px` right and `down_px` down (a camera turned up-left)."""
    h, w = mount.camera.height, mount.camera.width
    top, left = _MARGIN_PX - down_px, _MARGIN_PX - right_px
    gray = texture[top:top + h, left:left + w]
    return cv2.cvtColor(np.ascontiguousarray(gray), cv2.COLOR_GRAY2RGB)


def test_a_held_height_keeps_the_aim_point_vertical_and_follows_it_sideways():
    """After :meth:`GapTrack.hold_height` the image's vertical motion no longer moves the aim; its lateral one does."""
    mount, texture, track = _tracked_wall()
    for k in (1, 2):
        t = k / mount.frame_rate_hz
        track.target(CameraFrame(k, t, _view_shifted(texture, mount, 0, 0)), _state(t, [0.0, 0.0, 1.0]))
    track.hold_height()
    assert track.held_height_m == pytest.approx(mount.pose_of(_state(0.0, [0.0, 0.0, 1.0])).position[2], abs=0.01)
    for k, shift_px in enumerate(range(3, 19, 3), start=3):
        t = k / mount.frame_rate_hz
        target, _ = track.target(CameraFrame(k, t, _view_shifted(texture, mount, shift_px, shift_px)),
                                 _state(t, [0.0, 0.0, 1.0]))
    assert target is not None
    assert target.safe_point_px[1] == pytest.approx(mount.camera.cy, abs=1.0)  # held
    assert target.safe_point_px[0] > mount.camera.cx + 6.0  # followed: the median of the shifted points

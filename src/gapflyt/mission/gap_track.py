"""The detected gap, tracked into each new frame and turned into a servo target (GapFlyt Sec. III-C)."""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass

import cv2
import numpy as np

from gapflyt.control.controller_template import ServoTarget
from gapflyt.errors import InvalidInputError
from gapflyt.geometry.camera import Pose
from gapflyt.geometry.derotation import derotate
from gapflyt.track.tracker import GapTracker, TrackState, TrackStep
from gapflyt.vehicle.camera_mount import CameraFrame, CameraMount
from gapflyt.vehicle.state import VehicleState

__all__ = ["PREDICTION_HORIZON_S", "RESEED_AFTER_PERIODS", "TrackOverlay", "GapTrack"]

#: Longest a servo target is predicted by odometry alone while no frame comes, seconds. A raw H.264 stream that
#: cannot ask for a key frame (a Tello's) loses every frame from a lost datagram to the next key frame (0.5 s on the
#: loopback Tello); beyond that the odometry's drift is left unchecked and the mission stops instead.
PREDICTION_HORIZON_S = 0.5
#: Frame periods between two frames beyond which the tracker starts again from the odometry's prediction instead of
#: tracking across (:meth:`GapTrack._reseed`): KLT starts each corner where the last frame's motion extrapolates it,
#: which holds for a skipped frame but not across the stop-and-go of a run of missing ones.
RESEED_AFTER_PERIODS = 2.5
#: Measured aim points whose median (on the wall) the servo aims at: an odd number, so a lone outlier drops out.
AIM_MEDIAN_FRAMES = 5
#: Standard deviations of the tracker's pixel noise that a tracked aim point may stray on the wall whatever the room.
NOISE_SIGMAS = 3.0


def _map_points(homography: np.ndarray, points) -> np.ndarray:
    """Pixels (K, 2) mapped by `homography` (3, 3)."""
    return cv2.perspectiveTransform(np.asarray(points, np.float64).reshape(-1, 1, 2), homography).reshape(-1, 2)


@dataclass(frozen=True, eq=False)
class TrackOverlay:
    """What the tracker saw in one frame, in the stabilised camera (for the video).

    Attributes
    ----------
    safe_point_px, body_point_px : (float, float)
        Safe point and the body centre's projection, stabilised pixels.
    opening : ndarray of bool, shape (H, W)
        The tracked opening, stabilised camera.
    homography : ndarray, shape (3, 3)
        Raw frame to stabilised camera.
    """

    safe_point_px: tuple[float, float]
    body_point_px: tuple[float, float]
    opening: np.ndarray
    homography: np.ndarray

    def in_raw_frame(self) -> tuple[tuple[float, float], tuple[float, float], np.ndarray | None]:
        """(safe point, body point, outline (K, 2) or None) mapped back to the raw frame's pixels."""
        inv = np.linalg.inv(self.homography)
        safe, body = (tuple(p) for p in _map_points(inv, [self.safe_point_px, self.body_point_px]))
        cs, _ = cv2.findContours(self.opening.astype(np.uint8), cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_SIMPLE)
        contour = _map_points(inv, max(cs, key=cv2.contourArea).reshape(-1, 2)) if cs else None
        return safe, body, contour


class GapTrack:
    """What the mission knows about the gap once it is detected, and its tracking into new frames.

    Every frame is derotated to the reference frame's attitude with the
    odometry (:func:`gapflyt.geometry.derotation.derotate`), so the tracker
    sees the translation-only motion its FOE model assumes even while the
    vehicle pitches to accelerate.

    Parameters
    ----------
    tracker : GapTracker
        Initialised on the reference frame.
    mount : CameraMount
    wall_point : ndarray, shape (3,)
        A point of the wall on the reference optical axis, world metres (odometry).
    wall_normal : ndarray, shape (3,)
        Unit wall normal towards the wall, world: the level heading
        (fronto-parallel wall, as in the paper).
    reference_rotation : ndarray, shape (3, 3)
        Camera-to-world rotation of the reference frame.
    best_point_px : array_like, shape (2,)
        The safest point in the reference frame, pixels.
    lost_frames : int
        Frames without a fresh safe point that make the track lost.
    room_m : (float, float) or None
        Half the detected opening's width and height, metres
        (:class:`~gapflyt.perception.gapsize.GapSize`). A tracked aim point
        further than that, on the wall, from where the track first put it is
        refused: the wall does not move, so the tracker or the odometry has
        gone wrong by as much as the opening is wide, and following it would
        fly at the wall. None: no such test.

    Attributes
    ----------
    stale_frames : int
        Consecutive frames without a fresh safe point.
    refused : int
        Frames whose aim point was refused for leaving the detected opening.
    """

    def __init__(self, tracker: GapTracker, mount: CameraMount, wall_point: np.ndarray, wall_normal: np.ndarray,
                 reference_rotation: np.ndarray, best_point_px, lost_frames: int,
                 room_m: tuple[float, float] | None = None):
        self.tracker = tracker
        self.mount = mount
        self.wall_point = wall_point
        self.wall_normal = wall_normal
        self.reference_rotation = reference_rotation
        self.best_point_px = np.asarray(best_point_px, dtype=float)
        self.lost_frames = int(lost_frames)
        self.correction_px = np.zeros(2)
        self.stale_frames = 0
        self.room_m = None if room_m is None else (float(room_m[0]), float(room_m[1]))
        self.refused = 0
        # Wall points (world, metres) of the last measured aim points.
        self._measured: deque = deque(maxlen=AIM_MEDIAN_FRAMES)
        # The aim point's wall point when it was first tracked (world, metres): where the detection put the gap.
        self._anchor: np.ndarray | None = None
        self._last_safe: tuple[np.ndarray, float] | None = None
        #: True when the last frame started the tracker again (:meth:`_reseed`) instead of tracking into it.
        self.reseeded = False
        #: How often the tracker was started again after a run of missing frames.
        self.reseeds = 0
        # (capture time, s; camera position (3,), m) of the last frame the tracker was stepped to.
        self._last_frame: tuple[float, np.ndarray] | None = None
        #: Height (world z, m) the aim point is held at (:meth:`hold_height`); None: the measured one.
        self.held_height_m: float | None = None

    @property
    def lost(self) -> bool:
        """True once `lost_frames` frames in a row gave no fresh safe point."""
        return self.stale_frames >= self.lost_frames

    def stabilised(self, image: np.ndarray, camera_pose: Pose) -> tuple[np.ndarray, np.ndarray]:
        """The gray frame derotated to the reference attitude, and the homography used."""
        gray = cv2.cvtColor(image, cv2.COLOR_RGB2GRAY)
        return derotate(gray, self.mount.camera, camera_pose.rotation, self.reference_rotation)

    def catch_up(self, frames: list[tuple[CameraFrame, VehicleState]], reference_index: int) -> None:
        """Track the frames (with their odometry) taken after the reference frame."""
        for frame, estimate in frames:
            position = self.mount.pose_of(estimate).position
            if frame.index == reference_index:
                self._last_frame = (frame.time_s, position)
            elif frame.index > reference_index:
                self._step(frame, self.stabilised(frame.image, self.mount.pose_of(estimate))[0], position)

    def _step(self, frame: CameraFrame, stable: np.ndarray, camera_position: np.ndarray) -> TrackStep:
        """Step the tracker to `frame` (stabilised gray `stable`, camera at `camera_position`).

        The tracker's Kalman filter is given the true time since the last
        frame: frames that did not arrive (a raw H.264 stream loses every
        frame up to the next key frame) make it longer than a frame period,
        and a filter that is not told gates the longer motion out as a jump
        and holds the old pixel, which the servo then chases with the vehicle.
        After more than :data:`RESEED_AFTER_PERIODS` frame periods without a
        frame the tracker is not asked to bridge the motion at all: it starts
        again on this frame from the opening predicted by the odometry
        (:meth:`_reseed`).
        """
        previous = self._last_frame
        self._last_frame = (frame.time_s, camera_position)
        self.reseeded = False
        dt = None if previous is None else frame.time_s - previous[0]
        if dt is not None and dt * self.tracker.fps > RESEED_AFTER_PERIODS and self._reseed(stable, previous[1],
                                                                                            camera_position):
            return self.tracker.last_step
        return self.tracker.step(stable, dt if dt is not None and dt > 0 else None)

    def _reseed(self, stable: np.ndarray, last_position: np.ndarray, camera_position: np.ndarray) -> bool:
        """Start the tracker again on `stable` from the last opening moved by the odometry; False if it cannot.

        The wall is a plane and the stabilised camera only translates, so the
        odometry's translation since the last tracked frame maps that frame's
        opening and aim point into this one by the wall's homography. The
        corners are detected anew here, where the image is; the next frame
        is tracked from this one as usual.
        """
        last = self.tracker.last_step
        h, w = self.tracker.shape
        homography = self._wall_homography(last_position, camera_position, (w, h))
        opening = cv2.warpPerspective(last.opening.astype(np.uint8), homography, (w, h),
                                      flags=cv2.INTER_NEAREST) > 0
        matrix = last.background_matrix if last.safe_point_source == "background" else last.foreground_matrix
        aim = matrix @ np.array([*self.best_point_px, 1.0])
        try:
            tracker = GapTracker(stable, opening, self.tracker.params, fps=self.tracker.fps)
        except InvalidInputError:  # the opening has left the image, or too little texture around it
            return False
        self.tracker = tracker
        self.best_point_px = _map_points(homography, aim)[0]
        self.correction_px = np.zeros(2)
        self.reseeded = True
        self.reseeds += 1
        return True

    def _wall_homography(self, from_position: np.ndarray, to_position: np.ndarray, size: tuple[int, int]) -> np.ndarray:
        """The wall plane's homography (3, 3) from the stabilised camera at `from_position` to that at `to_position`."""
        w, h = size
        corners = np.array([[0.0, 0.0], [w - 1.0, 0.0], [w - 1.0, h - 1.0], [0.0, h - 1.0]])
        on_wall = np.stack([self._on_wall(c, from_position) for c in corners])
        seen, _ = self.mount.camera.project(on_wall, Pose(to_position, self.reference_rotation))
        return cv2.getPerspectiveTransform(corners.astype(np.float32), np.asarray(seen, np.float32))

    def camera_distance(self, estimate: VehicleState) -> float:
        """Distance from the camera to the wall along its normal, metres."""
        return float((self.wall_point - self.mount.pose_of(estimate).position) @ self.wall_normal)

    @property
    def attitude_tolerance_rad(self) -> float:
        """Attitude error whose derotation moves the aim point by :data:`NOISE_SIGMAS` of the tracker's pixel noise, rad."""
        return NOISE_SIGMAS * self.tracker.filter.measurement_std_px / self.mount.camera.fx

    def target(self, frame: CameraFrame, estimate: VehicleState,
               attitude_uncertainty_rad: float = 0.0) -> tuple[ServoTarget | None, TrackOverlay | None]:
        """Track the gap into `frame`: the servo target and overlay, or (None, None) when the safe point is not fresh.

        When the attitude paired with `frame` may be off by more than
        :attr:`attitude_tolerance_rad` (`attitude_uncertainty_rad`, radians:
        a frame paired by arrival while the vehicle rotates fast), its
        derotation may put the aim point anywhere within that angle: the
        tracker is stepped, but its aim point is neither a measurement of
        the gap (the servo keeps aiming at the median of the measured ones,
        the wall does not move) nor evidence against it.
        """
        cam_pose = self.mount.pose_of(estimate)
        stable, homography = self.stabilised(frame.image, cam_pose)
        step = self._step(frame, stable, cam_pose.position)
        safe, stale = self._aim_px(step)
        measured = attitude_uncertainty_rad <= self.attitude_tolerance_rad
        refused = measured and safe is not None and not self.explains(safe, cam_pose.position)
        self.refused += int(refused)
        self.stale_frames = self.stale_frames + 1 if safe is None or stale or refused else 0
        if safe is None or refused or self.lost:
            return None, None
        if measured and not (stale or self.reseeded):
            self._measured.append(self._on_wall(safe, cam_pose.position))
        # The wall does not move: aim at the median of the last few measured wall points, not at the last one
        # alone (a frame paired with the wrong attitude, or a re-seeded set, throws a single safe point off).
        aim = np.median(np.stack(self._measured), axis=0) if self._measured else self._on_wall(safe, cam_pose.position)
        target = self._servo_target(self._held(aim), estimate)
        if target is None:
            return None, None
        overlay = TrackOverlay(target.safe_point_px, target.body_point_px, step.opening, homography)
        self.note_safe_point(target.safe_point_px, estimate)
        return target, overlay

    def _aim_px(self, step: TrackStep) -> tuple[np.ndarray | None, bool]:
        """The aim point this step tracked (stabilised px; None: none) and whether it is stale (held, not measured)."""
        if step.state is TrackState.LOST or step.safe_point_filtered is None:
            return None, True
        # NO_MOTION holds the safe point for a good reason (nothing moved);
        # only frames whose motion could not be fitted count towards "lost".
        stale = step.safe_point_stale and step.state is not TrackState.NO_MOTION
        # The tracker's safe point is the median of the opening's visible part;
        # aim instead at the safest point, mapped by the same label set's
        # similarity, and keep the tracker's filtering of that set's motion.
        matrix = step.background_matrix if step.safe_point_source == "background" else step.foreground_matrix
        best = matrix @ np.array([*self.best_point_px, 1.0])
        if step.safe_point_raw is not None:
            self.correction_px = best - np.asarray(step.safe_point_raw)
        return np.asarray(step.safe_point_filtered) + self.correction_px, stale

    def explains(self, safe_px, camera_position: np.ndarray) -> bool:
        """True when the aim point tracked at `safe_px` (stabilised pixels) lies within the detected opening on the wall.

        That is the ellipse of semi-axes :attr:`room_m` around the first
        tracked aim point, in the wall plane (the stabilised camera's right
        and down axes), no smaller than what the tracker's pixel noise
        (:data:`NOISE_SIGMAS` of its filter's measurement std) spans on the
        wall from here.
        """
        if self.room_m is None or self._anchor is None:
            return True
        offset = self._on_wall(safe_px, camera_position) - self._anchor
        right, down = self.reference_rotation[:, 0], self.reference_rotation[:, 1]
        depth_m = float((self.wall_point - camera_position) @ self.wall_normal)
        noise_m = NOISE_SIGMAS * self.tracker.filter.measurement_std_px * depth_m / self.mount.camera.fx
        sx, sy = (max(s, noise_m, 1e-6) for s in self.room_m)
        return float((offset @ right / sx) ** 2 + (offset @ down / sy) ** 2) <= 1.0

    def note_safe_point(self, safe_px, estimate: VehicleState) -> None:
        """Remember the safe point tracked at `safe_px` (stabilised pixels) with `estimate`, for :meth:`predicted_target`."""
        on_wall = self._on_wall(safe_px, self.mount.pose_of(estimate).position)
        self._last_safe = (on_wall, estimate.time_s)
        if self._anchor is None:
            self._anchor = on_wall

    def _on_wall(self, pixel, camera_position: np.ndarray) -> np.ndarray:
        """The wall point (3,) seen at `pixel` of the stabilised camera at `camera_position`, world metres."""
        pose = Pose(camera_position, self.reference_rotation)
        ray = self.mount.camera.backproject(np.asarray(pixel, dtype=float), 1.0, pose)[0] - camera_position
        reach = float((self.wall_point - camera_position) @ self.wall_normal) / float(ray @ self.wall_normal)
        return camera_position + reach * ray

    def hold_height(self) -> None:
        """Hold the aim point at the height of the median measured wall point from now on (nothing measured: no hold).

        The wall is vertical (its normal is the level heading), so a wall
        point keeps to the wall at any height; only the tracked lateral
        position is followed on. For frames paired by arrival, whose attitude
        is known only roughly while the vehicle pitches: the pitch-overs of the
        back-off and the approach turn that into a vertical error of the aim
        (10-30 cm on the loopback Tello), while the height above ground is
        measured to the centimetre. The state machine holds the height from
        the end of the aligned hover on where frames are so paired
        (:attr:`~gapflyt.mission.GapFlytMission.frame_time_uncertainty_s`).
        """
        if self._measured and self.held_height_m is None:
            self.held_height_m = float(np.median(np.stack(self._measured), axis=0)[2])

    def _held(self, aim_on_wall: np.ndarray) -> np.ndarray:
        """`aim_on_wall` (3,) at the held height, if one is held."""
        if self.held_height_m is None:
            return aim_on_wall
        return np.array([aim_on_wall[0], aim_on_wall[1], self.held_height_m])

    def prediction_age_s(self, estimate: VehicleState) -> float:
        """Seconds since the last safe point was tracked (infinite before the first)."""
        return float("inf") if self._last_safe is None else estimate.time_s - self._last_safe[1]

    def predicted_target(self, estimate: VehicleState) -> ServoTarget | None:
        """The servo target by odometry alone, for a frame that did not come: the last safe point's wall point seen now.

        The wall does not move, so the safe point's image position follows
        from the odometry's motion since it was last tracked. None when no
        safe point was tracked yet, the last is older than
        :data:`PREDICTION_HORIZON_S`, or the track is lost.
        """
        if self.lost or self.prediction_age_s(estimate) > PREDICTION_HORIZON_S:
            return None
        return self._servo_target(self._held(self._last_safe[0]), estimate)

    def _servo_target(self, aim_on_wall: np.ndarray, estimate: VehicleState) -> ServoTarget | None:
        """The servo target that aims at the wall point `aim_on_wall` (3,), world metres, seen from `estimate`.

        Its body point is the wall point straight ahead of the centre of
        mass; both are seen by the stabilised camera. None when either falls
        behind the camera or the camera is at or beyond the wall.
        """
        camera = self.mount.camera
        cam_pose = self.mount.pose_of(estimate)
        along = float((self.wall_point - estimate.position) @ self.wall_normal)
        points, _ = camera.project(np.stack([aim_on_wall, estimate.position + along * self.wall_normal]),
                                   Pose(cam_pose.position, self.reference_rotation))
        cam_depth = float((self.wall_point - cam_pose.position) @ self.wall_normal)
        if not np.all(np.isfinite(points)) or cam_depth <= 0:
            return None
        return ServoTarget(tuple(map(float, points[0])), tuple(map(float, points[1])), cam_depth, camera.fx)

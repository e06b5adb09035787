"""The detected gap, tracked into each new frame and turned into a servo target (GapFlyt Sec. III-C)."""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from gapflyt.control.controller_template import ServoTarget
from gapflyt.geometry.camera import Pose
from gapflyt.geometry.derotation import derotate
from gapflyt.track.tracker import GapTracker, TrackState
from gapflyt.vehicle.camera_mount import CameraFrame, CameraMount
from gapflyt.vehicle.state import VehicleState

__all__ = ["PREDICTION_HORIZON_S", "TrackOverlay", "GapTrack"]

#: Longest a servo target is predicted by odometry alone while no frame comes, seconds. A raw H.264 stream that
#: cannot ask for a key frame (a Tello's) loses every frame from a lost datagram to the next key frame (0.5 s on the
#: loopback Tello); beyond that the odometry's drift is left unchecked and the mission stops instead.
PREDICTION_HORIZON_S = 0.5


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

        def to_raw(points):
            return cv2.perspectiveTransform(np.asarray(points, np.float64).reshape(-1, 1, 2), inv).reshape(-1, 2)

        safe, body = (tuple(p) for p in to_raw([self.safe_point_px, self.body_point_px]))
        cs, _ = cv2.findContours(self.opening.astype(np.uint8), cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_SIMPLE)
        contour = to_raw(max(cs, key=cv2.contourArea).reshape(-1, 2)) if cs else None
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

    Attributes
    ----------
    stale_frames : int
        Consecutive frames without a fresh safe point.
    """

    def __init__(self, tracker: GapTracker, mount: CameraMount, wall_point: np.ndarray, wall_normal: np.ndarray,
                 reference_rotation: np.ndarray, best_point_px, lost_frames: int):
        self.tracker = tracker
        self.mount = mount
        self.wall_point = wall_point
        self.wall_normal = wall_normal
        self.reference_rotation = reference_rotation
        self.best_point_px = np.asarray(best_point_px, dtype=float)
        self.lost_frames = int(lost_frames)
        self.correction_px = np.zeros(2)
        self.stale_frames = 0
        self._last_safe: tuple[np.ndarray, float] | None = None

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
            if frame.index > reference_index:
                self.tracker.step(self.stabilised(frame.image, self.mount.pose_of(estimate))[0])

    def camera_distance(self, estimate: VehicleState) -> float:
        """Distance from the camera to the wall along its normal, metres."""
        return float((self.wall_point - self.mount.pose_of(estimate).position) @ self.wall_normal)

    def target(self, frame: CameraFrame, estimate: VehicleState) -> tuple[ServoTarget | None, TrackOverlay | None]:
        """Track the gap into `frame`: the servo target and overlay, or (None, None) when the safe point is not fresh."""
        camera = self.mount.camera
        cam_pose = self.mount.pose_of(estimate)
        stable, homography = self.stabilised(frame.image, cam_pose)
        step = self.tracker.step(stable)
        if step.state is TrackState.LOST or step.safe_point_filtered is None:
            self.stale_frames += 1
            return None, None
        # NO_MOTION holds the safe point for a good reason (nothing moved);
        # only frames whose motion could not be fitted count towards "lost".
        stale = step.safe_point_stale and step.state is not TrackState.NO_MOTION
        self.stale_frames = self.stale_frames + 1 if stale else 0
        if self.lost:
            return None, None
        # The tracker's safe point is the median of the opening's visible part;
        # aim instead at the safest point, mapped by the same label set's
        # similarity, and keep the tracker's filtering of that set's motion.
        matrix = step.background_matrix if step.safe_point_source == "background" else step.foreground_matrix
        best = matrix @ np.array([*self.best_point_px, 1.0])
        if step.safe_point_raw is not None:
            self.correction_px = best - np.asarray(step.safe_point_raw)
        safe = np.asarray(step.safe_point_filtered) + self.correction_px
        # The wall point straight ahead of the centre of mass, seen by the stabilised camera.
        along = float((self.wall_point - estimate.position) @ self.wall_normal)
        ahead = estimate.position + along * self.wall_normal
        body_px, _ = camera.project(ahead, Pose(cam_pose.position, self.reference_rotation))
        cam_depth = float((self.wall_point - cam_pose.position) @ self.wall_normal)
        if not np.all(np.isfinite(body_px)) or cam_depth <= 0:
            return None, None
        overlay = TrackOverlay(tuple(safe), tuple(body_px[0]), step.opening, homography)
        target = ServoTarget(tuple(map(float, safe)), tuple(map(float, body_px[0])), cam_depth, camera.fx)
        self.note_safe_point(safe, estimate)
        return target, overlay

    def note_safe_point(self, safe_px, estimate: VehicleState) -> None:
        """Remember the safe point tracked at `safe_px` (stabilised pixels) with `estimate`, for :meth:`predicted_target`."""
        self._last_safe = (self._on_wall(safe_px, self.mount.pose_of(estimate).position), estimate.time_s)

    def _on_wall(self, pixel, camera_position: np.ndarray) -> np.ndarray:
        """The wall point (3,) seen at `pixel` of the stabilised camera at `camera_position`, world metres."""
        pose = Pose(camera_position, self.reference_rotation)
        ray = self.mount.camera.backproject(np.asarray(pixel, dtype=float), 1.0, pose)[0] - camera_position
        reach = float((self.wall_point - camera_position) @ self.wall_normal) / float(ray @ self.wall_normal)
        return camera_position + reach * ray

    def predicted_target(self, estimate: VehicleState) -> ServoTarget | None:
        """The servo target by odometry alone, for a frame that did not come: the last safe point's wall point seen now.

        The wall does not move, so the safe point's image position follows
        from the odometry's motion since it was last tracked. None when no
        safe point was tracked yet, the last is older than
        :data:`PREDICTION_HORIZON_S`, or the track is lost.
        """
        if self._last_safe is None or self.lost or estimate.time_s - self._last_safe[1] > PREDICTION_HORIZON_S:
            return None
        camera = self.mount.camera
        cam_pose = self.mount.pose_of(estimate)
        stabilised = Pose(cam_pose.position, self.reference_rotation)
        along = float((self.wall_point - estimate.position) @ self.wall_normal)
        points, _ = camera.project(np.stack([self._last_safe[0], estimate.position + along * self.wall_normal]),
                                   stabilised)
        cam_depth = float((self.wall_point - cam_pose.position) @ self.wall_normal)
        if not np.all(np.isfinite(points)) or cam_depth <= 0:
            return None
        return ServoTarget(tuple(map(float, points[0])), tuple(map(float, points[1])), cam_depth, camera.fx)

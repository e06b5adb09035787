"""Logging a run to an offline rerun recording (``.rrd``), to look at it the way robotics people look at data.

``--rerun FILE.rrd`` on ``gapflyt detect``, ``track``, ``fly`` and ``replay``
writes through :class:`RerunLog`; open the file with the rerun viewer
(``rerun FILE.rrd``). Nothing is served or sent: the recording goes to a
file, written under a temporary name and renamed when the run ends, so a
failed run leaves no half-written ``.rrd``. rerun is an optional extra:
``pip install 'gapflyt[rerun]'``.

Entities (``time`` is the timeline in seconds, ``frame`` the frame number)
--------------------------------------------------------------------------
``camera/image``                  the frames (RGB)
``camera/xi``                     Ξ, the gradient magnitude of the inverse stacked flow (detect; track: the
                                  reference's; fly and replay: each accepted detection, at its reference frame)
``camera/image/opening``          the opening O as a segmentation mask (detect, fly, replay; track: the reference's)
``camera/image/contour``          its contour C, or the tracked opening's outline (track, fly, replay)
``camera/image/foreground``       F corners, ``camera/image/background`` B corners (track; fly and replay
                                  from the mission's tracker, mapped to the frame's pixels)
``camera/image/foe``              the focus of expansion of F (where finite)
``camera/image/safe_point``       the safe point; ``camera/image/body_point`` the body centre's projection
``command/v{x,y,z}``              the commanded velocity, m/s, as time series (fly, replay; ``cmd_vel``);
                                  ``command/thrust`` N and ``command/{roll,pitch,yaw}`` degrees (``cmd_ctatt``)
``mission/phase``                 the mission's phase at each change (fly, replay)
``world/trajectory``              the vehicle's 3D path; ``world/vehicle`` its position over time (fly, replay;
                                  detect: a recording's odometry at the scan's frames)
``world/foreground_wall``, ``world/background_wall``, ``world/gap``   the walls and the gap in 3D (fly, replay
                                  of a simulated flight)
"""

from __future__ import annotations

import os
from pathlib import Path

import cv2
import numpy as np
from scipy.spatial.transform import Rotation

from gapflyt.errors import InvalidInputError
from gapflyt.geometry.derotation import derotation_homography

__all__ = ["RERUN_EXTRA_HINT", "ENTITIES", "require_rerun", "outline", "stabilised_to_frame", "RerunLog", "MissionFrameLog"]

#: How to get rerun, for the error message.
RERUN_EXTRA_HINT = "pip install 'gapflyt[rerun]' (rerun-sdk >= 0.20)"

#: Entity paths, one home for the writers and the tests.
ENTITIES = {
    "image": "camera/image", "xi": "camera/xi", "opening": "camera/image/opening",
    "contour": "camera/image/contour", "foreground": "camera/image/foreground",
    "background": "camera/image/background", "foe": "camera/image/foe", "safe_point": "camera/image/safe_point",
    "body_point": "camera/image/body_point", "command": "command", "phase": "mission/phase",
    "trajectory": "world/trajectory", "vehicle": "world/vehicle", "foreground_wall": "world/foreground_wall",
    "background_wall": "world/background_wall", "gap": "world/gap",
}

#: Half-size of the wall patch drawn around the gap, metres (the walls are infinite planes).
WALL_HALF_SIZE_M = (2.0, 1.5)

#: JPEG quality of the logged frames (the recording is for looking at, not for measuring).
JPEG_QUALITY = 85

_CONTOUR_RGB = (250, 220, 0)
_SAFE_RGB = (40, 220, 40)
_BODY_RGB = (230, 40, 40)
_FOREGROUND_RGB = (0, 160, 255)
_BACKGROUND_RGB = (255, 120, 0)
_FOE_RGB = (255, 0, 255)


def require_rerun():
    """The ``rerun`` module; :class:`InvalidInputError` naming the extra when it is not installed."""
    try:
        import rerun
    except ImportError as exc:
        raise InvalidInputError(f"--rerun needs the rerun SDK: {RERUN_EXTRA_HINT}") from exc
    return rerun


def outline(mask) -> np.ndarray | None:
    """The outer contour (K, 2), pixels, of the largest region of a bool mask; None for an empty one."""
    if mask is None:
        return None
    contours, _ = cv2.findContours(np.asarray(mask, np.uint8), cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_SIMPLE)
    return max(contours, key=cv2.contourArea).reshape(-1, 2).astype(float) if contours else None


def _foe(step) -> tuple[float, float] | None:
    """The FOE of a tracking step's foreground fit, pixels (None without a fit; maybe infinite)."""
    fit = step.fit_foreground
    return None if fit is None else (fit.foe_x, fit.foe_y)


def _points(points) -> np.ndarray | None:
    if points is None:
        return None
    arr = np.asarray(points, dtype=float).reshape(-1, 2)
    arr = arr[np.all(np.isfinite(arr), axis=1)]
    return arr if len(arr) else None


class RerunLog:
    """An offline rerun recording; use it as a context manager.

    Parameters
    ----------
    path : str or Path
        The ``.rrd`` file to write.
    application : str
        rerun's application id (the viewer groups recordings by it).

    Raises
    ------
    InvalidInputError
        Without rerun (naming the extra), or for a path that does not end in ``.rrd``.
    """

    def __init__(self, path, application: str = "gapflyt"):
        self.path = Path(path)
        if self.path.suffix.lower() != ".rrd":
            raise InvalidInputError(f"a rerun recording must end in .rrd, got {self.path.name!r}")
        self.rr = require_rerun()
        self.application = str(application)
        self._staging = self.path.parent / f".{self.path.name}.partial-{os.getpid()}"
        self._rec = None
        self._phase: str | None = None

    def __enter__(self) -> "RerunLog":
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self._rec = self.rr.RecordingStream(self.application, recording_id=self.path.stem)
        self._rec.save(str(self._staging))
        return self

    def __exit__(self, exc_type, exc, tb) -> None:
        try:
            self._rec.flush()
            self._rec.disconnect()
        finally:
            self._rec = None
            if exc_type is None:
                os.replace(self._staging, self.path)
            elif self._staging.exists():
                self._staging.unlink()

    # -- time -------------------------------------------------------------------------------
    def at(self, time_s: float | None, frame: int | None = None) -> None:
        """Set the time of what is logged next: seconds on ``time`` and the frame number on ``frame``."""
        if time_s is not None:
            self._rec.set_time("time", duration=float(time_s))
        if frame is not None:
            self._rec.set_time("frame", sequence=int(frame))

    def _log(self, key: str, archetype, static: bool = False) -> None:
        self._rec.log(ENTITIES[key], archetype, static=static)

    def _points2d(self, key: str, points, colour, radius: float = 3.0) -> None:
        pts = _points(points)
        if pts is not None:
            self._log(key, self.rr.Points2D(pts, colors=[colour], radii=radius))

    # -- images -----------------------------------------------------------------------------
    def image(self, image: np.ndarray) -> None:
        """A frame (RGB or gray uint8), JPEG-compressed (:data:`JPEG_QUALITY`): a minute of frames stays small."""
        self._log("image", self.rr.Image(np.ascontiguousarray(image)).compress(jpeg_quality=JPEG_QUALITY))

    def detection(self, xi: np.ndarray | None, opening: np.ndarray | None, contour) -> None:
        """TS²P's result on the reference frame: Ξ, the opening O and its contour C."""
        if xi is not None:
            self._log("xi", self.rr.DepthImage(np.asarray(xi, dtype=np.float32)))
        if opening is not None:
            self._log("opening", self.rr.SegmentationImage(np.asarray(opening, dtype=np.uint8)))
        self.contour(contour)

    def contour(self, contour) -> None:
        pts = _points(contour)
        if pts is not None and len(pts) >= 3:
            closed = np.vstack([pts, pts[:1]])
            self._log("contour", self.rr.LineStrips2D([closed], colors=[_CONTOUR_RGB], radii=1.5))

    def track(self, foreground, background, foe, safe_point) -> None:
        """One tracking step: F and B corners, the FOE (skipped when at infinity) and the safe point, px."""
        self._points2d("foreground", foreground, _FOREGROUND_RGB, 2.0)
        self._points2d("background", background, _BACKGROUND_RGB, 2.0)
        self._points2d("foe", None if foe is None else [foe], _FOE_RGB, 5.0)
        self._points2d("safe_point", None if safe_point is None else [safe_point], _SAFE_RGB, 6.0)

    def scan_detection(self, reference: np.ndarray, scan_images, detection, times_s=None) -> None:
        """A detection run: the reference frame with Ξ, O and C (frame 0), then each scan frame (1, 2, ...)."""
        times = list(times_s) if times_s is not None else [None] * (1 + len(scan_images))
        self.at(times[0], 0)
        self.image(reference)
        self.detection(detection.xi, detection.opening if detection.found else None,
                       detection.contour if detection.found else None)
        for k, image in enumerate(scan_images, start=1):
            self.at(times[k], k)
            self.image(image)

    def tracking_step(self, time_s: float | None, frame: int, image: np.ndarray, step, xi=None) -> None:
        """One :class:`~gapflyt.track.step.TrackStep` on its frame: the image, F/B corners, FOE, safe point, O's outline.

        On the reference step (``frame_index`` 0) the opening O it starts from is logged too, with the
        detection's Ξ (`xi`, float (H, W)) where given.
        """
        self.at(time_s, frame)
        self.image(image)
        self.track(step.corners_foreground, step.corners_background, _foe(step), step.safe_point_filtered)
        if step.frame_index == 0:
            self.detection(xi, step.opening, None)
        self.contour(outline(step.opening))

    # -- mission ----------------------------------------------------------------------------
    def mission_frame(self, output, record) -> None:
        """A delivered frame's :class:`~gapflyt.sim.flightlog.FrameOutput` and frame record (image, overlays)."""
        if record is not None:
            self.image(record.image)
            self.contour(record.contour_px)
        self._points2d("safe_point", None if output.safe_point_px is None else [output.safe_point_px], _SAFE_RGB, 6.0)
        self._points2d("body_point", None if output.body_point_px is None else [output.body_point_px], _BODY_RGB, 5.0)
        self.phase(output.phase)

    def phase(self, phase: str) -> None:
        """The mission's phase (logged when it changes)."""
        if phase != self._phase:
            self._log("phase", self.rr.TextLog(str(phase)))
            self._phase = phase

    def commands(self, commands) -> None:
        """``(time_s, command_values)`` pairs as time series.

        ``cmd_vel``: ``command/v{x,y,z}``, m/s. ``cmd_ctatt``: ``command/thrust``, N, and the commanded
        attitude as ``command/{roll,pitch,yaw}``, degrees (ZYX Euler angles of the body-to-world quaternion).
        """
        base = ENTITIES["command"]
        for time_s, values in commands:
            if values[0] is None and values[3] is None:
                continue
            self.at(time_s)
            if values[0] is not None:
                for axis, value in zip("xyz", values[:3]):
                    self._rec.log(f"{base}/v{axis}", self.rr.Scalars(float(value)))
            if values[3] is not None:
                self._rec.log(f"{base}/thrust", self.rr.Scalars(float(values[3])))
                yaw, pitch, roll = Rotation.from_quat(values[4:8]).as_euler("ZYX", degrees=True)
                for name, angle in (("roll", roll), ("pitch", pitch), ("yaw", yaw)):
                    self._rec.log(f"{base}/{name}", self.rr.Scalars(float(angle)))

    # -- 3D ---------------------------------------------------------------------------------
    def trajectory(self, times_s, positions) -> None:
        """The 3D path (static) and the vehicle's position on the ``time`` timeline."""
        pos = np.asarray(positions, dtype=float).reshape(-1, 3)
        self._log("trajectory", self.rr.LineStrips3D([pos], colors=[(0, 200, 255)], radii=0.01), static=True)
        for t, p in zip(np.asarray(times_s, dtype=float), pos):
            self.at(float(t))
            self._log("vehicle", self.rr.Points3D([p], colors=[(255, 255, 255)], radii=0.05))

    def recorded_trajectory(self, frames) -> None:
        """The path of a recording's odometry at its frames (:class:`~gapflyt.sources.frame.Frame` s), when it has one.

        Frames without a recorded position (no odometry, an IMU only) are left out; nothing is
        logged when none has one or when they carry no times.
        """
        pairs = [(f.time_s, f.odometry.position) for f in frames
                 if f.odometry is not None and f.odometry.position is not None and f.time_s is not None]
        if pairs:
            self.trajectory([t for t, _ in pairs], [p for _, p in pairs])

    def scene(self, scene) -> None:
        """The foreground wall (a patch around the gap), the background wall and the gap outline, static."""
        hu, hv = WALL_HALF_SIZE_M
        square = [[-hu, -hv], [hu, -hv], [hu, hv], [-hu, hv]]
        # Translucent, so that the gap's outline and the path behind the wall stay visible.
        for key, wall, colour in (("foreground_wall", scene.foreground, (150, 150, 150, 110)),
                                  ("background_wall", scene.background, (90, 90, 120, 160))):
            corners = wall.to_world(square)
            self._log(key, self.rr.Mesh3D(vertex_positions=corners, triangle_indices=[[0, 1, 2], [0, 2, 3]],
                                          vertex_colors=[colour] * 4), static=True)
        gap = scene.gap_polygon_world
        if gap is not None:
            closed = np.vstack([gap, gap[:1]])
            self._log("gap", self.rr.LineStrips3D([closed], colors=[_CONTOUR_RGB], radii=0.015), static=True)


class MissionFrameLog:
    """Logs a flying (or replayed) mission after each delivered frame: ``on_frame`` of the harness and the replay.

    Per frame: the image, the tracked opening's outline, the safe point and
    the body point, the phase (:meth:`RerunLog.mission_frame`); the F and B
    corners and the FOE of the tracker's step on that frame, mapped from the
    stabilised camera the tracker works in back to the frame's pixels by the
    inverse derotation; and, for each detection accepted, its Ξ, opening O and
    contour at its reference frame.

    Parameters
    ----------
    log : RerunLog
        Open.
    """

    def __init__(self, log: RerunLog):
        self.log = log
        self._record = self._step = None
        self._detections = 0
        self._frame_times: dict[int, float] = {}

    def __call__(self, mission, output, frame, estimate) -> None:
        log = self.log
        log.at(output.time_s, output.frame_index)
        if frame is not None:
            self._frame_times[int(frame.index)] = float(output.time_s)
        record = mission.frames[-1] if mission.frames else None
        if record is self._record:
            record = None  # no new record for this frame
        else:
            self._record = record
        if record is None and frame is not None:
            log.image(frame.image)
        log.mission_frame(output, record)
        self._tracking(mission, estimate)
        for detection in mission.detections[self._detections:]:
            log.at(self._frame_times.get(int(detection.frame_index), output.time_s), int(detection.frame_index))
            log.detection(detection.xi, detection.opening, outline(detection.opening))
        self._detections = len(mission.detections)

    def _tracking(self, mission, estimate) -> None:
        """The tracker's newest step, if this frame made one: F/B corners and FOE in the frame's pixels."""
        track = mission.track
        step = None if track is None else track.tracker.last_step
        if step is None or step is self._step:
            return
        self._step = step
        foe = _foe(step)
        self.log.track(*(None if pts is None else stabilised_to_frame(mission, estimate, pts)
                         for pts in (_points(step.corners_foreground), _points(step.corners_background),
                                     None if foe is None else _points([foe]))), None)


def stabilised_to_frame(mission, estimate, points) -> np.ndarray:
    """Pixels (N, 2) of the tracker's stabilised camera mapped to the raw frame delivered with `estimate`.

    The mission's tracker sees every frame derotated to the reference
    attitude (:meth:`gapflyt.mission.gap_track.GapTrack.stabilised`); the
    inverse of that derotation homography brings its points back.
    """
    track = mission.track
    to_stable = derotation_homography(mission.mount.camera, mission.mount.pose_of(estimate).rotation,
                                      track.reference_rotation)
    pts = np.asarray(points, dtype=np.float64).reshape(-1, 1, 2)
    return cv2.perspectiveTransform(pts, np.linalg.inv(to_stable)).reshape(-1, 2)

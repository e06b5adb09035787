"""The perception thread of the real-time loop: camera frames to the mission as they arrive, off the control thread.

On the vehicle, TS²P on a finished scan takes a few hundred milliseconds
(more on a loaded computer) while the link wants set-points at 20 Hz or
more and the failsafes must keep watching. So frames go to the mission in
a thread of their own (:class:`FrameFeeder`): it wakes on each new frame
(never polls a frame late), pairs it with the estimate of its capture
(:class:`~gapflyt.runtime.frames.EstimateHistory`) and calls
``mission.on_frame`` under the mission's lock. The control thread takes
the lock only without waiting: while the mission is busy with a frame, it
keeps the command flowing, and hovers while a scan is analysed (the
simulated mission's clock stands still then: its vehicle does not drift
along the scan either).

A frame that arrives while the mission is busy is not queued: the newest
frame is the one wanted next (the tracker bridges the gap); the number
skipped is counted (:class:`~gapflyt.runtime.timing.LoopTiming`). When no
frame comes for ``MISSING_FRAME_PERIODS`` frame periods while the mission
servos (video lost or dropped as damaged), the mission is told so once a
period (``on_frame(None, estimate)``, as the simulated mission is when a
frame cannot be taken): it servos on the gap's target predicted by the
odometry from the last tracked one (the wall does not move) for up to
:data:`~gapflyt.mission.gap_track.PREDICTION_HORIZON_S`, and stops beyond,
instead of flying on with the last frame's correction.

A frame without a capture stamp (a Tello's raw H.264) is paired by its
arrival less the video delay, which is known only to about a frame period
(encoding and decoding times vary). While the vehicle rotates fast (the
pitch-over of a back-off or an approach: 50-100 deg/s) that uncertainty is
degrees of attitude, which the derotation turns into a wall point decimetres
off. So each frame is handed to the mission with how far its attitude may be
off (the largest rotation of the estimates within the uncertainty of its
capture time, :attr:`~gapflyt.mission.GapFlytMission.frame_attitude_uncertainty_rad`).
"""

from __future__ import annotations

import threading
import time
from collections.abc import Callable

import numpy as np

from gapflyt.links.linked_vehicle import LinkedVehicle
from gapflyt.mission.state_machine import GapFlytMission
from gapflyt.mission.status import SERVO_PHASES
from gapflyt.runtime.frames import EstimateHistory, MissionFrame
from gapflyt.runtime.timing import LoopTiming
from gapflyt.vehicle.camera_mount import CameraFrame

__all__ = ["FrameFeeder"]

#: Frame periods without a frame after which the servoing mission is told that none came (until then the
#: last command holds: 50 ms at 30 Hz; the half period is the arrival jitter a frame is waited for).
MISSING_FRAME_PERIODS = 1.5
#: Longest wait for the estimate of a frame's capture to arrive (it may trail the frame a little), seconds.
ESTIMATE_WAIT_S = 0.06
#: Step of that wait, seconds.
ESTIMATE_POLL_S = 0.002
#: Uncertainty of the capture time of a frame without a stamp (paired by arrival less the video delay), frame periods.
UNSTAMPED_TIME_UNCERTAINTY_PERIODS = 1.0


def rotation_angle_rad(r0: np.ndarray, r1: np.ndarray) -> float:
    """Angle of the rotation between the rotation matrices `r0` and `r1` (3, 3), radians."""
    cos = (float(np.trace(r0.T @ r1)) - 1.0) / 2.0
    return float(np.arccos(min(1.0, max(-1.0, cos))))


def attitude_uncertainty_rad(history: EstimateHistory, time_s: float, uncertainty_s: float) -> float:
    """How far the attitude at `time_s` may be off when that time is known to ±`uncertainty_s`, radians.

    The larger rotation between the estimate at `time_s` and those at
    ``time_s ± uncertainty_s`` (the history's ends where it ends); 0 when
    the time is exact.
    """
    if uncertainty_s <= 0.0:
        return 0.0
    paired = history.at(time_s)
    if paired is None:
        return 0.0
    return max(rotation_angle_rad(paired.rotation, history.at(time_s + d).rotation)
               for d in (-uncertainty_s, uncertainty_s))


class FrameFeeder:
    """Feed camera frames to `mission` in a thread (see the module notes).

    Parameters
    ----------
    vehicle : LinkedVehicle
    mission : GapFlytMission
    frame : MissionFrame
        Odometry to mission frame and clock.
    history : EstimateHistory
        Estimates in the mission frame (filled by the control thread; thread-safe).
    video_delay_s : float
        Capture-to-arrival time of frames without a capture stamp, seconds.
    timing : LoopTiming
    after_frame : callable
        ``after_frame()``, called under the mission lock after each frame the
        mission used (sends its new command at once).
    """

    def __init__(self, vehicle: LinkedVehicle, mission: GapFlytMission, frame: MissionFrame, history: EstimateHistory,
                 video_delay_s: float, timing: LoopTiming, after_frame: Callable[[], None]):
        self.frame_period_s = 1.0 / mission.mount.frame_rate_hz
        self.vehicle, self.mission, self.frame, self.history = vehicle, mission, frame, history
        self.video_delay_s = float(video_delay_s)
        self.timing = timing
        self.after_frame = after_frame
        #: Held while the mission runs (frames here, ticks in the control thread).
        self.lock = threading.Lock()
        self.frames_received = self.frames_used = 0
        #: When the mission began its current frame (monotonic clock), seconds.
        self.busy_since_s = float("inf")
        self.error: BaseException | None = None
        self._last_index = -1
        self._last_estimate_s = -float("inf")
        self._pull_lock = threading.Lock()
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name="mission-frames", daemon=True)

    def start(self) -> "FrameFeeder":
        self._thread.start()
        return self

    def stop(self) -> None:
        self._stop.set()
        if self._thread.is_alive() and self._thread is not threading.current_thread():
            self._thread.join(timeout=5.0)

    def pull_estimates(self) -> None:
        """Move the estimates the link has received since the last call into the history (either thread)."""
        with self._pull_lock:
            for estimate in self.vehicle.reception.estimates_since(self._last_estimate_s):
                self.history.add(self.frame.state(estimate))
                self._last_estimate_s = estimate.received_s

    def _capture_time(self, frame: CameraFrame) -> tuple[float, float]:
        """Mission time of `frame`'s capture and its uncertainty, seconds: by its stamp, else its arrival less the delay.

        A stamped frame waits briefly for the estimate of its capture (it may
        trail the frame a little), so that its stamp maps between two
        estimates; its time is taken as exact. An unstamped one is known to
        :data:`UNSTAMPED_TIME_UNCERTAINTY_PERIODS` frame periods.
        """
        reception = self.vehicle.reception
        stamp = reception.stamp(frame.index)
        if stamp is None:
            return (self.frame.time(frame.time_s - self.video_delay_s),
                    UNSTAMPED_TIME_UNCERTAINTY_PERIODS * self.frame_period_s)
        deadline = time.monotonic() + ESTIMATE_WAIT_S
        while reception.newest_stamp_s() < stamp and time.monotonic() < deadline and not self._stop.is_set():
            time.sleep(ESTIMATE_POLL_S)
        return self.frame.time(reception.local_time(stamp)), 0.0

    @property
    def busy(self) -> bool:
        """True while the mission is working on a frame."""
        return self.lock.locked()

    def _run(self) -> None:
        try:
            last_s = time.monotonic()
            while not self._stop.is_set():
                frame = self.vehicle.reception.wait_frame(self._last_index, self.frame_period_s)
                now = time.monotonic()
                if frame is not None:
                    self._take(frame)
                    last_s = now
                elif now - last_s > MISSING_FRAME_PERIODS * self.frame_period_s:
                    self._missing()
                    last_s = now - (MISSING_FRAME_PERIODS - 1.0) * self.frame_period_s  # again in one period
        except BaseException as exc:  # handed to the control thread, which ends the flight with it
            self.error = exc

    def _missing(self) -> None:
        """No frame came: tell the servoing mission, with the latest estimate."""
        self.pull_estimates()
        latest = self.history.at(self.history.newest_time_s)
        with self.lock:
            mission = self.mission
            if latest is None or mission.status is not None or mission.phase not in SERVO_PHASES:
                return
            self.timing.frames_missing += 1
            mission.on_frame(None, latest)
            self.after_frame()

    def _take(self, frame: CameraFrame) -> None:
        new = frame.index - self._last_index if self._last_index >= 0 else 1
        self.frames_received += new
        self.timing.frames_skipped += new - 1
        self._last_index = frame.index
        capture_s, uncertainty_s = self._capture_time(frame)
        self.pull_estimates()
        paired = self.history.at(capture_s)
        attitude_uncertainty = attitude_uncertainty_rad(self.history, capture_s, uncertainty_s)
        with self.lock:
            mission = self.mission
            if self._stop.is_set() or mission.estimate is None or mission.status is not None \
                    or not mission.wants_frame:
                return
            if paired is None:
                return
            self.frames_used += 1
            phase = mission.phase.value
            start = self.busy_since_s = time.monotonic()
            mission.frame_attitude_uncertainty_rad = attitude_uncertainty
            mission.frame_time_uncertainty_s = uncertainty_s
            try:
                mission.on_frame(CameraFrame(frame.index, paired.time_s, frame.image), paired)
            finally:
                self.busy_since_s = float("inf")
            self.timing.frame_used(self.frame.time(start) - capture_s, time.monotonic() - start, phase)
            self.after_frame()

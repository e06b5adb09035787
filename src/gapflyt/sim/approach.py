"""Approach sequences: the camera flies towards the gap, with ground truth.

Used to measure the tracker (:class:`gapflyt.track.GapTracker`) on rendered
sequences: each frame comes with the true opening mask and the true safe
point, the median of the true opening (the paper's safe-point approximation).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from gapflyt.constants import CAMERA_FRAME_RATE_HZ
from gapflyt.errors import InvalidInputError
from gapflyt.geometry.camera import PinholeCamera, Pose, rotation_about_axis
from gapflyt.sim.render import Effects, render
from gapflyt.sim.scene import Scene

__all__ = ["approach_poses", "ApproachFrame", "ApproachSequence", "ApproachFrames", "render_approach_frame",
           "render_approach"]


#: Correlation of the attitude jitter from one frame to the next (AR(1) coefficient).
JITTER_CORRELATION = 0.8


def _check_approach_args(start_pose, n_frames, fps, **non_negative) -> None:
    """Raise :class:`InvalidInputError` naming the first argument out of range."""
    if not isinstance(start_pose, Pose):
        raise InvalidInputError(f"start_pose must be a Pose, got {type(start_pose).__name__}")
    if int(n_frames) < 1:
        raise InvalidInputError(f"n_frames must be >= 1, got {n_frames}")
    for name, val in non_negative.items():
        if not (np.isfinite(val) and val >= 0):
            raise InvalidInputError(f"{name} must be a finite number >= 0, got {val!r}")
    if not (np.isfinite(fps) and fps > 0):
        raise InvalidInputError(f"fps must be > 0, got {fps!r}")


def _jittered_rotation(r0: np.ndarray, jitter_deg: np.ndarray) -> np.ndarray:
    """`r0` turned by `jitter_deg` (3,) degrees about its own x, then y, then z axis (world-fixed)."""
    rot = r0
    for axis, angle in zip((r0[:, 0], r0[:, 1], r0[:, 2]), jitter_deg):
        rot = rotation_about_axis(axis, float(angle)) @ rot
    return rot


def approach_poses(
    start_pose: Pose,
    n_frames: int,
    forward_speed_mps: float,
    fps: float = CAMERA_FRAME_RATE_HZ,
    lateral_amplitude_m: float = 0.0,
    vertical_amplitude_m: float = 0.0,
    rotation_noise_deg: float = 0.0,
    seed: int = 0,
    *,
    sway_frequency_hz: float = 0.5,
) -> list[Pose]:
    """Poses of a camera approaching along its optical axis, with sway and jitter.

    Frame ``k`` (time ``t = k / fps``) is at ``start + v t z_c + A_x sin(2 pi f t
    + phi_x) x_c - A_z sin(2 pi f t + phi_z) y_c`` where ``x_c, y_c, z_c`` are
    the start pose's camera axes (right, down, forward), so the sway starts at
    a random phase. The attitude is the start attitude perturbed by a smooth
    random rotation (an AR(1) process per axis, correlation
    ``JITTER_CORRELATION`` per frame) whose per-axis standard deviation is
    `rotation_noise_deg`.

    Parameters
    ----------
    start_pose : Pose
    n_frames : int
        Number of poses returned (>= 1); the first is `start_pose` plus sway.
    forward_speed_mps : float
        Speed along the optical axis, m/s (>= 0).
    fps : float
        Frame rate, Hz (> 0).
    lateral_amplitude_m, vertical_amplitude_m : float
        Amplitudes of the sideways and up-down sway, metres (>= 0).
    rotation_noise_deg : float
        Standard deviation of the attitude jitter per axis, degrees (>= 0).
    seed : int
        Seed for the sway phases and the jitter.
    sway_frequency_hz : float
        Frequency of the sway, Hz (>= 0).

    Returns
    -------
    list of Pose
    """
    _check_approach_args(start_pose, n_frames, fps, forward_speed_mps=forward_speed_mps,
                         lateral_amplitude_m=lateral_amplitude_m, vertical_amplitude_m=vertical_amplitude_m,
                         rotation_noise_deg=rotation_noise_deg, sway_frequency_hz=sway_frequency_hz)
    rng = np.random.default_rng(seed)
    phase_x, phase_z = rng.uniform(0, 2 * math.pi, 2)
    r0 = start_pose.rotation
    x_c, y_c, z_c = r0[:, 0], r0[:, 1], r0[:, 2]
    rho = JITTER_CORRELATION
    jitter = np.zeros(3)
    poses = []
    for k in range(int(n_frames)):
        t = k / fps
        w = 2 * math.pi * sway_frequency_hz * t
        position = (
            start_pose.position + forward_speed_mps * t * z_c
            + lateral_amplitude_m * math.sin(w + phase_x) * x_c
            - vertical_amplitude_m * math.sin(w + phase_z) * y_c
        )
        rot = r0
        if rotation_noise_deg > 0:
            # Both draws happen every frame (the first frame's step is unused), as the seeds expect.
            step = rng.normal(0.0, rotation_noise_deg * math.sqrt(1 - rho**2), 3)
            jitter = rho * jitter + step if k else rng.normal(0.0, rotation_noise_deg, 3)
            rot = _jittered_rotation(r0, jitter)
        poses.append(Pose(position, rot))
    return poses


@dataclass(frozen=True)
class ApproachSequence:
    """Rendered approach with ground truth.

    Attributes
    ----------
    images : list of ndarray of uint8, shape (H, W, 3)
    gap_masks : list of ndarray of bool, shape (H, W)
        True opening per frame.
    safe_points : ndarray of float, shape (N, 2)
        Median (x, y) of the true opening per frame, px; NaN where the gap is
        out of view.
    poses : list of Pose
    camera : PinholeCamera
    """

    images: list
    gap_masks: list
    safe_points: np.ndarray
    poses: list
    camera: PinholeCamera


@dataclass(frozen=True)
class ApproachFrame:
    """One rendered frame of an approach with its ground truth.

    Attributes
    ----------
    image : ndarray of uint8, shape (H, W, 3)
    gap_mask : ndarray of bool, shape (H, W)
        True opening.
    safe_point : (float, float)
        Median (x, y) of the true opening, px; NaN when the gap is out of view.
    """

    image: np.ndarray
    gap_mask: np.ndarray
    safe_point: tuple


def render_approach_frame(scene: Scene, camera: PinholeCamera, pose: Pose, k: int, seed: int = 0,
                          effects: Effects | None = None) -> ApproachFrame:
    """Render frame `k` of an approach at `pose` (image noise seeded ``seed + k``).

    Raises
    ------
    InvalidInputError
        If the pose cannot be rendered (e.g. the camera has reached the wall).
    """
    try:
        frame = render(scene, camera, pose, effects=effects, rng=seed + k)
    except InvalidInputError as exc:
        raise InvalidInputError(f"cannot render approach frame {k}: {exc}") from exc
    if frame.gap_mask.any():
        ys, xs = np.nonzero(frame.gap_mask)
        safe = (float(np.median(xs)), float(np.median(ys)))
    else:
        safe = (math.nan, math.nan)
    return ApproachFrame(frame.image, frame.gap_mask, safe)


class ApproachFrames:
    """The frames of an approach, rendered one at a time when asked for.

    Memory does not grow with the number of poses: frame ``k`` is rendered
    by ``frames[k]`` (or in turn by iterating), and kept only with
    ``keep=True`` (for several passes over a short approach, e.g. one per
    tracker of a benchmark).

    Parameters
    ----------
    scene : Scene
    camera : PinholeCamera
    poses : sequence of Pose
    seed : int
        Frame ``k`` has image noise seeded ``seed + k``, as in :func:`render_approach`.
    effects : Effects, optional
    keep : bool
        Keep every rendered frame for later calls.
    """

    def __init__(self, scene: Scene, camera: PinholeCamera, poses, seed: int = 0, effects: Effects | None = None,
                 keep: bool = False):
        self.scene, self.camera, self.poses = scene, camera, list(poses)
        self.seed, self.effects, self.keep = seed, effects, keep
        self._kept: dict[int, ApproachFrame] = {}

    def __len__(self) -> int:
        return len(self.poses)

    def __getitem__(self, k: int) -> ApproachFrame:
        if not -len(self) <= k < len(self):
            raise IndexError(f"approach frame {k} out of range (0..{len(self) - 1})")
        k = k % len(self)
        frame = self._kept.get(k)
        if frame is None:
            frame = render_approach_frame(self.scene, self.camera, self.poses[k], k, self.seed, self.effects)
            if self.keep:
                self._kept[k] = frame
        return frame

    def __iter__(self):
        return (self[k] for k in range(len(self)))


def render_approach(
    scene: Scene, camera: PinholeCamera, poses, seed: int = 0, effects: Effects | None = None
) -> ApproachSequence:
    """Render `poses` of `scene` with the true opening and safe point per frame.

    Parameters
    ----------
    scene : Scene
    camera : PinholeCamera
    poses : sequence of Pose
    seed : int
        Seed of the image noise (when `effects` add noise); frame ``k`` uses
        ``seed + k``.
    effects : Effects, optional
        Blur, brightness and noise for the images (not the ground truth).

    Returns
    -------
    ApproachSequence

    Raises
    ------
    InvalidInputError
        If `poses` is empty or a pose cannot be rendered (e.g. the camera has
        reached the wall, so it no longer covers the view).
    """
    poses = list(poses)
    if not poses:
        raise InvalidInputError("poses is empty: nothing to render")
    frames = list(ApproachFrames(scene, camera, poses, seed, effects))
    return ApproachSequence([f.image for f in frames], [f.gap_mask for f in frames],
                            np.array([f.safe_point for f in frames], float), poses, camera)

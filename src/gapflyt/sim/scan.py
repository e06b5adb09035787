"""Active scan: the camera translates along a straight line and renders each stop.

:func:`scan_poses` lays out the stops, :func:`render_scan` renders them and
:func:`simulate_scan` does both for the paper's set-up: a camera at the
origin looking at the scene, moving along the X–Z diagonal.

References
----------
.. [1] N. J. Sanket et al., "GapFlyt: Active Vision Based Minimalist
   Structure-less Gap Detection For Quadrotor Flight", IEEE RA-L 2018,
   Sec. II (the active scan that TS²P stacks the flow of).
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from gapflyt._shared.validation import check_integer
from gapflyt.constants import CAMERA_HFOV_DEG, IMAGE_HEIGHT_PX, IMAGE_WIDTH_PX, SCAN_STEP_M
from gapflyt.errors import InvalidInputError
from gapflyt.geometry.camera import PinholeCamera, Pose, _finite_vector
from gapflyt.sim.render import Effects, RenderedFrame, render
from gapflyt.sim.scene import Scene, check_gap_in_view

__all__ = ["DIAGONAL_XZ", "reference_index", "render_scan", "scan_camera", "scan_poses", "simulate_scan"]

#: The paper's scan direction: diagonal in the world X-Z plane (right and up).
DIAGONAL_XZ = (1.0, 0.0, 1.0)


def reference_index(n_frames: int) -> int:
    """Index of the reference (middle) frame among the ``n_frames + 1`` scan frames.

    Parameters
    ----------
    n_frames : int
        Number of frames besides the reference (>= 1).

    Returns
    -------
    int
        ``n_frames // 2``.
    """
    if isinstance(n_frames, bool) or not isinstance(n_frames, (int, np.integer)) or n_frames < 1:
        raise InvalidInputError(f"n_frames must be a positive integer, got {n_frames!r}")
    return int(n_frames) // 2


def scan_poses(center_pose: Pose, n_frames: int = 4, step_m: float = SCAN_STEP_M,
               direction=DIAGONAL_XZ, *, ref_index: int | None = None) -> list[Pose]:
    """Poses of an active scan: ``n_frames + 1`` stops equally spaced along `direction`.

    Stop ``k`` sits at ``center + (k - ref_index) * step_m * d`` with ``d``
    the normalised `direction`, so the reference stop is `center_pose`
    itself. Orientation stays that of `center_pose` (the quadrotor holds its
    attitude while it translates).

    Parameters
    ----------
    center_pose : Pose
    n_frames : int
        Number of frames besides the reference; ``n_frames + 1`` poses are returned.
    step_m : float
        Distance between consecutive stops, metres (> 0).
    direction : array_like, shape (3,)
        Scan direction in world coordinates (need not be unit length).
    ref_index : int, optional
        Which stop is the reference, 0 (the scan starts there) to `n_frames`
        (it ends there); default :func:`reference_index` (the middle).

    Returns
    -------
    list of Pose
    """
    if not isinstance(center_pose, Pose):
        raise InvalidInputError(f"center_pose must be a Pose, got {type(center_pose).__name__}")
    ref = reference_index(n_frames)
    if ref_index is not None:
        ref = check_integer(ref_index, "ref_index", minimum=0)
        if ref > n_frames:
            raise InvalidInputError(f"ref_index must be at most n_frames ({n_frames}), got {ref_index}")
    if not isinstance(step_m, (int, float, np.integer, np.floating)) or not (np.isfinite(step_m) and step_m > 0):
        raise InvalidInputError(f"step_m must be a positive number of metres, got {step_m!r}")
    d = _finite_vector(direction, "direction")
    norm = float(np.linalg.norm(d))
    if norm < 1e-12:
        raise InvalidInputError("direction must not be the zero vector")
    d = d / norm
    return [center_pose.translated((k - ref) * float(step_m) * d) for k in range(int(n_frames) + 1)]


def render_scan(scene: Scene, camera: PinholeCamera, poses: Sequence[Pose], effects: Effects | None = None,
                seed: int = 0, *, require_gap_in_view: bool = True, relief=None) -> list[RenderedFrame]:
    """Render every pose of a scan.

    Parameters
    ----------
    scene : Scene
    camera : PinholeCamera
    poses : sequence of Pose
    effects : Effects, optional
    seed : int
        Frame ``i`` draws its noise from ``SeedSequence(seed).spawn(...)[i]``,
        so frames get independent but reproducible noise.
    require_gap_in_view : bool
        Raise :class:`InvalidInputError` unless the whole gap is visible in every frame.
    relief : gapflyt.sim.relief.Relief, optional
        Depth relief of the foreground wall.

    Returns
    -------
    list of RenderedFrame
    """
    poses = list(poses)
    if not poses:
        raise InvalidInputError("poses is empty")
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
        raise InvalidInputError(f"seed must be a non-negative integer, got {seed!r}")
    if require_gap_in_view and scene.gap_polygon is not None:
        check_gap_in_view(scene, camera, poses)
    rngs = [np.random.default_rng(s) for s in np.random.SeedSequence(int(seed)).spawn(len(poses))]
    return [render(scene, camera, pose, effects, rng, relief=relief) for pose, rng in zip(poses, rngs)]


def scan_camera(width: int = IMAGE_WIDTH_PX, height: int = IMAGE_HEIGHT_PX,
                hfov_deg: float = CAMERA_HFOV_DEG) -> PinholeCamera:
    """The camera of a simulated scan: the default-size camera rescaled to `width` × `height`.

    Scenes are drawn for the default-size camera, so a seed's scene is the
    same at every image size; only the rendering resolution changes.

    Parameters
    ----------
    width, height : int
        Image size, pixels.
    hfov_deg : float
        Horizontal field of view, degrees.

    Returns
    -------
    PinholeCamera
    """
    return PinholeCamera.from_hfov(hfov_deg=hfov_deg).scaled(width, height)


def simulate_scan(
    scene: Scene,
    *,
    n_frames: int = 4,
    step_m: float = SCAN_STEP_M,
    width: int = IMAGE_WIDTH_PX,
    height: int = IMAGE_HEIGHT_PX,
    hfov_deg: float = CAMERA_HFOV_DEG,
    noise_sigma: float = 0.0,
    seed: int = 0,
    relief=None,
) -> tuple[list[RenderedFrame], int]:
    """Render the paper's active scan of `scene`: the diagonal scan around a camera at the origin.

    The camera (:func:`scan_camera`) looks along world +y from
    ``Pose.looking_forward()`` and stops ``n_frames + 1`` times along
    :data:`DIAGONAL_XZ` (:func:`scan_poses`); the whole gap, if any, must be
    in view from every stop.

    Parameters
    ----------
    scene : Scene
    n_frames : int
        Number of frames besides the reference (>= 1).
    step_m : float
        Distance between consecutive stops, metres.
    width, height : int
        Image size, pixels.
    hfov_deg : float
        Horizontal field of view, degrees.
    noise_sigma : float
        Standard deviation of the additive sensor noise, grey levels (0-255 scale).
    seed : int
        Seed of the noise (see :func:`render_scan`).
    relief : gapflyt.sim.relief.Relief, optional
        Depth relief of the foreground wall.

    Returns
    -------
    frames : list of RenderedFrame
        ``n_frames + 1`` frames, in scan order.
    ref_index : int
        Index of the reference frame, :func:`reference_index` of `n_frames`.

    Raises
    ------
    InvalidInputError
        If an argument is out of range or the gap leaves the view during the scan.
    """
    camera = scan_camera(width, height, hfov_deg)
    poses = scan_poses(Pose.looking_forward(), n_frames=n_frames, step_m=step_m)
    frames = render_scan(scene, camera, poses, effects=Effects(noise_sigma=noise_sigma), seed=seed, relief=relief)
    return frames, reference_index(n_frames)

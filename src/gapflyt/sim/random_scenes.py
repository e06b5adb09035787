"""Seeded random scenes for the detection benchmark: a random gap kept in view of the whole scan.

Every random draw comes from one generator seeded by the scene's seed, in a
fixed order (shape, textures, wall distances, gap size, rotation, then the
placement attempts), so a seed always gives the same scene.

References
----------
.. [1] N. J. Sanket et al., "GapFlyt: Active Vision Based Minimalist
   Structure-less Gap Detection For Quadrotor Flight", IEEE RA-L 2018,
   Sec. IV-B (arbitrarily shaped gaps, Z_F from 1.5 to 3 m in front of the background).
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from shapely import affinity

from gapflyt._shared.validation import check_pair
from gapflyt.constants import BACKGROUND_DEPTH_RANGE_M, FOREGROUND_DEPTH_RANGE_M
from gapflyt.errors import InvalidInputError
from gapflyt.geometry.camera import PinholeCamera, Pose
from gapflyt.sim.scan import scan_poses
from gapflyt.sim.scene import Scene, check_seed, gap_in_view, make_scene
from gapflyt.sim.shapes import GAP_SHAPES, as_rng, normalise_shape_name
from gapflyt.sim.textures import RANDOM_SCENE_TEXTURES

__all__ = ["MIN_WALL_SEPARATION_M", "random_scene"]

#: Smallest distance of the background wall behind the foreground wall, metres.
MIN_WALL_SEPARATION_M = 0.5
#: Placement attempts before giving up, and attempts between two shrinks of the gap.
_PLACEMENT_ATTEMPTS = 200
_ATTEMPTS_PER_SHRINK = 20
#: Factor the gap shrinks by when it fits nowhere.
_SHRINK_FACTOR = 0.9
#: Largest gap offset, as a fraction of the half-size of the wall area the camera sees.
_OFFSET_FRACTION = 0.25


def _checked_ranges(z_foreground_range_m, z_background_range_m, gap_size_range_m, rotation_range_deg):
    """The four ranges as ``(low, high)`` floats, checked for a drawable scene."""
    zf_lo, zf_hi = check_pair(z_foreground_range_m, "z_foreground_range_m")
    zb_lo, zb_hi = check_pair(z_background_range_m, "z_background_range_m")
    s_lo, s_hi = check_pair(gap_size_range_m, "gap_size_range_m")
    rotation = check_pair(rotation_range_deg, "rotation_range_deg")
    if not (0 < zf_lo <= zf_hi) or not (0 < zb_lo <= zb_hi) or zb_hi <= zf_lo:
        raise InvalidInputError(
            f"depth ranges must be positive and allow background > foreground, got "
            f"z_foreground_range_m={z_foreground_range_m}, z_background_range_m={z_background_range_m}"
        )
    if not (0 < s_lo <= s_hi):
        raise InvalidInputError(f"gap_size_range_m must be 0 < low <= high, got {gap_size_range_m}")
    return (zf_lo, zf_hi), (zb_lo, zb_hi), (s_lo, s_hi), rotation


def _checked_names(shapes: Sequence[str], textures: Sequence[str]) -> tuple[list[str], list[str]]:
    """Canonical shape names and distinct texture names, at least one shape and two textures."""
    shapes = [normalise_shape_name(s) for s in shapes]
    textures = list(dict.fromkeys(textures))
    if not shapes:
        raise InvalidInputError("shapes is empty")
    if len(textures) < 2:
        raise InvalidInputError(f"textures needs at least two names (foreground and background differ), got {textures}")
    return shapes, textures


def _draw_centred_scene(rng: np.random.Generator, seed: int, shapes, textures, z_foreground_range_m,
                        z_background_range_m, gap_size_range_m, rotation_range_deg) -> Scene:
    """Draw shape, textures, wall distances, gap size and rotation; the gap is centred on the wall."""
    shape = shapes[int(rng.integers(len(shapes)))]
    fg_tex, bg_tex = rng.choice(len(textures), size=2, replace=False)
    z_fg = float(rng.uniform(*z_foreground_range_m))
    zb_lo, zb_hi = z_background_range_m
    z_bg = float(rng.uniform(max(zb_lo, z_fg + MIN_WALL_SEPARATION_M), max(zb_hi, z_fg + MIN_WALL_SEPARATION_M)))
    width, height = rng.uniform(*gap_size_range_m, size=2)
    rotation = float(rng.uniform(*rotation_range_deg))
    return make_scene(shape, z_fg, z_bg, (width, height), (0.0, 0.0), textures[fg_tex],
                      textures[bg_tex], seed=seed, rotation_deg=rotation)


def _place_gap_in_view(scene: Scene, rng: np.random.Generator, camera: PinholeCamera, poses: Sequence[Pose],
                       margin_px: float, wall_distance_m: float) -> Scene:
    """Move (and if need be shrink) the gap of `scene` in place until it is in view from every pose.

    The first attempt keeps the gap centred; later ones draw an offset near
    the view centre, and every ``_ATTEMPTS_PER_SHRINK`` attempts the gap
    shrinks by ``_SHRINK_FACTOR``. Only the hole changes: the walls and their
    textures are built once. `wall_distance_m` is the foreground wall's
    distance from the camera, metres, which sizes the offsets.
    """
    base_hole = scene.foreground.hole
    scale = 1.0
    for attempt in range(_PLACEMENT_ATTEMPTS):
        if attempt and attempt % _ATTEMPTS_PER_SHRINK == 0:
            scale *= _SHRINK_FACTOR
        half_w = _OFFSET_FRACTION * wall_distance_m * (camera.width / camera.fx)
        half_h = _OFFSET_FRACTION * wall_distance_m * (camera.height / camera.fy)
        offset = rng.uniform([-half_w, -half_h], [half_w, half_h]) if attempt else np.zeros(2)
        scene.foreground.hole = affinity.translate(affinity.scale(base_hole, scale, scale, origin=(0, 0)), *offset)
        if all(gap_in_view(scene, camera, p, margin_px) for p in poses):
            return scene
    raise InvalidInputError(
        "could not place the gap in view from all poses; widen the camera field of view, "
        "shorten the scan or allow smaller gaps"
    )


def random_scene(
    seed: int,
    z_foreground_range_m=FOREGROUND_DEPTH_RANGE_M,
    z_background_range_m=BACKGROUND_DEPTH_RANGE_M,
    shapes: Sequence[str] = GAP_SHAPES,
    textures: Sequence[str] = RANDOM_SCENE_TEXTURES,
    *,
    gap_size_range_m=(0.5, 1.1),
    rotation_range_deg=(-25.0, 25.0),
    camera: PinholeCamera | None = None,
    poses: Sequence[Pose] | None = None,
    margin_px: float = 8.0,
) -> Scene:
    """Random scene whose gap is fully in view from every scan pose.

    Draws the shape, two different textures, the wall distances, the gap
    width and height (each in `gap_size_range_m`) and its in-plane rotation,
    then moves the gap near the view centre (and shrinks it if need be) until
    it is in view, at least `margin_px` from the border, from all `poses`.

    Parameters
    ----------
    seed : int
        Non-negative; seeds every draw, the blob shape and the procedural textures.
    z_foreground_range_m, z_background_range_m : (float, float)
        Uniform ranges of the wall distances, metres; the background is
        always drawn at least ``MIN_WALL_SEPARATION_M`` behind the foreground.
    shapes, textures : sequence of str
        Names to draw from (at least one shape and two textures).
    gap_size_range_m : (float, float)
        Range of the gap bounding-box sides, metres (0 < low <= high).
    rotation_range_deg : (float, float)
        Range of the in-plane gap rotation, degrees.
    camera : PinholeCamera, optional
        Default :meth:`PinholeCamera.from_hfov`.
    poses : sequence of Pose, optional
        Default: the paper's diagonal scan around a camera at the origin,
        ``scan_poses(Pose.looking_forward())``.
    margin_px : float
        Smallest distance of the gap outline from the image border, pixels.

    Returns
    -------
    Scene

    Raises
    ------
    InvalidInputError
        If a range or name list is invalid, or no placement keeps the gap in view.
    """
    seed = check_seed(seed)
    ranges = _checked_ranges(z_foreground_range_m, z_background_range_m, gap_size_range_m, rotation_range_deg)
    shapes, textures = _checked_names(shapes, textures)
    camera = camera if camera is not None else PinholeCamera.from_hfov()
    poses = list(poses) if poses is not None else scan_poses(Pose.looking_forward())
    rng = as_rng(seed)
    scene = _draw_centred_scene(rng, seed, shapes, textures, *ranges)
    return _place_gap_in_view(scene, rng, camera, poses, margin_px, wall_distance_m=float(scene.foreground.center[1]))

"""Scenes for flight trials: a gap sized to the vehicle with a drawn tolerance, and a start position.

The tolerance is the total room the gap leaves the vehicle in the best
placement: a gap of tolerance ``t`` holds the vehicle's level section (an
ellipse with the semi-axes ``b`` across and ``c`` up) grown by ``t / 2`` on
every side, and no larger such ellipse. The paper flew through a window with
only 5 cm of tolerance.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import shapely
from shapely import affinity
from shapely.geometry import Polygon

from gapflyt.errors import InvalidInputError
from gapflyt.geometry.camera import PinholeCamera, Pose
from gapflyt.sim.scan import DIAGONAL_XZ, scan_poses
from gapflyt.sim.scene import (
    RANDOM_SCENE_TEXTURES,
    Scene,
    _check_seed,
    gap_in_view,
    make_scene,
)
from gapflyt.sim.shapes import GAP_SHAPES, normalise_shape_name

__all__ = ["FlightScene", "inscribed_scale", "fit_gap_to_tolerance", "gap_tolerance", "default_flight_scene",
           "random_flight_scene"]


@dataclass(frozen=True, eq=False)
class FlightScene:
    """A scene to fly through, with where the flight starts.

    Attributes
    ----------
    scene : Scene
    start_position : ndarray, shape (3,)
        Vehicle centre of mass at the start, world metres (it faces +y).
    tolerance_m : float
        Total room the gap leaves the vehicle's section (see the module docstring), metres.
    wind_mps : ndarray, shape (3,)
        Constant wind, world frame, m/s.
    """

    scene: Scene
    start_position: np.ndarray
    tolerance_m: float
    wind_mps: np.ndarray

    def to_dict(self) -> dict:
        return {"scene": self.scene.to_dict(), "start_position": self.start_position.tolist(),
                "tolerance_m": self.tolerance_m, "wind_mps": self.wind_mps.tolist()}


def inscribed_scale(polygon: Polygon, semi_axes_m: tuple[float, float]) -> float:
    """Largest ``k`` such that the ellipse ``k * semi_axes_m`` (axis-aligned) fits inside `polygon`.

    Stretching the v axis by ``a / b`` turns the ellipse into a circle of radius
    ``a``, so ``k`` is the inscribed-circle radius of the stretched polygon over ``a``.
    """
    a, b = (float(v) for v in semi_axes_m)
    if not (a > 0 and b > 0):
        raise InvalidInputError(f"semi_axes_m must be positive, got {semi_axes_m!r}")
    stretched = affinity.scale(polygon, 1.0, a / b, origin=(0.0, 0.0))
    radius = float(shapely.maximum_inscribed_circle(stretched, tolerance=1e-4 * math.sqrt(stretched.area)).length)
    return radius / a


def fit_gap_to_tolerance(polygon: Polygon, section_semi_axes_m: tuple[float, float], tolerance_m: float) -> Polygon:
    """`polygon` scaled about the origin so that it leaves exactly `tolerance_m` of room (see module docstring)."""
    if not (math.isfinite(tolerance_m) and tolerance_m >= 0):
        raise InvalidInputError(f"tolerance_m must be >= 0 metres, got {tolerance_m!r}")
    grown = (section_semi_axes_m[0] + tolerance_m / 2.0, section_semi_axes_m[1] + tolerance_m / 2.0)
    scale = 1.0 / inscribed_scale(polygon, grown)
    return affinity.scale(polygon, scale, scale, origin=(0.0, 0.0))


def gap_tolerance(polygon: Polygon, section_semi_axes_m: tuple[float, float]) -> float:
    """The tolerance (see the module docstring) that `polygon` leaves the section, metres, by bisection."""
    lo, hi = -2.0 * min(section_semi_axes_m), 10.0
    for _ in range(40):
        mid = 0.5 * (lo + hi)
        grown = (section_semi_axes_m[0] + mid / 2.0, section_semi_axes_m[1] + mid / 2.0)
        if min(grown) > 0 and inscribed_scale(polygon, grown) >= 1.0:
            lo = mid
        else:
            hi = mid
    return lo


def default_flight_scene(section_semi_axes_m: tuple[float, float] = (0.191, 0.060)) -> FlightScene:
    """The paper's default set-up: :func:`make_scene`'s 0.9 × 0.7 m rectangle at 2.6 m, background at 5.7 m.

    The vehicle starts at the origin, straight in front of the gap, without wind.
    """
    scene = make_scene()
    return FlightScene(scene, np.zeros(3), gap_tolerance(scene.gap_polygon, section_semi_axes_m), np.zeros(3))


def random_flight_scene(
    seed: int,
    section_semi_axes_m: tuple[float, float],
    camera: PinholeCamera | None = None,
    camera_offset_m: float = 0.10,
    camera_pitch_deg: float = 0.0,
    shapes: Sequence[str] = GAP_SHAPES,
    textures: Sequence[str] = RANDOM_SCENE_TEXTURES,
    *,
    z_foreground_range_m=(1.5, 3.0),
    z_background_range_m=(4.0, 6.0),
    tolerance_range_m=(0.05, 0.30),
    tight_fraction: float = 0.25,
    start_offset_m: float = 0.5,
    max_wind_mps: float = 0.5,
    scan_extent_m: float = 0.15,
    margin_px: float = 10.0,
) -> FlightScene:
    """Random scene with a gap the vehicle fits through by a drawn tolerance.

    Draws the shape, its aspect (0.6–1.4) and in-plane rotation (±20°), two
    different textures, the wall distances (from the vehicle's centre), the
    tolerance (a fraction `tight_fraction` of the trials get exactly the
    lower bound, 5 cm by default), the vehicle's start offset from the gap
    centre (uniform in ±`start_offset_m` across and up) and a horizontal
    wind; redraws the offset (then everything) until the whole gap is in view,
    `margin_px` from the border, from every camera pose of a diagonal scan
    of ±`scan_extent_m` around the start.

    Parameters
    ----------
    seed : int
    section_semi_axes_m : (float, float)
        The vehicle's level section through the wall (across, up), metres.
    camera : PinholeCamera, optional
        Default :meth:`PinholeCamera.from_hfov`.
    camera_offset_m : float
        Camera ahead of the centre of mass, metres.
    camera_pitch_deg : float
        Upward tilt of the camera, degrees.

    Returns
    -------
    FlightScene
    """
    seed = _check_seed(seed)
    camera = camera or PinholeCamera.from_hfov()
    shapes = [normalise_shape_name(s) for s in shapes]
    textures = list(dict.fromkeys(textures))
    if not shapes or len(textures) < 2:
        raise InvalidInputError("random_flight_scene needs at least one shape and two textures")
    t_lo, t_hi = (float(v) for v in tolerance_range_m)
    if not 0 <= t_lo <= t_hi:
        raise InvalidInputError(f"tolerance_range_m must be 0 <= low <= high, got {tolerance_range_m!r}")
    rng = np.random.default_rng(seed)
    for _ in range(50):
        shape = shapes[int(rng.integers(len(shapes)))]
        fg_tex, bg_tex = rng.choice(len(textures), size=2, replace=False)
        z_fg = float(rng.uniform(*z_foreground_range_m))
        z_bg = float(rng.uniform(max(z_background_range_m[0], z_fg + 1.0), max(z_background_range_m[1], z_fg + 1.0)))
        aspect = float(rng.uniform(0.6, 1.4))
        rotation = float(rng.uniform(-20.0, 20.0))
        tolerance = t_lo if rng.random() < tight_fraction else float(rng.uniform(t_lo, t_hi))
        wind = np.array([*(rng.uniform(-1.0, 1.0, 2) * max_wind_mps / math.sqrt(2.0)), 0.0])
        scene = make_scene(shape, z_fg, z_bg, (1.0, aspect), (0.0, 0.0), textures[fg_tex], textures[bg_tex],
                           seed=seed, rotation_deg=rotation)
        unit_hole = scene.foreground.hole
        # Centre the hole on its best placement, so the drawn offset is from where the vehicle should fly.
        stretched = affinity.scale(unit_hole, 1.0, section_semi_axes_m[0] / section_semi_axes_m[1], origin=(0, 0))
        centre = shapely.maximum_inscribed_circle(stretched).coords[0]
        best = (centre[0], centre[1] * section_semi_axes_m[1] / section_semi_axes_m[0])
        hole = fit_gap_to_tolerance(affinity.translate(unit_hole, -best[0], -best[1]), section_semi_axes_m, tolerance)
        for attempt in range(30):
            offset = rng.uniform(-start_offset_m, start_offset_m, 2) * (1.0 - attempt / 30.0)
            scene.foreground.hole = affinity.translate(hole, *offset)
            start = np.zeros(3)
            centre_pose = Pose.looking_forward(start + np.array([0.0, camera_offset_m, 0.0]), pitch_deg=camera_pitch_deg)
            poses = scan_poses(centre_pose, n_frames=2, step_m=scan_extent_m, direction=DIAGONAL_XZ)
            if all(gap_in_view(scene, camera, p, margin_px) for p in poses):
                return FlightScene(scene, start, tolerance, wind)
    raise InvalidInputError(f"could not draw a flight scene for seed {seed} with the whole gap in view")

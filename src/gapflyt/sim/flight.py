"""Scenes for flight trials: a gap sized to the vehicle with a drawn tolerance, and a start position.

The tolerance is the total room the gap leaves the vehicle in the best
placement: a gap of tolerance ``t`` holds the vehicle's level section (an
ellipse with the semi-axes ``b`` across and ``c`` up) grown by ``t / 2`` on
every side, and no larger such ellipse. The paper flew through a window with
only 5 cm of tolerance.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import shapely
from shapely import affinity
from shapely.geometry import Polygon

from gapflyt._shared.validation import check_range, check_real
from gapflyt.constants import BACKGROUND_DEPTH_RANGE_M, FOREGROUND_DEPTH_RANGE_M
from gapflyt.errors import InvalidInputError
from gapflyt.geometry.camera import PinholeCamera, Pose
from gapflyt.sim.scan import DIAGONAL_XZ, scan_poses
from gapflyt.sim.scene import Scene, check_seed, gap_in_view, make_scene
from gapflyt.sim.shapes import GAP_SHAPES, normalise_shape_name
from gapflyt.sim.textures import RANDOM_SCENE_TEXTURES, normalise_texture_name
from gapflyt.vehicle.airframe import BEBOP2_TX2_BODY

__all__ = ["FlightScene", "FlightSceneParams", "inscribed_scale", "fit_gap_to_tolerance", "gap_tolerance",
           "default_flight_scene", "random_flight_scene"]

#: Smallest distance of the background wall behind the foreground wall in flight scenes, metres.
MIN_WALL_SEPARATION_M = 1.0
#: Range of the gap's aspect (height over width of its bounding box before fitting).
ASPECT_RANGE = (0.6, 1.4)
#: Range of the gap's in-plane rotation, degrees.
ROTATION_RANGE_DEG = (-20.0, 20.0)
#: Scenes drawn, and start offsets tried per scene, before giving up.
_SCENE_ATTEMPTS = 50
_OFFSET_ATTEMPTS = 30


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
        """JSON-ready dict of the scene, start, tolerance and wind."""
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


def default_flight_scene(section_semi_axes_m: tuple[float, float] = BEBOP2_TX2_BODY.frontal_semi_axes_m) -> FlightScene:
    """The paper's default set-up: :func:`make_scene`'s 0.9 × 0.7 m rectangle at 2.6 m, background at 5.7 m.

    The vehicle starts at the origin, straight in front of the gap, without wind.
    """
    scene = make_scene()
    return FlightScene(scene, np.zeros(3), gap_tolerance(scene.gap_polygon, section_semi_axes_m), np.zeros(3))


@dataclass(frozen=True)
class FlightSceneParams:
    """What :func:`random_flight_scene` draws from, besides the seed, the vehicle and the camera.

    Parameters
    ----------
    camera_offset_m : float
        Camera ahead of the centre of mass, metres.
    camera_pitch_deg : float
        Upward tilt of the camera, degrees, in (-90, 90).
    shapes : tuple of str
        Gap shapes drawn from (at least one).
    textures : tuple of str
        Textures drawn from (at least two different names).
    z_foreground_range_m, z_background_range_m : (float, float)
        Ranges of the wall distances from the vehicle's centre, metres (> 0);
        the background is always at least ``MIN_WALL_SEPARATION_M`` behind.
    tolerance_range_m : (float, float)
        Range of the drawn tolerance (see the module docstring), metres (0 <= low <= high).
    tight_fraction : float
        Fraction of the scenes that get exactly the lower tolerance bound, in [0, 1].
    start_offset_m : float
        The start is drawn uniformly within ± this across and up from the
        gap's best placement, metres (>= 0).
    max_wind_mps : float
        Largest horizontal wind speed, m/s (>= 0).
    scan_extent_m : float
        Half-length of the diagonal scan the gap must stay in view of, metres (> 0).
    margin_px : float
        Smallest distance of the gap outline from the image border, pixels (>= 0).
    """

    camera_offset_m: float = 0.10
    camera_pitch_deg: float = 0.0
    shapes: tuple[str, ...] = GAP_SHAPES
    textures: tuple[str, ...] = RANDOM_SCENE_TEXTURES
    z_foreground_range_m: tuple[float, float] = FOREGROUND_DEPTH_RANGE_M
    z_background_range_m: tuple[float, float] = BACKGROUND_DEPTH_RANGE_M
    tolerance_range_m: tuple[float, float] = (0.05, 0.30)
    tight_fraction: float = 0.25
    start_offset_m: float = 0.5
    max_wind_mps: float = 0.5
    scan_extent_m: float = 0.15
    margin_px: float = 10.0

    def __post_init__(self):
        def put(name, value):
            object.__setattr__(self, name, value)

        put("camera_offset_m", check_real(self.camera_offset_m, "FlightSceneParams.camera_offset_m"))
        put("camera_pitch_deg", check_real(self.camera_pitch_deg, "FlightSceneParams.camera_pitch_deg", -90.0, 90.0,
                                           low_open=True, high_open=True))
        if isinstance(self.shapes, str) or isinstance(self.textures, str):
            raise InvalidInputError("FlightSceneParams.shapes and .textures must be sequences of names, "
                                    "not one string")
        try:
            put("shapes", tuple(normalise_shape_name(s) for s in self.shapes))
            put("textures", tuple(dict.fromkeys(self.textures)))
            for name in self.textures:
                normalise_texture_name(name)
        except (InvalidInputError, TypeError) as exc:
            raise InvalidInputError(f"FlightSceneParams.shapes / .textures: {exc}") from exc
        if not self.shapes or len(self.textures) < 2:
            raise InvalidInputError("FlightSceneParams.shapes / .textures need at least one shape and two "
                                    f"different textures, got shapes={self.shapes}, textures={self.textures}")
        for name in ("z_foreground_range_m", "z_background_range_m"):
            put(name, check_range(getattr(self, name), f"FlightSceneParams.{name}", 0.0, low_open=True))
        put("tolerance_range_m", check_range(self.tolerance_range_m, "FlightSceneParams.tolerance_range_m", 0.0))
        put("tight_fraction", check_real(self.tight_fraction, "FlightSceneParams.tight_fraction", 0.0, 1.0))
        for name in ("start_offset_m", "max_wind_mps", "margin_px"):
            put(name, check_real(getattr(self, name), f"FlightSceneParams.{name}", 0.0))
        put("scan_extent_m", check_real(self.scan_extent_m, "FlightSceneParams.scan_extent_m", 0.0, low_open=True))


@dataclass(frozen=True)
class _FlightDraw:
    """One draw of a flight scene's random choices (indices into the params' name lists)."""

    shape: str
    fg_texture: int
    bg_texture: int
    z_foreground_m: float
    z_background_m: float
    aspect: float
    rotation_deg: float
    tolerance_m: float
    wind_mps: np.ndarray


def _draw_flight_set_up(rng: np.random.Generator, params: FlightSceneParams) -> _FlightDraw:
    """Shape, textures, wall distances, aspect, rotation, tolerance and wind, in this order from `rng`."""
    shape = params.shapes[int(rng.integers(len(params.shapes)))]
    fg_tex, bg_tex = rng.choice(len(params.textures), size=2, replace=False)
    z_fg = float(rng.uniform(*params.z_foreground_range_m))
    zb_lo, zb_hi = params.z_background_range_m
    z_bg = float(rng.uniform(max(zb_lo, z_fg + MIN_WALL_SEPARATION_M), max(zb_hi, z_fg + MIN_WALL_SEPARATION_M)))
    aspect = float(rng.uniform(*ASPECT_RANGE))
    rotation = float(rng.uniform(*ROTATION_RANGE_DEG))
    t_lo, t_hi = params.tolerance_range_m
    tolerance = t_lo if rng.random() < params.tight_fraction else float(rng.uniform(t_lo, t_hi))
    # A uniform draw in the square, scaled so its corners reach max_wind_mps.
    wind = np.array([*(rng.uniform(-1.0, 1.0, 2) * params.max_wind_mps / math.sqrt(2.0)), 0.0])
    return _FlightDraw(shape, int(fg_tex), int(bg_tex), z_fg, z_bg, aspect, rotation, tolerance, wind)


def _hole_for_vehicle(unit_hole: Polygon, section_semi_axes_m: tuple[float, float], tolerance_m: float) -> Polygon:
    """`unit_hole` moved so its best placement for the section is the origin, then fitted to `tolerance_m`.

    The drawn start offset is then measured from where the vehicle should fly.
    """
    a, b = section_semi_axes_m
    stretched = affinity.scale(unit_hole, 1.0, a / b, origin=(0, 0))
    centre = shapely.maximum_inscribed_circle(stretched).coords[0]
    best = (centre[0], centre[1] * b / a)
    return fit_gap_to_tolerance(affinity.translate(unit_hole, -best[0], -best[1]), section_semi_axes_m, tolerance_m)


def _offset_gap_into_view(scene: Scene, hole: Polygon, rng: np.random.Generator, camera: PinholeCamera,
                          poses: list[Pose], params: FlightSceneParams) -> bool:
    """Try start offsets, shrinking towards zero, until the whole gap is in view from every pose.

    Sets ``scene.foreground.hole`` to the last offset tried; True when it is in view.
    """
    for attempt in range(_OFFSET_ATTEMPTS):
        offset = rng.uniform(-params.start_offset_m, params.start_offset_m, 2) * (1.0 - attempt / _OFFSET_ATTEMPTS)
        scene.foreground.hole = affinity.translate(hole, *offset)
        if all(gap_in_view(scene, camera, p, params.margin_px) for p in poses):
            return True
    return False


def random_flight_scene(
    seed: int,
    section_semi_axes_m: tuple[float, float],
    camera: PinholeCamera | None = None,
    params: FlightSceneParams | None = None,
) -> FlightScene:
    """Random scene with a gap the vehicle fits through by a drawn tolerance.

    Draws the shape, its aspect (``ASPECT_RANGE``) and in-plane rotation
    (``ROTATION_RANGE_DEG``), two different textures, the wall distances
    (from the vehicle's centre), the tolerance (a fraction
    ``params.tight_fraction`` of the trials get exactly the lower bound, 5 cm
    by default), the vehicle's start offset from the gap's best placement and
    a horizontal wind; redraws the offset (then everything) until the whole
    gap is in view, ``params.margin_px`` from the border, from every camera
    pose of a diagonal scan of ±``params.scan_extent_m`` around the start.

    Parameters
    ----------
    seed : int
        Non-negative; seeds every draw.
    section_semi_axes_m : (float, float)
        The vehicle's level section through the wall (across, up), metres.
    camera : PinholeCamera, optional
        Default :meth:`PinholeCamera.from_hfov`.
    params : FlightSceneParams, optional
        Ranges and camera mounting; default ``FlightSceneParams()``.

    Returns
    -------
    FlightScene
        The vehicle starts at the origin, facing +y.

    Raises
    ------
    InvalidInputError
        If `seed` or `params` is invalid, or no draw keeps the gap in view.
    """
    seed = check_seed(seed)
    camera = camera or PinholeCamera.from_hfov()
    params = FlightSceneParams() if params is None else params
    if not isinstance(params, FlightSceneParams):
        raise InvalidInputError(f"params must be a FlightSceneParams, got {type(params).__name__}")
    start = np.zeros(3)
    centre_pose = Pose.looking_forward(start + np.array([0.0, params.camera_offset_m, 0.0]),
                                       pitch_deg=params.camera_pitch_deg)
    poses = scan_poses(centre_pose, n_frames=2, step_m=params.scan_extent_m, direction=DIAGONAL_XZ)
    rng = np.random.default_rng(seed)
    for _ in range(_SCENE_ATTEMPTS):
        draw = _draw_flight_set_up(rng, params)
        scene = make_scene(draw.shape, draw.z_foreground_m, draw.z_background_m, (1.0, draw.aspect), (0.0, 0.0),
                           params.textures[draw.fg_texture], params.textures[draw.bg_texture], seed=seed,
                           rotation_deg=draw.rotation_deg)
        hole = _hole_for_vehicle(scene.foreground.hole, section_semi_axes_m, draw.tolerance_m)
        if _offset_gap_into_view(scene, hole, rng, camera, poses, params):
            return FlightScene(scene, start, draw.tolerance_m, draw.wind_mps)
    raise InvalidInputError(f"could not draw a flight scene for seed {seed} with the whole gap in view")

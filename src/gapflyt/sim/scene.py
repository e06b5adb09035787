"""Scenes: a textured foreground wall with a hole in front of a textured background wall.

A :class:`Wall` is an infinite plane. Its wall-to-world rotation has the
columns ``(u, v, n)``: ``u`` points right and ``v`` up along the wall (as seen
by a camera facing it) and ``n = u x v`` is the normal towards that camera.
Wall coordinates ``(u, v)`` are metres from ``Wall.center``; the hole polygon
and the texture live in them.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from shapely import affinity
from shapely.geometry import Polygon

from gapflyt.errors import InvalidInputError
from gapflyt.geometry.camera import (
    PinholeCamera,
    Pose,
    _finite_vector,
    check_rotation,
    rotation_about_axis,
)
from gapflyt.sim.shapes import (
    GAP_SHAPES,
    as_rng,
    check_polygon,
    make_gap_shape,
    normalise_shape_name,
)
from gapflyt.sim.textures import TEXTURES, Texture, load_texture

#: Textures :func:`random_scene` draws from by default: all but "low-texture",
#: on which no flow method can see parallax.
RANDOM_SCENE_TEXTURES = tuple(t for t in TEXTURES if t != "low-texture")

#: Wall rotation of a wall facing a camera that looks along world +y:
#: u = +x, v = +z, normal = -y (towards the camera).
R_WALL_FACING = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, -1.0], [0.0, 1.0, 0.0]])


def _as_texture(texture, rng=None, name: str = "texture") -> Texture:
    if isinstance(texture, Texture):
        return texture
    if isinstance(texture, str):
        return load_texture(texture, rng=rng)
    raise InvalidInputError(f"{name} must be a Texture or a texture name, got {type(texture).__name__}")


def _pair(value, name: str) -> tuple[float, float]:
    try:
        arr = np.asarray(value, dtype=float)
    except (TypeError, ValueError) as exc:
        raise InvalidInputError(f"{name} must be two numbers, got {value!r}") from exc
    if arr.shape != (2,) or not np.all(np.isfinite(arr)):
        raise InvalidInputError(f"{name} must be two finite numbers, got {value!r}")
    return float(arr[0]), float(arr[1])


def polygon_to_list(polygon: Polygon) -> dict:
    """JSON-ready ``{"exterior": [[u, v], ...], "interiors": [...]}``."""
    return {
        "exterior": np.asarray(polygon.exterior.coords)[:-1].tolist(),
        "interiors": [np.asarray(r.coords)[:-1].tolist() for r in polygon.interiors],
    }


def polygon_from_list(data) -> Polygon:
    if isinstance(data, dict):
        return Polygon(data["exterior"], data.get("interiors", []))
    return Polygon(data)


@dataclass(eq=False)
class Wall:
    """Infinite textured plane, optionally with a hole.

    Parameters
    ----------
    center : array_like, shape (3,)
        Origin of the wall coordinates in the world, metres.
    rotation : array_like, shape (3, 3)
        Wall-to-world rotation; columns are the u axis (right), v axis (up)
        and normal (towards the viewer).
    texture : Texture
        Tiled by reflection over the plane; texture centre at `center`, rows
        of the texture image run along -v (so the texture is upright).
    hole : shapely.Polygon or None
        Opening in wall coordinates (u, v), metres.
    """

    center: np.ndarray
    rotation: np.ndarray
    texture: Texture
    hole: Polygon | None = None

    def __post_init__(self):
        self.center = _finite_vector(self.center, "center")
        self.rotation = check_rotation(self.rotation, "wall rotation")
        self.texture = _as_texture(self.texture)
        if self.hole is not None:
            self.hole = check_polygon(self.hole, "hole")

    @property
    def u_axis(self) -> np.ndarray:
        return self.rotation[:, 0]

    @property
    def v_axis(self) -> np.ndarray:
        return self.rotation[:, 1]

    @property
    def normal(self) -> np.ndarray:
        return self.rotation[:, 2]

    @classmethod
    def facing_camera(cls, distance_m: float, texture, hole: Polygon | None = None,
                      tilt_deg=(0.0, 0.0)) -> "Wall":
        """Wall through ``(0, distance_m, 0)`` facing a camera at the origin that looks along +y.

        Parameters
        ----------
        distance_m : float
            Distance along world +y, metres (> 0).
        texture : Texture or str
        hole : shapely.Polygon, optional
            Opening in wall coordinates (u = world x, v = world z when untilted).
        tilt_deg : (float, float)
            Rotation about the wall's vertical axis v, then about its
            horizontal axis u, degrees (both about the wall centre).
        """
        if not isinstance(distance_m, (int, float, np.integer, np.floating)) or not (
            math.isfinite(distance_m) and distance_m > 0
        ):
            raise InvalidInputError(f"distance_m must be a positive number of metres, got {distance_m!r}")
        about_v, about_u = _pair(tilt_deg, "tilt_deg")
        if max(abs(about_v), abs(about_u)) >= 90:
            raise InvalidInputError(f"tilt_deg must be within (-90, 90) degrees, got {tilt_deg!r}")
        rot = R_WALL_FACING @ rotation_about_axis((0, 1, 0), about_v) @ rotation_about_axis((1, 0, 0), about_u)
        return cls(np.array([0.0, float(distance_m), 0.0]), rot, texture, hole)

    def to_world(self, uv) -> np.ndarray:
        """World points (N, 3) of wall coordinates `uv` (N, 2), metres."""
        uv = np.asarray(uv, dtype=float).reshape(-1, 2)
        return self.center + uv @ self.rotation[:, :2].T

    def to_wall(self, points_world) -> np.ndarray:
        """Wall coordinates (N, 2) of the orthogonal projections of world points (N, 3) onto the plane."""
        pts = np.asarray(points_world, dtype=float).reshape(-1, 3)
        return (pts - self.center) @ self.rotation[:, :2]

    def hole_world(self) -> np.ndarray | None:
        """Hole exterior vertices in world coordinates, shape (N, 3), or None."""
        if self.hole is None:
            return None
        return self.to_world(np.asarray(self.hole.exterior.coords)[:-1])

    def to_dict(self) -> dict:
        return {
            "center": self.center.tolist(),
            "rotation": self.rotation.tolist(),
            "texture": self.texture.to_dict(),
            "hole": None if self.hole is None else polygon_to_list(self.hole),
        }

    @classmethod
    def from_dict(cls, data: dict) -> "Wall":
        try:
            hole = data.get("hole")
            return cls(data["center"], data["rotation"], Texture.from_dict(data["texture"]),
                       None if hole is None else polygon_from_list(hole))
        except (KeyError, TypeError) as exc:
            raise InvalidInputError(f"wall dict needs center, rotation, texture: {exc}") from exc


@dataclass(eq=False)
class Scene:
    """A foreground wall with a gap, seen in front of a background wall.

    Parameters
    ----------
    foreground : Wall
        Near wall; its ``hole`` is the gap.
    background : Wall
        Far wall seen through the gap (its hole, if any, is ignored).
    shape : str
        Name of the gap shape (or "custom"), kept for reports and files.
    seed : int or None
        Seed the scene was generated from, if any.
    """

    foreground: Wall
    background: Wall
    shape: str = "custom"
    seed: int | None = None

    def __post_init__(self):
        for name in ("foreground", "background"):
            if not isinstance(getattr(self, name), Wall):
                raise InvalidInputError(f"{name} must be a Wall, got {type(getattr(self, name)).__name__}")

    @property
    def gap_polygon(self) -> Polygon | None:
        """The gap in foreground wall coordinates (u, v), metres."""
        return self.foreground.hole

    @property
    def gap_polygon_world(self) -> np.ndarray | None:
        """Gap outline vertices in world coordinates, shape (N, 3)."""
        return self.foreground.hole_world()

    @property
    def gap_center_world(self) -> np.ndarray | None:
        """Centroid of the gap in world coordinates, shape (3,)."""
        if self.gap_polygon is None:
            return None
        c = self.gap_polygon.centroid
        return self.foreground.to_world([[c.x, c.y]])[0]

    def to_dict(self) -> dict:
        return {
            "shape": self.shape,
            "seed": self.seed,
            "foreground": self.foreground.to_dict(),
            "background": self.background.to_dict(),
        }

    @classmethod
    def from_dict(cls, data: dict) -> "Scene":
        try:
            return cls(Wall.from_dict(data["foreground"]), Wall.from_dict(data["background"]),
                       shape=data.get("shape", "custom"), seed=data.get("seed"))
        except (KeyError, TypeError) as exc:
            raise InvalidInputError(f"scene dict needs 'foreground' and 'background': {exc}") from exc


def _check_seed(seed) -> int:
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
        raise InvalidInputError(f"seed must be a non-negative integer, got {seed!r}")
    return int(seed)


def _child_seeds(seed: int, n: int) -> list[int]:
    return [int(s.generate_state(1)[0]) for s in np.random.SeedSequence(seed).spawn(n)]


def make_scene(
    shape="rectangle",
    z_foreground_m: float = 2.6,
    z_background_m: float = 5.7,
    gap_size_m=(0.9, 0.7),
    gap_center_m=(0.0, 0.0),
    foreground_texture="newsprint",
    background_texture="brick",
    tilt_deg=(0.0, 0.0),
    seed: int = 0,
    *,
    rotation_deg: float = 0.0,
    background_tilt_deg=(0.0, 0.0),
) -> Scene:
    """Foreground wall at y = `z_foreground_m` with a gap, background wall at y = `z_background_m`.

    Both walls face a camera at the origin looking along +y (see
    :meth:`Wall.facing_camera`); with the default centre the gap is in the
    middle of that camera's view.

    Parameters
    ----------
    shape : str or shapely.Polygon
        Gap shape name (:data:`GAP_SHAPES`) or a polygon in wall coordinates
        (then `gap_size_m` and `rotation_deg` are ignored).
    z_foreground_m, z_background_m : float
        Wall distances along +y, metres; background must be farther.
    gap_size_m : (float, float)
        Gap bounding box (width, height) before rotation, metres.
    gap_center_m : (float, float)
        Gap centre in foreground wall coordinates (right, up), metres.
    foreground_texture, background_texture : str or Texture
    tilt_deg : (float, float)
        Tilt of the foreground wall about its vertical, then horizontal axis, degrees.
    seed : int
        Seeds the blob shape and the procedural textures.
    rotation_deg : float
        In-plane rotation of the gap shape, degrees.
    background_tilt_deg : (float, float)
        Tilt of the background wall, degrees.

    Returns
    -------
    Scene
    """
    seed = _check_seed(seed)
    for name, val in (("z_foreground_m", z_foreground_m), ("z_background_m", z_background_m)):
        if not isinstance(val, (int, float, np.integer, np.floating)) or not (math.isfinite(val) and val > 0):
            raise InvalidInputError(f"{name} must be a positive number of metres, got {val!r}")
    if z_background_m <= z_foreground_m:
        raise InvalidInputError(
            f"z_background_m ({z_background_m}) must be larger than z_foreground_m ({z_foreground_m}): "
            "the background wall has to be behind the foreground wall"
        )
    center = _pair(gap_center_m, "gap_center_m")
    shape_seed, fg_seed, bg_seed = _child_seeds(seed, 3)
    if isinstance(shape, Polygon):
        hole = affinity.translate(check_polygon(shape, "shape"), *center)
        shape_name = "custom"
    else:
        shape_name = normalise_shape_name(shape)
        width, height = _pair(gap_size_m, "gap_size_m")
        hole = affinity.translate(
            make_gap_shape(shape_name, width, height, rng=shape_seed, rotation_deg=rotation_deg), *center
        )
    fg = Wall.facing_camera(z_foreground_m, _as_texture(foreground_texture, fg_seed, "foreground_texture"),
                            hole=hole, tilt_deg=tilt_deg)
    bg = Wall.facing_camera(z_background_m, _as_texture(background_texture, bg_seed, "background_texture"),
                            tilt_deg=background_tilt_deg)
    return Scene(fg, bg, shape=shape_name, seed=seed)


def gap_image_outline(scene: Scene, camera: PinholeCamera, pose: Pose) -> np.ndarray:
    """Pixel coordinates (N, 2) of the gap outline vertices; NaN where a vertex is behind the camera."""
    if scene.gap_polygon is None:
        raise InvalidInputError("the scene has no gap (foreground.hole is None)")
    pix, _ = camera.project(scene.gap_polygon_world, pose)
    return pix


def gap_in_view(scene: Scene, camera: PinholeCamera, pose: Pose, margin_px: float = 0.0) -> bool:
    """True if the whole gap outline projects inside the image, `margin_px` away from its border."""
    pix = gap_image_outline(scene, camera, pose)
    if not np.all(np.isfinite(pix)):
        return False
    lo = margin_px - 0.5
    return bool(
        np.all(pix[:, 0] >= lo) and np.all(pix[:, 0] <= camera.width - 0.5 - margin_px)
        and np.all(pix[:, 1] >= lo) and np.all(pix[:, 1] <= camera.height - 0.5 - margin_px)
    )


def check_gap_in_view(scene: Scene, camera: PinholeCamera, poses: Sequence[Pose],
                      margin_px: float = 0.0) -> None:
    """Raise :class:`InvalidInputError` unless the whole gap is in view from every pose."""
    for i, pose in enumerate(poses):
        if not gap_in_view(scene, camera, pose, margin_px):
            pix = gap_image_outline(scene, camera, pose)
            where = (
                "partly behind the camera" if not np.all(np.isfinite(pix)) else
                f"spanning x {np.min(pix[:, 0]):.1f}..{np.max(pix[:, 0]):.1f}, "
                f"y {np.min(pix[:, 1]):.1f}..{np.max(pix[:, 1]):.1f} px"
            )
            raise InvalidInputError(
                f"gap not fully in view from pose {i}: its outline is {where}, but the image is "
                f"{camera.width}x{camera.height} px (margin {margin_px} px)"
            )


def random_scene(
    seed: int,
    z_foreground_range_m=(1.5, 3.0),
    z_background_range_m=(4.0, 6.0),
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

    Draws the shape, gap width and height (each in `gap_size_range_m`),
    in-plane rotation, wall distances, two different textures and a gap
    centre near the view centre, then redraws the gap size and position until
    the gap is in view (at least `margin_px` from the border) from all `poses`.

    Parameters
    ----------
    seed : int
    z_foreground_range_m, z_background_range_m : (float, float)
        Uniform ranges of the wall distances, metres; the background is
        always drawn behind the foreground.
    shapes, textures : sequence of str
        Names to draw from (at least two textures).
    gap_size_range_m : (float, float)
        Range of the gap bounding-box sides, metres.
    rotation_range_deg : (float, float)
        Range of the in-plane gap rotation, degrees.
    camera : PinholeCamera, optional
        Default :meth:`PinholeCamera.from_hfov`.
    poses : sequence of Pose, optional
        Default: the paper's diagonal scan around a camera at the origin,
        ``scan_poses(Pose.looking_forward())``.
    margin_px : float

    Returns
    -------
    Scene
    """
    from gapflyt.sim.scan import scan_poses  # scan imports scene

    seed = _check_seed(seed)
    zf_lo, zf_hi = _pair(z_foreground_range_m, "z_foreground_range_m")
    zb_lo, zb_hi = _pair(z_background_range_m, "z_background_range_m")
    s_lo, s_hi = _pair(gap_size_range_m, "gap_size_range_m")
    r_lo, r_hi = _pair(rotation_range_deg, "rotation_range_deg")
    if not (0 < zf_lo <= zf_hi) or not (0 < zb_lo <= zb_hi) or zb_hi <= zf_lo:
        raise InvalidInputError(
            f"depth ranges must be positive and allow background > foreground, got "
            f"z_foreground_range_m={z_foreground_range_m}, z_background_range_m={z_background_range_m}"
        )
    if not (0 < s_lo <= s_hi):
        raise InvalidInputError(f"gap_size_range_m must be 0 < low <= high, got {gap_size_range_m}")
    shapes = [normalise_shape_name(s) for s in shapes]
    textures = list(dict.fromkeys(textures))
    if not shapes:
        raise InvalidInputError("shapes is empty")
    if len(textures) < 2:
        raise InvalidInputError(f"textures needs at least two names (foreground and background differ), got {textures}")
    camera = camera if camera is not None else PinholeCamera.from_hfov()
    poses = list(poses) if poses is not None else scan_poses(Pose.looking_forward())
    rng = as_rng(seed)

    shape = shapes[int(rng.integers(len(shapes)))]
    fg_tex, bg_tex = rng.choice(len(textures), size=2, replace=False)
    z_fg = float(rng.uniform(zf_lo, zf_hi))
    z_bg = float(rng.uniform(max(zb_lo, z_fg + 0.5), max(zb_hi, z_fg + 0.5)))
    width, height = rng.uniform(s_lo, s_hi, size=2)
    rotation = float(rng.uniform(r_lo, r_hi))
    # The walls are built once; only the hole changes while searching a placement.
    scene = make_scene(shape, z_fg, z_bg, (width, height), (0.0, 0.0), textures[fg_tex],
                       textures[bg_tex], seed=seed, rotation_deg=rotation)
    base_hole = scene.foreground.hole
    scale = 1.0
    for attempt in range(200):
        if attempt and attempt % 20 == 0:
            scale *= 0.9  # too big to fit anywhere: shrink
        # Offsets up to a quarter of the wall area the camera sees, so the gap stays near the centre.
        half_w = 0.25 * z_fg * (camera.width / camera.fx)
        half_h = 0.25 * z_fg * (camera.height / camera.fy)
        offset = rng.uniform([-half_w, -half_h], [half_w, half_h]) if attempt else np.zeros(2)
        hole = affinity.translate(affinity.scale(base_hole, scale, scale, origin=(0, 0)), *offset)
        scene.foreground.hole = hole
        if all(gap_in_view(scene, camera, p, margin_px) for p in poses):
            return scene
    raise InvalidInputError(
        "could not place the gap in view from all poses; widen the camera field of view, "
        "shorten the scan or allow smaller gaps"
    )

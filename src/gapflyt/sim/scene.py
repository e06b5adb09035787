"""Scenes: a textured foreground wall with one or more holes in front of a textured background wall.

A :class:`Wall` is an infinite plane. Its wall-to-world rotation has the
columns ``(u, v, n)``: ``u`` points right and ``v`` up along the wall (as seen
by a camera facing it) and ``n = u x v`` is the normal towards that camera.
Wall coordinates ``(u, v)`` are metres from ``Wall.center``; the hole polygons
and the texture live in them.

A wall with several gaps holds them as one shapely ``MultiPolygon`` of
disjoint parts (:meth:`Wall.set_holes`); :attr:`Wall.holes` lists them, and
the scene's main gap (:attr:`Scene.gap_polygon`) is the largest.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from shapely import affinity
from shapely.geometry import MultiPolygon, Polygon

from gapflyt._shared.validation import check_pair
from gapflyt.errors import InvalidInputError
from gapflyt.geometry.camera import (
    PinholeCamera,
    Pose,
    _finite_vector,
    check_rotation,
    rotation_about_axis,
)
from gapflyt.sim.shapes import (
    check_polygon,
    make_gap_shape,
    normalise_shape_name,
)
from gapflyt.sim.textures import Texture, load_texture

__all__ = [
    "R_WALL_FACING", "Scene", "Wall", "check_gap_in_view", "check_holes", "check_seed", "child_seeds",
    "gap_image_outline", "gap_in_view", "hole_image_outline", "largest_polygon", "outline_in_image", "make_scene", "polygon_from_list", "polygon_to_list",
]

#: Wall rotation of a wall facing a camera that looks along world +y:
#: u = +x, v = +z, normal = -y (towards the camera).
R_WALL_FACING = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, -1.0], [0.0, 1.0, 0.0]])


def check_holes(hole, name: str = "hole") -> Polygon | MultiPolygon:
    """`hole` if it is a valid Polygon, or a MultiPolygon of valid, pairwise disjoint polygons; else raise."""
    if not isinstance(hole, MultiPolygon):
        return check_polygon(hole, name)
    parts = list(hole.geoms)
    if not parts:
        raise InvalidInputError(f"{name} is an empty MultiPolygon")
    for i, part in enumerate(parts):
        check_polygon(part, f"{name} part {i}")
    for i, a in enumerate(parts):
        for j in range(i + 1, len(parts)):
            if a.intersects(parts[j]):
                raise InvalidInputError(f"{name} parts {i} and {j} overlap or touch; gaps must be disjoint")
    return hole


def _as_texture(texture, rng=None, name: str = "texture") -> Texture:
    """`texture` itself, or the texture of that name drawn with `rng`."""
    if isinstance(texture, Texture):
        return texture
    if isinstance(texture, str):
        return load_texture(texture, rng=rng)
    raise InvalidInputError(f"{name} must be a Texture or a texture name, got {type(texture).__name__}")


def polygon_to_list(polygon: Polygon | MultiPolygon) -> dict:
    """JSON-ready ``{"exterior": [[u, v], ...], "interiors": [...]}``; ``{"polygons": [...]}`` for several."""
    if isinstance(polygon, MultiPolygon):
        return {"polygons": [polygon_to_list(p) for p in polygon.geoms]}
    return {
        "exterior": np.asarray(polygon.exterior.coords)[:-1].tolist(),
        "interiors": [np.asarray(r.coords)[:-1].tolist() for r in polygon.interiors],
    }


def polygon_from_list(data) -> Polygon | MultiPolygon:
    """Polygon (or MultiPolygon) from :func:`polygon_to_list`'s dict, or from a plain list of ``[u, v]`` vertices."""
    if isinstance(data, dict) and "polygons" in data:
        return MultiPolygon([polygon_from_list(p) for p in data["polygons"]])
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
    hole : shapely.Polygon, shapely.MultiPolygon or None
        Opening in wall coordinates (u, v), metres; a MultiPolygon of
        disjoint parts for several openings (see :meth:`set_holes`).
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
            self.hole = check_holes(self.hole, "hole")

    @property
    def holes(self) -> tuple[Polygon, ...]:
        """The openings, one Polygon each (empty without a hole)."""
        if self.hole is None:
            return ()
        if isinstance(self.hole, MultiPolygon):
            return tuple(self.hole.geoms)
        return (self.hole,)

    def set_holes(self, polygons: Sequence[Polygon]) -> None:
        """Replace the openings by `polygons` (disjoint; none for a wall without a gap).

        One polygon is stored as itself, so a single-gap wall is exactly what
        it was before walls could have several.
        """
        polygons = list(polygons)
        if not polygons:
            self.hole = None
        elif len(polygons) == 1:
            self.hole = check_polygon(polygons[0], "hole")
        else:
            self.hole = check_holes(MultiPolygon(polygons), "holes")

    @property
    def u_axis(self) -> np.ndarray:
        """Unit vector (3,) of the wall's u axis (right) in the world."""
        return self.rotation[:, 0]

    @property
    def v_axis(self) -> np.ndarray:
        """Unit vector (3,) of the wall's v axis (up) in the world."""
        return self.rotation[:, 1]

    @property
    def normal(self) -> np.ndarray:
        """Unit normal (3,) of the wall, towards the viewer."""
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
        about_v, about_u = check_pair(tilt_deg, "tilt_deg")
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
        """Exterior vertices of the largest hole in world coordinates, shape (N, 3), or None."""
        main = largest_polygon(self.holes)
        if main is None:
            return None
        return self.to_world(np.asarray(main.exterior.coords)[:-1])

    def to_dict(self) -> dict:
        """JSON-ready dict of the wall (texture by name and seed, hole as vertex lists)."""
        return {
            "center": self.center.tolist(),
            "rotation": self.rotation.tolist(),
            "texture": self.texture.to_dict(),
            "hole": None if self.hole is None else polygon_to_list(self.hole),
        }

    @classmethod
    def from_dict(cls, data: dict) -> "Wall":
        """Inverse of :meth:`to_dict`; :class:`InvalidInputError` when a key is missing."""
        try:
            hole = data.get("hole")
            return cls(data["center"], data["rotation"], Texture.from_dict(data["texture"]),
                       None if hole is None else polygon_from_list(hole))
        except (KeyError, TypeError) as exc:
            raise InvalidInputError(f"wall dict needs center, rotation, texture: {exc}") from exc


def largest_polygon(polygons: Sequence[Polygon]) -> Polygon | None:
    """The polygon of largest area (the first of equals), or None for none."""
    polygons = list(polygons)
    if not polygons:
        return None
    return polygons[int(np.argmax([p.area for p in polygons]))]


@dataclass(eq=False)
class Scene:
    """A foreground wall with one or more gaps (or none), seen in front of a background wall.

    Parameters
    ----------
    foreground : Wall
        Near wall; its ``hole`` is the gap (a MultiPolygon for several).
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
    def gap_polygons(self) -> tuple[Polygon, ...]:
        """Every gap in foreground wall coordinates (u, v), metres (empty for a wall without a gap)."""
        return self.foreground.holes

    @property
    def gap_polygon(self) -> Polygon | None:
        """The main gap in foreground wall coordinates (u, v), metres: the largest on the wall."""
        return largest_polygon(self.foreground.holes)

    @property
    def gap_polygon_world(self) -> np.ndarray | None:
        """Main gap outline vertices in world coordinates, shape (N, 3)."""
        return self.foreground.hole_world()

    @property
    def gap_center_world(self) -> np.ndarray | None:
        """Centroid of the main gap in world coordinates, shape (3,)."""
        if self.gap_polygon is None:
            return None
        c = self.gap_polygon.centroid
        return self.foreground.to_world([[c.x, c.y]])[0]

    def to_dict(self) -> dict:
        """JSON-ready dict of the scene (both walls, shape name and seed)."""
        return {
            "shape": self.shape,
            "seed": self.seed,
            "foreground": self.foreground.to_dict(),
            "background": self.background.to_dict(),
        }

    @classmethod
    def from_dict(cls, data: dict) -> "Scene":
        """Inverse of :meth:`to_dict`; :class:`InvalidInputError` when a key is missing."""
        try:
            return cls(Wall.from_dict(data["foreground"]), Wall.from_dict(data["background"]),
                       shape=data.get("shape", "custom"), seed=data.get("seed"))
        except (KeyError, TypeError) as exc:
            raise InvalidInputError(f"scene dict needs 'foreground' and 'background': {exc}") from exc


def check_seed(seed) -> int:
    """Return `seed` as an ``int``; raise :class:`InvalidInputError` unless it is a non-negative integer."""
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
        raise InvalidInputError(f"seed must be a non-negative integer, got {seed!r}")
    return int(seed)


def child_seeds(seed: int, n: int) -> list[int]:
    """`n` independent integer seeds derived from `seed` (``SeedSequence.spawn``)."""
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
    seed = check_seed(seed)
    for name, val in (("z_foreground_m", z_foreground_m), ("z_background_m", z_background_m)):
        if not isinstance(val, (int, float, np.integer, np.floating)) or not (math.isfinite(val) and val > 0):
            raise InvalidInputError(f"{name} must be a positive number of metres, got {val!r}")
    if z_background_m <= z_foreground_m:
        raise InvalidInputError(
            f"z_background_m ({z_background_m}) must be larger than z_foreground_m ({z_foreground_m}): "
            "the background wall has to be behind the foreground wall"
        )
    center = check_pair(gap_center_m, "gap_center_m")
    shape_seed, fg_seed, bg_seed = child_seeds(seed, 3)
    if isinstance(shape, Polygon):
        hole = affinity.translate(check_polygon(shape, "shape"), *center)
        shape_name = "custom"
    else:
        shape_name = normalise_shape_name(shape)
        width, height = check_pair(gap_size_m, "gap_size_m")
        hole = affinity.translate(
            make_gap_shape(shape_name, width, height, rng=shape_seed, rotation_deg=rotation_deg), *center
        )
    fg = Wall.facing_camera(z_foreground_m, _as_texture(foreground_texture, fg_seed, "foreground_texture"),
                            hole=hole, tilt_deg=tilt_deg)
    bg = Wall.facing_camera(z_background_m, _as_texture(background_texture, bg_seed, "background_texture"),
                            tilt_deg=background_tilt_deg)
    return Scene(fg, bg, shape=shape_name, seed=seed)


def hole_image_outline(wall: Wall, polygon: Polygon, camera: PinholeCamera, pose: Pose) -> np.ndarray:
    """Pixel coordinates (N, 2) of the exterior vertices of `polygon` (on `wall`); NaN behind the camera."""
    pix, _ = camera.project(wall.to_world(np.asarray(polygon.exterior.coords)[:-1]), pose)
    return pix


def outline_in_image(pix: np.ndarray, camera: PinholeCamera, margin_px: float = 0.0) -> bool:
    """True if every point of `pix` (N, 2) is finite and inside the image, `margin_px` from its border."""
    if not np.all(np.isfinite(pix)):
        return False
    lo = margin_px - 0.5
    return bool(
        np.all(pix[:, 0] >= lo) and np.all(pix[:, 0] <= camera.width - 0.5 - margin_px)
        and np.all(pix[:, 1] >= lo) and np.all(pix[:, 1] <= camera.height - 0.5 - margin_px)
    )


def gap_image_outline(scene: Scene, camera: PinholeCamera, pose: Pose) -> np.ndarray:
    """Pixel coordinates (N, 2) of the main gap's outline vertices; NaN where a vertex is behind the camera."""
    if scene.gap_polygon is None:
        raise InvalidInputError("the scene has no gap (foreground.hole is None)")
    return hole_image_outline(scene.foreground, scene.gap_polygon, camera, pose)


def gap_in_view(scene: Scene, camera: PinholeCamera, pose: Pose, margin_px: float = 0.0) -> bool:
    """True if the whole main gap outline projects inside the image, `margin_px` away from its border."""
    return outline_in_image(gap_image_outline(scene, camera, pose), camera, margin_px)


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

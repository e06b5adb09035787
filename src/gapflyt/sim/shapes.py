"""Gap (hole) shapes as shapely polygons in wall coordinates.

Wall coordinates: ``u`` to the right, ``v`` up, metres, origin at the gap
centre. Every shape is built so that its axis-aligned bounding box is exactly
``width_m x height_m`` centred at the origin, then rotated by ``rotation_deg``
about the origin.
"""

from __future__ import annotations

import math

import numpy as np
import shapely
from shapely import affinity
from shapely.geometry import Polygon
from shapely.geometry.polygon import orient

from gapflyt.errors import InvalidInputError

#: Shapes of the default random scenes, which the detector was tuned on.
GAP_SHAPES = (
    "rectangle", "square", "circle", "ellipse", "triangle", "star", "l-shape",
    "hexagon", "blob", "trapezoid",
)
#: Non-convex and thin shapes held out from all tuning (the ``shift`` suite draws them).
HELD_OUT_SHAPES = ("crescent", "u-shape", "slot")
#: Every name :func:`make_gap_shape` accepts.
ALL_GAP_SHAPES = GAP_SHAPES + HELD_OUT_SHAPES
#: Height of a "slot" as a fraction of its width: a long, thin opening.
SLOT_ASPECT = 0.3

#: Vertices used for curved outlines; the polygon area is within 0.1 % of the curve's.
CURVE_VERTICES = 96


def as_rng(rng, default_seed: int = 0) -> np.random.Generator:
    """Generator from None (seed `default_seed`, reproducible), an int seed or a Generator."""
    if rng is None:
        return np.random.default_rng(default_seed)
    if isinstance(rng, np.random.Generator):
        return rng
    if isinstance(rng, (int, np.integer)) and not isinstance(rng, bool):
        if rng < 0:
            raise InvalidInputError(f"seed must be non-negative, got {rng}")
        return np.random.default_rng(int(rng))
    raise InvalidInputError(f"rng must be None, an int seed or a numpy Generator, got {type(rng).__name__}")


def normalise_shape_name(name) -> str:
    """Canonical name in :data:`GAP_SHAPES` of `name` (case, ``_`` and a few aliases forgiven)."""
    if not isinstance(name, str):
        raise InvalidInputError(f"shape name must be a string, got {type(name).__name__}")
    key = name.strip().lower().replace("_", "-").replace(" ", "-")
    key = {"l": "l-shape", "lshape": "l-shape", "rect": "rectangle", "u": "u-shape", "ushape": "u-shape"}.get(key, key)
    if key not in ALL_GAP_SHAPES:
        raise InvalidInputError(f"unknown gap shape {name!r}; valid shapes: {', '.join(ALL_GAP_SHAPES)}")
    return key


def _unit_outline(name: str, rng: np.random.Generator) -> np.ndarray:
    """Outline (N, 2) of the shape before fitting it to its bounding box."""
    t = np.linspace(0.0, 2.0 * np.pi, CURVE_VERTICES, endpoint=False)
    if name in ("rectangle", "square"):
        return np.array([[-1, -1], [1, -1], [1, 1], [-1, 1]], float)
    if name in ("circle", "ellipse"):
        return np.stack([np.cos(t), np.sin(t)], axis=1)
    if name == "triangle":  # apex up, base at the bottom
        return np.array([[-1, -1], [1, -1], [0, 1]], float)
    if name == "trapezoid":  # wide base, top 60 % as wide
        return np.array([[-1, -1], [1, -1], [0.6, 1], [-0.6, 1]], float)
    if name == "hexagon":  # pointy sides left and right
        a = np.arange(6) * np.pi / 3.0
        return np.stack([np.cos(a), np.sin(a)], axis=1)
    if name == "star":  # five points, inner radius 0.45, one point up
        a = np.pi / 2 + np.arange(10) * np.pi / 5.0
        r = np.where(np.arange(10) % 2 == 0, 1.0, 0.45)
        return np.stack([r * np.cos(a), r * np.sin(a)], axis=1)
    if name == "l-shape":  # arms 45 % of the box thick, notch at the top right
        k = 0.45 * 2 - 1
        return np.array([[-1, -1], [1, -1], [1, k], [k, k], [k, 1], [-1, 1]], float)
    if name == "u-shape":  # arms 30 % of the box wide, bottom bar 30 % of it high, open at the top
        k, b = 1 - 0.3 * 2, -1 + 0.3 * 2
        return np.array([[-1, -1], [1, -1], [1, 1], [k, 1], [k, b], [-k, b], [-k, 1], [-1, 1]], float)
    if name == "slot":  # a stadium: a rectangle with round ends
        half = np.linspace(-np.pi / 2, np.pi / 2, CURVE_VERTICES // 2)
        right = np.stack([1 - SLOT_ASPECT + SLOT_ASPECT * np.cos(half), SLOT_ASPECT * np.sin(half)], axis=1)
        return np.concatenate([right, -right])
    if name == "crescent":  # a disc less an offset disc: thin horns, concave inner edge
        outer = shapely.Point(0.0, 0.0).buffer(1.0, quad_segs=CURVE_VERTICES // 4)
        crescent = outer.difference(shapely.Point(0.5, 0.15).buffer(0.8, quad_segs=CURVE_VERTICES // 4))
        return np.asarray(crescent.exterior.coords)[:-1]
    if name == "blob":
        # A star-shaped curve r(θ) > 0 is always a simple polygon; keeping the
        # sum of the Fourier amplitudes below 0.5 keeps r in [0.5, 1.5].
        harmonics = np.arange(2, 6)
        amp = rng.uniform(0.0, 1.0, harmonics.size) / harmonics
        amp *= rng.uniform(0.2, 0.45) / amp.sum()
        phase = rng.uniform(0.0, 2.0 * np.pi, harmonics.size)
        r = 1.0 + (amp[:, None] * np.cos(harmonics[:, None] * t + phase[:, None])).sum(axis=0)
        return np.stack([r * np.cos(t), r * np.sin(t)], axis=1)
    raise AssertionError(name)  # pragma: no cover - names are validated first


def make_gap_shape(
    name: str, width_m: float, height_m: float, rng=None, rotation_deg: float = 0.0
) -> Polygon:
    """Gap outline centred at the origin in wall coordinates.

    Parameters
    ----------
    name : str
        One of :data:`ALL_GAP_SHAPES` (case-insensitive, ``_`` or ``-``).
        "square" and "circle" use ``min(width_m, height_m)`` for both sides;
        a "slot" is at most ``SLOT_ASPECT * width_m`` high.
    width_m, height_m : float
        Size of the bounding box before rotation, metres (> 0).
    rng : None, int or numpy.random.Generator
        Randomness for "blob" (None means seed 0, so results are reproducible).
    rotation_deg : float
        Counter-clockwise rotation about the origin (as seen facing the wall), degrees.

    Returns
    -------
    shapely.Polygon
        Valid simple polygon, counter-clockwise exterior, positive area.

    Raises
    ------
    InvalidInputError
        Unknown name, non-positive or non-finite size or rotation.
    """
    key = normalise_shape_name(name)
    for arg, val in (("width_m", width_m), ("height_m", height_m)):
        if not isinstance(val, (int, float, np.integer, np.floating)) or not math.isfinite(val) or val <= 0:
            raise InvalidInputError(f"{arg} must be a positive finite number of metres, got {val!r}")
    if not isinstance(rotation_deg, (int, float, np.integer, np.floating)) or not math.isfinite(rotation_deg):
        raise InvalidInputError(f"rotation_deg must be a finite number, got {rotation_deg!r}")
    gen = as_rng(rng)
    width_m, height_m = float(width_m), float(height_m)
    if key in ("square", "circle"):
        width_m = height_m = min(width_m, height_m)
    if key == "slot":
        height_m = min(height_m, SLOT_ASPECT * width_m)
    pts = _unit_outline(key, gen)
    lo, hi = pts.min(axis=0), pts.max(axis=0)
    pts = (pts - (lo + hi) / 2.0) / (hi - lo) * np.array([width_m, height_m])
    poly = orient(Polygon(pts), sign=1.0)
    if rotation_deg:
        poly = affinity.rotate(poly, float(rotation_deg), origin=(0.0, 0.0))
    return poly


def check_polygon(polygon, name: str = "hole") -> Polygon:
    """Return `polygon` if it is a valid shapely Polygon with positive area, else raise."""
    if not isinstance(polygon, Polygon):
        raise InvalidInputError(f"{name} must be a shapely Polygon, got {type(polygon).__name__}")
    if polygon.is_empty or not polygon.is_valid or polygon.area <= 0:
        reason = shapely.is_valid_reason(polygon) if not polygon.is_empty else "empty"
        raise InvalidInputError(f"{name} is not a valid polygon with positive area ({reason})")
    if not np.all(np.isfinite(np.asarray(polygon.exterior.coords))):
        raise InvalidInputError(f"{name} has non-finite coordinates")
    return polygon

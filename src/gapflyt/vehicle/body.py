"""The vehicle's clearance ellipsoid and its cross-section with a wall plane.

GapFlyt (Sec. III-B) models the quadrotor as an ellipsoid with semi-axes
``a, b, c``; its section with the wall plane is an ellipse. The body frame is
rotorpy's: x forward, y left, z up, origin at the centre of mass.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from shapely.geometry import Polygon

from gapflyt.errors import InvalidInputError

__all__ = ["ClearanceEllipsoid", "plane_section", "section_polygon"]

#: Vertices of the polygon that approximates an elliptic section.
SECTION_VERTICES = 48


@dataclass(frozen=True)
class ClearanceEllipsoid:
    """Ellipsoid that encloses the vehicle, in the body frame (x forward, y left, z up).

    Parameters
    ----------
    semi_axes_m : (float, float, float)
        Semi-axes along body x, y, z, metres (all > 0).
    """

    semi_axes_m: tuple[float, float, float]

    def __post_init__(self):
        axes = tuple(float(v) for v in self.semi_axes_m)
        if len(axes) != 3 or not all(math.isfinite(v) and v > 0 for v in axes):
            raise InvalidInputError(f"semi_axes_m must be three positive numbers of metres, got {self.semi_axes_m!r}")
        object.__setattr__(self, "semi_axes_m", axes)

    @classmethod
    def from_dimensions(cls, length_m: float, width_m: float, height_m: float) -> "ClearanceEllipsoid":
        """Ellipsoid through the faces of a ``length x width x height`` box (semi-axes = half sides)."""
        return cls((0.5 * length_m, 0.5 * width_m, 0.5 * height_m))

    @property
    def width_m(self) -> float:
        """Full lateral extent (body y), metres."""
        return 2.0 * self.semi_axes_m[1]

    @property
    def height_m(self) -> float:
        """Full vertical extent (body z), metres."""
        return 2.0 * self.semi_axes_m[2]

    @property
    def frontal_semi_axes_m(self) -> tuple[float, float]:
        """(half width, half height): semi-axes of a level body's section with a wall it faces, metres."""
        return (self.semi_axes_m[1], self.semi_axes_m[2])

    @property
    def reach_m(self) -> float:
        """Largest semi-axis: no point of the ellipsoid is farther from its centre, metres."""
        return max(self.semi_axes_m)

    def shape_matrix(self, rotation_world_body) -> np.ndarray:
        """``M`` (3, 3) with the ellipsoid ``{x : (x - c)^T M (x - c) <= 1}`` in world axes."""
        r = np.asarray(rotation_world_body, dtype=float)
        inv_sq = np.diag([1.0 / s**2 for s in self.semi_axes_m])
        return r @ inv_sq @ r.T


def plane_section(ellipsoid: ClearanceEllipsoid, center_world, rotation_world_body, plane_origin,
                  plane_axes) -> tuple[np.ndarray, np.ndarray] | None:
    """The ellipse in which the ellipsoid cuts a plane, in the plane's 2-D coordinates.

    With ``x = o + E s`` on the plane (``E`` the two in-plane unit axes) the
    inequality ``(x - c)^T M (x - c) <= 1`` becomes ``(s - s0)^T A (s - s0) <= r^2``
    with ``A = E^T M E``, ``s0 = -A^-1 E^T M (o - c)``.

    Parameters
    ----------
    ellipsoid : ClearanceEllipsoid
    center_world : array_like, shape (3,)
        Ellipsoid centre (the vehicle's centre of mass), metres.
    rotation_world_body : array_like, shape (3, 3)
        Body-to-world rotation.
    plane_origin : array_like, shape (3,)
        Origin of the plane coordinates, metres.
    plane_axes : array_like, shape (3, 2)
        Orthonormal in-plane axes (u, v) as columns.

    Returns
    -------
    (center, matrix) or None
        ``center`` (2,) in plane metres and ``matrix`` (2, 2) with the section
        ``{s : (s - center)^T matrix (s - center) <= 1}``; None when the
        ellipsoid does not reach the plane.
    """
    m = ellipsoid.shape_matrix(rotation_world_body)
    e = np.asarray(plane_axes, dtype=float)
    d = np.asarray(plane_origin, dtype=float) - np.asarray(center_world, dtype=float)
    a = e.T @ m @ e
    b = e.T @ m @ d
    s0 = -np.linalg.solve(a, b)
    r_sq = 1.0 - float(d @ m @ d) + float(b @ np.linalg.solve(a, b))
    if r_sq <= 0.0:
        return None
    return s0, a / r_sq


def section_polygon(center, matrix, n_vertices: int = SECTION_VERTICES) -> Polygon:
    """Polygon (``n_vertices`` corners on the curve) of the ellipse ``(s - center)^T matrix (s - center) <= 1``.

    The polygon circumscribes the curve (its edges' midpoints lie on the
    ellipse), so a judge that tests it against the gap never misses a touch;
    with 48 vertices its corners stand 0.2 % outside the ellipse.
    """
    evals, evecs = np.linalg.eigh(np.asarray(matrix, dtype=float))
    semi = 1.0 / np.sqrt(evals) / math.cos(math.pi / int(n_vertices))
    t = np.linspace(0.0, 2.0 * np.pi, int(n_vertices), endpoint=False)
    pts = np.asarray(center, dtype=float) + (np.stack([np.cos(t) * semi[0], np.sin(t) * semi[1]], axis=1) @ evecs.T)
    return Polygon(pts)

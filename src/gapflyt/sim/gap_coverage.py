"""The gap's outline in an image and the fraction of each pixel it covers.

The gap polygon lives on the foreground wall, which maps to the image by a
homography, so lines stay lines: its exact image outline is the projection
of its vertices. Its per-pixel coverage is integrated analytically along
image rows (exact horizontally, ``COVERAGE_SUBROWS`` sub-rows vertically)
and serves as the alpha that composites the background into the foreground.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import cv2
import numpy as np
from shapely.geometry import MultiPolygon, Polygon
from shapely.geometry.base import BaseGeometry

from gapflyt.errors import InvalidInputError
from gapflyt.geometry.camera import PinholeCamera, Pose
from gapflyt.sim.projection import (
    apply_homography,
    image_corners,
    inverse_depth_at,
    inverse_depth_coefficients,
    wall_homography,
)
from gapflyt.sim.scene import Scene

__all__ = ["CLIP_MARGIN_PX", "COVERAGE_SUBROWS", "FrameGeometry", "frame_geometry", "gap_masks_by_hole",
           "polygon_coverage"]

#: Sub-rows per pixel row when integrating the gap coverage.
COVERAGE_SUBROWS = 8
#: Pixels beyond the image border that the clipped gap outline may reach.
CLIP_MARGIN_PX = 2.0


def _polygons(geom: BaseGeometry) -> list[Polygon]:
    """The polygons of a shapely intersection result (empty, polygon, multi-polygon or collection)."""
    if geom.is_empty:
        return []
    if isinstance(geom, Polygon):
        return [geom]
    if isinstance(geom, MultiPolygon):
        return list(geom.geoms)
    return [g for part in getattr(geom, "geoms", []) for g in _polygons(part)]


@dataclass
class FrameGeometry:
    """Where the foreground wall and its gap fall in one frame.

    Attributes
    ----------
    fg_h : ndarray, shape (3, 3)
        Foreground wall ``(u, v)`` (metres) to pixels (:func:`wall_homography`).
    fg_inv_depth : ndarray, shape (3,)
        Foreground inverse-depth coefficients (:func:`inverse_depth_coefficients`).
    rings : list of ndarray, shape (N_i, 2)
        Gap outline rings in pixels, clipped to just beyond the image.
    ring_holes : list of int
        For each ring, the index into ``foreground.holes`` of the gap it outlines.
    bbox : (int, int, int, int) or None
        ``(y0, y1, x0, x1)`` (end exclusive) of the pixels the gap touches; None when none.
    coverage : ndarray of float32, shape (y1 - y0, x1 - x0), or None
        Fraction of each pixel of `bbox` covered by the gap (:func:`polygon_coverage`).
    """

    fg_h: np.ndarray
    fg_inv_depth: np.ndarray
    rings: list[np.ndarray]
    bbox: tuple[int, int, int, int] | None
    coverage: np.ndarray | None
    ring_holes: list[int] = field(default_factory=list)

    def hole_coverage(self, index: int) -> np.ndarray | None:
        """Coverage (over `bbox`) of the gap ``foreground.holes[index]`` alone; None when no gap is in view."""
        if self.bbox is None:
            return None
        rings = [r for r, owner in zip(self.rings, self.ring_holes) if owner == index]
        if not rings:
            return np.zeros((self.bbox[1] - self.bbox[0], self.bbox[3] - self.bbox[2]), np.float32)
        return polygon_coverage(rings, self.bbox)


def frame_geometry(scene: Scene, camera: PinholeCamera, pose: Pose) -> FrameGeometry:
    """Project the foreground wall and its gap into the frame of `camera` at `pose`.

    Parameters
    ----------
    scene : Scene
    camera : PinholeCamera
    pose : Pose

    Returns
    -------
    FrameGeometry

    Raises
    ------
    InvalidInputError
        If an argument has the wrong type, or the foreground wall does not
        cover the whole view (behind the camera or seen nearly edge-on).
    """
    if not isinstance(scene, Scene):
        raise InvalidInputError(f"scene must be a Scene, got {type(scene).__name__}")
    if not isinstance(camera, PinholeCamera):
        raise InvalidInputError(f"camera must be a PinholeCamera, got {type(camera).__name__}")
    if not isinstance(pose, Pose):
        raise InvalidInputError(f"pose must be a Pose, got {type(pose).__name__}")
    fg = scene.foreground
    coef = inverse_depth_coefficients(fg, camera, pose)
    corners = image_corners(camera, CLIP_MARGIN_PX)
    if np.any(inverse_depth_at(coef, corners) <= 1e-6):
        raise InvalidInputError(
            "the foreground wall does not cover the whole view: it is behind the camera or seen "
            "(nearly) edge-on; check the wall distance, tilt and the camera pose"
        )
    h = wall_homography(fg, camera, pose)
    rings: list[np.ndarray] = []
    ring_holes: list[int] = []
    bbox = coverage = None
    if fg.hole is not None:
        # Clip each hole to the part of the wall that the (slightly enlarged)
        # image shows, so projected coordinates stay small and finite.
        view = Polygon(apply_homography(np.linalg.inv(h), corners))
        for index, hole in enumerate(fg.holes):
            for poly in _polygons(hole.intersection(view)):
                for ring in (poly.exterior, *poly.interiors):
                    rings.append(apply_homography(h, np.asarray(ring.coords)[:-1]))
                    ring_holes.append(index)
        if rings:
            pts = np.concatenate(rings)
            x0 = max(0, int(math.floor(pts[:, 0].min() + 0.5)))
            x1 = min(camera.width, int(math.floor(pts[:, 0].max() + 0.5)) + 1)
            y0 = max(0, int(math.floor(pts[:, 1].min() + 0.5)))
            y1 = min(camera.height, int(math.floor(pts[:, 1].max() + 0.5)) + 1)
            if x1 > x0 and y1 > y0:
                bbox = (y0, y1, x0, x1)
                coverage = polygon_coverage(rings, bbox)
    return FrameGeometry(h, coef, rings, bbox, coverage, ring_holes)


def gap_masks_by_hole(scene: Scene, camera: PinholeCamera, pose: Pose, gap_mask: np.ndarray) -> tuple:
    """Split a rendered gap mask into one mask per gap of the foreground wall.

    Each pixel of `gap_mask` goes to the gap that covers most of it in the
    flat projection; pixels no gap covers there (the relief renderer shifts
    the outline by its parallax, and small sensors are supersampled) go to
    the nearest one. The masks partition `gap_mask`.

    Parameters
    ----------
    scene : Scene
    camera : PinholeCamera
    pose : Pose
    gap_mask : ndarray of bool, shape (H, W)
        The rendered opening G of all gaps together.

    Returns
    -------
    tuple of ndarray of bool, shape (H, W)
        One per ``scene.foreground.holes``, in that order (all False for a gap
        out of view); ``(gap_mask,)`` for a single gap, ``()`` for none.
    """
    holes = scene.foreground.holes
    if len(holes) <= 1:
        return (gap_mask,) if holes else ()
    geo = frame_geometry(scene, camera, pose)
    cover = np.zeros((len(holes), *camera.shape), np.float32)
    if geo.bbox is not None:
        y0, y1, x0, x1 = geo.bbox
        for i in range(len(holes)):
            cover[i, y0:y1, x0:x1] = geo.hole_coverage(i)
    owner = np.argmax(cover, axis=0)
    stray = gap_mask & (cover.max(axis=0) <= 0)
    if stray.any():
        dist = np.stack([cv2.distanceTransform((c < 0.5).astype(np.uint8), cv2.DIST_L2, 3) for c in cover])
        owner = np.where(stray, np.argmin(dist, axis=0), owner)
    return tuple(gap_mask & (owner == i) for i in range(len(holes)))


def polygon_coverage(rings, bbox, subrows: int = COVERAGE_SUBROWS) -> np.ndarray:
    """Fraction of each pixel covered by a polygon (even-odd rule over all rings).

    Parameters
    ----------
    rings : list of ndarray, shape (N_i, 2)
        Closed rings (last vertex not repeated) in pixel coordinates; pixel
        ``(col, row)`` covers ``[col - 0.5, col + 0.5] x [row - 0.5, row + 0.5]``.
    bbox : (y0, y1, x0, x1)
        Pixel rows ``y0:y1`` and columns ``x0:x1`` to compute.
    subrows : int
        Scan lines per pixel row; horizontally the coverage is exact.

    Returns
    -------
    coverage : ndarray of float32, shape (y1 - y0, x1 - x0)
    """
    y0, y1, x0, x1 = bbox
    n_rows, n_cols = y1 - y0, x1 - x0
    p = np.concatenate(rings)
    q = np.concatenate([np.roll(r, -1, axis=0) for r in rings])
    ys = y0 - 0.5 + (np.arange(n_rows * subrows) + 0.5) / subrows
    ya, yb = p[None, :, 1], q[None, :, 1]
    yy = ys[:, None]
    crosses = ((ya <= yy) & (yy < yb)) | ((yb <= yy) & (yy < ya))
    with np.errstate(divide="ignore", invalid="ignore"):
        x = p[None, :, 0] + (yy - ya) * (q[None, :, 0] - p[None, :, 0]) / (yb - ya)
    x = np.sort(np.where(crosses, x, np.inf), axis=1)
    if x.shape[1] % 2:  # an odd edge count still has an even number of crossings per row
        x = np.concatenate([x, np.full((x.shape[0], 1), np.inf)], axis=1)
    starts, ends = x[:, 0::2], x[:, 1::2]
    valid = np.isfinite(starts) & np.isfinite(ends)
    sub, _ = np.nonzero(valid)
    # Local column coordinates: pixel j covers [j, j + 1].
    a = np.clip(starts[valid] - (x0 - 0.5), 0.0, n_cols)
    b = np.clip(ends[valid] - (x0 - 0.5), 0.0, n_cols)
    keep = b > a
    a, b, row = a[keep], b[keep], sub[keep] // subrows
    ja = np.minimum(np.floor(a).astype(np.int64), n_cols - 1)
    jb = np.minimum(np.floor(b).astype(np.int64), n_cols - 1)
    direct = np.zeros(n_rows * n_cols, np.float64)
    diff = np.zeros(n_rows * (n_cols + 1), np.float64)
    same = ja == jb
    np.add.at(direct, row[same] * n_cols + ja[same], b[same] - a[same])
    d = ~same
    np.add.at(direct, row[d] * n_cols + ja[d], ja[d] + 1 - a[d])
    np.add.at(direct, row[d] * n_cols + jb[d], b[d] - jb[d])
    np.add.at(diff, row[d] * (n_cols + 1) + ja[d] + 1, 1.0)
    np.add.at(diff, row[d] * (n_cols + 1) + jb[d], -1.0)
    full = np.cumsum(diff.reshape(n_rows, n_cols + 1), axis=1)[:, :n_cols]
    cov = (direct.reshape(n_rows, n_cols) + full) / subrows
    return np.clip(cov, 0.0, 1.0).astype(np.float32)

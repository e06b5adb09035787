"""Geometric judgement of a flight: did the vehicle's ellipsoid cross the wall inside the gap?

The foreground wall is an infinite plane with a hole (the gap polygon, in wall
metres). While the vehicle's clearance ellipsoid cuts that plane, its section
(an ellipse, for the vehicle's attitude at that instant) must lie entirely
inside the gap polygon; the first section that does not is a collision. The
flight passes once the whole ellipsoid is beyond the plane. Reaching the
background wall is a failure too.
"""

from __future__ import annotations

import enum
import math
from dataclasses import dataclass

import numpy as np
import shapely
from shapely.geometry import Point, Polygon

from gapflyt.errors import InvalidInputError
from gapflyt.sim.scene import Scene
from gapflyt.vehicle.body import ClearanceEllipsoid, plane_section, section_polygon

__all__ = ["Crossing", "CrossingJudge", "section_clearance", "support_half_width"]


class Crossing(str, enum.Enum):
    """What the judge saw at a time step; the value says it in words."""

    APPROACHING = "in front of the foreground wall"
    IN_GAP = "crossing the wall plane inside the gap"
    PASSED = "passed through the gap"
    COLLIDED = "touched the foreground wall"
    REACHED_BACKGROUND = "reached the background wall"


def support_half_width(ellipsoid: ClearanceEllipsoid, rotation_world_body, direction) -> float:
    """Half the extent of the ellipsoid along the unit vector `direction`, metres.

    The support function of ``{x : x^T M x <= 1}`` is ``sqrt(d^T M^-1 d)``.
    """
    r = np.asarray(rotation_world_body, dtype=float)
    d_body = r.T @ np.asarray(direction, dtype=float)
    return float(math.sqrt(sum((s * di) ** 2 for s, di in zip(ellipsoid.semi_axes_m, d_body))))


def section_clearance(section: Polygon, gap: Polygon) -> float:
    """Clearance of a section inside the gap, metres; negative when it pokes out.

    Inside: the distance between the section and the gap outline. Outside (a
    collision): minus the largest distance by which a section vertex lies
    beyond the outline.
    """
    if gap.contains(section):
        return float(gap.exterior.distance(section)) if not gap.interiors else float(gap.boundary.distance(section))
    coords = np.asarray(section.exterior.coords)[:-1]
    outside = [gap.boundary.distance(Point(p)) for p in coords if not gap.covers(Point(p))]
    return -float(max(outside)) if outside else -0.0


@dataclass
class CrossingJudge:
    """Watches the vehicle's ellipsoid against the walls of a scene.

    Parameters
    ----------
    scene : Scene
        Its foreground hole is the gap; a scene without a gap has a solid wall.
    body : ClearanceEllipsoid

    Attributes
    ----------
    min_clearance_m : float
        Smallest clearance of any section so far (inf before the first one;
        negative after a collision).
    crossing_point_m : (float, float) or None
        Wall coordinates (u, v) where the centre crossed the plane.
    sections : list of shapely.Polygon
        Every section tested, wall coordinates (for plots).
    """

    scene: Scene
    body: ClearanceEllipsoid

    def __post_init__(self):
        if not isinstance(self.scene, Scene):
            raise InvalidInputError(f"scene must be a Scene, got {type(self.scene).__name__}")
        self.min_clearance_m = math.inf
        self.crossing_point_m: tuple[float, float] | None = None
        self.sections: list[Polygon] = []
        self._gap = self.scene.gap_polygon
        if self._gap is not None:
            shapely.prepare(self._gap)
        self._previous: np.ndarray | None = None
        self.status = Crossing.APPROACHING

    def _test(self, position: np.ndarray, rotation: np.ndarray) -> bool:
        """Test the section at one pose; False on contact with the wall."""
        fg = self.scene.foreground
        cut = plane_section(self.body, position, rotation, fg.center, fg.rotation[:, :2])
        if cut is None:
            return True
        poly = section_polygon(*cut)
        self.sections.append(poly)
        clearance = -math.inf if self._gap is None else section_clearance(poly, self._gap)
        self.min_clearance_m = min(self.min_clearance_m, clearance)
        return clearance >= 0.0

    def update(self, position, rotation_world_body) -> Crossing:
        """Judge the vehicle at a new pose (world metres, body-to-world rotation).

        Between two updates the centre is interpolated linearly, and the pose
        at which it crosses the wall plane (the widest section) is tested too.
        Once PASSED, COLLIDED or REACHED_BACKGROUND the status stays.
        """
        if self.status in (Crossing.PASSED, Crossing.COLLIDED, Crossing.REACHED_BACKGROUND):
            return self.status
        x = np.asarray(position, dtype=float)
        r = np.asarray(rotation_world_body, dtype=float)
        fg, bg = self.scene.foreground, self.scene.background
        dist = float((x - fg.center) @ fg.normal)  # > 0 on the vehicle's side
        reach = support_half_width(self.body, r, fg.normal)
        previous, self._previous = self._previous, x
        if previous is not None:
            d_prev = float((previous - fg.center) @ fg.normal)
            if d_prev > 0.0 >= dist:
                w = d_prev / (d_prev - dist)
                centre = previous + w * (x - previous)
                self.crossing_point_m = tuple(float(v) for v in fg.to_wall(centre)[0])
                if not self._test(centre, r):
                    self.status = Crossing.COLLIDED
                    return self.status
        if float((x - bg.center) @ bg.normal) <= support_half_width(self.body, r, bg.normal):
            self.status = Crossing.REACHED_BACKGROUND
        elif abs(dist) < reach:
            self.status = Crossing.IN_GAP if self._test(x, r) else Crossing.COLLIDED
        elif dist <= -reach:
            self.status = Crossing.PASSED
        return self.status

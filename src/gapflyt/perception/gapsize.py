"""Metric size of a detected gap from the scan's known translation.

TS²P alone gives the opening up to scale. During the scan the vehicle's
odometry knows how far the camera moved, so the flow magnitude on the
foreground wall gives its depth (paper Sec. V: "IMU data can be coupled with
the monocular camera to get a scale of the window"): for a camera translating
by ``T`` (camera frame) with no rotation, a point at depth ``Z`` moves by
``|(f_x T_x, f_y T_y)| / Z`` pixels. Averaged over the N scan frames,

    Z_F = mean_k |(f_x T_x,k, f_y T_y,k)| / median over the wall of the stacked flow magnitude,

and a pixel extent ``d`` on the wall is ``d Z_F / f`` metres.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from gapflyt._shared.validation import as_mask
from gapflyt.errors import InvalidInputError
from gapflyt.geometry.camera import PinholeCamera, Pose
from gapflyt.geometry.morphology import dilate
from gapflyt.track.safepoint import largest_inscribed_ellipse
from gapflyt.vehicle.body import ClearanceEllipsoid

__all__ = ["GapSize", "scan_translations", "wall_depth_from_scan", "metric_gap_size"]


@dataclass(frozen=True)
class GapSize:
    """Metric extent of a detected opening.

    Attributes
    ----------
    depth_m : float
        Depth of the foreground wall along the reference camera's optical axis, metres.
    width_m, height_m : float
        Extent of the opening along the image x and y axes, metres on the wall.
    fit_semi_axes_m : (float, float)
        (lateral, vertical) semi-axes of the largest ellipse with the vehicle's
        (margin-inflated) proportions that fits in the opening, metres.
    fit_center_px : (float, float)
        The safest point to aim at, (x, y) pixels in the reference frame:
        the centre of the largest ellipse of the vehicle's section grown by
        the same clearance on every side (the placement that maximises the
        smallest clearance).
    required_semi_axes_m : (float, float)
        The vehicle's section semi-axes plus the margin, metres.
    """

    depth_m: float
    width_m: float
    height_m: float
    fit_semi_axes_m: tuple[float, float]
    fit_center_px: tuple[float, float]
    required_semi_axes_m: tuple[float, float]

    @property
    def fits(self) -> bool:
        """Whether the vehicle (with the margin) fits through the opening."""
        return self.fit_semi_axes_m[0] >= self.required_semi_axes_m[0]

    @property
    def slack_m(self) -> float:
        """Lateral room left on each side of the inflated vehicle, metres (negative: does not fit)."""
        return self.fit_semi_axes_m[0] - self.required_semi_axes_m[0]

    def to_dict(self) -> dict:
        return {
            "depth_m": self.depth_m, "width_m": self.width_m, "height_m": self.height_m,
            "fit_semi_axes_m": list(self.fit_semi_axes_m), "fit_center_px": list(self.fit_center_px),
            "required_semi_axes_m": list(self.required_semi_axes_m), "fits": self.fits,
        }


def scan_translations(reference_pose: Pose, poses: Sequence[Pose]) -> np.ndarray:
    """Translation of each scan camera from the reference camera, in reference camera axes, shape (N, 3), metres."""
    if not isinstance(reference_pose, Pose) or not all(isinstance(p, Pose) for p in poses):
        raise InvalidInputError("reference_pose and poses must be Pose objects")
    return np.array([reference_pose.rotation.T @ (p.position - reference_pose.position) for p in poses]).reshape(-1, 3)


def wall_depth_from_scan(mean_flow_magnitude, opening, translations_camera, camera: PinholeCamera,
                         exclusion_fraction: float = 0.05) -> float:
    """Depth of the foreground wall from the stacked flow and the known scan translation.

    Parameters
    ----------
    mean_flow_magnitude : array_like of float, shape (H, W)
        Mean over the scan frames of the flow magnitude from the reference, pixels.
    opening : array_like of bool, shape (H, W)
        The detected opening; it and a band around it (where the flow smears
        across the depth edge) are left out of the wall.
    translations_camera : array_like, shape (N, 3)
        Camera translation of each scan frame from the reference, reference
        camera axes, metres (see :func:`scan_translations`).
    camera : PinholeCamera
    exclusion_fraction : float
        Width of the band around the opening left out, fraction of the image diagonal.

    Returns
    -------
    float
        Depth Z_F, metres.

    Raises
    ------
    InvalidInputError
        If the scan did not move sideways or no wall pixel is left.
    """
    mag = np.asarray(mean_flow_magnitude, dtype=np.float32)
    o = as_mask(opening, "opening", shape=mag.shape)
    t = np.asarray(translations_camera, dtype=float).reshape(-1, 3)
    image_motion = np.hypot(camera.fx * t[:, 0], camera.fy * t[:, 1])
    if t.shape[0] == 0 or float(image_motion.mean()) <= 0.0:
        raise InvalidInputError("the scan has no sideways translation: the wall's depth cannot be measured")
    radius = max(1, int(round(exclusion_fraction * math.hypot(*mag.shape))))
    wall = ~dilate(o, radius)
    values = mag[wall & np.isfinite(mag)]
    if values.size == 0:
        raise InvalidInputError("no wall pixels are left around the opening to measure the depth")
    flow_px = float(np.median(values))
    if flow_px <= 0.0:
        raise InvalidInputError("the wall shows no flow: the depth cannot be measured")
    return float(image_motion.mean() / flow_px)


def metric_gap_size(opening, depth_m: float, camera: PinholeCamera, body: ClearanceEllipsoid,
                    margin_m: float = 0.0) -> GapSize:
    """Width, height and the vehicle's fit of an opening seen on a wall at `depth_m`.

    Parameters
    ----------
    opening : array_like of bool, shape (H, W)
        Detected opening in the reference frame.
    depth_m : float
        Depth of the wall, metres (:func:`wall_depth_from_scan`).
    camera : PinholeCamera
        Square pixels are assumed for the fit (``fx == fy`` within 1 %).
    body : ClearanceEllipsoid
        The vehicle; its level section through the wall is ``b x c`` (body y, z semi-axes).
    margin_m : float
        Clearance required on every side, metres (>= 0).

    Returns
    -------
    GapSize
    """
    o = as_mask(opening, "opening")
    if not o.any():
        raise InvalidInputError("opening is empty: nothing to measure")
    if not (math.isfinite(depth_m) and depth_m > 0):
        raise InvalidInputError(f"depth_m must be a positive number of metres, got {depth_m!r}")
    if not (math.isfinite(margin_m) and margin_m >= 0):
        raise InvalidInputError(f"margin_m must be >= 0 metres, got {margin_m!r}")
    if abs(camera.fx - camera.fy) > 0.01 * camera.fx:
        raise InvalidInputError("metric_gap_size assumes square pixels (fx == fy)")
    ys, xs = np.nonzero(o)
    width = (xs.max() - xs.min() + 1) * depth_m / camera.fx
    height = (ys.max() - ys.min() + 1) * depth_m / camera.fy
    b, c = body.semi_axes_m[1], body.semi_axes_m[2]
    need = (b + margin_m, c + margin_m)
    fit = largest_inscribed_ellipse(o, axis_ratio=need[1] / need[0], max_tilt_deg=0.0)
    lateral = fit.semi_axes[0] * depth_m / camera.fx
    centre = fit.center
    # The section grown by the slack it leaves has other proportions; its
    # largest placement is the safest point (two rounds converge to < 1 px).
    for _ in range(2):
        slack = fit.semi_axes[0] * depth_m / camera.fx - b
        if slack <= 0:
            break
        fit = largest_inscribed_ellipse(o, axis_ratio=(c + slack) / (b + slack), max_tilt_deg=0.0)
        centre = fit.center
    return GapSize(
        depth_m=float(depth_m), width_m=float(width), height_m=float(height),
        fit_semi_axes_m=(float(lateral), float(lateral * need[1] / need[0])),
        fit_center_px=centre, required_semi_axes_m=need,
    )

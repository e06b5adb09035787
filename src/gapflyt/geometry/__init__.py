"""Geometry under every other layer: the pinhole camera and poses, binary morphology.

``camera``      :class:`PinholeCamera` (intrinsics, projection) and :class:`Pose` (camera-to-world)
``morphology``  circular structuring elements, dilation, erosion, hole filling, signed distance
"""

from gapflyt.geometry.camera import (
    PinholeCamera,
    Pose,
    check_rotation,
    rotation_about_axis,
)

__all__ = ["PinholeCamera", "Pose", "check_rotation", "rotation_about_axis"]

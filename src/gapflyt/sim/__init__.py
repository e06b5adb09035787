"""Scene renderer with exact ground truth for active-scan gap detection.

A scene is a textured foreground wall with a hole (the gap) in front of a
textured background wall. :func:`render` draws it from a :class:`Pose` of a
:class:`PinholeCamera` in a few milliseconds, with the exact gap mask, depth
and (:func:`true_flow`) optical flow. :func:`scan_poses` and
:func:`render_scan` produce the paper's active scan, :func:`write_scene_files`
stores it.

Frames: world W right-handed, z up, metres; camera frame OpenCV (x right,
y down, z forward); images (H, W, 3) uint8 RGB.
"""

# The camera model lives in gapflyt.geometry; re-exported here because every scene is seen through it.
from gapflyt.geometry.camera import (
    PinholeCamera,
    Pose,
    check_rotation,
    rotation_about_axis,
)
from gapflyt.sim.dynamics import CONTROL_ABSTRACTIONS, R_WORLD_FROM_SIM, Quadrotor
from gapflyt.sim.io import SceneFiles, load_scene_files, write_scene_files
from gapflyt.sim.relief import Relief
from gapflyt.sim.render import (
    Effects,
    RenderedFrame,
    apply_effects,
    inverse_depth_coefficients,
    polygon_coverage,
    render,
    true_flow,
    wall_homography,
)
from gapflyt.sim.scan import DIAGONAL_XZ, reference_index, render_scan, scan_poses
from gapflyt.sim.scene import (
    RANDOM_SCENE_TEXTURES,
    Scene,
    Wall,
    check_gap_in_view,
    gap_image_outline,
    gap_in_view,
    make_scene,
    random_scene,
)
from gapflyt.sim.sensors import OnboardCamera
from gapflyt.sim.shapes import GAP_SHAPES, make_gap_shape
from gapflyt.sim.textures import (
    PHOTO_TEXTURES,
    PROCEDURAL_TEXTURES,
    TEXTURES,
    Texture,
    load_texture,
)

__all__ = [
    "CONTROL_ABSTRACTIONS", "OnboardCamera", "Quadrotor", "R_WORLD_FROM_SIM",
    "DIAGONAL_XZ", "GAP_SHAPES", "PHOTO_TEXTURES", "PROCEDURAL_TEXTURES", "RANDOM_SCENE_TEXTURES",
    "Relief", "TEXTURES", "Effects", "PinholeCamera", "Pose", "RenderedFrame", "Scene", "SceneFiles", "Texture",
    "Wall", "apply_effects", "check_gap_in_view", "check_rotation", "gap_image_outline", "gap_in_view",
    "inverse_depth_coefficients", "load_scene_files", "load_texture", "make_gap_shape", "make_scene",
    "polygon_coverage", "random_scene", "reference_index", "render", "render_scan", "rotation_about_axis",
    "scan_poses", "true_flow", "wall_homography", "write_scene_files",
]

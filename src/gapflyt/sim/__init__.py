"""Scene renderer with exact ground truth for active-scan gap detection.

A scene is a textured foreground wall with a hole (the gap; several, or
none, are allowed) in front of a textured background wall. :func:`render` draws it from a :class:`Pose` of a
:class:`PinholeCamera` with the exact gap mask, depth and (:func:`true_flow`)
optical flow. :func:`scan_poses` and :func:`render_scan` produce an active
scan, :func:`simulate_scan` the paper's, :func:`write_scene_files` stores it;
:func:`random_scene` draws seeded scenes for the benchmarks, and
:func:`render_shift_scan` the ``shift`` suite's trials under settings the
detector was never tuned on.

Modules, bottom up: ``shapes``, ``textures``, ``scene`` (walls and gaps),
``projection`` (wall homography, closed-form depth), ``gap_coverage``,
``texturing``, ``relief``, ``render``, ``scan``, ``random_scenes``, ``shift``,
``approach``, ``flight``, ``io``, ``oracle``; the vehicle's ``dynamics``,
``sensors`` and ``judge`` sit on top of them.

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
from gapflyt.sim.gap_coverage import polygon_coverage
from gapflyt.sim.io import SceneFiles, load_scene_files, write_scene_files
from gapflyt.sim.projection import inverse_depth_coefficients, wall_homography
from gapflyt.sim.random_scenes import random_scene
from gapflyt.sim.relief import Relief
from gapflyt.sim.render import Effects, RenderedFrame, apply_effects, render, true_flow
from gapflyt.sim.scan import DIAGONAL_XZ, reference_index, render_scan, scan_camera, scan_poses, simulate_scan
from gapflyt.sim.scene import (
    Scene,
    Wall,
    check_gap_in_view,
    gap_image_outline,
    gap_in_view,
    make_scene,
)
from gapflyt.sim.sensors import OnboardCamera
from gapflyt.sim.settings import SimulationSettings
from gapflyt.sim.shapes import GAP_SHAPES, make_gap_shape
from gapflyt.sim.shift import ShiftScan, ShiftSettings, draw_shift_settings, render_shift_scan
from gapflyt.sim.textures import (
    HELD_OUT_TEXTURES,
    LOW_SIGNAL_TEXTURES,
    PHOTO_TEXTURES,
    PROCEDURAL_TEXTURES,
    RANDOM_SCENE_TEXTURES,
    TEXTURES,
    TUNING_TEXTURES,
    Texture,
    load_texture,
)

__all__ = [
    "HELD_OUT_TEXTURES", "LOW_SIGNAL_TEXTURES", "ShiftScan", "ShiftSettings", "TUNING_TEXTURES",
    "draw_shift_settings", "render_shift_scan",
    "CONTROL_ABSTRACTIONS", "OnboardCamera", "SimulationSettings", "Quadrotor", "R_WORLD_FROM_SIM",
    "DIAGONAL_XZ", "GAP_SHAPES", "PHOTO_TEXTURES", "PROCEDURAL_TEXTURES", "RANDOM_SCENE_TEXTURES",
    "Relief", "TEXTURES", "Effects", "PinholeCamera", "Pose", "RenderedFrame", "Scene", "SceneFiles", "Texture",
    "Wall", "apply_effects", "check_gap_in_view", "check_rotation", "gap_image_outline", "gap_in_view",
    "inverse_depth_coefficients", "load_scene_files", "load_texture", "make_gap_shape", "make_scene",
    "polygon_coverage", "random_scene", "reference_index", "render", "render_scan", "rotation_about_axis",
    "scan_camera", "scan_poses", "simulate_scan", "true_flow", "wall_homography", "write_scene_files",
]

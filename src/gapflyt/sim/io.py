"""Scene files: the frames of a scan, the ground-truth gap mask and a JSON description.

Layout of a scene directory::

    frame_00.png ... frame_NN.png   RGB frames of the scan
    gt_mask.png                     ground-truth opening G of the reference frame (255 inside)
    scene.json                      scene, camera, poses, seed, reference index
"""

from __future__ import annotations

import json
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path

import cv2
import numpy as np

from gapflyt._shared.jsonio import write_json
from gapflyt._shared.outputs import check_output_folder, remove_stale, write_png
from gapflyt.errors import InvalidInputError
from gapflyt.geometry.camera import PinholeCamera, Pose
from gapflyt.sim.render import RenderedFrame, render
from gapflyt.sim.scene import Scene, polygon_to_list

SCENE_JSON = "scene.json"
GT_MASK_PNG = "gt_mask.png"
FORMAT_VERSION = 1


def frame_name(index: int) -> str:
    """File name of scan frame `index`, e.g. ``frame_00.png``."""
    return f"frame_{index:02d}.png"


@dataclass
class SceneFiles:
    """Contents of a scene directory, as returned by :func:`load_scene_files`.

    Attributes
    ----------
    scene : Scene
    camera : PinholeCamera
    frames : list of ndarray of uint8, shape (H, W, 3)
        RGB frames.
    poses : list of Pose
    gt_mask : ndarray of bool, shape (H, W)
    reference_index : int
    seed : int
    metadata : dict
        The whole parsed ``scene.json``.
    """

    scene: Scene
    camera: PinholeCamera
    frames: list[np.ndarray]
    poses: list[Pose]
    gt_mask: np.ndarray
    reference_index: int
    seed: int
    metadata: dict = field(default_factory=dict)

    @property
    def reference_frame(self) -> np.ndarray:
        """The reference frame's image."""
        return self.frames[self.reference_index]


def _remove_stale_frames(out: Path, n_frames: int) -> None:
    """Remove the frames of an earlier, longer scan in `out`, so the folder holds this scan only."""
    for path in out.glob("frame_*.png"):
        index = path.stem.removeprefix("frame_")
        if not index.isdigit() or int(index) >= n_frames:
            remove_stale(path)


def _read_png(path: Path, color: bool) -> np.ndarray:
    img = cv2.imread(str(path), cv2.IMREAD_COLOR if color else cv2.IMREAD_GRAYSCALE)
    if img is None:
        raise InvalidInputError(f"could not read image {path}")
    return cv2.cvtColor(img, cv2.COLOR_BGR2RGB) if color else img


def write_scene_files(out_dir, scene: Scene, camera: PinholeCamera, frames: Sequence, poses: Sequence[Pose],
                      reference_index: int, seed: int) -> Path:
    """Write a rendered scan to `out_dir` (created if needed).

    Parameters
    ----------
    out_dir : str or path
    scene : Scene
        Textures must be named (see :meth:`Texture.to_dict`).
    camera : PinholeCamera
    frames : sequence of RenderedFrame or (H, W, 3) uint8 arrays
    poses : sequence of Pose
        One per frame.
    reference_index : int
        Frame whose gap mask becomes ``gt_mask.png``.
    seed : int
        Seed the scan was rendered with (stored for reproduction).

    Returns
    -------
    Path
        `out_dir`.

    Notes
    -----
    Every file is written atomically; ``scene.json`` goes last, after the
    frames of an earlier scan in `out_dir` beyond this one's count have been
    removed, so the folder never mixes two scans.
    """
    check_output_folder(out_dir, "scene folder")
    frames, poses = list(frames), list(poses)
    if not frames:
        raise InvalidInputError("frames is empty")
    if len(frames) != len(poses):
        raise InvalidInputError(f"got {len(frames)} frames but {len(poses)} poses; they must match")
    if not isinstance(reference_index, (int, np.integer)) or not 0 <= reference_index < len(frames):
        raise InvalidInputError(f"reference_index must be in 0..{len(frames) - 1}, got {reference_index!r}")
    images = [f.image if isinstance(f, RenderedFrame) else np.asarray(f) for f in frames]
    for i, img in enumerate(images):
        if img.dtype != np.uint8 or img.shape != (camera.height, camera.width, 3):
            raise InvalidInputError(
                f"frame {i} must be uint8 of shape {(camera.height, camera.width, 3)}, got {img.dtype} {img.shape}"
            )
    ref = frames[reference_index]
    gt = ref.gap_mask if isinstance(ref, RenderedFrame) else render(scene, camera, poses[reference_index]).gap_mask
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    # The old description goes first: a folder without scene.json is no scene, never a mixed one.
    remove_stale(out / SCENE_JSON)
    _remove_stale_frames(out, len(images))
    for i, img in enumerate(images):
        write_png(out / frame_name(i), img)
    write_png(out / GT_MASK_PNG, gt.astype(bool))
    ref_pose = poses[reference_index]
    depth_of = lambda wall: float(ref_pose.world_to_camera(wall.center)[0, 2])  # noqa: E731
    meta = {
        "format_version": FORMAT_VERSION,
        "shape": scene.shape,
        "z_foreground_m": depth_of(scene.foreground),
        "z_background_m": depth_of(scene.background),
        "gap_polygon_m": None if scene.gap_polygon is None else polygon_to_list(scene.gap_polygon),
        "gap_polygon_world_m": None if scene.gap_polygon is None else scene.gap_polygon_world.tolist(),
        "gap_area_px": int(gt.sum()),
        "foreground_texture": scene.foreground.texture.to_dict(),
        "background_texture": scene.background.texture.to_dict(),
        "scene": scene.to_dict(),
        "camera": camera.to_dict(),
        "intrinsics_K": camera.K.tolist(),
        "poses": [p.to_dict() for p in poses],
        "seed": int(seed),
        "reference_index": int(reference_index),
        "frames": [frame_name(i) for i in range(len(images))],
        "gt_mask": GT_MASK_PNG,
    }
    write_json(out / SCENE_JSON, meta, indent=1)
    return out


def load_scene_files(directory) -> SceneFiles:
    """Read a directory written by :func:`write_scene_files`."""
    d = Path(directory)
    path = d / SCENE_JSON
    if not path.is_file():
        raise InvalidInputError(f"{d} is not a scene directory: {SCENE_JSON} is missing")
    try:
        meta = json.loads(path.read_text())
    except json.JSONDecodeError as exc:
        raise InvalidInputError(f"{path} is not valid JSON: {exc}") from exc
    try:
        frames = [_read_png(d / name, color=True) for name in meta["frames"]]
        gt = _read_png(d / meta.get("gt_mask", GT_MASK_PNG), color=False) > 127
        return SceneFiles(
            scene=Scene.from_dict(meta["scene"]),
            camera=PinholeCamera.from_dict(meta["camera"]),
            frames=frames,
            poses=[Pose.from_dict(p) for p in meta["poses"]],
            gt_mask=gt,
            reference_index=int(meta["reference_index"]),
            seed=int(meta["seed"]),
            metadata=meta,
        )
    except KeyError as exc:
        raise InvalidInputError(f"{path} lacks the field {exc}") from exc

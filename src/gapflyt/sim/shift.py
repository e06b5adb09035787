"""The ``shift`` suite: seeded scans under renderer settings the detector was never tuned on.

The default detection benchmark draws every scene from one narrow family
(tuning textures, the paper's diagonal scan with the reference in the
middle, one gap fully in view, a fixed camera). Each ``shift`` trial draws,
from its seed alone, settings outside that family:

* walls in textures held out from all tuning
  (:data:`~gapflyt.sim.textures.HELD_OUT_TEXTURES`), and behind the gap, in a
  quarter of the trials, a low-texture or dark one
  (:data:`~gapflyt.sim.textures.LOW_SIGNAL_TEXTURES`);
* gap shapes of the default family and the held-out non-convex and thin ones
  (:data:`~gapflyt.sim.shapes.HELD_OUT_SHAPES`), small and far gaps, walls
  with two or three gaps, gaps cut by the image border and walls with none;
* N from 1 to 8 scan frames with the reference first, last or in the middle,
  a scan direction anywhere in the image plane, focal lengths of 250–450 px
  (at 576 px width), forward drift and small rotations during the scan;
* grayscale or colour frames, JPEG compression, exposure changes between
  frames, blur and noise.

Seed split
----------
Tune on :data:`SHIFT_TUNING_SEEDS` (0–149); report on
:data:`SHIFT_REPORT_SEEDS` (1000–1149), the seeds BENCHMARKS.md quotes.
Nothing in the suite depends on which split a seed is in: the split is a
promise of the people tuning the detector.

Expected answers
----------------
``gap``
    One to three gaps fully in view from every stop; the main gap is the one
    the vehicle fits through best in the reference frame (the largest
    inscribed vehicle ellipse, as detection ranks its openings; ties go to
    the larger area). A long slot can cover more pixels than a round gap
    that the vehicle fits through better: by area alone the detector's
    right choice would be scored as a wrong opening.
``partial``
    One gap that the reference frame's border cuts (the right answer is
    "no gap" or an opening inside that gap).
``none``
    A wall without a gap.

The pixel sizes below are fractions of the image width, so a trial is the
same scene at every resolution.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass

import cv2
import numpy as np
from shapely import affinity
from shapely.geometry import Polygon, box

from gapflyt._shared.validation import check_integer
from gapflyt.constants import IMAGE_HEIGHT_PX, IMAGE_WIDTH_PX
from gapflyt.errors import InvalidInputError
from gapflyt.geometry.camera import PinholeCamera, Pose
from gapflyt.sim.projection import apply_homography, wall_homography
from gapflyt.sim.render import Effects, render
from gapflyt.sim.scan import scan_poses
from gapflyt.sim.scene import Scene, check_seed, child_seeds, hole_image_outline, make_scene, outline_in_image
from gapflyt.sim.shapes import ALL_GAP_SHAPES, make_gap_shape
from gapflyt.sim.textures import HELD_OUT_TEXTURES, LOW_SIGNAL_TEXTURES
from gapflyt.track.safepoint import largest_inscribed_ellipse

__all__ = [
    "BORDER_SIDES", "REFERENCE_POSITIONS", "SHIFT_EXPECT_WEIGHTS", "SHIFT_REPORT_SEEDS", "SHIFT_TUNING_SEEDS",
    "ShiftScan", "ShiftSettings", "draw_shift_settings", "gaps_touching_border", "main_gap_of", "render_shift_scan",
    "shift_suite_record",
]

#: Seeds to tune on.
SHIFT_TUNING_SEEDS = range(0, 150)
#: Seeds to report (BENCHMARKS.md quotes these); never tune on them.
SHIFT_REPORT_SEEDS = range(1000, 1150)
#: Share of the trials with each expected answer.
SHIFT_EXPECT_WEIGHTS = {"gap": 0.76, "partial": 0.12, "none": 0.12}
#: Where the reference frame sits in the scan.
REFERENCE_POSITIONS = ("first", "middle", "last")
#: Image borders a ``partial`` trial's gap may run out of.
BORDER_SIDES = ("left", "right", "top", "bottom")

#: Focal length range, pixels at the default image width (hfov 65–98°).
FOCAL_RANGE_PX = (250.0, 450.0)
#: Largest scan length N.
MAX_SCAN_FRAMES = 8
#: Foreground image motion per scan step at the image centre, fraction of the
#: image width, by N (1, 2, more); the whole scan stays below ``MAX_SCAN_MOTION``.
STEP_MOTION_RANGE = {1: (0.014, 0.06), 2: (0.009, 0.05), 3: (0.005, 0.035)}
MAX_SCAN_MOTION = 0.1
#: Foreground wall distance, metres, and background distance as a multiple of it.
FOREGROUND_RANGE_M = (1.2, 3.5)
FAR_FOREGROUND_RANGE_M = (3.0, 4.5)
BACKGROUND_RATIO_RANGE = (1.5, 3.0)
#: Gap width in the reference image, fraction of the image width: ordinary,
#: small and far, and each of several gaps.
GAP_WIDTH_RANGE = (0.15, 0.42)
SMALL_GAP_WIDTH_RANGE = (0.06, 0.12)
MULTI_GAP_WIDTH_RANGE = (0.1, 0.26)
#: Height over width of a gap's bounding box.
GAP_ASPECT_RANGE = (0.6, 1.4)
#: Smallest distance of a fully visible gap from the image border, and between two gaps, fraction of the width.
BORDER_MARGIN = 0.015
GAP_SEPARATION = 0.03
#: Share of the cut gap's extent (across the border) that stays in view in ``partial`` trials.
VISIBLE_SHARE_RANGE = (0.35, 0.75)
#: Smallest area of the cut gap's visible part, fraction of the image area.
MIN_PARTIAL_AREA = 0.004
#: Wall tilts, degrees (about the vertical, then the horizontal axis).
FOREGROUND_TILT_DEG = 6.0
BACKGROUND_TILT_DEG = 10.0
#: In-plane gap rotation range, degrees.
GAP_ROTATION_DEG = 30.0
#: Probabilities and ranges of the disturbances.
P_SMALL_GAP, P_SEVERAL_GAPS, P_LOW_SIGNAL_BACKGROUND = 0.2, 0.25, 0.25
P_DRIFT, DRIFT_RANGE = 0.4, (0.1, 0.5)  # forward motion per step, as a share of the step
P_ROTATION, ROTATION_RANGE_DEG = 0.4, (0.05, 0.3)  # largest rotation about each axis at a stop
P_GRAY, P_JPEG, JPEG_QUALITY_RANGE = 0.3, 0.4, (50, 95)
P_EXPOSURE, EXPOSURE_RANGE = 0.4, (0.03, 0.12)  # largest relative gain change of a frame
P_BLUR, BLUR_RANGE = 0.3, (0.5, 1.5)  # Gaussian sigma, pixels at the default width
NOISE_RANGE = (0.5, 5.0)  # grey levels

_PLACEMENT_ATTEMPTS = 300
_ATTEMPTS_PER_SHRINK = 30
_SHRINK_FACTOR = 0.9


@dataclass(frozen=True)
class ShiftSettings:
    """Everything one shift trial draws from its seed (JSON-ready through :meth:`to_dict`).

    Attributes
    ----------
    seed : int
    expect : {"gap", "partial", "none"}
    shapes : tuple of str
        Shape of each gap (empty for ``none``).
    gap_widths : tuple of float
        Width of each gap's bounding box in the reference image, fraction of the image width.
    foreground_texture, background_texture : str
    z_foreground_m, z_background_m : float
    tilt_deg, background_tilt_deg : (float, float)
    focal_px : float
        Focal length at the default image width, pixels.
    n_frames : int
        N, frames besides the reference.
    reference : {"first", "middle", "last"}
    ref_index : int
    step_m : float
    direction_deg : float
        Scan direction in the image plane, degrees counter-clockwise from image right.
    drift : float
        Forward motion per step as a share of the step (negative: backwards).
    rotation_deg : float
        Largest rotation about each axis at a stop, degrees.
    gray : bool
    jpeg_quality : int or None
    exposure_change : float
        Largest relative gain change of a frame against the reference.
    blur_sigma : float
        Gaussian blur sigma, fraction of the image width.
    noise_sigma : float
        Additive noise, grey levels.
    border : str or None
        The border a ``partial`` trial's gap runs out of.
    """

    seed: int
    expect: str
    shapes: tuple
    gap_widths: tuple
    foreground_texture: str
    background_texture: str
    z_foreground_m: float
    z_background_m: float
    tilt_deg: tuple
    background_tilt_deg: tuple
    focal_px: float
    n_frames: int
    reference: str
    ref_index: int
    step_m: float
    direction_deg: float
    drift: float
    rotation_deg: float
    gray: bool
    jpeg_quality: int | None
    exposure_change: float
    blur_sigma: float
    noise_sigma: float
    border: str | None

    def to_dict(self) -> dict:
        """JSON-ready dict of the settings."""
        return {k: list(v) if isinstance(v, tuple) else v for k, v in asdict(self).items()}


def _rng(seed: int) -> np.random.Generator:
    # A suite-specific stream: shift seed s and random_scene seed s draw unrelated numbers.
    return np.random.default_rng(np.random.SeedSequence([seed, 0x5817]))


def _draw_gaps(rng: np.random.Generator, expect: str) -> tuple[tuple, tuple, bool]:
    """Shapes and reference-image widths of the gaps, and whether they are small and far."""
    if expect == "none":
        return (), (), False
    count = 1
    if expect == "gap" and rng.random() < P_SEVERAL_GAPS:
        count = int(rng.integers(2, 4))
    # A cut gap is never small: too little of it would stay in view.
    small = count == 1 and rng.random() < P_SMALL_GAP and expect == "gap"
    width_range = MULTI_GAP_WIDTH_RANGE if count > 1 else SMALL_GAP_WIDTH_RANGE if small else GAP_WIDTH_RANGE
    shapes = tuple(str(ALL_GAP_SHAPES[int(i)]) for i in rng.integers(len(ALL_GAP_SHAPES), size=count))
    widths = tuple(float(w) for w in rng.uniform(*width_range, size=count))
    return shapes, widths, small


def _draw_textures(rng: np.random.Generator) -> tuple[str, str]:
    fg = str(HELD_OUT_TEXTURES[int(rng.integers(len(HELD_OUT_TEXTURES)))])
    if rng.random() < P_LOW_SIGNAL_BACKGROUND:
        return fg, str(LOW_SIGNAL_TEXTURES[int(rng.integers(len(LOW_SIGNAL_TEXTURES)))])
    others = [t for t in HELD_OUT_TEXTURES if t != fg]
    return fg, str(others[int(rng.integers(len(others)))])


def _draw_scan(rng: np.random.Generator, focal_px: float, z_fg: float) -> dict:
    n = int(rng.integers(1, MAX_SCAN_FRAMES + 1))
    reference = str(REFERENCE_POSITIONS[int(rng.integers(3))])
    ref_index = {"first": 0, "middle": n // 2, "last": n}[reference]
    lo, hi = STEP_MOTION_RANGE[min(n, 3)]
    motion = float(rng.uniform(lo, min(hi, MAX_SCAN_MOTION / n)))
    return {
        "n_frames": n, "reference": reference, "ref_index": ref_index,
        "step_m": motion * IMAGE_WIDTH_PX * z_fg / focal_px,
        "direction_deg": float(rng.uniform(0.0, 180.0)),
        "drift": float(rng.uniform(*DRIFT_RANGE) * rng.choice([-1.0, 1.0])) if rng.random() < P_DRIFT else 0.0,
        "rotation_deg": float(rng.uniform(*ROTATION_RANGE_DEG)) if rng.random() < P_ROTATION else 0.0,
    }


def _draw_image_effects(rng: np.random.Generator) -> dict:
    return {
        "gray": bool(rng.random() < P_GRAY),
        "jpeg_quality": int(rng.integers(JPEG_QUALITY_RANGE[0], JPEG_QUALITY_RANGE[1] + 1))
        if rng.random() < P_JPEG else None,
        "exposure_change": float(rng.uniform(*EXPOSURE_RANGE)) if rng.random() < P_EXPOSURE else 0.0,
        "blur_sigma": float(rng.uniform(*BLUR_RANGE)) / IMAGE_WIDTH_PX if rng.random() < P_BLUR else 0.0,
        "noise_sigma": float(rng.uniform(*NOISE_RANGE)),
    }


def draw_shift_settings(seed: int) -> ShiftSettings:
    """The settings of shift trial `seed`, drawn in a fixed order from that seed alone.

    Parameters
    ----------
    seed : int
        Non-negative (see :data:`SHIFT_TUNING_SEEDS`, :data:`SHIFT_REPORT_SEEDS`).

    Returns
    -------
    ShiftSettings
    """
    seed = check_seed(seed)
    rng = _rng(seed)
    names = list(SHIFT_EXPECT_WEIGHTS)
    expect = str(names[int(rng.choice(len(names), p=list(SHIFT_EXPECT_WEIGHTS.values())))])
    shapes, widths, small = _draw_gaps(rng, expect)
    fg_tex, bg_tex = _draw_textures(rng)
    z_fg = float(rng.uniform(*(FAR_FOREGROUND_RANGE_M if small else FOREGROUND_RANGE_M)))
    z_bg = z_fg * float(rng.uniform(*BACKGROUND_RATIO_RANGE))
    tilt = tuple(float(t) for t in rng.uniform(-FOREGROUND_TILT_DEG, FOREGROUND_TILT_DEG, 2))
    bg_tilt = tuple(float(t) for t in rng.uniform(-BACKGROUND_TILT_DEG, BACKGROUND_TILT_DEG, 2))
    focal = float(rng.uniform(*FOCAL_RANGE_PX))
    scan = _draw_scan(rng, focal, z_fg)
    effects = _draw_image_effects(rng)
    border = str(BORDER_SIDES[int(rng.integers(4))]) if expect == "partial" else None
    return ShiftSettings(seed, expect, shapes, widths, fg_tex, bg_tex, z_fg, z_bg, tilt, bg_tilt, focal, **scan,
                         **effects, border=border)


def shift_camera(settings: ShiftSettings, width: int = IMAGE_WIDTH_PX, height: int = IMAGE_HEIGHT_PX
                 ) -> PinholeCamera:
    """The trial's camera at `width` × `height`: its focal length scales with the width."""
    width = check_integer(width, "width", minimum=1)
    height = check_integer(height, "height", minimum=1)
    f = settings.focal_px * width / IMAGE_WIDTH_PX
    return PinholeCamera(width, height, f, f, (width - 1) / 2.0, (height - 1) / 2.0)


def shift_poses(settings: ShiftSettings, rng: np.random.Generator) -> list[Pose]:
    """Scan stops: along the drawn direction, with forward drift and a small random rotation at each stop."""
    a = math.radians(settings.direction_deg)
    direction = np.array([math.cos(a), 0.0, math.sin(a)])  # world x right, z up: the image plane
    # Drift per step along the viewing axis (+y), as a share of the lateral step.
    direction = direction + np.array([0.0, settings.drift, 0.0])
    step = settings.step_m * float(np.linalg.norm(direction))
    centre = Pose.looking_forward()
    stops = scan_poses(centre, settings.n_frames, step, direction, ref_index=settings.ref_index)
    angles = rng.uniform(-1.0, 1.0, (len(stops), 3)) * settings.rotation_deg
    angles[settings.ref_index] = 0.0
    return [p if not settings.rotation_deg else Pose.looking_forward(p.position, *ang)
            for p, ang in zip(stops, angles)]


@dataclass(frozen=True, eq=False)
class ShiftScan:
    """One rendered shift trial.

    Attributes
    ----------
    settings : ShiftSettings
    scene : Scene
    camera : PinholeCamera
    poses : list of Pose
    frames : list of ndarray of uint8
        The N + 1 frames in scan order, (H, W) when ``settings.gray`` else (H, W, 3) RGB,
        after blur, exposure, noise and JPEG.
    ref_index : int
    gaps : list of ndarray of bool, shape (H, W)
        The mask of every gap seen in the reference frame.
    main_gap : int or None
        Index into `gaps` of the main gap, the best vehicle fit (None for ``none``).
    touching_border : tuple of int
        Indices into `gaps` of the gaps that touch the reference frame's border.
    """

    settings: ShiftSettings
    scene: Scene
    camera: PinholeCamera
    poses: list
    frames: list
    ref_index: int
    gaps: list
    main_gap: int | None
    touching_border: tuple

    @property
    def expect(self) -> str:
        return self.settings.expect

    @property
    def reference(self) -> np.ndarray:
        return self.frames[self.ref_index]

    @property
    def others(self) -> list:
        """The scan frames besides the reference, in scan order."""
        return [f for i, f in enumerate(self.frames) if i != self.ref_index]


def _view_scale_m(settings: ShiftSettings) -> float:
    """Metres on the foreground wall per unit of image width at the reference pose (centre)."""
    return settings.z_foreground_m * IMAGE_WIDTH_PX / settings.focal_px


def _gap_polygons(settings: ShiftSettings, rng: np.random.Generator) -> list:
    """The gaps, centred at the origin of the wall, sized from their reference-image widths."""
    scale = _view_scale_m(settings)
    polygons = []
    for shape, width, shape_seed in zip(settings.shapes, settings.gap_widths, child_seeds(settings.seed, 8)):
        aspect = float(rng.uniform(*GAP_ASPECT_RANGE))
        rotation = float(rng.uniform(-GAP_ROTATION_DEG, GAP_ROTATION_DEG))
        polygons.append(make_gap_shape(shape, width * scale, width * aspect * scale, rng=shape_seed,
                                       rotation_deg=rotation))
    return polygons


def _place_in_view(scene: Scene, polygons: list, settings: ShiftSettings, camera: PinholeCamera, poses: list,
                   rng: np.random.Generator) -> list:
    """Move (and if need be shrink) each gap until it is in view from every pose and clear of the others."""
    scale = _view_scale_m(settings)
    half = 0.5 * scale * np.array([1.0, camera.height / camera.width])
    margin = BORDER_MARGIN * camera.width
    placed: list = []
    for base in polygons:
        size = 1.0
        for attempt in range(_PLACEMENT_ATTEMPTS):
            if attempt and attempt % _ATTEMPTS_PER_SHRINK == 0:
                size *= _SHRINK_FACTOR
            poly = affinity.scale(base, size, size, origin=(0, 0))
            offset = rng.uniform(-half, half) * 0.8 if (attempt or placed) else np.zeros(2)
            poly = affinity.translate(poly, *offset)
            if any(poly.distance(p) < GAP_SEPARATION * scale for p in placed):
                continue
            if all(outline_in_image(hole_image_outline(scene.foreground, poly, camera, p), camera, margin)
                   for p in poses):
                placed.append(poly)
                break
        else:
            raise InvalidInputError(f"shift trial {settings.seed}: could not place gap {len(placed)} in view")
    return placed


def _place_across_border(scene: Scene, polygon, settings: ShiftSettings, camera: PinholeCamera, pose: Pose,
                         rng: np.random.Generator):
    """Move the gap so that ``settings.border`` of the reference frame cuts it, a drawn share staying in view.

    Draws again (up to ``_ATTEMPTS_PER_SHRINK`` times) until the part in
    view holds at least ``MIN_PARTIAL_AREA`` of the image.
    """
    h = wall_homography(scene.foreground, camera, pose)
    pix = hole_image_outline(scene.foreground, polygon, camera, pose)
    lo, hi = pix.min(axis=0), pix.max(axis=0)
    extent, centre = hi - lo, (lo + hi) / 2.0
    axis = 0 if settings.border in ("left", "right") else 1
    edge = -0.5 if settings.border in ("left", "top") else (camera.width, camera.height)[axis] - 0.5
    inward = 1.0 if settings.border in ("left", "top") else -1.0
    image_box = box(-0.5, -0.5, camera.width - 0.5, camera.height - 0.5)
    for _ in range(_ATTEMPTS_PER_SHRINK):
        visible = float(rng.uniform(*VISIBLE_SHARE_RANGE))
        target = np.array([rng.uniform(0.3, 0.7) * camera.width, rng.uniform(0.3, 0.7) * camera.height])
        target[axis] = edge + inward * (visible - 0.5) * extent[axis]
        uv_from, uv_to = apply_homography(np.linalg.inv(h), np.array([centre, target]))
        moved = affinity.translate(polygon, *(uv_to - uv_from))
        seen = Polygon(hole_image_outline(scene.foreground, moved, camera, pose)).buffer(0)
        inside = seen.intersection(image_box).area
        if inside >= MIN_PARTIAL_AREA * camera.width * camera.height and inside < seen.area:
            return moved
    raise InvalidInputError(f"shift trial {settings.seed}: could not place the gap across the {settings.border} "
                            "border with enough of it in view")


def gaps_touching_border(masks) -> tuple:
    """Indices of the masks (H, W) with a pixel in the first or last row or column."""
    return tuple(i for i, m in enumerate(masks)
                 if m[0].any() or m[-1].any() or m[:, 0].any() or m[:, -1].any())


def _degrade(image: np.ndarray, settings: ShiftSettings) -> np.ndarray:
    """Grayscale conversion and JPEG round trip, in that order (blur, exposure and noise come with the render)."""
    if settings.gray:
        image = cv2.cvtColor(image, cv2.COLOR_RGB2GRAY)
    if settings.jpeg_quality is not None:
        ok, data = cv2.imencode(".jpg", image if image.ndim == 2 else cv2.cvtColor(image, cv2.COLOR_RGB2BGR),
                                [cv2.IMWRITE_JPEG_QUALITY, settings.jpeg_quality])
        image = cv2.imdecode(data, cv2.IMREAD_UNCHANGED)
        if image.ndim == 3:
            image = cv2.cvtColor(image, cv2.COLOR_BGR2RGB)
    return image


def _render_frames(scene: Scene, camera: PinholeCamera, poses: list, settings: ShiftSettings,
                   rng: np.random.Generator) -> tuple[list, list]:
    """Degraded frames and the rendered frames (for the ground truth), in scan order."""
    gains = 1.0 + rng.uniform(-1.0, 1.0, len(poses)) * settings.exposure_change
    gains[settings.ref_index] = 1.0
    noise_rngs = [np.random.default_rng(s) for s in np.random.SeedSequence([settings.seed, 1]).spawn(len(poses))]
    rendered = [
        render(scene, camera, pose, Effects(noise_sigma=settings.noise_sigma,
                                            blur_sigma_px=settings.blur_sigma * camera.width,
                                            brightness_gain=float(gain)), noise_rng)
        for pose, gain, noise_rng in zip(poses, gains, noise_rngs)
    ]
    return [_degrade(f.image, settings) for f in rendered], rendered


def main_gap_of(gaps) -> int:
    """Index of the gap the vehicle fits through best: the largest inscribed vehicle ellipse, then the larger area.

    Parameters
    ----------
    gaps : sequence of ndarray of bool, shape (H, W)
        Non-empty gap masks of one image.

    Returns
    -------
    int
    """
    if not len(gaps):
        raise InvalidInputError("main_gap_of needs at least one gap mask")
    fits = [(largest_inscribed_ellipse(m).score, int(m.sum())) for m in gaps]
    return max(range(len(gaps)), key=lambda k: fits[k])


def _reference_gaps(reference_frame, settings: ShiftSettings) -> tuple[list, int | None, tuple]:
    """Non-empty gap masks of the reference frame, the main one (:func:`main_gap_of`) and those touching the border."""
    gaps = [m for m in reference_frame.gap_masks if m.any()]
    if settings.expect != "none" and not gaps:
        raise InvalidInputError(f"shift trial {settings.seed}: no gap is in view in the reference frame")
    main = main_gap_of(gaps) if gaps else None
    touching = gaps_touching_border(gaps)
    if settings.expect == "partial":
        area = gaps[main].sum() / gaps[main].size
        if main not in touching or area < MIN_PARTIAL_AREA:
            raise InvalidInputError(f"shift trial {settings.seed}: the cut gap does not cross the "
                                    f"{settings.border} border with enough of it in view")
    return gaps, main, touching


def render_shift_scan(seed: int, width: int = IMAGE_WIDTH_PX, height: int = IMAGE_HEIGHT_PX) -> ShiftScan:
    """Draw and render shift trial `seed` at `width` × `height`.

    Parameters
    ----------
    seed : int
    width, height : int
        Image size, pixels; the scene is the same at every size.

    Returns
    -------
    ShiftScan

    Raises
    ------
    InvalidInputError
        If the seed is invalid, or (should a drawn scene be impossible) the
        gaps cannot be placed as the trial asks.
    """
    settings = draw_shift_settings(seed)
    rng = np.random.default_rng(np.random.SeedSequence([settings.seed, 2]))
    camera = shift_camera(settings, width, height)
    design_camera = shift_camera(settings)  # placements use the default size, so every size shows one scene
    poses = shift_poses(settings, rng)
    scene = make_scene("rectangle", settings.z_foreground_m, settings.z_background_m,
                       foreground_texture=settings.foreground_texture,
                       background_texture=settings.background_texture, tilt_deg=settings.tilt_deg,
                       seed=settings.seed, background_tilt_deg=settings.background_tilt_deg)
    polygons = _gap_polygons(settings, rng)
    if settings.expect == "partial":
        polygons = [_place_across_border(scene, polygons[0], settings, design_camera,
                                         poses[settings.ref_index], rng)]
    elif polygons:
        polygons = _place_in_view(scene, polygons, settings, design_camera, poses, rng)
    scene.foreground.set_holes(polygons)
    scene.shape = "+".join(settings.shapes) if settings.shapes else "none"
    frames, rendered = _render_frames(scene, camera, poses, settings, rng)
    gaps, main, touching = _reference_gaps(rendered[settings.ref_index], settings)
    return ShiftScan(settings, scene, camera, poses, frames, settings.ref_index, gaps, main, touching)


def shift_suite_record() -> dict:
    """JSON-ready description of the suite's ranges and probabilities (for benchmark records)."""
    return {
        "tuning_seeds": [SHIFT_TUNING_SEEDS.start, SHIFT_TUNING_SEEDS.stop - 1],
        "report_seeds": [SHIFT_REPORT_SEEDS.start, SHIFT_REPORT_SEEDS.stop - 1],
        "expect_weights": SHIFT_EXPECT_WEIGHTS, "textures": list(HELD_OUT_TEXTURES),
        "low_signal_backgrounds": list(LOW_SIGNAL_TEXTURES), "p_low_signal_background": P_LOW_SIGNAL_BACKGROUND,
        "shapes": list(ALL_GAP_SHAPES), "focal_range_px": list(FOCAL_RANGE_PX), "max_scan_frames": MAX_SCAN_FRAMES,
        "reference_positions": list(REFERENCE_POSITIONS), "p_small_gap": P_SMALL_GAP,
        "p_several_gaps": P_SEVERAL_GAPS, "p_drift": P_DRIFT, "drift_range": list(DRIFT_RANGE),
        "p_rotation": P_ROTATION, "rotation_range_deg": list(ROTATION_RANGE_DEG), "p_gray": P_GRAY,
        "p_jpeg": P_JPEG, "jpeg_quality_range": list(JPEG_QUALITY_RANGE), "p_exposure": P_EXPOSURE,
        "exposure_range": list(EXPOSURE_RANGE), "p_blur": P_BLUR, "blur_range_px": list(BLUR_RANGE),
        "noise_range": list(NOISE_RANGE),
        "main_gap": "largest inscribed vehicle ellipse in the reference frame, then area",
    }

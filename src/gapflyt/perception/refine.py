"""Boundary refinement of a TS²P opening.

The paper notes that TS²P "almost always results in an eroded version of the
true gap": flow is smeared across the depth discontinuity, and the Canny edge
plus morphology leaves a band of uncertainty. The refinements here re-decide
the pixels of a narrow band around the detected contour:

``"grabcut"``
    an image segmentation (OpenCV GrabCut) seeded by the flow-based mask:
    the opening's core is sure background-wall, the far rim sure foreground.
``"auto"`` (default)
    ``"layers+grabcut"`` where the wall and what is seen through the gap
    differ in colour (:func:`appearance_separation`), ``"layers"``
    otherwise, and ``"grabcut"`` alone on small colour-separated gaps in
    frames upsampled for the flow (48×72), where motion evidence is weak.
    Motion places the contour (moving it by up to three band widths, which
    the eroded arms of a star or a crescent need); colour then snaps it in a
    narrow band, decisive where the textures differ (a dark or blank far
    side, whose flow the wall's motion fills in) and misleading where they
    do not (a newspaper-covered wall in front of another, as in the paper's
    experiments), where the motion test alone decides. On the shift suite's
    tuning seeds this passes 111 of 150 scenes where GrabCut alone on small
    colour-separated gaps and layers elsewhere passed 104 (BENCHMARKS.md,
    issue 10).
``"layers+grabcut"``
    ``"layers"``, then GrabCut in a narrow band around its contour.
``"layers"``
    two-layer motion segmentation checked against the images themselves:
    an affine flow model is fitted to the opening's core (background wall)
    and one to the rim (foreground wall) in each scan frame; every band pixel
    goes to the layer whose motion predicts the scan frames from the
    reference frame with the smaller photometric error. The foreground wall
    is the occluder, so its pixels are never occluded and its flow is right
    at the boundary; background pixels next to the contour, which the flow
    smears with foreground motion (the erosion the paper reports), are
    predicted better by the background's motion.
"""

from __future__ import annotations

import cv2
import numpy as np

from gapflyt._shared.validation import as_mask
from gapflyt.errors import InvalidInputError
from gapflyt.geometry.morphology import bounding_slices, fill_holes
from gapflyt.perception.frames import channel_mean_gray
from gapflyt.perception.orderstats import median_1d
from gapflyt.perception.textureless import gradient_energy

__all__ = [
    "REFINE_METHODS", "DEFAULT_REFINE_METHOD", "check_refinement", "refine_opening", "choose_refinement",
    "band_radius_px", "appearance_separation",
]

REFINE_METHODS = ("auto", "layers", "layers+grabcut", "grabcut")
DEFAULT_REFINE_METHOD = "auto"


def check_refinement(value, name: str = "refine") -> bool | str:
    """Return `value` when it selects a refinement: a bool or a name of :data:`REFINE_METHODS`.

    True selects :data:`DEFAULT_REFINE_METHOD`, False no refinement.

    Raises
    ------
    InvalidInputError
        Otherwise, naming the field and the valid values.
    """
    if isinstance(value, (bool, np.bool_)) or (isinstance(value, str) and value in REFINE_METHODS):
        return value
    raise InvalidInputError(f"{name} must be True, False or one of {', '.join(REFINE_METHODS)}; got {value!r}")

#: ``"auto"`` lets colour decide the contour only when the two walls look this
#: different: Bhattacharyya distance of their colour histograms (0 alike, 1 disjoint).
MIN_APPEARANCE_SEPARATION = 0.4

#: GrabCut works on at most this many pixels (larger crops are reduced).
GRABCUT_MAX_PIXELS = 12000

#: Half-width of the GrabCut band of ``"layers+grabcut"``, as a share of the
#: layers band: GrabCut re-decides twice this around the motion's contour. At
#: 0.25 the snap followed the paper of a real wall into the paper of the wall
#: behind it (scene B: 524 px outside the window); at 0.15 it stays within
#: the step that motion left open (25 px; shift tuning 111 of 150 instead of 113).
GRABCUT_SNAP_FRACTION = 0.15

#: The snap of ``"layers+grabcut"`` segments at most this many pixels, in one
#: GrabCut iteration: it only re-decides a band a few pixels wide that motion
#: has placed, so it needs a fraction of the full GrabCut's work (at 12000 px
#: and two iterations it cost about four times as much and passed the same
#: tuning scenes; at 2000 px it loses one and scene B gains 1 % of its window outside).
GRABCUT_SNAP_MAX_PIXELS = 4000

#: Band re-decisions of ``"layers"``; each may move the contour by one band radius.
LAYERS_MAX_ITERATIONS = 3

#: Added to :func:`~gapflyt.perception.textureless.gradient_energy` before its
#: log, (gray levels per pixel)²: just below the smallest nonzero energy an
#: 8-bit image holds (one gray level's step: (1/8)² over the 3×3 mean, 0.0017),
#: so a perfectly flat pixel reads as the blankest, not as minus infinity.
GRADIENT_ENERGY_FLOOR = 1e-3

#: Flow vectors sampled from the core and from the rim for each layer's affine motion.
LAYERS_FIT_SAMPLES = 600


def band_radius_px(opening: np.ndarray, fraction_of_size: float = 0.12, max_fraction_of_diag: float = 0.03) -> int:
    """Half-width of the band re-decided by refinement, pixels.

    It scales with the opening (a share of its equivalent radius) and is capped
    by a share of the image diagonal, so small gaps are not swallowed.
    """
    h, w = opening.shape
    eq_radius = np.sqrt(max(np.count_nonzero(opening), 1) / np.pi)
    cap = max_fraction_of_diag * np.hypot(h, w)
    return int(max(1, round(min(fraction_of_size * eq_radius, cap))))


def layers_band_radius_px(opening: np.ndarray) -> int:
    """Band half-width for ``"layers"``: ~2 % of the diagonal, at most 40 % of the opening's radius."""
    h, w = opening.shape
    eq_radius = np.sqrt(max(np.count_nonzero(opening), 1) / np.pi)
    return int(max(1, round(min(0.025 * np.hypot(h, w), 0.4 * eq_radius))))


def _largest_component(mask: np.ndarray, seed: np.ndarray) -> np.ndarray:
    """The connected part of `mask` that overlaps `seed` most, holes filled."""
    n, labels = cv2.connectedComponents(mask.astype(np.uint8), connectivity=8)
    if n <= 1:
        return mask
    counts = np.bincount(labels[seed], minlength=n)
    counts[0] = 0
    keep = int(np.argmax(counts)) if counts.max() > 0 else int(np.argmax(np.bincount(labels.ravel())[1:]) + 1)
    return fill_holes(labels == keep)


def _grabcut(opening, image, radius, iterations=3, max_pixels=GRABCUT_MAX_PIXELS, undecided=None):
    """GrabCut in a band of ±2·`radius` around the contour of `opening` (crop only).

    A crop larger than `max_pixels` is segmented at a reduced scale (GrabCut's
    cost grows with the pixel count); the result is brought back and only the
    band is taken from it, so the loss is sub-pixel at the reduced scale.
    `undecided` (bool, shape of `opening`): pixels that GrabCut re-decides
    too (those the motion test could not).
    """
    rows, cols = bounding_slices(opening if undecided is None else opening | undecided, 2 * radius + 4)
    sub_open = opening[rows, cols]
    # Read (and resampled) only where it exceeds -(2·radius + 1): a bound beyond decides alike
    # (the undecided pixels only ask for its sign).
    sd = _signed_distance_near(sub_open, 2 * radius + 2)[0]
    open_up = np.zeros(sd.shape, bool) if undecided is None else undecided[rows, cols]
    core = (sd > 2 * radius) & ~open_up
    band = (sd > -2 * radius) | open_up
    if not core.any() or band.all():
        return opening
    rgb = image if image.ndim == 3 else cv2.cvtColor(image, cv2.COLOR_GRAY2RGB)
    rgb = np.ascontiguousarray(rgb[rows, cols, :3])
    h, w = sub_open.shape
    shrink = min(1.0, float(np.sqrt(max_pixels / (h * w))))
    size = (max(8, int(round(w * shrink))), max(8, int(round(h * shrink))))
    if shrink < 1.0:
        # Resampling treats each channel alike: reduce first, then reorder the fewer pixels.
        rgb = cv2.resize(rgb, size, interpolation=cv2.INTER_AREA)
    bgr = np.ascontiguousarray(rgb[..., ::-1])
    if shrink < 1.0:
        # Distances shrink with the image.
        sd_small = cv2.resize(sd, size, interpolation=cv2.INTER_LINEAR) * shrink
        radius_small = 2 * radius * shrink
    else:
        sd_small, radius_small = sd, 2 * radius
    # The opening (what is seen through the gap) plays GrabCut's "foreground".
    mask = np.full(sd_small.shape, cv2.GC_BGD, np.uint8)
    mask[sd_small > -radius_small] = cv2.GC_PR_BGD
    mask[sd_small > 0] = cv2.GC_PR_FGD
    mask[sd_small > radius_small] = cv2.GC_FGD
    if undecided is not None:
        small_open_up = open_up if shrink >= 1.0 else cv2.resize(
            open_up.astype(np.uint8), size, interpolation=cv2.INTER_NEAREST).astype(bool)
        mask[small_open_up] = np.where(sd_small[small_open_up] > 0, cv2.GC_PR_FGD, cv2.GC_PR_BGD)
    if not (mask == cv2.GC_FGD).any() or not (mask == cv2.GC_BGD).any():
        return opening
    bgd, fgd = np.zeros((1, 65), np.float64), np.zeros((1, 65), np.float64)
    # GrabCut seeds its colour models' k-means from OpenCV's per-thread RNG,
    # whose state depends on whatever ran before in the process: fix it, so
    # that a trial gives the same result in any worker.
    cv2.setRNGSeed(0)
    cv2.grabCut(bgr, mask, None, bgd, fgd, iterations, cv2.GC_INIT_WITH_MASK)
    inside = ((mask == cv2.GC_FGD) | (mask == cv2.GC_PR_FGD)).astype(np.float32)
    if shrink < 1.0:
        inside = cv2.resize(inside, (w, h), interpolation=cv2.INTER_LINEAR)
    sub = np.where(band & ~core, inside >= 0.5, core & sub_open)
    refined = np.zeros_like(opening)
    refined[rows, cols] = _largest_component(sub, core)
    return refined


def appearance_separation(image, opening, radius: int) -> float:
    """Bhattacharyya distance between the colours inside the opening and on its rim.

    Parameters
    ----------
    image : ndarray of uint8, shape (H, W) or (H, W, 3)
    opening : ndarray of bool, shape (H, W)
    radius : int
        The core is `radius` px inside the contour, the rim from `radius` to
        ``3·radius`` px outside it.

    Returns
    -------
    float
        0 for identical colour distributions, 1 for disjoint ones.
    """
    rows, cols = bounding_slices(opening, 3 * radius + 2)
    sd = _signed_distance_near(opening[rows, cols], 3 * radius)[0]
    core = (sd > radius).astype(np.uint8)
    rim = ((sd < -radius) & (sd > -3 * radius)).astype(np.uint8)
    if np.count_nonzero(core) < 10 or np.count_nonzero(rim) < 10:
        return 0.0
    crop = np.ascontiguousarray(image[rows, cols])
    if crop.ndim == 2:
        channels, bins, ranges = [0], [32], [0, 256]
    else:
        channels, bins, ranges = [0, 1, 2], [8, 8, 8], [0, 256] * 3
    hists = [cv2.calcHist([crop], channels, m, bins, ranges) for m in (core, rim)]
    for h in hists:
        cv2.normalize(h, h, 1, 0, cv2.NORM_L1)
    return float(cv2.compareHist(hists[0], hists[1], cv2.HISTCMP_BHATTACHARYYA))


class _AffineFitter:
    """Robust least-squares affine flow model over a fixed set of sampled pixels.

    The sample, its design matrix and the design's normal matrix are built
    once per mask and reused for every scan frame's flow.

    Parameters
    ----------
    mask : ndarray of bool
        The pixels to fit, a part of the crop whose top-left corner is at
        `offset` (row, column) in the crop.
    origin : (int, int)
        (x, y) of the crop's top-left corner in the image.
    """

    def __init__(self, mask: np.ndarray, origin: tuple[int, int], offset: tuple[int, int] = (0, 0)):
        ys, xs = np.nonzero(mask)
        stride = max(1, len(xs) // LAYERS_FIT_SAMPLES)
        self.ys, self.xs = ys[::stride] + offset[0], xs[::stride] + offset[1]
        self.design = np.column_stack([
            self.xs + float(origin[0]), self.ys + float(origin[1]), np.ones(len(self.xs))
        ])
        self.normal = self.design.T @ self.design

    def __len__(self) -> int:
        return len(self.xs)

    def fit(self, flow_crop: np.ndarray) -> np.ndarray:
        """M (2, 3) with flow(x, y) ≈ M @ [x, y, 1] in full-image coordinates."""
        target = flow_crop[self.ys, self.xs].astype(np.float64)
        design = self.design
        # Least squares by the normal equations (a 3x3 solve): three unknowns
        # over ~1000 samples, and lstsq's SVD was most of the refinement's time.
        coef = _least_squares(design, target, self.normal)
        resid = np.linalg.norm(design @ coef - target, axis=1)
        # Flow smeared across the contour is the outlier here: drop the worst, refit once.
        keep = resid <= max(2.5 * float(median_1d(resid)), 0.05)
        if keep.sum() >= 6:
            coef = _least_squares(design[keep], target[keep])
        return coef.T


def _least_squares(design: np.ndarray, target: np.ndarray, normal: np.ndarray | None = None) -> np.ndarray:
    """Coefficients (3, 2) minimising |design @ coef - target|: the normal equations, or where the
    samples lie on one line (a sliver of a mask in a tiny image) the minimum-norm solution.

    `normal` is ``design.T @ design`` when already computed."""
    try:
        return np.linalg.solve(design.T @ design if normal is None else normal, design.T @ target)
    except np.linalg.LinAlgError:
        return np.linalg.lstsq(design, target, rcond=None)[0]


def _warp_matrix(motion: np.ndarray, origin: tuple[int, int]) -> np.ndarray:
    """warpAffine matrix (inverse map) sampling x + motion(x) for crop pixels at `origin`."""
    x0, y0 = origin
    linear = np.eye(2) + motion[:, :2]
    offset = linear @ np.array([x0, y0], float) + motion[:, 2]
    return np.column_stack([linear, offset])


def _layer_errors(ref_crop, frame, motion, origin, window):
    """Box-filtered |ref − frame warped by the affine motion| on the crop."""
    h, w = ref_crop.shape
    warped = cv2.warpAffine(frame, _warp_matrix(motion, origin), (w, h),
                            flags=cv2.INTER_LINEAR | cv2.WARP_INVERSE_MAP, borderMode=cv2.BORDER_REPLICATE)
    return cv2.blur(cv2.absdiff(ref_crop, warped).astype(np.float32), (window, window))


def _signed_distance_near(mask: np.ndarray, reach_px: int) -> tuple[np.ndarray, slice, slice]:
    """:func:`~gapflyt.geometry.morphology.signed_distance` of `mask` where it exceeds ``-(reach_px + 3)``, and
    the region it was computed on.

    A refinement only asks whether a pixel lies within `reach_px` of the
    contour, so the two chamfer transforms run on the mask's bounding box
    grown by ``reach_px + 2`` (the inside one on the box grown by 2): the
    5×5 chamfer steps move at most 2 px per axis, so the distances there
    are those of the whole image, and a pixel beyond that box lies farther
    than ``reach_px + 2`` (a chamfer distance is at least the Chebyshev
    one). Elsewhere the map holds ``-(reach_px + 3)``.

    Returns
    -------
    sd : ndarray of float32, shape (H, W)
    rows, cols : slice
        The region: `mask`'s bounding box grown by ``reach_px + 2``, clipped.
    """
    sd = np.full(mask.shape, -(reach_px + 3), np.float32)
    rows, cols = bounding_slices(mask, reach_px + 2)
    if rows.stop <= rows.start:
        return sd, rows, cols
    near = np.ascontiguousarray(mask[rows, cols], dtype=np.uint8)
    inside = np.zeros(near.shape, np.float32)
    inner_rows, inner_cols = bounding_slices(near, 2)
    inside[inner_rows, inner_cols] = cv2.distanceTransform(
        np.ascontiguousarray(near[inner_rows, inner_cols]), cv2.DIST_L2, cv2.DIST_MASK_5)
    sd[rows, cols] = inside - cv2.distanceTransform(1 - near, cv2.DIST_L2, cv2.DIST_MASK_5)
    return sd, rows, cols


def _layers(opening, reference, frames, flows, radius, max_iterations=LAYERS_MAX_ITERATIONS):
    # Everything happens on a crop around the opening: the band can move by
    # `radius` per iteration and the rim lies up to 2·radius + 2 outside it.
    rows, cols = bounding_slices(opening, (max_iterations + 1) * radius + 4)
    origin = (cols.start, rows.start)
    sub = opening[rows, cols]
    ref_crop = reference[rows, cols]
    near = _signed_distance_near(sub, 2 * radius + 2)
    # Core and rim lie in the region of `near` (its distances beyond are a bound).
    sd, reg = near[0][near[1:]], (near[1].start, near[2].start)
    core_region, rim_region = _core_and_rim(sd, radius)
    core, rim = _AffineFitter(core_region, origin, reg), _AffineFitter(rim_region, origin, reg)
    if len(core) < 12 or len(rim) < 12:
        return opening, None
    # Near-per-pixel decisions: a wide window would let the more strongly
    # textured layer win pixels of the other next to the contour.
    window = 3
    h, w = sub.shape
    centre = np.array([origin[0] + w / 2.0, origin[1] + h / 2.0, 1.0])
    # Per usable frame: (error under background motion) - (error under
    # foreground motion), and the relative motion that says where the
    # background point lands with respect to the moving hole.
    margins, relative, floors = [], [], []
    for frame, flow in zip(frames, flows):
        flow_crop = flow[rows, cols]
        bg_motion, fg_motion = core.fit(flow_crop), rim.fit(flow_crop)
        rel = bg_motion - fg_motion
        # Where the two layers move alike this frame cannot tell them apart.
        if np.abs(rel @ centre).max() < 0.3:
            continue
        bg_error = _layer_errors(ref_crop, frame, bg_motion, origin, window)
        fg_error = _layer_errors(ref_crop, frame, fg_motion, origin, window)
        margins.append(bg_error - fg_error)
        # The error each layer's own motion leaves on it (noise, interpolation).
        floors.append(np.median(np.concatenate([bg_error[core.ys, core.xs], fg_error[rim.ys, rim.xs]])))
        # The hole mask lives in crop coordinates: shift the warp accordingly.
        to_crop = _warp_matrix(rel, origin)
        to_crop[:, 2] -= origin
        relative.append(to_crop)
    if not margins:
        return opening, None
    # Where the far side is blank or dark, its own pixels favour its motion by
    # less than the error either motion leaves (the floor): then the motion
    # test cannot place the contour where no frame saw the pixel through the hole.
    blank_far_side = -float(np.median(np.mean([m[core.ys, core.xs] for m in margins], axis=0))) < float(
        np.median(floors))
    current, last_hole = _settle_contour(sub, near, margins, relative, radius, max_iterations)
    # Where the motion test had nothing to weigh (a blank far side), or where
    # the far side's and the wall's own textures do not overlap, a pixel of
    # the flow's opening that it took away but whose texture is the far
    # side's, not the wall's, is no wall.
    texture = _log_texture(ref_crop)
    far_core, wall_rim = _core_and_rim(near[0], radius)
    if far_core.any() and wall_rim.any() and (blank_far_side or _textures_apart(texture, far_core, wall_rim)):
        current = current | (sub & ~current & _nearer_the_far_sides_texture(texture, far_core, wall_rim))
    refined = np.zeros_like(opening)
    refined[rows, cols] = current
    undecided = np.zeros_like(opening)
    if blank_far_side:
        undecided[rows, cols] = _unseen_rim(current, _unseen_through(last_hole, relative), radius)
    return refined, undecided


def _core_and_rim(sd: np.ndarray, radius: int) -> tuple[np.ndarray, np.ndarray]:
    """The opening's core (`sd` > `radius`) and the wall's rim (`radius` to ``2·radius + 2`` outside), bool,
    `sd` being the opening's signed distance (pixels)."""
    return sd > radius, (sd <= -radius) & (sd > -(2 * radius + 2))


def _log_texture(gray_crop: np.ndarray) -> np.ndarray:
    """Float32, shape of `gray_crop`: the log of each pixel's own texture
    (:func:`~gapflyt.perception.textureless.gradient_energy`).

    The log makes comparisons of texture ones of ratios: a blank far side and
    a textured wall differ by orders of magnitude, not by gray levels.
    """
    return np.log(gradient_energy(gray_crop) + GRADIENT_ENERGY_FLOOR)


def _textures_apart(texture: np.ndarray, core: np.ndarray, rim: np.ndarray) -> bool:
    """Whether the core's and the rim's `texture` (:func:`_log_texture`) do not overlap: the core's
    upper decile lies below the rim's lower one."""
    return bool(np.percentile(texture[core], 90) < np.percentile(texture[rim], 10))


def _nearer_the_far_sides_texture(texture: np.ndarray, core: np.ndarray, rim: np.ndarray) -> np.ndarray:
    """Bool, shape of `texture`: pixels whose own texture (:func:`_log_texture`) is nearer its median over
    the opening's `core` than over the wall's `rim` (neither empty)."""
    far_side, wall = np.median(texture[core]), np.median(texture[rim])
    return np.abs(texture - far_side) < np.abs(texture - wall)


def _settle_contour(sub, near, margins, relative, radius, max_iterations):
    """The band of ±`radius` around the contour of `sub` re-decided by the photometric votes, until it settles.

    `near` is :func:`_signed_distance_near` of `sub` (with a reach of at
    least `radius`). Each round only touches the region within
    ``radius + 2`` of the current opening: the band and core lie there, and
    what lies outside is 0 before and after.

    Returns
    -------
    current : ndarray of bool
        The settled opening, shape of `sub`.
    last_hole : ndarray of bool
        The opening the last round's visibility was read from (for :func:`_unseen_through`).
    """
    h, w = sub.shape
    # Summed frame by frame, in the order np.sum takes (no stacked copy).
    total = margins[0].copy()
    for margin in margins[1:]:
        total += margin
    plain_vote = total < 0
    current = sub
    sd, reg_rows, reg_cols = near
    last_hole = current
    for round_index in range(max_iterations):
        last_hole = current
        if round_index:
            sd, reg_rows, reg_cols = _signed_distance_near(current, radius)
        reg = (reg_rows, reg_cols)
        # A background pixel is seen in a scan frame only where it lands
        # inside the hole, which moves with the foreground; the frames in
        # which it is occluded would wrongly favour the foreground motion.
        hole8 = current.astype(np.uint8)
        vote = np.zeros(sd[reg].shape, np.float32)
        seen = np.zeros(sd[reg].shape, bool)
        for margin, warp in zip(margins, relative):
            visible = cv2.warpAffine(hole8, warp, (w, h), flags=cv2.INTER_NEAREST | cv2.WARP_INVERSE_MAP,
                                     borderMode=cv2.BORDER_CONSTANT, borderValue=0)[reg].astype(bool)
            np.add(vote, margin[reg], out=vote, where=visible)
            seen |= visible
        background_wins = np.where(seen, vote < 0, plain_vote[reg])
        core_now = sd[reg] > radius
        band = (sd[reg] > -radius) & ~core_now
        candidate = _largest_component(core_now | (band & background_wins), core_now)
        candidate = cv2.morphologyEx(candidate.astype(np.uint8), cv2.MORPH_OPEN, np.ones((3, 3), np.uint8)) > 0
        if not candidate.any():
            break
        changed = np.count_nonzero(candidate ^ current[reg])
        current = np.zeros_like(sub)
        current[reg] = candidate
        # Stop once the contour has settled (fewer than 0.5 % of pixels move).
        if changed < 0.005 * max(1, np.count_nonzero(candidate)):
            break
    return current, last_hole


def _unseen_through(hole: np.ndarray, relative) -> np.ndarray:
    """Bool, shape of `hole` (the crop): pixels that no scan frame's relative motion (`relative`) lands in `hole`."""
    h, w = hole.shape
    hole8 = hole.astype(np.uint8)
    seen = np.zeros(hole.shape, bool)
    for warp in relative:
        seen |= cv2.warpAffine(hole8, warp, (w, h), flags=cv2.INTER_NEAREST | cv2.WARP_INVERSE_MAP,
                               borderMode=cv2.BORDER_CONSTANT, borderValue=0).astype(bool)
    return ~seen


def _unseen_rim(current: np.ndarray, unseen: np.ndarray, radius: int) -> np.ndarray:
    """Pixels within `radius` outside `current` that no frame saw through the hole (bool, crop).

    Behind a blank far side, their plain vote compares a background motion
    that lands them on the wall with a wall motion that lands them on the
    same blank far side: it always says "wall", so the layers test leaves
    them undecided.
    """
    sd = _signed_distance_near(current, radius)[0]
    return unseen & (sd <= 0) & (sd >= -radius)


def choose_refinement(opening: np.ndarray, image: np.ndarray, band_radius: int | None = None,
                      upsampled: bool = False) -> str:
    """The method ``"auto"`` stands for with this opening and image.

    Where the wall and what is seen through the gap look alike
    (:func:`appearance_separation` < ``MIN_APPEARANCE_SEPARATION``) colour
    tells nothing: ``"layers"``. Otherwise ``"layers+grabcut"``, the colour
    snap after the motion test; but in frames that were `upsampled` for the
    flow, whose motion evidence at the boundary spans several input pixels,
    ``"grabcut"`` alone where the crop around the gap is at most
    ``GRABCUT_MAX_PIXELS`` (BENCHMARKS.md, the 48×72 sweep).
    """
    snap = band_radius or band_radius_px(opening)
    if appearance_separation(image, opening, snap) < MIN_APPEARANCE_SEPARATION:
        return "layers"
    if upsampled:
        rows, cols = bounding_slices(opening, 2 * snap + 4)
        if (rows.stop - rows.start) * (cols.stop - cols.start) <= GRABCUT_MAX_PIXELS:
            return "grabcut"
    return "layers+grabcut"


def refine_opening(
    opening,
    image,
    method: str = DEFAULT_REFINE_METHOD,
    band_radius: int | None = None,
    frames=None,
    flows=None,
    gray: np.ndarray | None = None,
) -> np.ndarray:
    """Re-decide the pixels near the contour of `opening`.

    Parameters
    ----------
    opening : array_like of bool, shape (H, W)
        Opening O from TS²P.
    image : ndarray of uint8, shape (H, W) or (H, W, 3)
        Reference frame (RGB or gray).
    method : {"auto", "layers", "layers+grabcut", "grabcut"}
    band_radius : int, optional
        Half-width of the re-decided band, pixels; by default
        :func:`band_radius_px`.
    frames : sequence of ndarray of uint8, shape (H, W), optional
        Gray scan frames (needed by all but ``"grabcut"``).
    flows : sequence of ndarray of float32, shape (H, W, 2), optional
        Flow from the reference frame to each of `frames` (all but ``"grabcut"``).
    gray : ndarray of uint8, shape (H, W), optional
        :func:`~gapflyt.perception.frames.channel_mean_gray` of `image`, when
        the caller already has it (computed here when omitted).

    Returns
    -------
    refined : ndarray of bool, shape (H, W)
    """
    if not isinstance(method, str) or method not in REFINE_METHODS:
        raise InvalidInputError(f"unknown refinement {method!r}; valid: {', '.join(REFINE_METHODS)}")
    opening = as_mask(opening, "opening")
    image = np.asarray(image)
    if image.shape[:2] != opening.shape:
        raise InvalidInputError(
            f"image is {image.shape[0]}x{image.shape[1]} but the opening mask is "
            f"{opening.shape[0]}x{opening.shape[1]}"
        )
    if not opening.any():
        raise InvalidInputError("the opening mask is empty: nothing to refine")
    if method == "auto":
        method = choose_refinement(opening, image, band_radius)
    if method == "grabcut":
        return _grabcut(opening, image, band_radius or band_radius_px(opening), iterations=2)
    if frames is None or flows is None or len(frames) != len(flows) or not len(frames):
        raise InvalidInputError(f"refinement {method!r} needs the scan frames and their flows")
    # The photometric test decides each pixel on its own, so it can afford a
    # band wide enough to reach the flow's full erosion.
    radius = band_radius or layers_band_radius_px(opening)
    # The same channel-symmetric gray as the scan frames (detection's frames stage).
    if gray is None:
        gray = image if image.ndim == 2 else channel_mean_gray([image[..., c] for c in range(3)])
    layered, undecided = _layers(opening, gray, frames, flows, radius)
    if method == "layers" or not layered.any():
        return layered
    # Motion has put the contour within a few pixels; colour and image edges
    # then place it exactly, in a band too narrow to go astray where both
    # walls look alike, and decide the pixels the motion test could not.
    snap = max(1, int(round(GRABCUT_SNAP_FRACTION * radius)))
    if undecided is not None and undecided.any():
        undecided &= _nearer_the_far_side(layered, image, radius)
    return _grabcut(layered, image, snap, iterations=1, max_pixels=GRABCUT_SNAP_MAX_PIXELS,
                    undecided=undecided)


def _nearer_the_far_side(opening: np.ndarray, image: np.ndarray, radius: int) -> np.ndarray:
    """Bool (H, W): pixels whose local colour (3×3 mean) is nearer the median colour of the opening's core
    (more than `radius` inside) than that of the wall's rim (`radius` to ``2·radius`` outside); False
    farther than ``2·radius + 4`` px from the opening, or where either is empty."""
    rows, cols = bounding_slices(opening, 2 * radius + 4)
    sd = _signed_distance_near(opening[rows, cols], 2 * radius)[0]
    crop = image[rows, cols].astype(np.float32)
    crop = crop[..., None] if crop.ndim == 2 else crop[..., :3]
    local = cv2.blur(crop, (3, 3)).reshape(crop.shape)
    core, rim = sd > radius, (sd < -radius) & (sd > -2 * radius)
    nearer = np.zeros(opening.shape, bool)
    if core.any() and rim.any():
        to_core = np.linalg.norm(local - np.median(crop[core], axis=0), axis=-1)
        to_rim = np.linalg.norm(local - np.median(crop[rim], axis=0), axis=-1)
        nearer[rows, cols] = to_core < to_rim
    return nearer

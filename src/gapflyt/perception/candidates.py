"""TS²P's candidate stage: from the depth proxy and Ξ to the opening O.

Candidates are the blobs enclosed by Canny edges of the depth proxy (whose
gradient is Ξ), closed with a circular kernel, holes filled and thin edge
remnants removed by an opening, and the blobs of the depth proxy above a few
levels between the wall and the far side. A candidate is rejected when it
touches the image border (the whole gap must be in view), is too small or
too large, not solid enough, or not farther than the ring of wall around it;
the best of the others becomes O.

References
----------
.. [1] N. J. Sanket, C. D. Singh, K. Ganguly, C. Fermüller, Y. Aloimonos,
   "GapFlyt: Active Vision Based Minimalist Structure-less Gap Detection
   For Quadrotor Flight", IEEE RA-L 2018, Sec. II "Gap Detection using
   TS²P" (edges of Ξ, morphology, the opening O and its contour C).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import NamedTuple

import cv2
import numpy as np

from gapflyt.geometry.morphology import disk, fill_holes, radius_from_fraction, signed_distance
from gapflyt.perception.orderstats import percentile_1d, sampled_percentile
from gapflyt.perception.parallax import xi_from_depth_proxy
from gapflyt.perception.params import DetectionParams
from gapflyt.perception.stepcut import grow_to_step_middle, levels_on_crop, ring_radius_px

__all__ = [
    "CandidateBlobs", "CandidateChoice", "far_side_span", "edge_candidates", "level_candidates",
    "score_candidate", "choose_opening", "contour_of",
]


class CandidateBlobs(NamedTuple):
    """Labelled candidate blobs of one source (edges or one level).

    Attributes
    ----------
    labels : ndarray of int32, shape (h, w)
        0 is background, 1 .. n_labels - 1 the blobs.
    n_labels : int
    stats : ndarray of int32, shape (n_labels, 5)
        x, y, width, height, area of each label (OpenCV's connected-component stats).
    grow_px : int
        Dilation radius that brings a blob back to the depth step's middle.
    """

    labels: np.ndarray
    n_labels: int
    stats: np.ndarray
    grow_px: int


#: Two candidates overlapping by more than this share of the smaller one are the same gap.
SAME_GAP_OVERLAP = 0.5

#: Of nested candidates of one gap, the largest whose contrast reaches this
#: share of the best one's is kept (see ``_distinct_gaps``).
MIN_SHARE_OF_BEST_CONTRAST = 0.5

#: Depth contrast of an opening that stands out clearly. A blob cut by the
#: image border is reported as a gap running out of the image only above
#: it: with part of its rim out of view, a weaker one is as likely a
#: shading of the wall at the edge as a gap.
CLEAR_DEPTH_CONTRAST = 0.48

#: Border margin message; a blob rejected for it may be a gap cut by the border.
TOUCHES_BORDER = "touches the image border (gap not fully in view)"


@dataclass
class CandidateChoice:
    """Outcome of the candidate search.

    Attributes
    ----------
    openings : list of ndarray of bool, shape (h, w)
        Every accepted opening at the analysis size, one per gap, the best
        scoring first; empty when every candidate failed.
    contrasts : list of float
        The depth contrast of each of `openings` with its rim.
    rejections : dict of str to int
        How many candidates failed each check.
    border_cut : ndarray of bool, shape (h, w), or None
        The largest candidate that passed every check but touched the image
        border: the visible part of a gap that runs out of the image.
    border_contrast : float
        Its depth contrast (0 when there is none).
    """

    openings: list[np.ndarray]
    contrasts: list[float]
    rejections: dict[str, int] = field(default_factory=dict)
    border_cut: np.ndarray | None = None
    border_contrast: float = 0.0

    @property
    def opening(self) -> np.ndarray | None:
        """The best scoring opening, None when none was accepted."""
        return self.openings[0] if self.openings else None

    @property
    def depth_contrast(self) -> float:
        """Depth contrast of :attr:`opening` (0 when there is none)."""
        return self.contrasts[0] if self.contrasts else 0.0

    @property
    def reason(self) -> str:
        """Why no opening was chosen (empty when one was)."""
        if self.openings:
            return ""
        if not self.rejections:
            return "no closed depth discontinuity found in Ξ"
        detail = ", ".join(f"{n} {k}" for k, n in sorted(self.rejections.items(), key=lambda kv: -kv[1]))
        return f"no candidate opening passed the checks: {detail}"


def far_side_span(depth_proxy: np.ndarray) -> float:
    """How far the farthest depth level (99.5th percentile) lies above the wall's 1."""
    return max(sampled_percentile(depth_proxy, 99.5) - 1.0, 1e-3)


def edge_candidates(
    depth_proxy: np.ndarray, xi: np.ndarray, span: float, params: DetectionParams, diag: float
) -> CandidateBlobs:
    """Edges of the depth proxy → closed → filled → opened → labelled blobs.

    Parameters
    ----------
    depth_proxy, xi : ndarray of float32, shape (h, w)
        The depth proxy and its gradient magnitude Ξ.
    span : float
        :func:`far_side_span` of the depth proxy.
    params : DetectionParams
        Canny thresholds and kernel radii.
    diag : float
        Image diagonal, pixels.
    """
    # Canny works on 8-bit images: map [1 - span/4, 1 + span] to [0, 255] so the
    # thresholds are fractions of the fore/background contrast.
    lo = 1.0 - 0.25 * span
    img8 = np.clip((depth_proxy - lo) / (1.25 * span) * 255.0, 0, 255).astype(np.uint8)
    # Canny's thresholds are on the Sobel gradient of that image. The smear of
    # the flow across the discontinuity sets how steep the step is, so the
    # thresholds are shares of the steepest gradients actually present.
    # Ξ is the depth proxy's Sobel gradient scaled by 1/8; Canny's Sobel on the
    # 8-bit image sees it multiplied by 8 and by the mapping's gain.
    strongest = sampled_percentile(xi, 99.7) * 8.0 * 255.0 / (1.25 * span)
    edges = cv2.Canny(
        img8,
        max(params.canny_low * strongest, 4.0),
        max(params.canny_high * strongest, 8.0),
        apertureSize=3,
        L2gradient=True,
    )
    close_r = radius_from_fraction(params.close_radius_fraction, diag)
    closed = cv2.morphologyEx(edges, cv2.MORPH_CLOSE, disk(close_r))
    filled = fill_holes(closed > 0)
    # The filled region includes the edge band itself; only keep what is
    # enclosed, then remove the thin band that Canny/closing drew.
    interior = filled & ~(closed > 0)
    open_r = radius_from_fraction(params.open_radius_fraction, diag)
    interior = cv2.morphologyEx(interior.astype(np.uint8), cv2.MORPH_OPEN, disk(open_r))
    n_labels, labels, stats, _ = cv2.connectedComponentsWithStats(interior, connectivity=8)
    # The edge interior lies inside the edge band: grow it back to the band's middle.
    grow = close_r // 2 + 1
    return CandidateBlobs(labels, n_labels, stats, grow)


def level_candidates(
    depth_proxy: np.ndarray, fraction: float, span: float, params: DetectionParams, diag: float
) -> CandidateBlobs:
    """Blobs of the depth proxy above 1 + `fraction` of its far-side span.

    Thresholding the depth proxy is the region-based dual of the edge
    pipeline: where Ξ's edges break up (small images, low texture behind the
    gap), the level set at the middle of the depth step still closes around
    the opening, and it lies on the step's midpoint, the contour itself.
    """
    level = 1.0 + fraction * span
    above = (depth_proxy > level).astype(np.uint8)
    open_r = radius_from_fraction(params.open_radius_fraction, diag)
    above = cv2.morphologyEx(above, cv2.MORPH_OPEN, disk(open_r))
    n_labels, labels, stats, _ = cv2.connectedComponentsWithStats(above, connectivity=8)
    return CandidateBlobs(labels, n_labels, stats, 0)


def _rejected_by_size_or_border(stats_row: np.ndarray, shape: tuple[int, int], params: DetectionParams,
                                check_border: bool = True) -> str:
    """The size or border check a blob fails, '' when it passes both."""
    h, w = shape
    x, y, bw, bh, area = (int(v) for v in stats_row)
    if area < params.min_area_fraction * h * w:
        return "too small"
    if area > params.max_area_fraction * h * w:
        return "too large"
    m = params.border_margin_px
    if check_border and (x < m or y < m or x + bw > w - m or y + bh > h - m):
        return TOUCHES_BORDER
    return ""


def score_candidate(
    labels: np.ndarray,
    label: int,
    stats_row: np.ndarray,
    depth_proxy: np.ndarray,
    params: DetectionParams,
    diag: float,
    check_border: bool = True,
) -> tuple[float, float, str]:
    """Check one candidate blob and score it (`check_border` False skips the border check).

    Returns
    -------
    score : float
        Larger for large, solid, clearly farther blobs (0 when rejected).
    depth_contrast : float
        Median depth proxy inside the blob over that of its rim, minus one.
    reason : str
        Why the blob is rejected, '' when it is accepted.
    """
    h, w = labels.shape
    why = _rejected_by_size_or_border(stats_row, (h, w), params, check_border)
    if why:
        return 0.0, 0.0, why
    x, y, bw, bh, area = (int(v) for v in stats_row)
    ring_r = ring_radius_px(area, diag)
    rows = slice(max(0, y - ring_r - 3), min(h, y + bh + ring_r + 3))
    cols = slice(max(0, x - ring_r - 3), min(w, x + bw + ring_r + 3))
    blob = labels[rows, cols] == label
    contours, _ = cv2.findContours(blob.astype(np.uint8), cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_SIMPLE)
    hull_area = cv2.contourArea(cv2.convexHull(np.vstack(contours)))
    solidity = area / max(hull_area, 1.0)
    if solidity < params.min_solidity:
        return 0.0, 0.0, f"not solid enough ({solidity:.2f})"
    inside_level, rim_level = levels_on_crop(signed_distance(blob), depth_proxy[rows, cols], area, ring_r)
    contrast = inside_level / max(rim_level, 1e-6) - 1.0
    if contrast < params.min_depth_contrast:
        return 0.0, contrast, f"not farther than its rim (contrast {contrast:.2f})"
    score = contrast * solidity * np.sqrt(area / (h * w))
    return float(score), float(contrast), ""


def _distinct_gaps(accepted: list) -> list:
    """One candidate per gap, best scoring gap first.

    Candidates overlapping by more than :data:`SAME_GAP_OVERLAP` of the
    smaller are one gap seen by several sources (edges, levels): nested
    level sets of one depth step. The flow erodes the opening (the paper's
    remark), so of these the largest one that still stands out by at least
    :data:`MIN_SHARE_OF_BEST_CONTRAST` of the group's best contrast is kept.
    """
    groups: list[list] = []
    for cand in sorted(accepted, key=lambda c: -c[0]):
        mask = cand[2]
        for group in groups:
            lead = group[0][2]
            if np.count_nonzero(mask & lead) > SAME_GAP_OVERLAP * min(np.count_nonzero(mask), np.count_nonzero(lead)):
                group.append(cand)
                break
        else:
            groups.append([cand])
    kept = []
    for group in groups:
        best_contrast = max(c[1] for c in group)
        strong = [c for c in group if c[1] >= MIN_SHARE_OF_BEST_CONTRAST * best_contrast]
        largest = max(strong, key=lambda c: np.count_nonzero(c[2]))
        kept.append((group[0][0], largest[1], largest[2]))
    return kept


def choose_opening(
    depth_proxy: np.ndarray, xi: np.ndarray, params: DetectionParams, diag: float, upsampled: bool
) -> CandidateChoice:
    """Every accepted candidate of the edge and level sources, grown and filled, one per gap.

    When the farthest region in view runs out of the image (the far side
    seen past the wall's edge, or a gap cut by the border) and no clear
    opening was found, the search runs again with the depth proxy capped at
    the farthest level seen elsewhere: the levels and edge thresholds of the
    first search are shares of the far side's depth, and a region past the
    wall's edge, often much farther or without flow at all, would otherwise
    set them so high that a gap fully in view falls below every level.

    Parameters
    ----------
    depth_proxy, xi : ndarray of float32, shape (h, w)
    params : DetectionParams
    diag : float
        Image diagonal, pixels.
    upsampled : bool
        The frames were upsampled for the flow: add ``params.upsampled_level_fractions``.

    Returns
    -------
    CandidateChoice
        Also the largest candidate rejected only for touching the image border.
    """
    first = _search(depth_proxy, xi, params, diag, upsampled)
    if first.border_cut is None or any(c >= CLEAR_DEPTH_CONTRAST for c in first.contrasts):
        return first
    elsewhere = ~cv2.dilate(first.border_cut.astype(np.uint8), disk(max(2, round(0.02 * diag)))).astype(bool)
    if elsewhere.mean() < 0.5:
        return first
    ceiling = float(percentile_1d(depth_proxy[elsewhere], 99.5))
    capped = np.minimum(depth_proxy, np.float32(ceiling))
    second = _search(capped, xi_from_depth_proxy(capped), params, diag, upsampled)
    if not any(c >= CLEAR_DEPTH_CONTRAST for c in second.contrasts):
        return first
    second.border_cut, second.border_contrast = first.border_cut, first.border_contrast
    return second


def _search(depth_proxy: np.ndarray, xi: np.ndarray, params: DetectionParams, diag: float,
            upsampled: bool) -> CandidateChoice:
    """One pass of :func:`choose_opening` over the candidate sources, levels relative to `depth_proxy`'s far side."""
    span = far_side_span(depth_proxy)
    levels = params.level_fractions + (params.upsampled_level_fractions if upsampled else ())
    sources = [edge_candidates(depth_proxy, xi, span, params, diag)]
    sources += [level_candidates(depth_proxy, f, span, params, diag) for f in levels]
    accepted: list = []
    cut, cut_area, cut_contrast = None, 0, 0.0
    rejections: dict[str, int] = {}
    for blobs in sources:
        for lab in range(1, blobs.n_labels):
            score, contrast, why = score_candidate(blobs.labels, lab, blobs.stats[lab], depth_proxy, params, diag)
            if why == TOUCHES_BORDER and int(blobs.stats[lab][4]) > cut_area:
                _, contrast, why_else = score_candidate(
                    blobs.labels, lab, blobs.stats[lab], depth_proxy, params, diag, check_border=False)
                if not why_else and contrast >= CLEAR_DEPTH_CONTRAST:
                    cut, cut_area, cut_contrast = _grown(blobs, lab), int(blobs.stats[lab][4]), contrast
            if why:
                key = why.split(" (")[0]
                rejections[key] = rejections.get(key, 0) + 1
                continue
            accepted.append((score, contrast, _grown(blobs, lab)))
    # One step cut per gap (the nested candidates of a gap would grow alike);
    # gaps whose cuts then meet are one gap.
    kept = _distinct_gaps([(sc, c, _step_cut(m, depth_proxy, params, diag, upsampled))
                           for sc, c, m in _distinct_gaps(accepted)])
    return CandidateChoice([m for _, _, m in kept], [c for _, c, _ in kept], rejections, cut, cut_contrast)


def _step_cut(mask: np.ndarray, depth_proxy: np.ndarray, params: DetectionParams, diag: float,
              upsampled: bool) -> np.ndarray:
    """`mask` cut at its own depth step (``params.step_cut_fraction``, or ``upsampled_step_cut_fraction`` for
    upsampled frames; None: as it is)."""
    fraction = params.upsampled_step_cut_fraction if upsampled else params.step_cut_fraction
    if fraction is None:
        return mask
    return grow_to_step_middle(mask, depth_proxy, diag, fraction, params.step_cut_reach)


def _grown(blobs: CandidateBlobs, label: int) -> np.ndarray:
    """Blob `label` grown back to the depth step's middle, holes filled.

    Done on the blob's bounding box grown by the dilation and one ring of
    background, which holds every pixel the dilation reaches.
    """
    h, w = blobs.labels.shape
    x, y, bw, bh = (int(v) for v in blobs.stats[label][:4])
    margin = blobs.grow_px + 1
    rows = slice(max(0, y - margin), min(h, y + bh + margin))
    cols = slice(max(0, x - margin), min(w, x + bw + margin))
    grown = np.zeros((h, w), bool)
    grown[rows, cols] = fill_holes(
        cv2.dilate((blobs.labels[rows, cols] == label).astype(np.uint8), disk(blobs.grow_px)) > 0)
    return grown


def contour_of(mask: np.ndarray) -> np.ndarray:
    """Outer contour of the largest blob of `mask`, float (K, 2) (x, y) pixels."""
    contours, _ = cv2.findContours(mask.astype(np.uint8), cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_NONE)
    if not contours:
        return np.zeros((0, 2), np.float64)
    biggest = max(contours, key=cv2.contourArea)
    return biggest[:, 0, :].astype(np.float64)

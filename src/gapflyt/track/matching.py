"""Feature-matching baselines of GapFlyt's Table III: FAST, ORB, SIFT and GMS.

The paper compares its KLT tracker with trackers that detect and match
features each frame (GMS, FAST + RANSAC, SIFT + RANSAC). Here every baseline
is a :class:`GapTracker` whose correspondences come from descriptor matching
instead of KLT; the robust expansion fit (LMedS, the RANSAC step), the
propagation of F, B and O, the safe point and the Kalman filter are the
tracker's own, so the methods differ only in how points are put in
correspondence.

Each frame, features are detected in F and in B separately (each set gets
half the feature budget; detected over the whole box, the strong texture of
one set would starve the other), and the features of the previous frame
that lie in the propagated F and B are matched to them. A baseline never
"loses" corners the way KLT does and never re-seeds: it detects anew every
frame, which is its cost. FAST and ORB report integer (or pyramid-level
integer) positions, which cannot measure the sub-pixel expansion of one
frame, so their keypoints are refined with ``cv2.cornerSubPix`` after
description (SIFT's are sub-pixel already).

========  ==========================================  ==================
method    features and descriptors                    matching
========  ==========================================  ==================
``fast``  FAST corners, BRIEF (32 bytes)              Hamming, cross-check
``orb``   ORB (oriented FAST + rotated BRIEF)         Hamming, cross-check
``sift``  SIFT (128 floats)                           L2, Lowe ratio 0.8
``gms``   ORB, 4x as many, FAST threshold 0           Hamming + GMS filter
========  ==========================================  ==================
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import cv2
import numpy as np

from gapflyt._shared.validation import as_gray_uint8
from gapflyt.constants import CAMERA_FRAME_RATE_HZ, IMAGE_HEIGHT_PX, IMAGE_WIDTH_PX
from gapflyt.errors import InvalidInputError
from gapflyt.track.klt import nearest_odd
from gapflyt.track.params import TrackerParams
from gapflyt.track.safepoint import SafePointFilter
from gapflyt.track.tracker import GapTracker

__all__ = ["MATCHING_METHODS", "FeatureMatcher", "FeatureMatchTracker"]

#: Names of the matching baselines.
MATCHING_METHODS = ("fast", "orb", "sift", "gms")
#: Features per frame at 384x576; scaled with the image area.
FEATURES_AT_FULL_SIZE = 500
FULL_SIZE_AREA_PX = IMAGE_HEIGHT_PX * IMAGE_WIDTH_PX
#: Detector thresholds below OpenCV's defaults (FAST 20, SIFT 0.04): on
#: low-contrast walls (the "moon" texture) the defaults leave a handful of
#: features in F, where Shi–Tomasi's relative threshold still finds 80.
FAST_THRESHOLD = 8
SIFT_CONTRAST_THRESHOLD = 0.02
#: Lowe's ratio for SIFT's nearest/second-nearest test.
SIFT_RATIO = 0.8
#: Sub-pixel refinement of FAST/ORB keypoints (5x5 window).
SUBPIX_CRITERIA = (cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS, 10, 0.01)


@dataclass(frozen=True)
class Features:
    """Features of one frame.

    Attributes
    ----------
    points : ndarray of float32, shape (N, 2)
        (x, y) pixels in the full frame.
    descriptors : ndarray, shape (N, D)
        uint8 (binary descriptors) or float32 (SIFT); None when N = 0.
    sizes : ndarray of float32, shape (N,)
        Keypoint diameters, px (GMS needs keypoints, rebuilt from these).
    """

    points: np.ndarray
    descriptors: np.ndarray | None
    sizes: np.ndarray

    def __len__(self) -> int:
        return len(self.points)

    def subset(self, index: np.ndarray) -> "Features":
        d = None if self.descriptors is None else self.descriptors[index]
        return Features(self.points[index], d, self.sizes[index])

    @staticmethod
    def concatenate(parts: list["Features"]) -> "Features":
        parts = [f for f in parts if len(f)] or parts[:1]
        descriptors = [f.descriptors for f in parts if f.descriptors is not None]
        return Features(
            np.concatenate([f.points for f in parts]),
            np.concatenate(descriptors) if descriptors else None,
            np.concatenate([f.sizes for f in parts]),
        )

    def keypoints(self) -> list:
        return [cv2.KeyPoint(float(x), float(y), float(s)) for (x, y), s in zip(self.points, self.sizes)]


class FeatureMatcher:
    """Detect, describe and match features for one baseline method.

    Parameters
    ----------
    method : {"fast", "orb", "sift", "gms"}
    shape : (int, int)
        (H, W) of the frames; feature counts and ORB's patch size scale with it.
    max_features : int, optional
        Features kept per frame. Default 500 at 384x576, proportional to the
        image area (at least 50); GMS uses four times as many, since its grid
        statistics need dense matches.

    Raises
    ------
    InvalidInputError
        For an unknown method or a non-positive `max_features`.
    """

    def __init__(self, method: str, shape: tuple[int, int], max_features: int | None = None):
        if method not in MATCHING_METHODS:
            raise InvalidInputError(
                f"unknown matching method {method!r}; valid: {', '.join(MATCHING_METHODS)}"
            )
        h, w = int(shape[0]), int(shape[1])
        if max_features is None:
            max_features = max(50, round(FEATURES_AT_FULL_SIZE * h * w / FULL_SIZE_AREA_PX))
        if int(max_features) < 1:
            raise InvalidInputError(f"max_features must be >= 1, got {max_features}")
        self.method = method
        self.shape = (h, w)
        self.max_features = int(max_features) * (4 if method == "gms" else 1)
        diag = math.hypot(h, w)
        # ORB's patch (31 px at 384x576) must shrink with the image, or small
        # frames have no room for a single keypoint.
        patch = nearest_odd(31.0 * diag / math.hypot(IMAGE_HEIGHT_PX, IMAGE_WIDTH_PX), 7, 31)
        if method == "fast":
            self._detector = cv2.FastFeatureDetector_create(
                threshold=FAST_THRESHOLD, nonmaxSuppression=True
            )
            self._extractor = cv2.xfeatures2d.BriefDescriptorExtractor_create(32)
        elif method in ("orb", "gms"):
            self._detector = cv2.ORB_create(
                nfeatures=self.max_features, patchSize=patch, edgeThreshold=patch,
                fastThreshold=0 if method == "gms" else FAST_THRESHOLD,
            )
            self._extractor = self._detector
        else:
            self._detector = cv2.SIFT_create(
                nfeatures=self.max_features, contrastThreshold=SIFT_CONTRAST_THRESHOLD
            )
            self._extractor = self._detector
        self._border_px = {"fast": 29, "sift": 8}.get(method, patch + 1)
        norm = cv2.NORM_L2 if method == "sift" else cv2.NORM_HAMMING
        self._matcher = cv2.BFMatcher(norm, crossCheck=method in ("fast", "orb"))

    def detect(self, gray: np.ndarray, mask: np.ndarray | None = None,
               budget: float = 1.0) -> Features:
        """Features of `gray` (uint8 (H, W)) where `mask` (bool (H, W)) is True.

        `budget` is the share of `max_features` to keep, in (0, 1].
        """
        h, w = gray.shape
        empty = Features(np.zeros((0, 2), np.float32), None, np.zeros(0, np.float32))
        if mask is None:
            x0, y0, x1, y1, sub_mask = 0, 0, w, h, None
        else:
            rows, cols = np.flatnonzero(mask.any(axis=1)), np.flatnonzero(mask.any(axis=0))
            if len(rows) == 0:
                return empty
            # Descriptors need a border of image around each keypoint (ORB
            # its patch, BRIEF 28 px): pad the box by it, the mask stays exact.
            pad = self._border_px
            y0, y1 = max(0, rows[0] - pad), min(h, rows[-1] + 1 + pad)
            x0, x1 = max(0, cols[0] - pad), min(w, cols[-1] + 1 + pad)
            sub_mask = np.ascontiguousarray(mask[y0:y1, x0:x1]).view(np.uint8)
        crop = np.ascontiguousarray(gray[y0:y1, x0:x1])
        if min(crop.shape) < 8:
            return empty
        n_keep = max(1, round(budget * self.max_features))
        if self.method in ("orb", "gms", "sift"):
            self._detector.setMaxFeatures(n_keep) if self.method != "sift" else self._detector.setNFeatures(n_keep)
        kps = self._detector.detect(crop, sub_mask)
        if self.method == "fast" and len(kps) > n_keep:
            # FAST has no feature budget of its own: keep the strongest.
            response = np.array([k.response for k in kps])
            best = np.argpartition(-response, n_keep - 1)[:n_keep]
            kps = [kps[i] for i in best]
        if not kps:
            return empty
        kps, desc = self._extractor.compute(crop, kps)
        if desc is None or not kps:
            return empty
        pts = cv2.KeyPoint_convert(kps).astype(np.float32).reshape(-1, 1, 2)
        if self.method != "sift":
            cv2.cornerSubPix(crop, pts, (2, 2), (-1, -1), SUBPIX_CRITERIA)
        pts = pts.reshape(-1, 2) + np.array([x0, y0], np.float32)
        sizes = np.array([k.size for k in kps], np.float32)
        return Features(pts, desc, sizes)

    def match(self, previous: Features, current: Features) -> tuple[np.ndarray, np.ndarray]:
        """Indices ``(i_prev, i_cur)`` of the accepted matches, each int (M,)."""
        none = (np.zeros(0, int), np.zeros(0, int))
        if len(previous) == 0 or len(current) == 0:
            return none
        if self.method == "sift":
            if len(current) < 2:
                return none
            pairs = self._matcher.knnMatch(previous.descriptors, current.descriptors, k=2)
            good = [p[0] for p in pairs if len(p) == 2 and p[0].distance < SIFT_RATIO * p[1].distance]
        else:
            good = self._matcher.match(previous.descriptors, current.descriptors)
            if self.method == "gms" and good:
                size = (self.shape[1], self.shape[0])
                good = cv2.xfeatures2d.matchGMS(
                    size, size, previous.keypoints(), current.keypoints(), good,
                    withRotation=False, withScale=False, thresholdFactor=6.0,
                )
        if not good:
            return none
        return (np.array([m.queryIdx for m in good], int), np.array([m.trainIdx for m in good], int))


class FeatureMatchTracker(GapTracker):
    """:class:`GapTracker` with correspondences from feature matching (a Table III baseline).

    Parameters
    ----------
    reference_image, opening
        As for :class:`GapTracker`.
    method : {"fast", "orb", "sift", "gms"}
        The baseline; see the module docstring.
    max_features : int, optional
        Features per frame; see :class:`FeatureMatcher`.
    params : TrackerParams, optional
        As for :class:`GapTracker`; only the label-set radii and the k's
        matter: the KLT and corner options have no effect, and no set is
        ever re-seeded.
    fps : float
        Frame rate, Hz.
    safe_point_filter : SafePointFilter, optional
        As for :class:`GapTracker`.

    Notes
    -----
    ``TrackStep.n_foreground_tracked`` (``_background_``) counts the matches
    of the set that agree with its expansion fit; ``corners_foreground``
    (``_background``) are this frame's features inside the propagated set,
    which the next frame is matched from.

    References
    ----------
    .. [1] N. J. Sanket, C. D. Singh, K. Ganguly, C. Fermüller, Y. Aloimonos,
       "GapFlyt: Active Vision Based Minimalist Structure-less Gap Detection
       For Quadrotor Flight", IEEE RA-L 2018, Sec. IV, Table III.
    """

    def __init__(self, reference_image, opening, method: str = "orb",
                 max_features: int | None = None, *, params: TrackerParams | None = None,
                 fps: float = CAMERA_FRAME_RATE_HZ, safe_point_filter: SafePointFilter | None = None):
        shape = as_gray_uint8(reference_image, "reference_image").shape
        self.matcher = FeatureMatcher(method, shape, max_features)
        self.method = method
        super().__init__(reference_image, opening, params, fps=fps, safe_point_filter=safe_point_filter)

    def _detect_in_sets(self, gray: np.ndarray) -> Features:
        """This frame's features in F and in B as propagated so far, half the budget each."""
        return Features.concatenate(
            [self.matcher.detect(gray, s.current_mask(), 0.5) for s in (self._fg, self._bg)]
        )

    def _assign_corners(self) -> None:
        """Show (and count) this frame's features inside each propagated set as its corners."""
        for s in (self._fg, self._bg):
            s.corners = self._features.points[s.contains(self._features.points)]

    # -- the three correspondence hooks of GapTracker ---------------------------
    def _start(self, gray: np.ndarray) -> None:
        self._features = self._detect_in_sets(gray)
        self._assign_corners()
        for s in (self._fg, self._bg):
            s.n_seeded = len(s.corners)

    def _correspond(self, gray: np.ndarray) -> dict[str, tuple[np.ndarray, np.ndarray]]:
        prev = self._features
        in_f = self._fg.contains(prev.points)
        in_b = self._bg.contains(prev.points) & ~in_f
        selected = np.flatnonzero(in_f | in_b)
        current = self._detect_in_sets(gray)
        i_prev, i_cur = self.matcher.match(prev.subset(selected), current)
        self._features = current
        src = selected[i_prev]
        p0, p1 = prev.points[src], current.points[i_cur]
        is_f = in_f[src]
        return {"foreground": (p0[is_f], p1[is_f]), "background": (p0[~is_f], p1[~is_f])}

    def _reseed(self, gray: np.ndarray) -> dict[str, bool]:
        self._assign_corners()
        return {"foreground": False, "background": False}

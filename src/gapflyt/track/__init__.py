"""High-speed gap tracking by label-set propagation (GapFlyt Sec. III-B).

``labelsets``   F (wall ring) and B (inside) from a detected opening
``expansion``   the FOE expansion model of Algorithm 1: fit and propagate
``klt``         Shi–Tomasi corners and forward–backward-checked pyramidal KLT
``params``      :class:`TrackerParams`, the tracker's options
``propagation`` label sets propagated by similarities; visible areas and medians
``corners``     KLT correspondences of both sets and re-seeding
``step``        :class:`TrackState` and :class:`TrackStep`, what a step reports
``safepoint``   safe-point estimates and the Kalman filter
``tracker``     :class:`GapTracker`, the per-frame loop with resets and the safe point
``matching``    :class:`FeatureMatchTracker`, the feature-matching baselines (FAST, ORB, SIFT, GMS)
"""

from gapflyt.track.expansion import (
    ExpansionFit,
    FitStatus,
    expansion_matrix,
    fit_expansion,
    propagate_mask,
    propagate_points,
)
from gapflyt.track.klt import (
    default_pyramid_levels,
    default_window_px,
    detect_corners,
    track_corners,
)
from gapflyt.track.labelsets import LabelSets, equivalent_diameter_px, label_sets
from gapflyt.track.matching import MATCHING_METHODS, FeatureMatcher, FeatureMatchTracker
from gapflyt.track.params import TrackerParams
from gapflyt.track.step import TrackState, TrackStep
from gapflyt.track.tracker import GapTracker

__all__ = [
    "LabelSets",
    "label_sets",
    "equivalent_diameter_px",
    "ExpansionFit",
    "FitStatus",
    "fit_expansion",
    "propagate_points",
    "propagate_mask",
    "expansion_matrix",
    "detect_corners",
    "track_corners",
    "default_window_px",
    "default_pyramid_levels",
    "GapTracker",
    "TrackerParams",
    "TrackState",
    "TrackStep",
    "MATCHING_METHODS",
    "FeatureMatcher",
    "FeatureMatchTracker",
]

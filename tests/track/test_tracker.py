"""GapTracker on synthetic zoom sequences with known ground truth."""

import cv2
import numpy as np
import pytest

from gapflyt.errors import InvalidInputError, NoTextureError
from gapflyt.track.params import TrackerParams
from gapflyt.track.tracker import GapTracker, TrackState


def _texture(h, w, seed, sigma):
    rng = np.random.default_rng(seed)
    n = cv2.GaussianBlur(rng.random((h, w)).astype(np.float32), (0, 0), sigma)
    return cv2.normalize(n, None, 0, 255, cv2.NORM_MINMAX).astype(np.uint8)


def zoom_sequence(h=384, w=576, n=30, scale=1.02, foe=(0.52, 0.47), seed=0):
    """Frames zoomed about a known FOE by `scale` per frame, with the true opening."""
    wall = _texture(h, w, seed, 1.0 + h / 384)
    far = _texture(h, w, seed + 1, 1.5 + h / 192) // 2 + 60  # the hole: another texture
    yy, xx = np.mgrid[:h, :w]
    opening = ((xx - 0.49 * w) / (0.19 * w)) ** 2 + ((yy - 0.5 * h) / (0.21 * h)) ** 2 <= 1
    base = np.where(opening, far, wall)
    fx, fy = foe[0] * w, foe[1] * h
    frames, masks = [base], [opening]
    for t in range(1, n + 1):
        s = scale**t  # warp the original each time so no blur accumulates
        m = np.array([[s, 0, (1 - s) * fx], [0, s, (1 - s) * fy]])
        frames.append(cv2.warpAffine(base, m, (w, h), flags=cv2.INTER_LINEAR,
                                     borderMode=cv2.BORDER_REFLECT))
        masks.append(cv2.warpAffine(opening.view(np.uint8), m, (w, h),
                                    flags=cv2.INTER_NEAREST).astype(bool))
    return frames, masks


def _iou(a, b):
    return (a & b).sum() / (a | b).sum()


def _median(mask):
    ys, xs = np.nonzero(mask)
    return np.array([np.median(xs), np.median(ys)])


@pytest.mark.parametrize("scale", [1.01, 1.03])
def test_propagated_opening_follows_the_zoom(scale):
    frames, masks = zoom_sequence(scale=scale)
    tracker = GapTracker(frames[0], masks[0])
    assert tracker.last_step.state is TrackState.INITIALISED
    for frame in frames[1:]:
        step = tracker.step(frame)
        assert step.state is not TrackState.LOST
        assert step.fit_foreground.alpha == pytest.approx(scale - 1, abs=0.002)
    assert _iou(step.opening, masks[-1]) >= 0.8
    assert _iou(step.opening, masks[-1]) >= 0.95  # in fact much better on a clean zoom
    truth = _median(masks[-1])
    assert np.hypot(*(np.array(step.safe_point_raw) - truth)) < 2.0
    assert np.hypot(*(np.array(step.safe_point_filtered) - truth)) < 3.0
    assert step.foreground.shape == masks[-1].shape and step.foreground.any()
    assert not (step.background & ~step.opening).any() or _iou(step.background, step.opening) < 1


def test_works_down_to_32x48():
    frames, masks = zoom_sequence(32, 48, scale=1.02)
    tracker = GapTracker(frames[0], masks[0])
    assert tracker.klt.window_px == 5 and tracker.klt.pyramid_levels == 0
    for frame in frames[1:]:
        step = tracker.step(frame)
    assert step.state is not TrackState.LOST
    assert _iou(step.opening, masks[-1]) >= 0.8


def test_resets_when_corners_are_lost():
    frames, masks = zoom_sequence(n=6, scale=1.02)
    tracker = GapTracker(frames[0], masks[0])
    tracker.step(frames[1])
    # Occlude the wall everywhere but a band at the bottom: most F corners are lost.
    occluded = frames[2].copy()
    h = occluded.shape[0]
    wall = ~masks[2]
    wall[int(0.75 * h):] = False
    occluded[wall] = 128
    step = tracker.step(occluded)
    assert step.n_foreground_tracked <= 40
    assert step.reset_foreground and step.state is TrackState.RESET_FOREGROUND
    assert not step.reset_background
    assert step.n_foreground > 0  # re-seeded inside the propagated F (what is left of it)
    assert not step.safe_point_stale  # B still measures the gap
    # Normal frames afterwards: the re-seeded corners are tracked on.
    for frame in frames[3:]:
        step = tracker.step(frame)
        assert step.state is not TrackState.LOST
    assert _iou(step.opening, masks[-1]) >= 0.9


def test_background_reset_uses_its_own_threshold():
    frames, masks = zoom_sequence(n=3, scale=1.02)
    tracker = GapTracker(frames[0], masks[0], TrackerParams(k_background=20))
    occluded = frames[1].copy()
    occluded[masks[1]] = 128  # the hole goes blank: all B corners lost
    step = tracker.step(occluded)
    assert step.reset_background and step.n_background_tracked <= 20
    assert step.state in (TrackState.RESET_BACKGROUND, TrackState.FOREGROUND_ONLY)
    assert step.fit_background.degenerate and step.fit_foreground.usable


def test_lost_keeps_the_last_safe_point_and_recovers():
    frames, masks = zoom_sequence(n=8, scale=1.02)
    tracker = GapTracker(frames[0], masks[0])
    for frame in frames[1:4]:
        good = tracker.step(frame)
    blank = np.full_like(frames[4], 128)
    lost = tracker.step(blank)
    assert lost.state is TrackState.LOST and "lost" in lost.state.value
    assert lost.safe_point_raw is None and lost.safe_point_stale
    assert lost.safe_point_filtered == good.safe_point_filtered
    assert np.allclose(lost.opening_matrix, good.opening_matrix)
    states = [tracker.step(frame).state for frame in frames[5:]]
    assert states[-1] is not TrackState.LOST


def test_no_motion_is_reported():
    frames, masks = zoom_sequence(n=1)
    tracker = GapTracker(frames[0], masks[0])
    step = tracker.step(frames[0].copy())
    assert step.state is TrackState.NO_MOTION and step.safe_point_stale
    assert step.safe_point_filtered == tracker.reference_safe_point


def test_bad_input():
    frames, masks = zoom_sequence(n=1, h=96, w=144)
    with pytest.raises(InvalidInputError, match="empty"):
        GapTracker(frames[0], np.zeros_like(masks[0]))
    with pytest.raises(InvalidInputError, match="opening"):
        GapTracker(frames[0], masks[0][:50])
    with pytest.raises(NoTextureError, match="texture"):
        GapTracker(np.full_like(frames[0], 90), masks[0])
    with pytest.raises(InvalidInputError, match="must exceed"):
        TrackerParams(k_foreground=50, max_corners_foreground=50)
    tracker = GapTracker(frames[0], masks[0])
    with pytest.raises(InvalidInputError, match="frame sizes differ"):
        tracker.step(frames[1][:80])
    with pytest.raises(InvalidInputError, match="dt"):
        tracker.step(frames[1], dt=0)


def test_rgb_frames_are_accepted():
    frames, masks = zoom_sequence(n=2, h=96, w=144)
    rgb = [np.dstack([f, f, f]) for f in frames]
    tracker = GapTracker(rgb[0], masks[0])
    assert tracker.step(rgb[1]).state is not TrackState.LOST


@pytest.mark.parametrize(
    "options, match",
    [
        ({"k_foreground": -1}, "k_foreground must be an integer >= 0"),
        ({"k_background": 2.5}, "k_background must be an integer"),
        ({"max_corners_background": 20}, "max_corners_background .* must exceed k_background"),
        ({"window_px": 2}, "window_px must be an integer >= 3"),
        ({"pyramid_levels": -1}, "pyramid_levels"),
        ({"predicted_pyramid_levels": -1}, "predicted_pyramid_levels"),
        ({"fb_max_error_px": 0.0}, r"fb_max_error_px must be a finite number in \(0, inf\)"),
        ({"fb_mode": "both"}, "fb_mode must be one of"),
        ({"corner_quality": 1.0}, r"corner_quality must be a finite number in \(0, 1\)"),
        ({"min_distance_px": float("nan")}, "min_distance_px"),
        ({"num_threads": 0}, "num_threads must be an integer >= 1 or None"),
        ({"core_radius_px": -1.0}, "core_radius_px"),
        ({"outer_radius_px": 3.0, "inner_radius_px": 5.0}, "must exceed inner_radius_px"),
    ],
)
def test_params_are_validated(options, match):
    with pytest.raises(InvalidInputError, match=match):
        TrackerParams(**options)


def test_params_and_fps_are_checked_by_the_tracker():
    frames, masks = zoom_sequence(n=1, h=96, w=144)
    with pytest.raises(InvalidInputError, match="TrackerParams"):
        GapTracker(frames[0], masks[0], {"k_foreground": 10})
    with pytest.raises(InvalidInputError, match="fps"):
        GapTracker(frames[0], masks[0], fps=0.0)
    tracker = GapTracker(frames[0], masks[0], TrackerParams(window_px=7, pyramid_levels=2))
    assert (tracker.klt.window_px, tracker.klt.pyramid_levels, tracker.klt.predicted_pyramid_levels) == (7, 2, 1)

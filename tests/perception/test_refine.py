"""Boundary refinement methods on a rendered scan."""

import cv2
import numpy as np
import pytest

from gapflyt import sim
from gapflyt._shared.validation import as_gray_uint8
from gapflyt.errors import InvalidInputError
from gapflyt.geometry.morphology import signed_distance
from gapflyt.perception.detect import DetectionParams, detect_gap
from gapflyt.perception.flows import scan_flows
from gapflyt.perception.metrics import score_detection
from gapflyt.perception.refine import (
    REFINE_METHODS,
    _core_and_rim,
    _log_texture,
    _textures_apart,
    appearance_separation,
    choose_refinement,
    refine_opening,
)


@pytest.fixture(scope="module")
def scan(scan_frames):
    scene = sim.make_scene(shape="hexagon", foreground_texture="camera", background_texture="coffee", seed=2)
    ref, others = scan_frames(scene, seed=2)
    raw = detect_gap(ref.image, others, DetectionParams(refine=False))
    grays = [as_gray_uint8(o) for o in others]
    flows = scan_flows(as_gray_uint8(ref.image), grays)
    return ref, grays, flows, raw


@pytest.mark.slow
@pytest.mark.parametrize("method", REFINE_METHODS)
def test_each_method_keeps_or_improves_the_raw_opening(scan, method):
    ref, grays, flows, raw = scan
    out = refine_opening(raw.unrefined_opening, ref.image, method=method, frames=grays, flows=flows)
    before = score_detection(ref.gap_mask, raw.unrefined_opening)
    after = score_detection(ref.gap_mask, out)
    assert out.dtype == bool and out.shape == ref.gap_mask.shape
    assert after.iou >= before.iou - 0.02, (method, before, after)
    assert after.false_positive <= 0.05


@pytest.mark.slow
def test_same_texture_on_both_walls_keeps_grabcut_out(scan_frames):
    scene = sim.make_scene(shape="star", foreground_texture="newsprint", background_texture="newsprint", seed=3)
    ref, others = scan_frames(scene, seed=3)
    det = detect_gap(ref.image, others)  # default "auto"
    assert appearance_separation(ref.image, ref.gap_mask, 6) < 0.4
    s = score_detection(ref.gap_mask, det.opening)
    assert s.coverage >= 0.9 and s.false_positive <= 0.03, s


def test_refine_rejects_bad_input(scan):
    ref, grays, flows, raw = scan
    with pytest.raises(InvalidInputError, match="unknown refinement"):
        refine_opening(raw.unrefined_opening, ref.image, method="magic")
    with pytest.raises(InvalidInputError, match="empty"):
        refine_opening(np.zeros_like(raw.unrefined_opening), ref.image, method="grabcut")
    with pytest.raises(InvalidInputError, match="image is"):
        refine_opening(raw.unrefined_opening, ref.image[:-2], method="grabcut")
    with pytest.raises(InvalidInputError, match="needs the scan frames"):
        refine_opening(raw.unrefined_opening, ref.image, method="layers")
    with pytest.raises(InvalidInputError, match="NaN"):
        refine_opening(np.full(raw.unrefined_opening.shape, np.nan), ref.image, method="grabcut")


def _two_tone(inside_value: int, outside_value: int, size=(120, 160), seed=0):
    """A gray image with a disc of one textured tone inside another: (image, disc mask)."""
    rng = np.random.default_rng(seed)
    h, w = size
    yy, xx = np.mgrid[:h, :w]
    disc = (yy - h // 2) ** 2 + (xx - w // 2) ** 2 < 30 ** 2
    image = np.where(disc, inside_value, outside_value) + rng.integers(-20, 21, size)
    return np.clip(image, 0, 255).astype(np.uint8), disc


def test_auto_snaps_with_colour_only_where_the_walls_look_different():
    alike, disc = _two_tone(120, 120)
    assert choose_refinement(disc, alike) == "layers"
    assert choose_refinement(disc, alike, upsampled=True) == "layers"
    different, disc = _two_tone(40, 200)
    assert choose_refinement(disc, different) == "layers+grabcut"
    # In upsampled frames motion is weak at the boundary: colour alone on a small crop.
    assert choose_refinement(disc, different, upsampled=True) == "grabcut"
    big = np.zeros((400, 600), bool)
    big[50:350, 100:500] = True
    big_different = np.where(big, 40, 200).astype(np.uint8)
    big_different[::2, ::2] += 15  # some texture
    assert choose_refinement(big, big_different, upsampled=True) == "layers+grabcut"


@pytest.mark.slow
def test_the_colour_snap_stays_within_its_band(scan):
    """layers+grabcut moves the contour of the layers test by at most the snap band (2 x 0.15 of its band)
    where the far side is textured (behind a blank one it also decides the unseen rim, test below)."""
    ref, grays, flows, raw = scan
    from gapflyt.perception.refine import GRABCUT_SNAP_FRACTION, layers_band_radius_px

    layered = refine_opening(raw.unrefined_opening, ref.image, method="layers", frames=grays, flows=flows)
    snapped = refine_opening(raw.unrefined_opening, ref.image, method="layers+grabcut", frames=grays, flows=flows)
    reach = 2 * max(1, round(GRABCUT_SNAP_FRACTION * layers_band_radius_px(raw.unrefined_opening))) + 1
    grown = cv2.dilate(layered.astype(np.uint8), np.ones((2 * reach + 1, 2 * reach + 1), np.uint8)) > 0
    shrunk = cv2.erode(layered.astype(np.uint8), np.ones((2 * reach + 1, 2 * reach + 1), np.uint8)) > 0
    assert not np.any(snapped & ~grown)
    assert np.all(snapped[shrunk])


def _dark_far_side_scan(shift_px=6, n_frames=3, seed=0):
    """A textured wall with a round gap onto a dark, blank far side, scanned to one side only.

    Returns (reference, frames, gap mask). The wall and its hole move by
    `shift_px` per frame; what is seen through the hole is uniform, so its
    own motion shows nowhere, as with a dark room behind the gap.
    """
    rng = np.random.default_rng(seed)
    h, w = 192, 288
    margin = shift_px * n_frames + 4
    wall = cv2.GaussianBlur((rng.random((h, w + margin)) * 255).astype(np.float32), (0, 0), 1.5)
    wall = (wall - wall.mean()) * 3 + 128
    yy, xx = np.mgrid[:h, :w]

    def frame(shift):
        hole = (yy - h / 2) ** 2 + (xx - shift - w / 2) ** 2 < 45 ** 2
        image = wall[:, margin - shift: margin - shift + w].copy()
        image[hole] = 20
        return np.clip(image + rng.normal(0, 2, (h, w)), 0, 255).astype(np.uint8), hole

    reference, gap = frame(0)
    return reference, [frame(shift_px * k)[0] for k in range(1, n_frames + 1)], gap


def test_colour_decides_the_rim_no_frame_saw_behind_a_blank_far_side():
    """With the reference at one end of the scan the wall pixels next to the trailing contour are never seen
    through the hole, and a blank far side looks alike under both motions: the motion test leaves them, and
    the colour snap decides them (before: coverage 0.87 from the eroded 0.64)."""
    reference, frames, gap = _dark_far_side_scan()
    flows = scan_flows(reference, frames)
    eroded = cv2.erode(gap.astype(np.uint8), np.ones((15, 15), np.uint8)) > 0
    out = refine_opening(eroded, reference, method="layers+grabcut", frames=frames, flows=flows)
    score = score_detection(gap, out)
    assert score.coverage >= 0.93 and score.false_positive <= 0.01, score


@pytest.mark.parametrize("seed", [0, 1])
def test_the_motion_test_keeps_what_shows_the_blank_far_sides_texture(seed):
    """Behind a blank far side the motion test has nothing to weigh and erodes even a right opening
    (coverage 0.84-0.85 from the true gap before); the pixels it took away whose own texture is the far
    side's, not the wall's, stay in (0.90), and nothing outside the given opening is added."""
    reference, frames, gap = _dark_far_side_scan(shift_px=4, n_frames=2, seed=seed)
    flows = scan_flows(reference, frames)
    out = refine_opening(gap, reference, method="layers", frames=frames, flows=flows)
    score = score_detection(gap, out)
    assert score.coverage >= 0.89 and not (out & ~gap).any(), score


def test_textures_apart_only_where_the_far_side_is_far_less_textured_than_the_wall():
    """The texture rule of the layers test is used beyond a blank far side only where the core's and the
    rim's own textures do not overlap; with one texture on both sides it is not."""
    reference, _, gap = _dark_far_side_scan()
    core, rim = _core_and_rim(signed_distance(gap), 6)
    assert _textures_apart(_log_texture(reference), core, rim)
    rng = np.random.default_rng(5)
    same = cv2.GaussianBlur((rng.random(gap.shape) * 255).astype(np.float32), (0, 0), 1.5)
    same = np.clip((same - same.mean()) * 3 + 128, 0, 255).astype(np.uint8)
    assert not _textures_apart(_log_texture(same), core, rim)

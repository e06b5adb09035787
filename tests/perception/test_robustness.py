"""TS²P under odd input (issue 13): duplicated, black and noise frames, library errors, invariances (issue 10)."""

from __future__ import annotations

import json

import cv2
import numpy as np
import pytest

from gapflyt import sim
from gapflyt.errors import InvalidInputError, NoMotionError, NoTextureError
from gapflyt.perception.detect import DetectionParams, detect_gap
from gapflyt.perception.frames import match_exposure, texture_level

#: Two results for the same frames in another form must agree this well (issue 10, point 5).
MIN_INVARIANCE_IOU = 0.95
#: Coverage of the true gap below which a detection on a clean rendered scan has failed.
MIN_COVERAGE = 0.75


def _iou(a, b) -> float:
    return float(np.count_nonzero(a & b) / max(np.count_nonzero(a | b), 1))


@pytest.fixture(scope="module")
def scan(scan_frames):
    return scan_frames(sim.make_scene("rectangle", 2.6, 5.7, seed=4), seed=4)


def _coverage(det, truth) -> float:
    return float(np.count_nonzero(det.opening & truth) / max(np.count_nonzero(truth), 1))


@pytest.mark.slow
def test_a_duplicated_reference_frame_is_dropped_with_a_note(scan):
    reference, others = scan
    det = detect_gap(reference.image, [reference.image.copy(), *others], max_workers=1)
    assert det.found, det.reason
    assert det.dropped_frames == [1]
    assert any("scan frame 1" in n and "no motion" in n for n in det.notes)
    assert _coverage(det, reference.gap_mask) >= MIN_COVERAGE
    assert det.params["frames_used"] and 1 not in det.params["frames_used"]


def test_only_duplicated_frames_is_no_motion(scan):
    reference, _ = scan
    with pytest.raises(NoMotionError):
        detect_gap(reference.image, [reference.image.copy(), reference.image.copy()], max_workers=1)


@pytest.mark.slow
def test_a_black_scan_frame_is_left_out(scan):
    reference, others = scan
    det = detect_gap(reference.image, [*others, np.zeros_like(others[0])], max_workers=1)
    assert det.found, det.reason
    assert det.dropped_frames == [len(others) + 1]
    assert any("no texture" in n for n in det.notes)


def test_only_black_scan_frames_is_no_texture(scan):
    reference, others = scan
    with pytest.raises(NoTextureError, match="scan frame"):
        detect_gap(reference.image, [np.zeros_like(others[0])], max_workers=1)


def test_texture_does_not_depend_on_upsampling(scan):
    reference, _ = scan
    gray = cv2.cvtColor(reference.image, cv2.COLOR_RGB2GRAY)
    big = cv2.resize(gray, None, fx=4, fy=4, interpolation=cv2.INTER_LINEAR)
    assert texture_level(big, 192) == pytest.approx(texture_level(gray, 192), rel=0.15)


@pytest.mark.parametrize("frames", [None, 3, "frame.png"])
def test_frames_that_are_not_images_are_invalid_input(scan, frames):
    with pytest.raises(InvalidInputError, match="frames"):
        detect_gap(scan[0].image, frames)


def test_params_that_are_a_dict_are_invalid_input(scan):
    reference, others = scan
    with pytest.raises(InvalidInputError, match="DetectionParams"):
        detect_gap(reference.image, others, {"flow": "dis-medium"})


def test_an_invalid_fallback_flow_fails_at_construction():
    with pytest.raises(InvalidInputError, match="fallback_flow"):
        DetectionParams(fallback_flow="no-such-flow")


@pytest.mark.slow
def test_single_channel_frames_are_gray(scan):
    reference, others = scan
    gray = [cv2.cvtColor(f, cv2.COLOR_RGB2GRAY) for f in [reference.image, *others]]
    det = detect_gap(gray[0][..., None], [g[..., None] for g in gray[1:]], max_workers=1)
    plain = detect_gap(gray[0], gray[1:], max_workers=1)
    assert det.found and np.array_equal(det.opening, plain.opening)


@pytest.mark.slow
def test_tiny_noise_never_gives_an_empty_opening_or_nan():
    rng = np.random.default_rng(7)
    for side in (16, 24, 32, 48, 64, 96):
        frames = [rng.integers(0, 256, (side, side), dtype=np.uint8) for _ in range(3)]
        try:
            det = detect_gap(frames[0], frames[1:], max_workers=1)
        except InvalidInputError:
            continue
        if det.found:
            assert det.area_px > 0 and all(np.isfinite(det.centroid))
        else:
            assert det.reason
        json.dumps(det.summary(), allow_nan=False)


def _same_main_gap(reference, others, variants):
    base = detect_gap(reference.image, others, max_workers=1)
    assert base.found and _coverage(base, reference.gap_mask) >= MIN_COVERAGE
    for name, (ref, frames) in variants.items():
        det = detect_gap(ref, frames, max_workers=1)
        assert det.found, f"{name}: {det.reason}"
        assert _iou(det.opening, base.opening) >= MIN_INVARIANCE_IOU, name


@pytest.mark.slow
def test_channel_order_gray_and_scan_order_give_the_same_main_gap(scan):
    reference, others = scan
    _same_main_gap(reference, others, {
        "bgr": (reference.image[..., ::-1], [f[..., ::-1] for f in others]),
        "gray": (reference.image.mean(axis=2).astype(np.uint8), [f.mean(axis=2).astype(np.uint8) for f in others]),
        "reversed": (reference.image, others[::-1]),
    })


@pytest.mark.slow
def test_jpeg_q95_gives_the_same_main_gap(scan):
    reference, others = scan

    def jpeg(img):
        _, buf = cv2.imencode(".jpg", img[..., ::-1], [cv2.IMWRITE_JPEG_QUALITY, 95])
        return cv2.imdecode(buf, cv2.IMREAD_COLOR)[..., ::-1]

    _same_main_gap(reference, others, {"jpeg95": (jpeg(reference.image), [jpeg(f) for f in others])})


@pytest.mark.slow
def test_any_frame_can_be_the_reference():
    frames, _ = sim.simulate_scan(sim.make_scene("circle", 2.4, 5.5, seed=11), n_frames=4, noise_sigma=2.0, seed=11)
    for ref in range(len(frames)):
        det = detect_gap(frames[ref].image, [f.image for i, f in enumerate(frames) if i != ref], max_workers=1)
        assert det.found, f"reference {ref}: {det.reason}"
        assert _coverage(det, frames[ref].gap_mask) >= MIN_COVERAGE, f"reference {ref}"


def test_match_exposure_recovers_a_gain_between_shifted_views(scan):
    ref, others = scan
    gray = cv2.cvtColor(ref.image, cv2.COLOR_RGB2GRAY) if ref.image.ndim == 3 else ref.image
    shifted = cv2.cvtColor(others[-1], cv2.COLOR_RGB2GRAY) if others[-1].ndim == 3 else others[-1]
    darker = cv2.convertScaleAbs(shifted, alpha=0.9, beta=0.0)
    matched, gain = match_exposure(gray, darker)
    # The views differ by the scan's motion, the exposure by the gain 0.9.
    assert gain == pytest.approx(1 / 0.9, abs=0.03)
    assert np.mean(cv2.absdiff(matched, shifted)) < 1.5
    same, gain = match_exposure(gray, shifted)
    assert same is shifted and gain == 1.0  # no exposure change: the frame itself


@pytest.mark.slow
def test_an_exposure_change_between_frames_gives_the_same_main_gap(scan):
    ref, others = scan
    reference, truth = ref.image, ref.gap_mask
    plain = detect_gap(reference, others)
    changed = [cv2.convertScaleAbs(f, alpha=g, beta=0.0) for f, g in zip(others, (1.15, 0.85, 1.12, 0.88))]
    exposed = detect_gap(reference, changed)
    # Measured: coverage 0.92, IoU 0.97; without the exposure matching 0.84 and 0.88.
    assert plain.found and exposed.found and _coverage(exposed, truth) >= 0.88
    assert _iou(plain.opening, exposed.opening) >= 0.93

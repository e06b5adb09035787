"""TS²P detection against the renderer's exact ground truth."""

import dataclasses
import json

import numpy as np
import pytest

from gapflyt import sim
from gapflyt.errors import InvalidInputError, NoMotionError, NoTextureError
from gapflyt.perception.detect import Detection, DetectionParams, detect_gap
from gapflyt.perception.metrics import score_detection

# Tolerances of the issue: coverage |G∩O|/|G| >= 0.75 and false positives <= 5 % of |G|.
MIN_COVERAGE = 0.75
MAX_FALSE_POSITIVE = 0.05


@pytest.mark.slow
@pytest.mark.parametrize("shape", sim.GAP_SHAPES)
def test_every_shape_is_detected(scan_frames, shape):
    scene = sim.make_scene(shape=shape, gap_size_m=(0.9, 0.75), seed=3)
    ref, others = scan_frames(scene, seed=3)
    det = detect_gap(ref.image, others)
    assert det.found, det.reason
    s = score_detection(ref.gap_mask, det.opening)
    assert s.coverage >= MIN_COVERAGE, s
    assert s.false_positive <= MAX_FALSE_POSITIVE, s


@pytest.mark.slow
def test_refinement_recovers_the_erosion(scan_frames):
    scene = sim.make_scene(shape="triangle", z_foreground_m=2.2, seed=1)
    ref, others = scan_frames(scene, seed=1)
    raw = detect_gap(ref.image, others, DetectionParams(refine=False))
    refined = detect_gap(ref.image, others)
    s_raw = score_detection(ref.gap_mask, raw.opening)
    s_ref = score_detection(ref.gap_mask, refined.opening)
    # TS²P alone returns an eroded gap (paper Sec. IV); refinement must win
    # back a clear share of it without adding false positives.
    assert s_ref.coverage >= s_raw.coverage + 0.03
    assert s_ref.coverage >= 0.9
    assert s_ref.false_positive <= 0.03


@pytest.mark.slow
@pytest.mark.parametrize("size, min_detected", [((96, 144), 5), ((48, 72), 4)])
def test_small_images_use_the_same_defaults(size, min_detected):
    """The benchmark's first six scenes, rendered small, with the same defaults (paper Fig. 9)."""
    from gapflyt.bench.detect import DetectionBenchConfig, detection_trial

    h, w = size
    config = DetectionBenchConfig(image_height=h, image_width=w)
    trials = [detection_trial(seed, config) for seed in range(6)]
    detected = [t["coverage"] >= MIN_COVERAGE for t in trials]
    assert sum(detected) >= min_detected, [round(t["coverage"], 2) for t in trials]
    # A pixel of boundary is a large share of a 15 px gap: AFP on the 150-trial
    # benchmark is 0.038 at 96x144 and 0.051 at 48x72, single trials reach 0.25.
    # (At 48x72 the epipolar weight of the parallax stage, 2026-12-15, took the
    # 150-trial figures from DR 0.89, AFP 0.112 to DR 0.91, AFP 0.117; here the
    # mean of the four found went from 0.137 to 0.154, seed 0 from 0.058 to 0.128.)
    assert np.mean([t["false_positive"] for t, d in zip(trials, detected) if d]) <= 0.16


@pytest.mark.slow
def test_tiny_32x48_frames_still_see_a_close_gap(scan_frames):
    scene = sim.make_scene(shape="rectangle", gap_size_m=(1.0, 0.8), z_foreground_m=1.6,
                           foreground_texture="newsprint", background_texture="coffee", seed=5)
    ref, others = scan_frames(scene, width=48, height=32, seed=5)
    det = detect_gap(ref.image, others)
    assert det.found, det.reason
    assert det.opening.shape == (32, 48)
    s = score_detection(ref.gap_mask, det.opening)
    assert s.coverage >= 0.5 and s.false_positive <= 0.25, s


@pytest.mark.slow
def test_no_gap_is_reported_not_invented(scan_frames):
    tex_f = sim.load_texture("newsprint", rng=np.random.default_rng(0))
    tex_b = sim.load_texture("brick")
    scene = sim.Scene(foreground=sim.Wall.facing_camera(2.6, tex_f, hole=None),
                      background=sim.Wall.facing_camera(5.7, tex_b))
    ref, others = scan_frames(scene)
    det = detect_gap(ref.image, others)
    assert not det.found
    assert det.reason
    assert not det.opening.any()


@pytest.mark.slow
def test_detection_result_is_complete(scan_frames):
    scene = sim.make_scene(seed=2)
    ref, others = scan_frames(scene, seed=2)
    # The most accurate backend: the centroid check below is tight.
    det = detect_gap(ref.image, others, DetectionParams(flow="dis-medium"))
    assert isinstance(det, Detection)
    h, w = ref.gap_mask.shape
    assert det.xi.shape == (h, w) and det.depth_proxy.shape == (h, w)
    assert det.contour.ndim == 2 and det.contour.shape[1] == 2 and len(det.contour) > 10
    assert 0 < det.confidence <= 1
    gx, gy = np.nonzero(ref.gap_mask)[1].mean(), np.nonzero(ref.gap_mask)[0].mean()
    cx, cy = det.centroid
    assert abs(cx - gx) < 3 and abs(cy - gy) < 3
    for stage in ("flow", "xi", "morphology", "refine", "total"):
        assert det.timings_ms[stage] >= 0
    summary = json.loads(json.dumps(det.summary()))
    assert summary["params"]["flow"] == "dis-medium" and summary["found"]


@pytest.mark.slow
def test_xi_peaks_on_the_contour(scan_frames):
    scene = sim.make_scene(seed=4)
    ref, others = scan_frames(scene, seed=4)
    det = detect_gap(ref.image, others, DetectionParams(refine=False))
    from gapflyt.geometry.morphology import signed_distance

    near = np.abs(signed_distance(ref.gap_mask)) <= 8
    assert det.xi[near].mean() > 5 * det.xi[~near].mean()


# The fast preset trades boundary accuracy for speed: DR 0.93, AFN 0.084 on the
# 150-trial benchmark (BENCHMARKS.md); on this scene its raw opening covers a
# third of the gap and the layers refinement brings it to about two thirds.
@pytest.mark.slow
@pytest.mark.parametrize("preset, min_coverage", [("fast", 0.6), ("accurate", 0.9)])
def test_presets_detect_the_default_scene(scan_frames, preset, min_coverage):
    from gapflyt.perception.detect import detection_preset

    ref, others = scan_frames(sim.make_scene(seed=6), seed=6)
    det = detect_gap(ref.image, others, detection_preset(preset))
    s = score_detection(ref.gap_mask, det.opening)
    assert det.found and s.coverage >= min_coverage and s.false_positive <= 0.05, s
    with pytest.raises(InvalidInputError, match="valid: default, accurate, fast"):
        detection_preset("warp-speed")


@pytest.mark.slow
def test_bad_inputs_are_named(scan_frames):
    scene = sim.make_scene()
    ref, others = scan_frames(scene)
    with pytest.raises(InvalidInputError, match="at least two images"):
        detect_gap(ref.image, [])
    with pytest.raises(InvalidInputError, match="frame sizes differ"):
        detect_gap(ref.image, [others[0][:-1]])
    with pytest.raises(NoMotionError, match="no motion"):
        detect_gap(ref.image, [ref.image, ref.image])
    flat = np.full_like(ref.image, 128)
    with pytest.raises(NoTextureError, match="no texture"):
        detect_gap(flat, [flat])
    with pytest.raises(InvalidInputError, match="NaN"):
        detect_gap(np.full(ref.image.shape, np.nan), others)
    with pytest.raises(InvalidInputError, match="unknown"):
        detect_gap(ref.image, others, DetectionParams(flow="flownet9"))
    with pytest.raises(InvalidInputError, match="refine_max_frames"):
        detect_gap(ref.image, others, params=DetectionParams(refine_max_frames=0))
    with pytest.raises(InvalidInputError, match="params must be a DetectionParams"):
        detect_gap(ref.image, others, {"flow": "dis-medium"})


@pytest.mark.slow
def test_flow_at_analysis_size_reports_at_the_input_size(scan_frames):
    # The flow runs on frames reduced to the 192 px analysis size; the result
    # (mask, Ξ, flow magnitude in input pixels) comes back at 384x576.
    scene = sim.make_scene(shape="ellipse", gap_size_m=(0.9, 0.75), seed=3)
    ref, others = scan_frames(scene, seed=3)
    quick = DetectionParams(flow="dis-quick", fallback_flow=None, refine=False)
    full = detect_gap(ref.image, others, quick)
    small = detect_gap(ref.image, others, dataclasses.replace(quick, flow_at_analysis_size=True))
    assert small.params["flow_size"] == [192, 288] and full.params["flow_size"] == [384, 576]
    assert small.opening.shape == small.xi.shape == small.mean_flow_magnitude.shape == (384, 576)
    s = score_detection(ref.gap_mask, small.opening)
    # Unrefined: the cut at the middle of the depth step (0.69 since every scan
    # frame measures ρ in one unit, perception.parallax; 0.78 before, when the
    # band the long baselines cannot see read farther than it is).
    assert small.found and s.coverage >= 0.65 and s.false_positive <= MAX_FALSE_POSITIVE, s
    inside = ref.gap_mask
    ratio = np.median(small.mean_flow_magnitude[inside]) / np.median(full.mean_flow_magnitude[inside])
    assert ratio == pytest.approx(1.0, abs=0.1)


@pytest.mark.slow
def test_real_bebop_frames_find_the_window(shared_data):
    """Frames 13..17 of the authors' scene B: the window lies at x 360..500, y 230..400."""
    from gapflyt._shared.imagefiles import read_image

    folder = shared_data("data", "gapflyt-real", "scene-b")
    files = sorted(folder.glob("*.png")) + sorted(folder.glob("*.jpg"))
    assert len(files) >= 2
    ref = read_image(files[0])
    det = detect_gap(ref, [read_image(f) for f in files[1:]])
    assert det.found, det.reason
    ys, xs = np.nonzero(det.opening)
    inside = (xs >= 340) & (xs <= 520) & (ys >= 210) & (ys <= 420)
    assert inside.mean() >= 0.9, "the opening must lie on the window and nowhere else"
    cx, cy = det.centroid
    assert 360 <= cx <= 500 and 230 <= cy <= 400


@pytest.mark.parametrize("name, bad", [
    ("flow", "flownet9"), ("flow", 3), ("fallback_flow", "nope"), ("fallback_flow", object()),
    ("refine", "magic"), ("refine", 1), ("smoothing_fraction", -0.1), ("canny_low", 0.0), ("canny_high", 1.5),
    ("close_radius_fraction", float("nan")), ("open_radius_fraction", -1.0), ("min_area_fraction", 2.0),
    ("max_area_fraction", -0.1), ("min_solidity", 1.5), ("min_depth_contrast", -1.0), ("border_margin_px", 1.5),
    ("min_motion_px", -1.0), ("min_texture", "x"), ("analysis_short_side_px", 8), ("parallax_model", "affine"),
    ("level_fractions", [0.5]), ("upsampled_level_fractions", (1.5,)), ("refine_at_analysis_size", 1),
    ("flow_at_analysis_size", "yes"), ("refine_max_frames", 0), ("photometric_weighting", None),
    ("min_relative_frame_quality", 1.1),
])
def test_every_detection_parameter_is_checked(name, bad):
    with pytest.raises(InvalidInputError, match=name):
        DetectionParams(**{name: bad})


def test_detection_parameter_bounds_are_ordered():
    with pytest.raises(InvalidInputError, match="canny_low must be <= canny_high"):
        DetectionParams(canny_low=0.5, canny_high=0.4)
    with pytest.raises(InvalidInputError, match="min_area_fraction must be <= max_area_fraction"):
        DetectionParams(min_area_fraction=0.5, max_area_fraction=0.4)


def test_presets_are_read_only_detection_params():
    from gapflyt.perception.detect import DETECTION_PRESETS

    assert set(DETECTION_PRESETS) == {"default", "accurate", "fast"}
    assert all(isinstance(p, DetectionParams) for p in DETECTION_PRESETS.values())
    assert DETECTION_PRESETS["default"] == DetectionParams()
    with pytest.raises(TypeError):
        DETECTION_PRESETS["mine"] = DetectionParams()

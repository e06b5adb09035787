"""TS²P on given flows: the same result as the backend that computed them; the oracle bounds it."""

import numpy as np

from gapflyt.bench.detect import (
    DetectionBenchConfig,
    detection_trial,
    render_trial_scan,
)
from gapflyt.flow.backends import compute_flow
from gapflyt.perception.detect import DetectionParams, detect_gap
from gapflyt.perception.frames import as_scan_image, match_exposure
from gapflyt.perception.given_flow import detect_gap_from_flows


def _scan(height, width):
    _, frames, ref = render_trial_scan(0, DetectionBenchConfig(image_height=height, image_width=width))
    return frames[ref].image, [f.image for i, f in enumerate(frames) if i != ref]


def test_given_flows_reproduce_the_backend():
    reference, others = _scan(192, 288)
    # Detection's gray is the channels' mean (RGB/BGR alike), each scan frame brought to the
    # reference's exposure: the given flows are computed on them too.
    gray = as_scan_image(reference, "reference")[0]
    flows = [compute_flow(gray, match_exposure(gray, as_scan_image(f, "frame")[0])[0], method="dis-ultrafast")
             for f in others]
    # Given flows are taken as they are: the computed ones without the wall-plane correction.
    direct = detect_gap(reference, others, DetectionParams(flow="dis-ultrafast", refine=False, wall_plane_flow=False))
    given = detect_gap_from_flows(reference, others, flows, DetectionParams(refine=False), name="dis")
    assert np.array_equal(direct.opening, given.opening)
    assert given.params["flow"] == "dis"


def test_oracle_trial_finds_the_gap_at_small_sizes():
    result = detection_trial(0, DetectionBenchConfig(oracle_flow=True, image_height=48, image_width=72))
    assert result["found"] and result["coverage"] > 0.75

"""Fit and check the detection confidence (:mod:`gapflyt.perception.confidence`).

Runs TS²P on benchmark trials whose truth is known and records, for every
accepted main opening, its evidence and whether it was right (the labelled-
scene rule: coverage of the main gap >= 0.75 and little outside every gap;
any opening on a wall without a gap is wrong):

* the shift suite (``gapflyt bench detect --suite shift``),
* the own benchmark (``gapflyt bench detect``), and the same scenes scanned
  with 0.1–0.5 of the step (little motion, close to a hover).

The model is fitted on the tuning seeds (shift 0–149, own 0–149, low motion
0–79), the two suites weighted alike, and judged on the report seeds (shift
1000–1149, own 1000–1149, low motion 1000–1079): expected calibration error
(10 equal bins) and a reliability diagram.

Usage::

    python benchmarks/calibrate_confidence.py --fit            # prints the model to store in CALIBRATION
    python benchmarks/calibrate_confidence.py --json benchmarks/results/confidence_calibration.json \
        --png benchmarks/results/confidence_reliability.png      # judges the stored model
"""

from __future__ import annotations

import argparse
import functools
import json
from concurrent.futures import ProcessPoolExecutor

import numpy as np

#: Share of the scan step of the low-motion trials, by seed modulo 4.
LOW_MOTION_STEP_FRACTIONS = (0.1, 0.2, 0.35, 0.5)

TUNING = {"shift": (0, 150), "own": (0, 150), "low_motion": (0, 80)}
REPORT = {"shift": (1000, 150), "own": (1000, 150), "low_motion": (1000, 80)}


def _shift_row(seed: int) -> dict:
    from gapflyt.bench.dataset import score_scene
    from gapflyt.bench.shift import shift_labelled_scene
    from gapflyt.sim.shift import render_shift_scan

    scan = render_shift_scan(seed, 576, 384)
    scene = shift_labelled_scene(scan)
    det = _detect(scan.reference, scan.others)
    opening = det.opening if det is not None and det.found else None
    exit_class = 0 if opening is not None else (3 if det is not None else 2)
    # The rules of bench dataset (score_scene), with the Detection kept for its evidence.
    score = score_scene(scene, opening, exit_class)
    return _row(seed, det, bool(score.passed))


def _own_row(seed: int, step_fraction: float) -> dict:
    from gapflyt.bench.dataset import MAX_OUTSIDE_FRACTION
    from gapflyt.bench.detect import DetectionBenchConfig, render_trial_scan
    from gapflyt.constants import SCAN_STEP_M
    from gapflyt.perception.metrics import DETECTION_COVERAGE_THRESHOLD, score_detection

    _, frames, ref = render_trial_scan(seed, DetectionBenchConfig(step_m=SCAN_STEP_M * step_fraction))
    det = _detect(frames[ref].image, [f.image for i, f in enumerate(frames) if i != ref])
    right = False
    if det is not None and det.found:
        s = score_detection(frames[ref].gap_mask, det.opening)
        right = s.coverage >= DETECTION_COVERAGE_THRESHOLD and s.false_positive <= MAX_OUTSIDE_FRACTION
    return _row(seed, det, right)


def _low_row(seed: int) -> dict:
    return _own_row(seed, LOW_MOTION_STEP_FRACTIONS[seed % len(LOW_MOTION_STEP_FRACTIONS)])


def _detect(reference, others):
    import cv2

    from gapflyt.errors import InvalidInputError
    from gapflyt.perception.detect import detect_gap

    cv2.setNumThreads(1)
    try:
        return detect_gap(reference, others)
    except InvalidInputError:
        return None


def _row(seed: int, det, right: bool) -> dict:
    found = det is not None and det.found
    return {"seed": seed, "found": found, "right": right, "confidence": det.confidence if found else 0.0,
            "evidence": det.openings[0].evidence.summary() if found else None}


def collect(part: str, first: int, count: int, workers: int) -> list[dict]:
    fn = {"shift": _shift_row, "own": functools.partial(_own_row, step_fraction=1.0), "low_motion": _low_row}[part]
    with ProcessPoolExecutor(workers) as pool:
        return list(pool.map(fn, range(first, first + count)))


def _pairs(rows):
    from gapflyt.perception.confidence import OpeningEvidence

    found = [r for r in rows if r["found"]]
    return [OpeningEvidence(**r["evidence"]) for r in found], [r["right"] for r in found]


def fit(workers: int) -> dict:
    from gapflyt.perception.confidence import fit_calibration

    evidence, right, weight = [], [], []
    suites = {"shift": ["shift"], "own": ["own", "low_motion"]}
    for parts in suites.values():
        ev, y = [], []
        for part in parts:
            e, r = _pairs(collect(part, *TUNING[part], workers))
            ev += e
            y += r
        # Each suite weighs as much as the other, whatever its number of openings.
        evidence += ev
        right += y
        weight += [1.0 / len(ev)] * len(ev)
    weight = np.asarray(weight) * len(weight) / np.sum(weight)
    return fit_calibration(evidence, right, sample_weight=weight)


def judge(workers: int) -> dict:
    from gapflyt.bench.record import machine_record
    from gapflyt.perception.confidence import CALIBRATION, expected_calibration_error, reliability_table

    out = {"model": CALIBRATION, "machine": machine_record(), "report_seeds": REPORT, "parts": {}}
    everything = []
    for part, (first, count) in REPORT.items():
        rows = collect(part, first, count, workers)
        found = [r for r in rows if r["found"]]
        everything += found
        c, y = [r["confidence"] for r in found], [r["right"] for r in found]
        out["parts"][part] = {"openings": len(found), "share_right": float(np.mean(y)),
                              "ece": expected_calibration_error(c, y), "reliability": reliability_table(c, y)}
    c, y = [r["confidence"] for r in everything], [r["right"] for r in everything]
    out["all"] = {"openings": len(everything), "share_right": float(np.mean(y)),
                  "ece": expected_calibration_error(c, y), "reliability": reliability_table(c, y)}
    return out


def reliability_png(result: dict, path: str) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(5, 5), dpi=100)
    ax.plot([0, 1], [0, 1], "k--", lw=1, label="perfect calibration")
    for name, part in [*result["parts"].items(), ("all", result["all"])]:
        table = part["reliability"]
        ax.plot([t["mean_confidence"] for t in table], [t["share_right"] for t in table], "o-",
                label=f"{name}: ECE {part['ece']:.3f} ({part['openings']} openings)")
    ax.set_xlabel("confidence (mean in bin)")
    ax.set_ylabel("share of openings right")
    ax.set_title("Detection confidence on the report seeds")
    ax.set_xlim(0, 1)
    ax.set_ylim(0, 1.02)
    ax.legend(loc="upper left", fontsize=8)
    fig.tight_layout()
    fig.savefig(path)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--fit", action="store_true", help="fit on the tuning seeds and print the model")
    parser.add_argument("--json", help="write the judgement of the stored model here")
    parser.add_argument("--png", help="write the reliability diagram here")
    parser.add_argument("--workers", type=int, default=2)
    args = parser.parse_args()
    if args.fit:
        print(json.dumps(fit(args.workers), indent=2))
        return
    result = judge(args.workers)
    for name, part in [*result["parts"].items(), ("all", result["all"])]:
        print(f"{name}: {part['openings']} openings, {part['share_right']:.3f} right, ECE {part['ece']:.3f}")
    if args.json:
        from gapflyt._shared.jsonio import write_json

        write_json(args.json, result)
    if args.png:
        reliability_png(result, args.png)


if __name__ == "__main__":
    main()

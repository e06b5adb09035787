"""Refit and judge the detection confidence (:mod:`gapflyt.perception.confidence`): one command.

Runs TS²P on benchmark trials whose truth is known and records, for every
accepted main opening, its evidence and whether it was right (the labelled-
scene rule: coverage of the main gap >= 0.75 and little outside every gap;
any opening on a wall without a gap is wrong):

* the shift suite (``gapflyt bench detect --suite shift``),
* the own benchmark (``gapflyt bench detect``), and the same scenes scanned
  with 0.1–0.5 of the step (little motion, close to a hover),
* noise scans: 2–4 independent random-noise frames of 16–96 px, gray or
  colour (no gap: any opening is wrong), the inputs that once gave
  "gap found, confidence 1.00".

Then, on the **tuning seeds only** (shift 0–449, own 0–149, low motion 0–79,
noise 0–149; own, low motion and noise form one suite):
the weight of the shift suite against the own one (the shift suite stands
for scenes nobody tuned on) and the ridge penalty are chosen by 5-fold
cross-validated log loss, the logistic model is fitted with them and written
where the package reads it (``src/gapflyt/perception/confidence_model.json``,
with its provenance). Finally the model is judged on the **report seeds**
(shift 1000–1149, the issue's split, and 1000–1449, own 1000–1149, low
motion 1000–1079, noise 1000–1149): expected calibration error (10 equal bins) with a
bootstrap interval and the noise floor (the ECE a perfectly calibrated model
shows on that many openings), the reliability diagram, and the ECE per set
printed.

Usage (unattended; about 25 minutes with 2 workers on the shared, loaded
2-core machine, 1 660 detections; ``--shift-tuning``/``--shift-report``
trade openings for time)::

    python benchmarks/calibrate_confidence.py --workers 2

writes the model, ``benchmarks/results/confidence_calibration.json``,
``benchmarks/results/confidence_reliability.png`` and the per-trial rows
(``benchmarks/results/confidence_rows.json``; ``--reuse-rows`` takes the
sets whose seeds it holds from there and runs the detector only on the
others, e.g. to refit after a change to the fitting alone).
"""

from __future__ import annotations

import argparse
import functools
import subprocess
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
RESULTS = ROOT / "benchmarks" / "results"
MODEL_PATH = ROOT / "src" / "gapflyt" / "perception" / "confidence_model.json"

#: Share of the scan step of the low-motion trials, by seed modulo 4.
LOW_MOTION_STEP_FRACTIONS = (0.1, 0.2, 0.35, 0.5)
#: First seed of the report seeds of every set (the tuning seeds start at 0).
REPORT_FIRST_SEED = 1000
#: The issue's report split of the shift suite: its first seeds.
ISSUE_SHIFT_REPORT_SEEDS = 150
#: Candidate weights of the shift suite (the own suite has the rest) and ridge penalties.
SHIFT_WEIGHTS = (0.5, 0.7, 0.85)
RIDGE_PENALTIES = (1e-3, 1e-2)
FOLDS = 5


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


def _noise_row(seed: int) -> dict:
    """2–4 independent noise frames of 16–96 px a side, colour for odd seeds: no gap, so never right."""
    rng = np.random.default_rng(seed)
    height, width = (int(v) for v in rng.integers(16, 97, 2))
    shape = (height, width, 3) if seed % 2 else (height, width)
    frames = [(rng.random(shape) * 255).astype(np.uint8) for _ in range(int(rng.integers(2, 5)))]
    return _row(seed, _detect(frames[0], frames[1:]), False)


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
    return {"seed": seed, "found": found, "right": right,
            "evidence": det.openings[0].evidence.summary() if found else None}


ROW_FUNCTIONS = {"shift": _shift_row, "own": functools.partial(_own_row, step_fraction=1.0),
                 "low_motion": _low_row, "noise": _noise_row}


def seed_ranges(shift_tuning: int, shift_report: int) -> dict:
    """``{split: {set: (first seed, count)}}``."""
    return {"tuning": {"shift": [0, shift_tuning], "own": [0, 150], "low_motion": [0, 80], "noise": [0, 150]},
            "report": {"shift": [REPORT_FIRST_SEED, shift_report], "own": [REPORT_FIRST_SEED, 150],
                       "low_motion": [REPORT_FIRST_SEED, 80], "noise": [REPORT_FIRST_SEED, 150]}}


def collect(ranges: dict, workers: int, stored: dict | None = None) -> dict:
    """Every row of every set, ``{split: {set: [row, ...]}}``, printing the time per set.

    Sets that `stored` (an earlier rows file) holds for the same seeds are taken from it.
    """
    out: dict = {}
    with ProcessPoolExecutor(workers) as pool:
        for split, sets in ranges.items():
            for part, (first, count) in sets.items():
                if stored and list(stored["seed_ranges"].get(split, {}).get(part, [])) == [first, count]:
                    out.setdefault(split, {})[part] = stored["rows"][split][part]
                    print(f"  {split} {part} seeds {first}-{first + count - 1}: from {stored['commit']}", flush=True)
                    continue
                t0 = time.perf_counter()
                out.setdefault(split, {})[part] = list(pool.map(ROW_FUNCTIONS[part], range(first, first + count)))
                print(f"  {split} {part} seeds {first}-{first + count - 1}: {time.perf_counter() - t0:.0f} s",
                      flush=True)
    return out


def _pairs(rows):
    from gapflyt.perception.confidence import OpeningEvidence

    found = [r for r in rows if r["found"]]
    return [OpeningEvidence(**r["evidence"]) for r in found], np.array([r["right"] for r in found], float)


def _tuning_data(rows: dict):
    """Evidence, outcomes and suite (1 = shift) of the tuning openings; own and low motion are one suite."""
    evidence, right, shift = [], [], []
    for part, is_shift in (("shift", 1), ("own", 0), ("low_motion", 0), ("noise", 0)):
        e, y = _pairs(rows["tuning"][part])
        evidence += e
        right.append(y)
        shift += [is_shift] * len(e)
    return evidence, np.concatenate(right), np.array(shift)


def _weights(shift: np.ndarray, shift_weight: float) -> np.ndarray:
    """Per-opening weights giving the shift suite `shift_weight` of the total, mean 1."""
    n_shift, n_own = max(shift.sum(), 1), max((1 - shift).sum(), 1)
    w = np.where(shift == 1, shift_weight / n_shift, (1.0 - shift_weight) / n_own)
    return w * len(w) / w.sum()


def _log_loss(p, y) -> float:
    p = np.clip(p, 1e-6, 1 - 1e-6)
    return float(-np.mean(y * np.log(p) + (1 - y) * np.log(1 - p)))


def choose_fit(evidence, right, shift) -> tuple[dict, list[dict]]:
    """(shift weight, l2) of least cross-validated log loss (mean of the two suites'), and the table."""
    from gapflyt.perception.confidence import confidence_from_evidence, fit_calibration

    folds = np.random.default_rng(0).integers(0, FOLDS, len(right))
    table = []
    for shift_weight in SHIFT_WEIGHTS:
        for l2 in RIDGE_PENALTIES:
            held_out = np.zeros(len(right))
            for f in range(FOLDS):
                train = np.flatnonzero(folds != f)
                model = fit_calibration([evidence[i] for i in train], right[train],
                                        sample_weight=_weights(shift[train], shift_weight), l2=l2)
                for i in np.flatnonzero(folds == f):
                    held_out[i] = confidence_from_evidence(evidence[i], model)
            losses = [_log_loss(held_out[shift == s], right[shift == s]) for s in (1, 0)]
            table.append({"shift_weight": shift_weight, "l2": l2, "cv_log_loss_shift": losses[0],
                          "cv_log_loss_own": losses[1], "cv_log_loss": float(np.mean(losses))})
    return min(table, key=lambda row: row["cv_log_loss"]), table


def _commit() -> str:
    try:
        head = subprocess.run(["git", "rev-parse", "--short", "HEAD"], cwd=ROOT, capture_output=True, text=True,
                              check=True).stdout.strip()
        dirty = subprocess.run(["git", "status", "--porcelain", "--", "src"], cwd=ROOT, capture_output=True,
                               text=True, check=True).stdout.strip()
    except (OSError, subprocess.CalledProcessError):
        return "unknown"
    return head + (" + uncommitted changes in src" if dirty else "")


def fit(rows: dict, ranges: dict, commit: str) -> tuple[dict, dict]:
    """The model fitted on the tuning rows (with provenance: the detector's `commit`) and how it was chosen."""
    from gapflyt.perception.confidence import fit_calibration

    evidence, right, shift = _tuning_data(rows)
    chosen, table = choose_fit(evidence, right, shift)
    model = fit_calibration(evidence, right, sample_weight=_weights(shift, chosen["shift_weight"]), l2=chosen["l2"])
    model = {k: (np.round(v, 4).tolist() if k == "weights" else round(v, 4) if k == "intercept" else v)
             for k, v in model.items()}
    t = ranges["tuning"]
    span = {p: f"{a}-{a + n - 1}" for p, (a, n) in t.items()}
    model["provenance"] = (
        f"benchmarks/calibrate_confidence.py, {time.strftime('%Y-%m-%d %H:%M UTC', time.gmtime())}, detector of "
        f"commit {commit} (default DetectionParams), 576x384: main openings accepted on the tuning seeds of the "
        f"shift suite ({span['shift']}, {int(shift.sum())} openings, {right[shift == 1].mean():.0%} right), the "
        f"own benchmark ({span['own']}), its low-motion scans ({span['low_motion']}, step x 0.1-0.5) and noise "
        f"scans ({span['noise']}, 16-96 px, no gap); the shift "
        f"suite weighted {chosen['shift_weight']:g} of the total and L2 {chosen['l2']:g} (least 5-fold "
        f"cross-validated log loss); right = coverage >= 0.75 and outside <= 0.10 of the gap, none on walls "
        f"without a gap."
    )
    return model, {"chosen": chosen, "cross_validation": table, "tuning_openings": int(len(right)),
                   "tuning_shift_openings": int(shift.sum())}


def judge(rows: dict, model: dict, ranges: dict) -> dict:
    """ECE, its spread and the reliability table of `model` per report set."""
    from gapflyt.perception.confidence import calibration_error_spread, confidence_from_evidence, reliability_table

    first, count = ranges["report"]["shift"]
    issue_shift = [r for r in rows["report"]["shift"] if r["seed"] < first + ISSUE_SHIFT_REPORT_SEEDS]
    sets = {f"shift {first}-{first + min(count, ISSUE_SHIFT_REPORT_SEEDS) - 1}": issue_shift}
    if count > ISSUE_SHIFT_REPORT_SEEDS:
        sets[f"shift {first}-{first + count - 1}"] = rows["report"]["shift"]
    sets["own"] = rows["report"]["own"]
    sets["low_motion"] = rows["report"]["low_motion"]
    sets["noise"] = rows["report"]["noise"]
    sets["all (issue split)"] = issue_shift + rows["report"]["own"] + rows["report"]["low_motion"]
    sets["all (issue split) and noise"] = sets["all (issue split)"] + rows["report"]["noise"]
    out = {}
    for name, set_rows in sets.items():
        evidence, right = _pairs(set_rows)
        if not len(right):
            out[name] = {"openings": 0, "trials": len(set_rows)}
            continue
        c = np.array([confidence_from_evidence(e, model) for e in evidence])
        out[name] = {"trials": len(set_rows), "share_right": float(right.mean()), "mean_confidence": float(c.mean()),
                     "max_confidence": float(c.max()), **calibration_error_spread(c, right),
                     "reliability": reliability_table(c, right)}
    return out


def reliability_png(parts: dict, path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6, 7.5), dpi=100)
    ax.plot([0, 1], [0, 1], "k--", lw=1, label="perfect calibration")
    for name, part in parts.items():
        if not part.get("openings"):
            continue
        table = part["reliability"]
        ax.plot([t["mean_confidence"] for t in table], [t["share_right"] for t in table], "o-",
                label=f"{name}: ECE {part['ece']:.3f} ({part['openings']}; chance {part['calibrated_mean']:.3f})")
    ax.set_xlabel("confidence (mean in bin)")
    ax.set_ylabel("share of openings right")
    ax.set_title("Detection confidence on the report seeds")
    ax.set_xlim(0, 1)
    ax.set_ylim(0, 1.02)
    # Below the axes: the curves fill the square.
    ax.legend(loc="upper center", bbox_to_anchor=(0.5, -0.12), fontsize=7)
    fig.tight_layout()
    partial = path.with_name(f".{path.name}.partial.png")
    fig.savefig(partial)
    partial.replace(path)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--shift-tuning", type=int, default=450, help="shift-suite tuning seeds (from 0)")
    parser.add_argument("--shift-report", type=int, default=450, help="shift-suite report seeds (from 1000)")
    parser.add_argument("--rows", type=Path, default=RESULTS / "confidence_rows.json",
                        help="per-trial rows: written after the detector ran, read with --reuse-rows")
    parser.add_argument("--reuse-rows", action="store_true", help="refit from --rows without running the detector")
    parser.add_argument("--json", type=Path, default=RESULTS / "confidence_calibration.json")
    parser.add_argument("--png", type=Path, default=RESULTS / "confidence_reliability.png")
    parser.add_argument("--model", type=Path, default=MODEL_PATH, help="where the fitted model is written")
    args = parser.parse_args()
    if args.shift_tuning < 20 or args.shift_report < 20 or args.workers < 1:
        parser.error("--shift-tuning and --shift-report must be >= 20 and --workers >= 1")

    import json

    from gapflyt._shared.jsonio import write_json
    from gapflyt.bench.record import machine_record

    t0 = time.perf_counter()
    stored = json.loads(args.rows.read_text()) if args.reuse_rows and args.rows.exists() else None
    ranges = seed_ranges(args.shift_tuning, args.shift_report)
    print(f"{sum(n for s in ranges.values() for _, n in s.values())} trials ({args.workers} workers)", flush=True)
    rows = collect(ranges, args.workers, stored)
    reused = stored is not None and all(rows[k][p] is stored["rows"].get(k, {}).get(p) for k in rows for p in rows[k])
    commit = stored["commit"] if reused else _commit()
    write_json(args.rows, {"seed_ranges": ranges, "commit": commit, "machine": machine_record(), "rows": rows})
    model, how = fit(rows, ranges, commit)
    write_json(args.model, model)
    parts = judge(rows, model, ranges)
    elapsed = time.perf_counter() - t0
    write_json(args.json, {"model": model, "fit": how, "seed_ranges": ranges, "machine": machine_record(),
                           "wall_s": elapsed, "parts": parts})
    reliability_png(parts, args.png)
    c = how["chosen"]
    print(f"fitted on {how['tuning_openings']} tuning openings ({how['tuning_shift_openings']} shift): shift weight "
          f"{c['shift_weight']:g}, L2 {c['l2']:g}; wrote {args.model}")
    for name, part in parts.items():
        if part.get("openings"):
            lo, hi = part["bootstrap_ci95"]
            clo, chi = part["calibrated_ci95"]
            print(f"{name}: {part['openings']} openings, {part['share_right']:.3f} right, mean confidence "
                  f"{part['mean_confidence']:.3f}, ECE {part['ece']:.3f} (bootstrap 95 % {lo:.3f}-{hi:.3f}; a "
                  f"perfectly calibrated model: {part['calibrated_mean']:.3f}, {clo:.3f}-{chi:.3f})")
    print(f"wrote {args.json}, {args.png}, {args.rows}; {elapsed:.0f} s")


if __name__ == "__main__":
    main()

"""Seed-by-seed behaviour check of detection between two versions of the code.

A speed-up must not change what detection answers. ``dump`` runs the default
detection (one thread) on fixed scans and writes, per trial, the exit class
(0 found, 2 refused, 3 no gap), the main opening, every opening, the
confidence, and the CPU time of each stage (``detect_cpu_time_ratio.StageClock``); ``compare`` reads two dumps and
checks, trial by trial, the same exit class and IoU >= 0.99 of the main
openings (both empty counts as 1).

The scans: the default benchmark (``bench detect``) seeds, the shift suite's
tuning seeds, and the development half (even ``index.json`` entries) of
``../shared/data/independent-scenes``. Renders are cached (``--cache``) so
that two versions run on the very same frames and the renderer's time stays
out of the loop; run each version with its own ``PYTHONPATH``::

    PYTHONPATH=/path/to/old/src python benchmarks/detect_behaviour_check.py dump old.npz
    PYTHONPATH=src python benchmarks/detect_behaviour_check.py dump new.npz
    python benchmarks/detect_behaviour_check.py compare old.npz new.npz
"""

from __future__ import annotations

import argparse
import json
import pickle
import sys
import time
from pathlib import Path

import cv2
import numpy as np
from detect_cpu_time_ratio import StageClock  # this folder is on the path when the script runs

DEFAULT_CACHE = Path("/tmp/gapflyt_behaviour_cache")
INDEPENDENT = Path(__file__).resolve().parents[1] / ".." / "shared" / "data" / "independent-scenes"

#: Smallest IoU of the main openings that counts as the same answer.
MIN_IOU = 0.99


def _scans(sets: list[str], default_seeds: range, shift_seeds: range, cache: Path):
    """(name, reference, others) of every scan, rendered once and cached."""
    cache.mkdir(parents=True, exist_ok=True)
    for name in sets:
        if name == "default":
            keys = [(f"default-{s}", s) for s in default_seeds]
        elif name == "shift":
            keys = [(f"shift-{s}", s) for s in shift_seeds]
        elif name == "dev":
            entries = json.loads((INDEPENDENT / "index.json").read_text())
            keys = [(f"dev-{e['name']}", e["name"]) for e in entries[::2]]
        else:
            raise SystemExit(f"unknown set {name!r}")
        for key, arg in keys:
            path = cache / f"{key}.pkl"
            if not path.exists():
                ref, others = _render(name, arg)
                tmp = path.with_suffix(".tmp")
                tmp.write_bytes(pickle.dumps((ref, others)))
                tmp.replace(path)
            ref, others = pickle.loads(path.read_bytes())
            yield key, ref, others


def _render(name: str, arg):
    if name == "default":
        from gapflyt.bench.detect import DetectionBenchConfig, render_trial_scan

        _, frames, ref = render_trial_scan(arg, DetectionBenchConfig())
        return frames[ref].image, [f.image for i, f in enumerate(frames) if i != ref]
    if name == "shift":
        from gapflyt.sim.shift import render_shift_scan

        scan = render_shift_scan(arg)
        return scan.reference, list(scan.others)
    from gapflyt.bench.dataset import load_labelled_scene

    scene = load_labelled_scene(INDEPENDENT / arg)
    return scene.reference, list(scene.scan)


def dump(out: Path, sets: list[str], default_seeds: range, shift_seeds: range, cache: Path) -> None:
    cv2.setNumThreads(1)
    from gapflyt.errors import InvalidInputError
    from gapflyt.perception.detect import DetectionParams, detect_gap

    clock = StageClock()
    params = DetectionParams()
    rows, masks = [], {}
    for key, ref, others in _scans(sets, default_seeds, shift_seeds, cache):
        t0 = time.process_time()
        try:
            det = detect_gap(ref, others, params, max_workers=1)
            exit_class = 0 if det.found else 3
            reason, confidence = det.reason, float(det.confidence)
            openings = [o.mask for o in det.openings]
        except InvalidInputError as exc:
            exit_class, reason, confidence, openings = 2, str(exc), 0.0, []
        cpu_ms = (time.process_time() - t0) * 1e3
        rows.append({"key": key, "exit": exit_class, "reason": reason, "confidence": confidence,
                     "n_openings": len(openings), "cpu_ms": cpu_ms, "stages_ms": clock.take()})
        for k, m in enumerate(openings):
            masks[f"{key}/{k}"] = np.packbits(m)
        masks[f"{key}/shape"] = np.array(ref.shape[:2])
        print(f"{key}: exit {exit_class} openings {len(openings)} {cpu_ms:.0f} ms", file=sys.stderr)
    np.savez_compressed(out, rows=json.dumps(rows), **masks)


def _load(path: Path):
    data = np.load(path)
    rows = {r["key"]: r for r in json.loads(str(data["rows"]))}

    def mask(key, k):
        name = f"{key}/{k}"
        if name not in data.files:
            return None
        shape = tuple(data[f"{key}/shape"])
        return np.unpackbits(data[name])[: shape[0] * shape[1]].reshape(shape).astype(bool)

    return rows, mask


def _iou(a, b) -> float:
    if a is None and b is None:
        return 1.0
    if a is None or b is None:
        return 0.0
    union = np.count_nonzero(a | b)
    return 1.0 if union == 0 else np.count_nonzero(a & b) / union


def compare(old: Path, new: Path) -> int:
    old_rows, old_mask = _load(old)
    new_rows, new_mask = _load(new)
    bad, ious = [], []
    for key in old_rows:
        if key not in new_rows:
            continue
        a, b = old_rows[key], new_rows[key]
        iou = _iou(old_mask(key, 0), new_mask(key, 0))
        ious.append(iou)
        if a["exit"] != b["exit"] or iou < MIN_IOU or a["n_openings"] != b["n_openings"]:
            bad.append((key, a["exit"], b["exit"], a["n_openings"], b["n_openings"], round(iou, 4)))
    common = [k for k in old_rows if k in new_rows]
    for name in ("old", "new"):
        rows = old_rows if name == "old" else new_rows
        cpu = np.array([rows[k]["cpu_ms"] for k in common])
        stages = sorted({s for k in common for s in rows[k]["stages_ms"]})
        medians = {s: round(float(np.median([rows[k]["stages_ms"].get(s, 0.0) for k in common])), 1) for s in stages}
        print(f"{name}: median CPU {np.median(cpu):.1f} ms, mean {cpu.mean():.1f} ms; stage medians {medians}")
    print(f"{len(common)} trials compared, min IoU {min(ious):.4f}, "
          f"{sum(i < 1.0 for i in ious)} not identical, {len(bad)} changed (exit, count or IoU < {MIN_IOU})")
    for row in bad:
        print("  changed:", row)
    return 1 if bad else 0


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    sub = parser.add_subparsers(dest="command", required=True)
    d = sub.add_parser("dump")
    d.add_argument("out", type=Path)
    d.add_argument("--sets", default="default,shift,dev")
    d.add_argument("--default-seeds", type=int, nargs=2, default=(0, 60))
    d.add_argument("--shift-seeds", type=int, nargs=2, default=(0, 60))
    d.add_argument("--cache", type=Path, default=DEFAULT_CACHE)
    c = sub.add_parser("compare")
    c.add_argument("old", type=Path)
    c.add_argument("new", type=Path)
    args = parser.parse_args(argv)
    if args.command == "dump":
        dump(args.out, args.sets.split(","), range(*args.default_seeds), range(*args.shift_seeds), args.cache)
        return 0
    return compare(args.old, args.new)


if __name__ == "__main__":
    sys.exit(main())

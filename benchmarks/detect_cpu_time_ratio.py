"""CPU-time ratio of the default detection to four single-thread DIS-medium flows on the same frames.

``gapflyt bench detect`` reports a wall-time ratio with the detection's flows
on two threads and the reference timed inside the busy workers; on a shared,
loaded machine that ratio moves with the load (0.68 quiet, 0.84 at a load of
12 on 2 cores, same code). This script times both on one thread and in
process CPU time, trial by trial on the benchmark's own 384×576 frames, which
the load hardly changes: run it for two versions of the code, interleaved,
to compare them.

Usage::

    PYTHONPATH=src python benchmarks/detect_cpu_time_ratio.py 0 150 > ratio.json
"""

from __future__ import annotations

import json
import sys
import time

import cv2
import numpy as np

from gapflyt.bench.detect import DetectionBenchConfig, render_trial_scan, trial_detection_params
from gapflyt.perception.detect import detect_gap

#: The reference: this many single-thread OpenCV DIS-medium flows (as in ``bench detect``).
REFERENCE_FLOWS = 4


def main(first_seed: int, end_seed: int) -> dict:
    cv2.setNumThreads(1)
    config = DetectionBenchConfig()
    detection_ms, reference_ms = [], []
    for seed in range(first_seed, end_seed):
        scene, frames, ref = render_trial_scan(seed, config)
        others = [f.image for i, f in enumerate(frames) if i != ref]
        params = trial_detection_params(scene, frames, ref, config)
        gray = [cv2.cvtColor(f.image, cv2.COLOR_RGB2GRAY) if f.image.ndim == 3 else f.image for f in frames]
        gray_others = [g for i, g in enumerate(gray) if i != ref]
        dis = cv2.DISOpticalFlow_create(cv2.DISOPTICAL_FLOW_PRESET_MEDIUM)
        t0 = time.process_time()
        detect_gap(frames[ref].image, others, params, max_workers=1)
        detection_ms.append((time.process_time() - t0) * 1e3)
        t0 = time.process_time()
        for k in range(REFERENCE_FLOWS):
            dis.calc(gray[ref], gray_others[k % len(gray_others)], None)
        reference_ms.append((time.process_time() - t0) * 1e3)
    return {"det_median_ms": float(np.median(detection_ms)), "ref_median_ms": float(np.median(reference_ms)),
            "ratio_of_medians": float(np.median(detection_ms) / np.median(reference_ms)), "n": len(detection_ms)}


if __name__ == "__main__":
    print(json.dumps(main(int(sys.argv[1]), int(sys.argv[2]))))

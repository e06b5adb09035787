"""CPU-time ratio of the default detection to four single-thread DIS-medium flows on the same frames.

``gapflyt bench detect`` reports a wall-time ratio with the detection's flows
on two threads and the reference timed inside the busy workers; on a shared,
loaded machine that ratio moves with the load (0.68 quiet, 0.84 at a load of
12 on 2 cores, same code). This script times both on one thread and in
process CPU time, trial by trial on the benchmark's own 384×576 frames, which
the load hardly changes: run it for two versions of the code, interleaved,
to compare them. It also reports the median CPU time of each stage of the
detection (:class:`StageClock`), and, with ``--per-trial``, every trial's.

Usage::

    PYTHONPATH=src python benchmarks/detect_cpu_time_ratio.py 0 150 > ratio.json
"""

from __future__ import annotations

import json
import sys
import time

import cv2
import numpy as np

#: The reference: this many single-thread OpenCV DIS-medium flows (as in ``bench detect``).
REFERENCE_FLOWS = 4


class StageClock:
    """Process CPU time of each stage of detection, by wrapping the stage functions of ``perception.detect``.

    Works on any version of the code that has these functions (missing ones
    are skipped): frames (``prepare_scan``), flow (``scan_flows``), parallax
    (the analysis copy, the motion check and the stack: the detection's own
    ``"xi"`` timing), morphology (``choose_opening``), refine
    (``_final_openings``). Both attempts of a fallback add to the same stages.
    """

    STAGES = {"prepare_scan": "frames", "scan_flows": "flow", "at_analysis_size": "parallax",
              "_moving_frames": "parallax", "_parallax_stage": "parallax", "choose_opening": "morphology",
              "_final_openings": "refine"}

    def __init__(self):
        from gapflyt.perception import detect

        self.totals: dict[str, float] = {}
        for fn_name, stage in self.STAGES.items():
            if hasattr(detect, fn_name):
                setattr(detect, fn_name, self._wrap(getattr(detect, fn_name), stage))

    def _wrap(self, fn, stage):
        def timed(*args, **kwargs):
            t0 = time.process_time()
            try:
                return fn(*args, **kwargs)
            finally:
                self.totals[stage] = self.totals.get(stage, 0.0) + (time.process_time() - t0) * 1e3
        return timed

    def take(self) -> dict[str, float]:
        """The stage times since the last call, milliseconds."""
        totals, self.totals = self.totals, {}
        return totals


def main(first_seed: int, end_seed: int, per_trial: bool = False) -> dict:
    cv2.setNumThreads(1)
    from gapflyt.bench.detect import DetectionBenchConfig, render_trial_scan, trial_detection_params
    from gapflyt.perception.detect import detect_gap

    clock = StageClock()
    config = DetectionBenchConfig()
    detection_ms, reference_ms, stages = [], [], []
    for seed in range(first_seed, end_seed):
        scene, frames, ref = render_trial_scan(seed, config)
        others = [f.image for i, f in enumerate(frames) if i != ref]
        params = trial_detection_params(scene, frames, ref, config)
        gray = [cv2.cvtColor(f.image, cv2.COLOR_RGB2GRAY) if f.image.ndim == 3 else f.image for f in frames]
        gray_others = [g for i, g in enumerate(gray) if i != ref]
        dis = cv2.DISOpticalFlow_create(cv2.DISOPTICAL_FLOW_PRESET_MEDIUM)
        clock.take()
        t0 = time.process_time()
        detect_gap(frames[ref].image, others, params, max_workers=1)
        detection_ms.append((time.process_time() - t0) * 1e3)
        stage_ms = clock.take()
        stage_ms["other"] = detection_ms[-1] - sum(stage_ms.values())
        stages.append(stage_ms)
        t0 = time.process_time()
        for k in range(REFERENCE_FLOWS):
            dis.calc(gray[ref], gray_others[k % len(gray_others)], None)
        reference_ms.append((time.process_time() - t0) * 1e3)
    names = sorted({s for row in stages for s in row})
    result = {"det_median_ms": float(np.median(detection_ms)), "ref_median_ms": float(np.median(reference_ms)),
              "ratio_of_medians": float(np.median(detection_ms) / np.median(reference_ms)), "n": len(detection_ms),
              "stage_median_ms": {s: round(float(np.median([row.get(s, 0.0) for row in stages])), 2) for s in names}}
    if per_trial:
        result["per_trial"] = [{"seed": first_seed + k, "det_ms": d, "ref_ms": r, "stages_ms": s}
                               for k, (d, r, s) in enumerate(zip(detection_ms, reference_ms, stages))]
    return result


if __name__ == "__main__":
    print(json.dumps(main(int(sys.argv[1]), int(sys.argv[2]), "--per-trial" in sys.argv[3:])))
